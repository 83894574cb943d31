//! Trial manifests (`trial.toml`) and opening a trial from a manifest, a folder or a C3D.

use super::lab::{self, Axis};
use super::points::sort_points;
use super::{CycleRequest, Event, ForcePlate, LengthUnit, MarkerData, Subject, Trial};
use crate::error::{Error, Result};
use crate::math::Vec3;
use crate::settings::{Layer, Layers, Origin};
use serde::Deserialize;
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// A hand-written trial manifest.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Manifest {
    pub name: Option<String>,
    #[serde(default)]
    pub subject: SubjectSpec,
    pub markers: MarkersSpec,
    pub forces: Option<ForcesSpec>,
    /// `[emg]`: the EMG recording and its channels' muscles.
    pub emg: Option<EmgSpec>,
    pub lab: Option<LabSpec>,
    #[serde(default)]
    pub cycle: CycleRequest,
    /// Analysis settings for this trial, as a settings file writes them (sections, a
    /// preset, or a unique leaf name alone); flags and the TUI override them.
    #[serde(default)]
    pub settings: toml::Table,
}

/// `[subject]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SubjectSpec {
    /// The subject whose markers a capture of several holds (its SUBJECTS:NAMES, label
    /// prefix `NAME:`).
    pub name: Option<String>,
    pub mass_kg: Option<f64>,
    pub height_m: Option<f64>,
    /// ASIS to medial malleolus (m): one value, or [right, left].
    pub leg_length_m: Option<PerSide>,
    /// Knee width (m): one value, or [right, left].
    pub knee_width_m: Option<PerSide>,
    /// Ankle width (m): one value, or [right, left].
    pub ankle_width_m: Option<PerSide>,
    /// Elbow width (m): one value, or [right, left].
    pub elbow_width_m: Option<PerSide>,
    /// ASIS–trochanter distance (m): one value, or [right, left].
    pub asis_trochanter_m: Option<PerSide>,
    /// Inter-ASIS distance (m).
    pub inter_asis_m: Option<f64>,
    /// Marker diameter (m).
    pub marker_diameter_m: Option<f64>,
    /// Plug-in Gait "foot flat" static calibration (the subject stood with the feet flat).
    pub flat_foot: Option<bool>,
}

/// One value for both sides, or [right, left].
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(untagged)]
pub(crate) enum PerSide {
    Both(f64),
    Each([f64; 2]),
}

impl PerSide {
    fn sides(o: Option<PerSide>) -> super::Sides {
        match o {
            None => [None, None],
            Some(PerSide::Both(v)) => [Some(v), Some(v)],
            Some(PerSide::Each([r, l])) => [Some(r), Some(l)],
        }
    }
}

impl SubjectSpec {
    /// The manifest's anthropometry.
    pub fn anthropometry(&self) -> super::Anthropometry {
        super::Anthropometry {
            leg_length_m: PerSide::sides(self.leg_length_m),
            knee_width_m: PerSide::sides(self.knee_width_m),
            ankle_width_m: PerSide::sides(self.ankle_width_m),
            elbow_width_m: PerSide::sides(self.elbow_width_m),
            asis_trochanter_m: PerSide::sides(self.asis_trochanter_m),
            inter_asis_m: self.inter_asis_m,
            marker_diameter_m: self.marker_diameter_m,
            flat_foot: self.flat_foot,
            ..Default::default()
        }
    }
}

/// `[markers]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct MarkersSpec {
    pub file: String,
    pub protocol: Option<String>,
    #[serde(rename = "static")]
    pub static_file: Option<String>,
}

/// `[emg]`: `file` (.anc) and `[emg.channels]` channel = muscle or [muscles] (common names
/// map by themselves; a name given here wins).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct EmgSpec {
    /// .anc, .c3d or .csv; default: the markers' C3D.
    pub file: Option<String>,
    /// Maximal voluntary contraction trial(s) (.anc, .c3d or .csv): each channel is normalised
    /// to its envelope's peak in the same-named channel of these files.
    pub mvc: Option<OneOrMany>,
    #[serde(default)]
    pub channels: std::collections::BTreeMap<String, OneOrMany>,
    // Processing settings (the pipeline's defaults where absent); see EmgProcessing.
    pub highpass_hz: Option<f64>,
    pub lowpass_hz: Option<f64>,
    pub envelope_hz: Option<f64>,
    pub threshold: Option<f64>,
    pub min_on_s: Option<f64>,
    pub onset: Option<super::OnsetMethod>,
}

