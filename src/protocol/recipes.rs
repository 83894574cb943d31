//! Landmark and frame recipes: checking, dependencies, and evaluation over all frames.

use super::FrameSpec;
use crate::math::{Mat3, Vec3, nan3, unit};
use crate::model::ModelTables;
use std::collections::HashMap;

/// Names a recipe reads: points (markers or landmarks) and segment frames.
#[derive(Debug, Default)]
pub(crate) struct Deps {
    pub points: Vec<String>,
    pub segments: Vec<String>,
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

/// The chord function with Plug-in Gait's rotation offset `beta` (rad; its `ThighRotation`
/// at the knee, `ShankRotation` at the ankle, the left side's negated as Plug-in Gait
/// stores them): the centre turned about the line proximal–marker until the wand, seen
/// along the segment's axis from the centre, lies `beta` from the marker. 0 is
/// [`chord_on`]. Solved by the secant method on the turn (pyCGM2 bisects the same angle).
pub(crate) fn chord_offset(
    proximal: &Vec3,
    marker: &Vec3,
    wand: &Vec3,
    delta: f64,
    toward: bool,
    beta: f64,
) -> Option<Vec3> {
    let p0 = chord_on(proximal, marker, wand, delta, toward)?;
    if beta == 0.0 {
        return Some(p0);
    }
    let u = unit(&(proximal - marker))?;
    let axial = (p0 - marker).dot(&u) * u;
    let radial = p0 - marker - axial;
    let at = |psi: f64| -> Vec3 {
        let (s, c) = psi.sin_cos();
        marker + axial + radial * c + u.cross(&radial) * s
    };
    // The wand's angle from the marker about the bone axis seen from the centre, signed.
    let seen = |p: &Vec3| -> Option<f64> {
        let bone = proximal - p;
        let proj = |x: Vec3| bone.cross(&x.cross(&bone));
        let (pc, pb) = (proj(wand - p), proj(marker - p));
        let cos = (pc.dot(&pb) / (pc.norm() * pb.norm())).clamp(-1.0, 1.0);
        let sign = pc.cross(&pb).dot(&bone).signum();
        cos.is_finite().then(|| sign * cos.acos())
    };
    let f = |psi: f64| seen(&at(psi)).map(|a| a - beta);
    let (mut x0, mut x1) = (0.0, beta);
    let (mut f0, mut f1) = (f(x0)?, f(x1)?);
    for _ in 0..30 {
        if f1.abs() < 1e-12 || f1 == f0 {
            break;
        }
        let x2 = x1 - f1 * (x1 - x0) / (f1 - f0);
        (x0, f0) = (x1, f1);
        x1 = x2;
        f1 = f(x1)?;
    }
    (f1.abs() < 1e-9).then(|| at(x1))
}

/// A subject measurement a recipe needs and lacks: what it is, its manifest key, its C3D
/// PROCESSING parameter(s).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct MissingMeasurement {
    pub what: String,
    pub key: &'static str,
    pub c3d: &'static str,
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
    use crate::protocol::{Landmark, LandmarkSpec};

    /// With a rotation offset the chord's centre keeps its two conditions (the width from
    /// the marker, square to the segment axis) and the wand is seen `beta` from the marker
    /// about that axis — pyCGM2's definition — both signs; 0 is the plain chord.
    #[test]
    fn the_offset_chord_turns_the_centre_by_the_offset() {
        let hip = Vec3::new(0.0, 0.9, 0.1);
        let knee_marker = Vec3::new(0.02, 0.5, 0.15);
        let wand = Vec3::new(0.03, 0.7, 0.19);
        let delta = 0.058;
        let plain = chord_on(&hip, &knee_marker, &wand, delta, false).unwrap();
        assert_eq!(chord_offset(&hip, &knee_marker, &wand, delta, false, 0.0), Some(plain));
        for beta in [0.1, -0.06] {
            let p = chord_offset(&hip, &knee_marker, &wand, delta, false, beta).unwrap();
            assert!(((p - knee_marker).norm() - delta).abs() < 1e-12);
            assert!((p - knee_marker).dot(&(hip - p)).abs() < 1e-12);
            let bone = hip - p;
            let proj = |x: Vec3| bone.cross(&x.cross(&bone));
            let (pc, pb) = (proj(wand - p), proj(knee_marker - p));
            let seen = pc.cross(&pb).dot(&bone).signum() * (pc.dot(&pb) / (pc.norm() * pb.norm())).acos();
            assert!((seen - beta).abs() < 1e-9, "{seen} vs {beta}");
            assert!((p - plain).norm() > 1e-3, "the centre moved");
        }
    }

    /// Every measurement the recipes lack is named in one error, each key once, with where
    /// to give it; a measurement given is not asked for.
    #[test]
    fn every_missing_measurement_is_named_at_once() {
        let knee = LandmarkSpec {
            chord: Some("RKNE".into()),
            proximal: Some("R_HJC".into()),
            plane: Some("RTHI".into()),
            joint_width: Some("knee".into()),
            side: Some("right".into()),
            ..Default::default()
        };
        let hip = LandmarkSpec {
            hip: Some("davis".into()),
            asis: Some(["RASI".into(), "LASI".into()]),
            psis: Some(vec!["SACR".into()]),
            side: Some("left".into()),
            ..Default::default()
        };
        let ankle = LandmarkSpec {
            chord: Some("LANK".into()),
            proximal: Some("L_KJC".into()),
            plane: Some("LTIB".into()),
            joint_width: Some("ankle".into()),
            side: Some("left".into()),
            ..Default::default()
        };
        let subject = crate::trial::Anthropometry {
            knee_width_m: [None, Some(0.1)],
            ..Default::default()
        };
        let tables = crate::model::ModelTables::process().unwrap();
        let typed = |l: &LandmarkSpec| Landmark::from_spec(l, &tables).unwrap();
        let (knee, hip, ankle) = (typed(&knee), typed(&hip), typed(&ankle));
        let mut all: Vec<MissingMeasurement> = Vec::new();
        for l in [&knee, &hip, &ankle] {
            for m in l.missing_measurements(&subject) {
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
        assert!(hip.missing_measurements(&given).is_empty());
        assert!(
            Landmark::Marker("RKNE".into())
                .missing_measurements(&subject)
                .is_empty()
        );
        // A recipe without the fields its kind needs is refused when the protocol loads.
        let e = Landmark::from_spec(
            &LandmarkSpec {
                chord: Some("RKNE".into()),
                ..Default::default()
            },
            &tables,
        )
        .unwrap_err();
        assert!(e.contains("proximal"), "{e}");
    }
}
