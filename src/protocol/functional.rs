//! Functional landmarks: joint centres and axes found from the motion of two technical
//! clusters over the walking trial itself, for marker sets that carry clusters and no
//! anatomical markers (the four-marker cluster sets of the c3d.org Eb015 files).
//!
//! - `ball`: the symmetrical centre of rotation (SCoRE; Ehrig et al. 2006) — the point fixed
//!   in both clusters' frames, by linear least squares over all frames where both clusters
//!   are complete, with a weak pull toward the clusters' midpoint so that a joint moving about
//!   one axis only still has a solution.
//! - `hinge`: the mean helical axis of the distal cluster relative to the proximal one (the
//!   principal direction of the relative rotation vectors), oriented to the subject's right
//!   by two points (`right_from`), and on it the point in the sagittal plane of the proximal
//!   joint centre (`toward`; the plane's normal is the `right_from` direction): the knee
//!   centre in line with the hip centre, the ankle centre with the knee centre (the point
//!   of the axis nearest to the proximal centre would be the anatomical one, but an axis
//!   tilted 10° moves it 70 mm along the axis). `axis`: the point `distance` from that centre
//!   along the oriented axis (a virtual epicondyle for a frame's right-hand hint).
//! - `ahead`: the point `distance` ahead of a landmark along the walk's horizontal
//!   progression, calibrated as its mean in the carrying cluster over the walk (or over the
//!   cluster's slowest quarter of frames: `stance`, the foot flat) — a forward direction for a
//!   segment whose markers do not say where its front is. Pelvic tilt and foot plantarflexion
//!   and progression angles are then relative to the walk's mean posture (said in a warning).
//!
//! Each result is stored as a cluster landmark carried by the first (proximal) cluster.

use super::cluster::{ClusterLandmark, kabsch};
use super::{Calibration, Measured, Protocol, Tracks, measure};
use crate::context::Stage;
use crate::error::Result;
use crate::math::{Mat3, Vec3, is_finite3};
use crate::model::ModelTables;
use crate::warning::{Code, Warning};
use nalgebra::{SMatrix, SVector};
use std::collections::BTreeSet;

/// Fewest frames with both clusters complete for a functional fit.
const MIN_FRAMES: usize = 20;
/// Least relative rotation (deg) the distal cluster must sweep for a centre to be found.
const MIN_RANGE_DEG: f64 = 10.0;

/// What a functional landmark is.
#[derive(Debug, Clone, PartialEq)]
pub enum FunctionalKind {
    /// Centre of rotation between two clusters; with `pair` (the other hip, on the same
    /// carrier) the two are set apart by the reference model's hip width for their height
    /// (see [`symmetrize`]).
    Ball { pair: Option<String> },
    /// On the hinge axis: the point nearest to `toward`, moved `distance` along the axis
    /// oriented from `right_from[0]` to `right_from[1]` (0 for the centre itself).
    Hinge {
        toward: String,
        right_from: [String; 2],
        distance: f64,
    },
    /// `distance` ahead of `from` along the walk's progression, or square to the line
    /// `square_to` (a joint axis: forward = up × axis, horizontal) when given.
    Ahead {
        from: String,
        distance: f64,
        stance: bool,
        square_to: Option<[String; 2]>,
    },
}

/// A functional landmark: its kind and the clusters it reads (carrier first).
#[derive(Debug, Clone, PartialEq)]
pub struct Functional {
    pub kind: FunctionalKind,
    /// The cluster that carries it in the walk (the proximal one of a joint).
    pub carrier: Vec<String>,
    /// The distal cluster of a joint (empty for `ahead`).
    pub distal: Vec<String>,
}

impl Functional {
    /// The points its calibration reads besides the clusters.
    fn calibration_deps(&self) -> Vec<&str> {
        match &self.kind {
            FunctionalKind::Ball { .. } => vec![],
            FunctionalKind::Hinge { toward, right_from, .. } => {
                vec![toward.as_str(), right_from[0].as_str(), right_from[1].as_str()]
            }
            FunctionalKind::Ahead { from, square_to, .. } => std::iter::once(from.as_str())
                .chain(square_to.iter().flatten().map(String::as_str))
                .collect(),
        }
    }
}

