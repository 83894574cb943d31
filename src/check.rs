//! `gaitlab check`: the quality report a researcher reads right after capture.

use crate::context::Context;
use crate::error::Result;
pub use crate::kinematics::SegmentScale;
use crate::signal::events::{Contact, Cycle};
use crate::signal::gaps::GapReport;
use crate::signal::{Prepared, SignalSettings};
use crate::trial::{Event, LabAxes, Subject, Trial};
use crate::warning::Warning;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// One plate (or pre-combined foot channel) in the report.
#[derive(Debug, Clone, Serialize)]
pub struct PlateReport {
    pub name: String,
    /// C3D TYPE (1–4), or 0 for pre-reduced ground reactions.
    #[serde(rename = "type")]
    pub plate_type: u8,
    pub rate_hz: f64,
    pub samples: usize,
    /// Foot named by the file itself.
    pub foot_in_file: Option<String>,
    pub contacts: Vec<Contact>,
    pub notes: Vec<String>,
}

/// One analog channel of the capture (C3D), with the muscles its name maps to.
#[derive(Debug, Clone, Serialize)]
pub struct AnalogReport {
    pub name: String,
    pub unit: String,
    pub rate_hz: f64,
    /// The model muscles the channel's name stands for (data/emg/channel_names.csv).
    pub muscles: Vec<String>,
}

/// The static (calibration) trial in the report.
#[derive(Debug, Clone, Serialize)]
pub struct StaticReport {
    pub path: String,
    pub frames: usize,
    pub rate_hz: f64,
    pub markers: Vec<String>,
}

/// The protocol part of the report (filled once a protocol is named).
#[derive(Debug, Clone, Serialize, Default)]
pub struct ProtocolReport {
    pub name: String,
    /// Markers the protocol needs that the trial lacks (dynamic and static).
    pub missing_markers: Vec<String>,
    /// Segments without markers, locked to their parent.
    pub locked_segments: Vec<String>,
    /// Scaled segment lengths (m) and factors.
    pub segments: Vec<SegmentScale>,
    /// Markers present in the trial but not used by the protocol.
    pub unused_markers: Vec<String>,
    /// Static offsets calibrated (a static trial, or one named beside a walk): segment,
    /// Plug-in Gait's [plantarflexion, rotation] in degrees.
    pub static_offsets: Vec<(String, [f64; 2])>,
    /// Subject measurements not given, measured on the static trial.
    pub subject_measured: Vec<crate::protocol::measurement::SubjectMeasurement>,
}

/// Everything `check` reports.
#[derive(Debug, Clone, Serialize)]
pub struct CheckReport {
    /// The trial can be analysed (or, for a static trial, used as a calibration).
    pub ok: bool,
    /// A static (calibration) trial: the subject stands still. Its protocol section says
    /// what it measures (segment lengths, the markers found).
    pub static_capture: bool,
    /// How far the markers' centroid moves over the recording (m).
    pub travel_m: f64,
    /// No markers at all: an EMG or other analog recording, described, not analysed.
    pub analog_only: bool,
    /// The analog channels of a C3D (empty for other formats).
    pub analog: Vec<AnalogReport>,
    /// Why not, when `ok` is false.
    pub errors: Vec<String>,
    pub trial: String,
    pub source: String,
    pub frames: usize,
    pub marker_rate_hz: f64,
    pub duration_s: f64,
    pub first_frame: u32,
    pub units: String,
    pub lab: LabAxes,
    pub subject: Subject,
    pub markers: Vec<String>,
    pub virtual_points: Vec<String>,
    pub model_outputs: Vec<String>,
    pub gaps: BTreeMap<String, GapReport>,
    pub plates: Vec<PlateReport>,
    pub events: Vec<Event>,
    pub cycle: Option<Cycle>,
    /// Every complete cycle of each foot (the analysed one among them).
    pub cycles: Vec<crate::signal::cycles::GaitCycle>,
    /// Their spatiotemporal parameters.
    pub spatiotemporal: Vec<crate::signal::spatiotemporal::Spatiotemporal>,
    #[serde(rename = "static")]
    pub static_trial: Option<StaticReport>,
    pub protocol: Option<ProtocolReport>,
    /// Import notes of the readers, then the stages' warnings (messages).
    pub warnings: Vec<String>,
    /// The stages' warnings with their stage and code.
    pub warnings_detail: Vec<Warning>,
    /// Capture QA findings (kind, channel, start_s, end_s, severity, action, detail).
    pub qa: Vec<crate::signal::qa::Finding>,
    /// One word from the QA: good, check (warnings) or bad (errors).
    pub qa_status: crate::signal::qa::TrialStatus,
    /// Old setting names met in the manifest or on the command line, and their new names.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub settings_notes: Vec<String>,
    /// What `run` gives with the same settings (the one preflight both follow).
    pub preflight: Option<crate::pipeline::Preflight>,
}

