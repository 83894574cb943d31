//! A capture session: opening a trial as every command and the TUI do (the protocol chosen
//! by the markers, the static trial paired by what it holds), the trials of a folder, and
//! `gaitlab init DIR`, which writes one manifest per dynamic trial so that a session can be
//! reviewed and edited by hand before it is analysed.

use crate::error::{Error, Result};
use crate::model::ModelTables;
use crate::protocol::Protocol;
use crate::protocol::measurement::rank_protocols;
use crate::trial::probe::{self, Stillness};
use crate::trial::subject::Key;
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

/// A name that says "static" (or "cal"): only an order of preference among candidates
/// that are statics by what they hold.
fn has_static_name(p: &Path) -> bool {
    let stem = p
        .file_stem()
        .map(|s| s.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    stem.contains("static") || stem.contains("cal")
}

/// A capture in which the subject stands still: a static (calibration) trial, whatever its
/// name (unreadable files are not).
pub fn is_static_capture(path: &Path) -> bool {
    probe::markers(path, None)
        .map(|m| m.frames >= 2 && !m.markers.is_empty() && Stillness::of(&m).is_static())
        .unwrap_or(false)
}

/// A capture considered as a walk's static trial, and why it was refused (None: accepted).
#[derive(Debug, Clone)]
pub struct StaticCandidate {
    pub path: PathBuf,
    pub refused: Option<String>,
}

/// Whether the capture at `path` is the static trial of `walk`: a recording without travel,
/// holding the markers `protocol` needs in a walk (or, without one, nine tenths of the
/// walk's), of the same subject where both files name one.
pub fn static_verdict(walk: &Trial, protocol: Option<&Protocol>, path: &Path) -> std::result::Result<(), String> {
    let who = walk.subject_names.first().map(String::as_str);
    let summary = probe::summary(path, who)
        .or_else(|_| probe::summary(path, None))
        .map_err(|e| format!("not read: {e}"))?;
    if let Some(w) = who
        && !summary.subjects.is_empty()
        && !summary.subjects.iter().any(|s| s.eq_ignore_ascii_case(w))
    {
        return Err(format!(
            "another subject ({}; the walk's is {w})",
            summary.subjects.join(", ")
        ));
    }
    let has = |c: &str| summary.labels.iter().any(|l| l == c);
    match protocol {
        Some(p) => {
            let (_, missing) = p.missing_from(has);
            if !missing.is_empty() {
                return Err(format!(
                    "another marker set: it lacks {} of protocol {}",
                    missing.join(" "),
                    p.file.name
                ));
            }
        }
        None => {
            let lacking = walk.markers.markers.iter().filter(|m| !has(&m.name)).count();
            if lacking * 10 > walk.markers.markers.len() {
                return Err(format!(
                    "another marker set: it lacks {lacking} of the walk's {} markers",
                    walk.markers.markers.len()
                ));
            }
        }
    }
    let markers =
        probe::markers(path, who.filter(|_| !summary.subjects.is_empty())).map_err(|e| format!("not read: {e}"))?;
    let st = Stillness::of(&markers);
    if !st.is_static() {
        return Err(format!(
            "the subject moves in it (travel {:.2} m, markers stray {:.0} mm): not a static",
            st.travel_m,
            st.stray_m * 1e3
        ));
    }
    Ok(())
}

/// The static trial of a bare capture among the other captures of its folder (see
/// [`static_verdict`]): those named as statics are looked at first, then the others in name
/// order, up to the first accepted; the candidates refused on the way are returned too.
pub fn find_static(walk: &Trial, protocol: Option<&Protocol>) -> Vec<StaticCandidate> {
    let own = std::fs::canonicalize(&walk.markers.path).unwrap_or_else(|_| walk.markers.path.clone());
    let dir = walk
        .markers
        .path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut found: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            has_ext(
                p,
                if has_ext(&walk.markers.path, "trc") {
                    "trc"
                } else {
                    "c3d"
                },
            )
        })
        .filter(|p| std::fs::canonicalize(p).map_or(true, |c| c != own))
        .collect();
    found.sort_by_key(|p| (!has_static_name(p), p.clone()));
    let mut out = Vec::new();
    for path in found {
        let refused = static_verdict(walk, protocol, &path).err();
        let accepted = refused.is_none();
        out.push(StaticCandidate { path, refused });
        if accepted {
            break;
        }
    }
    out
}

