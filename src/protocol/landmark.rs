//! A protocol's landmark recipes as typed values: each [`LandmarkSpec`] of the file (its
//! optional fields, as a person writes them) checked once, when the protocol loads, into one
//! [`Landmark`] kind with exactly the fields it needs — so evaluating it needs no `expect`.

use super::LandmarkSpec;
use super::recipes::{self, Deps, MissingMeasurement};
use crate::error::Result;
use crate::math::{Mat3, Vec3, is_finite3, nan3, unit};
use crate::model::ModelTables;
use std::collections::HashMap;

/// A side of the body, as a recipe names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecipeSide {
    Right,
    Left,
}

impl RecipeSide {
    fn parse(s: Option<&str>, what: &str) -> std::result::Result<RecipeSide, String> {
        match s {
            Some("right") => Ok(RecipeSide::Right),
            Some("left") => Ok(RecipeSide::Left),
            _ => Err(format!("{what} needs side = \"right\" or \"left\"")),
        }
    }
    /// Index into [right, left] values.
    pub fn index(self) -> usize {
        match self {
            RecipeSide::Right => 0,
            RecipeSide::Left => 1,
        }
    }
    fn name(self) -> &'static str {
        match self {
            RecipeSide::Right => "right",
            RecipeSide::Left => "left",
        }
    }
}

/// Predictive hip joint centre methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HipMethod {
    /// Harrington et al. (2007): pelvic width and depth.
    Harrington,
    /// Bell et al. (1990).
    Bell,
    /// Davis et al. (1991) as Plug-in Gait computes it: leg length, marker diameter.
    Davis,
    /// Hara et al. (2016): leg length alone (CGM2).
    Hara,
}

/// The subject width the chord function uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointWidth {
    Knee,
    Ankle,
    Elbow,
}

/// Plug-in Gait's wand rotation offset of a chord (rad): `ThighRotation` at the knee,
/// `ShankRotation` at the ankle, 0 when not given; the left side's negated, as Plug-in Gait
/// stores them (pyCGM2: `LeftThighRotationOffset = −LeftThighRotation`).
fn rotation_offset(width: JointWidth, side: RecipeSide, subject: &crate::trial::Anthropometry) -> f64 {
    let i = if side == RecipeSide::Left { 1 } else { 0 };
    let v = match width {
        JointWidth::Knee => subject.thigh_rotation_rad[i],
        JointWidth::Ankle => subject.shank_rotation_rad[i],
        JointWidth::Elbow => None,
    };
    let v = v.unwrap_or(0.0);
    if side == RecipeSide::Left { -v } else { v }
}

/// A model segment a recipe reads the frame of: its key and index in the model tables.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Segment {
    pub key: String,
    pub index: usize,
}

/// One landmark recipe.
#[derive(Debug, Clone, PartialEq)]
pub enum Landmark {
    /// Mean of two or more points.
    Midpoint(Vec<String>),
    /// Another name for one marker.
    Marker(String),
    /// A predictive hip joint centre from [right ASIS, left ASIS] and [right PSIS, left
    /// PSIS] or [sacrum].
    Hip {
        method: HipMethod,
        asis: [String; 2],
        psis: Vec<String>,
        side: RecipeSide,
    },
    /// Plug-in Gait's chord function from a lateral marker (see [`recipes::chord_on`]).
    Chord {
        marker: String,
        proximal: String,
        plane: String,
        toward_plane: bool,
        width: JointWidth,
        side: RecipeSide,
    },
    /// Glenohumeral centre below an acromioclavicular marker: AC − ratio·|w₀ − w₁|·η of
    /// `segment`.
    Glenohumeral {
        acromion: String,
        width: [String; 2],
        segment: Segment,
        ratio: f64,
    },
    /// An offset (m) in `segment`'s frame from a point.
    Offset {
        from: String,
        segment: Segment,
        offset: Vec3,
    },
    /// The point `distance` from a along the normal (b − a) × (c − a).
    Normal { points: [String; 3], distance: f64 },
    /// Carried by a technical cluster, calibrated on the static trial where it is
    /// `static_def`.
    Cluster { markers: Vec<String>, static_def: String },
    /// Found from the motion of clusters over the walk, carried by the first cluster.
    Functional(super::functional::Functional),
}

