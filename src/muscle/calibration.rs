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

/// Calibrate every muscle of `set` on the subject `model` (see the module notes).
pub fn calibrate(set: &mut MuscleSet, model: &ScaledModel) -> Result<Vec<Calibrated>> {
    let rows: Vec<Row> = crate::model::read_csv("model/calibration_gait2392.csv")?;
    let t = &model.tables;
    let mut out = Vec::with_capacity(set.muscles.len());
    for mu in &mut set.muscles {
        // A left muscle takes its right twin's reference in the mirrored posture (the left
        // hip's adduction and rotation Cardan angles change sign).
        let (key, left) = match mu.key.strip_suffix("_l") {
            Some(k) => (k, true),
            None => (mu.key.as_str(), false),
        };
        let (hip, knee, ankle, side) = if left {
            (t.named.l_hip, t.named.l_knee, t.named.l_ankle, -1.0)
        } else {
            (t.named.r_hip, t.named.r_knee, t.named.r_ankle, 1.0)
        };
        let mine: Vec<&Row> = rows.iter().filter(|r| r.key == key).collect();
        let s2 = mu.pennation0_rad.sin().powi(2);
        let mut samples = Vec::new();
        for r in &mine {
            if r.fibre_length_norm * r.fibre_length_norm <= s2 {
                continue;
            }
            let frames = posed(
                t,
                &|j| Some(model.joint_centres[j]),
                &|j, th| model.slide_of(j).map_or(Vec3::zeros(), |s| s.at(th).0),
                &[
                    (
                        hip,
                        Vec3::new(r.hip_flexion, side * r.hip_adduction, side * r.hip_rotation),
                    ),
                    (knee, Vec3::new(r.knee_angle, 0.0, 0.0)),
                    (ankle, Vec3::new(r.ankle_angle, 0.0, 0.0)),
                ],
            );
            let l = path_length(&mu.points, &frames, r.hip_flexion, r.knee_angle, t).ok_or_else(|| {
                Error::Numerical(format!(
                    "calibration of {}: a body of its path is not in the chain",
                    mu.key
                ))
            })?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::muscle::{MuscleTables, PathModel, scaling};
    use std::sync::Arc;

    /// On the 50th-percentile model with sliding knees every muscle is fitted and keeps
    /// gait2392's normalised fibre lengths over its postures to a few percent of L0 (the
    /// rest is the two models' different joints: a spherical ankle about the shank axes).
    #[test]
    fn the_calibration_keeps_gait2392s_fibre_lengths() {
        let tables = Arc::new(ModelTables::load().unwrap());
        let n = tables.segments.len();
        let mut model = ScaledModel::scaled(tables.clone(), &vec![1.0; n], 75.0);
        model.set_sliding_knees().unwrap();
        let mt = MuscleTables::load_paths(&tables, PathModel::Gait2392).unwrap();
        let mut set = scaling::scale(&mt, &model, (0.0, f64::INFINITY)).unwrap();
        let fits = calibrate(&mut set, &model).unwrap();
        for (m, f) in set.muscles.iter().zip(&fits) {
            assert!(f.fitted && f.postures >= 5, "{}: {f:?}", m.key);
            assert!(f.rms_l0 < 0.07, "{}: RMS {} L0", m.key, f.rms_l0);
        }
        let mean = fits.iter().map(|f| f.rms_l0).sum::<f64>() / fits.len() as f64;
        assert!(mean < 0.02, "mean RMS {mean} L0");
    }
}