/// Pair a bare capture with its static trial (see [`find_static`]), saying which and why,
/// and why a capture named as a static was refused.
fn pair_static(t: &mut Trial, protocol: Option<&Protocol>, opts: &crate::trial::manifest::LoadOptions) -> Result<()> {
    for c in find_static(t, protocol) {
        match &c.refused {
            None => {
                t.warnings.push(format!(
                    "static trial found beside the capture: {} (still, holding the {} markers{})",
                    c.path.display(),
                    protocol.map_or("walk's".to_string(), |p| format!("protocol {}", p.file.name)),
                    t.subject_names
                        .first()
                        .map(|s| format!(", subject {s}"))
                        .unwrap_or_default()
                ));
                crate::trial::manifest::attach_static(t, &c.path, opts)?;
            }
            // Said for a capture that is a static (or is named one) but not this walk's.
            Some(why)
                if has_static_name(&c.path)
                    || (!why.starts_with("the subject moves") && is_static_capture(&c.path)) =>
            {
                t.warnings.push(format!(
                    "{} is not this capture's static trial: {why}",
                    c.path.display()
                ));
            }
            Some(_) => {}
        }
    }
    Ok(())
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
    // An estimate (a mass from a static on a plate) is written commented, to be confirmed:
    // the manifest holds what was measured.
    let estimated = |key: &str| {
        t.subject
            .sources
            .iter()
            .find(|(k, _)| k.split('.').next() == Some(key))
            .filter(|(_, src)| src.is_assumed())
            .map(|(_, src)| src.to_string())
    };
    let num = |s: &mut String, key: &str, v: Option<f64>, what: &str| {
        let _ = match (v, estimated(key)) {
            (Some(v), Some(how)) => writeln!(
                s,
                "# {key} = {}   # {what}: {how} — confirm, then uncomment",
                typed_number(v)
            ),
            (Some(v), None) => writeln!(s, "{key} = {}", typed_number(v)),
            (None, _) => writeln!(s, "# {key} =            # {what}: not in the file"),
        };
    };
    num(&mut s, "mass_kg", t.subject.mass_kg, "body mass (kg)");
    num(&mut s, "height_m", t.subject.height_m, "height (m)");
    let a = &t.subject.anthropometry;
    let pair = |s: &mut String, key: &str, v: [Option<f64>; 2], what: &str| {
        let _ = match (v, estimated(key)) {
            ([Some(r), Some(l)], Some(how)) => {
                writeln!(
                    s,
                    "# {key} = [{}, {}]   # {what} (m): {how} — confirm, then uncomment",
                    typed_number(r),
                    typed_number(l)
                )
            }
            ([Some(r), Some(l)], None) => writeln!(s, "{key} = [{}, {}]", typed_number(r), typed_number(l)),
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
        let _ = writeln!(
            s,
            "\n[forces]\nfile = {}",
            file(t.forces_path.as_deref().unwrap_or(capture))
        );
    }
    let with_static = stat.map(|p| format!(", static {}", file(p))).unwrap_or_default();
    Ok((s, format!("{note}{with_static}")))
}

/// The .c3d files under `dir`, three folder levels deep (hidden folders and `target`
/// skipped), in name order.
fn captures_under(dir: &Path, depth: usize, out: &mut Vec<PathBuf>) -> Result<()> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    entries.sort();
    for p in entries {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        if p.is_dir() {
            if depth > 0 && !name.starts_with('.') && name != "target" {
                // A folder that cannot be read is passed over, as in discovery.
                let _ = captures_under(&p, depth - 1, out);
            }
        } else if has_ext(&p, "c3d") {
            out.push(p);
        }
    }
    Ok(())
}