/// Pose of a cluster per frame relative to its positions at a reference frame.
struct Poses {
    /// Per frame: (R, t) with current = R·reference + t; None where fewer than 3 markers.
    pose: Vec<Option<(Mat3, Vec3)>>,
    reference: Vec<Vec3>,
}

fn poses(m: &Measured, markers: &[String], k0: usize) -> Option<Poses> {
    let tracks: Vec<&Vec<Vec3>> = markers.iter().map(|c| m.point(c)).collect::<Option<_>>()?;
    // (Tracks are as long as the measurement; `get` keeps a short one from panicking.)
    let at = |t: &Vec<Vec3>, k: usize| t.get(k).copied().unwrap_or_else(crate::math::nan3);
    let reference: Vec<Vec3> = tracks.iter().map(|t| at(t, k0)).collect();
    let pose = (0..m.frames)
        .map(|k| {
            let (mut a, mut b) = (Vec::new(), Vec::new());
            for (r, t) in reference.iter().zip(&tracks) {
                if is_finite3(r) && is_finite3(&at(t, k)) {
                    a.push(*r);
                    b.push(at(t, k));
                }
            }
            kabsch(&a, &b)
        })
        .collect();
    Some(Poses { pose, reference })
}

/// The first frame where every marker of every cluster is recorded.
fn reference_frame(m: &Measured, clusters: &[&[String]]) -> Option<usize> {
    (0..m.frames).find(|&k| {
        clusters.iter().all(|c| {
            c.iter()
                .all(|n| m.point(n).and_then(|t| t.get(k)).is_some_and(is_finite3))
        })
    })
}

fn track_at(m: &Measured, name: &str, k: usize) -> Option<Vec3> {
    m.point(name).and_then(|t| t.get(k)).copied().filter(is_finite3)
}

/// Rotation vector (axis × angle) of a rotation matrix, by atan2 so that a matrix a rounding
/// error away from orthogonal (trace just above 3) still has one.
fn rotation_vector(r: &Mat3) -> Vec3 {
    let v = 0.5 * Vec3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]);
    let s = v.norm();
    if s < 1e-15 {
        return Vec3::zeros();
    }
    let angle = s.atan2(0.5 * (r.trace() - 1.0));
    v * (angle / s)
}

/// A solved functional landmark: the calibration and what to say about it.
struct Solved {
    landmark: ClusterLandmark,
    note: String,
}

/// SCoRE: the point fixed in both clusters; returns it in the proximal reference
/// coordinates, the residual RMS (m), the frames used and the range of relative rotation (deg).
fn score(p: &Poses, d: &Poses) -> std::result::Result<(Vec3, f64, usize, f64), String> {
    let both: Vec<(Mat3, Vec3, Mat3, Vec3)> = p
        .pose
        .iter()
        .zip(&d.pose)
        .filter_map(|(a, b)| Some((a.as_ref()?.0, a.as_ref()?.1, b.as_ref()?.0, b.as_ref()?.1)))
        .collect();
    if both.len() < MIN_FRAMES {
        return Err(format!(
            "only {} frame(s) with both clusters complete (need {MIN_FRAMES})",
            both.len()
        ));
    }
    let range = both
        .iter()
        .map(|(rp, _, rd, _)| rotation_vector(&(rp.transpose() * rd)).norm().to_degrees())
        .fold(0.0, f64::max);
    if range < MIN_RANGE_DEG {
        return Err(format!(
            "the joint turns {range:.1}° over the trial (need {MIN_RANGE_DEG}°): no centre of rotation can be found"
        ));
    }
    let mut normal = SMatrix::<f64, 6, 6>::zeros();
    let mut rhs = SVector::<f64, 6>::zeros();
    for (rp, tp, rd, td) in &both {
        let mut a = SMatrix::<f64, 3, 6>::zeros();
        a.fixed_view_mut::<3, 3>(0, 0).copy_from(rp);
        a.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-rd));
        normal += a.transpose() * a;
        rhs += a.transpose() * (td - tp);
    }
    // The pull toward the clusters' midpoint only decides directions the motion leaves free.
    let centroid = |v: &[Vec3]| v.iter().filter(|x| is_finite3(x)).sum::<Vec3>() / v.len().max(1) as f64;
    let prior = 0.5 * (centroid(&p.reference) + centroid(&d.reference));
    let lambda = 1e-6 * normal.trace() / 6.0;
    let mut x0 = SVector::<f64, 6>::zeros();
    x0.fixed_rows_mut::<3>(0).copy_from(&prior);
    x0.fixed_rows_mut::<3>(3).copy_from(&prior);
    let lhs = normal + SMatrix::<f64, 6, 6>::identity() * lambda;
    let x = lhs
        .cholesky()
        .ok_or("the centre-of-rotation system is singular")?
        .solve(&(rhs + x0 * lambda));
    let (cp, cd) = (Vec3::new(x[0], x[1], x[2]), Vec3::new(x[3], x[4], x[5]));
    let ss: f64 = both
        .iter()
        .map(|(rp, tp, rd, td)| ((rp * cp + tp) - (rd * cd + td)).norm_squared())
        .sum();
    Ok((cp, (ss / both.len() as f64).sqrt(), both.len(), range))
}

