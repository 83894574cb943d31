//! CSV tables and the JSON report of a run.

use crate::error::Result;
use crate::io::write_csv;
use crate::pipeline::Results;
use crate::trial::Trial;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// kinematics.csv and joint_angles.csv.
pub(crate) fn write_kinematics(dir: &Path, r: &Results) -> Result<Vec<PathBuf>> {
    let Some(m) = &r.motion else { return Ok(vec![]) };
    let t = &m.calibrated.model.tables;
    let mut header = vec!["time_s".to_string(), "cycle_pct".to_string()];
    for s in &t.segments {
        for c in ["x_m", "y_m", "z_m", "e0", "e1", "e2", "e3"] {
            header.push(format!("{}_{c}", s.key));
        }
    }
    let rows = m.solutions.iter().enumerate().map(|(i, s)| {
        let mut row = vec![m.times[i], m.cycle_pct[i]];
        for p in &s.q.poses {
            row.extend(p.r.iter().copied());
            row.extend(p.p.0.iter().copied());
        }
        row
    });
    let k = dir.join("kinematics.csv");
    write_csv(&k, &header, rows)?;
    let mut header = vec!["time_s".to_string(), "cycle_pct".to_string()];
    header.extend(m.dof_names.iter().cloned());
    let rows = m.coordinates.iter().enumerate().map(|(i, c)| {
        let mut row = vec![m.times[i], m.cycle_pct[i]];
        row.extend(c.iter().copied());
        row
    });
    let a = dir.join("joint_angles.csv");
    write_csv(&a, &header, rows)?;
    Ok(vec![k, a])
}

/// The report.json content.
pub fn report(trial: &Trial, r: &Results) -> Value {
    let mut v = json!({
        "gaitlab_version": env!("CARGO_PKG_VERSION"),
        "trial": trial.name,
        "source": trial.source.display().to_string(),
        "subject": r.subject,
        "subject_sources": r.subject.sources,
        "preflight": r.preflight,
        "gives": r.preflight.gives(),
        "settings": r.settings,
        "protocol": r.protocol.as_ref().map(|p| p.file.name.clone()),
        "cycle": r.prepared.cycle,
        "timings_ms": r.timings_ms,
        "memory_peak_mb": r.memory_peak_mb,
        "import_notes": trial.warnings,
        "warnings": r.warning_messages(),
        "warnings_detail": r.warnings,
    });
    motion_report(&mut v, r);
    dynamics_report(&mut v, r);
    v["models"] = super::segments::models_report(r);
    if !r.vendor_joint_centres.is_empty() {
        v["vendor_joint_centres"] = json!(r.vendor_joint_centres);
    }
    if !r.vendor_agreement.is_empty() {
        v["vendor"] = json!(r.vendor_agreement);
    }
    v["qa"] = json!(r.qa);
    cycles_report(&mut v, r);
    v["spatiotemporal"] = json!(r.prepared.spatiotemporal);
    v["walk"] = json!(r.prepared.walk);
    v["events"] = json!(r.prepared.events);
    v["inputs"] = inputs_json(trial);
    emg_report(&mut v, r);
    v["qa_status"] = json!(crate::signal::qa::TrialStatus::of(&r.qa));
    super::muscles::report_sections(r, &mut v);
    measured_report(&mut v, trial, r);
    v
}

/// Kinematic consistency: residuals, conditioning, marker errors, segments.
fn motion_report(v: &mut Value, r: &Results) {
    if let Some(m) = &r.motion {
        let q = &m.quality;
        let max = |f: &dyn Fn(&crate::kinematics::FrameQuality) -> f64| q.iter().map(f).fold(0.0, f64::max);
        let conds: Vec<f64> = q.iter().filter_map(|x| x.condition).collect();
        v["frames"] = json!(m.frames.len());
        v["first_frame_index"] = json!(m.frames.first());
        v["max_constraint_violation"] = json!(m.max_constraint_violation());
        v["max_velocity_residual"] = json!(max(&|x| x.velocity_residual));
        v["max_acceleration_residual"] = json!(max(&|x| x.acceleration_residual));
        v["rms_marker_error_m"] = json!(m.rms_marker_error_m());
        v["max_frame_marker_rms_m"] = json!(q.iter().filter_map(|x| x.marker_rms_m).fold(0.0, f64::max));
        v["newton_iterations_max"] = json!(q.iter().map(|x| x.iterations).max());
        v["jacobian_condition_max"] = json!(conds.iter().copied().fold(0.0, f64::max));
        v["jacobian_condition_mean"] = json!(if conds.is_empty() {
            0.0
        } else {
            conds.iter().sum::<f64>() / conds.len() as f64
        });
        v["jacobian_rank_min"] = json!(q.iter().filter_map(|x| x.rank).min());
        // Provenance: how Φ_q was factorised (block-triangular over the tree, else dense LU).
        v["jacobian_tree_factorised_frames"] = json!(
            m.solutions
                .iter()
                .filter(|s| s.factor.as_ref().is_some_and(|f| f.is_tree()))
                .count()
        );
        v["segments"] = json!(m.calibrated.scales);
        v["markers_on_model"] = json!(m.calibrated.markers.len());
        v["frames_excluded"] = json!(m.excluded);
        v["knee_axis_rotation_deg"] = json!(m.calibrated.knee_axis_rotation_deg);
        if let Some(me) = &r.measured {
            let f = |name: &str, k: usize| me.point(name).map(|v| v[k]).filter(crate::math::is_finite3);
            let errs: serde_json::Map<String, Value> =
                m.marker_errors_m(&f).into_iter().map(|(n, e)| (n, json!(e))).collect();
            v["marker_rms_m"] = Value::Object(errs);
        }
    }
}