impl Landmark {
    /// The recipe a file gives, checked: exactly one kind, with the fields that kind needs.
    pub fn from_spec(l: &LandmarkSpec, tables: &ModelTables) -> std::result::Result<Landmark, String> {
        let kinds = [
            l.midpoint.is_some(),
            l.marker.is_some(),
            l.hip.is_some(),
            l.glenohumeral.is_some(),
            l.offset.is_some(),
            l.cluster.is_some(),
            l.chord.is_some(),
            l.normal.is_some(),
            l.functional.is_some(),
        ];
        if kinds.iter().filter(|k| **k).count() != 1 {
            return Err(
                "give exactly one of midpoint, marker, hip, glenohumeral, offset, cluster, chord, normal, functional"
                    .into(),
            );
        }
        if let Some(kind) = &l.functional {
            return functional_from_spec(kind, l).map(Landmark::Functional);
        }
        let segment = |what: &str| -> std::result::Result<Segment, String> {
            let s = l.segment.as_deref().ok_or_else(|| format!("{what} needs segment"))?;
            let index = tables
                .segment(s)
                .ok_or_else(|| format!("segment '{s}' is not a model segment"))?;
            Ok(Segment {
                key: s.to_string(),
                index,
            })
        };
        if let Some(m) = &l.midpoint {
            if m.len() < 2 {
                return Err("midpoint needs at least two points".into());
            }
            return Ok(Landmark::Midpoint(m.clone()));
        }
        if let Some(m) = &l.marker {
            return Ok(Landmark::Marker(m.clone()));
        }
        if let Some(h) = &l.hip {
            let method = match h.as_str() {
                "harrington" => HipMethod::Harrington,
                "bell" => HipMethod::Bell,
                "davis" => HipMethod::Davis,
                "hara" => HipMethod::Hara,
                _ => {
                    return Err(format!(
                        "hip = '{h}': expected \"harrington\", \"bell\", \"davis\" or \"hara\""
                    ));
                }
            };
            let bad = || "hip needs asis = [right, left] and psis = [right, left] or [sacrum]".to_string();
            let asis = l.asis.clone().ok_or_else(bad)?;
            let psis = l
                .psis
                .clone()
                .filter(|p| !p.is_empty() && p.len() <= 2)
                .ok_or_else(bad)?;
            let side = RecipeSide::parse(l.side.as_deref(), "hip")?;
            return Ok(Landmark::Hip {
                method,
                asis,
                psis,
                side,
            });
        }
        if let Some(m) = &l.chord {
            let (Some(proximal), Some(plane)) = (&l.proximal, &l.plane) else {
                return Err("chord needs proximal = \"<joint centre>\" and plane = \"<wand marker>\"".into());
            };
            let width = match l.joint_width.as_deref() {
                Some("knee") => JointWidth::Knee,
                Some("ankle") => JointWidth::Ankle,
                Some("elbow") => JointWidth::Elbow,
                _ => return Err("chord needs joint_width = \"knee\", \"ankle\" or \"elbow\"".into()),
            };
            return Ok(Landmark::Chord {
                marker: m.clone(),
                proximal: proximal.clone(),
                plane: plane.clone(),
                toward_plane: l.toward_plane,
                width,
                side: RecipeSide::parse(l.side.as_deref(), "chord")?,
            });
        }
        if let Some(ac) = &l.glenohumeral {
            let width = l.width.clone().ok_or("glenohumeral needs width = [a, b] and segment")?;
            return Ok(Landmark::Glenohumeral {
                acromion: ac.clone(),
                width,
                segment: segment("glenohumeral")?,
                ratio: l.ratio.unwrap_or(0.17),
            });
        }
        if let Some(off) = &l.offset {
            let from = l.from.clone().ok_or("offset needs from and segment")?;
            return Ok(Landmark::Offset {
                from,
                segment: segment("offset")?,
                offset: Vec3::new(off[0], off[1], off[2]),
            });
        }
        if let Some(n) = &l.normal {
            let distance = l
                .distance
                .filter(|d| d.is_finite() && *d != 0.0)
                .ok_or("normal needs distance = <metres, non-zero>")?;
            return Ok(Landmark::Normal {
                points: n.clone(),
                distance,
            });
        }
        let markers = l.cluster.clone().unwrap_or_default();
        if markers.len() < 3 {
            return Err("a cluster needs at least three markers".into());
        }
        let static_def = l
            .static_def
            .clone()
            .ok_or("a cluster landmark needs static = \"<marker or landmark in the static trial>\"")?;
        Ok(Landmark::Cluster { markers, static_def })
    }

