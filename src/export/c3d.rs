//! `gaitlab export c3d`: the capture written back as a C3D (Intel, floating point) with
//! gaitlab's results as Plug-in Gait model outputs, so that Mokka, Polygon, pyCGM2 or
//! ezc3d read them as they read Nexus' own.
//!
//! From a C3D the original points, analog channels (their physical values: SCALE 1, OFFSET
//! 0), force platforms, events and every other parameter are kept; the file's own model
//! outputs with the names gaitlab writes are kept renamed `<name>_vendor`. Added: per side
//! `HipAngles`, `KneeAngles`, `AnkleAngles` (deg; x flexion, y ab/adduction, z rotation),
//! `…Moment` (N·mm/kg, the distal segment's axes), `…Power` (W/kg in z), `…Force` (N/kg,
//! the reaction on the distal segment, lab axes) and the joint centres `RHJC`… (mm), at the
//! analysed frames (invalid elsewhere); POINT:ANGLES/MOMENTS/POWERS/FORCES list them and
//! PROCESSING holds the subject's mass and height.

use crate::error::{Error, Result};
use crate::math::{Mat3, Vec3};
use crate::pipeline::Results;
use crate::trial::Trial;
use crate::trial::c3d::{C3dWriteSpec, Param, ParamData};
use std::path::{Path, PathBuf};

/// What was written.
#[derive(Debug, Clone, Default)]
pub struct C3dExport {
    pub path: PathBuf,
    /// gaitlab's points added.
    pub outputs: Vec<String>,
    pub notes: Vec<String>,
}

/// Parameters the writer sets itself (never copied from the original).
const OWN: [(&str, &str); 22] = [
    ("POINT", "USED"),
    ("POINT", "SCALE"),
    ("POINT", "RATE"),
    ("POINT", "FRAMES"),
    ("POINT", "UNITS"),
    ("POINT", "LABELS"),
    ("POINT", "DESCRIPTIONS"),
    ("POINT", "DATA_START"),
    ("POINT", "ANGLES"),
    ("POINT", "MOMENTS"),
    ("POINT", "POWERS"),
    ("POINT", "FORCES"),
    ("ANALOG", "USED"),
    ("ANALOG", "LABELS"),
    ("ANALOG", "UNITS"),
    ("ANALOG", "SCALE"),
    ("ANALOG", "OFFSET"),
    ("ANALOG", "GEN_SCALE"),
    ("ANALOG", "RATE"),
    ("ANALOG", "FORMAT"),
    // The frame range: written anew from the frames written.
    ("TRIAL", "ACTUAL_START_FIELD"),
    ("TRIAL", "ACTUAL_END_FIELD"),
];

fn own(group: &str, name: &str) -> bool {
    // LABELS2…, DESCRIPTIONS2…: continuations of what the writer sets.
    let base = name.trim_end_matches(|c: char| c.is_ascii_digit());
    OWN.iter().any(|(g, n)| *g == group && (*n == name || *n == base)) || (group == "ANALOG" && name == "BITS")
}

fn chars(v: &[String]) -> Param {
    Param::strings_of(v)
}

fn text(s: &str) -> Param {
    Param {
        dims: vec![s.len()],
        data: ParamData::Char(s.as_bytes().to_vec()),
    }
}

fn float(v: f64) -> Param {
    Param {
        dims: vec![],
        data: ParamData::Float(vec![v as f32]),
    }
}

/// Write `path` (atomically; its folder must be writable before anything is computed).
pub fn write(path: &Path, trial: &Trial, r: &Results) -> Result<C3dExport> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    super::opensim::check_writable(dir)?;
    let mut notes = Vec::new();
    let Capture {
        mut spec,
        mut descriptions,
        mut original_lists,
        to_file,
    } = capture(trial, &mut notes)?;
    let frames = spec.points.first().map_or(trial.markers.frames, |p| p.len());
    let (added, mut groups) = match &r.motion {
        Some(m) => gaitlab_outputs(m, r.dynamics.as_ref(), r.segments.as_ref(), frames, &to_file)?,
        None => {
            notes.push("no kinematics (no protocol or no cycle): only the capture is written".into());
            (Vec::new(), Default::default())
        }
    };
    // The file's own outputs of the same names stay, renamed.
    for l in spec.point_labels.iter_mut() {
        if added.iter().any(|(n, _)| n == l) {
            notes.push(format!("the file's own {l} is kept as {l}_vendor"));
            for list in original_lists.iter_mut() {
                for x in list.iter_mut().filter(|x| **x == *l) {
                    *x = format!("{l}_vendor");
                }
            }
            *l = format!("{l}_vendor");
        }
    }
    for (g, mut own_list) in groups.iter_mut().zip(original_lists) {
        own_list.retain(|x| !x.is_empty());
        own_list.append(g);
        *g = own_list;
    }
    let outputs: Vec<String> = added.iter().map(|(n, _)| n.clone()).collect();
    descriptions.resize(spec.point_labels.len(), String::new());
    descriptions.extend(outputs.iter().map(|_| format!("gaitlab {}", env!("CARGO_PKG_VERSION"))));
    spec.extra
        .push(("POINT".into(), "DESCRIPTIONS".into(), chars(&descriptions)));
    for (n, track) in added {
        spec.point_labels.push(n);
        spec.points.push(track);
    }
    if spec.point_labels.len() > 255 {
        return Err(Error::Trial(format!(
            "{} points: more than 255 would need POINT:LABELS2, which the writer does not write yet",
            spec.point_labels.len()
        )));
    }
    output_parameters(&mut spec, trial, &groups);
    let bytes = crate::trial::c3d::write_minimal(&spec);
    crate::io::atomic_write(path, &bytes)?;
    Ok(C3dExport {
        path: path.to_path_buf(),
        outputs,
        notes,
    })
}

