//! Plug-in Gait on independent segments (`kinematics.model = "segments" | "both"`): each
//! segment's pose from its own markers and the protocol's landmarks, six degrees of freedom
//! and no joint constraint, exactly as Plug-in Gait / CGM1 defines it; joint angles as its
//! Cardan sequences with its sign conventions for the left side; inverse dynamics by
//! Newton–Euler from the feet up with Dempster's segment parameters as Plug-in Gait uses
//! them ([`inverse`]). The thesis' multibody model stays what the muscles use; this model
//! is the one clinicians' reference data and the vendor outputs share.
//!
//! Frames. The protocol's segment frames (ISB axes: x anterior, y proximal, z right) are
//! Plug-in Gait's axes re-ordered — its X anterior, Y left, Z proximal; its foot Z along the
//! foot towards the heel and X dorsal — so each Plug-in Gait frame is a fixed permutation of
//! the measured one. The knee reads the proximal tibia: the ankle-based shank turned back
//! about its long axis by the tibial torsion (`[subject] tibial_torsion_rad`, Plug-in Gait's
//! `TibialTorsion`; 0 when not given, as Plug-in Gait).

pub mod calibrate;
pub mod inverse;
pub mod vendor;

use crate::context::{Context, Stage};
use crate::error::Result;
use crate::math::{Mat3, Vec3};
use crate::model::ModelTables;
use crate::protocol::{Measured, Protocol};
use crate::settings::{ModelChoice, SegmentMarkers};
use crate::trial::{Anthropometry, Side};
use crate::warning::{Code, Warning};
use serde::Serialize;

/// The model joints the segments give, in output order.
pub const JOINTS: [&str; 6] = ["r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle"];

/// One side's segments by model index.
#[derive(Debug, Clone, Copy)]
struct Leg {
    side: Side,
    thigh: usize,
    shank: usize,
    foot: usize,
    hip: usize,
    knee: usize,
    ankle: usize,
}

/// Plug-in Gait's pose of every segment at one frame: rotation (columns X, Y, Z of
/// Plug-in Gait's axes, global) — NaN where a marker is missing.
#[derive(Debug, Clone, Copy)]
pub struct LegPoses {
    pub thigh: Mat3,
    /// The ankle-based tibia (Plug-in Gait's ankle angles).
    pub shank: Mat3,
    /// The proximal tibia (its knee angles): `shank` turned back by the tibial torsion.
    pub shank_proximal: Mat3,
    pub foot: Mat3,
    pub hip: Vec3,
    pub knee: Vec3,
    pub ankle: Vec3,
    /// The foot's distal point (the toe marker).
    pub toe: Vec3,
}

/// The independent-segment model over the analysed frames.
#[derive(Debug, Clone)]
pub struct SegmentResults {
    /// Trial frame indices (the multibody model's analysed frames).
    pub frames: Vec<usize>,
    /// Their times (s) and place in the analysed cycle (%).
    pub times: Vec<f64>,
    pub cycle_pct: Vec<f64>,
    /// The model tables (joint keys and names of the outputs).
    pub tables: std::sync::Arc<ModelTables>,
    /// Which markers it read: "raw" (as recorded) or "filtered".
    pub markers: SegmentMarkers,
    /// Tibial torsion used per side [right, left] (rad).
    pub tibial_torsion_rad: [f64; 2],
    /// Plug-in Gait outputs in its own conventions (deg): `RHipAngles`, …, `LPelvisAngles`,
    /// `RFootProgressAngles`; per analysed frame [x, y, z].
    pub angles: Vec<(String, Vec<[f64; 3]>)>,
    /// Per analysed frame, the pelvis and each leg's poses [right, left].
    pub poses: Vec<(Mat3, [LegPoses; 2])>,
    /// Inverse dynamics (when the subject's mass and plates are there).
    pub dynamics: Option<inverse::SegmentDynamics>,
    /// Each segment's length over the analysed frames: mean and standard deviation (m) —
    /// the independent segments' residual: a rigid segment's landmarks keep their distance.
    pub lengths: Vec<SegmentLength>,
    /// Frames where some leg segment has no pose (a marker missing).
    pub frames_without_pose: usize,
    /// Every complete cycle of each foot, time-normalised (kinetics where that foot's stance
    /// is on a plate): the multibody model's `cycles` for this model.
    pub cycles: Vec<SegmentCycle>,
    /// Plug-in Gait's constants used: tibial torsion and foot offsets per side, with where
    /// each came from and what the vendor's axes imply.
    pub constants: Vec<Constant>,
    /// The vendor mapping its outputs were converted with (read once).
    pub mapping: Vec<crate::vendor::MapRow>,
}

/// One cycle's normalised curves on the independent segments.
#[derive(Debug, Clone)]
pub struct SegmentCycle {
    pub foot: Side,
    /// R1, L2, … as `check` lists the cycles.
    pub label: String,
    /// That side's columns of joint_angles (and joint_moments, joint_powers with kinetics).
    pub tables: Vec<crate::cycles::NormTable>,
}

