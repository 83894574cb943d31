//! Trials: what was recorded (markers, ground reactions, events, subject), read from
//! TRC, MOT/STO, C3D or gaitlab CSV files and mapped into the ISB laboratory frame
//! (X anterior, Y up, Z right; metres, newtons).

pub mod anc;
pub mod c3d;
pub mod csvfmt;
pub mod emg_csv;
pub mod lab;
pub mod manifest;
pub mod mot;
pub mod points;
pub mod probe;
pub mod subject;
pub mod trc;

use crate::math::Vec3;
use serde::Serialize;
use std::path::PathBuf;

pub use lab::{Axis, LabAxes};
pub use manifest::{TrialSource, load_trial};

/// Left or right side of the body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    Right,
    Left,
}

impl Side {
    /// Index into [right, left] values.
    pub fn index(self) -> usize {
        match self {
            Side::Right => 0,
            Side::Left => 1,
        }
    }
    /// "right" / "left".
    pub fn name(self) -> &'static str {
        match self {
            Side::Right => "right",
            Side::Left => "left",
        }
    }
    /// "r" / "l", as used in column names.
    pub fn letter(self) -> &'static str {
        match self {
            Side::Right => "r",
            Side::Left => "l",
        }
    }
    /// +1 for right, −1 for left (the clinical sign factor).
    pub fn sign(self) -> f64 {
        match self {
            Side::Right => 1.0,
            Side::Left => -1.0,
        }
    }
    /// The other side.
    pub fn other(self) -> Side {
        match self {
            Side::Right => Side::Left,
            Side::Left => Side::Right,
        }
    }
}

/// Length unit of a marker file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LengthUnit {
    Mm,
    Cm,
    M,
}

impl LengthUnit {
    /// Parse "mm", "cm", "m" (case-insensitive, surrounding spaces ignored).
    pub fn parse(s: &str) -> Option<LengthUnit> {
        match s.trim().to_ascii_lowercase().as_str() {
            "mm" | "millimeters" | "millimetres" => Some(LengthUnit::Mm),
            "cm" => Some(LengthUnit::Cm),
            "m" | "meters" | "metres" => Some(LengthUnit::M),
            _ => None,
        }
    }
    /// Factor that converts this unit to metres.
    pub fn to_m(self) -> f64 {
        match self {
            LengthUnit::Mm => 1e-3,
            LengthUnit::Cm => 1e-2,
            LengthUnit::M => 1.0,
        }
    }
    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            LengthUnit::Mm => "mm",
            LengthUnit::Cm => "cm",
            LengthUnit::M => "m",
        }
    }
}

/// One marker (or virtual point) trajectory: metres, NaN where the marker is missing.
#[derive(Debug, Clone)]
pub struct MarkerTrack {
    pub name: String,
    pub positions: Vec<Vec3>,
}

impl MarkerTrack {
    /// Number of frames where the marker is present.
    pub fn valid_frames(&self) -> usize {
        self.positions.iter().filter(|p| crate::math::is_finite3(p)).count()
    }
}

/// All point trajectories of one recording, already in metres and in the ISB lab frame
/// once the trial is loaded.
#[derive(Debug, Clone)]
pub struct MarkerData {
    /// File the data came from.
    pub path: PathBuf,
    /// Sampling rate (Hz).
    pub rate_hz: f64,
    /// Number of frames.
    pub frames: usize,
    /// Capture frame number of row 0 (1 unless the file says otherwise).
    pub first_frame: u32,
    /// Units found in the file (the data here are always metres).
    pub source_units: LengthUnit,
    /// Physical markers.
    pub markers: Vec<MarkerTrack>,
    /// Derived points stored in the file (joint centres, segment axes, CoM, ...): kept, not used as markers.
    pub virtual_points: Vec<MarkerTrack>,
    /// Labels of vendor model outputs (angles, forces, moments, powers): recognised and left out.
    pub model_outputs: Vec<String>,
    /// Their values as stored (not markers: no unit conversion, no lab-axis mapping).
    pub outputs: Vec<ModelOutput>,
}

