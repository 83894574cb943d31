//! The protocol stage: the marker protocol applied to a trial — clusters calibrated and
//! segment lengths measured on the static trial when there is one, then the dynamic trial
//! measured (joint centres, segment frames, landmarks).

use super::{Calibration, Measured, Protocol, Tracks, calibrate_clusters, calibrate_clusters_on_motion, measure};
use crate::context::{Context, Stage};
use crate::error::Result;
use crate::math::Vec3;
use crate::model::ModelTables;
use crate::signal::{self, Prepared, SignalSettings};
use crate::trial::Trial;
use crate::warning::{Code, Warning};

/// The protocol applied to a trial: the dynamic measurement, the static one (if any),
/// the cluster calibration and the segment lengths used for scaling.
#[derive(Debug, Clone)]
pub struct MeasureOutput {
    pub measured: Measured,
    pub static_measured: Option<Measured>,
    pub calibration: Calibration,
    /// Per segment: (measured length, reference length).
    pub lengths: Vec<Option<(f64, f64)>>,
    pub length_source: String,
    /// Subject measurements taken on the static trial (the values used are in `subject`).
    pub subject_measured: Vec<SubjectMeasurement>,
    /// The subject measurements the protocol used.
    pub subject: crate::trial::Anthropometry,
}

/// Marker tracks by name for protocol evaluation.
pub fn tracks(prepared: &Prepared) -> Tracks<'_> {
    prepared
        .markers
        .iter()
        .map(|m| (m.name.as_str(), m.filtered.as_slice()))
        .collect()
}

/// Indices of the protocol's foot markers in the trial: [right, left].
pub fn foot_markers(trial: &Trial, protocol: Option<&Protocol>) -> Option<[Vec<usize>; 2]> {
    let p = protocol?;
    let f = p.file.feet.as_ref()?;
    let idx = |names: &Vec<String>| -> Vec<usize> {
        names
            .iter()
            .filter_map(|n| p.names_for(n).find_map(|c| trial.markers.index(c)))
            .collect()
    };
    Some([idx(&f.right), idx(&f.left)])
}

/// The trial's markers grouped by the segment the protocol fixes them to (for the QA's
/// swap and rigidity checks and the rigid gap fill). Locked segments' markers included:
/// they still move together.
pub(crate) fn segment_groups(trial: &Trial, protocol: Option<&Protocol>) -> Vec<crate::signal::qa::Group> {
    let Some(p) = protocol else {
        return Vec::new();
    };
    let mut by_seg: std::collections::BTreeMap<&str, Vec<usize>> = std::collections::BTreeMap::new();
    for (m, seg) in &p.file.markers {
        if let Some(i) = p.names_for(m).find_map(|c| trial.markers.index(c)) {
            by_seg.entry(seg.as_str()).or_default().push(i);
        }
    }
    by_seg
        .into_iter()
        .filter(|(_, v)| v.len() >= 3)
        .map(|(s, markers)| crate::signal::qa::Group {
            segment: s.to_string(),
            markers,
        })
        .collect()
}

/// Segment lengths (mean over `frames`) from a measurement, per segment with a `length` entry.
pub(crate) fn measured_lengths(
    m: &Measured,
    protocol: &Protocol,
    tables: &ModelTables,
    frames: &[usize],
) -> Vec<Option<(f64, f64)>> {
    tables
        .segments
        .iter()
        .map(|s| {
            let spec = protocol.file.segments.get(&s.key)?;
            let [a, b] = spec.length.as_ref()?;
            let (pa, pb) = (m.point(a)?, m.point(b)?);
            let d: Vec<f64> = frames
                .iter()
                .map(|&k| (pa[k] - pb[k]).norm())
                .filter(|d| d.is_finite())
                .collect();
            if d.is_empty() {
                return None;
            }
            let mean = d.iter().sum::<f64>() / d.len() as f64;
            Some((mean, spec.reference_length_m.unwrap_or(s.length_m)))
        })
        .collect()
}

