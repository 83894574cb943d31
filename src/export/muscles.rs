//! Muscle outputs: moment_arms.csv, activations_<cost>.csv, muscle_forces_<cost>.csv,
//! excitations_<cost>.csv (whole-cycle solve), so_status_<cost>.csv and the `so` / `muscles` sections of report.json.

use crate::error::{Error, Result};
use crate::io::write_csv;
use crate::pipeline::Results;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.9}")
    } else {
        String::new()
    }
}

/// One per-muscle column set of a static-optimization frame.
type FrameValues = fn(&crate::optim::SoFrame) -> &[f64];

/// Write every muscle table of a run.
pub fn write_muscles(dir: &Path, r: &Results) -> Result<Vec<PathBuf>> {
    let (Some(m), Some(geo)) = (&r.motion, &r.muscles) else {
        return Ok(vec![]);
    };
    let mut files = Vec::new();
    // Moment arms of every muscle about every right-leg DOF it crosses.
    let mut header = vec!["time_s".to_string(), "cycle_pct".to_string()];
    let mut pairs = Vec::new();
    for (mi, mu) in geo.set.muscles.iter().enumerate() {
        for (k, d) in geo.dofs.iter().enumerate() {
            if geo.crosses(mi, k) {
                header.push(format!("{}__{}", mu.key, d.name));
                pairs.push((k, mi));
            }
        }
    }
    let rows = geo.frames.iter().enumerate().map(|(n, g)| {
        let mut row = vec![m.times[n], m.cycle_pct[n]];
        row.extend(pairs.iter().map(|&(k, mi)| g.moment_arms_m[(k, mi)]));
        row
    });
    let p = dir.join("moment_arms.csv");
    write_csv(&p, &header, rows)?;
    files.push(p);
    let keys: Vec<String> = geo.set.muscles.iter().map(|x| x.key.clone()).collect();
    for so in &r.optimization {
        let c = so.cost.key();
        let mut header = vec!["time_s".to_string(), "cycle_pct".to_string()];
        header.extend(keys.iter().cloned());
        let tables: [(&str, FrameValues); 2] = [
            ("activations", |f| &f.activations),
            ("muscle_forces", |f| &f.fibre_force_n),
        ];
        let excitations = so.excitations.as_ref();
        let tables = tables
            .iter()
            .map(|(stem, values)| (*stem, so.frames.iter().map(|f| values(f).to_vec()).collect::<Vec<_>>()))
            .chain(excitations.map(|e| ("excitations", e.clone())));
        for (stem, values) in tables {
            let p = dir.join(format!("{stem}_{c}.csv"));
            // A muscle crossing a joint QA masks at a frame is an empty cell there.
            let rows = values.iter().enumerate().map(|(n, f)| {
                let mut row = vec![m.times[n], m.cycle_pct[n]];
                row.extend(f.iter().zip(&geo.set.muscles).map(|(&v, mu)| {
                    if r.kinetics_mask.any(n, &mu.crossed_joints) {
                        f64::NAN
                    } else {
                        v
                    }
                }));
                row
            });
            write_csv(&p, &header, rows)?;
            files.push(p);
        }
        // Status table (mixed text and numbers).
        let mut w = csv::Writer::from_writer(Vec::new());
        let mut head: Vec<String> = [
            "time_s",
            "cycle_pct",
            "status",
            "solver_status",
            "iterations",
            &format!("objective_{}", so.cost.objective_unit(&so.settings).replace('^', "")),
            "equation_residual_rel",
            "max_activation",
            "saturated_muscles",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for d in &geo.dofs {
            head.push(format!("reserve_{}_nm", d.name));
        }
        head.push("reserve_max_pct_of_driver_torque".into());
        let carried: Vec<usize> = (0..geo.dofs.len())
            .filter(|&k| so.settings.ankle_dofs.carried_by_joint(&geo.dofs[k].name))
            .collect();
        for &k in &carried {
            head.push(format!("joint_{}_nm", geo.dofs[k].name));
        }
        head.push("unmet_equations".into());
        w.write_record(&head).map_err(|e| Error::Trial(e.to_string()))?;
        for (n, f) in so.frames.iter().enumerate() {
            let maxa = f
                .activations
                .iter()
                .copied()
                .filter(|a| a.is_finite())
                .fold(f64::NAN, f64::max);
            let mut rec = vec![
                num(m.times[n]),
                num(m.cycle_pct[n]),
                f.status.key().to_string(),
                f.solver_status.to_string(),
                f.iterations.to_string(),
                num(f.objective),
                num(f.equation_residual_rel),
                num(maxa),
                f.saturated
                    .iter()
                    .map(|&i| keys[i].as_str())
                    .collect::<Vec<_>>()
                    .join(" "),
            ];
            rec.extend(f.reserve_nm.iter().map(|&v| num(v)));
            rec.push(num(f.reserve_max_pct()));
            rec.extend(carried.iter().map(|&k| num(f.joint_carried_nm[k])));
            rec.push(
                f.unmet
                    .iter()
                    .map(|(d, t)| format!("{d}:{t:.1}"))
                    .collect::<Vec<_>>()
                    .join(" "),
            );
            w.write_record(&rec).map_err(|e| Error::Trial(e.to_string()))?;
        }
        let bytes = w.into_inner().map_err(|e| Error::Trial(e.to_string()))?;
        let p = dir.join(format!("so_status_{c}.csv"));
        crate::io::atomic_write(&p, &bytes)?;
        files.push(p);
    }
    Ok(files)
}

/// The `muscles` and `so` sections of report.json.
pub(crate) fn report_sections(r: &Results, v: &mut Value) {
    let (Some(m), Some(geo)) = (&r.motion, &r.muscles) else {
        return;
    };
    let scaling: Vec<Value> = geo
        .set
        .muscles
        .iter()
        .map(|x| {
            json!({
                "muscle": x.key,
                "f0_n": x.f0_n,
                "passive_f0_n": x.passive_f0_n,
                "l0_m": x.l0_m,
                "lt_m": x.lt_m,
                "standing_lmt_reference_m": x.standing_lmt_m.0,
                "standing_lmt_subject_m": x.standing_lmt_m.1,
                "standing_fibre_ratio_reference": x.standing_fibre_ratio,
                "standing_fibre_ratio_used": x.standing_fibre_ratio_used,
                "tendon_adjusted": x.tendon_adjusted,
            })
        })
        .collect();
    let t = &m.calibrated.model.tables;
    let body_scale: serde_json::Map<String, Value> = geo
        .set
        .body_scale
        .iter()
        .map(|(b, s)| (t.segments[*b].key.clone(), json!(s)))
        .collect();
    // Normalised fibre length L_m/L0 over the analysed frames (rigid tendon); null for a
    // muscle slack at every frame.
    let fibre_length_range: serde_json::Map<String, Value> = geo
        .set
        .muscles
        .iter()
        .enumerate()
        .map(|(i, mu)| {
            let lengths = geo.frames.iter().filter_map(|f| {
                crate::muscle::hill::fibre(f.lmt_m[i], 0.0, mu.l0_m, mu.lt_m, mu.pennation0_rad)
                    .map(|x| x.length_m / mu.l0_m)
            });
            (mu.key.clone(), range_json(lengths))
        })
        .collect();
    // Frames where a musculotendon is not longer than its tendon (slack: no fibre length).
    let fibre_slack_frames: serde_json::Map<String, Value> = geo
        .set
        .muscles
        .iter()
        .enumerate()
        .filter_map(|(i, mu)| {
            let n = geo.frames.iter().filter(|f| f.lmt_m[i] <= mu.lt_m).count();
            (n > 0).then(|| (mu.key.clone(), json!(n)))
        })
        .collect();
    v["muscles"] = json!({
        "paths": r.settings.muscles.paths,
        "curves": r.settings.muscles.curves,
        "calibration": r.settings.muscles.calibration,
        "walking_fibre_band": r.settings.muscles.walking_fibre_band,
        "strength": r.settings.muscles.strength,
        "fibre_length_range": fibre_length_range,
        "fibre_slack_frames": fibre_slack_frames,
        "count": geo.set.muscles.len(),
        // The legs solved (`settings.muscles.legs = auto` made concrete).
        "legs": match (geo.set.muscles.iter().any(|m| !m.key.ends_with("_l")), geo.set.muscles.iter().any(|m| m.key.ends_with("_l"))) {
            (true, true) => "both",
            (false, true) => "left",
            _ => "right",
        },
        "dofs": geo.dofs.iter().map(|d| d.name.clone()).collect::<Vec<_>>(),
        "body_scale": body_scale,
        "scaling": scaling,
        "scaling_notes": geo.set.warnings,
        "strength_factor": geo.set.strength_factor,
        "specific_tension_n_per_cm2": (r.settings.muscles.strength == crate::muscle::hill::Strength::Volume)
            .then_some(r.settings.muscles.specific_tension_n_per_cm2),
        "stature_m": geo.set.stature.map(|s| s.0),
        "stature_estimated": geo.set.stature.map(|s| s.1),
    });
    let mut so = serde_json::Map::new();
    for res in &r.optimization {
        use crate::optim::SoStatus::*;
        let pct = |s: crate::optim::SoStatus| -> Vec<f64> {
            res.frames
                .iter()
                .zip(&m.cycle_pct)
                .filter(|(f, _)| f.status == s)
                .map(|(_, p)| (p * 10.0).round() / 10.0)
                .collect()
        };
        let max_res = res
            .frames
            .iter()
            .map(|f| f.equation_residual_rel)
            .filter(|x| x.is_finite())
            .fold(0.0, f64::max);
        let max_reserve = res
            .frames
            .iter()
            .flat_map(|f| f.reserve_nm.iter().map(|r| r.abs()))
            .fold(0.0, f64::max);
        so.insert(
            res.cost.key().into(),
            json!({
                "frames": res.frames.len(),
                "frames_solved": res.count(Solved),
                "frames_with_reserves": res.count(SolvedWithReserves),
                "frames_infeasible": res.count(Infeasible),
                "frames_failed": res.count(SolverFailure),
                "infeasible_cycle_pct": pct(Infeasible),
                "with_reserves_cycle_pct": pct(SolvedWithReserves),
                "equation_residual_rel_max": max_res,
                "reserve_max_nm": max_reserve,
                "iterations_max": res.frames.iter().map(|f| f.iterations).max(),
                "objective_unit": res.cost.objective_unit(&res.settings),
                "sinmf_forces": res.settings.sinmf_forces,
                // As solved: a whole-cycle CIAMS whose power cones stalled is solved in SOC.
                "cubic_cone": (res.cost == crate::optim::static_opt::Cost::Ciams).then_some(res.settings.cubic_cone),
                "tendon": res.muscle_settings.tendon,
                "tendon_iterations": res.tendon,
                "reserves": res.settings.reserves,
                "reserve_weight": res.settings.reserve_weight,
                "reserve_threshold_nm": res.settings.reserve_threshold_nm,
                "ankle_dofs": res.settings.ankle_dofs,
                "joint_carried_max_nm": res
                    .frames
                    .iter()
                    .flat_map(|f| f.joint_carried_nm.iter().map(|r| r.abs()))
                    .fold(0.0, f64::max),
                "f0_scale": res.muscle_settings.f0_scale,
                "fibre_length_range": fibre_range_solved(&geo.set, res),
                "solver": format!("clarabel {CLARABEL_VERSION}"),
                // `frames` (each frame alone) or `cycle` (one problem, activation dynamics).
                "solve": if res.cycle.is_some() { "cycle" } else { "frames" },
                "cycle": res.cycle,
                "emg_informed": res.cycle.as_ref().map(|_| res.settings.emg_tracking()),
                "emg_holdout": res.cycle.as_ref().map(|_| res.settings.emg_holdout),
                "holdout_runs": res.holdout.iter().map(|h| &h.report).collect::<Vec<_>>(),
            }),
        );
    }
    v["so"] = Value::Object(so);
}

/// Per muscle [min, max] of L_m/L0 over the frames a cost solved, as solved (with compliant
/// tendons the stretched tendons' fibres); null for a muscle slack at every such frame.
fn fibre_range_solved(set: &crate::muscle::MuscleSet, res: &crate::optim::SoResult) -> serde_json::Map<String, Value> {
    set.muscles
        .iter()
        .enumerate()
        .map(|(i, mu)| {
            let lengths = res
                .frames
                .iter()
                .filter(|f| f.activations.first().is_some_and(|a| a.is_finite()))
                .map(|f| f.fibre_length_norm[i])
                .filter(|l| l.is_finite());
            (mu.key.clone(), range_json(lengths))
        })
        .collect()
}

/// [min, max] of some values, null when there are none.
fn range_json(values: impl Iterator<Item = f64>) -> Value {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), l| (a.min(l), b.max(l)));
    if lo.is_finite() { json!([lo, hi]) } else { Value::Null }
}

/// clarabel's version line as pinned in Cargo.toml (keep in step when upgrading).
const CLARABEL_VERSION: &str = "0.11";