/// Inverse dynamics: base residuals, the Newton–Euler check.
fn dynamics_report(v: &mut Value, r: &Results) {
    if let (Some(m), Some(d)) = (&r.motion, &r.dynamics) {
        let (fmax, mmax) = d.residual_max();
        let (frms, mrms) = d.residual_rms();
        let bw = d.body_mass_kg * 9.81;
        let (ne_m, ne_f) = d.newton_euler_max_diff(m);
        v["residual_force_max_n"] = json!(fmax);
        v["residual_moment_max_nm"] = json!(mmax);
        v["residual_force_rms_n"] = json!(frms);
        v["residual_moment_rms_nm"] = json!(mrms);
        v["residual_force_max_pct_bw"] = json!(100.0 * fmax / bw);
        v["residual_force_rms_pct_bw"] = json!(100.0 * frms / bw);
        v["newton_euler_max_diff_nm_per_kg"] = json!(ne_m);
        v["newton_euler_max_force_diff_n_per_kg"] = json!(ne_f);
        v["equation_residual_max"] = json!(d.frames.iter().map(|f| f.equation_residual).fold(0.0, f64::max));
        v["free_moment"] = json!(d.settings.free_moment);
        // Runs whose kinetics are not physical, left empty in the tables and figures.
        v["kinetics_masked"] = json!(r.kinetics_mask.runs);
    }
}

/// Every cycle and the counts per side.
fn cycles_report(v: &mut Value, r: &Results) {
    let count = |side: crate::trial::Side, kinetics: bool| {
        r.cycles
            .iter()
            .filter(|c| c.cycle.foot == side && c.error.is_none() && (!kinetics || c.cycle.kinetics))
            .count()
    };
    use crate::trial::Side::{Left, Right};
    v["cycle_counts"] = json!({
        "right": count(Right, false),
        "left": count(Left, false),
        "right_kinetics": count(Right, true),
        "left_kinetics": count(Left, true),
    });
    v["cycles"] = json!(
        r.cycles
            .iter()
            .map(|c| {
                let mut o = json!(c.cycle);
                o["label"] = json!(c.cycle.label());
                o["toe_off_pct"] = json!(c.cycle.toe_off_pct());
                o["marker_rms_m"] = json!(c.marker_rms_m);
                o["residual_force_max_n"] = json!(c.residual_force_max_n);
                o["error"] = json!(c.error);
                o["muscles"] = json!(c.table(crate::cycles::TableKind::Activations).is_some());
                o["muscle_note"] = json!(c.muscle_note);
                o
            })
            .collect::<Vec<_>>()
    );
}

/// EMG: channels and, per cost, their agreement with the activations.
fn emg_report(v: &mut Value, r: &Results) {
    if let Some(e) = &r.emg {
        // `agreement` keyed by cost, as report.json `emg.<cost>` readers expect.
        let mut o = json!({
            "source": e.source,
            "settings": e.settings,
            "channels": e.channels,
            "unmapped": e.unmapped,
            "other_side": e.other_side,
        });
        for a in &e.agreement {
            o[a.cost.as_str()] = json!({
                "agreement": a.agreement,
                "mean_on_off": a.mean_on_off,
                "count_at_least_0_8": a.count_at_least_0_8,
                "mean_on_off_min_max": a.mean_on_off_min_max,
                "count_min_max_at_least_0_8": a.count_min_max_at_least_0_8,
                "mean_r": a.mean_r,
                "signal": a.signal,
                "signal_lowpass_hz": a.signal_lowpass_hz,
                "unfiltered": a.unfiltered,
                "delay_s": a.delay_s,
                "without_delay": a.without_delay,
                "tracked": a.tracked,
                "holdout": a.holdout,
                "holdout_mean_on_off": a.holdout.as_ref().map(|h| h.mean_on_off),
                "holdout_mean_on_off_min_max": a.holdout.as_ref().map(|h| h.mean_on_off_min_max),
                "holdout_mean_r": a.holdout.as_ref().map(|h| h.mean_r),
            });
        }
        v["emg"] = o;
    }
}