/// Medial markers a static trial may carry, by the joint whose width they give (the name
/// follows the side letter: `RKNM`, `LMED`, …).
const MEDIAL_KNEE: [&str; 5] = ["KNM", "MKNE", "KNEM", "MKN", "MFC"];
const MEDIAL_ANKLE: [&str; 5] = ["MED", "ANM", "MMAL", "MANK", "ANKM"];

/// One subject measurement taken on the static trial.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SubjectMeasurement {
    /// The `[subject]` key it fills (e.g. `knee_width_m`), with the side.
    pub key: String,
    pub side: Option<String>,
    pub value_m: f64,
    /// How: the markers and the formula.
    pub how: String,
    /// report.json `subject_sources`: `estimated:<method>` or `default`.
    pub source: String,
}

/// Subject measurements the manifest, the C3D and the command line left out, measured on
/// the static trial where its markers allow: knee and ankle widths from medial markers
/// (distance between the marker centres less one marker diameter) and the inter-ASIS
/// distance. Not the leg length: the hip regressions were fitted to a tape measure, and the
/// straight ASIS–medial-malleolus distance between marker centres is not one (on the Vicon
/// full-body sample it comes out 869 mm against the 800 mm recorded).
pub(crate) fn measure_subject(
    subject: &crate::trial::Anthropometry,
    st: &crate::trial::MarkerData,
) -> (crate::trial::Anthropometry, Vec<SubjectMeasurement>) {
    let mean = |name: &str| -> Option<Vec3> {
        let m = st.markers.iter().find(|m| m.name == name)?;
        let (s, n) = m
            .positions
            .iter()
            .filter(|p| crate::math::is_finite3(p))
            .fold((Vec3::zeros(), 0usize), |(s, n), p| (s + p, n + 1));
        (n > 0).then(|| s / n as f64)
    };
    let first = |side: &str, names: &[&str]| {
        names
            .iter()
            .find_map(|n| mean(&format!("{side}{n}")).map(|p| (format!("{side}{n}"), p)))
    };
    let mut out = *subject;
    let mut notes = Vec::new();
    let diameter = subject.marker_diameter_m;
    for (si, (s, side)) in [("R", "right"), ("L", "left")].into_iter().enumerate() {
        let mut width = |slot: &mut Option<f64>, key: &str, lateral: &str, medial: &[&str]| {
            if slot.is_some() {
                return;
            }
            let (Some(d), Some(lat), Some((mname, med))) = (diameter, mean(&format!("{s}{lateral}")), first(s, medial))
            else {
                return;
            };
            let w = (lat - med).norm() - d;
            if w > 0.0 {
                *slot = Some(w);
                notes.push(SubjectMeasurement {
                    key: key.into(),
                    side: Some(side.into()),
                    value_m: w,
                    how: format!("|{s}{lateral} − {mname}| − marker diameter, static trial"),
                    source: "estimated:static_medial_markers".into(),
                });
            }
        };
        width(&mut out.knee_width_m[si], "knee_width_m", "KNE", &MEDIAL_KNEE);
        width(&mut out.ankle_width_m[si], "ankle_width_m", "ANK", &MEDIAL_ANKLE);
    }
    if out.inter_asis_m.is_none()
        && let (Some(r), Some(l)) = (mean("RASI"), mean("LASI"))
    {
        let d = (r - l).norm();
        out.inter_asis_m = Some(d);
        notes.push(SubjectMeasurement {
            key: "inter_asis_m".into(),
            side: None,
            value_m: d,
            how: "|RASI − LASI|, static trial".into(),
            source: "estimated:static_markers".into(),
        });
    }
    (out, notes)
}

