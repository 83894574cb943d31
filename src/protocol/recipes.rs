//! Landmark and frame recipes: checking, dependencies, and evaluation over all frames.

use super::{Calibration, FrameSpec, LandmarkSpec};
use crate::error::Result;
use crate::math::{Mat3, Vec3, is_finite3, nan3, unit};
use crate::model::ModelTables;
use std::collections::HashMap;

/// Names a recipe reads: points (markers or landmarks) and segment frames.
#[derive(Debug, Default)]
pub(crate) struct Deps {
    pub points: Vec<String>,
    pub segments: Vec<String>,
}

/// Check that exactly one landmark kind is given, with its fields.
pub(crate) fn check_landmark(_name: &str, l: &LandmarkSpec) -> std::result::Result<(), String> {
    let kinds = [
        l.midpoint.is_some(),
        l.marker.is_some(),
        l.hip.is_some(),
        l.glenohumeral.is_some(),
        l.offset.is_some(),
        l.cluster.is_some(),
        l.chord.is_some(),
        l.normal.is_some(),
    ];
    if kinds.iter().filter(|k| **k).count() != 1 {
        return Err("give exactly one of midpoint, marker, hip, glenohumeral, offset, cluster, chord, normal".into());
    }
    if l.normal.is_some() && !l.distance.is_some_and(|d| d.is_finite() && d != 0.0) {
        return Err("normal needs distance = <metres, non-zero>".into());
    }
    if l.chord.is_some() {
        if l.proximal.is_none() || l.plane.is_none() {
            return Err("chord needs proximal = \"<joint centre>\" and plane = \"<wand marker>\"".into());
        }
        if !matches!(l.joint_width.as_deref(), Some("knee") | Some("ankle") | Some("elbow")) {
            return Err("chord needs joint_width = \"knee\", \"ankle\" or \"elbow\"".into());
        }
        if !matches!(l.side.as_deref(), Some("right") | Some("left")) {
            return Err("chord needs side = \"right\" or \"left\"".into());
        }
    }
    if let Some(m) = &l.midpoint
        && m.len() < 2
    {
        return Err("midpoint needs at least two points".into());
    }
    if let Some(h) = &l.hip {
        if !["harrington", "bell", "davis", "hara"].contains(&h.as_str()) {
            return Err(format!(
                "hip = '{h}': expected \"harrington\", \"bell\", \"davis\" or \"hara\""
            ));
        }
        if l.asis.is_none() || l.psis.as_ref().is_none_or(|p| p.is_empty() || p.len() > 2) {
            return Err("hip needs asis = [right, left] and psis = [right, left] or [sacrum]".into());
        }
        match l.side.as_deref() {
            Some("right") | Some("left") => {}
            _ => return Err("hip needs side = \"right\" or \"left\"".into()),
        }
    }
    if l.glenohumeral.is_some() && (l.width.is_none() || l.segment.is_none()) {
        return Err("glenohumeral needs width = [a, b] and segment".into());
    }
    if l.offset.is_some() && (l.from.is_none() || l.segment.is_none()) {
        return Err("offset needs from and segment".into());
    }
    if let Some(c) = &l.cluster {
        if c.len() < 3 {
            return Err("a cluster needs at least three markers".into());
        }
        if l.static_def.is_none() {
            return Err("a cluster landmark needs static = \"<marker or landmark in the static trial>\"".into());
        }
    }
    Ok(())
}

/// Check that exactly one frame construction is given, with a ζ hint where needed.
pub(crate) fn check_frame(f: &FrameSpec) -> std::result::Result<(), String> {
    let kinds = [
        f.long_y.is_some(),
        f.long_x.is_some(),
        f.pelvis.is_some(),
        f.thorax.is_some(),
    ];
    if kinds.iter().filter(|k| **k).count() != 1 {
        return Err("give exactly one of long_y, long_x, pelvis, thorax".into());
    }
    let hints = [f.right.is_some(), f.right_axis_of.is_some(), f.front.is_some()];
    if (f.long_y.is_some() || f.long_x.is_some()) && hints.iter().filter(|h| **h).count() != 1 {
        return Err("long_y / long_x need one of right = [a, b], right_axis_of = \"segment\", front = [a, b]".into());
    }
    if f.front.is_some() && f.long_y.is_none() {
        return Err("front = [a, b] goes with long_y".into());
    }
    Ok(())
}