/// A number as a person types it: rounded to a millionth (a micrometre, a milligram), so
/// that a value stored in millimetres as a float reads 1.505, not 1.5050000000000001, and
/// written as a float TOML reads back (`1.0`, not `1`).
pub(crate) fn typed_number(v: f64) -> String {
    let r = (v * 1e6).round() / 1e6;
    let s = format!("{r}");
    if s.contains(['.', 'e', 'i', 'N']) {
        s
    } else {
        format!("{s}.0")
    }
}

/// Write `<capture>.toml` beside every dynamic .c3d under `dir` (its subfolders too; not
/// overwriting one that exists unless `force`). Static trials — told by what they hold, not
/// by their names — get no manifest: each walk's names the static paired with it.
pub fn init(dir: &Path, force: bool) -> Result<Vec<InitEntry>> {
    let mut captures = Vec::new();
    captures_under(dir, 3, &mut captures)?;
    let tables = ModelTables::process()?;
    let mut out = Vec::new();
    for capture in captures {
        let manifest = capture.with_extension("toml");
        if is_static_capture(&capture) {
            out.push(InitEntry {
                capture,
                manifest: None,
                note: "static (calibration) trial: the subject stands still — no manifest; paired with its walks"
                    .into(),
            });
            continue;
        }
        if manifest.exists() && !force {
            out.push(InitEntry {
                capture,
                manifest: None,
                note: format!("{} exists (--force replaces it)", manifest.display()),
            });
            continue;
        }
        // One capture that cannot be read is reported and the others go on.
        let trial = match open(&TrialSource::C3d(capture.clone()), &Default::default(), None, false) {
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
        let stat = trial.static_markers.as_ref().map(|m| m.path.clone());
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

/// Write subject values into the manifest of `trial_path`, keeping everything else in it:
/// a manifest is edited in place (its `[subject]` lines replaced or added, commented ones
/// uncommented); a bare capture gets its `<capture>.toml` first, as `gaitlab init` writes
/// it. Sided values are written `[right, left]`. The text is parsed back and checked before
/// it replaces the file (temporary file, then rename). Returns the manifest's path.
pub fn write_subject(trial_path: &Path, values: &[(Key, f64)]) -> Result<PathBuf> {
    for (k, v) in values {
        k.valid(*v)
            .map_err(|e| Error::Trial(format!("{}: {e}", trial_path.display())))?;
    }
    let manifest = if has_ext(trial_path, "toml") {
        trial_path.to_path_buf()
    } else if trial_path.with_extension("toml").is_file() {
        trial_path.with_extension("toml")
    } else {
        let tables = ModelTables::process()?;
        let trial = open(
            &TrialSource::C3d(trial_path.to_path_buf()),
            &Default::default(),
            None,
            false,
        )?;
        let stat = trial.static_markers.as_ref().map(|m| m.path.clone());
        let (text, _) = manifest_text(&trial, trial_path, stat.as_deref(), &tables)?;
        let m = trial_path.with_extension("toml");
        crate::io::atomic_write(&m, text.as_bytes())?;
        m
    };
    let text = crate::io::read_text_limited(&manifest, crate::io::MAX_TEXT_BYTES)?;
    let lines = subject_lines(&text, values)?;
    let edited = set_table_lines(&text, "subject", &lines);
    // Parsed back: every value reads as written.
    let table: toml::Table = toml::from_str(&edited).map_err(|e| {
        Error::Trial(format!(
            "{}: the edited manifest does not parse ({e}); not written",
            manifest.display()
        ))
    })?;
    for (key, value) in &lines {
        let back = table.get("subject").and_then(|t| t.get(key)).map(|v| v.to_string());
        if back.as_deref().map(|b| b.replace(' ', "")) != Some(value.replace(' ', "")) {
            return Err(Error::Trial(format!(
                "{}: [subject] {key} does not read back as {value}; not written",
                manifest.display()
            )));
        }
    }
    crate::io::atomic_write(&manifest, edited.as_bytes())?;
    Ok(manifest)
}

/// `key = value` texts of `values` for a `[subject]` table, sided keys as `[right, left]`
/// (the other side from the manifest when only one is given, else the same value).
fn subject_lines(manifest: &str, values: &[(Key, f64)]) -> Result<Vec<(String, String)>> {
    let table: toml::Table = toml::from_str(manifest).map_err(|e| Error::Trial(format!("manifest: {e}")))?;
    let existing = |base: &str, i: usize| -> Option<f64> {
        match table.get("subject")?.get(base)? {
            toml::Value::Array(a) => a.get(i)?.as_float(),
            v => v.as_float(),
        }
    };
    let mut out: Vec<(String, String)> = Vec::new();
    for (k, v) in values {
        let name = k.name();
        let (base, side) = match name.split_once('.') {
            Some((b, s)) => (b.to_string(), Some(if s == "left" { 1 } else { 0 })),
            None => (name.clone(), None),
        };
        let text = match side {
            None => typed_number(*v),
            Some(i) => {
                let mut pair = [None, None];
                pair[i] = Some(*v);
                for (k2, v2) in values {
                    if k2.name() == format!("{base}.{}", if i == 0 { "left" } else { "right" }) {
                        pair[1 - i] = Some(*v2);
                    }
                }
                let other = pair[1 - i].or_else(|| existing(&base, 1 - i)).unwrap_or(*v);
                pair[1 - i] = Some(other);
                format!(
                    "[{}, {}]",
                    typed_number(pair[0].unwrap_or(*v)),
                    typed_number(pair[1].unwrap_or(*v))
                )
            }
        };
        match out.iter_mut().find(|(b, _)| *b == base) {
            Some(e) => e.1 = text,
            None => out.push((base, text)),
        }
    }
    Ok(out)
}

/// `text` with `key = value` lines set in table `[name]`: a line of the key (or a commented
/// one, `# key = …`) is replaced, others added at the table's end; the table is added at
/// the end of the file when there is none. Every other line is kept as it was.
fn set_table_lines(text: &str, name: &str, entries: &[(String, String)]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let header = |l: &str| l.trim_start().starts_with('[');
    let is_this = |l: &str| {
        let t = l.trim();
        t.strip_prefix('[')
            .and_then(|r| r.split(']').next())
            .is_some_and(|h| h.trim() == name)
            && !t.starts_with("[[")
    };
    let start = match lines.iter().position(|l| is_this(l)) {
        Some(i) => i,
        None => {
            if lines.last().is_some_and(|l| !l.trim().is_empty()) {
                lines.push(String::new());
            }
            lines.push(format!("[{name}]"));
            lines.len() - 1
        }
    };
    for (key, value) in entries {
        let end = (start + 1..lines.len())
            .find(|&i| header(&lines[i]))
            .unwrap_or(lines.len());
        let names_key = |l: &str| {
            let t = l.trim_start().trim_start_matches('#').trim_start();
            t.strip_prefix(key.as_str())
                .is_some_and(|r| r.trim_start().starts_with('='))
        };
        let line = format!("{key} = {value}");
        // The key's own line first, else a commented one.
        let own = (start + 1..end).find(|&i| names_key(&lines[i]) && !lines[i].trim_start().starts_with('#'));
        let commented = (start + 1..end).find(|&i| names_key(&lines[i]));
        match own.or(commented) {
            Some(i) => lines[i] = line,
            None => {
                let mut at = end;
                while at > start + 1 && lines[at - 1].trim().is_empty() {
                    at -= 1;
                }
                lines.insert(at, line);
            }
        }
    }
    let mut out = lines.join("\n");
    out.push('\n');
    out
}

/// Trials under `paths`: manifests (.toml with a `[markers] file`) and .c3d captures, in
/// folders searched three levels deep (hidden folders and `target` skipped). A .c3d a
/// manifest found beside it reads (its `<capture>.toml` from `gaitlab init`, or a manifest
/// naming its file) is left out: the manifest stands for it. Files given directly are always
/// kept. Static trials are listed (telling them needs their data: see
/// [`is_static_capture`]).
pub fn discover_trials(paths: &[PathBuf]) -> Vec<PathBuf> {
    discover(paths).0
}

/// [`discover_trials`], and the files passed over with why: special files (FIFOs, devices:
/// reading one blocks) and names a batch cannot carry. Folders are walked once each by their
/// canonical path (a symlink loop is not followed twice), files kept once each.
pub fn discover(paths: &[PathBuf]) -> (Vec<PathBuf>, Vec<(PathBuf, String)>) {
    struct Walk {
        seen_dirs: std::collections::HashSet<PathBuf>,
        found: Vec<PathBuf>,
        skipped: Vec<(PathBuf, String)>,
    }
    fn walk(dir: &Path, depth: usize, w: &mut Walk) {
        let Ok(canonical) = std::fs::canonicalize(dir) else {
            return;
        };
        if !w.seen_dirs.insert(canonical) {
            return;
        }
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
                    walk(&p, depth - 1, w);
                }
            } else if has_ext(&p, "c3d") || has_ext(&p, "toml") || has_ext(&p, "trc") {
                if !p.is_file() {
                    w.skipped
                        .push((p, "not a regular file (a FIFO or device): not read".into()));
                } else if is_trial_file(&p) {
                    here.push(p);
                }
            }
        }
        // Files the folder's manifests read.
        let read_by_manifests: Vec<String> = here
            .iter()
            .filter(|p| has_ext(p, "toml"))
            .filter_map(|p| crate::io::read_text_limited(p, crate::io::MAX_TEXT_BYTES).ok())
            .collect();
        for p in &here {
            if has_ext(p, "c3d") || has_ext(p, "trc") {
                let name = p
                    .file_name()
                    .map(|n| n.to_string_lossy().to_string())
                    .unwrap_or_default();
                if p.with_extension("toml").is_file() || read_by_manifests.iter().any(|m| m.contains(&name)) {
                    continue;
                }
            }
            w.found.push(p.clone());
        }
    }
    let mut w = Walk {
        seen_dirs: Default::default(),
        found: Vec::new(),
        skipped: Vec::new(),
    };
    for p in paths {
        if p.is_dir() {
            walk(p, 3, &mut w);
        } else {
            w.found.push(p.clone());
        }
    }
    // Once each, by canonical path (two names of one file are one trial).
    let mut seen = std::collections::BTreeSet::new();
    w.found
        .retain(|p| seen.insert(std::fs::canonicalize(p).unwrap_or_else(|_| p.clone())));
    (w.found, w.skipped)
}

