//! Musculotendon scaling to the subject (thesis §5.3, Eqs. 5.13–5.17; method.md §8.2).
//!
//! Attachment points: Table 5.1 gives them in the CoM frames of the reference model (the
//! 50th-percentile model scaled to Yamaguchi's thigh, shank and pelvis). Each body's points
//! are scaled isotropically about its anchor joint (pelvis: the hip midpoint; thigh: hip;
//! shank: knee; foot: ankle), by the ratio of the subject's to the reference's joint
//! separation on that body (foot: the model's foot length factor), and placed at the
//! subject's anchor. Where the subject model's CoM sits at the reference fraction of the
//! segment (the demo trial, every scaled model) this is exactly the thesis' ϑ · s'.
//!
//! Optimal fibre and tendon lengths: Eq. 5.16 keeps L_T/L0 and L_m/L0 of the standing
//! reference posture. Because L_m cos α + L_T = L_mt (Eq. 5.13) the denominator
//! (L_m/L0) cos α + L_T/L0 is L_mt^ref/L0, so Eq. 5.16 is the same as scaling L0 and L_T by
//! L_mt^subject / L_mt^ref in the standing posture — which stays defined when the reference
//! tendon is slack; the test checks the identity.
//!
//! Deviation (data/model/CORRECTIONS.md): with the thesis' own paths the reference posture
//! puts some fibres far from L0 — the quadriceps at ≈ 2 L0, because Table 5.1 adds two fixed
//! patellar-ligament points to Delp's paths (≈ 10 cm) while keeping Delp's L_T; the long toe
//! extensors at 0.43 L0; the long toe flexors with a slack tendon. Taken literally, the
//! passive quadriceps alone would hold ≈ 1000 N·m at the knee. When the reference ratio
//! L_m/L0 falls outside `standing_fibre_range` (default 0.7–1.0: no passive tension in the neutral posture, where passive joint moments are small) the tendon absorbs the
//! difference: L0 keeps the size scaling and L_T = L_mt − L_m cos α with L_m at the nearest
//! bound of the range. Inside the range the result is exactly Eq. 5.16.

use super::{MuscleTables, PathPoint};
use crate::error::{Error, Result};
use crate::math::Vec3;
use crate::model::ScaledModel;

/// A muscle scaled to the subject.
#[derive(Debug, Clone)]
pub struct Muscle {
    pub key: String,
    pub name: String,
    /// F0 of the subject (N): the table's times the set's `strength_factor`; the F0 scale
    /// setting applies on top.
    pub f0_n: f64,
    /// The force that scales the passive curve (N): F0 but for `strength = volume`, where it
    /// stays the reference model's, mass-scaled (see [`crate::muscle::hill::Strength`]).
    pub passive_f0_n: f64,
    /// α0 (rad).
    pub pennation0_rad: f64,
    /// Subject optimal fibre length (m).
    pub l0_m: f64,
    /// Subject tendon length (m).
    pub lt_m: f64,
    /// Path points in the subject's body frames.
    pub points: Vec<PathPoint>,
    /// L_mt in the standing reference posture: reference model, subject model (m).
    pub standing_lmt_m: (f64, f64),
    /// L_m/L0 of the reference model standing (Eq. 5.15), None when its tendon is slack.
    pub standing_fibre_ratio: Option<f64>,
    /// Joints the path crosses (model joint indices).
    pub crossed_joints: Vec<usize>,
    /// L_m/L0 standing after scaling (equals the reference ratio unless it was outside the
    /// range and the tendon was adjusted).
    pub standing_fibre_ratio_used: f64,
    /// Whether the tendon length was adjusted (reference ratio outside the range).
    pub tendon_adjusted: bool,
}

/// The subject's muscle set.
#[derive(Debug, Clone)]
pub struct MuscleSet {
    pub muscles: Vec<Muscle>,
    /// Per body with muscle points: (body index, isotropic scale of its coordinates).
    pub body_scale: Vec<(usize, f64)>,
    pub warnings: Vec<String>,
    /// Factor on the table's F0 for the subject's size (1 = the table's); with
    /// `strength = volume` the mean of the per-muscle factors.
    pub strength_factor: f64,
    /// With `strength = volume`: the stature used (m) and whether it was estimated.
    pub stature: Option<(f64, bool)>,
}

/// Positions of every body-frame origin in the standing posture (all relative rotations
/// identity), pelvis at the origin, from each joint's position in its two bodies.
fn standing_origins(model: &ScaledModel, joint_in: &dyn Fn(usize, usize) -> Option<Vec3>) -> Vec<Option<Vec3>> {
    let t = &model.tables;
    let mut origin = vec![None; t.segments.len()];
    origin[t.base] = Some(Vec3::zeros());
    for &ji in &t.tree_order {
        let j = &t.joints[ji];
        if let (Some(op), Some(a), Some(b)) = (origin[j.proximal], joint_in(ji, j.proximal), joint_in(ji, j.distal)) {
            origin[j.distal] = Some(op + a - b);
        }
    }
    origin
}