/// One muscle or several.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub(crate) enum OneOrMany {
    One(String),
    Many(Vec<String>),
}

impl OneOrMany {
    pub fn to_vec(&self) -> Vec<String> {
        match self {
            OneOrMany::One(s) => vec![s.clone()],
            OneOrMany::Many(v) => v.clone(),
        }
    }
}

/// `[forces]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ForcesSpec {
    pub file: String,
}

/// `[lab]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct LabSpec {
    pub up: Option<String>,
    pub forward: Option<String>,
}

/// What a user pointed gaitlab at.
#[derive(Debug, Clone, PartialEq)]
pub enum TrialSource {
    /// A trial.toml manifest.
    Manifest(PathBuf),
    /// A bare capture: a C3D file (markers and plates in one file), or a TRC with its ground
    /// reactions (.mot/.sto) found beside it ([`grf_beside`]).
    C3d(PathBuf),
}

impl TrialSource {
    /// Resolve a trial argument: "demo" (the embedded demo trial, unless a file of that
    /// name exists), a manifest, a folder holding trial.toml, or a .c3d.
    pub fn from_arg(arg: &str) -> Result<TrialSource> {
        let p = Path::new(arg);
        if arg == "demo" && !p.exists() {
            return TrialSource::resolve(&crate::data::Data::process().files.demo_dir()?);
        }
        TrialSource::resolve(p)
    }
    /// Resolve a path given on the command line: a manifest, a folder with trial.toml, or a .c3d.
    pub fn resolve(path: &Path) -> Result<TrialSource> {
        if path.is_dir() {
            let m = path.join("trial.toml");
            if m.is_file() {
                return Ok(TrialSource::Manifest(m));
            }
            return Err(Error::Trial(format!("{}: folder has no trial.toml", path.display())));
        }
        if !path.exists() {
            return Err(Error::Trial(format!("{}: no such file or folder", path.display())));
        }
        match ext(path).as_str() {
            "toml" => Ok(TrialSource::Manifest(path.to_path_buf())),
            "c3d" | "trc" => Ok(TrialSource::C3d(path.to_path_buf())),
            e => Err(Error::Trial(format!(
                "{}: '.{e}' is not a trial; give a manifest (.toml), a folder holding trial.toml, a .c3d or a .trc",
                path.display()
            ))),
        }
    }
    /// The path the user gave.
    pub fn path(&self) -> &Path {
        match self {
            TrialSource::Manifest(p) | TrialSource::C3d(p) => p,
        }
    }
}

/// Options for opening a trial (command-line overrides and thresholds).
#[derive(Debug, Clone)]
pub struct LoadOptions {
    /// Body mass (kg) overriding the manifest / file.
    pub mass_kg: Option<f64>,
    /// Height (m) overriding the manifest / file.
    pub height_m: Option<f64>,
    /// Vertical force below which a foot is unloaded (N).
    pub contact_threshold_n: f64,
    /// Static (calibration) trial, overriding the manifest's; for a bare C3D without one, a
    /// static trial beside it is looked for by what it holds (`session::open`).
    pub static_path: Option<PathBuf>,
    /// Subject measurements overriding the manifest's and the file's.
    pub anthropometry: super::Anthropometry,
    /// Remove each C3D plate's FORCE_PLATFORM:ZERO baseline (the C3D standard). Default
    /// true; false reads the plates as OpenSim's C3D reader (ezc3d) does.
    pub c3d_zero_baseline: bool,
    /// Who gives the values above: the command line (default) or the TUI.
    pub given_by: super::subject::SubjectSource,
    /// The subject to read from a capture of several (overriding the manifest's name).
    pub subject_name: Option<String>,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            mass_kg: None,
            height_m: None,
            contact_threshold_n: 20.0,
            static_path: None,
            anthropometry: Default::default(),
            c3d_zero_baseline: true,
            given_by: super::subject::SubjectSource::Cli,
            subject_name: None,
        }
    }
}