/// The clinical word of a joint's plane (the multibody model's DOF names, the knee's frontal
/// and transverse added).
fn plane_word(dof_names: &[String], key: &str, plane: usize) -> String {
    dof_names.get(plane).cloned().unwrap_or_else(|| {
        let ankle = key.ends_with("ankle");
        match (plane, ankle) {
            (1, false) => "adduction".into(),
            (1, true) => "inversion".into(),
            _ => "internal_rotation".into(),
        }
    })
}

/// The gaitlab table column a vendor-mapping row fills (`r_knee_adduction`,
/// `knee_r_frontal`, `hip_l_power`).
pub(crate) fn column_name(tables: &ModelTables, row: &crate::vendor::MapRow) -> Option<String> {
    use crate::cycles::joint_stem;
    use crate::vendor::Quantity;
    let j = &tables.joints[tables.joint(&row.joint)?];
    Some(match row.kind {
        Quantity::Angle => format!("{}_{}", j.key, plane_word(&j.dof_names, &j.key, row.plane)),
        Quantity::Moment => format!("{}_{}", joint_stem(&j.key), crate::vendor::PLANES[row.plane.min(2)]),
        Quantity::Power => format!("{}_power", joint_stem(&j.key)),
    })
}

/// gaitlab-convention columns (angles deg, moments N·m/kg, powers W/kg) of Plug-in Gait
/// outputs, through data/vendor/plug-in-gait.csv: the multibody tables' column names.
pub fn gaitlab_columns<'a>(
    tables: &ModelTables,
    mapping: &[crate::vendor::MapRow],
    output: &dyn Fn(&str) -> Option<&'a Vec<[f64; 3]>>,
    quantity: crate::vendor::Quantity,
) -> Vec<(String, Vec<f64>)> {
    let mut out: Vec<(String, Vec<f64>)> = Vec::new();
    for row in mapping {
        if row.kind != quantity {
            continue;
        }
        let Some(name) = column_name(tables, row) else {
            continue;
        };
        let Some(o) = output(&row.output) else { continue };
        let (c, f) = (row.component_index(), row.sign * row.scale);
        out.push((name, o.iter().map(|v| f * v[c]).collect()));
    }
    out
}

/// Each complete cycle's curves: angles at its bracketing frames, Newton–Euler there when
/// the foot's stance is on a plate, every column time-normalised to the cycle.
fn cycle_curves(
    inp: &SegmentInputs,
    all: &[(Mat3, [LegPoses; 2])],
    bsp: Option<&inverse::BodySegments>,
    mapping: &[crate::vendor::MapRow],
) -> Result<Vec<SegmentCycle>> {
    use crate::cycles::{NormTable, TableKind, column_side, normalise};
    use crate::vendor::Quantity;
    let mut out = Vec::new();
    let rate = inp.prepared.rate_hz;
    for c in inp.cycles {
        let frames = inp.prepared.frames_bracketing(c.start_s, c.end_s);
        if frames.len() < 3 {
            continue;
        }
        let times: Vec<f64> = frames.iter().map(|&k| k as f64 / rate).collect();
        let poses: Vec<(Mat3, [LegPoses; 2])> = frames.iter().map(|&k| all[k]).collect();
        let angles = angle_outputs(&poses);
        let dynamics = match (c.kinetics, inp.mass_kg, bsp) {
            (true, Some(kg), Some(b)) => {
                let body = inverse::Body {
                    mass_kg: kg,
                    segments: b,
                    mapping,
                };
                Some(inverse::solve(inp.tables, all, &frames, rate, inp.feet, &body)?)
            }
            _ => None,
        };
        let mut named: Vec<(&str, &Vec<[f64; 3]>)> = angles.iter().map(|(n, v)| (n.as_str(), v)).collect();
        if let Some(d) = &dynamics {
            named.extend(d.outputs.iter().map(|(n, v)| (n.as_str(), v)));
        }
        let output = |n: &str| named.iter().find(|(name, _)| *name == n).map(|(_, v)| *v);
        let mut tables = Vec::new();
        let extra = side_columns(inp.tables, c.foot, &output)?;
        for (kind, q) in [
            (TableKind::JointAngles, Quantity::Angle),
            (TableKind::JointMoments, Quantity::Moment),
            (TableKind::JointPowers, Quantity::Power),
        ] {
            if q != Quantity::Angle && dynamics.is_none() {
                continue;
            }
            let mut cols: Vec<(String, Vec<f64>)> = gaitlab_columns(inp.tables, mapping, &output, q)
                .into_iter()
                .filter(|(n, _)| column_side(n) == Some(c.foot))
                .collect();
            if kind == TableKind::JointAngles {
                cols.extend(extra.iter().cloned());
            }
            tables.push(NormTable {
                kind,
                columns: cols.iter().map(|(n, _)| n.clone()).collect(),
                values: cols
                    .iter()
                    .map(|(_, v)| normalise(&times, v, c.start_s, c.end_s))
                    .collect(),
            });
        }
        out.push(SegmentCycle {
            foot: c.foot,
            label: c.label(),
            tables,
        });
    }
    Ok(out)
}

