//! The independent-segment model's tables (`joint_angles_segments.csv`,
//! `joint_moments_segments.csv`, `joint_powers_segments.csv`: the columns of the multibody
//! model's tables, for the joints the segments give — the knee with all three angles) and
//! its part of report.json `models`.

use crate::error::Result;
use crate::io::write_csv;
use crate::pipeline::Results;
use crate::segments::SegmentResults;
use crate::vendor::Quantity;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// gaitlab-convention series of the segments over the analysed frames.
pub(crate) fn columns(seg: &SegmentResults, quantity: Quantity) -> Vec<(String, Vec<f64>)> {
    crate::segments::gaitlab_columns(&seg.tables, &seg.mapping, &|n| seg.output(n), quantity)
}

/// Write the three tables (those the run has).
pub(crate) fn write(dir: &Path, trial: &str, r: &Results) -> Result<Vec<PathBuf>> {
    let Some(seg) = &r.segments else {
        return Ok(Vec::new());
    };
    let mut files = Vec::new();
    for (q, file) in [
        (Quantity::Angle, "joint_angles_segments.csv"),
        (Quantity::Moment, "joint_moments_segments.csv"),
        (Quantity::Power, "joint_powers_segments.csv"),
    ] {
        let cols = columns(seg, q);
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
    // Every cycle of each foot, as the multibody model's cycles/ and normalized/ tables.
    if seg.cycles.is_empty() {
        return Ok(files);
    }
    let (cdir, ndir) = (dir.join("cycles"), dir.join("normalized"));
    for d in [&cdir, &ndir] {
        std::fs::create_dir_all(d).map_err(|e| crate::error::Error::io(d, e))?;
    }
    for kind in crate::cycles::TableKind::ALL {
        for side in [crate::trial::Side::Right, crate::trial::Side::Left] {
            let mut curves = crate::cycles::SideCurves::default();
            for c in seg.cycles.iter().filter(|c| c.foot == side) {
                if let Some(t) = c.tables.iter().find(|t| t.kind == kind) {
                    curves.extend(crate::cycles::SideCurves {
                        columns: t.columns.clone(),
                        cycles: vec![(trial.to_string(), c.label.clone(), t.values.clone())],
                    });
                }
            }
            if curves.cycles.is_empty() {
                continue;
            }
            let name = format!("{}_segments_{}.csv", kind.key(), side.name());
            super::cycles::write_side_curves(&cdir.join(&name), &curves)?;
            super::cycles::write_normalized(&ndir.join(&name), &curves)?;
            files.push(cdir.join(&name));
            files.push(ndir.join(name));
        }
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
            "constants": s.constants,
        });
        v["kinetics"] = json!(s.dynamics.is_some());
        models.insert("segments".into(), v);
    }
    Value::Object(models)
}