/// The capture as it will be written back: its points (mm, its own axes), analogs and
/// parameters, the descriptions and model-output lists it had.
struct Capture {
    spec: C3dWriteSpec,
    descriptions: Vec<String>,
    /// The file's own model-output lists (POINT:ANGLES, MOMENTS, POWERS, FORCES).
    original_lists: [Vec<String>; 4],
    /// Lab (ISB, m) → the file's own axes.
    to_file: Mat3,
}

fn capture(trial: &Trial, notes: &mut Vec<String>) -> Result<Capture> {
    let src = &trial.markers.path;
    let mut spec = C3dWriteSpec::default();
    let mut descriptions: Vec<String> = Vec::new();
    let mut original_lists: [Vec<String>; 4] = Default::default();
    let to_file = if src.extension().is_some_and(|e| e.eq_ignore_ascii_case("c3d")) {
        let f = crate::trial::c3d::read_file(src)?;
        let mm = f.point_units()?.to_m() * 1e3;
        spec.frame_rate = f.frame_rate as f32;
        spec.first_frame = f.first_frame.min(u16::MAX as u32) as u16;
        spec.point_labels = f.point_labels();
        descriptions = f.param("POINT", "DESCRIPTIONS").map(Param::strings).unwrap_or_default();
        for (list, name) in original_lists.iter_mut().zip(["ANGLES", "MOMENTS", "POWERS", "FORCES"]) {
            *list = f.param("POINT", name).map(Param::strings).unwrap_or_default();
        }
        spec.points = f
            .points
            .iter()
            .map(|p| {
                p.iter()
                    .map(|v| {
                        if v[3] < 0.0 {
                            [f32::NAN; 3]
                        } else {
                            [
                                (v[0] as f64 * mm) as f32,
                                (v[1] as f64 * mm) as f32,
                                (v[2] as f64 * mm) as f32,
                            ]
                        }
                    })
                    .collect()
            })
            .collect();
        spec.analog_per_frame = f.analog_per_frame;
        spec.analog_labels = f.analog_labels();
        spec.analog_units = f.analog_units();
        spec.analog = f
            .analog_scaled()?
            .into_iter()
            .map(|c| c.into_iter().map(|x| x as f32).collect())
            .collect();
        for (g, params) in &f.params {
            for (n, p) in params {
                if !own(g, n) && !(g == "PROCESSING" && (n == "BODYMASS" || n == "HEIGHT")) {
                    spec.extra.push((g.clone(), n.clone(), p.clone()));
                }
            }
        }
        trial.lab.rotation().transpose()
    } else {
        spec.frame_rate = trial.markers.rate_hz as f32;
        spec.first_frame = 1;
        spec.point_labels = trial.markers.markers.iter().map(|m| m.name.clone()).collect();
        spec.points = trial
            .markers
            .markers
            .iter()
            .map(|m| {
                m.positions
                    .iter()
                    .map(|p| [(p.x * 1e3) as f32, (p.y * 1e3) as f32, (p.z * 1e3) as f32])
                    .collect()
            })
            .collect();
        notes.push(format!(
            "{} is not a C3D: the markers are written in gaitlab's lab frame (X forward, Y up, Z right, mm), without analog channels or plates",
            src.display()
        ));
        Mat3::identity()
    };
    Ok(Capture {
        spec,
        descriptions,
        original_lists,
        to_file,
    })
}

