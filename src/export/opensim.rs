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
pub(crate) fn write_all(dir: &Path, r: &Results) -> Result<Vec<PathBuf>> {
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

/// What `write_interchange` wrote and what it could not.
#[derive(Debug, Clone, Default)]
pub struct Interchange {
    pub files: Vec<PathBuf>,
    /// For the user: what was left out and why.
    pub notes: Vec<String>,
}

/// The grf.mot columns of one foot: OpenSim's ExternalLoads naming, `1_` before the left's.
pub(crate) fn grf_columns(prefix: &str) -> Vec<String> {
    let mut c = Vec::new();
    for (what, axes) in [
        ("ground_force_v", "xyz"),
        ("ground_force_p", "xyz"),
        ("ground_torque_", "xyz"),
    ] {
        for a in axes.chars() {
            c.push(format!("{prefix}{what}{a}"));
        }
    }
    c
}

/// The ExternalLoads file that applies grf.mot to `calcn_r` and `calcn_l`, forces and
/// points expressed in ground.
pub(crate) fn external_loads_xml(mot_name: &str) -> String {
    let force = |name: &str, body: &str, prefix: &str| {
        format!(
            "\t\t\t<ExternalForce name=\"{name}\">\n\
             \t\t\t\t<isDisabled>false</isDisabled>\n\
             \t\t\t\t<applied_to_body>{body}</applied_to_body>\n\
             \t\t\t\t<force_expressed_in_body>ground</force_expressed_in_body>\n\
             \t\t\t\t<point_expressed_in_body>ground</point_expressed_in_body>\n\
             \t\t\t\t<force_identifier>{prefix}ground_force_v</force_identifier>\n\
             \t\t\t\t<point_identifier>{prefix}ground_force_p</point_identifier>\n\
             \t\t\t\t<torque_identifier>{prefix}ground_torque_</torque_identifier>\n\
             \t\t\t\t<data_source_name>Unassigned</data_source_name>\n\
             \t\t\t</ExternalForce>\n"
        )
    };
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n\
         <!-- Written by gaitlab {}: the ground reaction on each foot, from {mot_name}. -->\n\
         <OpenSimDocument Version=\"40000\">\n\
         \t<ExternalLoads name=\"externalloads\">\n\
         \t\t<objects>\n{}{}\t\t</objects>\n\
         \t\t<groups />\n\
         \t\t<datafile>{mot_name}</datafile>\n\
         \t</ExternalLoads>\n\
         </OpenSimDocument>\n",
        env!("CARGO_PKG_VERSION"),
        force("right", "calcn_r", ""),
        force("left", "calcn_l", "1_"),
    )
}

/// Fail before writing anything when `dir` cannot be written or the files would replace an
/// input of the trial.
fn check_destinations(dir: &Path, trial: &crate::trial::Trial) -> Result<()> {
    check_writable(dir)?;
    let names = ["markers.trc", "grf.mot", "external_loads.xml", "README.txt"].map(std::path::PathBuf::from);
    super::refuse_inputs(dir, &names, trial)
}