/// What a landmark reads.
pub(crate) fn landmark_deps(l: &LandmarkSpec) -> Deps {
    let mut d = Deps::default();
    let mut p = |s: &String| d.points.push(s.clone());
    if let Some(m) = &l.midpoint {
        m.iter().for_each(&mut p);
    }
    if let Some(m) = &l.marker {
        p(m);
    }
    if l.hip.is_some() {
        l.asis.iter().flatten().for_each(&mut p);
        l.psis.iter().flatten().for_each(&mut p);
    }
    if let Some(g) = &l.glenohumeral {
        p(g);
        l.width.iter().flatten().for_each(&mut p);
    }
    if let Some(f) = &l.from {
        p(f);
    }
    if let Some(c) = &l.cluster {
        c.iter().for_each(&mut p);
    }
    if let Some(n) = &l.normal {
        n.iter().for_each(&mut p);
    }
    for s in [&l.chord, &l.proximal, &l.plane].into_iter().flatten() {
        p(s);
    }
    if let Some(s) = &l.segment {
        d.segments.push(s.clone());
    }
    d
}

/// What a frame reads.
pub(crate) fn frame_deps(f: &FrameSpec) -> Deps {
    let mut d = Deps::default();
    for a in [&f.long_y, &f.long_x, &f.right, &f.front].into_iter().flatten() {
        d.points.extend(a.iter().cloned());
    }
    if let Some(pl) = &f.pelvis {
        d.points.extend(pl.asis.iter().cloned());
        d.points.extend(pl.psis.iter().cloned());
    }
    if let Some(t) = &f.thorax {
        d.points.extend(t.top.iter().cloned());
        d.points.extend(t.bottom.iter().cloned());
    }
    if let Some(s) = &f.right_axis_of {
        d.segments.push(s.clone());
    }
    d
}

fn nan_mat() -> Mat3 {
    Mat3::from_element(f64::NAN)
}

fn get<'a>(points: &'a HashMap<String, Vec<Vec3>>, name: &str) -> &'a [Vec3] {
    points.get(name).map(Vec::as_slice).unwrap_or(&[])
}

fn at(track: &[Vec3], k: usize) -> Vec3 {
    track.get(k).copied().unwrap_or_else(nan3)
}

/// Pelvis axes from ASIS (right, left) and PSIS/sacrum: ζ right, ξ anterior, η up.
pub(crate) fn pelvis_axes(rasis: &Vec3, lasis: &Vec3, back: &Vec3) -> Option<Mat3> {
    let z = unit(&(rasis - lasis))?;
    let front = (rasis + lasis) * 0.5;
    let d = front - back;
    let x = unit(&(d - z * z.dot(&d)))?;
    let y = z.cross(&x);
    Some(Mat3::from_columns(&[x, y, z]))
}

/// Frame with η along `eta_dir` and ζ near `z_hint` (ISB long-axis construction).
pub(crate) fn long_y(eta_dir: &Vec3, z_hint: &Vec3) -> Option<Mat3> {
    let y = unit(eta_dir)?;
    let x = unit(&y.cross(z_hint))?;
    let z = x.cross(&y);
    Some(Mat3::from_columns(&[x, y, z]))
}

/// Frame with ξ along `xi_dir` and ζ near `z_hint`.
pub(crate) fn long_x(xi_dir: &Vec3, z_hint: &Vec3) -> Option<Mat3> {
    let x = unit(xi_dir)?;
    let y = unit(&z_hint.cross(&x))?;
    let z = x.cross(&y);
    Some(Mat3::from_columns(&[x, y, z]))
}