/// What a vendor model output holds (its C3D POINT group).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputKind {
    Angle,
    Force,
    Moment,
    Power,
    Other,
}

/// A vendor model output (e.g. Plug-in Gait's `RKneeAngles`), three components per frame
/// as stored in the file (NaN where invalid), with the unit the file declares.
#[derive(Debug, Clone)]
pub struct ModelOutput {
    pub name: String,
    pub kind: OutputKind,
    /// e.g. "deg", "Nmm", "W" (the file's POINT:*_UNITS; Plug-in Gait normalises by mass).
    pub unit: String,
    pub values: Vec<Vec3>,
}

impl MarkerData {
    /// Index of a physical marker by exact name.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.markers.iter().position(|m| m.name == name)
    }
    /// Physical marker by exact name.
    pub fn get(&self, name: &str) -> Option<&MarkerTrack> {
        self.markers.iter().find(|m| m.name == name)
    }
    /// Duration from the first to the last frame (s).
    pub fn duration_s(&self) -> f64 {
        if self.frames == 0 {
            0.0
        } else {
            (self.frames - 1) as f64 / self.rate_hz
        }
    }
    /// Time of frame `k` in seconds from the first frame.
    pub fn time(&self, k: usize) -> f64 {
        k as f64 / self.rate_hz
    }
}

/// A source of ground reactions: a force plate, or one foot's reaction already combined
/// over plates (OpenSim .mot). Stored as the wrench about a point on the walking surface,
/// so that filtering is linear and COP / free moment are derived afterwards.
#[derive(Debug, Clone)]
pub struct ForcePlate {
    /// "FP1", "ground_r", ...
    pub name: String,
    /// Sampling rate (Hz).
    pub rate_hz: f64,
    /// Time of sample 0, in seconds from the first marker frame.
    pub start_time_s: f64,
    /// Foot named by the file itself (MOT `_r_`/`_l_` columns), if any.
    pub foot: Option<Side>,
    /// Plate outline (m, lab frame), when known.
    pub corners: Option<[Vec3; 4]>,
    /// Point about which `moment` is expressed: on the walking surface (m, lab frame).
    pub origin: Vec3,
    /// Ground reaction force acting on the subject (N, lab frame).
    pub force: Vec<Vec3>,
    /// Moment of the ground reaction about `origin` (N·m, lab frame).
    pub moment: Vec<Vec3>,
    /// Plate type (C3D TYPE 1–4) or 0 for pre-reduced data.
    pub plate_type: u8,
    /// What was corrected or assumed while reading this plate.
    pub notes: Vec<String>,
}

impl ForcePlate {
    /// Number of samples.
    pub fn samples(&self) -> usize {
        self.force.len()
    }
    /// Time of sample `k` (s from the first marker frame).
    pub fn time(&self, k: usize) -> f64 {
        self.start_time_s + k as f64 / self.rate_hz
    }
}

/// The level a plate's vertical force rests at when nobody is on it (N), from its record:
/// the densest 5 N band of the samples, holding at least a fifth of them, taken as unloaded
/// when the record also holds loads — at least five samples beyond the band by more than
/// max(200 N, 2 × |level|), which a person standing still on the plate does not give — or
/// when the whole record stays within 10 N of a level under 50 N (a plate nobody stepped
/// on). None otherwise (a plate loaded all along, a static trial). A constant offset is
/// told from a load this way: the offset is where the plate sits between steps.
pub fn unloaded_level(vertical_n: &[f64]) -> Option<f64> {
    const BAND_N: f64 = 5.0;
    let mut v: Vec<f64> = vertical_n.iter().copied().filter(|x| x.is_finite()).collect();
    if v.len() < 50 {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    // Every 5 N band holding a fifth of the samples, as (count, its median).
    let mut bands = Vec::new();
    let mut j = 0usize;
    for i in 0..n {
        while j < n && v[j] <= v[i] + BAND_N {
            j += 1;
        }
        if (j - i) * 5 >= n {
            bands.push((j - i, v[i + (j - i) / 2]));
        }
    }
    // Of several resting levels (standing, then stepping off) the empty plate is the one
    // nearest zero; within it, the densest band.
    let near = bands.iter().map(|b| b.1).min_by(|a, b| a.abs().total_cmp(&b.abs()))?;
    let level = bands
        .iter()
        .filter(|b| (b.1 - near).abs() <= BAND_N)
        .max_by_key(|b| b.0)
        .map_or(near, |b| b.1);
    let beyond = (200.0f64).max(2.0 * level.abs());
    let loads = v.iter().filter(|x| (*x - level).abs() > beyond).count();
    let flat = v[n * 99 / 100] - v[n / 100] < 10.0 && level.abs() < 50.0;
    (loads >= 5 || flat).then_some(level)
}

/// Kind of gait event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    HeelStrike,
    ToeOff,
}

