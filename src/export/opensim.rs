//! OpenSim interchange: `.mot`/`.sto` tables (header `nRows`, `nColumns`, `inDegrees`,
//! `endheader`, then `time` and the columns, tab-separated) and a `.trc` of the model's
//! consistent joint centres and markers.

use crate::error::Result;
use crate::pipeline::Results;
use std::path::{Path, PathBuf};

fn write_table(path: &Path, name: &str, in_degrees: bool, columns: &[String], rows: &[Vec<f64>]) -> Result<()> {
    let mut buf = Vec::new();
    crate::trial::mot::write_table(&mut buf, name, in_degrees, columns, rows)
        .map_err(|e| crate::error::Error::io(path, e))?;
    crate::io::atomic_write(path, &buf)
}

/// Write joint_angles.mot, joint_moments.sto, activations_<cost>.sto,
/// muscle_forces_<cost>.sto and model_points.trc.
pub fn write_all(dir: &Path, r: &Results) -> Result<Vec<PathBuf>> {
    let Some(m) = &r.motion else { return Ok(vec![]) };
    let mut out = Vec::new();
    // Joint angles: pelvis translations in m, angles in degrees (OpenSim's convention).
    let mut cols = vec!["time".to_string()];
    cols.extend(m.dof_names.iter().cloned());
    let rows: Vec<Vec<f64>> = m
        .coordinates
        .iter()
        .zip(&m.times)
        .map(|(c, t)| std::iter::once(*t).chain(c.iter().copied()).collect())
        .collect();
    let p = dir.join("joint_angles.mot");
    write_table(&p, "joint_angles", true, &cols, &rows)?;
    out.push(p);
    if let Some(d) = &r.dynamics {
        let t = &m.calibrated.model.tables;
        let mut cols = vec!["time".to_string()];
        for j in &t.joints {
            for c in ["sagittal", "frontal", "transverse"] {
                cols.push(format!("{}_{c}_moment", crate::export::tables::joint_stem(&j.key)));
            }
        }
        let rows: Vec<Vec<f64>> = d
            .frames
            .iter()
            .zip(&m.times)
            .map(|(f, time)| {
                let mut row = vec![*time];
                for (ji, j) in t.joints.iter().enumerate() {
                    let c = crate::dynamics::inverse::clinical_moment(j, &f.joints[ji].jcs);
                    row.extend(c.iter().copied());
                }
                row
            })
            .collect();
        let p = dir.join("joint_moments.sto");
        write_table(&p, "joint_moments_Nm", false, &cols, &rows)?;
        out.push(p);
    }
    if let Some(g) = &r.muscles {
        for so in &r.optimization {
            let mut cols = vec!["time".to_string()];
            cols.extend(g.set.muscles.iter().map(|x| format!("{}_r", x.key)));
            for (what, name) in [("activations", "activation"), ("muscle_forces", "force")] {
                let rows: Vec<Vec<f64>> = so
                    .frames
                    .iter()
                    .zip(&m.times)
                    .map(|(f, t)| {
                        let v = if name == "activation" {
                            &f.activations
                        } else {
                            &f.fibre_force_n
                        };
                        std::iter::once(*t).chain(v.iter().copied()).collect()
                    })
                    .collect();
                let p = dir.join(format!("{what}_{}.sto", so.cost.key()));
                write_table(
                    &p,
                    &format!("static_optimization_{}_{name}", so.cost.key()),
                    false,
                    &cols,
                    &rows,
                )?;
                out.push(p);
            }
        }
    }
    // Model points: joint centres and model markers from the consistent configurations.
    let model = &m.calibrated.model;
    let t = &model.tables;
    let mut labels: Vec<String> = t.joints.iter().map(|j| format!("{}_centre", j.key)).collect();
    let mut data: Vec<Vec<crate::math::Vec3>> = t
        .joints
        .iter()
        .enumerate()
        .map(|(ji, j)| {
            m.solutions
                .iter()
                .map(|s| s.q.poses[j.distal].point(&model.joint_centres[ji].1))
                .collect()
        })
        .collect();
    for mk in &m.calibrated.markers {
        labels.push(mk.name.clone());
        data.push(
            m.solutions
                .iter()
                .map(|s| s.q.poses[mk.body].point(&mk.local))
                .collect(),
        );
    }
    let mut buf = Vec::new();
    crate::trial::trc::write(&mut buf, "model_points.trc", r.prepared.rate_hz, &labels, &data)
        .map_err(|e| crate::error::Error::io(&dir.join("model_points.trc"), e))?;
    let p = dir.join("model_points.trc");
    crate::io::atomic_write(&p, &buf)?;
    out.push(p);
    Ok(out)
}
