//! `[optimization]`: static optimization — costs, reserves, solver.

use super::check;
use crate::error::Result;
use serde::{Deserialize, Serialize};

/// Which costs to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum CostChoice {
    None,
    #[default]
    Sinmf,
    Ciams,
    Both,
}

/// What SINMF squares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SinmfForces {
    /// Σ a²: the activations, as OpenSim's static optimization (activation exponent 2). A
    /// muscle working at a poor length or velocity (small f_L f_V) needs more activation for
    /// its force, and the cost counts that effort; Σ (F/F0)² does not, and on push-off
    /// drives the gastrocnemii (short, shortening fibres) to saturation. OpenSim's static
    /// optimization and MocoInverse's effort (`--preset mocoinverse` sets it).
    Activation,
    /// Σ (F_CE/F0)² = Σ (f_L f_V a)²: each force relative to the muscle's strength — the
    /// "normalised" of the thesis' own acronym. Every muscle's activation then grows with
    /// its strength and moment arm, so weak muscles with long arms (sartorius, tfl,
    /// gracilis) are not driven to saturation as they are by Σ F², whose optimum gives
    /// every muscle a force proportional to its moment arm whatever its F0.
    #[serde(alias = "normalized")]
    Normalised,
    /// Σ F_CE² in newtons (thesis Eq. 5.19 as printed), to reproduce the thesis.
    Absolute,
    /// Σ (V/V̄) a²: each activation weighted by its muscle's volume V ∝ F0 L0 (PCSA × optimal
    /// fibre length) relative to the set's mean — the effort measure of Happee (1994) and of
    /// volume-weighted metabolic models, between Σ a² (every muscle alike) and Σ F² (strong
    /// muscles dear as F0²). Big muscles' effort counts for more, so a moment is shared less
    /// by strength alone: on the Rajagopal trial the gluteus medius no longer carries the
    /// late-stance abductor hump its EMG lacks (GMED r 0.41 → 0.66; docs/emg-validation.md)
    /// and no muscle saturates. Default.
    #[default]
    Volume,
}

/// Cone used for the cubic cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum CubicCone {
    /// (t, 1, y) ∈ K_pow(1/3) ⇔ t ≥ |y|³.
    #[default]
    Power,
    /// Two rotated second-order cones: y² ≤ w, w² ≤ t y.
    Soc,
}

/// Static-optimization settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SoSettings {
    /// Costs to solve. Default SINMF.
    pub cost: CostChoice,
    /// Reserve actuators on the right hip, knee and ankle DOFs so that every frame is
    /// feasible. Default on.
    pub reserves: bool,
    /// Weight W of the reserve penalty W (r / 1 N·m)². Default 10: 1 N·m of reserve costs
    /// far more than the muscle forces that make it (≈ 1e-2 for SINMF of activations,
    /// ≈ 4e-4 for SINMF of forces scaled by the reference force, ≤ 1e-3 for CIAMS), yet the
    /// problem stays well conditioned.
    pub reserve_weight: f64,
    /// A frame "needs reserves" when some |reserve| exceeds this (N·m). Default 1.
    pub reserve_threshold_nm: f64,
    /// Force scale of the SINMF objective (conditioning only; N). Default 1000.
    pub reference_force_n: f64,
    /// Cone form of the cubic cost, frame by frame and over the whole cycle. Default power
    /// cones: over the Rajagopal and demo cycles the second-order form takes as long or
    /// longer and stops less accurate (AlmostSolved, complementarity ≈ 1e-6 against 1e-9);
    /// but where the power cones stall over a whole cycle (clarabel InsufficientProgress) it
    /// solves, and is tried before falling back to frame by frame (a warning says so).
    pub cubic_cone: CubicCone,
    /// Solver tolerance (duality gap and feasibility, relative). Default 1e-9.
    pub tolerance: f64,
    /// Interior-point iteration limit. Default 200.
    pub max_iterations: u32,
    /// Which ankle DOFs the muscles must balance (see [`AnkleDofs`]). Default sagittal.
    #[serde(alias = "ankle")]
    pub ankle_dofs: AnkleDofs,
    /// What SINMF squares (see [`SinmfForces`]). Default the activations.
    pub sinmf_forces: SinmfForces,
    /// How the frames are solved (see [`SolveMode`]). Default `frames`, the thesis'.
    pub solve: SolveMode,
    /// What the SINMF cost squares in a whole-cycle solve (see [`CostVariable`]). Default
    /// activation.
    pub cost_variable: CostVariable,
    /// Activation time constant τ_act of first-order activation dynamics (s; `solve = cycle`).
    /// Default 0.015 (De Groote et al. 2016; Thelen 2003 uses the same).
    pub activation_time_constant_s: f64,
    /// Deactivation time constant τ_deact (s; `solve = cycle`). Default 0.060 (De Groote et
    /// al. 2016; Thelen 2003: 0.050).
    pub deactivation_time_constant_s: f64,
    /// `solve = cycle` on a stride: the activations at the end of the cycle lead into its start
    /// (periodic end conditions). A stance, or `off`, leaves both ends free. Default on.
    pub periodic: bool,
    /// A term pulls each EMG-mapped muscle's excitation toward its channel's envelope × a
    /// per-channel scale that is itself a variable; a whole-cycle solve whatever `solve` says.
    /// Default off.
    pub emg_informed: bool,
    /// Weight of the EMG tracking term, per muscle and frame, against Σ a² (or the CIAMS
    /// stresses). Default 1.
    pub emg_weight: f64,
    /// Leave-one-channel-out validation of the EMG-informed mode: `none`, a channel name
    /// (its tracking dropped, it is scored from a run that did not see it) or `all` (every
    /// channel held out in turn); anything but `none` turns the EMG-informed mode on. Default
    /// none.
    pub emg_holdout: EmgHoldout,
}