impl EventKind {
    /// "heel_strike" / "toe_off".
    pub fn name(self) -> &'static str {
        match self {
            EventKind::HeelStrike => "heel_strike",
            EventKind::ToeOff => "toe_off",
        }
    }
}

/// Where an event came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EventSource {
    /// Threshold crossing of the vertical force on a plate.
    Force,
    /// Stored in the file (C3D EVENT group).
    File,
    /// Estimated from marker kinematics (Zeni et al. 2008).
    Kinematic,
}

/// A gait event.
#[derive(Debug, Clone, Serialize)]
pub struct Event {
    pub foot: Side,
    pub kind: EventKind,
    /// Seconds from the first marker frame.
    pub time_s: f64,
    pub source: EventSource,
    /// Label as stored in the file (for file events).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
}

/// Subject data.
#[derive(Debug, Clone, Serialize)]
pub struct Subject {
    /// Body mass (kg); None when neither the manifest nor the file gives it.
    pub mass_kg: Option<f64>,
    /// Standing height (m).
    pub height_m: Option<f64>,
    /// Where the mass came from (a word for the check report).
    pub source: String,
    /// Measurements some marker protocols need (Plug-in Gait: leg length, knee and ankle
    /// widths, inter-ASIS distance, marker diameter).
    pub anthropometry: Anthropometry,
    /// Where every value came from, by key (`mass_kg`, `leg_length_m.right`, …): report.json
    /// `subject_sources`.
    pub sources: subject::Sources,
}

impl Subject {
    /// A subject of whom nothing is known yet.
    pub fn unknown() -> Subject {
        Subject {
            mass_kg: None,
            height_m: None,
            source: "unknown".into(),
            anthropometry: Anthropometry::default(),
            sources: Default::default(),
        }
    }
    /// The values assumed rather than given: (key, value, how).
    pub fn assumed(&self) -> Vec<(subject::Key, f64, subject::SubjectSource)> {
        subject::Key::all()
            .into_iter()
            .filter_map(|k| {
                let src = self.sources.get(&k.name()).filter(|s| s.is_assumed())?;
                Some((k, k.get(self)?, src.clone()))
            })
            .collect()
    }
}

/// A value per side: [right, left].
pub(crate) type Sides = [Option<f64>; 2];

/// Subject measurements in metres (None = not given), from the manifest's `[subject]` or
/// the C3D PROCESSING group.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Anthropometry {
    /// ASIS to medial malleolus (m), [right, left].
    pub leg_length_m: Sides,
    /// Distance between the femoral epicondyles (m), [right, left].
    pub knee_width_m: Sides,
    /// Distance between the malleoli (m), [right, left].
    pub ankle_width_m: Sides,
    /// Distance between the humeral epicondyles (m), [right, left] (Plug-in Gait's elbow).
    pub elbow_width_m: Sides,
    /// ASIS to greater trochanter along the pelvis (m), [right, left]; None = from the leg length.
    pub asis_trochanter_m: Sides,
    /// Distance between the ASIS (m); None = from the markers.
    pub inter_asis_m: Option<f64>,
    /// Marker diameter (m).
    pub marker_diameter_m: Option<f64>,
    /// The vendor's own static foot offsets stored with a capture (Plug-in Gait's PROCESSING
    /// `R/LStaticPlantFlex`, `R/LStaticRotOff`, radians), per side [plantarflexion,
    /// rotation]: reported beside gaitlab's (report.json `static_offsets`), a check of the
    /// static calibration.
    pub vendor_foot_offsets_rad: [Option<[f64; 2]>; 2],
    /// Plug-in Gait's "foot flat" static option: the foot's long axis in the static trial is
    /// taken level (heel at the toe marker's height). None = the protocol's choice.
    pub flat_foot: Option<bool>,
    /// Plug-in Gait's tibial torsion (rad), [right, left], as the subject file or C3D stores it.
    pub tibial_torsion_rad: Sides,
    /// Plug-in Gait's thigh and shank rotation offsets (rad), [right, left] (KAD-less wands).
    pub thigh_rotation_rad: Sides,
    pub shank_rotation_rad: Sides,
}