/// What the protocol measured: missing markers, locked segments, static offsets, subject values.
fn measured_report(v: &mut Value, trial: &Trial, r: &Results) {
    if let Some(me) = &r.measured {
        v["missing_markers"] = json!(me.missing_markers);
        v["locked_segments"] = json!(me.locked);
        // Static offsets applied (Plug-in Gait's foot offsets), and the vendor's own when
        // the capture stores them: a check of the static calibration.
        let source = if trial.static_markers.is_some() {
            "static trial"
        } else {
            "walking trial (mean)"
        };
        let offsets: serde_json::Map<String, Value> = me
            .frame_offsets
            .iter()
            .map(|(seg, rot)| {
                let right = !seg.starts_with("l_");
                let [pf, ro] = crate::protocol::foot_offset_angles(rot, right);
                let mut o = json!({
                    "plantarflexion_deg": pf.to_degrees(),
                    "rotation_deg": ro.to_degrees(),
                    "source": source,
                });
                let side = usize::from(!right);
                if let (Some([vp, vr]), true) = (
                    trial.subject.anthropometry.vendor_foot_offsets_rad[side],
                    seg.ends_with("foot"),
                ) {
                    o["vendor_plantarflexion_deg"] = json!(vp.to_degrees());
                    o["vendor_rotation_deg"] = json!(vr.to_degrees());
                }
                (seg.clone(), o)
            })
            .collect();
        if !offsets.is_empty() {
            v["static_offsets"] = Value::Object(offsets);
        }
        if !r.subject_measured.is_empty() {
            v["subject_measured"] = json!(r.subject_measured);
        }
    }
}

/// The files a trial was read from with their sizes and checksums (report.json `inputs`):
/// what `gaitlab batch` compares to tell that a result is up to date.
pub(crate) fn inputs_json(t: &Trial) -> Value {
    json!(
        t.input_files()
            .iter()
            .map(|p| match crate::io::file_checksum(p) {
                Ok((bytes, h)) => json!({"path": p.display().to_string(), "bytes": bytes, "fnv1a64": h}),
                Err(_) => json!({"path": p.display().to_string(), "missing": true}),
            })
            .collect::<Vec<_>>()
    )
}

/// Write report.json atomically.
pub fn write_report(dir: &Path, trial: &Trial, r: &Results, effective: &crate::settings::Effective) -> Result<PathBuf> {
    let p = dir.join("report.json");
    let mut rep = report(trial, r);
    rep["settings_sources"] = effective.sources_json();
    if !effective.notes.is_empty() {
        rep["settings_notes"] = serde_json::json!(effective.notes);
    }
    let text = serde_json::to_string_pretty(&rep)
        .map_err(|e| crate::error::Error::Trial(format!("report.json cannot be written: {e}")))?;
    crate::io::atomic_write(&p, text.as_bytes())?;
    Ok(p)
}

/// Column stem of a joint: "hip_r", "knee_l", "back".
pub use crate::cycles::joint_stem;

