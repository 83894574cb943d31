//! Optimization stages: the static optimization of the right-leg muscles.

pub mod static_opt;

pub use static_opt::{Cost, CostChoice, CubicCone, SoFrame, SoResult, SoSettings, SoStatus};
