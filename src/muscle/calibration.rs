//! Musculotendon calibration after Modenese et al. (2016, J Biomech 49:141–148): the optimal
//! fibre and tendon slack lengths of the subject are those that keep the reference model's
//! normalised fibre lengths over a range of motion.
//!
//! The reference is gait2392 itself, evaluated with its own kinematics (sliding knee, oblique
//! ankle axis) by tools/make_gait2392_calibration.py: per muscle, a grid of the coordinates it
//! spans (hip flexion −20…60°, adduction ±15°, rotation ±20°, knee 0…100° flexion, ankle
//! −30…25°) and the rigid-tendon L_m/L0 = λ_k at each posture (data/model/
//! calibration_gait2392.csv). The subject's model is put in the same postures (the thesis
//! joints' Cardan angles equal gait2392's coordinates), its path lengths L_k computed, and
//! L0', LT' solve the linear least squares L_k = L0' √(λ_k² − sin² α0) + LT' (constant
//! thickness pennation). A muscle whose grid does not determine both (the sampled lengths
//! barely vary) or whose solution is not positive keeps the size-scaled values.

use super::{MuscleSet, PathPoint};
use crate::error::{Error, Result};
use crate::math::{Mat3, Vec3};
use crate::model::{ModelTables, ScaledModel};
use crate::multibody::drivers::rotation_zxy;
use serde::Deserialize;

#[derive(Deserialize)]
struct Row {
    key: String,
    hip_flexion: f64,
    hip_adduction: f64,
    hip_rotation: f64,
    knee_angle: f64,
    ankle_angle: f64,
    fibre_length_norm: f64,
}

/// What the calibration did to one muscle.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibrated {
    pub postures: usize,
    /// RMS of the fitted fibre-length residual, in L0 of the subject.
    pub rms_l0: f64,
    /// Whether the least squares was used (else the size-scaled values stand).
    pub fitted: bool,
}

/// Body rotations and origins (pelvis frame) at joint angles `angles[joint]` (Z-X-Y
/// Cardan, rad; joints not listed stay at zero), each joint at `joint_in(j)` = (its position
/// in the proximal body, in the distal body) with the proximal one moved by `slide(j, θ1)`
/// (a sliding knee); bodies below a joint without it are None.
pub fn posed(
    t: &ModelTables,
    joint_in: &dyn Fn(usize) -> Option<(Vec3, Vec3)>,
    slide: &dyn Fn(usize, f64) -> Vec3,
    angles: &[(usize, Vec3)],
) -> Vec<Option<(Mat3, Vec3)>> {
    let mut out: Vec<Option<(Mat3, Vec3)>> = vec![None; t.segments.len()];
    out[t.base] = Some((Mat3::identity(), Vec3::zeros()));
    for &ji in &t.tree_order {
        let j = &t.joints[ji];
        let (Some((rp, op)), Some((a, b))) = (out[j.proximal], joint_in(ji)) else {
            continue;
        };
        let th = angles.iter().find(|(k, _)| *k == ji).map_or(Vec3::zeros(), |(_, a)| *a);
        let rd = rp * rotation_zxy(&th);
        out[j.distal] = Some((rd, op + rp * (a + slide(ji, th.x)) - rd * b));
    }
    out
}

/// Path length in a posture from [`posed`], `hip` and `knee` the hip's and knee's first
/// Cardan angles (which conditional and moving points follow).
pub fn path_length(
    points: &[PathPoint],
    frames: &[Option<(Mat3, Vec3)>],
    hip: f64,
    knee: f64,
    t: &ModelTables,
) -> Option<f64> {
    let mut at = Vec::new();
    for p in points {
        let th = match p.coordinate() {
            None => 0.0,
            Some(c) if c.distal == t.joints[t.named.r_knee].distal || c.distal == t.joints[t.named.l_knee].distal => {
                knee
            }
            Some(_) => hip,
        };
        if let Some((local, _)) = p.local_at(th) {
            let (r, o) = frames[p.body]?;
            at.push(o + r * local);
        }
    }
    Some(at.windows(2).map(|w| (w[1] - w[0]).norm()).sum())
}

impl Row {
    fn coordinates(&self) -> [f64; 5] {
        [
            self.hip_flexion,
            self.hip_adduction,
            self.hip_rotation,
            self.knee_angle,
            self.ankle_angle,
        ]
    }
}

/// The key of a muscle's reference rows: a left muscle takes its right twin's.
fn reference_key(key: &str) -> &str {
    key.strip_suffix("_l").unwrap_or(key)
}

