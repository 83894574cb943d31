//! Warnings as values: the stage that found it, a stable code a script can match, and the
//! message a researcher reads. report.json keeps `warnings` as the list of messages and adds
//! `warnings_detail` ({stage, code, message}) beside it.

use serde::Serialize;

/// Pipeline stages, in order (also the `stage` of a warning).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    Signal,
    Protocol,
    Kinematics,
    Dynamics,
    Muscles,
    Optimization,
}

impl Stage {
    /// Human name.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Signal => "filtering",
            Stage::Protocol => "marker protocol",
            Stage::Kinematics => "kinematics",
            Stage::Dynamics => "inverse dynamics",
            Stage::Muscles => "muscle geometry",
            Stage::Optimization => "static optimization",
        }
    }
}

/// What a warning is about (serialised in snake_case; codes are never renamed).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Code {
    /// A run of marker frames too short to filter was left out.
    MarkerRunTooShort,
    /// The trial has no force data.
    NoForceData,
    /// No foot markers: plates cannot be assigned by the centre of pressure.
    NoFootMarkers,
    /// A plate contact could not be given to a foot.
    ContactUnassigned,
    /// A plate contact carries a flag (foot partly off the plate, both feet, ...).
    ContactFlagged,
    /// The requested cycle could not be used, or a substitute was chosen.
    CycleSubstituted,
    /// No cycle could be found.
    NoCycle,
    /// No marker protocol: only the signal stage ran.
    NoProtocol,
    /// Markers the protocol needs are missing (dynamic or static trial).
    MissingMarkers,
    /// The protocol needs a static trial that the manifest does not name.
    StaticTrialMissing,
    /// A cluster landmark could not be calibrated or rebuilt.
    ClusterLandmark,
    /// A joint centre or axis found from the clusters' motion over the walk (how, or why not).
    FunctionalJoint,
    /// A landmark rebuilt from its cluster lies far from the same marker measured directly.
    ClusterMoved,
    /// A segment without markers was locked to its parent.
    SegmentLocked,
    /// The knee-axis correction had to turn a thigh frame far.
    KneeAxisRotation,
    /// Inverse dynamics skipped: no force data.
    DynamicsSkipped,
    /// The independent-segment (Plug-in Gait) model not computed: the protocol does not
    /// define the leg segments from markers.
    SegmentsSkipped,
    /// A Plug-in Gait constant the capture gives is not the one its vendor outputs were
    /// made with (read back from the vendor's segment axes).
    VendorConstants,
    /// Large residual force on the base: a foot on the ground off the plates?
    LargeBaseResidual,
    /// Tendon slack lengths adjusted so the standing fibre length is physiological.
    TendonAdjusted,
    /// Static optimization: infeasible or failed frames.
    OptimizationFailedFrames,
    /// Static optimization: frames that needed reserve torques.
    ReservesNeeded,
    /// Static optimization skipped: no inverse dynamics.
    OptimizationSkipped,
    /// Compliant tendons: the fixed point over the cycle did not settle.
    TendonNotConverged,
    /// The whole-cycle solve did less than asked: no solution (the frames solved one by
    /// one), rigid tendons instead of compliant ones, or no EMG to track.
    CycleSolveFallback,
    /// The whole-cycle passes (excitation cost, EMG tracking) stopped at their limit with
    /// the rate signs still changing: the last pass is reported.
    CycleNotSettled,
    /// A leg with muscles in stance off the force plates: its ground reaction is missing.
    UnmeasuredStance,
    /// Muscle volumes (and so F0) from a stature estimated from the legs: no height given.
    StatureEstimated,
    /// A marker jump inside the analysed frames: the kinematics step there, and the
    /// kinetics of the frames around it are not physical.
    KineticsAtJump,
    /// The vendor's model outputs could not be mapped (data/vendor tables).
    VendorMapping,
    /// A joint centre far from the one the capture software stored in the file.
    VendorJointCentre,
    /// A subject measurement not given was measured on the static trial.
    SubjectMeasured,
    /// A subject value no source gave was estimated, or a default assumed.
    SubjectAssumed,
    /// A joint angle's median over the analysed cycle lies outside what gait allows
    /// (data/qa/angle_ranges.csv): a segment frame is wrong.
    ImplausibleAngle,
    /// A marker lies far from the fitted model: misplaced, mislabelled, or its segment's
    /// frame is wrong.
    MarkerOffModel,
    /// Frames whose constraint solve failed were solved again or left out.
    FramesExcluded,
    /// The EMG recording could not be used (too short, a mapping to an unknown muscle).
    EmgRefused,
    /// An EMG channel has no same-named channel in the MVC trial(s): normalised to its peak.
    EmgNoMvc,
}

/// One warning of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Warning {
    pub stage: Stage,
    pub code: Code,
    pub message: String,
}

impl Warning {
    /// A warning of `stage`.
    pub fn new(stage: Stage, code: Code, message: impl Into<String>) -> Warning {
        Warning {
            stage,
            code,
            message: message.into(),
        }
    }
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

/// The messages of a list of warnings (report.json `warnings`, `check`).
pub(crate) fn messages(w: &[Warning]) -> Vec<String> {
    w.iter().map(|w| w.message.clone()).collect()
}