fn has_ext(p: &Path, e: &str) -> bool {
    p.extension().is_some_and(|x| x.eq_ignore_ascii_case(e))
}

/// A manifest names its marker file: `[markers] file = "…"` (protocols have no file).
pub(crate) fn is_trial_file(p: &Path) -> bool {
    if has_ext(p, "c3d") {
        return true;
    }
    // A TRC is a trial with its ground reactions beside it (a static one too: told later).
    if has_ext(p, "trc") {
        return crate::trial::manifest::grf_beside(p).is_some();
    }
    has_ext(p, "toml")
        && crate::io::read_text_limited(p, crate::io::MAX_TEXT_BYTES)
            .ok()
            .and_then(|t| toml::from_str::<toml::Table>(&t).ok())
            .and_then(|t| t.get("markers").and_then(|m| m.get("file")).map(|_| ()))
            .is_some()
}

/// Open a trial for analysis, as every command and the TUI do: `protocol` overrides the
/// manifest's; a trial without one (a bare .c3d, or a manifest naming none) gets the shipped
/// protocol whose markers it has (noted in the trial's warnings) — when none matches, an
/// error if `need_protocol`, else a warning. A bare capture without a static named gets the
/// static trial beside it that holds its markers ([`find_static`]).
pub fn open(
    src: &TrialSource,
    opts: &crate::trial::manifest::LoadOptions,
    protocol: Option<&str>,
    need_protocol: bool,
) -> Result<Trial> {
    let mut t = load_trial(src, opts)?;
    let tables = ModelTables::process()?;
    if let Some(p) = protocol {
        t.protocol = Some(p.to_string());
    } else if t.protocol.is_none() {
        match crate::protocol::measurement::detect_protocol(&t, &tables) {
            Ok(m) => {
                let overrides = match src {
                    TrialSource::C3d(_) => "--protocol overrides",
                    TrialSource::Manifest(_) => "[markers] protocol or --protocol overrides",
                };
                t.warnings.push(format!(
                    "marker protocol {} chosen by the markers ({} of {} present); {overrides}",
                    m.protocol, m.present, m.total
                ));
                t.protocol = Some(m.protocol);
            }
            // No shipped protocol fits: one generated from the marker names (the static's
            // beside the capture, else the walk's own), said with where it was written.
            Err(e) => match generated_protocol(&mut t, opts, &tables) {
                Ok(path) => t.protocol = Some(path),
                Err(why) if need_protocol => return Err(Error::Trial(format!("{e}; {why}"))),
                Err(why) => t.warnings.push(format!("{e}; {why}")),
            },
        }
    }
    let bare = matches!(src, TrialSource::C3d(_));
    if bare && t.static_markers.is_none() && !Stillness::of(&t.markers).is_static() {
        let proto = t.protocol.as_deref().map(|p| Protocol::load(p, &tables)).transpose()?;
        pair_static(&mut t, proto.as_ref(), opts)?;
    }
    Ok(t)
}