/// A muscle's path length on the subject in a posture given in gait2392's coordinates
/// (hip flexion, adduction, rotation, knee angle, ankle angle; rad) of its own leg: a left
/// muscle takes the mirrored posture (the left hip's adduction and rotation Cardan angles
/// change sign).
fn length_in(mu: &super::Muscle, model: &ScaledModel, c: [f64; 5]) -> Result<f64> {
    let t = &model.tables;
    let (hip, knee, ankle, side) = if mu.key.ends_with("_l") {
        (t.named.l_hip, t.named.l_knee, t.named.l_ankle, -1.0)
    } else {
        (t.named.r_hip, t.named.r_knee, t.named.r_ankle, 1.0)
    };
    let frames = posed(
        t,
        &|j| Some(model.joint_centres[j]),
        &|j, th| model.slide_of(j).map_or(Vec3::zeros(), |s| s.at(th).0),
        &[
            (hip, Vec3::new(c[0], side * c[1], side * c[2])),
            (knee, Vec3::new(c[3], 0.0, 0.0)),
            (ankle, Vec3::new(c[4], 0.0, 0.0)),
        ],
    );
    path_length(&mu.points, &frames, c[0], c[3], t).ok_or_else(|| {
        Error::Numerical(format!(
            "calibration of {}: a body of its path is not in the chain",
            mu.key
        ))
    })
}

/// Calibrate every muscle of `set` on the subject `model` (see the module notes).
pub(crate) fn calibrate(set: &mut MuscleSet, model: &ScaledModel) -> Result<Vec<Calibrated>> {
    let rows: Vec<Row> = crate::model::read_csv(&model.tables.files, "model/calibration_gait2392.csv")?;
    let mut out = Vec::with_capacity(set.muscles.len());
    for mu in &mut set.muscles {
        let key = reference_key(&mu.key);
        let mine: Vec<&Row> = rows.iter().filter(|r| r.key == key).collect();
        let s2 = mu.pennation0_rad.sin().powi(2);
        let mut samples = Vec::new();
        for r in &mine {
            if r.fibre_length_norm * r.fibre_length_norm <= s2 {
                continue;
            }
            let l = length_in(mu, model, r.coordinates())?;
            samples.push(((r.fibre_length_norm.powi(2) - s2).sqrt(), l));
        }
        let n = samples.len() as f64;
        let (ma, ml) = samples.iter().fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
        let (mut saa, mut sal) = (0.0, 0.0);
        for (a, l) in &samples {
            saa += (a - ma).powi(2);
            sal += (a - ma) * (l - ml);
        }
        // The sampled fibre lengths must vary by a few percent of L0 to determine L0'.
        let determined = samples.len() >= 3 && (saa / n).sqrt() > 0.02;
        let (l0, lt) = if determined {
            (sal / saa, ml - sal / saa * ma)
        } else {
            (0.0, 0.0)
        };
        let fitted = determined && l0 > 0.0 && lt > 0.0 && (0.2..5.0).contains(&(l0 / mu.l0_m));
        if fitted {
            mu.l0_m = l0;
            mu.lt_m = lt;
            mu.tendon_adjusted = false;
        }
        let rms_l0 = if samples.is_empty() {
            f64::NAN
        } else {
            (samples
                .iter()
                .map(|(a, l)| ((mu.l0_m * a + mu.lt_m - l) / mu.l0_m).powi(2))
                .sum::<f64>()
                / n)
                .sqrt()
        };
        out.push(Calibrated {
            postures: samples.len(),
            rms_l0,
            fitted,
        });
    }
    Ok(out)
}

#[derive(Deserialize)]
struct RangeRow {
    coordinate: String,
    min_deg: f64,
    max_deg: f64,
    step_deg: f64,
}

/// What the walking-range bound did to one muscle.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Bounded {
    /// Postures of the walking range sampled (over the coordinates it spans).
    pub postures: usize,
    /// Rigid-tendon L_m/L0 over those postures, (min, max), before and after.
    pub before: (f64, f64),
    pub after: (f64, f64),
    /// What changed: None, or "tendon" (LT only) or "fibre and tendon" (L0 and LT).
    pub change: Option<&'static str>,
}

/// The walking range of motion (data/model/walking_range.csv) as value lists per gait2392
/// coordinate (hip flexion, adduction, rotation, knee angle, ankle angle; rad).
fn walking_range(files: &crate::data::Files) -> Result<[Vec<f64>; 5]> {
    let rows: Vec<RangeRow> = crate::model::read_csv(files, "model/walking_range.csv")?;
    let names = [
        "hip_flexion",
        "hip_adduction",
        "hip_rotation",
        "knee_angle",
        "ankle_angle",
    ];
    let mut out: [Vec<f64>; 5] = Default::default();
    for (k, name) in names.iter().enumerate() {
        let r = rows
            .iter()
            .find(|r| r.coordinate == *name)
            .ok_or_else(|| Error::Numerical(format!("data/model/walking_range.csv: no row for coordinate '{name}'")))?;
        if !(r.step_deg > 0.0 && r.max_deg >= r.min_deg) {
            return Err(Error::Numerical(format!(
                "data/model/walking_range.csv, {name}: expected min_deg ≤ max_deg and step_deg > 0"
            )));
        }
        let n = ((r.max_deg - r.min_deg) / r.step_deg).round() as usize;
        out[k] = (0..=n)
            .map(|i| (r.min_deg + (i as f64 * r.step_deg).min(r.max_deg - r.min_deg)).to_radians())
            .collect();
    }
    Ok(out)
}