    /// The points (markers or landmarks) and segment frames it reads.
    pub(crate) fn deps(&self) -> Deps {
        let own = |v: &[String]| v.to_vec();
        let (points, segment) = match self {
            Landmark::Midpoint(m) => (own(m), None),
            Landmark::Marker(m) => (vec![m.clone()], None),
            Landmark::Hip { asis, psis, .. } => (asis.iter().chain(psis).cloned().collect(), None),
            Landmark::Chord {
                marker,
                proximal,
                plane,
                ..
            } => (vec![marker.clone(), proximal.clone(), plane.clone()], None),
            Landmark::Glenohumeral {
                acromion,
                width,
                segment,
                ..
            } => (std::iter::once(acromion).chain(width).cloned().collect(), Some(segment)),
            Landmark::Offset { from, segment, .. } => (vec![from.clone()], Some(segment)),
            Landmark::Normal { points, .. } => (own(points), None),
            Landmark::Cluster { markers, .. } => (own(markers), None),
            Landmark::Functional(f) => (own(&f.carrier), None),
        };
        Deps {
            points,
            segments: segment.map(|s| s.key.clone()).into_iter().collect(),
        }
    }

    /// The static definition of a cluster landmark.
    pub fn static_def(&self) -> Option<&str> {
        match self {
            Landmark::Cluster { static_def, .. } => Some(static_def),
            _ => None,
        }
    }

    /// The subject measurements it needs and `subject` lacks.
    pub(crate) fn missing_measurements(&self, subject: &crate::trial::Anthropometry) -> Vec<MissingMeasurement> {
        let mut out = Vec::new();
        for need in self.needs() {
            if need.value(subject).is_none() {
                out.push(need.missing());
            }
        }
        out
    }

    /// The subject values it reads (whether given or not).
    pub(crate) fn needed_keys(&self) -> Vec<crate::trial::subject::Key> {
        use crate::trial::subject::Key;
        let side = |s: RecipeSide| match s {
            RecipeSide::Right => crate::trial::Side::Right,
            RecipeSide::Left => crate::trial::Side::Left,
        };
        self.needs()
            .into_iter()
            .map(|n| match n {
                Need::LegLength(s) => Key::LegLength(side(s)),
                Need::Width(JointWidth::Knee, s) => Key::KneeWidth(side(s)),
                Need::Width(JointWidth::Ankle, s) => Key::AnkleWidth(side(s)),
                Need::Width(JointWidth::Elbow, s) => Key::ElbowWidth(side(s)),
                Need::MarkerDiameter => Key::MarkerDiameter,
            })
            .collect()
    }

    fn needs(&self) -> Vec<Need> {
        match self {
            Landmark::Hip {
                method: HipMethod::Davis,
                side,
                ..
            } => vec![Need::LegLength(*side), Need::MarkerDiameter],
            Landmark::Hip {
                method: HipMethod::Hara,
                side,
                ..
            } => vec![Need::LegLength(*side)],
            Landmark::Chord { width, side, .. } => vec![Need::Width(*width, *side), Need::MarkerDiameter],
            _ => Vec::new(),
        }
    }

