//! Every setting of a run in one place: each section's struct with its documented defaults
//! and its `validate()` (errors name the setting by its TOML path, e.g.
//! `signal.marker_cutoff_hz`), the presets as a type, and the layered merge that makes the
//! effective settings — defaults → manifest `[settings]` → a settings file → command-line
//! flags → TUI edits — recording where each value came from ([`layers`]). The catalogue of
//! settings offered as flags and in the TUI is [`catalog`].
//!
//! Bottom layer: imports only `error` and `cutoff`.

pub mod catalog;
mod emg;
mod export;
mod kinematics;
pub mod layers;
mod muscles;
mod optimization;
mod signal;

pub use emg::{EmgSettings, MAX_ELECTROMECHANICAL_DELAY_S, ModelFilter, OnsetMethod};
pub use export::ExportOptions;
pub use kinematics::{DynamicsSettings, KinematicsSettings, KneeModel, ModelChoice, SegmentConstants, SegmentMarkers};
pub use layers::{Effective, Layer, Layers, Origin, Source};
pub use muscles::{Calibration, Curves, Legs, MuscleSettings, PathModel, Strength, Tendon};
pub use optimization::{
    AnkleDofs, CostChoice, CostVariable, CubicCone, EmgHoldout, HOLDOUT_NAME_MAX, SinmfForces, SoSettings, SolveMode,
};
pub use signal::{CutoffConvention, QaSettings, SignalSettings};

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Everything that controls a run (saved beside every result as report.json `settings`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Settings {
    pub signal: SignalSettings,
    pub kinematics: KinematicsSettings,
    pub dynamics: DynamicsSettings,
    pub muscles: MuscleSettings,
    pub optimization: SoSettings,
    /// EMG processing (when the trial has EMG).
    pub emg: EmgSettings,
    /// The analysed cycle: empty = the best stride found (the manifest's `[cycle]` is a
    /// layer like any other).
    pub cycle: CycleRequest,
    /// Optional outputs of a run besides the CSV tables and report.json.
    pub export: ExportOptions,
}

impl Settings {
    /// Check every section's ranges.
    pub fn validate(&self) -> Result<()> {
        self.signal.validate()?;
        self.kinematics.validate()?;
        self.muscles.validate()?;
        self.optimization.validate()?;
        self.emg.validate()?;
        self.export
            .validate()
            .map_err(|m| crate::error::Error::setting("export.figure_width_mm", m))?;
        self.cycle.validate()
    }
    /// The settings every stage before the muscles depends on: results computed with the
    /// same upstream settings share their signal, kinematics and dynamics.
    pub fn upstream(&self) -> Upstream {
        Upstream {
            signal: self.signal,
            kinematics: self.kinematics,
            dynamics: self.dynamics,
            cycle: self.cycle,
        }
    }
}

/// The part of [`Settings`] that the muscle and optimization stages do not read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Upstream {
    pub signal: SignalSettings,
    pub kinematics: KinematicsSettings,
    pub dynamics: DynamicsSettings,
    pub cycle: CycleRequest,
}

/// The analysed cycle as requested (`[cycle]`): both bounds; or a stride by its label as
/// `check` lists it (`label = "L2"`); or a side (`side = "left"`: that foot's best stride);
/// or nothing (the best stride, the right first).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CycleRequest {
    /// Start of the analysed window (s, on the recording's clock).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start_s: Option<f64>,
    /// End of the analysed window (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub end_s: Option<f64>,
    /// The foot whose best stride is analysed (`muscles.legs = auto` then models its leg).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub side: Option<CycleSide>,
    /// One stride by its label (`R1`, `L2`, … per foot in time order, as `check` lists them).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub label: Option<CycleLabel>,
}

/// A foot, as `[cycle] side` names it.
/// The shortest analysed window a `[cycle]` may give (s).
pub const MIN_CYCLE_S: f64 = 0.1;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CycleSide {
    Right,
    Left,
}

/// A stride's label: its foot's letter and its number (`L2`: the left foot's second).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct CycleLabel {
    pub side: CycleSide,
    /// 1, 2, … per foot in time order.
    pub index: u32,
}

