//! Subject measurements no source gives, estimated so that a capture goes as far as its
//! data allow — each with its method, which the report names:
//!
//! - **from the capture software's own joint centres** (Plug-in Gait's `RFEP`/`RFEO`/`RTIO`,
//!   pyCGM2's `RHJC…`, Cortex's `VRHI…`): the protocol's recipes inverted. The chord
//!   function places a knee or ankle centre at |J − marker| = width/2 + marker radius, so the
//!   median of that distance over the frames gives width/2 + r; Davis's hip centre is linear
//!   in the leg lengths and the marker radius (in the pelvis frame), so the vendor's hip
//!   centres give both by least squares. Together: the marker diameter, leg lengths and
//!   knee/ankle widths that make the recipes reproduce the vendor's centres.
//! - **from the markers** (the static trial, else the walk's frames): the leg length from
//!   the ASIS–lateral-malleolus distance, the joint widths as fractions of it
//!   (data/subject/estimates.csv: the method's factors and their errors on captures whose
//!   values are known).
//! - **the default** marker diameter, 14 mm (the common marker), when nothing determines it.

use super::landmark::{HipMethod, JointWidth, Landmark, RecipeSide};
use super::{Protocol, recipes};
use crate::math::{Mat3, Vec3, is_finite3};
use crate::trial::subject::{Key, SubjectSource};
use crate::trial::{Anthropometry, MarkerData, MarkerTrack, Side, Trial};

/// An estimated subject value.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub key: Key,
    pub value: f64,
    pub source: SubjectSource,
    /// How, in a sentence.
    pub how: String,
}

/// The largest RMS (m) of a Davis fit to the vendor's hip centres taken as Davis's.
const HIP_FIT_RMS_M: f64 = 0.003;

/// Marker radii (m) a fit may give: 6–30 mm markers.
const MARKER_RADIUS_M: (f64, f64) = (0.003, 0.015);

/// The marker diameter when nothing determines it (m): the common 14 mm marker.
pub const DEFAULT_MARKER_DIAMETER_M: f64 = 0.014;

fn side_of(s: RecipeSide) -> Side {
    match s {
        RecipeSide::Right => Side::Right,
        RecipeSide::Left => Side::Left,
    }
}

fn width_key(w: JointWidth, s: Side) -> Key {
    match w {
        JointWidth::Knee => Key::KneeWidth(s),
        JointWidth::Ankle => Key::AnkleWidth(s),
        JointWidth::Elbow => Key::ElbowWidth(s),
    }
}

/// The subject measurements the protocol's recipes need and `subject` lacks.
pub fn needed(p: &Protocol, subject: &Anthropometry) -> Vec<Key> {
    let mut out: Vec<Key> = Vec::new();
    for l in p.landmarks.values() {
        for k in l.needed_keys() {
            let have = crate::trial::Subject {
                mass_kg: None,
                height_m: None,
                source: String::new(),
                anthropometry: *subject,
                sources: Default::default(),
            };
            if k.get(&have).is_none() && !out.contains(&k) {
                out.push(k);
            }
        }
    }
    out
}

/// Estimates of every measurement `subject` lacks that `p` needs (see the module notes).
pub fn estimate(trial: &Trial, p: &Protocol, subject: &Anthropometry) -> Vec<Estimate> {
    let want = needed(p, subject);
    if want.is_empty() {
        return Vec::new();
    }
    let mut have = *subject;
    let mut out = from_vendor_centres(trial, p, &mut have, &want);
    if needed(p, &have).contains(&Key::MarkerDiameter) {
        have.marker_diameter_m = Some(DEFAULT_MARKER_DIAMETER_M);
        out.push(Estimate {
            key: Key::MarkerDiameter,
            value: DEFAULT_MARKER_DIAMETER_M,
            source: SubjectSource::Default,
            how: "the common 14 mm marker (nothing in the capture determines it)".into(),
        });
        // With it, the vendor's knee and ankle centres still give the widths.
        let still = needed(p, &have);
        out.extend(from_vendor_centres(trial, p, &mut have, &still));
    }
    let still = needed(p, &have);
    out.extend(from_markers(trial, p, &mut have, &still));
    out
}