fn ext(p: &Path) -> String {
    p.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

/// Read and check a manifest.
pub(crate) fn read_manifest(path: &Path) -> Result<Manifest> {
    let text = crate::io::read_text_limited(path, crate::io::MAX_TEXT_BYTES)?;
    toml::from_str::<Manifest>(&text)
        .map_err(|e| {
            let at = match e.span() {
                Some(span) => {
                    let before = &text[..span.start.min(text.len())];
                    let line = before.matches('\n').count() + 1;
                    let col = before.rfind('\n').map_or(before.len(), |i| before.len() - i - 1) + 1;
                    format!("line {line}, column {col}")
                }
                None => String::new(),
            };
            Error::format(path, at, e.message().trim().replace('\n', " "))
        })
        .and_then(|m| {
            if let Some(name) = &m.name {
                check_name(path, "name", name)?;
            }
            if let Some(name) = &m.subject.name {
                check_name(path, "subject.name", name)?;
            }
            Ok(m)
        })
}

/// The longest trial or subject name a manifest may give (characters): names go into every
/// output row and file name.
pub const MAX_NAME_CHARS: usize = 120;

fn check_name(path: &Path, key: &str, name: &str) -> Result<()> {
    let n = name.chars().count();
    if n == 0 || n > MAX_NAME_CHARS || name.chars().any(char::is_control) {
        return Err(Error::format(
            path,
            format!("key {key}"),
            format!(
                "{n} characters{}: expected 1–{MAX_NAME_CHARS} characters without line breaks or control characters",
                if name.chars().any(char::is_control) {
                    " with control characters"
                } else {
                    ""
                }
            ),
        ));
    }
    Ok(())
}

fn resolve_file(manifest: &Path, key: &str, file: &str) -> Result<PathBuf> {
    let p = Path::new(file);
    let full = if p.is_absolute() {
        p.to_path_buf()
    } else {
        manifest.parent().unwrap_or(Path::new(".")).join(p)
    };
    if !full.is_file() {
        return Err(Error::format(
            manifest,
            format!("key {key}"),
            format!("file not found: {}", full.display()),
        ));
    }
    Ok(full)
}

struct RawMarkers {
    data: MarkerData,
    warnings: Vec<String>,
}

fn marker_data(
    path: &Path,
    rate_hz: f64,
    first_frame: u32,
    units: LengthUnit,
    labels: &[String],
    data: Vec<Vec<Vec3>>,
    model_outputs: &HashSet<String>,
) -> RawMarkers {
    let frames = data.first().map_or(0, Vec::len);
    let sorted = sort_points(labels, data, model_outputs);
    RawMarkers {
        data: MarkerData {
            path: path.to_path_buf(),
            rate_hz,
            frames,
            first_frame,
            source_units: units,
            markers: sorted.markers,
            virtual_points: sorted.virtual_points,
            model_outputs: sorted.model_outputs,
            outputs: Vec::new(),
        },
        warnings: sorted.warnings,
    }
}

/// Everything a marker (or combined) file gave.
struct FileContent {
    markers: RawMarkers,
    start_time_s: f64,
    plates: Vec<ForcePlate>,
    events: Vec<Event>,
    /// The file's own subject parameters (a C3D's PROCESSING/SUBJECTS), by name as stored.
    subject_params: Vec<(String, f64)>,
    /// The subjects the file names.
    subjects: Vec<String>,
    default_up: Axis,
}

/// The markers of a marker file alone (see [`super::probe::markers`]).
pub(super) fn read_markers_only(path: &Path, subject: Option<&str>) -> Result<MarkerData> {
    Ok(read_marker_file(path, true, subject)?.markers.data)
}

fn read_marker_file(path: &Path, zero_baseline: bool, subject: Option<&str>) -> Result<FileContent> {
    match ext(path).as_str() {
        "trc" => {
            let t = super::trc::read(path)?;
            let mut m = marker_data(
                path,
                t.rate_hz,
                t.first_frame,
                t.units,
                &t.labels,
                t.data,
                &HashSet::new(),
            );
            m.warnings.extend(t.warnings);
            Ok(FileContent {
                markers: m,
                start_time_s: t.start_time_s,
                plates: vec![],
                events: vec![],
                subject_params: Vec::new(),
                subjects: Vec::new(),
                default_up: Axis { index: 1, sign: 1.0 },
            })
        }
        "c3d" => {
            let c = super::c3d::read_with(path, zero_baseline, subject)?;
            let frames = c.frames;
            let mut warnings = c.warnings;
            warnings.extend(c.points.warnings.iter().cloned());
            let markers = RawMarkers {
                data: MarkerData {
                    path: path.to_path_buf(),
                    rate_hz: c.rate_hz,
                    frames,
                    first_frame: c.first_frame,
                    source_units: c.units,
                    markers: c.points.markers,
                    virtual_points: c.points.virtual_points,
                    model_outputs: c.points.model_outputs,
                    outputs: c.outputs,
                },
                warnings,
            };
            Ok(FileContent {
                markers,
                start_time_s: 0.0,
                plates: c.plates,
                events: c.events,
                subject_params: c.subject_params,
                subjects: c.subjects,
                default_up: Axis { index: 2, sign: 1.0 },
            })
        }
        "csv" => {
            let c = super::csvfmt::read_markers(path)?;
            Ok(FileContent {
                markers: marker_data(path, c.rate_hz, 1, c.units, &c.labels, c.data, &HashSet::new()),
                start_time_s: c.start_time_s,
                plates: vec![],
                events: vec![],
                subject_params: Vec::new(),
                subjects: Vec::new(),
                default_up: Axis { index: 1, sign: 1.0 },
            })
        }
        e => Err(Error::format(
            path,
            "",
            format!("'.{e}' is not a marker file (expected .trc, .c3d or .csv)"),
        )),
    }
}

fn read_force_file(path: &Path, threshold_n: f64, up: Option<Axis>, zero_baseline: bool) -> Result<Vec<ForcePlate>> {
    match ext(path).as_str() {
        "mot" | "sto" => super::mot::read_forces(path, threshold_n, up.map(|a| a.index)),
        "c3d" => Ok(super::c3d::read_with(path, zero_baseline, None)?.plates),
        "csv" => super::csvfmt::read_forces(path, threshold_n),
        e => Err(Error::format(
            path,
            "",
            format!("'.{e}' is not a force file (expected .mot, .sto, .c3d or .csv)"),
        )),
    }
}

/// Open a trial.
pub fn load_trial(source: &TrialSource, opts: &LoadOptions) -> Result<Trial> {
    let (manifest, manifest_path) = match source {
        TrialSource::Manifest(p) => (Some(read_manifest(p)?), Some(p.clone())),
        TrialSource::C3d(_) => (None, None),
    };
    let (marker_path, force_path, static_path) = input_paths(source, manifest.as_ref(), manifest_path.as_deref())?;
    let mut warnings = Vec::new();
    // A static named by the command line or the manifest; a bare capture's is found by
    // what it holds (`session::open`), not here.
    let static_path = opts.static_path.clone().or(static_path);
    let spec = manifest.as_ref().map(|m| m.subject.clone()).unwrap_or_default();
    let chosen = opts.subject_name.clone().or_else(|| spec.name.clone());
    let mut content = read_marker_file(&marker_path, opts.c3d_zero_baseline, chosen.as_deref())?;
    warnings.append(&mut content.markers.warnings);
    let lab = manifest.as_ref().and_then(|m| m.lab.as_ref());
    let mp = manifest_path.as_deref().unwrap_or(Path::new(""));
    let given_up = given_axis(mp, "lab.up", lab.and_then(|l| l.up.as_deref()))?;
    let given_forward = given_axis(mp, "lab.forward", lab.and_then(|l| l.forward.as_deref()))?;
    let mut plates = match &force_path {
        Some(fp) if *fp == marker_path => std::mem::take(&mut content.plates),
        Some(fp) => {
            let mut p = read_force_file(fp, opts.contact_threshold_n, given_up, opts.c3d_zero_baseline)?;
            for pl in p.iter_mut() {
                pl.start_time_s -= content.start_time_s;
            }
            p
        }
        None => std::mem::take(&mut content.plates),
    };
    if manifest.is_some() && force_path.is_none() && !plates.is_empty() {
        warnings.push("the manifest names no [forces] file; using the plates stored in the marker file".into());
    }
    // Subject.
    let mpath = manifest_path.clone().unwrap_or_else(|| marker_path.clone());
    let subject = gather_subject(opts, &spec, &content, &marker_path, &mpath, &mut warnings)?;
    let mut markers = content.markers.data;
    // Lab axes: detected from the dynamic trial.
    let lab_axes = lab::detect(&markers.markers, &plates, given_up, given_forward, content.default_up)?;
    let r = lab_axes.rotation();
    lab::map_tracks(&r, &mut markers.markers);
    lab::map_tracks(&r, &mut markers.virtual_points);
    lab::map_plates(&r, &mut plates, opts.contact_threshold_n);
    let name = manifest.as_ref().and_then(|m| m.name.clone()).unwrap_or_else(|| {
        marker_path
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default()
    });
    let settings = match &manifest {
        Some(m) => settings_layer(m, &mpath)?,
        None => Layer::new(Origin::Manifest, ""),
    };
    let mut trial = Trial {
        name,
        source: source.path().to_path_buf(),
        subject,
        markers,
        static_markers: None,
        plates,
        forces_path: force_path.filter(|p| *p != marker_path),
        emg: emg_of(manifest.as_ref(), manifest_path.as_deref(), &marker_path)?,
        file_events: content.events,
        lab: lab_axes,
        protocol: manifest
            .as_ref()
            .and_then(|m| m.markers.protocol.as_deref())
            .map(|p| protocol_beside(&mpath, p)),
        subject_names: content.subjects,
        settings,
        warnings,
    };
    if let Some(sp) = static_path {
        attach_static(&mut trial, &sp, opts)?;
    }
    Ok(trial)
}

/// A manifest's protocol: a shipped name as it is, a path resolved beside the manifest (as
/// every path inside a manifest is) when the file is there.
fn protocol_beside(manifest: &Path, protocol: &str) -> String {
    let p = Path::new(protocol);
    if !(protocol.ends_with(".toml") || protocol.contains('/')) || p.is_absolute() {
        return protocol.to_string();
    }
    let beside = manifest.parent().unwrap_or(Path::new(".")).join(p);
    if beside.is_file() {
        beside.display().to_string()
    } else {
        protocol.to_string()
    }
}

/// Read the static (calibration) trial at `path` into `trial`: the walk's subject in a
/// capture of several, mapped to the walk's lab axes; when no source gave the body mass,
/// the subject standing on its plates gives it.
pub fn attach_static(trial: &mut Trial, path: &Path, opts: &LoadOptions) -> Result<()> {
    let who = opts
        .subject_name
        .clone()
        .or_else(|| trial.subject_names.first().cloned());
    let mut s = match read_marker_file(path, opts.c3d_zero_baseline, who.as_deref()) {
        Err(_) if who.is_some() => read_marker_file(path, opts.c3d_zero_baseline, None)?,
        other => other?,
    };
    trial
        .warnings
        .extend(s.markers.warnings.drain(..).map(|w| format!("static: {w}")));
    let mut data = s.markers.data;
    let r = trial.lab.rotation();
    lab::map_tracks(&r, &mut data.markers);
    lab::map_tracks(&r, &mut data.virtual_points);
    if trial.subject.mass_kg.is_none() {
        let mut plates = std::mem::take(&mut s.plates);
        lab::map_plates(&r, &mut plates, opts.contact_threshold_n);
        if let Some((kg, how)) = mass_standing(&plates) {
            use super::subject::{Key, SubjectSource};
            let source = SubjectSource::Estimated("static_on_plate".into());
            trial
                .warnings
                .push(crate::trial::subject::assumed_message(Key::MassKg, kg, &source, &how));
            let subject = &mut trial.subject;
            subject.mass_kg = Some(kg);
            subject.source = source.to_string();
            subject.sources.insert(Key::MassKg.name(), source);
        }
    }
    trial.static_markers = Some(data);
    Ok(())
}

/// The marker, force and static files a manifest names (resolved beside it), or the capture.
fn input_paths(
    source: &TrialSource,
    manifest: Option<&Manifest>,
    manifest_path: Option<&Path>,
) -> Result<(PathBuf, Option<PathBuf>, Option<PathBuf>)> {
    let (Some(m), Some(mp)) = (manifest, manifest_path) else {
        let capture = source.path().to_path_buf();
        let forces = (ext(&capture) == "trc").then(|| grf_beside(&capture)).flatten();
        return Ok((capture, forces, None));
    };
    let markers = resolve_file(mp, "markers.file", &m.markers.file)?;
    let forces = m
        .forces
        .as_ref()
        .map(|f| resolve_file(mp, "forces.file", &f.file))
        .transpose()?;
    let stat = m
        .markers
        .static_file
        .as_ref()
        .map(|s| resolve_file(mp, "markers.static", s))
        .transpose()?;
    Ok((markers, forces, stat))
}

/// The ground reactions of a bare TRC: the .mot/.sto beside it whose name says "grf" or
/// "force", the one starting with the TRC's own name first, else the only one (OpenSim's
/// `subject01_walk1.trc` + `subject01_walk1_grf.mot`, `walk.trc` + `grf_walk.mot`).
pub fn grf_beside(trc: &Path) -> Option<PathBuf> {
    let dir = trc
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let stem = trc.file_stem()?.to_string_lossy().to_ascii_lowercase();
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| matches!(ext(p).as_str(), "mot" | "sto"))
        .filter(|p| {
            let n = p
                .file_stem()
                .map(|s| s.to_string_lossy().to_ascii_lowercase())
                .unwrap_or_default();
            n.contains("grf") || n.contains("force")
        })
        .collect();
    found.sort();
    let own = found.iter().find(|p| {
        p.file_stem()
            .is_some_and(|n| n.to_string_lossy().to_ascii_lowercase().starts_with(&stem))
    });
    match (own, found.len()) {
        (Some(p), _) => Some(p.clone()),
        (None, 1) => found.pop(),
        _ => None,
    }
}