/// Hip joint centre (m) from the pelvis markers by a predictive regression.
pub(crate) fn hip_centre(method: &str, right: bool, rasis: &Vec3, lasis: &Vec3, back: &Vec3) -> Option<Vec3> {
    let a = pelvis_axes(rasis, lasis, back)?;
    let mid = (rasis + lasis) * 0.5;
    let pw = (rasis - lasis).norm() * 1e3;
    let pd = (mid - back).norm() * 1e3;
    let s = if right { 1.0 } else { -1.0 };
    let local_mm = match method {
        // Harrington et al. (2007), pelvic width and depth only.
        "harrington" => Vec3::new(-0.24 * pd - 9.9, -0.30 * pw - 10.9, s * (0.33 * pw + 7.3)),
        // Bell et al. (1990).
        _ => Vec3::new(-0.19 * pw, -0.30 * pw, s * 0.36 * pw),
    };
    Some(mid + a * local_mm * 1e-3)
}

/// Davis et al. (1991) hip joint centre as Plug-in Gait computes it, in the ISB pelvis
/// frame (ξ anterior, η up, ζ right) from the mid-ASIS, metres. `leg` and `asis_troc` are
/// this side's leg length and ASIS–trochanter distance (None: 0.1288 leg − 48.56 mm),
/// `mean_leg` both sides' mean.
pub(crate) fn davis_offset(
    right: bool,
    mean_leg: f64,
    leg: f64,
    asis_troc: Option<f64>,
    inter_asis: f64,
    marker_radius: f64,
) -> Vec3 {
    let (theta, beta) = (0.5f64, 0.314f64);
    let c = mean_leg * 0.115 - 0.0153;
    let at = asis_troc.unwrap_or(0.1288 * leg - 0.04856);
    let x = (-at - marker_radius) * beta.cos() + c * theta.cos() * beta.sin();
    let y = (-at - marker_radius) * beta.sin() - c * theta.cos() * beta.cos();
    let lateral = inter_asis / 2.0 - c * theta.sin();
    Vec3::new(x, y, if right { lateral } else { -lateral })
}

/// Hara et al. (2016, Sci Rep 6:37707) hip joint centre, the CGM2 default, in the ISB pelvis
/// frame (ξ anterior, η up, ζ right) from the mid-ASIS, metres, from this side's leg
/// length alone (m): x = 11 − 0.063 LL, y = −9 − 0.078 LL, z = ±(8 + 0.086 LL), in mm.
pub(crate) fn hara_offset(right: bool, leg: f64) -> Vec3 {
    let ll = leg * 1e3;
    let lateral = 8.0 + 0.086 * ll;
    Vec3::new(
        11.0 - 0.063 * ll,
        -9.0 - 0.078 * ll,
        if right { lateral } else { -lateral },
    ) * 1e-3
}

/// Plug-in Gait's chord function: the point J with |J − marker| = `delta`, (J − marker) ⟂
/// (J − proximal), in the plane of proximal, marker and wand, on the other side of the line
/// proximal–marker from the wand (the joint centre lies medial to the lateral marker).
pub fn chord(proximal: &Vec3, marker: &Vec3, wand: &Vec3, delta: f64) -> Option<Vec3> {
    chord_on(proximal, marker, wand, delta, false)
}

/// The chord function with the centre on the wand's side of the line proximal–marker
/// (`toward` = true) or on the other side (Plug-in Gait's knee and ankle).
pub(crate) fn chord_on(proximal: &Vec3, marker: &Vec3, wand: &Vec3, delta: f64, toward: bool) -> Option<Vec3> {
    let hk = proximal - marker;
    let d = hk.norm();
    if !(delta > 0.0 && delta < d) {
        return None;
    }
    let u = hk / d;
    let tk = wand - marker;
    let n = unit(&(tk - u * tk.dot(&u)))? * if toward { 1.0 } else { -1.0 };
    let cos_phi = delta / d;
    let sin_phi = (1.0 - cos_phi * cos_phi).sqrt();
    Some(marker + (u * cos_phi + n * sin_phi) * delta)
}

/// A subject measurement a recipe needs and lacks: what it is, its manifest key, its C3D
/// PROCESSING parameter(s).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct MissingMeasurement {
    pub what: String,
    pub key: &'static str,
    pub c3d: &'static str,
}