/// Keep every muscle's rigid-tendon normalised fibre length inside `band` (L_m/L0) over the
/// walking range of motion, changing the calibrated L0 and LT as little as possible: when
/// the range leaves the band at one end the tendon slack length moves the range inside
/// (L0 kept); when it is wider than the band, L0 grows so that it spans the band exactly.
/// The reference model's own operating ranges are kept where they are physiological;
/// gait2392's gluteus maximus, semimembranosus, biceps femoris, vasti and gastrocnemii reach
/// 0.26–0.5 L0 in walking postures, where a sarcomere makes little or no active force (the
/// known weakness of its fibre and tendon lengths that Arnold et al. 2010 and Rajagopal et al.
/// 2016 corrected with measured fibre lengths, which are not available here).
pub(crate) fn bound_to_walking(set: &mut MuscleSet, model: &ScaledModel, band: (f64, f64)) -> Result<Vec<Bounded>> {
    let range = walking_range(&model.tables.files)?;
    let t = &model.tables;
    let (lo, hi) = band;
    let mut out = Vec::with_capacity(set.muscles.len());
    for mu in &mut set.muscles {
        let left = mu.key.ends_with("_l");
        let (hip, knee, ankle) = if left {
            (t.named.l_hip, t.named.l_knee, t.named.l_ankle)
        } else {
            (t.named.r_hip, t.named.r_knee, t.named.r_ankle)
        };
        let crosses = |j: usize| mu.crossed_joints.contains(&j);
        let values = |k: usize, spanned: bool| if spanned { range[k].clone() } else { vec![0.0] };
        let axes = [
            values(0, crosses(hip)),
            values(1, crosses(hip)),
            values(2, crosses(hip)),
            values(3, crosses(knee)),
            values(4, crosses(ankle)),
        ];
        let mut lengths = Vec::new();
        for &a in &axes[0] {
            for &b in &axes[1] {
                for &c in &axes[2] {
                    for &d in &axes[3] {
                        for &e in &axes[4] {
                            lengths.push(length_in(mu, model, [a, b, c, d, e])?);
                        }
                    }
                }
            }
        }
        let x_min = lengths.iter().copied().fold(f64::INFINITY, f64::min);
        let x_max = lengths.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let s2 = mu.pennation0_rad.sin().powi(2);
        // Fibre length along the tendon, in L0: u = (L_mt − LT)/L0, λ = √(u² + sin² α0).
        let norm = |x: f64, l0: f64, lt: f64| {
            let u = ((x - lt) / l0).max(0.0);
            (u * u + s2).sqrt()
        };
        let before = (norm(x_min, mu.l0_m, mu.lt_m), norm(x_max, mu.l0_m, mu.lt_m));
        let (u_lo, u_hi) = ((lo * lo - s2).max(0.0).sqrt(), (hi * hi - s2).max(0.0).sqrt());
        let (mut l0, mut lt, mut change) = (mu.l0_m, mu.lt_m, None);
        if before.0 < lo - 1e-6 || before.1 > hi + 1e-6 {
            // Tendon only: the end that is out moves to the band's edge.
            lt = if before.0 < lo {
                x_min - u_lo * l0
            } else {
                x_max - u_hi * l0
            };
            change = Some("tendon");
            if (x_max - lt) / l0 > u_hi + 1e-9 || (x_min - lt) / l0 < u_lo - 1e-9 {
                l0 = (x_max - x_min) / (u_hi - u_lo);
                lt = x_min - u_lo * l0;
                change = Some("fibre and tendon");
            }
        }
        if change.is_some() && lt > 0.0 && l0 > 0.0 {
            mu.l0_m = l0;
            mu.lt_m = lt;
        } else {
            change = None;
        }
        out.push(Bounded {
            postures: lengths.len(),
            before,
            after: (norm(x_min, mu.l0_m, mu.lt_m), norm(x_max, mu.l0_m, mu.lt_m)),
            change,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::muscle::{MuscleTables, PathModel, scaling};
    use std::sync::Arc;

    /// The 50th-percentile model (75 kg, sliding knees) and its size-scaled gait2392 muscles.
    fn size_scaled_50th() -> (Arc<ModelTables>, ScaledModel, MuscleSet) {
        let tables = ModelTables::process().unwrap();
        let n = tables.segments.len();
        let mut model = ScaledModel::scaled(tables.clone(), &vec![1.0; n], 75.0);
        model.set_sliding_knees().unwrap();
        let mt = MuscleTables::load_paths(&tables, PathModel::Gait2392).unwrap();
        let set = scaling::scale(&mt, &model, (0.0, f64::INFINITY)).unwrap();
        (tables, model, set)
    }

    /// On the 50th-percentile model with sliding knees every muscle is fitted and keeps
    /// gait2392's normalised fibre lengths over its postures to a few percent of L0 (the
    /// rest is the two models' different joints: a spherical ankle about the shank axes).
    #[test]
    fn the_calibration_keeps_gait2392s_fibre_lengths() {
        let (_, model, mut set) = size_scaled_50th();
        let fits = calibrate(&mut set, &model).unwrap();
        for (m, f) in set.muscles.iter().zip(&fits) {
            assert!(f.fitted && f.postures >= 5, "{}: {f:?}", m.key);
            assert!(f.rms_l0 < 0.07, "{}: RMS {} L0", m.key, f.rms_l0);
        }
        let mean = fits.iter().map(|f| f.rms_l0).sum::<f64>() / fits.len() as f64;
        assert!(mean < 0.02, "mean RMS {mean} L0");
    }

    /// The bound keeps every muscle inside the band over the walking range, changes nothing
    /// where the range was inside, moves only LT where one end was out and the range fits,
    /// and the fibre lengths it reports are those of the returned L0 and LT at the sampled
    /// postures (recomputed here from the path lengths).
    #[test]
    fn the_bound_keeps_fibres_in_the_band_with_the_smallest_change() {
        let (tables, model, mut set) = size_scaled_50th();
        calibrate(&mut set, &model).unwrap();
        let before = set.clone();
        let band = (0.55, 1.5);
        let bounds = bound_to_walking(&mut set, &model, band).unwrap();
        let range = walking_range(&crate::data::Files::embedded()).unwrap();
        let mut moved = 0;
        for ((m, old), b) in set.muscles.iter().zip(&before.muscles).zip(&bounds) {
            assert!(
                b.after.0 >= band.0 - 1e-9 && b.after.1 <= band.1 + 1e-9,
                "{}: {b:?}",
                m.key
            );
            match b.change {
                None => {
                    assert_eq!((m.l0_m, m.lt_m), (old.l0_m, old.lt_m), "{}", m.key);
                    assert!(
                        b.before.0 >= band.0 - 1e-6 && b.before.1 <= band.1 + 1e-6,
                        "{}: {b:?}",
                        m.key
                    );
                }
                Some("tendon") => {
                    assert_eq!(m.l0_m, old.l0_m, "{}", m.key);
                    // One end on the band's edge.
                    assert!(
                        (b.after.0 - band.0).abs() < 1e-9 || (b.after.1 - band.1).abs() < 1e-9,
                        "{}: {b:?}",
                        m.key
                    );
                    moved += 1;
                }
                Some(_) => {
                    assert!(
                        m.l0_m > old.l0_m,
                        "{}: a range wider than the band needs a longer L0",
                        m.key
                    );
                    assert!((b.after.0 - band.0).abs() < 1e-9 && (b.after.1 - band.1).abs() < 1e-9);
                    moved += 1;
                }
            }
            // The shortest fibre over the knee's walking range (the knee alone varied),
            // independently of the grid loop: never below the band.
            if m.crossed_joints == [tables.named.r_knee] {
                for &k in &range[3] {
                    let l = length_in(m, &model, [0.0, 0.0, 0.0, k, 0.0]).unwrap();
                    let lam = ((l - m.lt_m) / m.l0_m).hypot(m.pennation0_rad.sin());
                    assert!(
                        lam >= band.0 - 1e-9 && lam <= band.1 + 1e-9,
                        "{} at knee {k}: {lam}",
                        m.key
                    );
                }
            }
        }
        // gait2392's short muscles were moved (gluteus maximus, hamstrings, vasti,
        // gastrocnemii); most muscles were not.
        assert!((8..=30).contains(&moved), "{moved} muscles changed");
        for key in ["glut_max_mid", "semimem", "vas_lat", "med_gas"] {
            let i = set.muscles.iter().position(|m| m.key == key).unwrap();
            assert!(
                bounds[i].change.is_some() && bounds[i].before.0 < band.0,
                "{key}: {:?}",
                bounds[i]
            );
        }
    }
}