/// Where generated protocols are written (the system's temporary folder).
fn generated_protocols_dir() -> PathBuf {
    std::env::temp_dir().join("gaitlab-protocols")
}

/// Keep the protocol generated for `capture` (written under the temporary folder when no
/// shipped one fitted) beside it, as `<capture stem>.protocol.toml`: the path written. Refused
/// when the trial's protocol was not generated, and when that file exists (it is not
/// overwritten).
pub fn keep_generated_protocol(capture: &Path, protocol: &str) -> Result<PathBuf> {
    let generated = Path::new(protocol);
    if generated.parent() != Some(generated_protocols_dir().as_path()) {
        return Err(Error::Trial(format!(
            "{}: its protocol ({protocol}) is not a generated one: nothing to keep",
            capture.display()
        )));
    }
    let stem = capture
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let out = capture.with_file_name(format!("{stem}.protocol.toml"));
    if out.exists() {
        return Err(Error::Trial(format!("{}: exists, not overwritten", out.display())));
    }
    let text = crate::io::read_text_limited(generated, crate::io::MAX_TEXT_BYTES)?;
    crate::io::atomic_write(&out, text.as_bytes())?;
    Ok(out)
}

/// A protocol generated for a capture no shipped protocol fits (`protocol::generate`): from
/// the static trial beside it (paired by its markers, attached to the trial) and the walk,
/// else from the walk alone; written under the system's temporary folder
/// (gaitlab-protocols/, named by the trial and a hash of the text) and said in the trial's
/// warnings. The reason when none can be (the lower limbs cannot be placed).
fn generated_protocol(
    t: &mut Trial,
    opts: &crate::trial::manifest::LoadOptions,
    tables: &ModelTables,
) -> std::result::Result<String, String> {
    if t.markers.markers.is_empty() || Stillness::of(&t.markers).is_static() {
        return Err("a static trial or a recording without markers: no protocol is generated for it".into());
    }
    if t.static_markers.is_none() {
        let warnings = t.warnings.len();
        if pair_static(t, None, opts).is_err() {
            t.warnings.truncate(warnings);
        }
    }
    let stat = t.static_markers.clone().unwrap_or_else(|| t.markers.clone());
    let g = crate::protocol::generate::generate("generated", &stat, Some(&t.markers))
        .map_err(|e| format!("none could be generated from its marker names either ({e})"))?;
    // The protocol must load and find every marker it names in the walk.
    let probe = Protocol::parse(Path::new("generated.toml"), &g.toml, tables)
        .map_err(|e| format!("the protocol generated from its marker names does not load ({e})"))?;
    let missing = probe.missing_from(|c| t.markers.index(c).is_some()).1;
    if !missing.is_empty() {
        return Err(format!(
            "the protocol generated from the static's marker names needs {} the walk lacks",
            missing.join(" ")
        ));
    }
    let stem: String = t
        .name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .take(60)
        .collect();
    let dir = generated_protocols_dir();
    let path = dir.join(format!("{stem}-{}.toml", crate::io::fnv1a_hex(g.toml.as_bytes())));
    std::fs::create_dir_all(&dir)
        .map_err(|e| format!("{}: {e}", dir.display()))
        .and_then(|()| crate::protocol::generate::write(&path, &g).map_err(|e| e.to_string()))?;
    let from = if t.static_markers.is_some() {
        "the static trial's"
    } else {
        "the walk's"
    };
    t.warnings.push(format!(
        "no shipped marker protocol fits its markers: one generated from {from} marker names is used ({}; {}) — check it, and keep it with `gaitlab protocol new STATIC --walk WALK --out NAME.toml`",
        path.display(),
        g.placed.join("; ")
    ));
    Ok(path.to_string_lossy().into_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_written_as_typed() {
        assert_eq!(typed_number(1.505_f32 as f64), "1.505");
        assert_eq!(typed_number(1.5050000000000001), "1.505");
        assert_eq!(typed_number(0.82), "0.82");
        assert_eq!(typed_number(72.0), "72.0");
        assert_eq!(typed_number(0.014), "0.014");
        let t: toml::Table = format!("x = {}", typed_number(72.0)).parse().unwrap();
        assert_eq!(t["x"].as_float(), Some(72.0));
    }
    use crate::trial::Side;

    #[test]
    fn subject_values_are_written_into_a_manifest_keeping_everything_else() {
        let dir = std::env::temp_dir().join(format!("gaitlab-write-subject-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let m = dir.join("walk.toml");
        let before = "# my notes\nname = \"walk\"\n\n[subject]\nheight_m = 1.8 # measured\n# marker_diameter_m =   # not in the file\nknee_width_m = [0.1, 0.11]\n\n[markers]\nfile = \"walk.c3d\"\nprotocol = \"pig-lower\"\n";
        std::fs::write(&m, before).unwrap();
        let values = [
            (Key::MassKg, 72.0),
            (Key::MarkerDiameter, 0.014),
            (Key::KneeWidth(Side::Left), 0.12),
        ];
        assert_eq!(write_subject(&m, &values).unwrap(), m);
        let after = std::fs::read_to_string(&m).unwrap();
        // Kept: the comment, the other keys and tables, the right knee.
        assert!(after.starts_with("# my notes\nname = \"walk\"\n"), "{after}");
        assert!(after.contains("height_m = 1.8 # measured"), "{after}");
        assert!(
            after.contains("[markers]\nfile = \"walk.c3d\"\nprotocol = \"pig-lower\""),
            "{after}"
        );
        // Set: the commented key uncommented in place, the pair keeps its other side, the new key added.
        assert!(after.contains("\nmarker_diameter_m = 0.014\n"), "{after}");
        assert!(after.contains("knee_width_m = [0.1, 0.12]"), "{after}");
        let t: toml::Table = toml::from_str(&after).unwrap();
        assert_eq!(t["subject"]["mass_kg"].as_float(), Some(72.0));
        assert!(
            after.find("mass_kg").unwrap() < after.find("[markers]").unwrap(),
            "inside [subject]"
        );
        // A value out of range is refused and the file left alone.
        assert!(write_subject(&m, &[(Key::MassKg, 5000.0)]).is_err());
        assert_eq!(std::fs::read_to_string(&m).unwrap(), after);
        // No [subject] table: one is added.
        std::fs::write(&m, "name = \"w\"\n[markers]\nfile = \"walk.c3d\"\n").unwrap();
        write_subject(&m, &[(Key::HeightM, 1.7)]).unwrap();
        let t: toml::Table = toml::from_str(&std::fs::read_to_string(&m).unwrap()).unwrap();
        assert_eq!(t["subject"]["height_m"].as_float(), Some(1.7));
        assert_eq!(t["markers"]["file"].as_str(), Some("walk.c3d"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