/// Build the report from a loaded trial, its signal stage and the stage's warnings.
pub fn report(trial: &Trial, prepared: &Prepared, signal_warnings: &[Warning]) -> CheckReport {
    let mut errors = Vec::new();
    if trial.markers.frames < crate::signal::butterworth::MIN_SAMPLES {
        errors.push(format!("{} marker frames: too few to analyse", trial.markers.frames));
    }
    let analog_only = trial.markers.markers.is_empty();
    if analog_only {
        errors.push(crate::trial::no_markers_message(trial));
    }
    // A subject who stands still is a static (calibration) trial, not a walk without a cycle.
    let still = crate::trial::probe::Stillness::of(&trial.markers);
    let travel_m = still.travel_m;
    let static_capture = !analog_only && still.is_static();
    if prepared.cycle.is_none() && !static_capture && !analog_only {
        errors.push("no cycle to analyse (see warnings)".into());
    }
    let plates = trial
        .plates
        .iter()
        .enumerate()
        .map(|(i, p)| PlateReport {
            name: p.name.clone(),
            plate_type: p.plate_type,
            rate_hz: p.rate_hz,
            samples: p.samples(),
            foot_in_file: p.foot.map(|f| f.name().to_string()),
            contacts: prepared.contacts.iter().filter(|c| c.plate == i).cloned().collect(),
            notes: p.notes.clone(),
        })
        .collect();
    let mut warnings = trial.warnings.clone();
    warnings.extend(signal_warnings.iter().map(|w| w.message.clone()));
    let qa = crate::signal::qa::findings(prepared, trial.subject.mass_kg);
    let qa_status = crate::signal::qa::TrialStatus::of(&qa);
    CheckReport {
        qa,
        qa_status,
        settings_notes: trial.settings.notes.clone(),
        ok: errors.is_empty(),
        static_capture,
        travel_m,
        analog_only,
        analog: Vec::new(),
        errors,
        trial: trial.name.clone(),
        source: trial.source.display().to_string(),
        frames: trial.markers.frames,
        marker_rate_hz: trial.markers.rate_hz,
        duration_s: trial.markers.duration_s(),
        first_frame: trial.markers.first_frame,
        units: trial.markers.source_units.name().to_string(),
        lab: trial.lab.clone(),
        subject: trial.subject.clone(),
        markers: trial.markers.markers.iter().map(|m| m.name.clone()).collect(),
        virtual_points: trial.markers.virtual_points.iter().map(|m| m.name.clone()).collect(),
        model_outputs: trial.markers.model_outputs.clone(),
        gaps: prepared
            .markers
            .iter()
            .map(|m| (m.name.clone(), m.gaps.clone()))
            .collect(),
        plates,
        events: prepared.events.clone(),
        cycle: prepared.cycle.clone(),
        cycles: prepared.cycles.clone(),
        spatiotemporal: prepared.spatiotemporal.clone(),
        static_trial: trial.static_markers.as_ref().map(|s| StaticReport {
            path: s.path.display().to_string(),
            frames: s.frames,
            rate_hz: s.rate_hz,
            markers: s.markers.iter().map(|m| m.name.clone()).collect(),
        }),
        protocol: None,
        preflight: None,
        warnings,
        warnings_detail: signal_warnings.to_vec(),
    }
}

/// The analog channels of a C3D capture with the muscles their names stand for (none for
/// other formats, or when the file cannot be re-read: its trial opened, so it is said there).
fn analog_report(files: &crate::data::Files, trial: &Trial) -> Vec<AnalogReport> {
    let path = &trial.markers.path;
    if !path.extension().is_some_and(|e| e.eq_ignore_ascii_case("c3d")) {
        return Vec::new();
    }
    let Ok(f) = crate::trial::c3d::read_file(path) else {
        return Vec::new();
    };
    let rate_hz = f.analog_rate();
    f.analog_labels()
        .into_iter()
        .zip(f.analog_units())
        .map(|(name, unit)| AnalogReport {
            muscles: crate::emg::default_muscles(files, &name)
                .ok()
                .flatten()
                .map(|(m, _)| m)
                .unwrap_or_default(),
            name,
            unit,
            rate_hz,
        })
        .collect()
}

