//! Marker protocols (data/protocols/*.toml): how each landmark is obtained from markers,
//! how each segment frame is built (ISB-like recipes), which joint centre is which
//! landmark, and which segments have no markers and are locked to their parent.
//! [`measure`] applies a protocol to filtered marker data.

pub mod cluster;
pub mod estimate;
pub mod functional;
pub mod generate;
pub mod landmark;
pub mod measurement;
pub mod recipes;

use crate::context::Stage;
use crate::error::{Error, Result};
use crate::math::{Mat3, Vec3, nan3};
use crate::model::ModelTables;
use crate::warning::{Code, Warning};
pub use landmark::Landmark;
use serde::Deserialize;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};

/// A protocol file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProtocolFile {
    pub name: String,
    pub description: Option<String>,
    /// Canonical marker name → other names it may have in a file.
    #[serde(default)]
    pub aliases: BTreeMap<String, Vec<String>>,
    #[serde(default)]
    pub landmarks: BTreeMap<String, LandmarkSpec>,
    pub segments: BTreeMap<String, SegmentSpec>,
    /// Joint key → landmark giving its centre.
    #[serde(default)]
    pub joints: BTreeMap<String, String>,
    /// Marker → body it moves with (for the marker error of the consistent model).
    #[serde(default)]
    pub markers: BTreeMap<String, String>,
    /// Foot markers used to assign plates to feet.
    pub feet: Option<FeetSpec>,
    /// Kinematic corrections this marker set is not meant for.
    #[serde(default)]
    pub kinematics: ProtocolKinematics,
    /// Markers the set may lack (arms, head, trunk of a full-body set): not needed to match
    /// the protocol, and when absent their segments move with their parents (reported).
    #[serde(default)]
    pub optional_markers: Vec<String>,
    /// Suffixes of the vendor model outputs computed by this protocol's method, preferred
    /// in order to the plain Plug-in Gait names (e.g. `["_CGM_2.4"]`: `RHipAngles_CGM_2.4`
    /// before `RHipAngles`); an output that is absent or all NaN falls back to the next.
    #[serde(default)]
    pub vendor_output_suffixes: Vec<String>,
}

/// `[kinematics]` of a protocol: a marker set that defines its joint axes by its own method
/// (Plug-in Gait's wands and widths) turns gaitlab's corrections off, so that its angles
/// mean what that method's users expect. Both default to allowed.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(deny_unknown_fields, default)]
pub struct ProtocolKinematics {
    /// Allow the DynaKAD knee-axis correction.
    pub knee_axis_correction: bool,
    /// Allow the static trial's pose as the neutral posture of knees and ankles.
    pub static_alignment: bool,
    /// Turn the chord function's knee and ankle centres by the subject's wand rotation
    /// offsets (Plug-in Gait's `ThighRotation`, `ShankRotation`): Plug-in Gait / CGM1 sets
    /// only. Default off (CGM2.x computes its offsets for its own cluster method).
    pub wand_rotation_offsets: bool,
}

impl Default for ProtocolKinematics {
    fn default() -> Self {
        ProtocolKinematics {
            knee_axis_correction: true,
            static_alignment: true,
            wand_rotation_offsets: false,
        }
    }
}

/// `[feet]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeetSpec {
    pub right: Vec<String>,
    pub left: Vec<String>,
}

/// One landmark recipe (exactly one of the kinds).
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct LandmarkSpec {
    /// Mean of two or more points.
    pub midpoint: Option<Vec<String>>,
    /// Another name for one marker.
    pub marker: Option<String>,
    /// Predictive hip joint centre: "harrington", "bell" or "davis" (Plug-in Gait: from the
    /// subject's leg length, inter-ASIS distance and marker diameter).
    pub hip: Option<String>,
    /// Plug-in Gait chord function: the joint centre lies `joint_width`/2 + the marker radius
    /// from this (lateral) marker, in the plane of `proximal`, the marker and `plane` (the
    /// wand), with the segment axis from `proximal` perpendicular to the marker offset.
    pub chord: Option<String>,
    /// The proximal joint centre of the chord function.
    pub proximal: Option<String>,
    /// The wand marker that, with the proximal centre and the marker, spans the plane.
    pub plane: Option<String>,
    /// Chord: the centre on the plane point's side of the line proximal–marker (the elbow,
    /// whose plane point is the wrist centre, medial of it) instead of the opposite side
    /// (a lateral wand). Default false.
    #[serde(default)]
    pub toward_plane: bool,
    /// Which subject width the chord function uses: "knee", "ankle" or "elbow".
    pub joint_width: Option<String>,
    pub side: Option<String>,
    /// [right ASIS, left ASIS].
    pub asis: Option<[String; 2]>,
    /// [right PSIS, left PSIS] or [sacrum].
    pub psis: Option<Vec<String>>,
    /// Glenohumeral centre below this acromioclavicular marker.
    pub glenohumeral: Option<String>,
    /// Two points whose distance scales the GH offset.
    pub width: Option<[String; 2]>,
    /// Segment whose frame an offset is expressed in.
    pub segment: Option<String>,
    /// GH offset ratio k (GH = AC − k·width·η).
    pub ratio: Option<f64>,
    /// Offset (m) in `segment`'s frame from `from`.
    pub offset: Option<[f64; 3]>,
    pub from: Option<String>,
    /// Technical cluster (≥ 3 markers on one segment) carrying a landmark calibrated on the static trial.
    pub cluster: Option<Vec<String>>,
    /// The landmark's definition in the static trial (a marker or landmark name there).
    #[serde(rename = "static")]
    pub static_def: Option<String>,
    /// [a, b, c]: the point `distance` from a along the normal (b − a) × (c − a) of the
    /// plane of three points (Plug-in Gait's virtual elbow wand).
    pub normal: Option<[String; 3]>,
    /// Distance (m) of a `normal` point from its first point; of an `axis` point from its
    /// hinge centre; of an `ahead` point from `from`.
    pub distance: Option<f64>,
    /// A landmark found from the motion of clusters over the walk (see [`functional`]):
    /// "ball" (centre of rotation), "hinge" (knee/ankle centre on the functional axis),
    /// "axis" (a point on that axis), "ahead" (a forward point for a frame).
    pub functional: Option<String>,
    /// The clusters of a functional landmark: [proximal, distal] for a joint, [carrier] for
    /// `ahead`.
    pub clusters: Option<Vec<Vec<String>>>,
    /// Hinge/axis: the proximal joint centre whose nearest point on the axis is the centre.
    pub toward: Option<String>,
    /// Hinge/axis: [a, b] whose difference b − a points to the subject's right (orients the axis).
    pub right_from: Option<[String; 2]>,
    /// Ahead: calibrate on the carrier's slowest quarter of frames (a foot flat on the ground).
    #[serde(default)]
    pub stance: bool,
    /// Ahead: forward square to this line [a, b] (a joint axis), level, instead of along the walk.
    pub square_to: Option<[String; 2]>,
    /// Ball: the other hip centre on the same carrier; the two are set apart by the reference
    /// model's hip width for their height (gait does not place them mediolaterally).
    pub pair: Option<String>,
}