/// Apply the protocol: calibrate clusters and measure segment lengths on the static trial
/// when there is one, then measure the dynamic trial (lengths over `frames` without one).
pub fn stage(
    ctx: &Context,
    trial: &Trial,
    prepared: &Prepared,
    proto: &Protocol,
    tables: &ModelTables,
    signal: &SignalSettings,
    frames: &[usize],
) -> Result<MeasureOutput> {
    ctx.report(Stage::Protocol, 0, 1, "applying the marker protocol");
    let mut warnings = Vec::new();
    let (mut subject, mut subject_measured) = match &trial.static_markers {
        Some(st) => measure_subject(&trial.subject.anthropometry, st),
        None => (trial.subject.anthropometry, Vec::new()),
    };
    for m in &subject_measured {
        warnings.push(warn(
            Code::SubjectMeasured,
            format!(
                "{}{} not given: measured on the static trial, {:.1} mm ({})",
                m.key,
                m.side.as_deref().map(|s| format!(" ({s})")).unwrap_or_default(),
                m.value_m * 1e3,
                m.how
            ),
        ));
    }
    // What no source gives and the protocol needs: estimated, each said.
    for e in super::estimate::estimate(trial, proto, &subject) {
        let mut s = crate::trial::Subject {
            mass_kg: None,
            height_m: None,
            source: String::new(),
            anthropometry: subject,
            sources: Default::default(),
        };
        e.key.set(&mut s, e.value);
        subject = s.anthropometry;
        warnings.push(warn(
            Code::SubjectAssumed,
            crate::trial::subject::assumed_message(e.key, e.value, &e.source, &e.how),
        ));
        let name = e.key.name();
        let (key, side) = match name.split_once('.') {
            Some((k, s)) => (k.to_string(), Some(s.to_string())),
            None => (name, None),
        };
        subject_measured.push(SubjectMeasurement {
            key,
            side,
            value_m: e.value,
            how: e.how,
            source: e.source.to_string(),
        });
    }
    let (mut calibration, static_measured) = match &trial.static_markers {
        Some(st) => {
            let (cal, sm) = calibrate_on_static(st, proto, tables, signal, &subject, &mut warnings)?;
            (cal, Some(sm))
        }
        None if proto.uses_clusters() || proto.uses_static_frames() => (
            calibrate_on_walk(prepared, proto, tables, &subject, &mut warnings)?,
            None,
        ),
        None => (Calibration::new(), None),
    };
    let tr = tracks(prepared);
    if proto.uses_functional() {
        // Joint centres found from the clusters' motion: always on the walk (a static
        // trial does not move).
        super::functional::calibrate(
            proto,
            tables,
            &tr,
            prepared.frames,
            &subject,
            &mut calibration,
            &mut warnings,
        )?;
    }
    let measured = measure(proto, tables, &tr, prepared.frames, Some(&calibration), &subject)?;
    warnings.extend(measured.warnings.iter().cloned());
    if !measured.missing_markers.is_empty() {
        warnings.push(warn(
            Code::MissingMarkers,
            format!(
                "markers the protocol needs but the trial lacks: {}",
                measured.missing_markers.join(", ")
            ),
        ));
    }
    warnings.extend(cluster_moved(proto, &measured, &tr));
    let (lengths, length_source) = match &static_measured {
        Some(sm) if !proto.uses_functional() => {
            let all: Vec<usize> = (0..sm.frames).collect();
            (measured_lengths(sm, proto, tables, &all), "static trial".to_string())
        }
        // Functional centres exist only in the walk: lengths from the walk.
        Some(_) => (
            measured_lengths(&measured, proto, tables, frames),
            "dynamic trial (mean over the cycle; functional joint centres)".to_string(),
        ),
        None => (
            measured_lengths(&measured, proto, tables, frames),
            "dynamic trial (mean over the cycle)".to_string(),
        ),
    };
    ctx.report(Stage::Protocol, 1, 1, "protocol applied");
    ctx.warn_all(warnings);
    Ok(MeasureOutput {
        measured,
        static_measured,
        calibration,
        lengths,
        length_source,
        subject_measured,
        subject,
    })
}

fn warn(code: Code, message: String) -> Warning {
    Warning::new(Stage::Protocol, code, message)
}