/// The hinge axis in the proximal reference coordinates and the share of the relative
/// rotation it explains.
fn hinge_axis(p: &Poses, d: &Poses) -> Option<(Vec3, f64)> {
    let mut s = Mat3::zeros();
    for (a, b) in p.pose.iter().zip(&d.pose) {
        if let (Some((rp, _)), Some((rd, _))) = (a, b) {
            let w = rotation_vector(&(rp.transpose() * rd));
            s += w * w.transpose();
        }
    }
    let eig = s.symmetric_eigen();
    let (i, top) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .fold((0, f64::MIN), |acc, (i, v)| if *v > acc.1 { (i, *v) } else { acc });
    let total = eig.eigenvalues.sum();
    (total > 0.0).then(|| (eig.eigenvectors.column(i).into_owned(), top / total))
}

/// Mean over frames of a point's position in the cluster's reference coordinates.
fn mean_local(c: &Poses, point: impl Fn(usize) -> Option<Vec3>, frames: &[usize]) -> Option<(Vec3, usize)> {
    let (sum, n) = frames
        .iter()
        .filter_map(|&k| {
            let (r, t) = c.pose[k]?;
            Some(r.transpose() * (point(k)? - t))
        })
        .fold((Vec3::zeros(), 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| (sum / n as f64, n))
}

fn solve_joint(f: &Functional, m: &Measured) -> std::result::Result<Solved, String> {
    let k0 = reference_frame(m, &[&f.carrier, &f.distal]).ok_or("its clusters are never complete in one frame")?;
    let p = poses(m, &f.carrier, k0).ok_or("a cluster marker is not in the trial")?;
    let d = poses(m, &f.distal, k0).ok_or("a cluster marker is not in the trial")?;
    let (cp, rms, n, range) = score(&p, &d)?;
    let all: Vec<usize> = (0..m.frames).collect();
    let (point, how) = match &f.kind {
        FunctionalKind::Ball { .. } => (cp, "centre of rotation (SCoRE)".to_string()),
        FunctionalKind::Hinge {
            toward,
            right_from,
            distance,
        } => {
            let (mut axis, share) = hinge_axis(&p, &d).ok_or("no relative rotation to find an axis from")?;
            let (h, _) =
                mean_local(&p, |k| track_at(m, toward, k), &all).ok_or(format!("'{toward}' is never there"))?;
            // The rightward direction in the proximal reference coordinates, summed over frames.
            let r: Vec3 = all
                .iter()
                .filter_map(|&k| {
                    let right = track_at(m, &right_from[1], k)? - track_at(m, &right_from[0], k)?;
                    Some(p.pose[k]?.0.transpose() * right)
                })
                .sum();
            if r.norm() == 0.0 {
                return Err(format!(
                    "'{}' and '{}' are never both there",
                    right_from[0], right_from[1]
                ));
            }
            if axis.dot(&r) < 0.0 {
                axis = -axis;
            }
            // Where the axis crosses the sagittal plane through the proximal centre (normal:
            // the subject's right): robust to the axis' tilt, unlike the point nearest to
            // that centre, which a 10° error moves 70 mm along a 0.4 m segment.
            let n = r / r.norm();
            let across = axis.dot(&n);
            if across < 0.5 {
                return Err(format!(
                    "the hinge axis lies {:.0}° from the subject's right: not a flexion axis",
                    across.clamp(-1.0, 1.0).acos().to_degrees()
                ));
            }
            let centre = cp + axis * ((h - cp).dot(&n) / across);
            let what = if *distance == 0.0 {
                format!("hinge axis in the sagittal plane of {toward}")
            } else {
                format!(
                    "{:.0} mm to the right of the hinge axis' point in the sagittal plane of {toward}",
                    distance * 1e3
                )
            };
            (
                centre + axis * *distance,
                format!("{what} (axis explains {:.0} % of the relative rotation)", share * 100.0),
            )
        }
        FunctionalKind::Ahead { .. } => return Err("not a joint landmark".into()),
    };
    let landmark = ClusterLandmark {
        reference: p.reference,
        landmark: point,
    };
    Ok(Solved {
        landmark,
        note: format!(
            "{how}, from {n} frames of the walk (range {range:.0}°, fit residual {:.1} mm)",
            rms * 1e3
        ),
    })
}

fn solve_ahead(f: &Functional, m: &Measured) -> std::result::Result<Solved, String> {
    let FunctionalKind::Ahead {
        from,
        distance,
        stance,
        square_to,
    } = &f.kind
    else {
        return Err("not an `ahead` landmark".into());
    };
    let k0 = reference_frame(m, &[&f.carrier]).ok_or("its cluster is never complete in one frame")?;
    let c = poses(m, &f.carrier, k0).ok_or("a cluster marker is not in the trial")?;
    let valid: Vec<usize> = (0..m.frames)
        .filter(|&k| c.pose[k].is_some() && track_at(m, from, k).is_some())
        .collect();
    let (Some(&a), Some(&b)) = (valid.first(), valid.last()) else {
        return Err(format!("'{from}' and the cluster are never both there"));
    };
    // ISB: Y is up; the progression is the horizontal travel of `from`.
    let mut travel = track_at(m, from, b).unwrap_or_default() - track_at(m, from, a).unwrap_or_default();
    travel.y = 0.0;
    if travel.norm() < 0.3 {
        return Err(format!(
            "'{from}' travels {:.2} m: no walking direction to put its front along",
            travel.norm()
        ));
    }
    let forward = travel / travel.norm();
    let frames: Vec<usize> = if *stance {
        // The cluster's slowest quarter of frames: the foot on the ground.
        let mut speed: Vec<(f64, usize)> = valid
            .windows(2)
            .filter(|w| w[1] == w[0] + 1)
            .filter_map(|w| {
                let (p0, p1) = (c.pose[w[0]]?.1, c.pose[w[1]]?.1);
                Some(((p1 - p0).norm(), w[1]))
            })
            .collect();
        speed.sort_by(|x, y| x.0.total_cmp(&y.0));
        speed.truncate((speed.len() / 4).max(1));
        speed.into_iter().map(|(_, k)| k).collect()
    } else {
        valid.clone()
    };
    // Square to an axis: up × axis made horizontal, on the walking direction's side.
    let direction = |k: usize| -> Option<Vec3> {
        let Some([a, b]) = square_to else {
            return Some(forward);
        };
        let axis = track_at(m, b, k)? - track_at(m, a, k)?;
        let mut d = Vec3::y().cross(&axis);
        d.y = 0.0;
        let d = crate::math::unit(&d)?;
        Some(if d.dot(&forward) < 0.0 { -d } else { d })
    };
    let (point, n) = mean_local(&c, |k| Some(track_at(m, from, k)? + direction(k)? * *distance), &frames)
        .ok_or("no frame to calibrate on")?;
    Ok(Solved {
        landmark: ClusterLandmark {
            reference: c.reference,
            landmark: point,
        },
        note: format!(
            "{:.0} mm ahead of {from} {}, mean over {n} {}frames of the walk",
            distance * 1e3,
            match square_to {
                Some([a, b]) => format!("square to {a}–{b}, level"),
                None => "along the walking direction".to_string(),
            },
            if *stance { "foot-flat " } else { "" }
        ),
    })
}

/// Calibrate the protocol's functional landmarks on the walking trial `tracks`, in the order
/// their inputs allow (hips before knees before ankles), into `cal`.
pub(crate) fn calibrate(
    p: &Protocol,
    tables: &ModelTables,
    tracks: &Tracks,
    frames: usize,
    subject: &crate::trial::Anthropometry,
    cal: &mut Calibration,
    warnings: &mut Vec<Warning>,
) -> Result<()> {
    let all: Vec<(&String, &Functional)> = p
        .landmarks
        .iter()
        .filter_map(|(n, l)| match l {
            super::Landmark::Functional(f) => Some((n, f)),
            _ => None,
        })
        .collect();
    let mut failed: BTreeSet<&str> = BTreeSet::new();
    let mut paired: BTreeSet<&str> = BTreeSet::new();
    let say = |message: String| Warning::new(Stage::Protocol, Code::FunctionalJoint, message);
    for _pass in 0..=all.len() {
        let m = measure(p, tables, tracks, frames, Some(cal), subject)?;
        let mut progress = false;
        for (name, f) in &all {
            if cal.get(name).is_some() || failed.contains(name.as_str()) {
                continue;
            }
            // Wait for inputs that are not there yet (they may be, or be built from,
            // functional landmarks calibrated in this pass).
            let there = |d: &str| {
                m.point(d)
                    .is_some_and(|t| t.iter().filter(|p| is_finite3(p)).count() >= MIN_FRAMES)
            };
            if !f.calibration_deps().into_iter().all(there) {
                continue;
            }
            let solved = match f.kind {
                FunctionalKind::Ahead { .. } => solve_ahead(f, &m),
                _ => solve_joint(f, &m),
            };
            progress = true;
            match solved {
                Ok(s) => {
                    warnings.push(say(format!("{name}: {}", s.note)));
                    cal.insert(name.to_string(), s.landmark);
                }
                Err(why) => {
                    failed.insert(name);
                    warnings.push(say(format!("{name}: not calibrated: {why}")));
                }
            }
        }
        for (name, f) in &all {
            if let FunctionalKind::Ball { pair: Some(other) } = &f.kind
                && name.as_str() < other.as_str()
                && !paired.contains(name.as_str())
                && cal.get(name).is_some()
                && cal.get(other).is_some()
            {
                paired.insert(name);
                match symmetrize(tables, &m, cal, name, other, &f.carrier) {
                    Ok(note) => warnings.push(say(note)),
                    Err(why) => warnings.push(say(format!("{name}, {other}: hip width not set: {why}"))),
                }
            }
        }
        if !progress {
            break;
        }
    }
    for (name, f) in &all {
        if cal.get(name).is_none() && !failed.contains(name.as_str()) {
            let missing: Vec<&str> = f.calibration_deps();
            warnings.push(say(format!(
                "{name}: not calibrated: it needs {}, which could not be placed",
                missing.join(" and ")
            )));
        }
    }
    Ok(())
}

/// Two hip centres of one carrier set apart by the reference model's hip width for their
/// height above the floor (inter-hip distance / hip height of the standing model, 0.188 /
/// 0.942 m), about their midpoint and along their line, both kept otherwise. Gait moves the
/// hip mostly in flexion, which leaves a centre's position along the flexion axis (its
/// mediolateral position) undetermined: on the OpenSim walking2 capture SCoRE puts each
/// 70–80 mm lateral of Harrington's, while their midpoint and height agree. The floor is the
/// lowest marker of the trial.
fn symmetrize(
    tables: &ModelTables,
    m: &Measured,
    cal: &mut Calibration,
    a: &str,
    b: &str,
    carrier: &[String],
) -> std::result::Result<String, String> {
    let hip = |key: &str| tables.joints.iter().find(|j| j.key == key).map(|j| j.standing);
    let (Some(rh), Some(lh)) = (hip("r_hip"), hip("l_hip")) else {
        return Err("the model has no r_hip and l_hip".into());
    };
    let ratio = (rh - lh).norm() / (0.5 * (rh.y + lh.y));
    let floor = m
        .landmarks
        .values()
        .flat_map(|t| t.iter().map(|p| p.y))
        .filter(|y| y.is_finite())
        .fold(f64::INFINITY, f64::min);
    if !floor.is_finite() {
        return Err("no marker positions".into());
    }
    let (Some(ca), Some(cb)) = (cal.get(a).cloned(), cal.get(b).cloned()) else {
        return Err("not both calibrated".into());
    };
    let tracks: Vec<&Vec<Vec3>> = carrier
        .iter()
        .map(|c| m.point(c))
        .collect::<Option<_>>()
        .ok_or("no carrier")?;
    let (mut sum_a, mut sum_b, mut n, mut width_sum, mut found_sum) = (Vec3::zeros(), Vec3::zeros(), 0usize, 0.0, 0.0);
    for k in 0..m.frames {
        let now: Vec<Vec3> = tracks
            .iter()
            .map(|t| t.get(k).copied().unwrap_or_else(crate::math::nan3))
            .collect();
        let (Some(ga), Some(gb)) = (ca.reconstruct(&now), cb.reconstruct(&now)) else {
            continue;
        };
        let mid = 0.5 * (ga + gb);
        let Some(u) = crate::math::unit(&(ga - gb)) else {
            continue;
        };
        let width = ratio * (mid.y - floor);
        let (na, nb) = (mid + u * (0.5 * width), mid - u * (0.5 * width));
        // Back into each landmark's reference coordinates.
        let local = |c: &ClusterLandmark, g: Vec3| -> Option<Vec3> {
            let (ra, rb): (Vec<Vec3>, Vec<Vec3>) = c
                .reference
                .iter()
                .zip(&now)
                .filter(|(r, x)| is_finite3(r) && is_finite3(x))
                .map(|(r, x)| (*r, *x))
                .unzip();
            let (rot, t) = kabsch(&ra, &rb)?;
            Some(rot.transpose() * (g - t))
        };
        let (Some(la), Some(lb)) = (local(&ca, na), local(&cb, nb)) else {
            continue;
        };
        sum_a += la;
        sum_b += lb;
        width_sum += width;
        found_sum += (ga - gb).norm();
        n += 1;
    }
    if n == 0 {
        return Err("the carrier cluster is never complete".into());
    }
    let nf = n as f64;
    cal.insert(
        a.to_string(),
        ClusterLandmark {
            reference: ca.reference,
            landmark: sum_a / nf,
        },
    );
    cal.insert(
        b.to_string(),
        ClusterLandmark {
            reference: cb.reference,
            landmark: sum_b / nf,
        },
    );
    Ok(format!(
        "{a}, {b}: set {:.0} mm apart ({ratio:.3} × their height above the lowest marker, the reference model's proportion) about SCoRE's midpoint, which put them {:.0} mm apart (walking moves the hips too little out of the sagittal plane to place them mediolaterally)",
        width_sum / nf * 1e3,
        found_sum / nf * 1e3
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;
    use std::collections::BTreeMap;

    fn measured(tracks: BTreeMap<String, Vec<Vec3>>, frames: usize) -> Measured {
        Measured::of_tracks(frames, tracks)
    }

    fn rot(axis: Vec3, deg: f64) -> Mat3 {
        Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), deg.to_radians()).into_inner()
    }

    const CLUSTER: [[f64; 3]; 4] = [
        [0.05, 0.0, 0.08],
        [-0.04, 0.03, 0.09],
        [0.01, -0.06, 0.1],
        [0.0, 0.05, 0.12],
    ];

    /// A walking pelvis and a thigh turning about a known hip centre, a shank about a known
    /// (tilted) knee axis: (tracks, hip centre, knee point on its axis, knee axis) per frame.
    #[allow(clippy::type_complexity)]
    fn chain(frames: usize) -> (BTreeMap<String, Vec<Vec3>>, Vec<Vec3>, Vec<Vec3>, Vec<Vec3>) {
        let mut tracks: BTreeMap<String, Vec<Vec3>> = BTreeMap::new();
        let (mut hips, mut knees, mut axes) = (Vec::new(), Vec::new(), Vec::new());
        let hip_local = Vec3::new(0.02, -0.09, 0.085);
        let knee_local = Vec3::new(0.0, -0.42, 0.01); // in the thigh, from the hip centre
        let knee_axis = Vec3::new(0.1, 0.05, 1.0).normalize();
        for k in 0..frames {
            let t = k as f64 / frames as f64 * 2.0 * std::f64::consts::PI;
            let pelvis_r = rot(Vec3::y(), 5.0 * t.sin()) * rot(Vec3::z(), 4.0 * (2.0 * t).cos());
            let pelvis_t = Vec3::new(0.8 * t, 0.95 + 0.02 * (2.0 * t).sin(), 0.0);
            let thigh_r = pelvis_r
                * rot(Vec3::z(), 25.0 * t.sin())
                * rot(Vec3::x(), 12.0 * (2.0 * t).sin())
                * rot(Vec3::y(), 10.0 * t.cos());
            let hip = pelvis_r * hip_local + pelvis_t;
            let shank_r = thigh_r * rot(knee_axis, -30.0 + 30.0 * (t + 0.3).sin());
            let knee = thigh_r * knee_local + hip;
            hips.push(hip);
            knees.push(knee);
            axes.push(thigh_r * knee_axis);
            for (i, c) in CLUSTER.iter().enumerate() {
                let c = Vec3::new(c[0], c[1], c[2]);
                let mut add = |name: String, p: Vec3| tracks.entry(name).or_default().push(p);
                add(format!("P{i}"), pelvis_r * (c - Vec3::new(0.0, 0.0, 0.08)) + pelvis_t);
                add(format!("T{i}"), thigh_r * (c + Vec3::new(0.0, -0.2, 0.0)) + hip);
                add(format!("S{i}"), shank_r * (c + Vec3::new(0.0, -0.15, 0.0)) + knee);
            }
        }
        (tracks, hips, knees, axes)
    }

    fn names(p: &str) -> Vec<String> {
        (0..4).map(|i| format!("{p}{i}")).collect()
    }

    #[test]
    fn score_recovers_a_known_hip_centre() {
        let n = 200;
        let (tracks, hips, _, _) = chain(n);
        let m = measured(tracks, n);
        let f = Functional {
            kind: FunctionalKind::Ball { pair: None },
            carrier: names("P"),
            distal: names("T"),
        };
        let s = solve_joint(&f, &m).unwrap();
        let now: Vec<Vec3> = names("P").iter().map(|c| m.point(c).unwrap()[77]).collect();
        let got = s.landmark.reconstruct(&now).unwrap();
        // The weak pull toward the clusters' midpoint moves it by micrometres.
        assert!((got - hips[77]).norm() < 1e-5, "{got} vs {}", hips[77]);
    }

    #[test]
    fn a_hinge_centre_lies_on_the_known_axis_in_the_sagittal_plane_of_the_hip() {
        let n = 200;
        let (mut tracks, hips, knees, axes) = chain(n);
        // The hip centre as a landmark; 'right' from a point 0.2 m to the pelvis' left.
        tracks.insert("HJC".into(), hips.clone());
        let left: Vec<Vec3> = hips.iter().map(|h| h - Vec3::new(0.0, 0.0, 0.2)).collect();
        tracks.insert("LEFT".into(), left);
        let m = measured(tracks, n);
        let f = Functional {
            kind: FunctionalKind::Hinge {
                toward: "HJC".into(),
                right_from: ["LEFT".into(), "HJC".into()],
                distance: 0.0,
            },
            carrier: names("T"),
            distal: names("S"),
        };
        let s = solve_joint(&f, &m).unwrap();
        // The frame-0 answer: the axis line through the knee, cut by the plane through the
        // hip centre whose normal is the (mean, thigh-fixed) right direction; at frame 0 the
        // thigh-local right is the pelvis' z turned by the thigh's mean pose — check instead
        // that the result is on the true axis line at every frame.
        for k in [0, 50, 120] {
            let now: Vec<Vec3> = names("T").iter().map(|c| m.point(c).unwrap()[k]).collect();
            let got = s.landmark.reconstruct(&now).unwrap();
            let off = got - knees[k];
            let across = off - axes[k] * off.dot(&axes[k]);
            assert!(
                across.norm() < 1e-6,
                "frame {k}: {} mm off the axis",
                across.norm() * 1e3
            );
            // In line with the hip (the plane through it), within the thigh's turn from the
            // mean right direction: a few millimetres at most.
            assert!(off.norm() < 0.03, "frame {k}: {} mm along the axis", off.norm() * 1e3);
        }
        let (axis, share) = {
            let k0 = reference_frame(&m, &[&f.carrier, &f.distal]).unwrap();
            hinge_axis(&poses(&m, &f.carrier, k0).unwrap(), &poses(&m, &f.distal, k0).unwrap()).unwrap()
        };
        assert!(share > 0.999999, "{share}");
        let truth = axes[0];
        assert!(axis.cross(&truth).norm() < 1e-6, "{axis} vs {truth}");
    }
}