/// One row of data/segments/clinical_columns.csv.
#[derive(serde::Deserialize)]
struct ClinicalColumn {
    output: String,
    component: String,
    column: String,
    sign_right: f64,
    sign_left: f64,
}

/// The pelvis and foot progression columns of a cycle's side (`pelvis_tilt`, …,
/// `r_foot_progression`) from that side's Plug-in Gait outputs, in the multibody tables'
/// convention (the clinical panel's sign undone): what the GPS and the session panel read.
fn side_columns<'a>(
    tables: &ModelTables,
    side: Side,
    output: &dyn Fn(&str) -> Option<&'a Vec<[f64; 3]>>,
) -> Result<Vec<(String, Vec<f64>)>> {
    let rows: Vec<ClinicalColumn> = crate::model::read_csv(&tables.files, "segments/clinical_columns.csv")?;
    let p = if side == Side::Right { "R" } else { "L" };
    let mut out = Vec::new();
    for r in rows {
        let Some(v) = output(&format!("{p}{}", r.output)) else {
            continue;
        };
        let k = match r.component.as_str() {
            "x" => 0,
            "y" => 1,
            _ => 2,
        };
        let sign = if side == Side::Right { r.sign_right } else { r.sign_left };
        let name = if r.column.starts_with("pelvis") {
            r.column.clone()
        } else {
            format!("{}_{}", side.letter(), r.column)
        };
        out.push((name, v.iter().map(|x| sign * x[k]).collect()));
    }
    Ok(out)
}

/// One segment's length over the frames.
#[derive(Debug, Clone, Serialize)]
pub struct SegmentLength {
    pub segment: String,
    pub mean_m: f64,
    pub sd_m: f64,
}

impl SegmentResults {
    /// A Plug-in Gait output by name.
    pub fn output(&self, name: &str) -> Option<&Vec<[f64; 3]>> {
        self.angles
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v)
            .or_else(|| self.dynamics.as_ref().and_then(|d| d.output(name)))
    }
}

/// Plug-in Gait's axes of a measured ISB frame (x anterior, y proximal, z right): X = x,
/// Y = −z (left), Z = y.
pub fn pig_axes(a: &Mat3) -> Mat3 {
    Mat3::from_columns(&[a.column(0).into(), -a.column(2), a.column(1).into()])
}

/// Plug-in Gait's foot axes of a measured ISB foot frame (x along the foot, y up, z right):
/// X = y (dorsal), Y = −z (left), Z = −x (towards the heel).
pub fn pig_foot_axes(a: &Mat3) -> Mat3 {
    Mat3::from_columns(&[a.column(1).into(), -a.column(2), -a.column(0)])
}

/// The ISB axes of a Plug-in Gait frame (the inverse of [`pig_axes`]).
fn isb_of_pig(p: &Mat3) -> Mat3 {
    Mat3::from_columns(&[p.column(0).into(), p.column(2).into(), -p.column(1)])
}

/// Rotation about Z by `t` (rad).
fn rot_z(t: f64) -> Mat3 {
    let (s, c) = t.sin_cos();
    Mat3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Cardan angles of R = Ry(a) · Rx(b) · Rz(c): [a, b, c] (rad) — Plug-in Gait's "YXZ".
pub fn cardan_yxz(r: &Mat3) -> [f64; 3] {
    let b = (-r[(1, 2)]).clamp(-1.0, 1.0).asin();
    [r[(0, 2)].atan2(r[(2, 2)]), b, r[(1, 0)].atan2(r[(1, 1)])]
}

/// An angle in degrees, wrapped to (−180°, 180°].
fn wrap_deg(rad: f64) -> f64 {
    let d = rad.to_degrees();
    let w = (d + 180.0).rem_euclid(360.0) - 180.0;
    if w == -180.0 { 180.0 } else { w }
}

/// Plug-in Gait's clinical angles (deg) of a joint from its proximal and distal frames
/// (Plug-in Gait axes): the YXZ Cardan angles of Pᵀ·D with its signs — the left side's
/// frontal and transverse angles negated so both sides read alike (adduction, internal
/// rotation positive); the ankle's foot axes swapped (its Z runs along the foot) and its
/// flexion counted from the foot square to the shank.
pub fn joint_angles(kind: JointKind, side: Side, proximal: &Mat3, distal: &Mat3) -> [f64; 3] {
    let [a, b, c] = cardan_yxz(&(proximal.transpose() * distal));
    let s = if side == Side::Left { -1.0 } else { 1.0 };
    match kind {
        JointKind::Hip => [wrap_deg(-a), wrap_deg(s * b), wrap_deg(s * c)],
        JointKind::Knee => [wrap_deg(a), wrap_deg(s * b), wrap_deg(s * c)],
        JointKind::Ankle => [
            wrap_deg(-(a + std::f64::consts::FRAC_PI_2)),
            wrap_deg(s * c),
            wrap_deg(s * b),
        ],
    }
}

/// Plug-in Gait's pelvis angles (deg) against the progression frame (the ISB lab frame:
/// +x the direction of walking): tilt, obliquity, rotation; the right side's obliquity and
/// rotation mirrored.
pub fn pelvis_angles(side: Side, pelvis: &Mat3) -> [f64; 3] {
    let [a, b, c] = cardan_yxz(&(progression_frame().transpose() * pelvis));
    let s = if side == Side::Right { -1.0 } else { 1.0 };
    [wrap_deg(a), wrap_deg(s * b), wrap_deg(-s * c)]
}

/// Plug-in Gait's foot progression angles (deg) against the progression frame.
pub fn foot_progression_angles(side: Side, foot: &Mat3) -> [f64; 3] {
    let [a, b, c] = cardan_yxz(&(progression_frame().transpose() * foot));
    let s = if side == Side::Right { -1.0 } else { 1.0 };
    [wrap_deg(a), wrap_deg(s * c), wrap_deg(-s * b)]
}

/// The lab's progression frame in Plug-in Gait's axes (X forward, Y left, Z up), global.
fn progression_frame() -> Mat3 {
    pig_axes(&Mat3::identity())
}

/// Which joint a pair of segments makes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    Hip,
    Knee,
    Ankle,
}