/// Fail before writing anything when `dir` cannot be created or written.
pub fn check_writable(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| crate::error::Error::io(dir, e))?;
    let probe = dir.join(format!(".gaitlab-write-test-{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(|e| crate::error::Error::io(dir, e))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// OpenSim's inputs from the signal stage's output: `markers.trc` (every marker, mm, the
/// ISB lab frame = OpenSim's: X forward, Y up, Z right; gaps as empty cells), `grf.mot`
/// (per foot at the plates' rate: force, COP on the floor, the free moment as the vertical
/// torque, zero while unloaded), `external_loads.xml` and `README.txt`. `raw`: the markers
/// as recorded (no gap filling) — `prepared` then should come from unfiltered settings.
pub fn write_interchange(
    dir: &Path,
    trial: &crate::trial::Trial,
    prepared: &crate::signal::Prepared,
    raw: bool,
) -> Result<Interchange> {
    check_destinations(dir, trial)?;
    let mut out = Interchange::default();
    let s = &prepared.settings;
    // Markers.
    let labels: Vec<String> = prepared.markers.iter().map(|m| m.name.clone()).collect();
    let data: Vec<Vec<crate::math::Vec3>> = prepared
        .markers
        .iter()
        .map(|m| if raw { m.raw.clone() } else { m.filtered.clone() })
        .collect();
    let mut buf = Vec::new();
    crate::trial::trc::write(&mut buf, "markers.trc", prepared.rate_hz, &labels, &data)
        .map_err(|e| crate::error::Error::io(&dir.join("markers.trc"), e))?;
    let p = dir.join("markers.trc");
    crate::io::atomic_write(&p, &buf)?;
    out.files.push(p);
    // Ground reactions per foot at the plates' rate, over the marker recording.
    let assigned = prepared.contacts.iter().filter(|c| c.foot.is_some()).count();
    if prepared.plates.is_empty() {
        out.notes.push("no grf.mot written: the trial has no force data".into());
    } else if assigned == 0 {
        out.notes.push(
            "no grf.mot written: no plate contact could be assigned to a foot (no foot markers recognised, or no contact above the threshold)".into(),
        );
    } else {
        let rate = prepared.plates.iter().map(|p| p.rate_hz).fold(0.0, f64::max);
        let duration = (prepared.frames.saturating_sub(1)) as f64 / prepared.rate_hz;
        let n = (duration * rate + 1e-6).floor() as usize + 1;
        let times: Vec<f64> = (0..n).map(|k| k as f64 / rate).collect();
        let feet = crate::signal::foot_loads(&prepared.plates, &prepared.contacts, &times, s.contact_threshold_n);
        let mut cols = vec!["time".to_string()];
        cols.extend(grf_columns(""));
        cols.extend(grf_columns("1_"));
        let rows: Vec<Vec<f64>> = (0..n)
            .map(|k| {
                let mut row = vec![times[k]];
                for f in &feet {
                    if f.loaded[k] {
                        row.extend(f.force[k].iter());
                        row.extend(f.cop[k].iter());
                        row.extend([0.0, f.free_moment[k], 0.0]);
                    } else {
                        row.extend([0.0; 9]);
                    }
                }
                row
            })
            .collect();
        let p = dir.join("grf.mot");
        write_table(&p, "grf.mot", false, &cols, &rows)?;
        out.files.push(p);
        let p = dir.join("external_loads.xml");
        crate::io::atomic_write(&p, external_loads_xml("grf.mot").as_bytes())?;
        out.files.push(p);
        let unassigned = prepared.contacts.len() - assigned;
        if unassigned > 0 {
            out.notes.push(format!(
                "{unassigned} plate contact(s) not assigned to a foot are left out of grf.mot"
            ));
        }
    }
    // What was done, in words.
    let cut = |c: Option<f64>| {
        c.map_or("not filtered".to_string(), |hz| {
            format!("low-pass {hz} Hz (zero-lag Butterworth)")
        })
    };
    let mut t = String::new();
    t.push_str(&format!(
        "OpenSim files written by gaitlab {} for trial {}\n",
        env!("CARGO_PKG_VERSION"),
        trial.name
    ));
    t.push_str(&format!("source: {}\n\n", trial.source.display()));
    t.push_str("Frame: OpenSim's ground = the ISB lab frame gaitlab maps every capture to: X forward\n");
    t.push_str(&format!(
        "(direction of walking), Y up, Z to the right. This capture's lab axes: up {}, forward {} ({}).\n\n",
        trial.lab.up.name(),
        trial.lab.forward.name(),
        trial.lab.how
    ));
    t.push_str(&format!(
        "markers.trc: {} markers at {} Hz in mm; {}; gaps left empty{}.\n",
        labels.len(),
        prepared.rate_hz,
        if raw {
            "as recorded".to_string()
        } else {
            format!(
                "{}, gaps up to {} s filled by spline",
                cut(s.marker_cutoff_hz),
                s.max_gap_s
            )
        },
        if raw { "" } else { " where longer" }
    ));
    if out.files.iter().any(|f| f.ends_with("grf.mot")) {
        t.push_str(&format!(
            "grf.mot: the ground reaction on each foot (right: ground_force_v*, ground_force_p*,\n\
             ground_torque_*; left: the same with the prefix 1_) in N, m and N·m, at the plates' rate;\n\
             forces {}; the COP on the floor (the plates' mean surface height); the free moment\n\
             about the vertical as ground_torque_y (x and z zero: the force acts at the COP); every\n\
             column zero while the foot carries {} N or less. Plate contacts assigned to feet:\n",
            cut(s.force_cutoff_hz),
            s.contact_threshold_n
        ));
        for c in &prepared.contacts {
            let plate = prepared.plates.get(c.plate).map_or("?", |p| p.name.as_str());
            t.push_str(&format!(
                "  {plate}: {:.3}–{:.3} s → {} ({:?}){}\n",
                c.start_s,
                c.end_s,
                c.foot.map_or("no foot", |f| f.name()),
                c.assigned_by,
                if c.flags.is_empty() {
                    String::new()
                } else {
                    format!(
                        ", flagged: {}",
                        c.flags.iter().map(|f| f.text()).collect::<Vec<_>>().join("; ")
                    )
                }
            ));
        }
        for q in prepared
            .qa
            .iter()
            .filter(|q| q.kind == crate::signal::qa::FindingKind::ForceOffset)
        {
            t.push_str(&format!(
                "  {}: {}; {} (OpenSim's own C3D reader keeps such a baseline)\n",
                q.channel, q.detail, q.action
            ));
        }
        t.push_str("external_loads.xml: two ExternalForce entries, on calcn_r and calcn_l, forces and points\nexpressed in ground, reading grf.mot.\n");
    }
    for n in &out.notes {
        t.push_str(&format!("\nnote: {n}\n"));
    }
    let p = dir.join("README.txt");
    crate::io::atomic_write(&p, t.as_bytes())?;
    out.files.push(p);
    Ok(out)
}