/// The track of a vendor joint centre of `joint` ("hip", "knee", "ankle") on `side`.
fn vendor_track<'a>(trial: &'a Trial, side: Side, joint: &str) -> Option<&'a MarkerTrack> {
    crate::trial::points::vendor_centre(trial, if side == Side::Right { 'R' } else { 'L' }, joint)
}

fn track<'a>(m: &'a MarkerData, name: &str) -> Option<&'a [Vec3]> {
    m.markers
        .iter()
        .find(|t| t.name == name)
        .map(|t| t.positions.as_slice())
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// The protocol marker `name` in the trial (its own name or an alias).
fn marker<'a>(trial: &'a Trial, p: &Protocol, name: &str) -> Option<&'a [Vec3]> {
    p.names_for(name).find_map(|n| track(&trial.markers, n))
}

/// Davis's hip centre in the pelvis frame is `base + J · [leg_r, leg_l, r]` (linear): the
/// constant part and the Jacobian of one side, with the inter-ASIS distance `iad`.
fn davis_linear(right: bool, asis_troc_given: Option<f64>, iad: f64) -> (Vec3, nalgebra::Matrix3<f64>) {
    // x = (−at − r) cos β + c cos θ sin β; y = (−at − r) sin β − c cos θ cos β;
    // z = ±(iad/2 − c sin θ); c = 0.115 mean_leg − 0.0153; at = 0.1288 leg − 0.04856.
    let (theta, beta) = (0.5f64, 0.314f64);
    let s = if right { 1.0 } else { -1.0 };
    let (mine, other) = if right { (0, 1) } else { (1, 0) };
    let mut j = nalgebra::Matrix3::zeros();
    let dc = 0.115 * 0.5; // ∂c/∂leg of either side (mean of the two)
    let dat = if asis_troc_given.is_some() { 0.0 } else { 0.1288 };
    let at0 = asis_troc_given.unwrap_or(-0.04856);
    let c0 = -0.0153;
    let base = Vec3::new(
        -at0 * beta.cos() + c0 * theta.cos() * beta.sin(),
        -at0 * beta.sin() - c0 * theta.cos() * beta.cos(),
        s * (iad / 2.0 - c0 * theta.sin()),
    );
    // Columns: leg_r, leg_l, r.
    for (col, d_at) in [(mine, dat), (other, 0.0)] {
        j[(0, col)] = -d_at * beta.cos() + dc * theta.cos() * beta.sin();
        j[(1, col)] = -d_at * beta.sin() - dc * theta.cos() * beta.cos();
        j[(2, col)] = -s * dc * theta.sin();
    }
    j[(0, 2)] = -beta.cos();
    j[(1, 2)] = -beta.sin();
    (base, j)
}

/// The vendor's hip centre, mean over the frames, in the pelvis frame from mid-ASIS, and
/// the mean inter-ASIS distance.
fn hip_local(trial: &Trial, p: &Protocol, asis: &[String; 2], psis: &[String], side: Side) -> Option<(Vec3, f64)> {
    let v = vendor_track(trial, side, "hip")?;
    let (ra, la) = (marker(trial, p, &asis[0])?, marker(trial, p, &asis[1])?);
    let ps: Vec<&[Vec3]> = psis.iter().map(|n| marker(trial, p, n)).collect::<Option<_>>()?;
    let (mut sum, mut iad, mut n) = (Vec3::zeros(), 0.0, 0usize);
    for k in 0..v.positions.len().min(ra.len()).min(la.len()) {
        let back = ps
            .iter()
            .map(|t| t.get(k).copied().unwrap_or(Vec3::repeat(f64::NAN)))
            .sum::<Vec3>()
            / ps.len() as f64;
        let (r, l, h) = (ra[k], la[k], v.positions[k]);
        if !(is_finite3(&r) && is_finite3(&l) && is_finite3(&h) && is_finite3(&back)) {
            continue;
        }
        let Some(a): Option<Mat3> = recipes::pelvis_axes(&r, &l, &back) else {
            continue;
        };
        sum += a.transpose() * (h - (r + l) * 0.5);
        iad += (r - l).norm();
        n += 1;
    }
    (n >= 3).then(|| (sum / n as f64, iad / n as f64))
}