/// The subject measurements landmark `l` needs and `subject` lacks (none for a recipe that
/// needs none), so that every one missing is named at once.
pub(crate) fn missing_measurements(l: &LandmarkSpec, subject: &crate::trial::Anthropometry) -> Vec<MissingMeasurement> {
    let (si, side) = side_of(l);
    let mut out = Vec::new();
    let mut want = |v: Option<f64>, what: String, key: &'static str, c3d: &'static str| {
        if v.is_none() {
            out.push(MissingMeasurement { what, key, c3d });
        }
    };
    let marker = |want: &mut dyn FnMut(Option<f64>, String, &'static str, &'static str)| {
        want(
            subject.marker_diameter_m,
            "the marker diameter".into(),
            "marker_diameter_m",
            "MarkerDiameter",
        )
    };
    if l.midpoint.is_some() || l.marker.is_some() {
    } else if matches!(l.hip.as_deref(), Some("davis") | Some("hara")) {
        want(
            subject.leg_length_m[si],
            format!("the {side} leg length"),
            "leg_length_m",
            "RLegLength/LLegLength",
        );
        if l.hip.as_deref() == Some("davis") {
            marker(&mut want);
        }
    } else if l.chord.is_some() {
        match l.joint_width.as_deref() {
            Some("knee") => want(
                subject.knee_width_m[si],
                format!("the {side} knee width"),
                "knee_width_m",
                "RKneeWidth/LKneeWidth",
            ),
            Some("elbow") => want(
                subject.elbow_width_m[si],
                format!("the {side} elbow width"),
                "elbow_width_m",
                "RElbowWidth/LElbowWidth",
            ),
            _ => want(
                subject.ankle_width_m[si],
                format!("the {side} ankle width"),
                "ankle_width_m",
                "RAnkleWidth/LAnkleWidth",
            ),
        }
        marker(&mut want);
    }
    out
}

/// One error naming every missing measurement and where each can be given.
pub(crate) fn missing_measurements_error(missing: &[MissingMeasurement]) -> String {
    let mut keys: Vec<&MissingMeasurement> = Vec::new();
    for m in missing {
        if !keys.iter().any(|k| k.key == m.key) {
            keys.push(m);
        }
    }
    let whats: Vec<&str> = missing.iter().map(|m| m.what.as_str()).collect();
    format!(
        "subject measurement(s) needed: {}; give [subject] {} in the manifest, {} on the command line, or {} in the C3D PROCESSING group",
        whats.join(", "),
        keys.iter().map(|k| k.key).collect::<Vec<_>>().join(", "),
        keys.iter()
            .map(|k| format!("--{}", k.key.trim_end_matches("_m").replace('_', "-")))
            .collect::<Vec<_>>()
            .join(", "),
        keys.iter().map(|k| k.c3d).collect::<Vec<_>>().join(", ")
    )
}

/// A subject measurement a recipe needs, or an error naming it and where to give it.
fn need(v: Option<f64>, what: &str, key: &str, c3d: &str) -> Result<f64> {
    v.ok_or_else(|| {
        crate::error::Error::Trial(format!(
            "{what} is needed: give [subject] {key} in the manifest, --{} on the command line, or {c3d} in the C3D PROCESSING group",
            key.trim_end_matches("_m").replace('_', "-")
        ))
    })
}

/// The marker radius (m) from the subject's marker diameter.
fn marker_radius(subject: &crate::trial::Anthropometry) -> Result<f64> {
    Ok(need(
        subject.marker_diameter_m,
        "the marker diameter",
        "marker_diameter_m",
        "MarkerDiameter",
    )? / 2.0)
}

/// Index ([right, left]) and name of a recipe's side.
fn side_of(l: &LandmarkSpec) -> (usize, &'static str) {
    if l.side.as_deref() == Some("right") {
        (0, "right")
    } else {
        (1, "left")
    }
}

