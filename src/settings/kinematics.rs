//! `[kinematics]` and `[dynamics]`.

use super::check;
use crate::error::Result;
use serde::{Deserialize, Serialize};

/// Kinematic-analysis settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KinematicsSettings {
    /// Newton–Raphson tolerance on ‖Φ‖∞ (m, rad). Default 1e-10.
    pub tolerance: f64,
    /// Newton–Raphson iteration limit. Default 25.
    pub max_iterations: usize,
    /// Rank and condition number of Φ_q at every frame (SVD). Default on.
    pub analyze: bool,
    /// Take the static trial's pose as the neutral posture of knees and ankles. Default on.
    pub static_alignment: bool,
    /// Correct each knee's flexion axis for varus–valgus cross-talk (DynaKAD). Default on.
    pub knee_axis_correction: bool,
    /// The knees' centre: `sliding` (gait2392's: the centre moves ≈ 1.4 cm/rad in the thigh
    /// with flexion, which gives the knee muscles gait2392's moment arms; default) or `hinge`
    /// (the thesis' fixed centre).
    pub knee: KneeModel,
    /// Which kinematic–kinetic models run: `both` (default: the thesis' multibody model,
    /// which the muscles use, and Plug-in Gait's independent segments where the protocol
    /// defines its segments from markers), `multibody` or `segments`.
    pub model: ModelChoice,
    /// The data the independent-segment model reads: `auto` (default: as recorded when the
    /// capture carries the vendor's own outputs — Vicon computes them from the markers and
    /// plates as stored — and low-pass filtered otherwise), `raw` (markers as recorded,
    /// plates unfiltered) or `filtered` (as the multibody model).
    pub segment_markers: SegmentMarkers,
    /// The tibial torsion and static foot offsets of the independent segments: `subject`
    /// (default: the subject's values, else those read back from the vendor's segment
    /// axes, else none) or `vendor` (those axes' first, where the capture stores them: to
    /// reproduce a vendor's outputs made with subject values the file no longer holds).
    pub segment_constants: SegmentConstants,
}

impl Default for KinematicsSettings {
    fn default() -> Self {
        KinematicsSettings {
            tolerance: 1e-10,
            max_iterations: 25,
            analyze: true,
            static_alignment: true,
            knee_axis_correction: true,
            knee: KneeModel::Sliding,
            model: ModelChoice::Both,
            segment_markers: SegmentMarkers::Auto,
            segment_constants: SegmentConstants::Subject,
        }
    }
}

impl KinematicsSettings {
    /// Check ranges.
    pub fn validate(&self) -> Result<()> {
        check(
            "kinematics.tolerance",
            self.tolerance > 0.0 && self.tolerance <= 1e-3,
            "expected a tolerance in (0, 1e-3] (m, rad)",
        )?;
        check(
            "kinematics.max_iterations",
            (1..=1000).contains(&self.max_iterations),
            "expected 1–1000 iterations",
        )
    }
}

/// The knee joint's centre.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KneeModel {
    /// gait2392's sliding centre (data/model/knee_slide_gait2392.csv). Default.
    #[default]
    Sliding,
    /// A fixed centre (the thesis).
    Hinge,
}

/// The kinematic–kinetic models a run computes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelChoice {
    /// The thesis' constrained multibody model and, where the protocol allows, the
    /// independent segments beside it. Default.
    #[default]
    Both,
    /// The thesis' multibody model alone.
    Multibody,
    /// Independent segments alone (Plug-in Gait / CGM1): no muscles, which need the
    /// multibody model's consistent motion.
    Segments,
}

impl ModelChoice {
    /// The multibody model runs.
    pub fn multibody(self) -> bool {
        self != ModelChoice::Segments
    }
    /// The independent-segment model runs (where the protocol allows).
    pub fn segments(self) -> bool {
        self != ModelChoice::Multibody
    }
}

/// The marker data of the independent-segment model.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SegmentMarkers {
    /// `raw` when the capture carries the vendor's outputs, else `filtered`. Default.
    #[default]
    Auto,
    /// The markers as recorded (gaps stay gaps).
    Raw,
    /// Gap-filled and low-pass filtered as for the multibody model.
    Filtered,
}

/// Where the independent segments take Plug-in Gait's subject constants from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SegmentConstants {
    /// The subject's, else the vendor's axes', else none. Default.
    #[default]
    Subject,
    /// The vendor's axes' where the capture stores them, else the subject's.
    Vendor,
}

/// Inverse-dynamics settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DynamicsSettings {
    /// Apply the free moment of the ground reaction (the thesis omits it). Default on.
    pub free_moment: bool,
}

impl Default for DynamicsSettings {
    fn default() -> Self {
        DynamicsSettings { free_moment: true }
    }
}