/// Estimates from the vendor's joint centres (see the module notes): the Davis hips first
/// (leg lengths, marker radius), then the chord joints (widths, or the radius from widths).
fn from_vendor_centres(trial: &Trial, p: &Protocol, have: &mut Anthropometry, want: &[Key]) -> Vec<Estimate> {
    let mut out = davis_fit(trial, p, have, want);
    out.extend(chord_fit(trial, p, have, want));
    out
}

/// Leg lengths and the marker radius that make Davis's hips reproduce the vendor's, by
/// least squares (the recipe is linear in them).
fn davis_fit(trial: &Trial, p: &Protocol, have: &mut Anthropometry, want: &[Key]) -> Vec<Estimate> {
    let mut out = Vec::new();
    let vendor_name = |side: Side, joint: &str| vendor_track(trial, side, joint).map(|t| t.name.clone());
    // 1. Davis hips: leg lengths and the marker radius by least squares.
    let mut rows: Vec<(Vec3, nalgebra::Matrix3<f64>, Vec3)> = Vec::new();
    let mut names = Vec::new();
    for (joint, l) in p
        .file
        .joints
        .iter()
        .filter_map(|(j, name)| Some((j, p.landmarks.get(name)?)))
    {
        if let Landmark::Hip {
            method: HipMethod::Davis,
            asis,
            psis,
            side,
        } = l
        {
            let side = side_of(*side);
            let Some((local, iad_markers)) = hip_local(trial, p, asis, psis, side) else {
                continue;
            };
            let iad = have.inter_asis_m.unwrap_or(iad_markers);
            let (base, j) = davis_linear(side == Side::Right, have.asis_trochanter_m[side.index()], iad);
            rows.push((base, j, local));
            names.extend(vendor_name(side, "hip").map(|n| format!("{n} ({joint})")));
        }
    }
    if !rows.is_empty() {
        // Unknowns: those of leg_r, leg_l, r not given; the given ones move to the right.
        let given = [
            have.leg_length_m[0],
            have.leg_length_m[1],
            have.marker_diameter_m.map(|d| d / 2.0),
        ];
        let free: Vec<usize> = (0..3).filter(|&i| given[i].is_none()).collect();
        if !free.is_empty() {
            let mut a = nalgebra::DMatrix::<f64>::zeros(3 * rows.len(), free.len());
            let mut b = nalgebra::DVector::<f64>::zeros(3 * rows.len());
            for (ri, (base, j, local)) in rows.iter().enumerate() {
                for d in 0..3 {
                    let mut rhs = local[d] - base[d];
                    for (c, g) in given.iter().enumerate() {
                        if let Some(g) = g {
                            rhs -= j[(d, c)] * g;
                        }
                    }
                    b[3 * ri + d] = rhs;
                    for (fi, &c) in free.iter().enumerate() {
                        a[(3 * ri + d, fi)] = j[(d, c)];
                    }
                }
            }
            if let Some(svd) = nalgebra::linalg::SVD::try_new(a.clone(), true, true, 1e-12, 200)
                && svd.rank(1e-9) == free.len()
                && let Ok(x) = svd.solve(&b, 1e-12)
                && let resid = (&a * &x - &b).norm() / (b.len() as f64).sqrt()
                // The vendor placed its hips by Davis's regression (as Plug-in Gait): the fit
                // reproduces them to millimetres and the diameter is a marker's. Otherwise
                // (Cortex's own method, say) nothing is taken from them.
                && resid < HIP_FIT_RMS_M
                && free.iter().zip(x.iter()).all(|(&c, &v)| c < 2 || (MARKER_RADIUS_M.0..=MARKER_RADIUS_M.1).contains(&v))
            {
                let how = format!(
                    "Davis hip centres fitted to the capture software's {} (RMS {:.1} mm)",
                    names.join(", "),
                    resid * 1e3
                );
                for (fi, &c) in free.iter().enumerate() {
                    let (key, value) = match c {
                        0 => (Key::LegLength(Side::Right), x[fi]),
                        1 => (Key::LegLength(Side::Left), x[fi]),
                        _ => (Key::MarkerDiameter, 2.0 * x[fi]),
                    };
                    if !want.contains(&key) || key.valid(value).is_err() {
                        continue;
                    }
                    set(have, key, value);
                    out.push(Estimate {
                        key,
                        value,
                        source: SubjectSource::Estimated("vendor_joint_centres".into()),
                        how: how.clone(),
                    });
                }
            }
        }
    }
    out
}