/// A lab axis the manifest gives (`key` "lab.up" or "lab.forward").
fn given_axis(manifest: &Path, key: &str, text: Option<&str>) -> Result<Option<Axis>> {
    text.map(|s| {
        Axis::parse(s).ok_or_else(|| {
            Error::format(
                manifest,
                format!("key {key}"),
                format!("'{s}' is not an axis (+X, -Y, +Z, ...)"),
            )
        })
    })
    .transpose()
}

/// The subject's values, each with its source: the capture's own (C3D PROCESSING and
/// SUBJECTS), a Vicon subject file beside it (.vsk, .mp: the subject's by name, or the only
/// one), the manifest's `[subject]`, then the command line or TUI — each later one winning;
/// a value out of range is refused, naming it and where it came from.
fn gather_subject(
    opts: &LoadOptions,
    spec: &SubjectSpec,
    content: &FileContent,
    marker_path: &Path,
    mpath: &Path,
    warnings: &mut Vec<String>,
) -> Result<Subject> {
    use super::subject::{self as sj, AngleUnit, SubjectSource};
    let files = &crate::data::Data::process().files;
    let mut s = Subject {
        mass_kg: None,
        height_m: None,
        source: "unknown".into(),
        anthropometry: Default::default(),
        sources: Default::default(),
    };
    let from_c3d = sj::values_of(files, &content.subject_params, AngleUnit::Radians)?;
    sj::apply(&mut s, &from_c3d, SubjectSource::C3d, marker_path)?;
    if ext(marker_path) == "c3d"
        && let Some((file, kind)) = sj::subject_file_beside(marker_path, content.subjects.first().map(String::as_str))
    {
        let params = match kind {
            SubjectSource::Vsk => sj::read_vsk(&file),
            _ => sj::read_mp(&file),
        };
        match params {
            Ok(p) => {
                let v = sj::values_of(files, &p, AngleUnit::Degrees)?;
                if !v.is_empty() {
                    warnings.push(format!(
                        "subject values read from {} ({} values)",
                        file.display(),
                        v.len()
                    ));
                }
                sj::apply(&mut s, &v, kind, &file)?;
            }
            Err(e) => warnings.push(format!("subject file {} not read: {e}", file.display())),
        }
    }
    let mut manifest_values = sj::values_in(&spec.anthropometry());
    manifest_values.extend(spec.mass_kg.map(|m| (sj::Key::MassKg, m)));
    manifest_values.extend(spec.height_m.map(|h| (sj::Key::HeightM, h)));
    sj::apply(&mut s, &manifest_values, SubjectSource::Manifest, mpath)?;
    let mut given = sj::values_in(&opts.anthropometry);
    given.extend(opts.mass_kg.map(|m| (sj::Key::MassKg, m)));
    given.extend(opts.height_m.map(|h| (sj::Key::HeightM, h)));
    sj::apply(&mut s, &given, opts.given_by.clone(), mpath)?;
    s.source = match s.sources.get("mass_kg") {
        Some(SubjectSource::C3d) => "C3D PROCESSING:Bodymass".into(),
        Some(SubjectSource::Cli) => "command line".into(),
        Some(src) => src.to_string(),
        None => "unknown".into(),
    };
    Ok(s)
}