/// joint_moments.csv, joint_powers.csv, joint_reactions.csv, residuals.csv, newton_euler.csv.
pub fn write_dynamics(dir: &Path, r: &Results) -> Result<Vec<PathBuf>> {
    let (Some(m), Some(d)) = (&r.motion, &r.dynamics) else {
        return Ok(vec![]);
    };
    let t = &m.calibrated.model.tables;
    let kg = d.body_mass_kg;
    let bw = kg * 9.81;
    let mut out = Vec::new();
    let lead = |i: usize| vec![m.times[i], m.cycle_pct[i]];
    // Moments.
    let mut header = vec!["time_s".to_string(), "cycle_pct".to_string()];
    for j in &t.joints {
        for c in ["sagittal", "frontal", "transverse"] {
            header.push(format!("{}_{c}", joint_stem(&j.key)));
        }
    }
    // Frames QA calls not physical for a joint are empty cells (report.json `kinetics_masked`).
    let mask = &r.kinetics_mask;
    let rows = d.frames.iter().enumerate().map(|(i, f)| {
        let mut row = lead(i);
        for (ji, l) in f.joints.iter().enumerate() {
            row.extend(l.clinical.iter().map(|v| mask.value(i, ji, v / kg)));
        }
        row
    });
    let p = dir.join("joint_moments.csv");
    write_csv(&p, &header, rows)?;
    out.push(p);
    // Powers of hip, knee and ankle, both sides (W/kg).
    let n = &t.named;
    let legs = [n.r_ankle, n.r_knee, n.r_hip, n.l_ankle, n.l_knee, n.l_hip];
    let mut header = vec!["time_s".to_string(), "cycle_pct".to_string()];
    header.extend(
        legs.iter()
            .map(|&ji| format!("{}_power", joint_stem(&t.joints[ji].key))),
    );
    let rows = d.frames.iter().enumerate().map(|(i, f)| {
        let mut row = lead(i);
        row.extend(legs.iter().map(|&ji| mask.value(i, ji, f.joints[ji].power_w / kg)));
        row
    });
    let p = dir.join("joint_powers.csv");
    write_csv(&p, &header, rows)?;
    out.push(p);
    // Reactions.
    let mut header = vec!["time_s".to_string(), "cycle_pct".to_string()];
    for j in &t.joints {
        for c in ["x", "y", "z"] {
            header.push(format!("{}_{c}", joint_stem(&j.key)));
        }
    }
    let rows = d.frames.iter().enumerate().map(|(i, f)| {
        let mut row = lead(i);
        for (ji, l) in f.joints.iter().enumerate() {
            row.extend(l.force.iter().map(|v| mask.value(i, ji, v / kg)));
        }
        row
    });
    let p = dir.join("joint_reactions.csv");
    write_csv(&p, &header, rows)?;
    out.push(p);
    // Residuals.
    let header: Vec<String> = [
        "time_s",
        "cycle_pct",
        "force_x_n",
        "force_y_n",
        "force_z_n",
        "moment_x_nm",
        "moment_y_nm",
        "moment_z_nm",
        "force_pct_bw",
        "moment_nm",
        "equation_residual",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let rows = d.frames.iter().enumerate().map(|(i, f)| {
        let mut row = lead(i);
        row.extend(f.residual_force.iter());
        row.extend(f.residual_moment.iter());
        row.push(100.0 * f.residual_force.norm() / bw);
        row.push(f.residual_moment.norm());
        row.push(f.equation_residual);
        row
    });
    let p = dir.join("residuals.csv");
    write_csv(&p, &header, rows)?;
    out.push(p);
    // Newton–Euler.
    let leg = t.named.right_leg_distal_first();
    let keys = leg.map(|ji| t.joints[ji].key.as_str());
    let mut header = vec!["time_s".to_string(), "cycle_pct".to_string()];
    for k in keys {
        for c in ["sagittal", "frontal", "transverse"] {
            header.push(format!("{}_{c}", joint_stem(k)));
        }
        for c in ["x", "y", "z"] {
            header.push(format!("{}_force_{c}", joint_stem(k)));
        }
    }
    header.push("max_abs_diff_nm_per_kg".into());
    let rows = d.frames.iter().zip(&d.newton_euler).enumerate().map(|(i, (f, ne))| {
        let mut row = lead(i);
        let mut diff: f64 = 0.0;
        for (k, (w, &ji)) in ne.iter().zip(&leg).enumerate() {
            row.extend(d.newton_euler_clinical[i][k].iter().map(|v| v / kg));
            row.extend(w.force.iter().map(|v| v / kg));
            diff = diff.max((w.moment - f.joints[ji].moment).amax() / kg);
        }
        row.push(diff);
        row
    });
    out.extend(write_emg(dir, r)?);
    let p = dir.join("newton_euler.csv");
    write_csv(&p, &header, rows)?;
    out.push(p);
    Ok(out)
}

/// emg_envelopes.csv and emg_agreement_<cost>.csv (nothing without EMG).
fn write_emg(dir: &Path, r: &Results) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    if let (Some(e), Some(m)) = (&r.emg, &r.motion) {
        let mut header = vec!["time_s".to_string(), "cycle_pct".to_string()];
        header.extend(e.channels.iter().map(|c| c.name.clone()));
        let rows = (0..m.times.len()).map(|k| {
            let mut row = vec![m.times[k], m.cycle_pct[k]];
            row.extend(e.channels.iter().map(|c| c.envelope[k]));
            row
        });
        let p = dir.join("emg_envelopes.csv");
        write_csv(&p, &header, rows)?;
        out.push(p);
        for a in &e.agreement {
            let mut w = csv::Writer::from_writer(Vec::new());
            let err = |e: csv::Error| crate::error::Error::Trial(format!("emg_agreement: {e}"));
            w.write_record([
                "channel",
                "muscles",
                "on_off",
                "r",
                "on_off_min_max",
                "onset_lag_s",
                "offset_lag_s",
                "frames",
            ])
            .map_err(err)?;
            for g in &a.agreement {
                w.write_record([
                    g.channel.clone(),
                    g.muscles.join(" "),
                    format!("{:.4}", g.on_off),
                    format!("{:.4}", g.r),
                    format!("{:.4}", g.on_off_min_max),
                    g.onset_lag_s.map_or(String::new(), |x| format!("{x:.4}")),
                    g.offset_lag_s.map_or(String::new(), |x| format!("{x:.4}")),
                    g.frames.to_string(),
                ])
                .map_err(err)?;
            }
            let bytes = w
                .into_inner()
                .map_err(|e| crate::error::Error::Trial(format!("emg_agreement: {e}")))?;
            let p = dir.join(format!("emg_agreement_{}.csv", a.cost));
            crate::io::atomic_write(&p, &bytes)?;
            out.push(p);
        }
    }
    Ok(out)
}