impl Anthropometry {
    /// Manifest values where given, else these.
    pub fn overridden_by(self, o: &Anthropometry) -> Anthropometry {
        let side = |a: Sides, b: Sides| [b[0].or(a[0]), b[1].or(a[1])];
        Anthropometry {
            leg_length_m: side(self.leg_length_m, o.leg_length_m),
            knee_width_m: side(self.knee_width_m, o.knee_width_m),
            ankle_width_m: side(self.ankle_width_m, o.ankle_width_m),
            elbow_width_m: side(self.elbow_width_m, o.elbow_width_m),
            asis_trochanter_m: side(self.asis_trochanter_m, o.asis_trochanter_m),
            inter_asis_m: o.inter_asis_m.or(self.inter_asis_m),
            marker_diameter_m: o.marker_diameter_m.or(self.marker_diameter_m),
            flat_foot: o.flat_foot.or(self.flat_foot),
            tibial_torsion_rad: side(self.tibial_torsion_rad, o.tibial_torsion_rad),
            thigh_rotation_rad: side(self.thigh_rotation_rad, o.thigh_rotation_rad),
            shank_rotation_rad: side(self.shank_rotation_rad, o.shank_rotation_rad),
            vendor_foot_offsets_rad: [
                o.vendor_foot_offsets_rad[0].or(self.vendor_foot_offsets_rad[0]),
                o.vendor_foot_offsets_rad[1].or(self.vendor_foot_offsets_rad[1]),
            ],
        }
    }
}

/// An EMG recording: channels in volts from `start_time_s` (s from the first marker
/// frame), and the manifest's channel → muscles mapping (names not listed map by default).
#[derive(Debug, Clone)]
pub struct EmgRecording {
    pub path: PathBuf,
    pub start_time_s: f64,
    pub channels: Vec<anc::AnalogChannel>,
    pub mapping: std::collections::BTreeMap<String, Vec<String>>,
    /// MVC recordings (path, channels) to normalise to; empty: the trial's own peak.
    pub mvc: Vec<(PathBuf, Vec<anc::AnalogChannel>)>,
    /// Named by a manifest's `[emg]` (false: a bare C3D's voltage channels, used when any maps).
    pub declared: bool,
}

pub use crate::settings::{CycleLabel, CycleRequest, CycleSide, OnsetMethod};

impl From<CycleSide> for Side {
    fn from(s: CycleSide) -> Side {
        match s {
            CycleSide::Right => Side::Right,
            CycleSide::Left => Side::Left,
        }
    }
}

/// Why a trial without markers cannot be analysed: an analog-only recording, named with
/// what it holds.
pub fn no_markers_message(trial: &Trial) -> String {
    let emg = trial.emg.as_ref().map_or(0, |e| e.channels.len());
    format!(
        "{}: no markers to analyse — an analog-only recording ({} frames at {} Hz{}); `gaitlab check` describes its channels and the TUI's EMG view shows them",
        trial.markers.path.display(),
        trial.markers.frames,
        trial.markers.rate_hz,
        if emg > 0 {
            format!(", {emg} channel(s) in volts")
        } else {
            String::new()
        }
    )
}