impl std::fmt::Display for CycleLabel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let letter = match self.side {
            CycleSide::Right => 'R',
            CycleSide::Left => 'L',
        };
        write!(f, "{letter}{}", self.index)
    }
}

impl TryFrom<String> for CycleLabel {
    type Error = String;
    fn try_from(s: String) -> std::result::Result<CycleLabel, String> {
        let t = s.trim();
        let bad = || format!("'{s}': expected a stride's label, R or L and its number (R1, L2, …)");
        let mut chars = t.chars();
        let side = match chars.next().map(|c| c.to_ascii_uppercase()) {
            Some('R') => CycleSide::Right,
            Some('L') => CycleSide::Left,
            _ => return Err(bad()),
        };
        let index: u32 = chars.as_str().parse().map_err(|_| bad())?;
        if index == 0 {
            return Err(bad());
        }
        Ok(CycleLabel { side, index })
    }
}

impl From<CycleLabel> for String {
    fn from(l: CycleLabel) -> String {
        l.to_string()
    }
}

impl CycleRequest {
    /// Both bounds finite, start ≥ 0 and before the end; or neither. A window, a label and
    /// a side do not mix (a label's side must be the side given).
    pub fn validate(&self) -> Result<()> {
        if let Some(l) = self.label {
            check(
                "cycle.label",
                self.start_s.is_none() && self.end_s.is_none(),
                "a stride's label and a window (start_s, end_s) do not mix: give one",
            )?;
            check(
                "cycle.label",
                self.side.is_none_or(|s| s == l.side),
                &format!("{l} is not a stride of cycle.side"),
            )?;
        }
        if self.side.is_some() {
            check(
                "cycle.side",
                self.start_s.is_none() && self.end_s.is_none(),
                "a side and a window (start_s, end_s) do not mix: give one",
            )?;
        }
        match (self.start_s, self.end_s) {
            (None, None) => Ok(()),
            (Some(a), Some(b)) => {
                check("cycle.start_s", a.is_finite() && a >= 0.0, "expected a time ≥ 0 s")?;
                check(
                    "cycle.end_s",
                    b.is_finite() && b > a,
                    &format!("expected a time after cycle.start_s ({a} s)"),
                )?;
                // Shorter than any stance: a typing slip, not a cycle.
                check(
                    "cycle.end_s",
                    b - a >= MIN_CYCLE_S,
                    &format!(
                        "{b} s: the window from {a} s is shorter than {MIN_CYCLE_S} s — a stance or stride lasts longer"
                    ),
                )
            }
            (Some(_), None) => Err(Error::setting(
                "cycle.end_s",
                "missing: give both start_s and end_s, or neither",
            )),
            (None, Some(_)) => Err(Error::setting(
                "cycle.start_s",
                "missing: give both start_s and end_s, or neither",
            )),
        }
    }
    /// Nothing asked: the best stride is found.
    pub fn is_auto(&self) -> bool {
        self.start_s.is_none() && self.end_s.is_none() && self.side.is_none() && self.label.is_none()
    }
}

/// A named set of muscle-model values switched together.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// gait2392 paths and parameters, Thelen curves, bounded calibration, MRI strengths,
    /// sagittal ankle, sliding knees, SINMF of activations, rigid tendons: the defaults.
    Gait2392,
    /// The thesis' model: Table 5.1 paths, Kaplan curves, standing calibration, the
    /// reference F0, every ankle DOF, hinge knees, SINMF of absolute forces.
    Thesis,
    /// The muscle model of OpenSim Moco's MocoInverse walking example (Dembia et al. 2020,
    /// example3DWalking): gait2392 paths and parameters, De Groote (2016) curves with the
    /// active force–length curve 1.5 times wider, no passive fibre forces, rigid tendons.
    /// With `--solve cycle --set optimization.cost_variable=excitation` it is their
    /// problem: squared excitations over the cycle with activation dynamics.
    Mocoinverse,
}