/// Evaluate one landmark over all frames.
#[allow(clippy::too_many_arguments)]
// The fields each recipe needs were checked when the protocol loaded (check_landmark).
#[allow(clippy::expect_used)]
pub(crate) fn eval_landmark(
    name: &str,
    l: &LandmarkSpec,
    points: &HashMap<String, Vec<Vec3>>,
    frames_of: &[Option<Vec<Mat3>>],
    tables: &ModelTables,
    n: usize,
    calibration: Option<&Calibration>,
    subject: &crate::trial::Anthropometry,
    warnings: &mut Vec<crate::warning::Warning>,
) -> Result<Vec<Vec3>> {
    let mut out = vec![nan3(); n];
    if let Some(m) = &l.midpoint {
        let tracks: Vec<&[Vec3]> = m.iter().map(|s| get(points, s)).collect();
        for (k, o) in out.iter_mut().enumerate() {
            *o = tracks.iter().map(|t| at(t, k)).sum::<Vec3>() / tracks.len() as f64;
        }
    } else if let Some(m) = &l.marker {
        let t = get(points, m);
        for (k, o) in out.iter_mut().enumerate() {
            *o = at(t, k);
        }
    } else if l.hip.as_deref() == Some("davis") {
        let asis = l.asis.as_ref().expect("checked");
        let psis = l.psis.as_ref().expect("checked");
        let (ra, la) = (get(points, &asis[0]), get(points, &asis[1]));
        let ps: Vec<&[Vec3]> = psis.iter().map(|s| get(points, s)).collect();
        let (si, side) = side_of(l);
        let right = si == 0;
        let legs = subject.leg_length_m;
        let leg = need(
            legs[si],
            &format!("the {side} leg length"),
            "leg_length_m",
            "RLegLength/LLegLength",
        )?;
        let mean_leg = match legs {
            [Some(r), Some(l)] => 0.5 * (r + l),
            _ => leg,
        };
        let radius = marker_radius(subject)?;
        for (k, o) in out.iter_mut().enumerate() {
            let back = ps.iter().map(|t| at(t, k)).sum::<Vec3>() / ps.len() as f64;
            let (r_asis, l_asis) = (at(ra, k), at(la, k));
            let inter_asis = subject.inter_asis_m.unwrap_or_else(|| (r_asis - l_asis).norm());
            if let Some(a) = pelvis_axes(&r_asis, &l_asis, &back) {
                let local = davis_offset(right, mean_leg, leg, subject.asis_trochanter_m[si], inter_asis, radius);
                let h = (r_asis + l_asis) * 0.5 + a * local;
                if is_finite3(&h) {
                    *o = h;
                }
            }
        }
    } else if l.hip.as_deref() == Some("hara") {
        let asis = l.asis.as_ref().expect("checked");
        let psis = l.psis.as_ref().expect("checked");
        let (ra, la) = (get(points, &asis[0]), get(points, &asis[1]));
        let ps: Vec<&[Vec3]> = psis.iter().map(|s| get(points, s)).collect();
        let (si, side) = side_of(l);
        let leg = need(
            subject.leg_length_m[si],
            &format!("the {side} leg length"),
            "leg_length_m",
            "RLegLength/LLegLength",
        )?;
        let local = hara_offset(si == 0, leg);
        for (k, o) in out.iter_mut().enumerate() {
            let back = ps.iter().map(|t| at(t, k)).sum::<Vec3>() / ps.len() as f64;
            let (r_asis, l_asis) = (at(ra, k), at(la, k));
            if let Some(a) = pelvis_axes(&r_asis, &l_asis, &back) {
                let h = (r_asis + l_asis) * 0.5 + a * local;
                if is_finite3(&h) {
                    *o = h;
                }
            }
        }
    } else if let Some(m) = &l.chord {
        let (prox, wand) = (
            get(points, l.proximal.as_deref().expect("checked")),
            get(points, l.plane.as_deref().expect("checked")),
        );
        let mk = get(points, m);
        let (si, side) = side_of(l);
        let width = match l.joint_width.as_deref() {
            Some("knee") => need(
                subject.knee_width_m[si],
                &format!("the {side} knee width"),
                "knee_width_m",
                "RKneeWidth/LKneeWidth",
            )?,
            Some("elbow") => need(
                subject.elbow_width_m[si],
                &format!("the {side} elbow width"),
                "elbow_width_m",
                "RElbowWidth/LElbowWidth",
            )?,
            _ => need(
                subject.ankle_width_m[si],
                &format!("the {side} ankle width"),
                "ankle_width_m",
                "RAnkleWidth/LAnkleWidth",
            )?,
        };
        let radius = marker_radius(subject)?;
        for (k, o) in out.iter_mut().enumerate() {
            if let Some(j) = chord_on(
                &at(prox, k),
                &at(mk, k),
                &at(wand, k),
                width / 2.0 + radius,
                l.toward_plane,
            ) {
                *o = j;
            }
        }
    } else if let Some(method) = &l.hip {
        let asis = l.asis.as_ref().expect("checked");
        let psis = l.psis.as_ref().expect("checked");
        let (ra, la) = (get(points, &asis[0]), get(points, &asis[1]));
        let ps: Vec<&[Vec3]> = psis.iter().map(|s| get(points, s)).collect();
        let right = l.side.as_deref() == Some("right");
        for (k, o) in out.iter_mut().enumerate() {
            let back = ps.iter().map(|t| at(t, k)).sum::<Vec3>() / ps.len() as f64;
            if let Some(h) = hip_centre(method, right, &at(ra, k), &at(la, k), &back)
                && is_finite3(&h)
            {
                *o = h;
            }
        }
    } else if let Some(ac) = &l.glenohumeral {
        let w = l.width.as_ref().expect("checked");
        let seg = tables
            .segment(l.segment.as_deref().expect("checked"))
            .expect("checked at load");
        let (act, w0, w1) = (get(points, ac), get(points, &w[0]), get(points, &w[1]));
        let k_ratio = l.ratio.unwrap_or(0.17);
        if let Some(f) = &frames_of[seg] {
            for (k, o) in out.iter_mut().enumerate() {
                let eta = f[k].column(1).into_owned();
                *o = at(act, k) - eta * (k_ratio * (at(w0, k) - at(w1, k)).norm());
            }
        }
    } else if let Some(off) = &l.offset {
        let seg = tables
            .segment(l.segment.as_deref().expect("checked"))
            .expect("checked at load");
        let from = get(points, l.from.as_deref().expect("checked"));
        let v = Vec3::new(off[0], off[1], off[2]);
        if let Some(f) = &frames_of[seg] {
            for (k, o) in out.iter_mut().enumerate() {
                *o = at(from, k) + f[k] * v;
            }
        }
    } else if let Some([a, b, c]) = &l.normal {
        let d = l.distance.expect("checked");
        let (pa, pb, pc) = (get(points, a), get(points, b), get(points, c));
        for (k, o) in out.iter_mut().enumerate() {
            let (xa, xb, xc) = (at(pa, k), at(pb, k), at(pc, k));
            if let Some(n) = unit(&(xb - xa).cross(&(xc - xa))) {
                *o = xa + n * d;
            }
        }
    } else if let Some(cl) = &l.cluster {
        let tracks: Vec<&[Vec3]> = cl.iter().map(|s| get(points, s)).collect();
        match calibration {
            // Static trial itself: the landmark is its static definition.
            None => {
                let s = get(points, l.static_def.as_deref().expect("checked"));
                for (k, o) in out.iter_mut().enumerate() {
                    *o = at(s, k);
                }
            }
            Some(cal) => match cal.get(name) {
                Some(c) => {
                    let mut dropped = 0;
                    for (k, o) in out.iter_mut().enumerate() {
                        let dyn_pts: Vec<Vec3> = tracks.iter().map(|t| at(t, k)).collect();
                        match c.reconstruct(&dyn_pts) {
                            Some(p) => *o = p,
                            None => dropped += 1,
                        }
                    }
                    if dropped > 0 {
                        warnings.push(crate::warning::Warning::new(
                            crate::context::Stage::Protocol,
                            crate::warning::Code::ClusterLandmark,
                            format!("{name}: cluster too incomplete in {dropped} frame(s)"),
                        ));
                    }
                }
                None => warnings.push(crate::warning::Warning::new(
                    crate::context::Stage::Protocol,
                    crate::warning::Code::ClusterLandmark,
                    format!("{name}: not calibrated (no static trial, or the static trial lacks it)"),
                )),
            },
        }
    }
    Ok(out)
}

