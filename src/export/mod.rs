//! Exports: CSV tables, OpenSim STO/MOT and TRC, SVG figures, SAGA animation files —
//! every file written atomically (a temporary file in the same folder, then a rename).

pub mod c3d;
pub mod cycles;
pub mod muscles;
pub mod opensim;
pub mod saga;
pub mod svg;
pub mod tables;

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

pub use crate::settings::ExportOptions;

/// Write every output of a run into `dir` (the optional ones `effective.settings.export`
/// asks for; report.json with where each setting came from): the one export path of the CLI,
/// the TUI and batch.
pub fn write_run(
    dir: &Path,
    trial: &crate::trial::Trial,
    r: &crate::pipeline::Results,
    effective: &crate::settings::Effective,
) -> Result<Vec<PathBuf>> {
    let o = effective.settings.export;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut files = tables::write_kinematics(dir, r)?;
    files.extend(tables::write_dynamics(dir, r)?);
    files.extend(muscles::write_muscles(dir, r)?);
    files.extend(cycles::write_cycles(dir, &trial.name, r)?);
    if o.svg {
        files.extend(svg::write_figures(&dir.join("figures"), &crate::plot::all_figures(r))?);
    }
    if let Some(f) = o.saga.then(|| saga::from_results(&trial.name, r)).flatten() {
        let p = dir.join(format!("{}.saga", safe_stem(&trial.name)));
        saga::write(&p, &f)?;
        files.push(p);
    }
    if o.sto {
        files.extend(opensim::write_all(dir, r)?);
        files.extend(opensim::write_interchange(dir, trial, &r.prepared, false)?.files);
    }
    if o.c3d {
        let p = dir.join(format!("{}.c3d", safe_stem(&trial.name)));
        files.push(c3d::write(&p, trial, r)?.path);
    }
    files.push(tables::write_report(dir, trial, r, effective)?);
    Ok(files)
}

/// A file-name-safe version of a trial name.
pub fn safe_stem(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() { "trial".into() } else { s }
}