/// The body mass of a subject standing still on the static trial's plates: the median total
/// vertical force over the samples / g, when the standing is steady (interquartile range
/// under 5 % of it) and plausible (20–250 kg).
fn mass_standing(plates: &[ForcePlate]) -> Option<(f64, String)> {
    let n = plates.iter().map(|p| p.force.len()).min()?;
    if n < 10 {
        return None;
    }
    let mut total: Vec<f64> = (0..n)
        .map(|k| plates.iter().map(|p| p.force[k].y).sum::<f64>())
        .collect();
    total.retain(|f| f.is_finite());
    total.sort_by(f64::total_cmp);
    let q = |f: f64| total[((total.len() - 1) as f64 * f) as usize];
    let (lo, med, hi) = (q(0.25), q(0.5), q(0.75));
    let kg = med / 9.81;
    ((20.0..250.0).contains(&kg) && hi - lo < 0.05 * med).then(|| {
        (
            kg,
            format!(
                "the static trial's plates: median vertical force {med:.0} N over {} samples of {} plate(s) / g",
                total.len(),
                plates.len()
            ),
        )
    })
}

/// The EMG recording a manifest's `[emg]` names, or a bare C3D's voltage channels.
fn emg_of(
    manifest: Option<&Manifest>,
    manifest_path: Option<&Path>,
    marker_path: &Path,
) -> Result<Option<super::EmgRecording>> {
    Ok(match (manifest, manifest_path) {
        (Some(m), Some(mp)) => m
            .emg
            .as_ref()
            .map(|e| -> Result<super::EmgRecording> {
                let path = match &e.file {
                    Some(f) => resolve_file(mp, "emg.file", f)?,
                    None => marker_path.to_path_buf(),
                };
                let (start_time_s, channels) = read_emg_file(&path)?;
                let mvc = match &e.mvc {
                    Some(files) => files
                        .to_vec()
                        .iter()
                        .map(|f| -> Result<(PathBuf, Vec<super::anc::AnalogChannel>)> {
                            let p = resolve_file(mp, "emg.mvc", f)?;
                            let (_, c) = read_emg_file(&p)?;
                            Ok((p, c))
                        })
                        .collect::<Result<Vec<_>>>()?,
                    None => Vec::new(),
                };
                Ok(super::EmgRecording {
                    path,
                    start_time_s,
                    channels,
                    mapping: e.channels.iter().map(|(k, v)| (k.clone(), v.to_vec())).collect(),
                    mvc,
                    declared: true,
                })
            })
            .transpose()?,
        // A bare C3D: its voltage channels, kept by the EMG stage when any maps to a
        // muscle by its name or description (declared = false).
        _ if ext(marker_path) == "c3d" => {
            let channels = c3d_voltage_channels(marker_path)?;
            (!channels.is_empty()).then(|| super::EmgRecording {
                path: marker_path.to_path_buf(),
                start_time_s: 0.0,
                channels,
                mapping: Default::default(),
                mvc: Vec::new(),
                declared: false,
            })
        }
        _ => None,
    })
}

