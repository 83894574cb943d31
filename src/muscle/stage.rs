//! The muscle stage: Table 5.1 scaled to the subject, then the per-frame geometry over the
//! motion (computed once per motion and muscle paths, see [`super::geometry::analyse_reusing`]).

use super::geometry::{MuscleGeometry, analyse_reusing};
use super::hill::MuscleSettings;
use super::{MuscleTables, scaling};
use crate::context::{Context, Stage};
use crate::error::Result;
use crate::kinematics::Motion;
use crate::muscle::MuscleSet;
use crate::warning::{Code, Warning};

#[derive(serde::Deserialize)]
struct ReferenceRow {
    paths: super::PathModel,
    reference_mass_kg: f64,
}

/// The mass of the subject the muscle table describes (data/model/muscle_reference.csv).
fn reference_mass_kg(files: &crate::data::Files, paths: super::PathModel) -> Result<f64> {
    let rows: Vec<ReferenceRow> = crate::model::read_csv(files, "model/muscle_reference.csv")?;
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
pub fn strength_factor(files: &crate::data::Files, mass_kg: f64, paths: super::PathModel) -> Result<f64> {
    Ok(geometric_similarity(mass_kg, reference_mass_kg(files, paths)?))
}

fn geometric_similarity(mass_kg: f64, reference_kg: f64) -> f64 {
    (mass_kg / reference_kg).powf(2.0 / 3.0)
}

#[derive(serde::Deserialize)]
struct VolumeGroupRow {
    group: String,
    volume_slope: f64,
    volume_intercept_cm3: f64,
    /// Space-separated muscle keys of the model in the group.
    muscles: String,
}

#[derive(serde::Deserialize)]
struct VolumeTotalRow {
    slope_cm3_per_kg_m: f64,
    intercept_cm3: f64,
    regression_from_cm3: f64,
}

/// The subject's stature (m): the declared height, else the reference stature times the
/// legs' mean length factor (thighs and shanks, which the muscles span), and whether it was
/// estimated.
pub(crate) fn stature_m(model: &crate::model::ScaledModel) -> (f64, bool) {
    if let Some(h) = model.height_m {
        return (h, false);
    }
    let legs: Vec<f64> = model
        .bodies
        .iter()
        .filter(|b| matches!(b.key.as_str(), "r_thigh" | "l_thigh" | "r_shank" | "l_shank"))
        .map(|b| b.length_factor)
        .collect();
    let factor = if legs.is_empty() {
        1.0
    } else {
        legs.iter().sum::<f64>() / legs.len() as f64
    };
    (crate::kinematics::REFERENCE_HEIGHT_M * factor, true)
}

/// The total muscle volume of one leg (cm³) for `mass_kg` and `height_m` (Handsfield 2014)
/// and the volume from which the per-muscle regressions apply.
pub(crate) fn total_muscle_volume_cm3(files: &crate::data::Files, mass_kg: f64, height_m: f64) -> Result<(f64, f64)> {
    let total_rows: Vec<VolumeTotalRow> = crate::model::read_csv(files, "model/muscle_volume_total.csv")?;
    let total = total_rows
        .first()
        .ok_or_else(|| crate::error::Error::Numerical("data/model/muscle_volume_total.csv: no row".into()))?;
    Ok((
        total.slope_cm3_per_kg_m * mass_kg * height_m + total.intercept_cm3,
        total.regression_from_cm3,
    ))
}

/// Muscle volumes (cm³) of a subject whose leg has `total` = (muscle volume, the volume the
/// regressions apply from) ([`total_muscle_volume_cm3`]) for the muscles
/// `(key, reference F0 N, reference L0 m)` (keys of the left leg end in `_l`): Handsfield
/// et al. (2014)'s regression per muscle group, the group's volume shared in proportion to
/// the reference volumes F0·L0. Below the regressions' range (a child) every muscle keeps
/// its share of the total at the range's lower end. None for a muscle in no group.
pub(crate) fn muscle_volumes_cm3(
    files: &crate::data::Files,
    total: (f64, f64),
    muscles: &[(&str, f64, f64)],
) -> Result<Vec<Option<f64>>> {
    let (total_cm3, regression_from_cm3) = total;
    let groups: Vec<VolumeGroupRow> = crate::model::read_csv(files, "model/muscle_volumes.csv")?;
    let base = |k: &str| k.strip_suffix("_l").unwrap_or(k).to_string();
    let group_of = |k: &str| {
        let b = base(k);
        groups.iter().position(|g| g.muscles.split_whitespace().any(|m| m == b))
    };
    // Reference volume of each group, per side.
    let side = |k: &str| k.ends_with("_l");
    let mut out = Vec::with_capacity(muscles.len());
    for &(key, f0, l0) in muscles {
        let Some(gi) = group_of(key) else {
            out.push(None);
            continue;
        };
        let g = &groups[gi];
        let group_reference: f64 = muscles
            .iter()
            .filter(|(k, _, _)| side(k) == side(key) && group_of(k) == Some(gi))
            .map(|(_, f, l)| f * l)
            .sum();
        let within = total_cm3.max(regression_from_cm3);
        let volume = (g.volume_slope * within + g.volume_intercept_cm3) * total_cm3 / within;
        if !(volume > 0.0 && group_reference > 0.0) {
            return Err(crate::error::Error::Numerical(format!(
                "muscle volume of group {} is {volume:.1} cm³ for a leg of {total_cm3:.0} cm³ (data/model/muscle_volumes.csv)",
                g.group
            )));
        }
        out.push(Some(volume * f0 * l0 / group_reference));
    }
    Ok(out)
}

/// Scale the muscles and compute (or reuse) their geometry over `motion`.
pub fn stage(
    ctx: &Context,
    motion: &Motion,
    s: &MuscleSettings,
    previous: Option<&MuscleGeometry>,
) -> Result<MuscleGeometry> {
    ctx.report(Stage::Muscles, 0, motion.frames.len(), "scaling muscles");
    let model = &motion.calibrated.model;
    let mut tables = MuscleTables::load_paths(&model.tables, s.paths)?;
    match s.legs {
        // Auto is resolved by the pipeline from the analysed stride; alone, the right leg.
        super::hill::Legs::Right | super::hill::Legs::Auto => {}
        super::hill::Legs::Both => tables = tables.with_left_leg(&model.tables)?,
        super::hill::Legs::Left => {
            tables = tables.with_left_leg(&model.tables)?;
            tables.muscles.retain(|m| m.key.ends_with("_l"));
        }
    }
    use super::hill::Calibration;
    let modenese =
        matches!(s.calibration, Calibration::Modenese | Calibration::Bounded) && s.paths == super::PathModel::Gait2392;
    let mut set = if modenese {
        calibrated(ctx, &tables, model, s)?
    } else {
        scaling::scale(&tables, model, s.standing_fibre_range)?
    };
    match s.strength {
        super::hill::Strength::Volume => volume_strength(ctx, &mut set, &tables, model, s)?,
        super::hill::Strength::Mass => {
            let reference_kg = reference_mass_kg(&model.tables.files, s.paths)?;
            let factor = geometric_similarity(model.mass(), reference_kg);
            for m in &mut set.muscles {
                m.f0_n *= factor;
                m.passive_f0_n *= factor;
            }
            set.strength_factor = factor;
            set.warnings.push(format!(
                "strength: every F0 × {factor:.3} = ({:.1} kg / the reference model's {reference_kg:.2} kg)^(2/3)",
                model.mass()
            ));
        }
        super::hill::Strength::None => {}
    }
    let adjusted: Vec<&str> = set
        .muscles
        .iter()
        .filter(|m| m.tendon_adjusted)
        .map(|m| m.key.as_str())
        .collect();
    if !adjusted.is_empty() {
        ctx.warn(Warning::new(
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
    analyse_reusing(motion, set, previous, &mut prog)
}

/// The muscles size-scaled, then L0 and LT fitted on gait2392's range of motion (Modenese)
/// and, for `bounded`, kept inside the walking fibre band; each muscle's note says how.
fn calibrated(
    ctx: &Context,
    tables: &MuscleTables,
    model: &crate::model::ScaledModel,
    s: &MuscleSettings,
) -> Result<MuscleSet> {
    use super::hill::Calibration;
    // Size scaling (Eq. 5.16 without adjustment), then the range-of-motion fit.
    let mut set = scaling::scale(tables, model, (0.0, f64::INFINITY))?;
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
        ctx.warn(Warning::new(
            Stage::Muscles,
            Code::TendonAdjusted,
            format!(
                "muscles: {} muscle(s) could not be calibrated on gait2392's range of motion and keep their size-scaled L0 and LT ({})",
                unfitted.len(),
                unfitted.join(", ")
            ),
        ));
    }
    Ok(set)
}

/// F0 = σ × volume / L0 from the subject's muscle volumes (Handsfield 2014), the passive
/// curve keeping the reference F0 scaled by mass^(2/3).
fn volume_strength(
    ctx: &Context,
    set: &mut MuscleSet,
    tables: &MuscleTables,
    model: &crate::model::ScaledModel,
    s: &MuscleSettings,
) -> Result<()> {
    let (height_m, estimated) = stature_m(model);
    let reference: Vec<(&str, f64, f64)> = set
        .muscles
        .iter()
        .map(|m| {
            let r = tables.muscles.iter().find(|t| t.key == m.key);
            r.map_or((m.key.as_str(), m.f0_n, m.l0_m), |r| (m.key.as_str(), r.f0_n, r.l0_m))
        })
        .collect();
    let (total_cm3, regression_from_cm3) = total_muscle_volume_cm3(&model.tables.files, model.mass(), height_m)?;
    let volumes = muscle_volumes_cm3(&model.tables.files, (total_cm3, regression_from_cm3), &reference)?;
    let reference_kg = reference_mass_kg(&model.tables.files, s.paths)?;
    let fallback = geometric_similarity(model.mass(), reference_kg);
    let mut ratio = Vec::new();
    let mut ungrouped = Vec::new();
    for (m, v) in set.muscles.iter_mut().zip(&volumes) {
        let before = m.f0_n;
        m.passive_f0_n = before * fallback;
        match v {
            Some(v) => m.f0_n = s.specific_tension_n_per_cm2 * v / (m.l0_m * 100.0),
            None => {
                m.f0_n *= fallback;
                ungrouped.push(m.key.clone());
            }
        }
        ratio.push(m.f0_n / before);
        set.warnings.push(match v {
            Some(v) => format!(
                "{}: F0 {:.0} N = {:.0} N/cm² × {v:.1} cm³ / {:.2} cm (reference F0 {before:.0} N)",
                m.key,
                m.f0_n,
                s.specific_tension_n_per_cm2,
                m.l0_m * 100.0
            ),
            None => format!(
                "{}: F0 {:.0} N = reference {before:.0} N × {fallback:.3} (no volume group)",
                m.key, m.f0_n
            ),
        });
    }
    set.strength_factor = ratio.iter().sum::<f64>() / ratio.len().max(1) as f64;
    set.stature = Some((height_m, estimated));
    if estimated {
        ctx.warn(Warning::new(
            Stage::Muscles,
            Code::StatureEstimated,
            format!(
                "muscles: no subject height; muscle volumes (F0) use {height_m:.3} m, estimated from the legs' length factors — give [subject] height_m or --height"
            ),
        ));
    }
    set.warnings.push(format!(
        "strength: F0 from muscle volumes (Handsfield 2014) for {:.1} kg and {height_m:.3} m{} (one leg's muscles {total_cm3:.0} cm³{}), σ = {} N/cm²: F0 × {:.2}–{:.2} of the reference table (mean {:.2}){}",
        model.mass(),
        if estimated {
            " (height estimated from the legs' length factors: give [subject] height_m)"
        } else {
            ""
        },
        if total_cm3 < regression_from_cm3 {
            format!("; below the {regression_from_cm3:.0} cm³ the regressions were fitted from, each muscle keeps its share there")
        } else {
            String::new()
        },
        s.specific_tension_n_per_cm2,
        ratio.iter().cloned().fold(f64::INFINITY, f64::min),
        ratio.iter().cloned().fold(0.0, f64::max),
        set.strength_factor,
        if ungrouped.is_empty() {
            String::new()
        } else {
            format!(
                "; in no volume group, scaled by mass^(2/3) instead: {}",
                ungrouped.join(", ")
            )
        }
    ));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Geometric similarity: 1 at the reference mass, (2)^(2/3) at twice it.
    #[test]
    fn strength_follows_mass_to_the_two_thirds() {
        let p = crate::muscle::PathModel::Gait2392;
        assert!((strength_factor(&crate::data::Files::embedded(), 75.1646, p).unwrap() - 1.0).abs() < 1e-12);
        assert!(
            (strength_factor(&crate::data::Files::embedded(), 2.0 * 75.1646, p).unwrap() - 2f64.powf(2.0 / 3.0)).abs()
                < 1e-12
        );
    }

    /// The declared height wins; without one, 1.75 m × the legs' mean length factor (the
    /// arms' factors do not count).
    #[test]
    fn stature_is_the_declared_height_or_the_legs_estimate() {
        let tables = crate::model::ModelTables::process().unwrap();
        let factors: Vec<f64> = tables
            .segments
            .iter()
            .map(|s| {
                if s.key.ends_with("_thigh") || s.key.ends_with("_shank") {
                    1.1
                } else {
                    0.5
                }
            })
            .collect();
        let mut model = crate::model::ScaledModel::scaled(tables, &factors, 70.0);
        let (h, estimated) = stature_m(&model);
        assert!(estimated && (h - 1.75 * 1.1).abs() < 1e-12, "{h}");
        model.height_m = Some(1.62);
        assert_eq!(stature_m(&model), (1.62, false));
    }

    /// Handsfield 2014 by hand for 75 kg, 1.70 m: total 47·75·1.7 + 1285 = 7277.5 cm³;
    /// soleus 0.0507·7277.5 + 78.2 = 447.17 cm³; gluteus maximus 0.123·7277.5 − 25.4 =
    /// 869.73 cm³ shared by F0·L0; each leg on its own; an unknown muscle gets none.
    #[test]
    fn muscle_volumes_follow_handsfield_per_group_and_side() {
        let muscles = [
            ("soleus", 3549.0, 0.05),
            ("glut_max_ant", 573.0, 0.142),
            ("glut_max_mid", 819.0, 0.147),
            ("glut_max_post", 552.0, 0.144),
            ("soleus_l", 1000.0, 0.02),
            ("glut_max_mid_l", 819.0, 0.147),
            ("not_a_muscle", 100.0, 0.1),
        ];
        let adult = total_muscle_volume_cm3(&crate::data::Files::embedded(), 75.0, 1.7).unwrap();
        assert!((adult.0 - 7277.5).abs() < 1e-9);
        let v = muscle_volumes_cm3(&crate::data::Files::embedded(), adult, &muscles).unwrap();
        assert!((v[0].unwrap() - 447.1693).abs() < 1e-3, "{v:?}");
        let glut: f64 = v[1..4].iter().map(|x| x.unwrap()).sum();
        assert!((glut - 869.7325).abs() < 1e-3, "{v:?}");
        let share = 819.0 * 0.147 / (573.0 * 0.142 + 819.0 * 0.147 + 552.0 * 0.144);
        assert!((v[2].unwrap() - 869.7325 * share).abs() < 1e-3);
        // The left soleus has the same volume whatever its table F0; the left gluteus
        // maximus's one part takes the whole group.
        assert!((v[4].unwrap() - 447.1693).abs() < 1e-3);
        assert!((v[5].unwrap() - 869.7325).abs() < 1e-3);
        assert!(v[6].is_none());
        // A 20 kg, 1.10 m child: below the regressions' range, shares of the total kept.
        let small = total_muscle_volume_cm3(&crate::data::Files::embedded(), 20.0, 1.1).unwrap();
        let child = muscle_volumes_cm3(&crate::data::Files::embedded(), small, &muscles).unwrap();
        let total = 47.0 * 20.0 * 1.1 + 1285.0;
        let soleus_share = (0.0507 * 4000.0 + 78.2) / 4000.0;
        assert!((child[0].unwrap() - soleus_share * total).abs() < 1e-9, "{child:?}");
        let tfl =
            muscle_volumes_cm3(&crate::data::Files::embedded(), small, &[("tfl", 233.0, 0.095)]).unwrap()[0].unwrap();
        assert!(tfl > 0.005 * total, "tensor fasciae latae keeps its share: {tfl} cm³");
    }
}