/// Widths (or the marker radius, widths given) that make the chord recipes reproduce the
/// vendor's knee and ankle centres: width/2 + r = the median |vendor centre − marker|.
fn chord_fit(trial: &Trial, p: &Protocol, have: &mut Anthropometry, want: &[Key]) -> Vec<Estimate> {
    let mut out = Vec::new();
    let mut chords: Vec<(Key, f64, String)> = Vec::new();
    for (joint, l) in p
        .file
        .joints
        .iter()
        .filter_map(|(j, name)| Some((j, chord_of(p, name)?)))
    {
        let Landmark::Chord {
            marker: m, width, side, ..
        } = l
        else {
            continue;
        };
        let side = side_of(*side);
        let kind = joint.split_once('_').map_or(joint.as_str(), |(_, k)| k);
        let (Some(v), Some(mk)) = (vendor_track(trial, side, kind), marker(trial, p, m)) else {
            continue;
        };
        let d: Vec<f64> = v.positions.iter().zip(mk).map(|(a, b)| (a - b).norm()).collect();
        if let Some(delta) = median(d) {
            chords.push((width_key(*width, side), delta, format!("|{} − {m}|", v.name)));
        }
    }
    if have.marker_diameter_m.is_none() && want.contains(&Key::MarkerDiameter) {
        // Widths given: each chord joint gives r = delta − width/2.
        let rs: Vec<f64> = chords
            .iter()
            .filter_map(|(k, delta, _)| {
                let w = width_of(have, *k)?;
                Some(delta - w / 2.0)
            })
            .collect();
        if let Some(r) = median(rs.clone()).filter(|r| *r > 0.001 && *r < 0.025) {
            have.marker_diameter_m = Some(2.0 * r);
            out.push(Estimate {
                key: Key::MarkerDiameter,
                value: 2.0 * r,
                source: SubjectSource::Estimated("vendor_joint_centres".into()),
                how: format!(
                    "chord function inverted on the capture software's knee and ankle centres (r = |centre − marker| − width/2, median of {} joint(s))",
                    rs.len()
                ),
            });
        }
    }
    if let Some(d) = have.marker_diameter_m {
        for (k, delta, how) in &chords {
            if want.contains(k) && width_of(have, *k).is_none() {
                let w = 2.0 * (delta - d / 2.0);
                if k.valid(w).is_ok() {
                    set(have, *k, w);
                    out.push(Estimate {
                        key: *k,
                        value: w,
                        source: SubjectSource::Estimated("vendor_joint_centres".into()),
                        how: format!("chord function inverted: 2 × (median {how} − marker radius)"),
                    });
                }
            }
        }
    }
    out
}

/// The chord recipe behind landmark `name`: itself, or a cluster landmark's static
/// definition (CGM2's knee and ankle centres, calibrated by the chord on the static trial).
fn chord_of<'a>(p: &'a Protocol, name: &str) -> Option<&'a Landmark> {
    match p.landmarks.get(name)? {
        l @ Landmark::Chord { .. } => Some(l),
        Landmark::Cluster { static_def, .. } => match p.landmarks.get(static_def)? {
            l @ Landmark::Chord { .. } => Some(l),
            _ => None,
        },
        _ => None,
    }
}

fn width_of(a: &Anthropometry, k: Key) -> Option<f64> {
    match k {
        Key::KneeWidth(s) => a.knee_width_m[s.index()],
        Key::AnkleWidth(s) => a.ankle_width_m[s.index()],
        Key::ElbowWidth(s) => a.elbow_width_m[s.index()],
        _ => None,
    }
}

fn set(a: &mut Anthropometry, k: Key, v: f64) {
    let mut s = crate::trial::Subject {
        mass_kg: None,
        height_m: None,
        source: String::new(),
        anthropometry: *a,
        sources: Default::default(),
    };
    k.set(&mut s, v);
    *a = s.anthropometry;
}

/// Leg length per unit ASIS–lateral-malleolus distance between marker centres, and the joint
/// widths per unit leg length (data/subject/estimates.csv).
struct Factors {
    leg: f64,
    knee: f64,
    ankle: f64,
    elbow: f64,
}

