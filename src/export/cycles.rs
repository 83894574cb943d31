//! Every cycle of a trial on disk: `cycles.csv` (one row per cycle), `spatiotemporal.csv`,
//! `cycles/<table>_<side>.csv` (each cycle's 101 points, one block per cycle) and
//! `normalized/<table>_<side>.csv` (mean and SD across the trial's cycles). A batch merges
//! the same files of many trials (`crate::batch`), so what it reads is exactly this.

use crate::cycles::{CycleRun, POINTS, SideCurves, TableKind, side_curves};
use crate::error::{Error, Result};
use crate::pipeline::Results;
use crate::signal::spatiotemporal::Spatiotemporal;
use crate::trial::Side;
use std::path::{Path, PathBuf};

/// Column names of cycles.csv after `foot,cycle`.
pub(crate) const CYCLE_COLUMNS: [&str; 13] = [
    "start_s",
    "end_s",
    "toe_off_s",
    "toe_off_pct",
    "heel_strike_source",
    "next_heel_strike_source",
    "toe_off_source",
    "kinetics",
    "no_kinetics_reason",
    "marker_coverage",
    "marker_rms_mm",
    "residual_force_max_n",
    "error",
];

/// "right" / "left" as the file names spell it.
pub(crate) fn side_word(s: Side) -> &'static str {
    s.name()
}

fn f(v: Option<f64>, digits: usize) -> String {
    v.filter(|x| x.is_finite())
        .map_or(String::new(), |x| format!("{x:.digits$}"))
}

/// One cycles.csv row (after `foot,cycle`).
pub(crate) fn cycle_row(c: &CycleRun) -> Vec<String> {
    let g = &c.cycle;
    let src = |s: crate::trial::EventSource| crate::signal::cycles::source_name(s).to_string();
    vec![
        format!("{:.4}", g.start_s),
        format!("{:.4}", g.end_s),
        f(g.toe_off_s, 4),
        f(g.toe_off_pct(), 2),
        src(g.start_source),
        src(g.end_source),
        g.toe_off_source.map(src).unwrap_or_default(),
        (g.kinetics && c.error.is_none()).to_string(),
        g.no_kinetics_reason.clone().unwrap_or_default(),
        format!("{:.3}", g.marker_coverage),
        f(c.marker_rms_m.map(|x| x * 1e3), 2),
        f(c.residual_force_max_n, 2),
        c.error.clone().unwrap_or_default(),
    ]
}

/// One spatiotemporal.csv row (after `foot,cycle`).
pub(crate) fn spatiotemporal_row(s: &Spatiotemporal) -> Vec<String> {
    s.values().iter().map(|&v| f(Some(v), 4)).collect()
}

fn write_records(path: &Path, header: &[String], rows: impl Iterator<Item = Vec<String>>) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let err = |e: csv::Error| Error::Trial(format!("{}: {e}", path.display()));
    w.write_record(header).map_err(err)?;
    for r in rows {
        w.write_record(&r).map_err(err)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| Error::Trial(format!("{}: {e}", path.display())))?;
    crate::io::atomic_write(path, &bytes)
}

/// Write a CSV of string cells atomically (the batch tables too).
pub(crate) fn write_string_csv(path: &Path, header: &[&str], rows: impl Iterator<Item = Vec<String>>) -> Result<()> {
    let h: Vec<String> = header.iter().map(|s| s.to_string()).collect();
    write_records(path, &h, rows)
}

/// `cycles/<table>_<side>.csv`: `cycle` (R1, L2…), `cycle_pct`, the columns; 101 rows per
/// cycle.
pub(crate) fn write_side_curves(path: &Path, s: &SideCurves) -> Result<()> {
    let mut header = vec!["trial".to_string(), "cycle".to_string(), "cycle_pct".to_string()];
    header.extend(s.columns.iter().cloned());
    let rows = s.cycles.iter().flat_map(|(trial, label, v)| {
        (0..POINTS).map(move |k| {
            let mut row = vec![trial.clone(), label.clone(), k.to_string()];
            row.extend(v.iter().map(|c| f(Some(c[k]), 6)));
            row
        })
    });
    write_records(path, &header, rows)
}