/// The clusters and static frame offsets calibrated on the static trial `st` (refused when
/// it is of another marker set), and what the protocol measured on it.
fn calibrate_on_static(
    st: &crate::trial::MarkerData,
    proto: &Protocol,
    tables: &ModelTables,
    signal: &SignalSettings,
    subject: &crate::trial::Anthropometry,
    warnings: &mut Vec<Warning>,
) -> Result<(Calibration, Measured)> {
    // A static trial of another marker set calibrates nothing: refuse it.
    let needed: Vec<&String> = proto
        .file
        .markers
        .keys()
        .filter(|m| !proto.file.optional_markers.contains(m))
        .collect();
    let has = |m: &String| proto.names_for(m).any(|c| st.markers.iter().any(|t| t.name == c));
    let present = needed.iter().filter(|m| has(m)).count();
    if 2 * present < needed.len() {
        let missing: Vec<&str> = needed.iter().filter(|m| !has(m)).map(|m| m.as_str()).take(12).collect();
        return Err(crate::error::Error::Trial(format!(
            "static trial {}: it has {present} of the {} markers protocol {} needs (missing {}…): a static trial of another marker set",
            st.path.display(),
            needed.len(),
            proto.file.name,
            missing.join(" ")
        )));
    }
    let mut w = Vec::new();
    let sp = signal::prepare_markers(st, signal, &mut w)?;
    warnings.extend(w.into_iter().map(|x| Warning {
        message: format!("static: {}", x.message),
        ..x
    }));
    let tr: Tracks = sp.iter().map(|m| (m.name.as_str(), m.filtered.as_slice())).collect();
    let sm = measure(proto, tables, &tr, st.frames, None, subject)?;
    if !sm.missing_markers.is_empty() {
        warnings.push(warn(
            Code::MissingMarkers,
            format!(
                "static trial lacks markers the protocol needs: {}",
                sm.missing_markers.join(", ")
            ),
        ));
    }
    let (cal, w2) = calibrate_clusters(proto, &sm);
    warnings.extend(w2);
    Ok((cal, sm))
}

/// Without a static trial: the clusters and the frame offsets calibrated on the walking
/// trial itself where their definitions are recorded in it.
fn calibrate_on_walk(
    prepared: &Prepared,
    proto: &Protocol,
    tables: &ModelTables,
    subject: &crate::trial::Anthropometry,
    warnings: &mut Vec<Warning>,
) -> Result<Calibration> {
    // No static trial: calibrate the clusters and the frame offsets on the walking trial
    // itself where their definitions are recorded in it (a wand-and-cluster set such as
    // CGM2; Plug-in Gait's heel–toe foot). Not "foot flat": the subject is walking.
    let tr = tracks(prepared);
    let walking_subject = crate::trial::Anthropometry {
        flat_foot: Some(false),
        ..*subject
    };
    let sm = measure(proto, tables, &tr, prepared.frames, None, &walking_subject)?;
    let (mut cal, w2, used) = calibrate_clusters_on_motion(proto, &sm);
    cal.frame_offsets = sm.frame_offsets.clone();
    // (Not the vendor's stored foot offsets: they turn the vendor's own ankle–toe line,
    // and an ankle centre placed differently from the vendor's makes them wrong here —
    // on the CGM2.4 walk the right ankle angle's RMS against the vendor rises from 1.6°
    // with the walk's mean to 3.3° with them. They are reported beside ours.)
    if !cal.frame_offsets.is_empty() {
        let segs: Vec<&str> = cal.frame_offsets.keys().map(String::as_str).collect();
        warnings.push(warn(
            Code::StaticTrialMissing,
            format!(
                "protocol {}: no static trial; the static offsets of {} were estimated as their mean over the walking trial (a static trial is better: give [markers] static or --static)",
                proto.file.name,
                segs.join(", ")
            ),
        ));
    }
    if proto.uses_clusters() {
        warnings.push(warn(
        Code::StaticTrialMissing,
        if cal.landmarks.is_empty() {
            format!(
                "protocol {} rebuilds landmarks from clusters calibrated on a static trial, but the manifest names none ([markers] static)",
                proto.file.name
            )
        } else {
            format!(
                "protocol {}: no static trial; its {} cluster landmark(s) were calibrated on {used} frames of the walking trial itself (a static trial is better: give [markers] static or --static)",
                proto.file.name,
                cal.landmarks.len()
            )
        },
    ));
    }
    warnings.extend(w2);
    Ok(cal)
}