/// The manifest's settings layer: `[settings]`, `[cycle]` and the processing keys of
/// `[emg]`, checked here so that a wrong key or value is refused when the trial opens.
fn settings_layer(m: &Manifest, path: &Path) -> Result<Layer> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let mut layer = Layer::from_table(Origin::Manifest, name, "[settings] ", &m.settings)?;
    let mut set = |key: &str, v: Option<f64>, detail: &str| {
        if let Some(x) = v {
            layer.set(key, toml::Value::Float(x), detail);
        }
    };
    set("cycle.start_s", m.cycle.start_s, "[cycle] start_s");
    set("cycle.end_s", m.cycle.end_s, "[cycle] end_s");
    if let Some(e) = &m.emg {
        set("emg.highpass_hz", e.highpass_hz, "[emg] highpass_hz");
        set("emg.lowpass_hz", e.lowpass_hz, "[emg] lowpass_hz");
        set("emg.envelope_hz", e.envelope_hz, "[emg] envelope_hz");
        set("emg.threshold", e.threshold, "[emg] threshold");
        set("emg.min_on_s", e.min_on_s, "[emg] min_on_s");
        if let Some(o) = e.onset {
            let word = match o {
                super::OnsetMethod::Threshold => "threshold",
                super::OnsetMethod::HodgesBui => "hodges_bui",
            };
            layer.set("emg.onset", toml::Value::String(word.into()), "[emg] onset");
        }
    }
    if let Some(side) = m.cycle.side {
        let word = match side {
            super::CycleSide::Right => "right",
            super::CycleSide::Left => "left",
        };
        layer.set("cycle.side", toml::Value::String(word.into()), "[cycle] side");
    }
    if let Some(label) = m.cycle.label {
        layer.set("cycle.label", toml::Value::String(label.to_string()), "[cycle] label");
    }
    Layers::new(vec![layer.clone()]).resolve()?;
    Ok(layer)
}