fn factors() -> Factors {
    let mut f = Factors {
        leg: 0.92,
        knee: 0.125,
        ankle: 0.075,
        elbow: 0.10,
    };
    if let Ok((_, text)) = crate::data::Data::process().files.read("subject/estimates.csv") {
        for line in text.lines().filter(|l| !l.starts_with('#')) {
            let mut it = line.split(',');
            let (Some(name), Some(v)) = (it.next(), it.next().and_then(|v| v.trim().parse::<f64>().ok())) else {
                continue;
            };
            match name.trim() {
                "leg_per_asis_ankle" => f.leg = v,
                "knee_width_per_leg" => f.knee = v,
                "ankle_width_per_leg" => f.ankle = v,
                "elbow_width_per_leg" => f.elbow = v,
                _ => {}
            }
        }
    }
    f
}

/// Estimates from the markers: the static trial, else the walk (see the module notes).
/// The ASIS (`asis`) or lateral ankle marker of a side, as the protocol names them: its
/// hip recipe's ASIS and its ankle chord's marker, then Plug-in Gait's names.
fn leg_marker_names(p: &Protocol, side: Side, asis: bool, letter: &str) -> Vec<String> {
    let mut names = Vec::new();
    for l in p.landmarks.values() {
        match l {
            Landmark::Hip { asis: a, .. } if asis => {
                names.push(a[if side == Side::Right { 0 } else { 1 }].clone());
            }
            Landmark::Chord {
                marker,
                width: JointWidth::Ankle,
                side: s,
                ..
            } if !asis && side_of(*s) == side => names.push(marker.clone()),
            _ => {}
        }
    }
    names.push(format!("{letter}{}", if asis { "ASI" } else { "ANK" }));
    names.dedup();
    names
}

fn from_markers(trial: &Trial, p: &Protocol, have: &mut Anthropometry, want: &[Key]) -> Vec<Estimate> {
    let f = factors();
    let (data, which) = match &trial.static_markers {
        Some(s) => (s, "static trial"),
        None => (&trial.markers, "walking trial (median over its frames)"),
    };
    let mut out = Vec::new();
    let pick = |names: &[String]| names.iter().find_map(|n| p.names_for(n).find_map(|a| track(data, a)));
    for side in [Side::Right, Side::Left] {
        let (s, other) = if side == Side::Right {
            ("R", "right")
        } else {
            ("L", "left")
        };
        let leg_key = Key::LegLength(side);
        let mut leg = have.leg_length_m[side.index()];
        if leg.is_none()
            && (want.contains(&leg_key)
                || want
                    .iter()
                    .any(|k| matches!(k, Key::KneeWidth(x) | Key::AnkleWidth(x) | Key::ElbowWidth(x) if *x == side)))
            && let (Some(asis), Some(ank)) = (
                pick(&leg_marker_names(p, side, true, s)),
                pick(&leg_marker_names(p, side, false, s)),
            )
            && let Some(dist) = median(asis.iter().zip(ank).map(|(a, b)| (a - b).norm()).collect())
        {
            let v = f.leg * dist;
            leg = Some(v);
            if want.contains(&leg_key) && leg_key.valid(v).is_ok() {
                have.leg_length_m[side.index()] = Some(v);
                out.push(Estimate {
                    key: leg_key,
                    value: v,
                    source: SubjectSource::Estimated("markers".into()),
                    how: format!(
                        "{:.3} × |ASIS − lateral ankle marker| ({:.0} mm) on the {which} (data/subject/estimates.csv)",
                        f.leg,
                        dist * 1e3
                    ),
                });
            }
        }
        let Some(leg) = leg else { continue };
        for (w, k) in [
            (JointWidth::Knee, f.knee),
            (JointWidth::Ankle, f.ankle),
            (JointWidth::Elbow, f.elbow),
        ] {
            let key = width_key(w, side);
            if want.contains(&key) && width_of(have, key).is_none() {
                let v = k * leg;
                set(have, key, v);
                out.push(Estimate {
                    key,
                    value: v,
                    source: SubjectSource::Estimated("leg_length_ratio".into()),
                    how: format!(
                        "{k:.3} × the {other} leg length ({:.0} mm; data/subject/estimates.csv)",
                        leg * 1e3
                    ),
                });
            }
        }
    }
    out
}