    /// Its position over `n` frames (NaN where its inputs are missing). Cluster landmarks
    /// need the static `calibration` (None: this is the static trial itself); what cannot be
    /// rebuilt is a warning.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn eval(
        &self,
        name: &str,
        points: &HashMap<String, Vec<Vec3>>,
        frames_of: &[Option<Vec<Mat3>>],
        n: usize,
        calibration: Option<&super::Calibration>,
        subject: &crate::trial::Anthropometry,
        warnings: &mut Vec<crate::warning::Warning>,
    ) -> Result<Vec<Vec3>> {
        let mut out = vec![nan3(); n];
        let fill = |out: &mut Vec<Vec3>, f: &dyn Fn(usize) -> Option<Vec3>| {
            for (k, o) in out.iter_mut().enumerate() {
                if let Some(p) = f(k).filter(is_finite3) {
                    *o = p;
                }
            }
        };
        match self {
            Landmark::Midpoint(m) => {
                let tracks: Vec<&[Vec3]> = m.iter().map(|s| get(points, s)).collect();
                for (k, o) in out.iter_mut().enumerate() {
                    *o = tracks.iter().map(|t| at(t, k)).sum::<Vec3>() / tracks.len() as f64;
                }
            }
            Landmark::Marker(m) => {
                let t = get(points, m);
                for (k, o) in out.iter_mut().enumerate() {
                    *o = at(t, k);
                }
            }
            Landmark::Hip {
                method,
                asis,
                psis,
                side,
            } => {
                let f = hip_recipe(*method, asis, psis, *side, points, subject)?;
                fill(&mut out, &f);
            }
            Landmark::Chord {
                marker,
                proximal,
                plane,
                toward_plane,
                width,
                side,
            } => {
                let (prox, wand, mk) = (get(points, proximal), get(points, plane), get(points, marker));
                let delta = Need::Width(*width, *side).need(subject)? / 2.0 + Need::MarkerDiameter.need(subject)? / 2.0;
                let beta = rotation_offset(*width, *side, subject);
                fill(&mut out, &|k| {
                    recipes::chord_offset(&at(prox, k), &at(mk, k), &at(wand, k), delta, *toward_plane, beta)
                });
            }
            Landmark::Glenohumeral {
                acromion,
                width,
                segment,
                ratio,
            } => {
                let (act, w0, w1) = (get(points, acromion), get(points, &width[0]), get(points, &width[1]));
                if let Some(f) = &frames_of[segment.index] {
                    for (k, o) in out.iter_mut().enumerate() {
                        let eta = f[k].column(1).into_owned();
                        *o = at(act, k) - eta * (ratio * (at(w0, k) - at(w1, k)).norm());
                    }
                }
            }
            Landmark::Offset { from, segment, offset } => {
                let from = get(points, from);
                if let Some(f) = &frames_of[segment.index] {
                    for (k, o) in out.iter_mut().enumerate() {
                        *o = at(from, k) + f[k] * offset;
                    }
                }
            }
            Landmark::Normal {
                points: [a, b, c],
                distance,
            } => {
                let (pa, pb, pc) = (get(points, a), get(points, b), get(points, c));
                for (k, o) in out.iter_mut().enumerate() {
                    let (xa, xb, xc) = (at(pa, k), at(pb, k), at(pc, k));
                    if let Some(nrm) = unit(&(xb - xa).cross(&(xc - xa))) {
                        *o = xa + nrm * *distance;
                    }
                }
            }
            Landmark::Cluster { markers, static_def } => {
                out = eval_cluster(name, markers, static_def, points, n, calibration, warnings);
            }
            // Not there before its calibration on the walk (functional::calibrate).
            Landmark::Functional(f) => {
                if let Some(cal) = calibration.filter(|c| c.get(name).is_some()) {
                    out = eval_cluster(name, &f.carrier, "", points, n, Some(cal), warnings);
                }
            }
        }
        Ok(out)
    }
}