/// How the muscle problem of a motion is solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SolveMode {
    /// Each frame alone (static optimization, the thesis' §5.4). Default.
    #[default]
    Frames,
    /// Every frame of the cycle in one convex problem, with first-order activation dynamics
    /// between frames (its linear bounds form) and excitations (`excitations_<cost>.csv`).
    Cycle,
}

/// What a whole-cycle solve's SINMF cost is of (CIAMS is always of the activations: a stress).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum CostVariable {
    /// Σ a² (as frame by frame; De Groote et al. 2016's activation effort): one exact convex
    /// solve. Nothing penalises the excitation itself, so where a muscle must activate fast
    /// its excitation may jump to its bound. Default.
    #[default]
    Activation,
    /// Σ e² over the intervals (OpenSim Moco's MocoInverse effort): smoother excitations.
    /// e is concave in the rate, so each pass fixes τ by the last pass's sign of ȧ — a
    /// majorizer of the true cost — re-solved until the signs, the activations or the cost
    /// settle (at most 4 passes: ≈ 4 × the time; on the Rajagopal stride the cost still falls
    /// by more than 0.1 % at the 4th). Starting from the activation cost's signs (a warm-up
    /// solve) was tried: slower, the same EMG scores.
    Excitation,
}

/// Longest channel name `emg_holdout` takes (bytes).
pub const HOLDOUT_NAME_MAX: usize = 48;

/// Which EMG channels an EMG-informed run holds out (a `Copy` value: the name is stored inline).
#[derive(Clone, Copy, PartialEq, Eq, Default)]
pub enum EmgHoldout {
    #[default]
    None,
    /// Every channel in turn.
    All,
    /// One channel, by name.
    Channel { len: u8, name: [u8; HOLDOUT_NAME_MAX] },
}

impl EmgHoldout {
    /// Parse `none`, `all` or a channel name (at most [`HOLDOUT_NAME_MAX`] bytes).
    pub fn parse(text: &str) -> std::result::Result<EmgHoldout, String> {
        let t = text.trim();
        match t.to_ascii_lowercase().as_str() {
            "" | "none" | "off" => Ok(EmgHoldout::None),
            "all" => Ok(EmgHoldout::All),
            _ if t.len() > HOLDOUT_NAME_MAX => Err(format!(
                "'{t}': expected none, all or an EMG channel name of at most {HOLDOUT_NAME_MAX} bytes"
            )),
            _ => {
                let mut name = [0u8; HOLDOUT_NAME_MAX];
                name[..t.len()].copy_from_slice(t.as_bytes());
                Ok(EmgHoldout::Channel {
                    len: t.len() as u8,
                    name,
                })
            }
        }
    }
    /// The held-out channel's name, when one is named.
    pub fn channel(&self) -> Option<&str> {
        match self {
            EmgHoldout::Channel { len, name } => std::str::from_utf8(&name[..*len as usize]).ok(),
            _ => None,
        }
    }
    /// As written in settings: `none`, `all` or the name.
    pub fn text(&self) -> &str {
        match self {
            EmgHoldout::None => "none",
            EmgHoldout::All => "all",
            EmgHoldout::Channel { .. } => self.channel().unwrap_or(""),
        }
    }
}