/// Path length standing (every joint angle 0: conditional points on the path where their
/// range holds 0, moving points at their angle-0 position).
fn standing_length(points: &[PathPoint], origin: &[Option<Vec3>]) -> Option<f64> {
    let mut at = Vec::new();
    for p in points {
        if let Some((local, _)) = p.local_at(0.0) {
            at.push(origin[p.body]? + local);
        }
    }
    Some(at.windows(2).map(|w| (w[1] - w[0]).norm()).sum())
}

/// Joints between two bodies of the tree (walking up to the common ancestor).
fn joints_between(model: &ScaledModel, a: usize, b: usize) -> Vec<usize> {
    let t = &model.tables;
    let up = |mut s: usize| {
        let mut chain = vec![(s, None)];
        while let Some(j) = t.parent_joint(s) {
            s = t.joints[j].proximal;
            chain.push((s, Some(j)));
        }
        chain
    };
    let (ca, cb) = (up(a), up(b));
    let common = ca.iter().find(|(s, _)| cb.iter().any(|(x, _)| x == s)).map(|(s, _)| *s);
    let mut out = Vec::new();
    for chain in [ca, cb] {
        for w in chain.windows(2) {
            if Some(w[0].0) == common {
                break;
            }
            out.extend(w[1].1);
        }
    }
    out
}

