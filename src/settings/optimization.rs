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
    /// drives the gastrocnemii (short, shortening fibres) to saturation. Default.
    #[default]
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
    /// Cone form of the cubic cost. Default power cones.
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
            sinmf_forces: SinmfForces::Activation,
        }
    }
}

impl SoSettings {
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
        )
    }
}