impl std::fmt::Debug for EmgHoldout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "EmgHoldout({})", self.text())
    }
}

impl Serialize for EmgHoldout {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.text())
    }
}

impl<'de> Deserialize<'de> for EmgHoldout {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        EmgHoldout::parse(&text).map_err(serde::de::Error::custom)
    }
}

/// The ankle DOFs of the muscle problem.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AnkleDofs {
    /// Dorsiflexion only: the inversion and axial-rotation moments of the thesis' spherical
    /// ankle are carried by the joint (reported as `joint_*_nm`), as in gait2392 where the
    /// foot turns about the ankle and subtalar axes only and OpenSim's static optimization
    /// on subject01 runs with the subtalar joint locked. Default.
    #[default]
    Sagittal,
    /// All three (the thesis): the muscles, or the reserves, must make every ankle moment.
    All,
}

impl Default for SoSettings {
    fn default() -> Self {
        SoSettings {
            cost: CostChoice::Sinmf,
            reserves: true,
            reserve_weight: 10.0,
            reserve_threshold_nm: 1.0,
            reference_force_n: 1000.0,
            cubic_cone: CubicCone::Power,
            tolerance: 1e-9,
            max_iterations: 200,
            ankle_dofs: AnkleDofs::Sagittal,
            sinmf_forces: SinmfForces::Volume,
            solve: SolveMode::Frames,
            cost_variable: CostVariable::Activation,
            activation_time_constant_s: 0.015,
            deactivation_time_constant_s: 0.060,
            periodic: true,
            emg_informed: false,
            emg_weight: 1.0,
            emg_holdout: EmgHoldout::None,
        }
    }
}

impl SoSettings {
    /// The EMG-informed mode is on (`emg_informed`, or channels held out, which validates it).
    pub fn emg_tracking(&self) -> bool {
        self.emg_informed || self.emg_holdout != EmgHoldout::None
    }
    /// The whole cycle is one problem (`solve = cycle`, or the EMG-informed mode, which is one).
    pub fn whole_cycle(&self) -> bool {
        self.solve == SolveMode::Cycle || self.emg_tracking()
    }
    /// Check ranges.
    pub fn validate(&self) -> Result<()> {
        check(
            "optimization.reserve_weight",
            self.reserve_weight > 0.0 && self.reserve_weight <= 1e6,
            "expected a weight in (0, 1e6]",
        )?;
        check(
            "optimization.reserve_threshold_nm",
            self.reserve_threshold_nm >= 0.0 && self.reserve_threshold_nm <= 1e4,
            "expected 0–10000 N·m",
        )?;
        check(
            "optimization.reference_force_n",
            self.reference_force_n > 0.0 && self.reference_force_n <= 1e6,
            "expected a force in (0, 1e6] N",
        )?;
        check(
            "optimization.tolerance",
            self.tolerance > 0.0 && self.tolerance < 1e-3,
            "expected a tolerance in (0, 1e-3)",
        )?;
        check(
            "optimization.max_iterations",
            (1..=10_000).contains(&self.max_iterations),
            "expected 1–10000 iterations",
        )?;
        check(
            "optimization.activation_time_constant_s",
            self.activation_time_constant_s > 0.0 && self.activation_time_constant_s <= 1.0,
            "expected a time constant in (0, 1] s",
        )?;
        check(
            "optimization.deactivation_time_constant_s",
            self.deactivation_time_constant_s >= self.activation_time_constant_s
                && self.deactivation_time_constant_s <= 1.0,
            "expected a time constant in [optimization.activation_time_constant_s, 1] s (deactivation is not faster than activation)",
        )?;
        check(
            "optimization.emg_weight",
            self.emg_weight > 0.0 && self.emg_weight <= 1e6,
            "expected a weight in (0, 1e6]",
        )
    }
}