/// Why the segments model cannot run on a protocol's measurement, if it cannot.
fn legs_of(tables: &ModelTables, measured: &Measured) -> std::result::Result<[Leg; 2], String> {
    let seg = |k: &str| tables.segment(k).ok_or_else(|| format!("no model segment {k}"));
    let joint = |k: &str| tables.joint(k).ok_or_else(|| format!("no model joint {k}"));
    let mut legs = Vec::new();
    for (side, p) in [(Side::Right, "r"), (Side::Left, "l")] {
        let leg = Leg {
            side,
            thigh: seg(&format!("{p}_thigh"))?,
            shank: seg(&format!("{p}_shank"))?,
            foot: seg(&format!("{p}_foot"))?,
            hip: joint(&format!("{p}_hip"))?,
            knee: joint(&format!("{p}_knee"))?,
            ankle: joint(&format!("{p}_ankle"))?,
        };
        for s in [leg.thigh, leg.shank, leg.foot] {
            if measured.segment_frames.get(s).is_none_or(|f| f.is_none()) {
                return Err(format!(
                    "the protocol gives no frame of its own to {} (locked to its parent)",
                    tables.segments[s].key
                ));
            }
        }
        for j in [leg.hip, leg.knee, leg.ankle] {
            if measured.joint_centres.get(j).is_none_or(|c| c.is_none()) {
                return Err(format!(
                    "the protocol defines no centre of the {}",
                    tables.joints[j].key
                ));
            }
        }
        legs.push(leg);
    }
    let pelvis = tables.segment("pelvis").ok_or("no model segment pelvis")?;
    if measured.segment_frames.get(pelvis).is_none_or(|f| f.is_none()) {
        return Err("the protocol gives the pelvis no frame".into());
    }
    Ok([legs[0], legs[1]])
}

/// The foot's distal point: the second point of its frame's long axis, else of its length.
fn toe_name(protocol: &Protocol, foot_key: &str) -> Option<String> {
    let spec = protocol.file.segments.get(foot_key)?;
    spec.frame
        .as_ref()
        .and_then(|f| f.long_x.as_ref())
        .map(|l| l[1].clone())
        .or_else(|| spec.length.as_ref().map(|l| l[1].clone()))
}

/// What the segments stage reads.
pub struct SegmentInputs<'a> {
    pub protocol: &'a Protocol,
    pub tables: &'a std::sync::Arc<ModelTables>,
    /// The protocol applied to the markers the model reads.
    pub measured: &'a Measured,
    pub markers: SegmentMarkers,
    pub subject: &'a Anthropometry,
    /// Analysed frames (trial indices) and the analysed cycle's (start, end) in s.
    pub frames: &'a [usize],
    pub cycle: (f64, f64),
    pub prepared: &'a crate::signal::Prepared,
    /// The loads on each foot the kinetics read ([right, left], marker rate): the
    /// prepared ones, or the unfiltered plates' beside raw markers.
    pub feet: &'a [crate::signal::FootLoad; 2],
    pub mass_kg: Option<f64>,
    /// Kinetics possible (plates assigned, the mass known).
    pub kinetics: bool,
    /// Every complete cycle of each foot (the signal stage's).
    pub cycles: &'a [crate::signal::cycles::GaitCycle],
    /// The capture's derived points (m, ISB; the vendor's segment axes among them).
    pub vendor_points: &'a [crate::trial::MarkerTrack],
    /// Whose constants come first (see [`crate::settings::SegmentConstants`]).
    pub constants: crate::settings::SegmentConstants,
}

