//! `[export]`: the optional outputs of a run.

use serde::{Deserialize, Serialize};

/// Which optional outputs a run writes besides the CSV tables and report.json.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExportOptions {
    /// figures/*.svg. Default off.
    pub svg: bool,
    /// <trial>.saga (docs/saga-format.md). Default off.
    pub saga: bool,
    /// OpenSim .sto/.mot tables, model_points.trc and OpenSim's inputs. Default off.
    pub sto: bool,
    /// <trial>.c3d: the capture with gaitlab's results as Plug-in Gait outputs. Default off.
    pub c3d: bool,
}
