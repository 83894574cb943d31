//! CSV tables and the JSON report of a run.

use crate::error::{Error, Result};
use crate::pipeline::Results;
use crate::trial::Trial;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

fn csv_bytes(header: &[String], rows: impl Iterator<Item = Vec<f64>>) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header).map_err(|e| Error::Trial(e.to_string()))?;
    for r in rows {
        w.write_record(r.iter().map(|v| {
            if v.is_finite() {
                format!("{v:.9}")
            } else {
                String::new()
            }
        }))
        .map_err(|e| Error::Trial(e.to_string()))?;
    }
    w.into_inner().map_err(|e| Error::Trial(e.to_string()))
}

/// Write one CSV atomically.
pub fn write_csv(path: &Path, header: &[String], rows: impl Iterator<Item = Vec<f64>>) -> Result<()> {
    crate::export::atomic_write(path, &csv_bytes(header, rows)?)
}

/// kinematics.csv and joint_angles.csv.
pub fn write_kinematics(dir: &Path, r: &Results) -> Result<Vec<PathBuf>> {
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
        "subject": trial.subject,
        "settings": r.settings,
        "protocol": r.protocol.as_ref().map(|p| p.file.name.clone()),
        "cycle": r.prepared.cycle,
        "timings_ms": r.timings_ms,
        "warnings": r.warnings,
    });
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
        v["segments"] = json!(m.calibrated.scales);
        v["markers_on_model"] = json!(m.calibrated.markers.len());
        v["knee_axis_rotation_deg"] = json!(m.calibrated.knee_axis_rotation_deg);
        if let Some(me) = &r.measured {
            let f = |name: &str, k: usize| me.point(name).map(|v| v[k]).filter(crate::math::is_finite3);
            let errs: serde_json::Map<String, Value> =
                m.marker_errors_m(&f).into_iter().map(|(n, e)| (n, json!(e))).collect();
            v["marker_rms_m"] = Value::Object(errs);
        }
    }
    if let Some(me) = &r.measured {
        v["missing_markers"] = json!(me.missing_markers);
        v["locked_segments"] = json!(me.locked);
    }
    v
}

/// Write report.json atomically.
pub fn write_report(dir: &Path, trial: &Trial, r: &Results) -> Result<PathBuf> {
    let p = dir.join("report.json");
    let text = serde_json::to_string_pretty(&report(trial, r)).expect("report serialises");
    crate::export::atomic_write(&p, text.as_bytes())?;
    Ok(p)
}