/// The segments' markers for a choice: `Auto` is raw when the capture carries vendor outputs.
pub fn markers_for(choice: SegmentMarkers, has_vendor_outputs: bool) -> SegmentMarkers {
    match choice {
        SegmentMarkers::Auto if has_vendor_outputs => SegmentMarkers::Raw,
        SegmentMarkers::Auto => SegmentMarkers::Filtered,
        other => other,
    }
}

/// Run the independent-segment model; `None` (with a warning saying why) when the protocol
/// does not define its leg segments from markers or the model choice leaves it out.
pub fn stage(ctx: &Context, model: ModelChoice, inp: &SegmentInputs) -> Result<Option<SegmentResults>> {
    if !model.segments() {
        return Ok(None);
    }
    let legs = match legs_of(inp.tables, inp.measured) {
        Ok(l) => l,
        Err(why) => {
            ctx.warn(Warning::new(
                Stage::Kinematics,
                Code::SegmentsSkipped,
                format!(
                    "independent segments (Plug-in Gait) not computed: {why} (protocol {})",
                    inp.protocol.file.name
                ),
            ));
            return Ok(None);
        }
    };
    ctx.report(Stage::Kinematics, 0, 1, "independent segments (Plug-in Gait)");
    let toes = [
        toe_name(inp.protocol, &inp.tables.segments[legs[0].foot].key),
        toe_name(inp.protocol, &inp.tables.segments[legs[1].foot].key),
    ];
    let mut setups: Vec<LegSetup> = (0..2)
        .map(|i| {
            let key = &inp.tables.segments[legs[i].foot].key;
            LegSetup {
                torsion: inp.subject.tibial_torsion_rad[i].unwrap_or(0.0),
                toe: toes[i].as_deref(),
                stored_foot_offsets: inp.subject.vendor_foot_offsets_rad[i],
                offset_foot: inp
                    .protocol
                    .file
                    .segments
                    .get(key)
                    .is_some_and(|s| s.static_frame.is_some()),
            }
        })
        .collect();
    let mut all = all_poses(inp, &legs, &setups);
    let constants = vendor_constants(ctx, inp, &mut setups, &all);
    if constants.iter().any(|c| c.source == ConstantSource::VendorAxes) {
        all = all_poses(inp, &legs, &setups);
    }
    let torsion = [setups[0].torsion, setups[1].torsion];
    let poses: Vec<(Mat3, [LegPoses; 2])> = inp.frames.iter().map(|&k| all[k]).collect();
    let angles = angle_outputs(&poses);
    let frames_without_pose = poses
        .iter()
        .filter(|(p, l)| !finite_mat(p) || l.iter().any(|x| !x.complete()))
        .count();
    let lengths = lengths_of(&poses);
    let mapping = crate::vendor::mapping(inp.tables)?;
    let bsp = if inp.kinetics {
        Some(inverse::BodySegments::load(inp.tables)?)
    } else {
        None
    };
    let dynamics = match (bsp.as_ref(), inp.mass_kg) {
        (Some(b), Some(kg)) => {
            let body = inverse::Body {
                mass_kg: kg,
                segments: b,
                mapping: &mapping,
            };
            Some(inverse::solve(
                inp.tables,
                &all,
                inp.frames,
                inp.prepared.rate_hz,
                inp.feet,
                &body,
            )?)
        }
        _ => None,
    };
    let cycles = cycle_curves(inp, &all, bsp.as_ref(), &mapping)?;
    ctx.report(Stage::Kinematics, 1, 1, "independent segments done");
    let rate = inp.prepared.rate_hz;
    let times: Vec<f64> = inp.frames.iter().map(|&k| k as f64 / rate).collect();
    let (c0, c1) = inp.cycle;
    Ok(Some(SegmentResults {
        frames: inp.frames.to_vec(),
        cycle_pct: times.iter().map(|&x| 100.0 * (x - c0) / (c1 - c0)).collect(),
        times,
        tables: inp.tables.clone(),
        markers: inp.markers,
        tibial_torsion_rad: torsion,
        angles,
        poses,
        dynamics,
        lengths,
        frames_without_pose,
        cycles,
        constants,
        mapping,
    }))
}

/// Every trial frame's poses (the differences of the kinetics need neighbours).
fn all_poses(inp: &SegmentInputs, legs: &[Leg; 2], setups: &[LegSetup]) -> Vec<(Mat3, [LegPoses; 2])> {
    let m = inp.measured;
    let pelvis = inp.tables.segment("pelvis").unwrap_or(0);
    (0..m.frames)
        .map(|k| {
            let pel = frame_at(m, pelvis, k).map_or_else(nan_mat, |a| pig_axes(&a));
            let leg = |i: usize| leg_poses(m, inp.tables, &legs[i], k, &setups[i]);
            (pel, [leg(0), leg(1)])
        })
        .collect()
}