/// A `functional = …` recipe, checked.
fn functional_from_spec(kind: &str, l: &LandmarkSpec) -> std::result::Result<super::functional::Functional, String> {
    use super::functional::{Functional, FunctionalKind};
    let clusters = l.clusters.clone().unwrap_or_default();
    let three = |c: &Vec<String>| c.len() >= 3;
    let joint = |clusters: &[Vec<String>]| -> std::result::Result<(Vec<String>, Vec<String>), String> {
        match clusters {
            [p, d] if three(p) && three(d) => Ok((p.clone(), d.clone())),
            _ => Err(format!(
                "functional = \"{kind}\" needs clusters = [[proximal markers…], [distal markers…]], three or more each"
            )),
        }
    };
    let hinge = |distance: f64| -> std::result::Result<FunctionalKind, String> {
        let (Some(toward), Some(right_from)) = (&l.toward, &l.right_from) else {
            return Err(format!(
                "functional = \"{kind}\" needs toward = \"<proximal joint centre>\" and right_from = [a, b] (b − a pointing right)"
            ));
        };
        Ok(FunctionalKind::Hinge {
            toward: toward.clone(),
            right_from: right_from.clone(),
            distance,
        })
    };
    let (kind, carrier, distal) = match kind {
        "ball" => {
            let (p, d) = joint(&clusters)?;
            (FunctionalKind::Ball { pair: l.pair.clone() }, p, d)
        }
        "hinge" => {
            let (p, d) = joint(&clusters)?;
            (hinge(0.0)?, p, d)
        }
        "axis" => {
            let (p, d) = joint(&clusters)?;
            let distance = l
                .distance
                .filter(|d| d.is_finite() && *d != 0.0)
                .ok_or("functional = \"axis\" needs distance = <metres along the axis, non-zero>")?;
            (hinge(distance)?, p, d)
        }
        "ahead" => {
            let carrier = match clusters.as_slice() {
                [c] if three(c) => c.clone(),
                _ => return Err("functional = \"ahead\" needs clusters = [[carrier markers…]], three or more".into()),
            };
            let (Some(from), Some(distance)) = (&l.from, l.distance.filter(|d| d.is_finite() && *d > 0.0)) else {
                return Err(
                    "functional = \"ahead\" needs from = \"<landmark>\" and distance = <metres, positive>".into(),
                );
            };
            (
                FunctionalKind::Ahead {
                    from: from.clone(),
                    distance,
                    stance: l.stance,
                    square_to: l.square_to.clone(),
                },
                carrier,
                Vec::new(),
            )
        }
        other => {
            return Err(format!(
                "functional = \"{other}\": expected \"ball\", \"hinge\", \"axis\" or \"ahead\""
            ));
        }
    };
    Ok(Functional { kind, carrier, distal })
}

/// A predictive hip centre per frame.
fn hip_recipe<'a>(
    method: HipMethod,
    asis: &[String; 2],
    psis: &[String],
    side: RecipeSide,
    points: &'a HashMap<String, Vec<Vec3>>,
    subject: &crate::trial::Anthropometry,
) -> Result<Box<dyn Fn(usize) -> Option<Vec3> + 'a>> {
    let (ra, la) = (get(points, &asis[0]), get(points, &asis[1]));
    let ps: Vec<&[Vec3]> = psis.iter().map(|s| get(points, s)).collect();
    let right = side == RecipeSide::Right;
    let back = move |k: usize| ps.iter().map(|t| at(t, k)).sum::<Vec3>() / ps.len() as f64;
    Ok(match method {
        HipMethod::Davis => {
            let leg = Need::LegLength(side).need(subject)?;
            let mean_leg = match subject.leg_length_m {
                [Some(r), Some(l)] => 0.5 * (r + l),
                _ => leg,
            };
            let radius = Need::MarkerDiameter.need(subject)? / 2.0;
            let (inter_asis, asis_troc) = (subject.inter_asis_m, subject.asis_trochanter_m[side.index()]);
            Box::new(move |k| {
                let (r_asis, l_asis) = (at(ra, k), at(la, k));
                let inter = inter_asis.unwrap_or_else(|| (r_asis - l_asis).norm());
                let a = recipes::pelvis_axes(&r_asis, &l_asis, &back(k))?;
                let local = recipes::davis_offset(right, mean_leg, leg, asis_troc, inter, radius);
                Some((r_asis + l_asis) * 0.5 + a * local)
            })
        }
        HipMethod::Hara => {
            let local = recipes::hara_offset(right, Need::LegLength(side).need(subject)?);
            Box::new(move |k| {
                let (r_asis, l_asis) = (at(ra, k), at(la, k));
                let a = recipes::pelvis_axes(&r_asis, &l_asis, &back(k))?;
                Some((r_asis + l_asis) * 0.5 + a * local)
            })
        }
        HipMethod::Harrington | HipMethod::Bell => {
            let name = if method == HipMethod::Harrington {
                "harrington"
            } else {
                "bell"
            };
            Box::new(move |k| recipes::hip_centre(name, right, &at(ra, k), &at(la, k), &back(k)))
        }
    })
}