/// vendor_series.csv: frame by frame, each vendor output (mapped to gaitlab's axes, signs and
/// units: degrees, N·m/kg, W/kg) beside gaitlab's value of the same quantity, so a
/// disagreement in vendor_comparison.csv can be looked at where it happens.
pub(crate) fn write_vendor_series(dir: &Path, r: &Results) -> Result<PathBuf> {
    let p = dir.join("vendor_series.csv");
    // The analysed frames' times: either model's (the same frames).
    let Some((times, pct)) = r
        .motion
        .as_ref()
        .map(|m| (&m.times, &m.cycle_pct))
        .or(r.segments.as_ref().map(|s| (&s.times, &s.cycle_pct)))
    else {
        return Ok(p);
    };
    let mut header = vec!["time_s".to_string(), "cycle_pct".to_string()];
    let mut columns: Vec<Vec<f64>> = Vec::new();
    for s in &r.vendor {
        header.push(format!("vendor_{}", s.source));
        columns.push(s.values.clone());
        if let Some(m) = &r.motion {
            header.push(format!("gaitlab_{}", s.source));
            columns
                .push(crate::vendor::ours(s, m, r.dynamics.as_ref()).unwrap_or_else(|| vec![f64::NAN; s.values.len()]));
        }
        if let Some(seg) = &r.segments {
            header.push(format!("segments_{}", s.source));
            columns.push(crate::segments::vendor::ours(s, seg).unwrap_or_else(|| vec![f64::NAN; s.values.len()]));
        }
    }
    let rows = (0..times.len()).map(|i| {
        let mut row = vec![times[i], pct[i]];
        row.extend(columns.iter().map(|c| c.get(i).copied().unwrap_or(f64::NAN)));
        row
    });
    write_csv(&p, &header, rows)?;
    Ok(p)
}

/// vendor_comparison.csv and vendor_series.csv, when the capture carries vendor outputs.
pub(crate) fn write_vendor(dir: &Path, r: &Results) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    if !r.vendor_agreement.is_empty() {
        out.push(write_vendor_comparison(dir, r)?);
    }
    if !r.vendor.is_empty() {
        out.push(write_vendor_series(dir, r)?);
    }
    Ok(out)
}

/// vendor_comparison.csv: gaitlab against the vendor's own outputs, per quantity, joint,
/// side and plane.
pub(crate) fn write_vendor_comparison(dir: &Path, r: &Results) -> Result<PathBuf> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let err = |e: csv::Error| crate::error::Error::Trial(format!("vendor_comparison.csv: {e}"));
    w.write_record([
        "quantity", "joint", "side", "plane", "source", "unit", "r", "rms", "frames", "window", "model",
    ])
    .map_err(err)?;
    for a in &r.vendor_agreement {
        let q = serde_json::to_value(a.quantity)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        w.write_record([
            q,
            a.joint.clone(),
            a.side.clone(),
            a.plane.clone(),
            a.source.clone(),
            a.unit.clone(),
            format!("{:.4}", a.r),
            format!("{:.4}", a.rms),
            a.frames.to_string(),
            a.window.clone(),
            a.model.clone(),
        ])
        .map_err(err)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| crate::error::Error::Trial(format!("vendor_comparison.csv: {e}")))?;
    let p = dir.join("vendor_comparison.csv");
    crate::io::atomic_write(&p, &bytes)?;
    Ok(p)
}
