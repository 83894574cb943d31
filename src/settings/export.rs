//! `[export]`: the optional outputs of a run.

use serde::{Deserialize, Serialize};

/// Which optional outputs a run writes besides the CSV tables and report.json.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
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
    /// Width (mm) the figures are printed at (85 a journal's single column, 174 its double):
    /// panels reflow into the columns that fit with text of at least 7 pt. Default none:
    /// each figure at its own natural size (stated in the SVG), text 7 pt there.
    pub figure_width_mm: Option<f64>,
}

impl ExportOptions {
    /// Checked: a figure width between 80 (a single panel) and 600 mm.
    pub fn validate(&self) -> std::result::Result<(), String> {
        match self.figure_width_mm {
            Some(w) if !(80.0..=600.0).contains(&w) => Err(format!(
                "export.figure_width_mm = {w}: expected 80–600 mm (85 single column, 174 double)"
            )),
            _ => Ok(()),
        }
    }
}