/// gaitlab's outputs as Plug-in Gait point tracks over the capture's `frames`: angles,
/// moments, powers, joint forces and joint centres, with the model-output lists they join.
/// The plain names hold the multibody model's values, the knee's frontal and transverse
/// angles (which its one-DOF knee lacks) the independent segments'; each segments output is
/// also written whole as `<name>_segments`.
#[allow(clippy::type_complexity)]
fn gaitlab_outputs(
    m: &crate::kinematics::Motion,
    dynamics: Option<&crate::dynamics::inverse::Dynamics>,
    segments: Option<&crate::segments::SegmentResults>,
    frames: usize,
    to_file: &Mat3,
) -> Result<(Vec<(String, Vec<[f32; 3]>)>, [Vec<String>; 4])> {
    let mut added: Vec<(String, Vec<[f32; 3]>)> = Vec::new();
    let mut groups: [Vec<String>; 4] = Default::default();
    let at = |values: &[[f64; 3]]| {
        let mut track = vec![[f32::NAN; 3]; frames];
        for (k, &fr) in m.frames.iter().enumerate() {
            if fr < frames && values[k].iter().all(|x| x.is_finite()) {
                track[fr] = values[k].map(|x| x as f32);
            }
        }
        track
    };
    let group_of = |q: crate::vendor::Quantity| match q {
        crate::vendor::Quantity::Angle => 0,
        crate::vendor::Quantity::Moment => 1,
        crate::vendor::Quantity::Power => 2,
    };
    for crate::vendor::PigOutput {
        name,
        quantity,
        mut values,
    } in crate::vendor::as_plug_in_gait(m, dynamics)?
    {
        if name.ends_with("KneeAngles")
            && let Some(seg) = segments.and_then(|s| s.output(&name))
        {
            for (v, sv) in values.iter_mut().zip(seg) {
                v[1] = sv[1];
                v[2] = sv[2];
            }
        }
        groups[group_of(quantity)].push(name.clone());
        added.push((name, at(&values)));
    }
    if let Some(seg) = segments {
        let mut outs: Vec<(crate::vendor::Quantity, &String, &Vec<[f64; 3]>)> = seg
            .angles
            .iter()
            .map(|(n, v)| (crate::vendor::Quantity::Angle, n, v))
            .collect();
        if let Some(d) = &seg.dynamics {
            outs.extend(d.outputs.iter().map(|(n, v)| {
                let q = if n.ends_with("Power") {
                    crate::vendor::Quantity::Power
                } else {
                    crate::vendor::Quantity::Moment
                };
                (q, n, v)
            }));
        }
        for (q, n, v) in outs {
            let name = format!("{n}_segments");
            groups[group_of(q)].push(name.clone());
            added.push((name, at(v)));
        }
    }
    let t = &m.calibrated.model.tables;
    let n = &t.named;
    let joints = [
        (n.r_hip, "RHip", "RHJC"),
        (n.l_hip, "LHip", "LHJC"),
        (n.r_knee, "RKnee", "RKJC"),
        (n.l_knee, "LKnee", "LKJC"),
        (n.r_ankle, "RAnkle", "RAJC"),
        (n.l_ankle, "LAnkle", "LAJC"),
    ];
    if let Some(d) = dynamics {
        for (ji, stem, _) in joints {
            let v: Vec<[f64; 3]> = d
                .frames
                .iter()
                .map(|f| {
                    let w = to_file * (f.joints[ji].force / d.body_mass_kg);
                    [w.x, w.y, w.z]
                })
                .collect();
            groups[3].push(format!("{stem}Force"));
            added.push((format!("{stem}Force"), at(&v)));
        }
    }
    let model = &m.calibrated.model;
    for (ji, _, label) in joints {
        let j = &t.joints[ji];
        let v: Vec<[f64; 3]> = m
            .solutions
            .iter()
            .map(|s| {
                let p: Vec3 = to_file * s.q.poses[j.distal].point(&model.joint_centres[ji].1) * 1e3;
                [p.x, p.y, p.z]
            })
            .collect();
        added.push((label.to_string(), at(&v)));
    }
    Ok((added, groups))
}

/// The output lists, their units, and the subject and version in PROCESSING.
fn output_parameters(spec: &mut C3dWriteSpec, trial: &Trial, groups: &[Vec<String>; 4]) {
    for (name, list) in ["ANGLES", "MOMENTS", "POWERS", "FORCES"].iter().zip(groups) {
        if !list.is_empty() {
            spec.extra.push(("POINT".into(), name.to_string(), chars(list)));
        }
    }
    for (name, unit) in [
        ("ANGLE_UNITS", "deg"),
        ("MOMENT_UNITS", "Nmm"),
        ("POWER_UNITS", "W"),
        ("FORCE_UNITS", "N"),
    ] {
        spec.extra.retain(|(g, n, _)| !(g == "POINT" && n == name));
        spec.extra.push(("POINT".into(), name.into(), text(unit)));
    }
    if let Some(kg) = trial.subject.mass_kg {
        spec.extra.push(("PROCESSING".into(), "Bodymass".into(), float(kg)));
    }
    if let Some(h) = trial.subject.height_m {
        spec.extra.push(("PROCESSING".into(), "Height".into(), float(h * 1e3)));
    }
    spec.extra.push((
        "PROCESSING".into(),
        "GAITLAB_VERSION".into(),
        text(env!("CARGO_PKG_VERSION")),
    ));
}
