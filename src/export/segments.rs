//! The independent-segment model's tables (`joint_angles_segments.csv`,
//! `joint_moments_segments.csv`, `joint_powers_segments.csv`: the columns of the multibody
//! model's tables, for the joints the segments give — the knee with all three angles) and
//! its part of report.json `models`.

use crate::cycles::joint_stem;
use crate::error::Result;
use crate::io::write_csv;
use crate::pipeline::Results;
use crate::segments::SegmentResults;
use crate::vendor::Quantity;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// The clinical word of a joint's plane (the multibody model's DOF names, the knee's frontal
/// and transverse added).
fn plane_word(dof_names: &[String], key: &str, plane: usize) -> String {
    dof_names.get(plane).cloned().unwrap_or_else(|| {
        let ankle = key.ends_with("ankle");
        match (plane, ankle) {
            (1, false) => "adduction".into(),
            (1, true) => "inversion".into(),
            _ => "internal_rotation".into(),
        }
    })
}

/// gaitlab-convention series of the segments (angles deg, moments N·m/kg, powers W/kg) per
/// column, through data/vendor/plug-in-gait.csv.
pub(crate) fn columns(seg: &SegmentResults, quantity: Quantity) -> Result<Vec<(String, Vec<f64>)>> {
    let t = &seg.tables;
    let mut out: Vec<(String, Vec<f64>)> = Vec::new();
    for row in crate::vendor::mapping(t)? {
        if row.kind != quantity {
            continue;
        }
        let Some(ji) = t.joint(&row.joint) else { continue };
        let Some(o) = seg.output(&row.output) else { continue };
        let j = &t.joints[ji];
        let name = match quantity {
            Quantity::Angle => format!("{}_{}", j.key, plane_word(&j.dof_names, &j.key, row.plane)),
            Quantity::Moment => format!("{}_{}", joint_stem(&j.key), crate::vendor::PLANES[row.plane.min(2)]),
            Quantity::Power => format!("{}_power", joint_stem(&j.key)),
        };
        let c = row.component_index();
        let f = row.sign * row.scale;
        out.push((name, o.iter().map(|v| f * v[c]).collect()));
    }
    Ok(out)
}

/// Write the three tables (those the run has).
pub(crate) fn write(dir: &Path, r: &Results) -> Result<Vec<PathBuf>> {
    let Some(seg) = &r.segments else {
        return Ok(Vec::new());
    };
    let mut files = Vec::new();
    for (q, file) in [
        (Quantity::Angle, "joint_angles_segments.csv"),
        (Quantity::Moment, "joint_moments_segments.csv"),
        (Quantity::Power, "joint_powers_segments.csv"),
    ] {
        let cols = columns(seg, q)?;
        if cols.is_empty() {
            continue;
        }
        let mut header = vec!["time_s".to_string(), "cycle_pct".to_string()];
        header.extend(cols.iter().map(|(n, _)| n.clone()));
        let rows = (0..seg.frames.len()).map(|i| {
            let mut row = vec![seg.times[i], seg.cycle_pct[i]];
            row.extend(cols.iter().map(|(_, v)| v[i]));
            row
        });
        let p = dir.join(file);
        write_csv(&p, &header, rows)?;
        files.push(p);
    }
    Ok(files)
}

/// report.json `models`: each model's residuals and provenance.
pub(crate) fn models_report(r: &Results) -> Value {
    let mut models = serde_json::Map::new();
    if let Some(m) = &r.motion {
        let mut mb = json!({
            "kind": "multibody",
            "frames": m.frames.len(),
            "max_constraint_violation": m.max_constraint_violation(),
            "rms_marker_error_m": m.rms_marker_error_m(),
        });
        if let Some(d) = &r.dynamics {
            let (f, mo) = d.residual_rms();
            mb["base_residual_rms"] = json!({"force_n": f, "moment_nm": mo});
        }
        models.insert("multibody".into(), mb);
    }
    if let Some(s) = &r.segments {
        let mut v = json!({
            "kind": "segments",
            "method": "Plug-in Gait / CGM1: six degrees of freedom per segment, YXZ Cardan angles, Newton–Euler from the feet up, Dempster's segment parameters",
            "frames": s.frames.len(),
            "frames_without_pose": s.frames_without_pose,
            "markers": s.markers,
            "tibial_torsion_rad": s.tibial_torsion_rad,
            "segment_lengths": s.lengths,
        });
        v["kinetics"] = json!(s.dynamics.is_some());
        models.insert("segments".into(), v);
    }
    Value::Object(models)
}
