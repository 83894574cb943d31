//! Optimization stages: the muscles of the leg(s) frame by frame (static optimization) or
//! over the whole cycle with activation dynamics; [`stage`] runs the costs asked for.

pub mod cycle;
pub mod report;
pub mod stage;
pub mod static_opt;

pub use cycle::TrackedChannel;
pub use report::CycleReport;
pub use static_opt::{Cost, CostChoice, CubicCone, HoldoutRun, SoFrame, SoResult, SoSettings, SoStatus};