/// Evaluate one segment frame over all frames (NaN where inputs are missing).
pub(crate) fn eval_frame(
    f: &FrameSpec,
    points: &HashMap<String, Vec<Vec3>>,
    frames_of: &[Option<Vec<Mat3>>],
    tables: &ModelTables,
    n: usize,
) -> Vec<Mat3> {
    let hint_of = |k: usize| -> Vec3 {
        if let Some(r) = &f.right {
            at(get(points, &r[1]), k) - at(get(points, &r[0]), k)
        } else if let Some(s) = &f.right_axis_of {
            match tables.segment(s).and_then(|i| frames_of[i].as_ref()) {
                Some(fr) => fr[k].column(2).into_owned(),
                None => nan3(),
            }
        } else if let (Some(fr), Some([p, d])) = (&f.front, &f.long_y) {
            // ζ = ξ × η with ξ the front hint and η the long axis.
            let front = at(get(points, &fr[1]), k) - at(get(points, &fr[0]), k);
            front.cross(&(at(get(points, p), k) - at(get(points, d), k)))
        } else {
            nan3()
        }
    };
    (0..n)
        .map(|k| {
            // "Level": the vertical (ISB η of the lab) component removed.
            let level = |mut v: Vec3| {
                if f.level {
                    v.y = 0.0;
                }
                v
            };
            let m = if let Some([p, d]) = &f.long_y {
                long_y(&level(at(get(points, p), k) - at(get(points, d), k)), &hint_of(k))
            } else if let Some([b, fr]) = &f.long_x {
                long_x(&level(at(get(points, fr), k) - at(get(points, b), k)), &hint_of(k))
            } else if let Some(pl) = &f.pelvis {
                let back = pl.psis.iter().map(|s| at(get(points, s), k)).sum::<Vec3>() / pl.psis.len() as f64;
                pelvis_axes(
                    &at(get(points, &pl.asis[0]), k),
                    &at(get(points, &pl.asis[1]), k),
                    &back,
                )
            } else if let Some(t) = &f.thorax {
                let top = (at(get(points, &t.top[0]), k) + at(get(points, &t.top[1]), k)) * 0.5;
                let bottom = (at(get(points, &t.bottom[0]), k) + at(get(points, &t.bottom[1]), k)) * 0.5;
                let front_back = at(get(points, &t.top[0]), k) - at(get(points, &t.top[1]), k);
                unit(&(top - bottom)).and_then(|y| {
                    let z = unit(&front_back.cross(&y))?;
                    Some(Mat3::from_columns(&[y.cross(&z), y, z]))
                })
            } else {
                None
            };
            m.filter(|m| m.iter().all(|v| v.is_finite())).unwrap_or_else(nan_mat)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every measurement the recipes lack is named in one error, each key once, with where
    /// to give it; a measurement given is not asked for.
    #[test]
    fn every_missing_measurement_is_named_at_once() {
        let knee = LandmarkSpec {
            chord: Some("RKNE".into()),
            joint_width: Some("knee".into()),
            side: Some("right".into()),
            ..Default::default()
        };
        let hip = LandmarkSpec {
            hip: Some("davis".into()),
            side: Some("left".into()),
            ..Default::default()
        };
        let ankle = LandmarkSpec {
            chord: Some("LANK".into()),
            side: Some("left".into()),
            ..Default::default()
        };
        let subject = crate::trial::Anthropometry {
            knee_width_m: [None, Some(0.1)],
            ..Default::default()
        };
        let mut all: Vec<MissingMeasurement> = Vec::new();
        for l in [&knee, &hip, &ankle] {
            for m in missing_measurements(l, &subject) {
                if !all.contains(&m) {
                    all.push(m);
                }
            }
        }
        let whats: Vec<&str> = all.iter().map(|m| m.what.as_str()).collect();
        assert_eq!(
            whats,
            [
                "the right knee width",
                "the marker diameter",
                "the left leg length",
                "the left ankle width"
            ]
        );
        let e = missing_measurements_error(&all);
        for needle in [
            "knee_width_m, marker_diameter_m, leg_length_m, ankle_width_m",
            "--knee-width, --marker-diameter, --leg-length, --ankle-width",
            "RAnkleWidth/LAnkleWidth",
        ] {
            assert!(e.contains(needle), "{e}");
        }
        let given = crate::trial::Anthropometry {
            leg_length_m: [Some(0.9), Some(0.9)],
            marker_diameter_m: Some(0.014),
            ..Default::default()
        };
        assert!(missing_measurements(&hip, &given).is_empty());
        assert!(missing_measurements(&LandmarkSpec::default(), &subject).is_empty());
    }
}