/// Load, prepare and report in one call (with the protocol part when the manifest names one).
pub fn check(trial: &Trial, settings: &SignalSettings) -> Result<CheckReport> {
    let s = crate::pipeline::Settings {
        signal: *settings,
        ..Default::default()
    };
    check_in(&Context::silent(), trial, &s)
}

/// The report through the pipeline's own stages (signal, protocol, calibration) with the
/// cycle and cut-offs of `settings`.
pub fn check_in(ctx: &Context, trial: &Trial, settings: &crate::pipeline::Settings) -> Result<CheckReport> {
    let sink = crate::context::Warnings::new();
    let ctx = &ctx.with_warnings(&sink);
    let tables = crate::model::ModelTables::of(ctx.data)?;
    settings.validate()?;
    let ready = crate::pipeline::ready_in(ctx, trial, settings, &tables)?;
    let prepared = &ready.prepared;
    let mut rep = report(trial, prepared, &sink.take());
    rep.analog = analog_report(&ctx.data.files, trial);
    rep.take_preflight(&ready.preflight, &ready.subject);
    let Some(p) = &ready.protocol else {
        return Ok(rep);
    };
    // A static trial calibrates itself: measured as the static of its own protocol.
    let as_static;
    let trial = if rep.static_capture && trial.static_markers.is_none() {
        as_static = Trial {
            static_markers: Some(trial.markers.clone()),
            ..trial.clone()
        };
        &as_static
    } else {
        trial
    };
    let measured = match ready.measure {
        Some(mo) => Ok(mo),
        None => {
            let frames: Vec<usize> = match prepared.cycle_frames() {
                Ok((f, _)) => f,
                Err(_) => (0..prepared.frames).collect(),
            };
            crate::protocol::measurement::stage(ctx, trial, prepared, p, &tables, &settings.signal, &frames)
        }
    };
    {
        // A protocol that cannot be applied is said by the preflight; the capture itself is described.
        let mo = match measured {
            Ok(mo) => mo,
            Err(e) => {
                rep.warnings.push(e.to_string());
                rep.protocol = Some(ProtocolReport {
                    name: p.file.name.clone(),
                    ..Default::default()
                });
                return Ok(rep);
            }
        };
        let mo_warnings = sink.take();
        rep.warnings.extend(mo_warnings.iter().map(|w| w.message.clone()));
        rep.warnings_detail.extend(mo_warnings);
        let mut missing = mo.measured.missing_markers.clone();
        if let Some(sm) = &mo.static_measured {
            missing.extend(sm.missing_markers.iter().map(|m| format!("{m} (static)")));
        } else if p.uses_clusters() {
            missing.extend(
                p.static_markers()
                    .into_iter()
                    .map(|m| format!("{m} (static trial needed)")),
            );
        }
        let mass = ready.subject.mass_kg.unwrap_or(75.0);
        let opts = crate::kinematics::CalibrateOptions {
            neutral: None,
            knee_axis_correction: false,
            lengths: &mo.lengths,
            length_source: &mo.length_source,
            mass_kg: mass,
            height_m: ready.subject.height_m,
            sliding_knees: false,
        };
        let scales = match crate::kinematics::calibrate(tables.clone(), &mo.measured, p, &opts) {
            Ok(c) => c.scales,
            Err(e) => {
                rep.errors.push(format!("protocol {}: {e}", p.file.name));
                rep.ok = false;
                vec![]
            }
        };
        let used: std::collections::HashSet<&String> = mo.measured.resolved_markers.values().collect();
        let unused = trial
            .markers
            .markers
            .iter()
            .map(|m| &m.name)
            .filter(|n| !used.contains(n))
            .cloned()
            .collect();
        rep.protocol = Some(ProtocolReport {
            name: p.file.name.clone(),
            missing_markers: missing,
            locked_segments: mo.measured.locked.clone(),
            segments: scales,
            unused_markers: unused,
            static_offsets: mo
                .static_measured
                .as_ref()
                .map(|sm| {
                    sm.frame_offsets
                        .iter()
                        .map(|(seg, r)| {
                            let a = crate::protocol::foot_offset_angles(r, !seg.starts_with("l_"));
                            (seg.clone(), a.map(f64::to_degrees))
                        })
                        .collect()
                })
                .unwrap_or_default(),
            subject_measured: mo.subject_measured.clone(),
        });
    }
    Ok(rep)
}