/// Where a Plug-in Gait constant came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ConstantSource {
    /// The subject (manifest, C3D PROCESSING, subject file) or gaitlab's static trial.
    Subject,
    /// Read back from the vendor's own segment axes stored in the capture.
    VendorAxes,
    /// Neither: Plug-in Gait's default (no torsion, no foot offset).
    Default,
}

/// One constant the segments used.
#[derive(Debug, Clone, Serialize)]
pub struct Constant {
    /// `tibial_torsion_rad.right`, `static_plantarflexion_rad.left`, …
    pub key: String,
    pub value: f64,
    pub source: ConstantSource,
    /// What the vendor's axes imply, when the capture stores them.
    pub vendor_implied: Option<f64>,
}

/// The tibial torsion and foot offsets: the subject's, else read back from the vendor's
/// segment axes (said), else none; a subject value the vendor's outputs contradict by more
/// than a degree is said too (they were made with other values).
fn vendor_constants(
    ctx: &Context,
    inp: &SegmentInputs,
    setups: &mut [LegSetup],
    all: &[(Mat3, [LegPoses; 2])],
) -> Vec<Constant> {
    let mut out = Vec::new();
    for (i, side) in [Side::Right, Side::Left].into_iter().enumerate() {
        let leg = |k: usize| all[k].1[i];
        let shank = |k: usize| leg(k).shank;
        let tracking = |k: usize| {
            let l = leg(k);
            foot_tracking(&l.ankle, &l.toe, &isb_of_pig(&l.shank_proximal))
        };
        let implied = calibrate::implied(inp.vendor_points, side, inp.frames, &shank, &tracking);
        let name = side.name();
        let vendor_first = inp.constants == crate::settings::SegmentConstants::Vendor;
        let given_torsion =
            inp.subject.tibial_torsion_rad[i].filter(|_| !vendor_first || implied.tibial_torsion_rad.is_none());
        // The subject's stored offsets, else those gaitlab measured on the static trial.
        let foot_key = &inp.tables.segments[if i == 0 {
            inp.tables.named.r_foot
        } else {
            inp.tables.named.l_foot
        }]
        .key;
        let given_offsets = inp.subject.vendor_foot_offsets_rad[i]
            .or_else(|| {
                inp.measured
                    .frame_offsets
                    .get(foot_key)
                    .map(|r| crate::protocol::foot_offset_angles(r, side == Side::Right))
            })
            .filter(|_| !vendor_first || implied.tibial_torsion_rad.is_none() || implied.foot_offsets_rad.is_none());
        let mut push = |key: String, given: Option<f64>, vendor: Option<f64>, used: f64| {
            let source = match (given, vendor) {
                (Some(_), _) => ConstantSource::Subject,
                (None, Some(_)) => ConstantSource::VendorAxes,
                (None, None) => ConstantSource::Default,
            };
            if let (Some(g), Some(v)) = (given, vendor)
                && (g - v).abs() > 1f64.to_radians()
            {
                ctx.warn(Warning::new(
                    Stage::Kinematics,
                    Code::VendorConstants,
                    format!(
                        "{key}: the capture gives {:.2}°, but the vendor's own segment axes imply {:.2}° — its outputs were made with other subject values, so the segments' angles cannot match them there",
                        g.to_degrees(),
                        v.to_degrees()
                    ),
                ));
            }
            if source == ConstantSource::VendorAxes {
                ctx.warn(Warning::new(
                    Stage::Kinematics,
                    Code::SubjectAssumed,
                    format!(
                        "{key} = {:.2}° not given: read back from the vendor's own segment axes in the capture (Plug-in Gait's); give it in the C3D PROCESSING group or a subject file",
                        used.to_degrees()
                    ),
                ));
            }
            out.push(Constant {
                key,
                value: used,
                source,
                vendor_implied: vendor,
            });
        };
        let torsion = given_torsion.or(implied.tibial_torsion_rad).unwrap_or(0.0);
        push(
            format!("tibial_torsion_rad.{name}"),
            given_torsion,
            implied.tibial_torsion_rad,
            torsion,
        );
        setups[i].torsion = torsion;
        // The vendor's foot read against gaitlab's only when their tibiae agree but for the
        // turn (the torsion was read or given): the uncorrected foot hangs on the tibia.
        let tibiae_agree = implied.tibial_torsion_rad.is_some();
        let implied_feet = implied.foot_offsets_rad.filter(|_| tibiae_agree);
        let offsets = given_offsets.or(implied_feet);
        for (j, what) in ["static_plantarflexion_rad", "static_rotation_rad"].iter().enumerate() {
            push(
                format!("{what}.{name}"),
                given_offsets.map(|o| o[j]),
                implied_feet.map(|o| o[j]),
                offsets.map_or(0.0, |o| o[j]),
            );
        }
        if given_offsets.is_none() && implied_feet.is_some() && setups[i].toe.is_some() {
            setups[i].stored_foot_offsets = implied_feet;
            setups[i].offset_foot = true;
        }
    }
    out
}