/// One segment's entry.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SegmentSpec {
    pub frame: Option<FrameSpec>,
    /// No markers: zero motion relative to the parent.
    #[serde(default)]
    pub locked: bool,
    /// Two landmarks whose mean distance is the segment's measured length.
    pub length: Option<[String; 2]>,
    /// That distance on the reference (50th-percentile) model; default Table 3.1's length.
    pub reference_length_m: Option<f64>,
    /// Anatomical frame built on the static trial (Plug-in Gait's heel–toe foot); `frame`
    /// is then the tracking frame, and in the walking trial the segment is `frame` turned
    /// by the static offset between the two (the foot's plantarflexion and rotation
    /// offsets). Without a static trial, this recipe on the walking trial when its markers
    /// are there, else `frame` uncorrected (both warned).
    pub static_frame: Option<FrameSpec>,
}

/// A frame recipe (exactly one construction).
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct FrameSpec {
    /// [proximal, distal]: η = unit(proximal − distal).
    pub long_y: Option<[String; 2]>,
    /// [back, front]: ξ = unit(front − back).
    pub long_x: Option<[String; 2]>,
    /// [a, b]: ζ hint = b − a, pointing to the subject's right.
    pub right: Option<[String; 2]>,
    /// [a, b]: ξ hint = b − a, pointing forward (ζ = ξ × η; Plug-in Gait's humerus, whose
    /// front is the forearm).
    pub front: Option<[String; 2]>,
    /// Use ζ of another segment as the hint.
    pub right_axis_of: Option<String>,
    /// long_x / long_y: the long axis made level (its vertical component removed) —
    /// Plug-in Gait's "foot flat" for a static foot frame; `[subject] flat_foot` overrides.
    #[serde(default)]
    pub level: bool,
    pub pelvis: Option<PelvisFrameSpec>,
    pub thorax: Option<ThoraxFrameSpec>,
}

/// Pelvis frame: ζ from the ASIS, ξ toward the ASIS midpoint from the PSIS (or sacrum).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PelvisFrameSpec {
    pub asis: [String; 2],
    pub psis: Vec<String>,
}

/// Thorax frame: η = mid(top) − mid(bottom), ζ = (top[0] − top[1]) × η.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThoraxFrameSpec {
    /// [anterior, posterior] at the top (e.g. IJ, C7).
    pub top: [String; 2],
    /// [anterior, posterior] at the bottom (e.g. belly button / PX, T12 / T8).
    pub bottom: [String; 2],
}

/// A loaded and checked protocol.
#[derive(Debug, Clone)]
pub struct Protocol {
    pub file: ProtocolFile,
    pub path: PathBuf,
    /// The file's landmark recipes, checked.
    pub landmarks: BTreeMap<String, Landmark>,
    /// Evaluation order of landmarks and frames.
    order: Vec<Node>,
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum Node {
    Landmark(String),
    Frame(String),
}

impl Protocol {
    /// Load a protocol by name (data/protocols/NAME.toml) or path.
    pub fn load(name_or_path: &str, tables: &ModelTables) -> Result<Protocol> {
        let (path, text) = if name_or_path.ends_with(".toml") || name_or_path.contains('/') {
            let p = PathBuf::from(name_or_path);
            let t = crate::io::read_text_limited(&p, crate::io::MAX_TEXT_BYTES)?;
            (p, t)
        } else {
            tables
                .files
                .read(&format!("protocols/{name_or_path}.toml"))
                .map_err(|_| {
                    Error::Trial(format!(
                        "unknown marker protocol '{name_or_path}' (shipped: {}; or give a path to a .toml)",
                        tables.files.protocol_names().join(", ")
                    ))
                })?
        };
        Protocol::parse(&path, &text, tables)
    }

