//! A capture session folder: `gaitlab init DIR` writes one manifest per dynamic trial (the
//! static trial paired, the subject's values from the file, the marker protocol chosen by the
//! markers), so that a session can be reviewed and edited by hand before it is analysed.

use crate::error::{Error, Result};
use crate::model::ModelTables;
use crate::protocol::measurement::rank_protocols;
use crate::trial::manifest::static_beside;
use crate::trial::{Trial, TrialSource, load_trial};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What `init` did with one capture.
#[derive(Debug, Clone)]
pub struct InitEntry {
    pub capture: PathBuf,
    /// The manifest written (None: skipped).
    pub manifest: Option<PathBuf>,
    /// One line: the protocol and static chosen, or why the capture was skipped.
    pub note: String,
}

fn is_static_name(p: &Path) -> bool {
    let stem = p
        .file_stem()
        .map(|s| s.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    stem.contains("static") || stem.contains("cal")
}

fn toml_str(s: &str) -> String {
    format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""))
}

/// The manifest text for one capture.
fn manifest_text(t: &Trial, capture: &Path, stat: Option<&Path>, tables: &ModelTables) -> Result<(String, String)> {
    let file = |p: &Path| {
        toml_str(
            &p.file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default(),
        )
    };
    let mut s = String::new();
    let _ = writeln!(s, "# Written by `gaitlab init` from {}; edit freely.", file(capture));
    let _ = writeln!(s, "name = {}", toml_str(&t.name));
    let _ = writeln!(s, "\n[subject]");
    let num = |s: &mut String, key: &str, v: Option<f64>, what: &str| {
        let _ = match v {
            Some(v) => writeln!(s, "{key} = {v}"),
            None => writeln!(s, "# {key} =            # {what}: not in the file"),
        };
    };
    num(&mut s, "mass_kg", t.subject.mass_kg, "body mass (kg)");
    num(&mut s, "height_m", t.subject.height_m, "height (m)");
    let a = &t.subject.anthropometry;
    let pair = |s: &mut String, key: &str, v: [Option<f64>; 2], what: &str| {
        let _ = match v {
            [Some(r), Some(l)] => writeln!(s, "{key} = [{r}, {l}]"),
            _ => writeln!(s, "# {key} = [right, left]   # {what} (m)"),
        };
    };
    pair(&mut s, "leg_length_m", a.leg_length_m, "ASIS to medial malleolus");
    pair(&mut s, "knee_width_m", a.knee_width_m, "knee width");
    pair(&mut s, "ankle_width_m", a.ankle_width_m, "ankle width");
    if a.elbow_width_m.iter().any(Option::is_some) {
        pair(&mut s, "elbow_width_m", a.elbow_width_m, "elbow width");
    }
    num(&mut s, "marker_diameter_m", a.marker_diameter_m, "marker diameter (m)");
    let _ = writeln!(
        s,
        "# flat_foot = true            # static taken with the feet flat (Plug-in Gait foot offsets)"
    );
    let _ = writeln!(s, "\n[markers]\nfile = {}", file(capture));
    let ranked = rank_protocols(t, tables)?;
    let note = match ranked.first() {
        Some(m) if m.missing.is_empty() => {
            let _ = writeln!(s, "protocol = {}", toml_str(&m.protocol));
            format!("protocol {}", m.protocol)
        }
        Some(m) => {
            let _ = writeln!(
                s,
                "# protocol = {}   # closest: {} of {} markers; missing {}",
                toml_str(&m.protocol),
                m.present,
                m.total,
                m.missing.join(" ")
            );
            format!(
                "no protocol fits (closest {}, missing {})",
                m.protocol,
                m.missing.join(" ")
            )
        }
        None => "no protocol".into(),
    };
    match stat {
        Some(p) => {
            let _ = writeln!(s, "static = {}", file(p));
        }
        None => {
            let _ = writeln!(s, "# static = \"…\"      # the calibration trial, if any");
        }
    }
    if !t.plates.is_empty() {
        let _ = writeln!(s, "\n[forces]\nfile = {}", file(capture));
    }
    let with_static = stat.map(|p| format!(", static {}", file(p))).unwrap_or_default();
    Ok((s, format!("{note}{with_static}")))
}

