//! Exports: CSV tables, OpenSim STO/MOT and TRC, SVG figures, SAGA animation files —
//! every file written atomically (a temporary file in the same folder, then a rename).

pub mod c3d;
pub mod cycles;
pub mod muscles;
pub mod opensim;
pub mod saga;
pub mod segments;
pub mod svg;
pub mod tables;

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

pub use crate::settings::ExportOptions;

/// Write every output of a run into `dir` (the optional ones `effective.settings.export`
/// asks for; report.json with where each setting came from): the one export path of the CLI,
/// the TUI and batch.
///
/// The outputs are written into a staging folder inside `dir` first and moved into place
/// only when all were written: a run that fails writing (a full disk, a name too long)
/// leaves the earlier results as they were. None may land on an input of the run (`--out .`
/// beside `markers.trc`): refused before anything moves, naming the input. report.json goes
/// away first and comes back last, so a run interrupted while moving leaves no report.json
/// for a resumed batch to take as up to date.
pub fn write_run(
    dir: &Path,
    trial: &crate::trial::Trial,
    r: &crate::pipeline::Results,
    effective: &crate::settings::Effective,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let staging = crate::io::staging_dir(dir)?;
    let staged = write_all_into(&staging, trial, r, effective).and_then(|files| {
        let rel = relative_to(&staging, &files)?;
        refuse_inputs(dir, &rel, trial)?;
        Ok(rel)
    });
    let rel = match staged {
        Ok(rel) => rel,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&staging);
            return Err(e);
        }
    };
    let moved = move_into(&staging, dir, &rel);
    let _ = std::fs::remove_dir_all(&staging);
    moved
}

/// The outputs of a run written into `dir`, the files as written.
fn write_all_into(
    dir: &Path,
    trial: &crate::trial::Trial,
    r: &crate::pipeline::Results,
    effective: &crate::settings::Effective,
) -> Result<Vec<PathBuf>> {
    let o = effective.settings.export;
    let mut files = tables::write_kinematics(dir, r)?;
    files.extend(tables::write_dynamics(dir, r)?);
    files.extend(segments::write(dir, &trial.name, r)?);
    files.extend(tables::write_vendor(dir, r)?);
    files.extend(muscles::write_muscles(dir, r)?);
    files.extend(cycles::write_cycles(dir, &trial.name, r)?);
    if o.svg {
        files.extend(svg::write_figures(
            &dir.join("figures"),
            &crate::plot::all_figures(r),
            o.figure_width_mm,
        )?);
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

fn relative_to(root: &Path, files: &[PathBuf]) -> Result<Vec<PathBuf>> {
    files
        .iter()
        .map(|f| {
            f.strip_prefix(root)
                .map(Path::to_path_buf)
                .map_err(|_| Error::Trial(format!("{}: written outside the output folder", f.display())))
        })
        .collect()
}

/// Refuse outputs (relative to `dir`) that would replace an input of `trial`.
pub fn refuse_inputs(dir: &Path, outputs: &[PathBuf], trial: &crate::trial::Trial) -> Result<()> {
    let inputs: Vec<PathBuf> = trial
        .input_files()
        .iter()
        .filter_map(|p| p.canonicalize().ok())
        .collect();
    let Ok(dir) = dir.canonicalize() else { return Ok(()) };
    for rel in outputs {
        let dest = dir.join(rel);
        let dest = dest.canonicalize().unwrap_or(dest);
        if let Some(input) = inputs.iter().find(|i| **i == dest) {
            return Err(Error::setting(
                "out",
                format!(
                    "{} is an input of this run ({}): writing the results there would replace it; choose another output folder (e.g. --out results)",
                    input.display(),
                    trial.name
                ),
            ));
        }
    }
    Ok(())
}

/// Move the staged files into `dir`: report.json removed first, moved last.
fn move_into(staging: &Path, dir: &Path, rel: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let report = Path::new("report.json");
    let _ = std::fs::remove_file(dir.join(report));
    let mut out = Vec::with_capacity(rel.len());
    let (last, first): (Vec<&PathBuf>, Vec<&PathBuf>) = rel.iter().partition(|p| p.as_path() == report);
    for r in first.into_iter().chain(last) {
        let dest = dir.join(r);
        if let Some(parent) = dest.parent() {
            std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
        }
        std::fs::rename(staging.join(r), &dest).map_err(|e| Error::io(&dest, e))?;
        out.push(dest);
    }
    Ok(out)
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