/// Scale the muscle tables to a subject model.
// The frames' joints and bodies were checked when the muscle tables loaded.
#[allow(clippy::expect_used)]
pub fn scale(tables: &MuscleTables, model: &ScaledModel, standing_fibre_range: (f64, f64)) -> Result<MuscleSet> {
    let t = &model.tables;
    let subject_joint_in = |ji: usize, body: usize| -> Option<Vec3> {
        let j = &t.joints[ji];
        let (si, sj) = model.joint_centres[ji];
        if j.proximal == body {
            Some(si)
        } else if j.distal == body {
            Some(sj)
        } else {
            None
        }
    };
    let reference_joint_in = |ji: usize, body: usize| -> Option<Vec3> {
        tables
            .frames
            .iter()
            .find(|f| f.joint == ji && f.body == body)
            .map(|f| f.position)
    };
    // Per body: anchors and scale.
    let mut body_map: Vec<Option<(Vec3, Vec3, f64)>> = vec![None; t.segments.len()];
    let mut body_scale = Vec::new();
    let mut bodies: Vec<usize> = tables.frames.iter().map(|f| f.body).collect();
    bodies.dedup();
    for &b in &bodies {
        let listed: Vec<_> = tables.frames.iter().filter(|f| f.body == b).collect();
        let anchors: Vec<_> = listed.iter().filter(|f| f.anchor).collect();
        let mean = |v: Vec<Vec3>| v.iter().sum::<Vec3>() / v.len() as f64;
        let a_ref = mean(anchors.iter().map(|f| f.position).collect());
        let a_sub = mean(
            anchors
                .iter()
                .map(|f| subject_joint_in(f.joint, b).expect("checked at load"))
                .collect(),
        );
        let scale = if listed.len() >= 2 {
            let (p, q) = (listed[0], listed[1]);
            let d_ref = (p.position - q.position).norm();
            let d_sub = (subject_joint_in(p.joint, b).expect("checked")
                - subject_joint_in(q.joint, b).expect("checked"))
            .norm();
            d_sub / d_ref
        } else {
            model.bodies[b].length_factor
        };
        if !(scale > 0.2 && scale < 5.0) {
            return Err(Error::Numerical(format!(
                "muscle scaling: {} scale {scale:.3} is implausible",
                t.segments[b].key
            )));
        }
        body_map[b] = Some((a_ref, a_sub, scale));
        body_scale.push((b, scale));
    }
    let ref_origin = standing_origins(model, &reference_joint_in);
    let sub_origin = standing_origins(model, &subject_joint_in);
    let mut warnings = Vec::new();
    let mut muscles = Vec::with_capacity(tables.muscles.len());
    for m in &tables.muscles {
        let points: Vec<PathPoint> = m
            .points
            .iter()
            .map(|p| {
                let (a_ref, a_sub, s) = body_map[p.body].expect("checked at load");
                p.mapped(a_ref, a_sub, s)
            })
            .collect();
        let missing = || {
            Error::Numerical(format!(
                "muscle {}: a body of its path is not in the standing chain",
                m.key
            ))
        };
        let lref = standing_length(&m.points, &ref_origin).ok_or_else(missing)?;
        let lsub = standing_length(&points, &sub_origin).ok_or_else(missing)?;
        let ratio = lsub / lref;
        let alpha0 = m.pennation_deg.to_radians();
        let standing_fibre_ratio = super::hill::fibre(lref, 0.0, m.l0_m, m.lt_m, alpha0).map(|f| f.length_m / m.l0_m);
        let (lo, hi) = standing_fibre_range;
        let (l0, mut lt) = (m.l0_m * ratio, m.lt_m * ratio);
        let mut used = standing_fibre_ratio.unwrap_or(0.0);
        let tendon_adjusted = !(lo..=hi).contains(&used);
        if tendon_adjusted {
            let target = used.clamp(lo, hi).max(alpha0.sin() + 1e-6);
            // Fibre of length target·L0 with constant thickness L0 sin α0: along-path part.
            let along = l0 * (target * target - alpha0.sin().powi(2)).sqrt();
            lt = lsub - along;
            warnings.push(match standing_fibre_ratio {
                None => format!(
                    "{}: reference path {:.3} m is not longer than its tendon {:.3} m standing; tendon set to {:.3} m for a fibre of {:.2} L0",
                    m.key, lref, m.lt_m, lt, target
                ),
                Some(r) => format!(
                    "{}: fibre at {:.2} L0 standing in the reference model; tendon set to {:.3} m (from {:.3}) for {:.2} L0",
                    m.key, r, lt, m.lt_m * ratio, target
                ),
            });
            used = target;
            if !(lt > 0.0) {
                return Err(Error::Numerical(format!(
                    "muscle {}: no positive tendon length fits",
                    m.key
                )));
            }
        }
        let mut crossed = Vec::new();
        for w in points.windows(2) {
            for j in joints_between(model, w[0].body, w[1].body) {
                if !crossed.contains(&j) {
                    crossed.push(j);
                }
            }
        }
        muscles.push(Muscle {
            key: m.key.clone(),
            name: m.name.clone(),
            f0_n: m.f0_n,
            passive_f0_n: m.f0_n,
            pennation0_rad: alpha0,
            l0_m: l0,
            lt_m: lt,
            points,
            standing_lmt_m: (lref, lsub),
            standing_fibre_ratio,
            crossed_joints: crossed,
            standing_fibre_ratio_used: used,
            tendon_adjusted,
        });
    }
    Ok(MuscleSet {
        muscles,
        body_scale,
        strength_factor: 1.0,
        stature: None,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ModelTables;

    #[test]
    fn eq_5_16_equals_the_length_ratio_and_reference_scales_to_itself() {
        let tables = ModelTables::process().unwrap();
        let mt = MuscleTables::load(&tables).unwrap();
        let n = tables.segments.len();
        let model = ScaledModel::scaled(tables.clone(), &vec![1.0; n], 81.516);
        let set = scale(&mt, &model, (0.0, 100.0)).unwrap();
        assert_eq!(set.muscles.len(), 43);
        for (m, d) in set.muscles.iter().zip(&mt.muscles) {
            let (lref, lsub) = m.standing_lmt_m;
            if let Some(f) = super::super::hill::fibre(lref, 0.0, d.l0_m, d.lt_m, m.pennation0_rad) {
                // Eq. 5.16 literally.
                let (rho_t, rho_m) = (d.lt_m / d.l0_m, f.length_m / d.l0_m);
                let l0 = lsub / (rho_m * f.pennation_rad.cos() + rho_t);
                assert!((l0 - m.l0_m).abs() < 1e-12 * l0, "{}", m.key);
                assert!((rho_t * l0 - m.lt_m).abs() < 1e-12, "{}", m.key);
            }
            assert!(!m.crossed_joints.is_empty(), "{} crosses no joint", m.key);
            // The subject's standing fibre ratio equals the reference one (Eq. 5.16's premise).
            if let Some(r) = m.standing_fibre_ratio {
                let f = super::super::hill::fibre(lsub, 0.0, m.l0_m, m.lt_m, m.pennation0_rad).unwrap();
                assert!((f.length_m / m.l0_m - r).abs() < 1e-9, "{}", m.key);
            }
        }
        // The unscaled 50th-percentile model is not the reference (pelvis 0.188 vs 0.165).
        let pelvis = tables.segment("pelvis").unwrap();
        let s = set.body_scale.iter().find(|(b, _)| *b == pelvis).unwrap().1;
        assert!((s - 0.188 / 0.165).abs() < 1e-9, "{s}");
        // With the default range every muscle stands between 0.7 and 1.3 L0.
        let set = scale(&mt, &model, (0.7, 1.3)).unwrap();
        for m in &set.muscles {
            let (_, lsub) = m.standing_lmt_m;
            let f = super::super::hill::fibre(lsub, 0.0, m.l0_m, m.lt_m, m.pennation0_rad).unwrap();
            let r = f.length_m / m.l0_m;
            assert!((0.7 - 1e-9..=1.3 + 1e-9).contains(&r), "{}: {r}", m.key);
            assert!((r - m.standing_fibre_ratio_used).abs() < 1e-9);
        }
    }
}