impl Preset {
    /// Every preset, in the order the TUI cycles them.
    pub const ALL: [Preset; 3] = [Preset::Gait2392, Preset::Thesis, Preset::Mocoinverse];
    /// The name written in files and on the command line.
    pub fn key(self) -> &'static str {
        match self {
            Preset::Gait2392 => "gait2392",
            Preset::Thesis => "thesis",
            Preset::Mocoinverse => "mocoinverse",
        }
    }
    /// The preset named `s`.
    pub fn parse(s: &str) -> Result<Preset> {
        Preset::ALL
            .into_iter()
            .find(|p| p.key() == s.trim())
            .ok_or_else(|| Error::setting("preset", format!("'{s}': expected gait2392, thesis or mocoinverse")))
    }
    /// Set this preset's values in `s`.
    pub fn apply(self, s: &mut Settings) {
        let d = Settings::default();
        let (m, o, k) = (&mut s.muscles, &mut s.optimization, &mut s.kinematics);
        match self {
            Preset::Gait2392 => {
                m.paths = d.muscles.paths;
                m.curves = d.muscles.curves;
                m.active_width_scale = d.muscles.active_width_scale;
                m.passive = d.muscles.passive;
                m.calibration = d.muscles.calibration;
                m.strength = d.muscles.strength;
                m.tendon = d.muscles.tendon;
                o.ankle_dofs = d.optimization.ankle_dofs;
                o.sinmf_forces = d.optimization.sinmf_forces;
                k.knee = d.kinematics.knee;
            }
            Preset::Thesis => {
                m.paths = PathModel::Thesis;
                m.curves = Curves::Kaplan;
                m.calibration = Calibration::Standing;
                m.strength = Strength::None;
                m.tendon = Tendon::Rigid;
                m.active_width_scale = d.muscles.active_width_scale;
                m.passive = d.muscles.passive;
                o.ankle_dofs = AnkleDofs::All;
                o.sinmf_forces = SinmfForces::Absolute;
                k.knee = KneeModel::Hinge;
            }
            Preset::Mocoinverse => {
                Preset::Gait2392.apply(s);
                s.muscles.curves = Curves::Degroote2016;
                s.muscles.active_width_scale = 1.5;
                s.muscles.passive = false;
                // MocoInverse's effort: every excitation alike.
                s.optimization.sinmf_forces = SinmfForces::Activation;
            }
        }
    }
    /// The settings paths a preset sets (what [`Preset::apply`] writes).
    pub const PATHS: [&'static str; 10] = [
        "muscles.paths",
        "muscles.curves",
        "muscles.active_width_scale",
        "muscles.passive",
        "muscles.calibration",
        "muscles.strength",
        "muscles.tendon",
        "optimization.ankle_dofs",
        "optimization.sinmf_forces",
        "kinematics.knee",
    ];
    /// The preset whose values `s` has, if any (otherwise the model is "custom").
    pub fn of(s: &Settings) -> Option<Preset> {
        Preset::ALL.into_iter().find(|p| {
            let mut t = s.clone();
            p.apply(&mut t);
            t == *s
        })
    }
}

/// `Err(Error::setting(name, expected))` unless `ok`.
pub(crate) fn check(name: &str, ok: bool, expected: &str) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(Error::setting(name, expected))
    }
}

/// A cut-off above 0 and finite, below the Nyquist frequency of `rate_hz` when given.
pub(crate) fn check_cutoff(name: &str, cutoff_hz: Option<f64>, rate_hz: Option<f64>) -> Result<()> {
    let Some(c) = cutoff_hz else { return Ok(()) };
    match rate_hz {
        Some(rate) if rate > 0.0 => check(
            name,
            c > 0.0 && c < rate / 2.0,
            &format!(
                "{c} Hz: expected 0–{} Hz (below the Nyquist frequency of the {rate} Hz recording), or none",
                rate / 2.0
            ),
        ),
        _ => check(
            name,
            c > 0.0 && c.is_finite(),
            &format!("{c} Hz: expected a cut-off above 0 Hz, or none"),
        ),
    }
}