/// An EMG file's first sample time (s from the first marker frame for a C3D) and channels.
fn read_emg_file(path: &Path) -> Result<(f64, Vec<super::anc::AnalogChannel>)> {
    let ext = path
        .extension()
        .and_then(|x| x.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "anc" => {
            let d = super::anc::read(path)?;
            Ok((d.start_time_s, d.channels))
        }
        "c3d" => Ok((0.0, c3d_voltage_channels(path)?)),
        "csv" => super::emg_csv::read(path),
        _ => Err(crate::error::Error::format(
            path,
            "emg.file",
            "EMG is read from Motion Analysis .anc, a C3D's analog channels or a CSV (docs/formats.md)",
        )),
    }
}

/// The analog channels of a C3D recorded in volts (EMG and other sensors; the plates' N and
/// N·mm channels are left out), from the first marker frame.
fn c3d_voltage_channels(path: &Path) -> Result<Vec<super::anc::AnalogChannel>> {
    let f = super::c3d::read_file(path)?;
    let (labels, units, values) = (f.analog_labels(), f.analog_units(), f.analog_scaled()?);
    let descriptions = f.analog_descriptions();
    // Motion Lab Systems' EMG group: one character per analog channel, L, R or N.
    let sides: Vec<char> = f
        .param("EMG", "SIDE")
        .map(|p| p.strings().concat().chars().collect())
        .unwrap_or_default();
    let rate = f.analog_rate();
    Ok(labels
        .into_iter()
        .zip(units)
        .zip(values)
        .enumerate()
        .filter_map(|(c, ((name, unit), v))| {
            let k = match unit.trim().to_ascii_lowercase().as_str() {
                "v" | "volt" | "volts" => 1.0,
                "mv" | "millivolt" | "millivolts" => 1e-3,
                // The micro sign and the Greek mu both occur.
                "uv" | "µv" | "\u{3bc}v" | "microvolt" | "microvolts" => 1e-6,
                _ => return None,
            };
            Some(super::anc::AnalogChannel {
                name,
                description: descriptions.get(c).cloned().unwrap_or_default(),
                side: match sides.get(c) {
                    Some('L') | Some('l') => Some(super::Side::Left),
                    Some('R') | Some('r') => Some(super::Side::Right),
                    _ => None,
                },
                rate_hz: rate,
                range_v: f64::NAN,
                values_v: v.into_iter().map(|x| x * k).collect(),
            })
        })
        .collect())
}
