//! The muscle stage: Table 5.1 scaled to the subject, then the per-frame geometry over the
//! motion (computed once per motion and muscle paths, see [`super::geometry::analyse_reusing`]).

use super::geometry::{MuscleGeometry, analyse_reusing};
use super::hill::MuscleSettings;
use super::{MuscleTables, scaling};
use crate::context::{Context, Stage};
use crate::error::Result;
use crate::kinematics::Motion;
use crate::warning::{Code, Warning};

/// Scale the muscles and compute (or reuse) their geometry over `motion`.
pub fn stage(
    ctx: &Context,
    motion: &Motion,
    s: &MuscleSettings,
    previous: Option<&MuscleGeometry>,
) -> Result<(MuscleGeometry, Vec<Warning>)> {
    ctx.report(Stage::Muscles, 0, motion.frames.len(), "scaling muscles");
    let model = &motion.calibrated.model;
    let mut tables = MuscleTables::load_paths(&model.tables, s.paths)?;
    if s.legs == super::hill::Legs::Both {
        tables = tables.with_left_leg(&model.tables)?;
    }
    let modenese = s.calibration == super::hill::Calibration::Modenese && s.paths == super::PathModel::Gait2392;
    let mut warnings = Vec::new();
    let set = if modenese {
        // Size scaling (Eq. 5.16 without adjustment), then the range-of-motion fit.
        let mut set = scaling::scale(&tables, model, (0.0, f64::INFINITY))?;
        let fits = super::calibration::calibrate(&mut set, model)?;
        let unfitted: Vec<&str> = set
            .muscles
            .iter()
            .zip(&fits)
            .filter(|(_, f)| !f.fitted)
            .map(|(m, _)| m.key.as_str())
            .collect();
        set.warnings = set
            .muscles
            .iter()
            .zip(&fits)
            .map(|(m, f)| {
                format!(
                    "{}: L0 {:.4} m, LT {:.4} m fitted to gait2392's fibre lengths at {} postures (RMS {:.3} L0){}",
                    m.key,
                    m.l0_m,
                    m.lt_m,
                    f.postures,
                    f.rms_l0,
                    if f.fitted {
                        ""
                    } else {
                        "; not determined, size-scaled values kept"
                    }
                )
            })
            .collect();
        if !unfitted.is_empty() {
            warnings.push(Warning::new(
                Stage::Muscles,
                Code::TendonAdjusted,
                format!(
                    "muscles: {} muscle(s) could not be calibrated on gait2392's range of motion and keep their size-scaled L0 and LT ({})",
                    unfitted.len(),
                    unfitted.join(", ")
                ),
            ));
        }
        set
    } else {
        scaling::scale(&tables, model, s.standing_fibre_range)?
    };
    let adjusted: Vec<&str> = set
        .muscles
        .iter()
        .filter(|m| m.tendon_adjusted)
        .map(|m| m.key.as_str())
        .collect();
    if !adjusted.is_empty() {
        warnings.push(Warning::new(
            Stage::Muscles,
            Code::TendonAdjusted,
            format!(
                "muscles: {} tendon length(s) adjusted so the standing fibre length lies in {:.2}–{:.2} L0 ({}); see report.json muscles.scaling",
                adjusted.len(),
                s.standing_fibre_range.0,
                s.standing_fibre_range.1,
                adjusted.join(", ")
            ),
        ));
    }
    let mut prog =
        |done: usize, total: usize| ctx.tick(Stage::Muscles, done, total, 20, "muscle paths and moment arms");
    let geo = analyse_reusing(motion, set, previous, &mut prog)?;
    Ok((geo, warnings))
}
