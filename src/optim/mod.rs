//! Optimization stages: the muscles of the leg(s) frame by frame (static optimization) or
//! over the whole cycle with activation dynamics.

pub mod cycle;
pub mod static_opt;

pub use cycle::{CycleReport, TrackedChannel};
pub use static_opt::{Cost, CostChoice, CubicCone, HoldoutRun, SoFrame, SoResult, SoSettings, SoStatus};