fn nan_mat() -> Mat3 {
    Mat3::from_element(f64::NAN)
}

fn finite_mat(a: &Mat3) -> bool {
    a.iter().all(|x| x.is_finite())
}

impl LegPoses {
    fn complete(&self) -> bool {
        [self.thigh, self.shank, self.foot].iter().all(finite_mat)
            && [self.hip, self.knee, self.ankle].iter().all(crate::math::is_finite3)
    }
}

fn frame_at(m: &Measured, seg: usize, k: usize) -> Option<Mat3> {
    m.segment_frames.get(seg)?.as_ref()?.get(k).copied()
}

fn centre_at(m: &Measured, joint: usize, k: usize) -> Vec3 {
    m.joint_centres
        .get(joint)
        .and_then(|c| c.as_ref())
        .and_then(|c| c.get(k).copied())
        .unwrap_or_else(crate::math::nan3)
}

/// The foot as Plug-in Gait turns it: its tracking frame (ankle centre to toe, square to
/// the shank's flexion axis) turned by the static offset's two angles (plantarflexion,
/// rotation) — the subject's stored ones (Plug-in Gait's `StaticPlantFlex`,
/// `StaticRotOff`, the values its dynamic processing reads) before those gaitlab measured
/// on the static trial; the roll about the foot's long axis left out, as Plug-in Gait does.
fn pig_foot(
    m: &Measured,
    foot_key: &str,
    side: Side,
    measured: Mat3,
    stored: Option<[f64; 2]>,
    tracking: Mat3,
) -> Mat3 {
    let right = side == Side::Right;
    let measured_offset = m.frame_offsets.get(foot_key);
    let angles = match (stored, measured_offset) {
        (Some(a), _) => a,
        (None, Some(r)) => crate::protocol::foot_offset_angles(r, right),
        (None, None) => return measured,
    };
    let (pitch, yaw) = (angles[0], if right { angles[1] } else { -angles[1] });
    let rz = nalgebra::Rotation3::from_axis_angle(&Vec3::z_axis(), pitch);
    let ry = nalgebra::Rotation3::from_axis_angle(&Vec3::y_axis(), yaw);
    tracking * (rz * ry).into_inner()
}

/// Plug-in Gait's uncorrected foot (ISB axes): x from the ankle centre to the toe, y square
/// to it and to the shank's right axis.
fn foot_tracking(ankle: &Vec3, toe: &Vec3, shank: &Mat3) -> Mat3 {
    let x = (toe - ankle).normalize();
    let z_hint: Vec3 = shank.column(2).into();
    let y = z_hint.cross(&x).normalize();
    let z = x.cross(&y);
    Mat3::from_columns(&[x, y, z])
}

struct LegSetup<'a> {
    torsion: f64,
    toe: Option<&'a str>,
    /// The subject's stored foot offsets [plantarflexion, rotation] (rad).
    stored_foot_offsets: Option<[f64; 2]>,
    /// The protocol's foot is Plug-in Gait's (a tracking frame turned by static offsets).
    offset_foot: bool,
}

fn leg_poses(m: &Measured, tables: &ModelTables, leg: &Leg, k: usize, setup: &LegSetup) -> LegPoses {
    let f = |s: usize| frame_at(m, s, k).unwrap_or_else(nan_mat);
    let foot_key = &tables.segments[leg.foot].key;
    let toe = setup
        .toe
        .and_then(|n| m.point(n))
        .and_then(|v| v.get(k).copied())
        .unwrap_or_else(crate::math::nan3);
    let ankle = centre_at(m, leg.ankle, k);
    let torsion = setup.torsion;
    let shank = pig_axes(&f(leg.shank));
    // Plug-in Gait's torsioned tibia is the proximal one turned by +T on the right and −T
    // on the left about Z (fitted to Vicon's tibia axes and ankle angles).
    let t = if leg.side == Side::Right { torsion } else { -torsion };
    let foot = if setup.offset_foot {
        // The uncorrected foot hangs on the proximal tibia's flexion axis.
        let tracking = foot_tracking(&ankle, &toe, &isb_of_pig(&(shank * rot_z(-t))));
        pig_foot(m, foot_key, leg.side, f(leg.foot), setup.stored_foot_offsets, tracking)
    } else {
        f(leg.foot)
    };
    LegPoses {
        thigh: pig_axes(&f(leg.thigh)),
        shank,
        shank_proximal: shank * rot_z(-t),
        foot: pig_foot_axes(&foot),
        hip: centre_at(m, leg.hip, k),
        knee: centre_at(m, leg.knee, k),
        ankle,
        toe,
    }
}