impl CheckReport {
    /// The preflight's verdict into the report: `ok` is what `run` does (a static trial is
    /// ok as a calibration), its reason among the errors, the subject as the run uses it.
    fn take_preflight(&mut self, pre: &crate::pipeline::Preflight, subject: &Subject) {
        self.static_capture = pre.static_capture;
        if let Some(why) = &pre.kinematics.why_not
            && !pre.static_capture
            && !self.errors.iter().any(|e| why.starts_with(e.as_str()))
        {
            self.errors.retain(|e| !e.starts_with("no cycle to analyse"));
            self.errors.push(why.clone());
        }
        self.ok = self.errors.is_empty() && (pre.kinematics.can || pre.static_capture);
        self.subject = subject.clone();
        self.preflight = Some(pre.clone());
    }

    /// The human-readable report.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        self.text_head(&mut s);
        self.text_qa(&mut s);
        self.text_recording(&mut s);
        self.text_plates(&mut s);
        if self.analog_only {
            self.text_analog(&mut s);
        }
        self.text_events(&mut s);
        self.text_cycles(&mut s);
        self.text_protocol(&mut s);
        self.text_warnings(&mut s);
        s
    }

    /// The trial, its kind and the one-line verdict.
    fn text_head(&self, s: &mut String) {
        let _ = writeln!(s, "trial      {}  ({})", self.trial, self.source);
        if self.analog_only {
            let emg = self.analog.iter().filter(|a| !a.muscles.is_empty()).count();
            let _ = writeln!(
                s,
                "kind       analog recording (no markers): {} analog channel(s){}, {emg} of them EMG mapped to muscles",
                self.analog.len(),
                self.analog
                    .first()
                    .map(|a| format!(" at {} Hz", a.rate_hz))
                    .unwrap_or_default()
            );
        }
        if self.static_capture {
            let _ = writeln!(
                s,
                "kind       static (calibration) trial: the subject stands still (markers travel {:.0} mm){}",
                self.travel_m * 1e3,
                self.protocol
                    .as_ref()
                    .map(|p| format!("; calibrates protocol {} (segment lengths below)", p.name))
                    .unwrap_or_default()
            );
        }
        let _ = writeln!(
            s,
            "status     {}",
            match &self.preflight {
                _ if self.static_capture && self.ok =>
                    "cannot be analysed: a static (calibration) trial — usable as the static of a walk of its subject"
                        .to_string(),
                Some(pre) if self.errors.is_empty() || !pre.kinematics.can => pre.headline(),
                _ => format!("cannot be analysed: {}", self.errors.join("; ")),
            }
        );
        if let Some(pre) = self.preflight.as_ref().filter(|p| p.kinematics.can) {
            let _ = writeln!(s, "gives      {}", pre.gives());
        }
        for n in &self.settings_notes {
            let _ = writeln!(s, "note       {n}");
        }
    }

    /// The QA verdict and the findings worth a look.
    fn text_qa(&self, s: &mut String) {
        {
            use crate::signal::qa::Severity;
            let serious: Vec<&crate::signal::qa::Finding> =
                self.qa.iter().filter(|f| f.severity > Severity::Info).collect();
            let info = self.qa.len() - serious.len();
            let _ = writeln!(
                s,
                "qa         {} — {} finding(s) to look at, {info} for information (gaps filled and the like; --json lists all)",
                self.qa_status.name(),
                serious.len()
            );
            for f in serious {
                let sev = if f.severity == Severity::Error {
                    "ERROR"
                } else {
                    "warn "
                };
                let kind = f.kind.name();
                let _ = writeln!(
                    s,
                    "           {sev} {kind:<14} {:<12} {:>7.3}–{:<7.3} s  {}; {}",
                    f.channel, f.start_s, f.end_s, f.detail, f.action
                );
            }
        }
    }

    /// Subject, markers, lab axes and gaps.
    fn text_analog(&self, s: &mut String) {
        if self.analog.is_empty() {
            return;
        }
        let _ = writeln!(
            s,
            "analog     {} channel(s) at {} Hz",
            self.analog.len(),
            self.analog[0].rate_hz
        );
        for a in &self.analog {
            let unit = if a.unit.is_empty() { "no unit" } else { a.unit.as_str() };
            let muscles = if a.muscles.is_empty() {
                String::new()
            } else {
                format!(" → EMG of {}", a.muscles.join(" "))
            };
            let _ = writeln!(s, "           {} ({unit}){muscles}", a.name);
        }
    }

    fn text_recording(&self, s: &mut String) {
        let mass = self.subject.mass_kg.map_or("unknown".into(), |m| format!("{m} kg"));
        let height = self.subject.height_m.map_or("unknown".into(), |h| format!("{h:.3} m"));
        let _ = writeln!(s, "subject    mass {mass}, height {height} ({})", self.subject.source);
        let _ = writeln!(
            s,
            "markers    {} frames at {} Hz ({:.3} s, first frame {}), stored in {}",
            self.frames, self.marker_rate_hz, self.duration_s, self.first_frame, self.units
        );
        let _ = writeln!(
            s,
            "lab axes   up {}, forward {} ({})",
            self.lab.up.name(),
            self.lab.forward.name(),
            self.lab.how
        );
        let _ = writeln!(
            s,
            "           {} markers: {}",
            self.markers.len(),
            self.markers.join(" ")
        );
        if !self.virtual_points.is_empty() {
            let _ = writeln!(
                s,
                "           {} derived points (not used as markers): {}",
                self.virtual_points.len(),
                self.virtual_points.join(" ")
            );
        }
        if !self.model_outputs.is_empty() {
            let _ = writeln!(
                s,
                "           {} vendor model outputs ignored",
                self.model_outputs.len()
            );
        }
        let gappy: Vec<_> = self.gaps.iter().filter(|(_, g)| g.count > 0).collect();
        if gappy.is_empty() {
            let _ = writeln!(s, "gaps       none");
        } else {
            let _ = writeln!(
                s,
                "gaps       marker              runs  longest        missing  filled  left"
            );
            for (name, g) in gappy {
                let _ = writeln!(
                    s,
                    "           {:<18} {:>5}  {:>4} fr {:>6.3} s {:>7}  {:>6}  {:>4}",
                    name, g.count, g.longest_frames, g.longest_s, g.missing_frames, g.filled, g.unfilled
                );
            }
        }
    }

    /// Each plate and its contacts.
    fn text_plates(&self, s: &mut String) {
        if self.plates.is_empty() {
            let _ = writeln!(s, "plates     none");
        }
        for p in &self.plates {
            let kind = if p.plate_type == 0 {
                "pre-combined".to_string()
            } else {
                format!("TYPE {}", p.plate_type)
            };
            let file_foot = p
                .foot_in_file
                .as_deref()
                .map(|f| format!(", file says {f}"))
                .unwrap_or_default();
            let _ = writeln!(
                s,
                "plate      {} ({kind}, {} Hz, {} samples{file_foot})",
                p.name, p.rate_hz, p.samples
            );
            for c in &p.contacts {
                let foot = c.foot.map_or("unassigned", |f| f.name());
                let d = c
                    .cop_to_foot_m
                    .map(|d| format!(", COP {:.0} mm from foot markers", d * 1e3))
                    .unwrap_or_default();
                let edge = match (c.starts_loaded, c.ends_loaded) {
                    (true, true) => " [loaded for the whole record]",
                    (true, false) => " [already loaded at start]",
                    (false, true) => " [still loaded at end]",
                    _ => "",
                };
                let flags = if c.flags.is_empty() {
                    String::new()
                } else {
                    format!(
                        " FLAGS: {}",
                        c.flags.iter().map(|f| f.key()).collect::<Vec<_>>().join(", ")
                    )
                };
                let _ = writeln!(
                    s,
                    "             contact {:>7.3}–{:<7.3} s  {:<10} peak {:>5.0} N{d}{edge}{flags}",
                    c.start_s, c.end_s, foot, c.peak_n
                );
            }
            for n in &p.notes {
                let _ = writeln!(s, "             note: {n}");
            }
        }
    }

    /// The events found.
    fn text_events(&self, s: &mut String) {
        if self.events.is_empty() {
            let _ = writeln!(s, "events     none");
        } else {
            let _ = writeln!(s, "events     time (s)  foot   kind         source");
            for e in &self.events {
                let src = match e.source {
                    crate::trial::EventSource::Force => "force plate",
                    crate::trial::EventSource::File => "file",
                    crate::trial::EventSource::Kinematic => "kinematic",
                };
                let _ = writeln!(
                    s,
                    "           {:>8.3}  {:<6} {:<12} {src}",
                    e.time_s,
                    e.foot.name(),
                    e.kind.name()
                );
            }
        }
    }

    /// The analysed cycle and every complete cycle per foot.
    fn text_cycles(&self, s: &mut String) {
        match &self.cycle {
            Some(c) => {
                let to = c
                    .toe_off_s
                    .map(|t| format!(", toe off {t:.3} s ({:.0} %)", c.toe_off_pct.unwrap_or(0.0)))
                    .unwrap_or_default();
                let _ = writeln!(
                    s,
                    "cycle      {:.3}–{:.3} s ({:.3} s), {}{to}",
                    c.start_s,
                    c.end_s,
                    c.end_s - c.start_s,
                    c.source
                );
            }
            None => {
                let _ = writeln!(s, "cycle      none");
            }
        }
        for side in [crate::trial::Side::Right, crate::trial::Side::Left] {
            let mine: Vec<&crate::signal::cycles::GaitCycle> = self.cycles.iter().filter(|c| c.foot == side).collect();
            if mine.is_empty() {
                continue;
            }
            let kinetic = mine.iter().filter(|c| c.kinetics).count();
            let _ = writeln!(
                s,
                "cycles     {}: {} complete ({kinetic} with the stance on a plate)",
                side.name(),
                mine.len()
            );
            for c in mine {
                let st = self
                    .spatiotemporal
                    .iter()
                    .find(|x| x.foot == c.foot && x.index == c.index);
                let speed = st
                    .and_then(|x| x.walking_speed_m_per_s)
                    .map_or(String::new(), |v| format!(", {v:.2} m/s"));
                let stance = c.toe_off_pct().map_or(String::new(), |p| format!(", stance {p:.0} %"));
                let _ = writeln!(
                    s,
                    "           {:<3} {:.3}–{:.3} s{stance}{speed}{}",
                    c.label(),
                    c.start_s,
                    c.end_s,
                    if c.kinetics { ", kinetics" } else { "" }
                );
            }
        }
    }

    /// The static trial and what the protocol made of the capture.
    fn text_protocol(&self, s: &mut String) {
        if let Some(st) = &self.static_trial {
            let _ = writeln!(
                s,
                "static     {} ({} frames at {} Hz, {} markers)",
                st.path,
                st.frames,
                st.rate_hz,
                st.markers.len()
            );
        }
        if let Some(p) = &self.protocol {
            let _ = writeln!(s, "protocol   {}", p.name);
            if p.missing_markers.is_empty() {
                let _ = writeln!(s, "           all markers the protocol needs are present");
            } else {
                let _ = writeln!(s, "           missing: {}", p.missing_markers.join(" "));
            }
            if !p.locked_segments.is_empty() {
                let _ = writeln!(
                    s,
                    "           locked to their parent (no markers): {}",
                    p.locked_segments.join(" ")
                );
            }
            for (seg, [pf, rot]) in &p.static_offsets {
                let _ = writeln!(
                    s,
                    "           static offset {seg}: plantarflexion {pf:.2}°, rotation {rot:.2}° (Plug-in Gait's StaticPlantFlex, StaticRotOff)"
                );
            }
            for m in &p.subject_measured {
                let _ = writeln!(
                    s,
                    "           measured {}{}: {:.1} mm ({})",
                    m.key,
                    m.side.as_deref().map(|s| format!(" {s}")).unwrap_or_default(),
                    m.value_m * 1e3,
                    m.how
                );
            }
            if !p.segments.is_empty() {
                let _ = writeln!(s, "           segment          length    reference  factor  from");
                for g in &p.segments {
                    let _ = writeln!(
                        s,
                        "           {:<16} {:>7.4} m {:>7.4} m {:>7.3}  {}",
                        g.segment, g.length_m, g.reference_m, g.factor, g.source
                    );
                }
            }
        }
    }

    /// The warnings.
    fn text_warnings(&self, s: &mut String) {
        if !self.warnings.is_empty() {
            let _ = writeln!(s, "warnings");
            for w in &self.warnings {
                let _ = writeln!(s, "  - {w}");
            }
        }
    }
}
