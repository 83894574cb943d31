//! The muscle stage: Table 5.1 scaled to the subject, then the per-frame geometry over the
//! motion (computed once per motion and muscle paths, see [`super::geometry::analyse_reusing`]).

use super::geometry::{MuscleGeometry, analyse_reusing};
use super::hill::MuscleSettings;
use super::{MuscleTables, scaling};
use crate::context::{Context, Stage};
use crate::error::Result;
use crate::kinematics::Motion;
use crate::warning::{Code, Warning};

#[derive(serde::Deserialize)]
struct ReferenceRow {
    paths: super::PathModel,
    reference_mass_kg: f64,
}

/// The mass of the subject the muscle table describes (data/model/muscle_reference.csv).
fn reference_mass_kg(paths: super::PathModel) -> Result<f64> {
    let rows: Vec<ReferenceRow> = crate::model::read_csv("model/muscle_reference.csv")?;
    rows.iter()
        .find(|r| r.paths == paths)
        .map(|r| r.reference_mass_kg)
        .filter(|m| *m > 0.0)
        .ok_or_else(|| {
            crate::error::Error::Numerical(format!(
                "data/model/muscle_reference.csv: no positive reference_mass_kg for paths '{paths:?}'"
            ))
        })
}

/// F0 factor for a subject of `mass_kg`: geometric similarity, (m / m_ref)^(2/3).
pub fn strength_factor(mass_kg: f64, paths: super::PathModel) -> Result<f64> {
    Ok(geometric_similarity(mass_kg, reference_mass_kg(paths)?))
}

fn geometric_similarity(mass_kg: f64, reference_kg: f64) -> f64 {
    (mass_kg / reference_kg).powf(2.0 / 3.0)
}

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
    match s.legs {
        super::hill::Legs::Right => {}
        super::hill::Legs::Both => tables = tables.with_left_leg(&model.tables)?,
        super::hill::Legs::Left => {
            tables = tables.with_left_leg(&model.tables)?;
            tables.muscles.retain(|m| m.key.ends_with("_l"));
        }
    }
    use super::hill::Calibration;
    let modenese =
        matches!(s.calibration, Calibration::Modenese | Calibration::Bounded) && s.paths == super::PathModel::Gait2392;
    let mut warnings = Vec::new();
    let mut set = if modenese {
        // Size scaling (Eq. 5.16 without adjustment), then the range-of-motion fit.
        let mut set = scaling::scale(&tables, model, (0.0, f64::INFINITY))?;
        let fits = super::calibration::calibrate(&mut set, model)?;
        let bounds = if s.calibration == Calibration::Bounded {
            super::calibration::bound_to_walking(&mut set, model, s.walking_fibre_band)?
        } else {
            Vec::new()
        };
        let unfitted: Vec<&str> = set
            .muscles
            .iter()
            .zip(&fits)
            .filter(|(_, f)| !f.fitted)
            .map(|(m, _)| m.key.as_str())
            .collect();
        let (lo, hi) = s.walking_fibre_band;
        set.warnings = set
            .muscles
            .iter()
            .zip(&fits)
            .enumerate()
            .map(|(i, (m, f))| {
                let bound = match bounds.get(i) {
                    Some(b) => match b.change {
                        Some(what) => format!(
                            "; over the walking range ({} postures) its fibres spanned {:.2}–{:.2} L0, outside {lo}–{hi}: {what} changed, now {:.2}–{:.2} L0",
                            b.postures, b.before.0, b.before.1, b.after.0, b.after.1
                        ),
                        None => format!("; {:.2}–{:.2} L0 over the walking range", b.before.0, b.before.1),
                    },
                    None => String::new(),
                };
                format!(
                    "{}: L0 {:.4} m, LT {:.4} m fitted to gait2392's fibre lengths at {} postures (RMS {:.3} L0){}{bound}",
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
    if s.strength == super::hill::Strength::Mass {
        let reference_kg = reference_mass_kg(s.paths)?;
        let factor = geometric_similarity(model.mass(), reference_kg);
        for m in &mut set.muscles {
            m.f0_n *= factor;
        }
        set.strength_factor = factor;
        set.warnings.push(format!(
            "strength: every F0 × {factor:.3} = ({:.1} kg / the reference model's {reference_kg:.2} kg)^(2/3)",
            model.mass()
        ));
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Geometric similarity: 1 at the reference mass, (2)^(2/3) at twice it.
    #[test]
    fn strength_follows_mass_to_the_two_thirds() {
        let p = crate::muscle::PathModel::Gait2392;
        assert!((strength_factor(75.1646, p).unwrap() - 1.0).abs() < 1e-12);
        assert!((strength_factor(2.0 * 75.1646, p).unwrap() - 2f64.powf(2.0 / 3.0)).abs() < 1e-12);
    }
}