/// Plug-in Gait's angle outputs over the frames.
fn angle_outputs(poses: &[(Mat3, [LegPoses; 2])]) -> Vec<(String, Vec<[f64; 3]>)> {
    let mut out = Vec::new();
    for (i, side) in [Side::Right, Side::Left].into_iter().enumerate() {
        let p = if side == Side::Right { "R" } else { "L" };
        let series = |f: &dyn Fn(&Mat3, &LegPoses) -> [f64; 3]| -> Vec<[f64; 3]> {
            poses.iter().map(|(pel, legs)| f(pel, &legs[i])).collect()
        };
        out.push((
            format!("{p}HipAngles"),
            series(&|pel, l| joint_angles(JointKind::Hip, side, pel, &l.thigh)),
        ));
        out.push((
            format!("{p}KneeAngles"),
            series(&|_, l| joint_angles(JointKind::Knee, side, &l.thigh, &l.shank_proximal)),
        ));
        out.push((
            format!("{p}AnkleAngles"),
            series(&|_, l| joint_angles(JointKind::Ankle, side, &l.shank, &l.foot)),
        ));
        out.push((format!("{p}PelvisAngles"), series(&|pel, _| pelvis_angles(side, pel))));
        out.push((
            format!("{p}FootProgressAngles"),
            series(&|_, l| foot_progression_angles(side, &l.foot)),
        ));
    }
    out
}

fn lengths_of(poses: &[(Mat3, [LegPoses; 2])]) -> Vec<SegmentLength> {
    let mut out = Vec::new();
    for (i, p) in ["r", "l"].iter().enumerate() {
        type Ends = fn(&LegPoses) -> (Vec3, Vec3);
        let parts: [(&str, Ends); 3] = [
            ("thigh", |l| (l.hip, l.knee)),
            ("shank", |l| (l.knee, l.ankle)),
            ("foot", |l| (l.ankle, l.toe)),
        ];
        for (name, ends) in parts {
            let d: Vec<f64> = poses
                .iter()
                .map(|(_, l)| {
                    let (a, b) = ends(&l[i]);
                    (a - b).norm()
                })
                .filter(|x| x.is_finite())
                .collect();
            if d.is_empty() {
                continue;
            }
            let n = d.len() as f64;
            let mean = d.iter().sum::<f64>() / n;
            let sd = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
            out.push(SegmentLength {
                segment: format!("{p}_{name}"),
                mean_m: mean,
                sd_m: sd,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    fn rot(axis: Vec3, deg: f64) -> Mat3 {
        Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), deg.to_radians()).into_inner()
    }

    #[test]
    fn cardan_yxz_inverts_its_composition() {
        let (a, b, c): (f64, f64, f64) = (0.3, -0.4, 1.1);
        let r = rot(Vec3::y(), a.to_degrees()) * rot(Vec3::x(), b.to_degrees()) * rot(Vec3::z(), c.to_degrees());
        let e = cardan_yxz(&r);
        assert!((e[0] - a).abs() < 1e-12 && (e[1] - b).abs() < 1e-12 && (e[2] - c).abs() < 1e-12);
    }

    #[test]
    fn pig_axes_are_rotations_and_a_flexed_hip_reads_as_flexion() {
        let isb = rot(Vec3::new(0.2, 1.0, -0.3), 40.0);
        for p in [pig_axes(&isb), pig_foot_axes(&isb)] {
            assert!((p.determinant() - 1.0).abs() < 1e-12);
            assert!((p.transpose() * p - Mat3::identity()).norm() < 1e-12);
        }
        // The thigh turned 30° about the right axis (ISB z): its distal end moves forward.
        let pelvis = Mat3::identity();
        let thigh = rot(Vec3::z(), 30.0);
        for side in [Side::Right, Side::Left] {
            let a = joint_angles(JointKind::Hip, side, &pig_axes(&pelvis), &pig_axes(&thigh));
            assert!(
                (a[0] - 30.0).abs() < 1e-9 && a[1].abs() < 1e-9 && a[2].abs() < 1e-9,
                "{a:?}"
            );
        }
        // A foot square to its shank reads 0° dorsiflexion; lifted 10° toes-up, +10°.
        let shank = pig_axes(&Mat3::identity());
        let a = joint_angles(
            JointKind::Ankle,
            Side::Right,
            &shank,
            &pig_foot_axes(&rot(Vec3::z(), 10.0)),
        );
        assert!((a[0] - 10.0).abs() < 1e-9, "{a:?}");
        // The thigh turned inward (its front toward the midline): + internal rotation on both sides.
        let inward = |side: Side| rot(Vec3::y(), if side == Side::Right { 15.0 } else { -15.0 });
        for side in [Side::Right, Side::Left] {
            let a = joint_angles(JointKind::Hip, side, &pig_axes(&pelvis), &pig_axes(&inward(side)));
            assert!((a[2] - 15.0).abs() < 1e-9, "{side:?} {a:?}");
        }
    }
}