/// Write `<capture>.toml` beside every dynamic .c3d of `dir` (not overwriting one that
/// exists unless `force`); static trials (named …static…/…cal…) are paired, not listed.
pub fn init(dir: &Path, force: bool) -> Result<Vec<InitEntry>> {
    let mut captures: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("c3d")) && !is_static_name(p))
        .collect();
    captures.sort();
    let tables = ModelTables::process()?;
    let mut out = Vec::new();
    for capture in captures {
        let manifest = capture.with_extension("toml");
        if manifest.exists() && !force {
            out.push(InitEntry {
                capture,
                manifest: None,
                note: format!("{} exists (--force replaces it)", manifest.display()),
            });
            continue;
        }
        // One capture that cannot be read is reported and the others go on.
        let trial = match load_trial(&TrialSource::C3d(capture.clone()), &Default::default()) {
            Ok(t) => t,
            Err(e) => {
                out.push(InitEntry {
                    capture,
                    manifest: None,
                    note: format!("skipped: {e}"),
                });
                continue;
            }
        };
        let stat = static_beside(&capture);
        let (text, note) = manifest_text(&trial, &capture, stat.as_deref(), &tables)?;
        crate::io::atomic_write(&manifest, text.as_bytes())?;
        out.push(InitEntry {
            capture,
            manifest: Some(manifest),
            note,
        });
    }
    Ok(out)
}

/// Trials under `paths`: manifests (.toml with a `[markers] file`) and .c3d captures, in
/// folders searched three levels deep (hidden folders and `target` skipped). A .c3d named
/// as a static (…static…, …cal…) is left out, and so is one a manifest found beside it
/// reads (its `<capture>.toml` from `gaitlab init`, or a manifest naming its file): the
/// manifest stands for it. Files given directly are always kept.
pub fn discover_trials(paths: &[PathBuf]) -> Vec<PathBuf> {
    fn walk(dir: &Path, depth: usize, out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else { return };
        let mut entries: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
        entries.sort();
        let mut here = Vec::new();
        for p in entries {
            let name = p
                .file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default();
            if p.is_dir() {
                if depth > 0 && !name.starts_with('.') && name != "target" && name != "node_modules" {
                    walk(&p, depth - 1, out);
                }
            } else if is_trial_file(&p) {
                here.push(p);
            }
        }
        // Files the folder's manifests read.
        let read_by_manifests: Vec<String> = here
            .iter()
            .filter(|p| has_ext(p, "toml"))
            .filter_map(|p| crate::io::read_text_limited(p, crate::io::MAX_TEXT_BYTES).ok())
            .collect();
        for p in &here {
            if has_ext(p, "c3d") {
                let name = p
                    .file_name()
                    .map(|n| n.to_string_lossy().to_string())
                    .unwrap_or_default();
                if is_static_name(p)
                    || p.with_extension("toml").is_file()
                    || read_by_manifests.iter().any(|m| m.contains(&name))
                {
                    continue;
                }
            }
            out.push(p.clone());
        }
    }
    let mut found = Vec::new();
    for p in paths {
        if p.is_dir() {
            walk(p, 3, &mut found);
        } else {
            found.push(p.clone());
        }
    }
    let mut seen = std::collections::BTreeSet::new();
    found.retain(|p| seen.insert(p.clone()));
    found
}

fn has_ext(p: &Path, e: &str) -> bool {
    p.extension().is_some_and(|x| x.eq_ignore_ascii_case(e))
}

/// A manifest names its marker file: `[markers] file = "…"` (protocols have no file).
pub(crate) fn is_trial_file(p: &Path) -> bool {
    if has_ext(p, "c3d") {
        return true;
    }
    has_ext(p, "toml")
        && crate::io::read_text_limited(p, crate::io::MAX_TEXT_BYTES)
            .ok()
            .and_then(|t| toml::from_str::<toml::Table>(&t).ok())
            .and_then(|t| t.get("markers").and_then(|m| m.get("file")).map(|_| ()))
            .is_some()
}

/// Open a trial for analysis: `protocol` overrides the manifest's; a bare .c3d without one
/// gets the shipped protocol whose markers it has (noted in the trial's warnings). When no
/// protocol matches: an error if `need_protocol`, else a warning.
pub fn open(
    src: &TrialSource,
    opts: &crate::trial::manifest::LoadOptions,
    protocol: Option<&str>,
    need_protocol: bool,
) -> Result<Trial> {
    let mut t = load_trial(src, opts)?;
    if let Some(p) = protocol {
        t.protocol = Some(p.to_string());
    } else if t.protocol.is_none() && matches!(src, TrialSource::C3d(_)) {
        let tables = ModelTables::process()?;
        match crate::protocol::measurement::detect_protocol(&t, &tables) {
            Ok(m) => {
                t.warnings.push(format!(
                    "marker protocol {} chosen by the markers ({} of {} present); --protocol overrides",
                    m.protocol, m.present, m.total
                ));
                t.protocol = Some(m.protocol);
            }
            Err(e) if need_protocol => return Err(e),
            Err(e) => t.warnings.push(e.to_string()),
        }
    }
    Ok(t)
}