/// CAST check: a landmark rebuilt from its cluster against the same marker when the walking
/// trial has it too (a cluster or marker moved between the trials?).
fn cluster_moved(proto: &Protocol, measured: &Measured, tr: &Tracks) -> Vec<Warning> {
    let mut warnings = Vec::new();
    for (name, l) in &proto.landmarks {
        let Some(sdef) = l.static_def() else {
            continue;
        };
        let (Some(rebuilt), Some(direct)) = (measured.point(name), tr.get(sdef)) else {
            continue;
        };
        let d: Vec<f64> = rebuilt
            .iter()
            .zip(direct.iter())
            .map(|(a, b)| (a - b).norm())
            .filter(|x| x.is_finite())
            .collect();
        if !d.is_empty() {
            let mean = d.iter().sum::<f64>() / d.len() as f64;
            if mean > 0.01 {
                warnings.push(warn(
                    Code::ClusterMoved,
                    format!(
                        "{name}: rebuilt from its cluster it lies {:.0} mm from {sdef} measured in the walking trial (cluster or marker moved between the trials?)",
                        mean * 1e3
                    ),
                ));
            }
        }
    }
    warnings
}

/// How well one protocol's markers match a trial's.
#[derive(Debug, Clone)]
pub struct Match {
    pub protocol: String,
    /// Markers of the protocol ([markers] table) found, under their name or an alias.
    pub present: usize,
    pub total: usize,
    pub missing: Vec<String>,
}

/// Rank the shipped protocols by the fraction of their markers the trial has (best first).
pub(crate) fn rank_protocols(trial: &Trial, tables: &ModelTables) -> Result<Vec<Match>> {
    let mut out = Vec::new();
    for name in tables.files.protocol_names() {
        let p = Protocol::load(&name, tables)?;
        let (total, missing) = p.missing_from(|c| trial.markers.index(c).is_some());
        out.push(Match {
            protocol: name,
            present: total - missing.len(),
            total,
            missing,
        });
    }
    out.sort_by(|a, b| {
        let fa = a.present as f64 / a.total.max(1) as f64;
        let fb = b.present as f64 / b.total.max(1) as f64;
        fb.total_cmp(&fa).then(b.total.cmp(&a.total))
    });
    Ok(out)
}

/// The protocol whose markers the trial has, all of them; otherwise an error listing the
/// best candidates with the markers each lacks.
pub fn detect_protocol(trial: &Trial, tables: &ModelTables) -> Result<Match> {
    if trial.markers.markers.is_empty() {
        return Err(crate::error::Error::Trial(crate::trial::no_markers_message(trial)));
    }
    let ranked = rank_protocols(trial, tables)?;
    if let Some(best) = ranked.first().filter(|m| m.missing.is_empty() && m.total > 0) {
        return Ok(best.clone());
    }
    let list: Vec<String> = ranked
        .iter()
        .take(3)
        .map(|m| {
            let mut missing = m.missing.iter().take(12).cloned().collect::<Vec<_>>().join(" ");
            if m.missing.len() > 12 {
                missing.push_str(&format!(" and {} more", m.missing.len() - 12));
            }
            format!(
                "{} ({} of {} markers; missing {missing})",
                m.protocol, m.present, m.total
            )
        })
        .collect();
    Err(crate::error::Error::Trial(format!(
        "{}: no marker protocol matches its markers; best candidates: {}. Name one with --protocol (or [markers] protocol in a manifest), or write one (docs/formats.md)",
        trial.source.display(),
        list.join("; ")
    )))
}