/// A cluster landmark per frame: its static definition on the static trial itself, else
/// rebuilt from the calibrated cluster.
fn eval_cluster(
    name: &str,
    markers: &[String],
    static_def: &str,
    points: &HashMap<String, Vec<Vec3>>,
    n: usize,
    calibration: Option<&super::Calibration>,
    warnings: &mut Vec<crate::warning::Warning>,
) -> Vec<Vec3> {
    let mut out = vec![nan3(); n];
    let warn = |warnings: &mut Vec<crate::warning::Warning>, message: String| {
        warnings.push(crate::warning::Warning::new(
            crate::warning::Stage::Protocol,
            crate::warning::Code::ClusterLandmark,
            message,
        ))
    };
    let Some(cal) = calibration else {
        let s = get(points, static_def);
        for (k, o) in out.iter_mut().enumerate() {
            *o = at(s, k);
        }
        return out;
    };
    let Some(c) = cal.get(name) else {
        warn(
            warnings,
            format!("{name}: not calibrated (no static trial, or the static trial lacks it)"),
        );
        return out;
    };
    let tracks: Vec<&[Vec3]> = markers.iter().map(|s| get(points, s)).collect();
    let mut dropped = 0;
    for (k, o) in out.iter_mut().enumerate() {
        let now: Vec<Vec3> = tracks.iter().map(|t| at(t, k)).collect();
        match c.reconstruct(&now) {
            Some(p) => *o = p,
            None => dropped += 1,
        }
    }
    if dropped > 0 {
        warn(
            warnings,
            format!("{name}: cluster too incomplete in {dropped} frame(s)"),
        );
    }
    out
}

/// A subject measurement a recipe reads.
#[derive(Debug, Clone, Copy)]
enum Need {
    LegLength(RecipeSide),
    Width(JointWidth, RecipeSide),
    MarkerDiameter,
}

impl Need {
    fn value(self, s: &crate::trial::Anthropometry) -> Option<f64> {
        match self {
            Need::LegLength(side) => s.leg_length_m[side.index()],
            Need::Width(JointWidth::Knee, side) => s.knee_width_m[side.index()],
            Need::Width(JointWidth::Ankle, side) => s.ankle_width_m[side.index()],
            Need::Width(JointWidth::Elbow, side) => s.elbow_width_m[side.index()],
            Need::MarkerDiameter => s.marker_diameter_m,
        }
    }
    fn missing(self) -> MissingMeasurement {
        let (what, key, c3d) = match self {
            Need::LegLength(side) => (
                format!("the {} leg length", side.name()),
                "leg_length_m",
                "RLegLength/LLegLength",
            ),
            Need::Width(JointWidth::Knee, side) => (
                format!("the {} knee width", side.name()),
                "knee_width_m",
                "RKneeWidth/LKneeWidth",
            ),
            Need::Width(JointWidth::Ankle, side) => (
                format!("the {} ankle width", side.name()),
                "ankle_width_m",
                "RAnkleWidth/LAnkleWidth",
            ),
            Need::Width(JointWidth::Elbow, side) => (
                format!("the {} elbow width", side.name()),
                "elbow_width_m",
                "RElbowWidth/LElbowWidth",
            ),
            Need::MarkerDiameter => ("the marker diameter".to_string(), "marker_diameter_m", "MarkerDiameter"),
        };
        MissingMeasurement { what, key, c3d }
    }
    /// The value, or an error naming it and where to give it.
    fn need(self, s: &crate::trial::Anthropometry) -> Result<f64> {
        self.value(s).ok_or_else(|| {
            let m = self.missing();
            crate::error::Error::Trial(format!(
                "{} is needed: give [subject] {} in the manifest, --{} on the command line, or {} in the C3D PROCESSING group",
                m.what,
                m.key,
                m.key.trim_end_matches("_m").replace('_', "-"),
                m.c3d
            ))
        })
    }
}

fn get<'a>(points: &'a HashMap<String, Vec<Vec3>>, name: &str) -> &'a [Vec3] {
    points.get(name).map(Vec::as_slice).unwrap_or(&[])
}

fn at(track: &[Vec3], k: usize) -> Vec3 {
    track.get(k).copied().unwrap_or_else(nan3)
}