    /// Parse and check protocol text.
    pub fn parse(path: &Path, text: &str, tables: &ModelTables) -> Result<Protocol> {
        let file: ProtocolFile = toml::from_str(text).map_err(|e| {
            let at = e.span().map(|s| {
                let before = &text[..s.start.min(text.len())];
                format!("line {}", before.matches('\n').count() + 1)
            });
            Error::format(path, at.unwrap_or_default(), e.message().trim().replace('\n', " "))
        })?;
        let err = |key: String, msg: String| Error::format(path, format!("key {key}"), msg);
        for seg in file.segments.keys() {
            if tables.segment(seg).is_none() {
                return Err(err(
                    format!("segments.{seg}"),
                    format!(
                        "'{seg}' is not a model segment ({})",
                        tables
                            .segments
                            .iter()
                            .map(|s| s.key.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        }
        for j in file.joints.keys() {
            if tables.joint(j).is_none() {
                return Err(err(format!("joints.{j}"), format!("'{j}' is not a model joint")));
            }
        }
        for (m, b) in &file.markers {
            if tables.segment(b).is_none() {
                return Err(err(format!("markers.{m}"), format!("'{b}' is not a model segment")));
            }
        }
        let mut landmarks = BTreeMap::new();
        for (name, l) in &file.landmarks {
            let typed = Landmark::from_spec(l, tables).map_err(|m| err(format!("landmarks.{name}"), m))?;
            landmarks.insert(name.clone(), typed);
        }
        for m in &file.optional_markers {
            if !file.markers.contains_key(m) {
                return Err(err(
                    "optional_markers".into(),
                    format!("'{m}' is not in [markers] (an optional marker is one of the set's markers)"),
                ));
            }
        }
        for (seg, s) in &file.segments {
            if let Some(f) = &s.static_frame {
                recipes::check_frame(f).map_err(|m| err(format!("segments.{seg}.static_frame"), m))?;
                if s.frame.is_none() {
                    return Err(err(
                        format!("segments.{seg}.static_frame"),
                        "needs the tracking frame (frame = …) it offsets".into(),
                    ));
                }
            }
            if let Some(f) = &s.frame {
                recipes::check_frame(f).map_err(|m| err(format!("segments.{seg}.frame"), m))?;
            } else if !s.locked {
                return Err(err(
                    format!("segments.{seg}"),
                    "needs a frame recipe or locked = true".into(),
                ));
            }
        }
        let order = topological_order(&file, &landmarks).map_err(|m| err("landmarks".into(), m))?;
        Ok(Protocol {
            file,
            path: path.to_path_buf(),
            landmarks,
            order,
        })
    }

    /// The names a protocol marker may have in a file: its own, then its aliases.
    pub fn names_for<'a>(&'a self, marker: &'a str) -> impl Iterator<Item = &'a str> {
        std::iter::once(marker).chain(self.file.aliases.get(marker).into_iter().flatten().map(String::as_str))
    }

    /// Markers recorded only in the static trial (the `static` definitions of cluster landmarks).
    pub fn static_markers(&self) -> Vec<String> {
        let mut out: Vec<String> = self
            .landmarks
            .values()
            .filter_map(|l| l.static_def().map(str::to_string))
            .filter(|n| !self.landmarks.contains_key(n))
            .collect();
        out.sort();
        out.dedup();
        out
    }

    /// The markers of the protocol's `[markers]` table a walk must hold (not the static-only
    /// nor the optional ones) that `has` does not find under their name or an alias.
    pub fn missing_from(&self, has: impl Fn(&str) -> bool) -> (usize, Vec<String>) {
        let static_only = self.static_markers();
        let needed: Vec<&String> = self
            .file
            .markers
            .keys()
            .filter(|m| !static_only.contains(m) && !self.file.optional_markers.contains(m))
            .collect();
        let missing = needed
            .iter()
            .filter(|m| !self.names_for(m).any(&has))
            .map(|m| (*m).clone())
            .collect();
        (needed.len(), missing)
    }

    /// True when some landmark needs a static calibration.
    pub fn uses_clusters(&self) -> bool {
        self.landmarks.values().any(|l| matches!(l, Landmark::Cluster { .. }))
    }

    /// True when some landmark is found from the motion of clusters (calibrated on the walk).
    pub fn uses_functional(&self) -> bool {
        self.landmarks.values().any(|l| matches!(l, Landmark::Functional(_)))
    }

    /// True when some segment is offset to an anatomical frame built on the static trial.
    pub fn uses_static_frames(&self) -> bool {
        self.file.segments.values().any(|s| s.static_frame.is_some())
    }

    /// Marker names the protocol reads in the dynamic trial (canonical names), in a stable order.
    pub fn required_markers(&self) -> Vec<String> {
        let mut out = Vec::new();
        let mut seen = HashSet::new();
        for n in &self.order {
            let deps = match n {
                Node::Landmark(l) => self.landmarks.get(l).map(Landmark::deps).unwrap_or_default(),
                Node::Frame(s) => self.file.segments[s]
                    .frame
                    .as_ref()
                    .map(recipes::frame_deps)
                    .unwrap_or_default(),
            };
            for d in deps.points {
                if !self.landmarks.contains_key(&d) && seen.insert(d.clone()) {
                    out.push(d);
                }
            }
        }
        for m in self.file.markers.keys() {
            if seen.insert(m.clone()) {
                out.push(m.clone());
            }
        }
        out
    }
}

fn topological_order(
    file: &ProtocolFile,
    landmarks: &BTreeMap<String, Landmark>,
) -> std::result::Result<Vec<Node>, String> {
    let mut deps: HashMap<Node, Vec<Node>> = HashMap::new();
    for (name, l) in landmarks {
        let d = l.deps();
        let mut v: Vec<Node> = d
            .points
            .iter()
            .filter(|p| landmarks.contains_key(*p))
            .map(|p| Node::Landmark(p.clone()))
            .collect();
        v.extend(d.segments.iter().map(|s| Node::Frame(s.clone())));
        // A cluster landmark whose static definition is another landmark (evaluated on the
        // static trial) comes after it.
        if let Some(sd) = l.static_def()
            && landmarks.contains_key(sd)
        {
            v.push(Node::Landmark(sd.to_string()));
        }
        deps.insert(Node::Landmark(name.clone()), v);
    }
    for (seg, s) in &file.segments {
        let mut v = Vec::new();
        for f in [&s.frame, &s.static_frame].into_iter().flatten() {
            let d = recipes::frame_deps(f);
            v.extend(
                d.points
                    .iter()
                    .filter(|p| landmarks.contains_key(*p))
                    .map(|p| Node::Landmark(p.clone())),
            );
            v.extend(d.segments.iter().map(|s| Node::Frame(s.clone())));
        }
        deps.insert(Node::Frame(seg.clone()), v);
    }
    let mut order = Vec::new();
    let mut state: HashMap<Node, u8> = HashMap::new();
    fn visit(
        n: &Node,
        deps: &HashMap<Node, Vec<Node>>,
        state: &mut HashMap<Node, u8>,
        order: &mut Vec<Node>,
    ) -> std::result::Result<(), String> {
        match state.get(n) {
            Some(2) => return Ok(()),
            Some(1) => return Err(format!("{n:?} depends on itself")),
            _ => {}
        }
        state.insert(n.clone(), 1);
        for d in deps.get(n).into_iter().flatten() {
            if !deps.contains_key(d) {
                if let Node::Frame(s) = d {
                    return Err(format!("{n:?} uses segment '{s}', which has no entry"));
                }
                continue;
            }
            visit(d, deps, state, order)?;
        }
        state.insert(n.clone(), 2);
        order.push(n.clone());
        Ok(())
    }
    let mut keys: Vec<&Node> = deps.keys().collect();
    keys.sort_by_key(|n| format!("{n:?}"));
    for n in keys {
        visit(n, &deps, &mut state, &mut order)?;
    }
    Ok(order)
}

/// Landmarks, frames and joint centres measured from markers, per frame.
#[derive(Debug, Clone)]
pub struct Measured {
    pub frames: usize,
    /// Per landmark: positions (m), NaN where unavailable.
    pub landmarks: BTreeMap<String, Vec<Vec3>>,
    /// Per model segment: orientation per frame (NaN matrix where unavailable); None = locked.
    pub segment_frames: Vec<Option<Vec<Mat3>>>,
    /// Per model joint: measured centre per frame, when the protocol defines it.
    pub joint_centres: Vec<Option<Vec<Vec3>>>,
    /// Canonical marker name → name found in the trial.
    pub resolved_markers: BTreeMap<String, String>,
    /// Markers the protocol reads that the trial lacks.
    pub missing_markers: Vec<String>,
    /// Segments locked to their parent (by the protocol, or because their markers are missing).
    pub locked: Vec<String>,
    pub warnings: Vec<Warning>,
    /// Segments with a `static_frame`: R with anatomical = tracking · R — measured (static
    /// mode: mean over the frames, made a rotation) or applied (walking trial).
    pub frame_offsets: BTreeMap<String, Mat3>,
}

/// Look-up of marker tracks by the names of a recording.
pub(crate) type Tracks<'a> = HashMap<&'a str, &'a [Vec3]>;

impl Measured {
    /// A landmark or marker track by name.
    pub fn point(&self, name: &str) -> Option<&Vec<Vec3>> {
        self.landmarks.get(name)
    }
    /// Marker tracks alone, as a measurement (no frames or centres): for tests.
    #[cfg(test)]
    pub(crate) fn of_tracks(frames: usize, landmarks: BTreeMap<String, Vec<Vec3>>) -> Measured {
        Measured {
            frames,
            landmarks,
            segment_frames: Vec::new(),
            joint_centres: Vec::new(),
            resolved_markers: BTreeMap::new(),
            missing_markers: Vec::new(),
            locked: Vec::new(),
            warnings: Vec::new(),
            frame_offsets: BTreeMap::new(),
        }
    }
}

/// Calibration of cluster landmarks from a static trial (see [`cluster`]).
pub type Calibration = cluster::StaticCalibration;

/// Calibrate the cluster landmarks on a static trial measured in static mode
/// (`measure(.., None)`): mean cluster-marker positions and mean landmark position.
pub(crate) fn calibrate_clusters(p: &Protocol, static_measured: &Measured) -> (Calibration, Vec<Warning>) {
    let mut cal = Calibration::new();
    let mut warnings = Vec::new();
    let mean = |v: &Vec<Vec3>| -> Vec3 {
        let (s, n) = v
            .iter()
            .filter(|x| crate::math::is_finite3(x))
            .fold((Vec3::zeros(), 0usize), |(s, n), x| (s + x, n + 1));
        if n == 0 { nan3() } else { s / n as f64 }
    };
    for (name, l) in &p.file.landmarks {
        let Some(cluster) = &l.cluster else { continue };
        let Some(track) = static_measured.point(name) else {
            continue;
        };
        let landmark = mean(track);
        if !crate::math::is_finite3(&landmark) {
            warnings.push(Warning::new(
                Stage::Protocol,
                Code::ClusterLandmark,
                format!(
                    "{name}: '{}' is not in the static trial; landmark not calibrated",
                    l.static_def.as_deref().unwrap_or("?")
                ),
            ));
            continue;
        }
        let reference: Vec<Vec3> = cluster
            .iter()
            .map(|c| static_measured.point(c).map(&mean).unwrap_or_else(nan3))
            .collect();
        let present = reference.iter().filter(|r| crate::math::is_finite3(r)).count();
        if present < 3 {
            warnings.push(Warning::new(
                Stage::Protocol,
                Code::ClusterLandmark,
                format!(
                    "{name}: only {present} of its cluster markers are in the static trial; landmark not calibrated"
                ),
            ));
            continue;
        }
        cal.insert(name.clone(), cluster::ClusterLandmark { reference, landmark });
    }
    cal.frame_offsets = static_measured.frame_offsets.clone();
    (cal, warnings)
}

/// A foot's static offset (tracking → anatomical frame) as Plug-in Gait states it:
/// [plantarflexion, rotation] in radians — the anatomical long axis' elevation above the
/// ankle–toe line and its turn about the tracking frame's η (positive turning the long
/// axis toward −ζ on the right foot, +ζ on the left: the sides mirrored, as Vicon stores
/// R/LStaticRotOff — checked against its values for the full-body sample).
pub fn foot_offset_angles(r: &Mat3, right: bool) -> [f64; 2] {
    let x = r.column(0);
    let yaw = (-x[2]).atan2(x[0]);
    [x[1].clamp(-1.0, 1.0).asin(), if right { yaw } else { -yaw }]
}

/// The rotation of [`foot_offset_angles`] (its inverse).
#[cfg(test)]
pub(crate) fn foot_offset_rotation(angles: [f64; 2], right: bool) -> Mat3 {
    let (pitch, yaw) = (angles[0], if right { angles[1] } else { -angles[1] });
    let rz = nalgebra::Rotation3::from_axis_angle(&Vec3::z_axis(), pitch);
    let ry = nalgebra::Rotation3::from_axis_angle(&Vec3::y_axis(), yaw);
    (ry * rz).into_inner()
}

/// Calibrate the cluster landmarks on a walking trial when there is no static trial
/// (`measured` is that trial measured in static mode, each cluster landmark at its static
/// definition frame by frame): per landmark, the frames where it and all its cluster
/// markers exist are brought onto one reference pose by least-squares rigid fits and
/// averaged (two Procrustes passes), so the wand wobble of single frames averages out.
/// Landmarks whose definition is not in the walking trial (static-only markers) stay
/// uncalibrated, with a warning.
pub(crate) fn calibrate_clusters_on_motion(p: &Protocol, measured: &Measured) -> (Calibration, Vec<Warning>, usize) {
    const MIN_FRAMES: usize = 10;
    let mut cal = Calibration::new();
    let mut warnings = Vec::new();
    let mut used_frames = 0;
    for (name, l) in &p.file.landmarks {
        let Some(cluster) = &l.cluster else { continue };
        let landmark = measured.point(name);
        let markers: Vec<Option<&Vec<Vec3>>> = cluster.iter().map(|c| measured.point(c)).collect();
        let (Some(landmark), true) = (landmark, markers.iter().all(Option::is_some)) else {
            warnings.push(Warning::new(
                Stage::Protocol,
                Code::ClusterLandmark,
                format!(
                    "{name}: its definition or cluster markers are not in the walking trial; landmark not calibrated"
                ),
            ));
            continue;
        };
        let markers: Vec<&Vec<Vec3>> = markers.into_iter().flatten().collect();
        let complete: Vec<usize> = (0..measured.frames)
            .filter(|&k| {
                landmark.get(k).is_some_and(crate::math::is_finite3)
                    && markers.iter().all(|m| m.get(k).is_some_and(crate::math::is_finite3))
            })
            .collect();
        if complete.len() < MIN_FRAMES {
            warnings.push(Warning::new(
                Stage::Protocol,
                Code::ClusterLandmark,
                format!(
                    "{name}: only {} frame(s) of the walking trial have it and all its cluster markers (need {MIN_FRAMES}); landmark not calibrated",
                    complete.len()
                ),
            ));
            continue;
        }
        used_frames = used_frames.max(complete.len());
        let mut reference: Vec<Vec3> = markers.iter().map(|m| m[complete[0]]).collect();
        let mut point = landmark[complete[0]];
        for _pass in 0..2 {
            let mut sum = vec![Vec3::zeros(); markers.len()];
            let mut sum_point = Vec3::zeros();
            let mut n = 0usize;
            for &k in &complete {
                let here: Vec<Vec3> = markers.iter().map(|m| m[k]).collect();
                let Some((rot, t)) = cluster::kabsch(&here, &reference) else {
                    continue;
                };
                for (s, h) in sum.iter_mut().zip(&here) {
                    *s += rot * h + t;
                }
                sum_point += rot * landmark[k] + t;
                n += 1;
            }
            if n == 0 {
                break;
            }
            reference = sum.iter().map(|s| s / n as f64).collect();
            point = sum_point / n as f64;
        }
        cal.insert(
            name.clone(),
            cluster::ClusterLandmark {
                reference,
                landmark: point,
            },
        );
    }
    (cal, warnings, used_frames)
}

/// Apply a protocol to marker tracks (already filtered, m, ISB frame).
// Segment keys and frame recipes were checked when the protocol loaded (Protocol::load).
#[allow(clippy::expect_used)]
pub fn measure(
    p: &Protocol,
    tables: &ModelTables,
    tracks: &Tracks,
    frames: usize,
    calibration: Option<&Calibration>,
    subject: &crate::trial::Anthropometry,
) -> Result<Measured> {
    let file = &p.file;
    // Static-only markers: needed (and reported missing) in the static trial only.
    let static_mode = calibration.is_none();
    let (mut points, resolved, missing) = read_markers(p, tracks, frames, static_mode);
    check_measurements(p, subject)?;
    let mut own = *subject;
    if !file.kinematics.wand_rotation_offsets {
        own.thigh_rotation_rad = [None, None];
        own.shank_rotation_rad = [None, None];
    }
    let subject = &own;
    let mut seg_frames: Vec<Option<Vec<Mat3>>> = vec![None; tables.segments.len()];
    let mut locked = Vec::new();
    let mut warnings = Vec::new();
    let mut frame_offsets = BTreeMap::new();
    for node in &p.order {
        match node {
            Node::Landmark(name) => {
                let Some(l) = p.landmarks.get(name) else { continue };
                let v = l
                    .eval(name, &points, &seg_frames, frames, calibration, subject, &mut warnings)
                    .map_err(|e| Error::Trial(format!("protocol {}: {e}", file.name)))?;
                points.insert(name.clone(), v);
            }
            Node::Frame(seg) => {
                // Segments and their frame recipes were checked when the protocol loaded.
                let (Some(si), Some(spec)) = (tables.segment(seg), file.segments.get(seg)) else {
                    continue;
                };
                let Some(tracking) = spec.frame.as_ref().filter(|_| !spec.locked) else {
                    locked.push(seg.clone());
                    continue;
                };
                let inputs = FrameInputs {
                    points: &points,
                    seg_frames: &seg_frames,
                    tables,
                    frames,
                };
                let f = inputs.segment_frame(
                    seg,
                    tracking,
                    spec.static_frame.as_ref(),
                    calibration,
                    subject,
                    &mut frame_offsets,
                    &mut warnings,
                );
                if f.iter().any(|m| m[(0, 0)].is_finite()) {
                    seg_frames[si] = Some(f);
                } else {
                    locked.push(seg.clone());
                    warnings.push(Warning::new(
                        Stage::Protocol,
                        Code::SegmentLocked,
                        format!("segment {seg}: its markers are missing; locked to its parent"),
                    ));
                }
            }
        }
    }
    // Segments the protocol does not mention are locked too.
    for s in &tables.segments {
        if s.key != tables.segments[tables.base].key && !file.segments.contains_key(&s.key) && !locked.contains(&s.key)
        {
            locked.push(s.key.clone());
        }
    }
    let joint_centres = tables
        .joints
        .iter()
        .map(|j| {
            file.joints
                .get(&j.key)
                .and_then(|l| points.get(l).cloned())
                .filter(|v| v.iter().any(crate::math::is_finite3))
        })
        .collect();
    if !static_mode {
        let required = p.required_markers();
        for s in p.static_markers() {
            if !required.contains(&s) {
                points.remove(&s);
            }
        }
    }
    let landmarks = points.into_iter().collect();
    Ok(Measured {
        frames,
        landmarks,
        segment_frames: seg_frames,
        joint_centres,
        resolved_markers: resolved,
        missing_markers: missing,
        locked,
        warnings,
        frame_offsets,
    })
}

/// The protocol's markers found in `tracks` (under their names or aliases): the points, the
/// name each was found under, and the required ones missing (NaN tracks).
#[allow(clippy::type_complexity)]
fn read_markers(
    p: &Protocol,
    tracks: &Tracks,
    frames: usize,
    static_mode: bool,
) -> (HashMap<String, Vec<Vec3>>, BTreeMap<String, String>, Vec<String>) {
    let mut resolved = BTreeMap::new();
    let mut missing = Vec::new();
    let mut points: HashMap<String, Vec<Vec3>> = HashMap::new();
    let required_dynamic = p.required_markers();
    for m in p.static_markers() {
        if !static_mode && required_dynamic.contains(&m) {
            continue; // read below with the dynamic markers
        }
        match p.names_for(&m).find(|c| tracks.contains_key(c)) {
            Some(found) => {
                points.insert(m.clone(), tracks[found].to_vec());
                resolved.insert(m.clone(), found.to_string());
            }
            None if static_mode && p.uses_clusters() => missing.push(m.clone()),
            None => {}
        }
    }
    for m in required_dynamic {
        match p.names_for(&m).find(|c| tracks.contains_key(c)) {
            Some(found) => {
                points.insert(m.clone(), tracks[found].to_vec());
                resolved.insert(m.clone(), found.to_string());
            }
            None => {
                if !p.file.optional_markers.contains(&m) {
                    missing.push(m.clone());
                }
                points.insert(m.clone(), vec![nan3(); frames]);
            }
        }
    }
    (points, resolved, missing)
}

/// Every subject measurement the recipes lack, named at once (not one per run).
fn check_measurements(p: &Protocol, subject: &crate::trial::Anthropometry) -> Result<()> {
    let mut lacking: Vec<recipes::MissingMeasurement> = Vec::new();
    for node in &p.order {
        if let Node::Landmark(name) = node {
            for m in p
                .landmarks
                .get(name)
                .map(|l| l.missing_measurements(subject))
                .unwrap_or_default()
            {
                if !lacking.contains(&m) {
                    lacking.push(m);
                }
            }
        }
    }
    if lacking.is_empty() {
        return Ok(());
    }
    Err(Error::Trial(format!(
        "protocol {}: {}",
        p.file.name,
        recipes::missing_measurements_error(&lacking)
    )))
}

/// What a segment frame recipe reads: the points and frames evaluated so far.
struct FrameInputs<'a> {
    points: &'a HashMap<String, Vec<Vec3>>,
    seg_frames: &'a [Option<Vec<Mat3>>],
    tables: &'a ModelTables,
    frames: usize,
}

impl FrameInputs<'_> {
    fn frame_of(&self, f: &FrameSpec, level: bool) -> Vec<Mat3> {
        let f = FrameSpec { level, ..f.clone() };
        recipes::eval_frame(&f, self.points, self.seg_frames, self.tables, self.frames)
    }
    /// Segment `seg`'s frame over the frames: its tracking frame, or with a static frame the
    /// anatomical frame (on the static trial, whose offset from the tracking frame is
    /// recorded in `offsets`) or the tracking frame turned by the static offset.
    #[allow(clippy::too_many_arguments)]
    fn segment_frame(
        &self,
        seg: &str,
        tracking: &FrameSpec,
        anatomical: Option<&FrameSpec>,
        calibration: Option<&Calibration>,
        subject: &crate::trial::Anthropometry,
        offsets: &mut BTreeMap<String, Mat3>,
        warnings: &mut Vec<Warning>,
    ) -> Vec<Mat3> {
        match (anatomical, calibration) {
            (None, _) => self.frame_of(tracking, tracking.level),
            // Static trial: the anatomical frame, and its offset from the tracking one.
            (Some(anat), None) => {
                let level = subject.flat_foot.unwrap_or(anat.level);
                let a = self.frame_of(anat, level);
                let t = self.frame_of(tracking, tracking.level);
                let (sum, n) = t
                    .iter()
                    .zip(&a)
                    .filter(|(t, a)| t[(0, 0)].is_finite() && a[(0, 0)].is_finite())
                    .fold((Mat3::zeros(), 0usize), |(s, n), (t, a)| (s + t.transpose() * a, n + 1));
                if let Some(r) = (n > 0).then(|| cluster::nearest_rotation(&(sum / n as f64))).flatten() {
                    offsets.insert(seg.to_string(), r);
                }
                a
            }
            (Some(anat), Some(cal)) => match cal.frame_offsets.get(seg) {
                Some(r) => {
                    offsets.insert(seg.to_string(), *r);
                    self.frame_of(tracking, tracking.level)
                        .into_iter()
                        .map(|t| if t[(0, 0)].is_finite() { t * r } else { t })
                        .collect()
                }
                None => {
                    let a = self.frame_of(anat, anat.level);
                    if a.iter().any(|m| m[(0, 0)].is_finite()) {
                        warnings.push(Warning::new(
                            Stage::Protocol,
                            Code::StaticTrialMissing,
                            format!("segment {seg}: no static offsets (no static trial): its static frame is built on the walking trial"),
                        ));
                        a
                    } else {
                        warnings.push(Warning::new(
                            Stage::Protocol,
                            Code::StaticTrialMissing,
                            format!("segment {seg}: no static offsets (no static trial) and its static-frame markers are absent: its tracking frame is used uncorrected"),
                        ));
                        self.frame_of(tracking, tracking.level)
                    }
                }
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lbl44_loads_and_rebuilds_the_standing_frames() {
        let tables = ModelTables::process().unwrap();
        let p = Protocol::load("lbl44", &tables).unwrap();
        assert_eq!(p.required_markers().len(), 44);
        // Standing reference markers: every frame is the identity, every joint centre exact.
        let owned: Vec<(String, Vec<Vec3>)> = tables
            .markers
            .iter()
            .map(|m| (m.name.clone(), vec![m.standing; 2]))
            .collect();
        let tracks: Tracks = owned.iter().map(|(n, v)| (n.as_str(), v.as_slice())).collect();
        let m = measure(&p, &tables, &tracks, 2, None, &Default::default()).unwrap();
        assert!(
            m.missing_markers.is_empty() && m.locked.is_empty(),
            "{:?} {:?}",
            m.missing_markers,
            m.locked
        );
        for (k, f) in m.segment_frames.iter().enumerate() {
            let f = f
                .as_ref()
                .unwrap_or_else(|| panic!("{} has no frame", tables.segments[k].key));
            // markers.csv is rounded to 0.1 mm: frames agree to ~1e-5.
            assert!(
                (f[0] - Mat3::identity()).norm() < 1e-4,
                "{}: {}",
                tables.segments[k].key,
                f[0]
            );
        }
        for (j, c) in tables.joints.iter().zip(&m.joint_centres) {
            let c = c.as_ref().unwrap();
            assert!(
                (c[0] - j.standing).norm() < 2e-4,
                "{}: {} vs {}",
                j.key,
                c[0],
                j.standing
            );
        }
    }

    #[test]
    fn bad_protocols_are_refused_with_the_key() {
        let tables = ModelTables::process().unwrap();
        let e = Protocol::parse(
            Path::new("p.toml"),
            "name = \"x\"\n[segments.r_tigh]\nlocked = true\n",
            &tables,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("segments.r_tigh"), "{e}");
        let e = Protocol::parse(
            Path::new("p.toml"),
            "name = \"x\"\n[landmarks]\nA = { midpoint = [\"B\"] }\n[segments.pelvis]\nlocked = true\n",
            &tables,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("landmarks.A"), "{e}");
        let e = Protocol::parse(
            Path::new("p.toml"),
            "name = \"x\"\n[landmarks]\nA = { offset = [0,0,0], from = \"M\", segment = \"head\" }\n[segments.head]\nframe = { long_x = [\"A\", \"M\"], right = [\"M\", \"N\"] }\n",
            &tables,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("depends on itself"), "{e}");
    }
}
#[cfg(test)]
mod cluster_protocol_tests {
    use super::*;
    #[test]
    fn static_markers_are_not_required_in_the_dynamic_trial() {
        let tables = ModelTables::process().unwrap();
        let p = Protocol::load("opensim-gait2354", &tables).unwrap();
        let req = p.required_markers();
        assert!(!req.iter().any(|m| m.contains("Knee")), "{req:?}");
        assert_eq!(p.static_markers().len(), 8);
    }

    /// A thigh cluster that moves rigidly while its landmark's frame-by-frame definition is
    /// noisy (a wobbling wand): calibrated on the motion itself, the landmark is carried by
    /// the cluster at the mean of its definitions in the cluster's frame, and a frame that
    /// lost one of the four markers still rebuilds it.
    #[test]
    fn clusters_calibrated_on_the_walking_trial_carry_the_mean_landmark() {
        let tables = ModelTables::process().unwrap();
        let p = Protocol::load("cgm2", &tables).unwrap();
        let local = [
            Vec3::new(0.03, 0.0, 0.06),
            Vec3::new(0.06, 0.12, 0.04),
            Vec3::new(0.06, -0.08, 0.045),
            Vec3::new(0.0, -0.2, 0.05),
        ];
        let landmark_local = Vec3::new(0.0, -0.2, 0.0);
        let n = 120;
        let mut m = Measured::of_tracks(n, BTreeMap::new());
        let pose = |k: usize| {
            let a = 0.6 * (k as f64 * 0.05).sin();
            let r = nalgebra::Rotation3::from_euler_angles(0.1 * a, 0.2, a).into_inner();
            (r, Vec3::new(0.012 * k as f64, 0.9, 0.1))
        };
        let names = ["RTHI", "RTHAP", "RTHAD", "RKNE"];
        for (i, name) in names.iter().enumerate() {
            let track = (0..n)
                .map(|k| {
                    let (r, t) = pose(k);
                    r * local[i] + t
                })
                .collect();
            m.landmarks.insert(name.to_string(), track);
        }
        // The definition wobbles ±4 mm about its true place, frame by frame (zero mean).
        let def: Vec<Vec3> = (0..n)
            .map(|k| {
                let (r, t) = pose(k);
                let wobble = Vec3::new(0.004 * ((k % 2) as f64 * 2.0 - 1.0), 0.0, 0.0);
                r * (landmark_local + wobble) + t
            })
            .collect();
        m.landmarks.insert("R_KJC".into(), def);
        let (cal, _w, used) = calibrate_clusters_on_motion(&p, &m);
        assert_eq!(used, n);
        let c = &cal.landmarks["R_KJC"];
        let (r9, t9) = pose(9);
        let mut dynamic: Vec<Vec3> = local.iter().map(|l| r9 * l + t9).collect();
        let want = r9 * landmark_local + t9;
        assert!((c.reconstruct(&dynamic).unwrap() - want).norm() < 1e-9);
        dynamic[0] = Vec3::from_element(f64::NAN);
        assert!(
            (c.reconstruct(&dynamic).unwrap() - want).norm() < 1e-9,
            "three of four suffice"
        );
        // Too few complete frames: not calibrated, said.
        m.frames = 5;
        let (cal, w, _) = calibrate_clusters_on_motion(&p, &m);
        assert!(cal.get("R_KJC").is_none() && w.iter().any(|w| w.message.contains("R_KJC: only 5 frame(s)")));
    }

    /// Plug-in Gait's two foot-offset angles and their rotation are inverses of each other,
    /// the left side's rotation mirrored.
    #[test]
    fn foot_offset_angles_round_trip() {
        for right in [true, false] {
            for a in [[0.16, -0.016], [0.3, 0.05], [-0.1, 0.2]] {
                let r = foot_offset_rotation(a, right);
                assert!((r.transpose() * r - Mat3::identity()).norm() < 1e-14 && r.determinant() > 0.0);
                let b = foot_offset_angles(&r, right);
                assert!(
                    (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12,
                    "{a:?} {b:?}"
                );
            }
        }
        // The same rotation offset turns the two feet mirror-wise.
        let r = foot_offset_rotation([0.0, 0.1], true);
        let l = foot_offset_rotation([0.0, 0.1], false);
        assert!(r.column(0)[2] < 0.0 && l.column(0)[2] > 0.0);
    }

    /// Hara et al. (2016)'s equations: posterior, inferior and lateral of the mid-ASIS, the
    /// lateral offset mirrored for the left side.
    #[test]
    fn the_hara_hip_centre_follows_the_published_regression() {
        let r = recipes::hara_offset(true, 0.8);
        let l = recipes::hara_offset(false, 0.8);
        assert!((r - Vec3::new(-0.0394, -0.0714, 0.0768)).norm() < 1e-12, "{r}");
        assert!((l - Vec3::new(r.x, r.y, -r.z)).norm() < 1e-15);
    }
}