/// A loaded trial: everything `check` and `run` need, in SI units and the ISB lab frame.
#[derive(Debug, Clone)]
pub struct Trial {
    /// Trial name (manifest `name`, or the file stem).
    pub name: String,
    /// Manifest or data file this trial was opened from.
    pub source: PathBuf,
    pub subject: Subject,
    pub markers: MarkerData,
    /// Static (calibration) trial, if any.
    pub static_markers: Option<MarkerData>,
    /// Ground-reaction sources; empty when the trial has no force data.
    pub plates: Vec<ForcePlate>,
    /// EMG recording named by the manifest's `[emg]`.
    pub emg: Option<EmgRecording>,
    /// Path of the force file, when separate from the marker file.
    pub forces_path: Option<PathBuf>,
    /// Events stored in the files.
    pub file_events: Vec<Event>,
    /// The lab axes and how they were found.
    pub lab: LabAxes,
    /// Marker protocol: named by the manifest (a path resolved beside it), or chosen by
    /// the markers when the trial is opened (`session::open`).
    pub protocol: Option<String>,
    /// Subjects the capture names (C3D SUBJECTS:NAMES or label prefixes), the analysed one
    /// first.
    pub subject_names: Vec<String>,
    /// The manifest's settings (`[settings]`, `[cycle]`, `[emg]` processing keys): the
    /// layer above the defaults.
    pub settings: crate::settings::Layer,
    /// Things noticed while reading.
    pub warnings: Vec<String>,
}

impl Trial {
    /// Every file the trial was read from (manifest, markers, static, forces, EMG, MVC),
    /// each once: what a result depends on besides the settings.
    pub fn input_files(&self) -> Vec<PathBuf> {
        let mut out = vec![self.source.clone(), self.markers.path.clone()];
        out.extend(self.static_markers.as_ref().map(|m| m.path.clone()));
        out.extend(self.forces_path.clone());
        // A protocol file (not a shipped name) is an input too.
        out.extend(
            self.protocol
                .as_ref()
                .filter(|p| p.ends_with(".toml") || p.contains('/'))
                .map(PathBuf::from),
        );
        if let Some(e) = &self.emg {
            out.push(e.path.clone());
            out.extend(e.mvc.iter().map(|(p, _)| p.clone()));
        }
        let mut seen = std::collections::BTreeSet::new();
        out.retain(|p| !p.as_os_str().is_empty() && seen.insert(p.clone()));
        out
    }
}

#[cfg(test)]
mod unloaded_level_tests {
    use super::unloaded_level;

    /// Steps of 700 N on a plate that rests at `offset` between them.
    fn walk(offset: f64) -> Vec<f64> {
        (0..3000)
            .map(|k| {
                let ph = (k % 1000) as f64 / 1000.0;
                let load = if ph < 0.6 {
                    700.0 * (std::f64::consts::PI * ph / 0.6).sin()
                } else {
                    0.0
                };
                offset - load + 0.5 * ((k * 7919) % 13) as f64 / 13.0
            })
            .collect()
    }

    #[test]
    fn an_offset_is_the_level_between_steps_of_either_sign() {
        for off in [0.0, 150.0, -150.0, 8.0] {
            let l = unloaded_level(&walk(off)).unwrap();
            assert!((l - off).abs() < 3.0, "offset {off}: level {l}");
        }
    }

    #[test]
    fn a_subject_standing_throughout_is_not_an_offset() {
        let standing: Vec<f64> = (0..2000).map(|k| -700.0 + 3.0 * (k as f64 * 0.01).sin()).collect();
        assert_eq!(unloaded_level(&standing), None);
        // A plate nobody stepped on rests at its (small) offset.
        let idle: Vec<f64> = (0..2000).map(|k| 12.0 + 0.5 * (k as f64 * 0.3).sin()).collect();
        assert!((unloaded_level(&idle).unwrap() - 12.0).abs() < 1.0);
        // Standing, then stepping off: the level is the empty plate's, not the standing load.
        let off: Vec<f64> = (0..2000).map(|k| if k < 1200 { -700.0 } else { 0.3 }).collect();
        assert!(unloaded_level(&off).unwrap().abs() < 1.0);
    }
}