/// Read a `cycles/<table>_<side>.csv` back.
pub(crate) fn read_side_curves(path: &Path) -> Result<SideCurves> {
    let mut r = csv::Reader::from_path(path).map_err(|e| Error::Trial(format!("{}: {e}", path.display())))?;
    let header: Vec<String> = r
        .headers()
        .map_err(|e| Error::Trial(format!("{}: {e}", path.display())))?
        .iter()
        .map(|s| s.to_string())
        .collect();
    if header.len() < 3 || header[0] != "trial" || header[1] != "cycle" || header[2] != "cycle_pct" {
        return Err(Error::Trial(format!(
            "{}: expected the columns trial,cycle,cycle_pct,… of a gaitlab cycles table",
            path.display()
        )));
    }
    let columns: Vec<String> = header[3..].to_vec();
    let mut out = SideCurves {
        columns: columns.clone(),
        cycles: Vec::new(),
    };
    for (line, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| Error::Trial(format!("{}: {e}", path.display())))?;
        let (trial, label) = (
            rec.get(0).unwrap_or("").to_string(),
            rec.get(1).unwrap_or("").to_string(),
        );
        let k: usize = rec
            .get(2)
            .and_then(|s| s.parse().ok())
            .filter(|&k| k < POINTS)
            .ok_or_else(|| Error::Trial(format!("{} line {}: cycle_pct must be 0…100", path.display(), line + 2)))?;
        if k == 0 {
            out.cycles
                .push((trial, label, vec![vec![f64::NAN; POINTS]; columns.len()]));
        }
        let Some(cur) = out.cycles.last_mut() else {
            return Err(Error::Trial(format!(
                "{} line {}: a cycle must start at cycle_pct 0",
                path.display(),
                line + 2
            )));
        };
        for (c, cell) in rec.iter().skip(3).enumerate().take(columns.len()) {
            cur.2[c][k] = if cell.is_empty() {
                f64::NAN
            } else {
                cell.parse().map_err(|_| {
                    Error::Trial(format!(
                        "{} line {}, column {}: '{cell}' is not a number",
                        path.display(),
                        line + 2,
                        columns[c]
                    ))
                })?
            };
        }
    }
    Ok(out)
}

/// `normalized/<table>_<side>.csv`: `cycle_pct`, `n` (cycles), then `<column>_mean`,
/// `<column>_sd` per column.
pub(crate) fn write_normalized(path: &Path, s: &SideCurves) -> Result<()> {
    let stats = s.mean_sd();
    let mut header = vec!["cycle_pct".to_string(), "n".to_string()];
    for c in &s.columns {
        header.push(format!("{c}_mean"));
        header.push(format!("{c}_sd"));
    }
    let rows = (0..POINTS).map(|k| {
        let n = stats.iter().map(|(_, _, n)| n[k]).max().unwrap_or(0);
        let mut row = vec![k.to_string(), n.to_string()];
        for (m, sd, _) in &stats {
            row.push(f(Some(m[k]), 6));
            row.push(f(Some(sd[k]), 6));
        }
        row
    });
    write_records(path, &header, rows)
}

/// Everything of one trial's cycles into `dir`.
pub(crate) fn write_cycles(dir: &Path, trial: &str, r: &Results) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    let p = dir.join("cycles.csv");
    let mut header = vec!["foot", "cycle"];
    header.extend(CYCLE_COLUMNS);
    write_string_csv(
        &p,
        &header,
        r.cycles.iter().map(|c| {
            let mut row = vec![c.cycle.foot.name().to_string(), c.cycle.label()];
            row.extend(cycle_row(c));
            row
        }),
    )?;
    files.push(p);
    let p = dir.join("spatiotemporal.csv");
    let mut header = vec!["foot", "cycle"];
    header.extend(Spatiotemporal::COLUMNS);
    write_string_csv(
        &p,
        &header,
        r.prepared.spatiotemporal.iter().map(|s| {
            let label = format!("{}{}", if s.foot == Side::Right { "R" } else { "L" }, s.index);
            let mut row = vec![s.foot.name().to_string(), label];
            row.extend(spatiotemporal_row(s));
            row
        }),
    )?;
    files.push(p);
    if r.cycles.is_empty() {
        return Ok(files);
    }
    let (cdir, ndir) = (dir.join("cycles"), dir.join("normalized"));
    for d in [&cdir, &ndir] {
        std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
    }
    for kind in TableKind::ALL {
        for side in [Side::Right, Side::Left] {
            let s = side_curves(trial, &r.cycles, kind, side);
            if s.cycles.is_empty() {
                continue;
            }
            let name = format!("{}_{}.csv", kind.key(), side_word(side));
            write_side_curves(&cdir.join(&name), &s)?;
            write_normalized(&ndir.join(&name), &s)?;
            files.push(cdir.join(&name));
            files.push(ndir.join(name));
        }
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn side_curves_round_trip_through_csv() {
        let curve = |a: f64| (0..POINTS).map(|k| a + k as f64 * 0.5).collect::<Vec<f64>>();
        let mut nan = curve(3.0);
        nan[7] = f64::NAN;
        let s = SideCurves {
            columns: vec!["r_knee_flexion".into(), "pelvis_tilt".into()],
            cycles: vec![
                ("t1".into(), "R1".into(), vec![curve(1.0), curve(2.0)]),
                ("t1".into(), "R2".into(), vec![nan, curve(4.0)]),
            ],
        };
        let dir = std::env::temp_dir().join(format!("gaitlab-cycles-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("joint_angles_right.csv");
        write_side_curves(&p, &s).unwrap();
        let back = read_side_curves(&p).unwrap();
        assert_eq!(back.columns, s.columns);
        assert_eq!(back.cycles.len(), 2);
        assert!(back.cycles[1].2[0][7].is_nan());
        assert_eq!(back.cycles[1].2[0][8], s.cycles[1].2[0][8]);
        let st = back.mean_sd();
        // Point 7: only one finite value.
        assert_eq!(st[0].2[7], 1);
        assert_eq!(st[0].0[10], 3.0 + 5.0 - 1.0);
        std::fs::remove_dir_all(&dir).ok();
    }
}
