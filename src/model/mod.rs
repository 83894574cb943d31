//! The 16-segment, 15-joint, 41-DOF whole-body model of the thesis: reference tables
//! (data/model), scaling to the subject, forward kinematics and the constraint system.

use crate::error::{Error, Result};
use crate::math::{Mat3, Vec3};
use crate::multibody::constraint::Constraint;
use crate::multibody::drivers::{CardanDriver, PositionDriver, rotation_zxy};
use crate::multibody::factor::TreePattern;
use crate::multibody::joints::{Joint, JointKind};
use crate::multibody::system::System;
use crate::multibody::{Config, Pose, TimeFunction};
use serde::Deserialize;
use std::sync::Arc;

/// Joint type of Table 3.2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointType {
    Spherical,
    Universal,
    Revolute,
}

/// One segment of Table 3.1 (50th-percentile male).
#[derive(Debug, Clone)]
pub struct Segment {
    pub id: usize,
    pub key: String,
    pub name: String,
    pub mass_kg: f64,
    pub length_m: f64,
    pub length2_m: Option<f64>,
    /// CoM in the standing reference posture (global = body axes).
    pub com_standing: Vec3,
    /// Principal moments about ξ, η, ζ at the CoM (kg·m²).
    pub inertia: Vec3,
    /// Joints whose centre (or midpoint) the CoM is located from.
    pub com_origin: Vec<usize>,
}

/// One joint of Table 3.2.
#[derive(Debug, Clone)]
pub struct JointDef {
    pub id: usize,
    pub key: String,
    pub name: String,
    pub ty: JointType,
    pub proximal: usize,
    pub distal: usize,
    /// Joint centre in the standing reference posture.
    pub standing: Vec3,
    /// Driven Cardan angles (0 = flexion axis ζ_i, 1 = floating axis, 2 = η_j).
    pub driven_axes: Vec<usize>,
    pub axis_i: Option<Vec3>,
    pub axis_j: Option<Vec3>,
    pub dof_names: Vec<String>,
    /// Clinical sign of each driven angle.
    pub dof_signs: Vec<f64>,
}

/// A marker of Appendix A on the reference model.
#[derive(Debug, Clone)]
pub struct MarkerDef {
    pub name: String,
    pub description: String,
    pub body: usize,
    pub standing: Vec3,
}

/// The reference model tables.
#[derive(Debug, Clone)]
pub struct ModelTables {
    pub segments: Vec<Segment>,
    pub joints: Vec<JointDef>,
    pub markers: Vec<MarkerDef>,
    /// The base body (lower torso).
    pub base: usize,
    /// Joints in an order where every proximal body is placed before its distal body.
    pub tree_order: Vec<usize>,
    /// Joints and segments the code refers to by role, resolved at load.
    pub named: Named,
    /// The files these tables were read from (the other tables come from there too).
    pub files: Arc<crate::data::Files>,
}

/// Joints and segments referred to by role (the right leg's muscles, the feet that take the
/// ground reactions, the Newton–Euler check), looked up once when the tables load so that a
/// user table without them fails there, with the key named, and nowhere later.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Named {
    pub r_hip: usize,
    pub r_knee: usize,
    pub r_ankle: usize,
    pub l_hip: usize,
    pub l_knee: usize,
    pub l_ankle: usize,
    pub r_foot: usize,
    pub l_foot: usize,
    pub r_shank: usize,
    pub r_thigh: usize,
}

impl Named {
    /// Right leg joints, distal first: ankle, knee, hip (the Newton–Euler order).
    pub fn right_leg_distal_first(&self) -> [usize; 3] {
        [self.r_ankle, self.r_knee, self.r_hip]
    }
    /// Foot segment of a side.
    pub fn foot(&self, side: crate::trial::Side) -> usize {
        match side {
            crate::trial::Side::Right => self.r_foot,
            crate::trial::Side::Left => self.l_foot,
        }
    }
}

#[derive(Deserialize)]
struct SegmentRow {
    id: usize,
    key: String,
    name: String,
    mass_kg: f64,
    length_m: f64,
    length2_m: Option<f64>,
    #[allow(dead_code)]
    com_distance_m: f64,
    #[allow(dead_code)]
    com_distance2_m: Option<f64>,
    standing_com_x_m: f64,
    standing_com_y_m: f64,
    standing_com_z_m: f64,
    #[serde(rename = "inertia_xi_1e-2_kg_m2")]
    ixi: f64,
    #[serde(rename = "inertia_eta_1e-2_kg_m2")]
    ieta: f64,
    #[serde(rename = "inertia_zeta_1e-2_kg_m2")]
    izeta: f64,
    com_origin: String,
}

#[derive(Deserialize)]
struct JointRow {
    id: usize,
    key: String,
    name: String,
    #[serde(rename = "type")]
    ty: String,
    dof: usize,
    proximal: String,
    distal: String,
    standing_x_m: f64,
    standing_y_m: f64,
    standing_z_m: f64,
    driven_axes: String,
    axis_i: Option<String>,
    axis_j: Option<String>,
    dof_names: String,
    dof_signs: String,
}

#[derive(Deserialize)]
struct MarkerRow {
    #[allow(dead_code)]
    nbr: usize,
    name: String,
    description: String,
    #[allow(dead_code)]
    printed_segment: String,
    body: String,
    standing_x_m: f64,
    standing_y_m: f64,
    standing_z_m: f64,
}

/// The rows of a data table (e.g. "model/joints.csv").
pub(crate) fn read_csv<T: for<'de> Deserialize<'de>>(files: &crate::data::Files, rel: &str) -> Result<Vec<T>> {
    let (path, text) = files.read(rel)?;
    let mut rdr = csv::Reader::from_reader(text.as_bytes());
    let mut out = Vec::new();
    for (i, rec) in rdr.deserialize().enumerate() {
        out.push(rec.map_err(|e| Error::format(&path, format!("line {}", i + 2), e.to_string()))?);
    }
    Ok(out)
}

fn axis_vec(s: &str) -> Option<Vec3> {
    match s.trim() {
        "x" => Some(Vec3::x()),
        "y" => Some(Vec3::y()),
        "z" => Some(Vec3::z()),
        _ => None,
    }
}

/// The base segment (the pelvis) and an order of the joints in which every proximal body
/// comes before its distal one; the topology checked: a tree of 16 segments, 15 joints,
/// 41 DOF.
fn tree_of(segments: &[Segment], joints: &[JointDef]) -> Result<(usize, Vec<usize>)> {
    let base = segments
        .iter()
        .position(|s| s.key == "pelvis")
        .ok_or_else(|| Error::Trial("model has no 'pelvis' segment".into()))?;
    // Tree check: every segment but the base is the distal body of exactly one joint.
    let path = std::path::Path::new("data/model/joints.csv");
    for (k, s) in segments.iter().enumerate() {
        let n = joints.iter().filter(|j| j.distal == k).count();
        if (k == base && n != 0) || (k != base && n != 1) {
            return Err(Error::format(
                path,
                "topology",
                format!("segment {} is the distal body of {n} joints", s.key),
            ));
        }
    }
    let mut tree_order = Vec::new();
    let mut placed = vec![false; segments.len()];
    placed[base] = true;
    while tree_order.len() < joints.len() {
        let before = tree_order.len();
        for (ji, j) in joints.iter().enumerate() {
            if !tree_order.contains(&ji) && placed[j.proximal] {
                placed[j.distal] = true;
                tree_order.push(ji);
            }
        }
        if tree_order.len() == before {
            return Err(Error::format(
                path,
                "topology",
                "joints do not form a tree rooted at the pelvis",
            ));
        }
    }
    let dof: usize = 6 + joints.iter().map(|j| j.driven_axes.len()).sum::<usize>();
    if segments.len() != 16 || joints.len() != 15 || dof != 41 {
        return Err(Error::format(
            path,
            "topology",
            format!(
                "{} segments, {} joints, {dof} DOF (expected 16, 15, 41)",
                segments.len(),
                joints.len()
            ),
        ));
    }
    Ok((base, tree_order))
}

impl Named {
    /// The joints and segments referred to by role, each named when missing.
    fn resolve(segments: &[Segment], joints: &[JointDef]) -> Result<Named> {
        let path = std::path::Path::new("data/model/joints.csv");
        let joint = |key: &str| {
            joints
                .iter()
                .position(|j| j.key == key)
                .ok_or_else(|| Error::format(path, "key", format!("the model needs a joint '{key}'")))
        };
        let seg_path = std::path::Path::new("data/model/segments.csv");
        let segment = |key: &str| {
            segments
                .iter()
                .position(|s| s.key == key)
                .ok_or_else(|| Error::format(seg_path, "key", format!("the model needs a segment '{key}'")))
        };
        Ok(Named {
            r_hip: joint("r_hip")?,
            r_knee: joint("r_knee")?,
            r_ankle: joint("r_ankle")?,
            l_hip: joint("l_hip")?,
            l_knee: joint("l_knee")?,
            l_ankle: joint("l_ankle")?,
            r_foot: segment("r_foot")?,
            l_foot: segment("l_foot")?,
            r_shank: segment("r_shank")?,
            r_thigh: segment("r_thigh")?,
        })
    }
}

impl ModelTables {
    /// The tables of `data`, read once per source (see [`ModelTables::load`]).
    pub fn of(data: &crate::data::Data) -> Result<Arc<ModelTables>> {
        data.cached(ModelTables::load)
    }
    /// The process's tables (embedded, or `GAITLAB_DATA`), read once.
    pub fn process() -> Result<Arc<ModelTables>> {
        ModelTables::of(crate::data::Data::process())
    }
    /// Read model/*.csv of `files` and check the topology (16 bodies, 15 joints, 41 DOF, a
    /// tree).
    pub fn load(files: &Arc<crate::data::Files>) -> Result<ModelTables> {
        let seg_rows: Vec<SegmentRow> = read_csv(files, "model/segments.csv")?;
        let joint_rows: Vec<JointRow> = read_csv(files, "model/joints.csv")?;
        let marker_rows: Vec<MarkerRow> = read_csv(files, "model/markers.csv")?;
        let seg_index = |k: &str, what: &str| -> Result<usize> {
            seg_rows.iter().position(|s| s.key == k).ok_or_else(|| {
                Error::format(
                    std::path::Path::new("data/model"),
                    what.to_string(),
                    format!("unknown segment '{k}'"),
                )
            })
        };
        let mut joints = Vec::new();
        for (i, r) in joint_rows.iter().enumerate() {
            let at = format!("joints.csv line {}", i + 2);
            let ty = match r.ty.as_str() {
                "spherical" => JointType::Spherical,
                "universal" => JointType::Universal,
                "revolute" => JointType::Revolute,
                t => {
                    return Err(Error::format(
                        std::path::Path::new("data/model/joints.csv"),
                        at,
                        format!("unknown joint type '{t}'"),
                    ));
                }
            };
            let driven: Vec<usize> = r
                .driven_axes
                .split_whitespace()
                .filter_map(|s| s.parse().ok())
                .collect();
            let signs: Vec<f64> = r.dof_signs.split_whitespace().filter_map(|s| s.parse().ok()).collect();
            let names: Vec<String> = r.dof_names.split_whitespace().map(str::to_string).collect();
            if driven.len() != r.dof || signs.len() != r.dof || names.len() != r.dof {
                return Err(Error::format(
                    std::path::Path::new("data/model/joints.csv"),
                    at,
                    format!(
                        "{} DOF but {} driven axes, {} names, {} signs",
                        r.dof,
                        driven.len(),
                        names.len(),
                        signs.len()
                    ),
                ));
            }
            joints.push(JointDef {
                id: r.id,
                key: r.key.clone(),
                name: r.name.clone(),
                ty,
                proximal: seg_index(&r.proximal, &at)?,
                distal: seg_index(&r.distal, &at)?,
                standing: Vec3::new(r.standing_x_m, r.standing_y_m, r.standing_z_m),
                driven_axes: driven,
                axis_i: r.axis_i.as_deref().and_then(axis_vec),
                axis_j: r.axis_j.as_deref().and_then(axis_vec),
                dof_names: names,
                dof_signs: signs,
            });
        }
        let joint_index = |k: &str| joints.iter().position(|j: &JointDef| j.key == k);
        let mut segments = Vec::new();
        for (i, r) in seg_rows.iter().enumerate() {
            let mut origin = Vec::new();
            for k in r.com_origin.split('+') {
                origin.push(joint_index(k).ok_or_else(|| {
                    Error::format(
                        std::path::Path::new("data/model/segments.csv"),
                        format!("line {}", i + 2),
                        format!("unknown joint '{k}' in com_origin"),
                    )
                })?);
            }
            segments.push(Segment {
                id: r.id,
                key: r.key.clone(),
                name: r.name.clone(),
                mass_kg: r.mass_kg,
                length_m: r.length_m,
                length2_m: r.length2_m,
                com_standing: Vec3::new(r.standing_com_x_m, r.standing_com_y_m, r.standing_com_z_m),
                inertia: Vec3::new(r.ixi, r.ieta, r.izeta) * 1e-2,
                com_origin: origin,
            });
        }
        let markers = marker_rows
            .iter()
            .enumerate()
            .map(|(i, r)| {
                Ok(MarkerDef {
                    name: r.name.clone(),
                    description: r.description.clone(),
                    body: seg_index(&r.body, &format!("markers.csv line {}", i + 2))?,
                    standing: Vec3::new(r.standing_x_m, r.standing_y_m, r.standing_z_m),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let (base, tree_order) = tree_of(&segments, &joints)?;
        let named = Named::resolve(&segments, &joints)?;
        Ok(ModelTables {
            segments,
            joints,
            markers,
            base,
            tree_order,
            named,
            files: files.clone(),
        })
    }

    /// Total mass of the reference model (kg).
    pub fn total_mass(&self) -> f64 {
        self.segments.iter().map(|s| s.mass_kg).sum()
    }
    /// Segment index by key.
    pub fn segment(&self, key: &str) -> Option<usize> {
        self.segments.iter().position(|s| s.key == key)
    }
    /// Joint index by key.
    pub fn joint(&self, key: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.key == key)
    }
    /// Standing position of a segment's CoM origin (joint centre or midpoint of two).
    pub fn com_origin_standing(&self, seg: usize) -> Vec3 {
        let o = &self.segments[seg].com_origin;
        o.iter().map(|&j| self.joints[j].standing).sum::<Vec3>() / o.len() as f64
    }
    /// The joint whose distal body is `seg` (None for the base).
    pub fn parent_joint(&self, seg: usize) -> Option<usize> {
        self.joints.iter().position(|j| j.distal == seg)
    }
    /// Names of the 41 driven coordinates (base first), e.g. "r_hip_flexion".
    pub fn dof_names(&self) -> Vec<String> {
        let mut v: Vec<String> = [
            "pelvis_tx_m",
            "pelvis_ty_m",
            "pelvis_tz_m",
            "pelvis_tilt",
            "pelvis_list",
            "pelvis_rotation",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for j in &self.joints {
            for n in &j.dof_names {
                v.push(format!("{}_{n}", j.key));
            }
        }
        v
    }
}

/// Per-body constants of the subject's model.
#[derive(Debug, Clone)]
pub struct Body {
    pub key: String,
    pub mass_kg: f64,
    /// Principal moments (kg·m²).
    pub inertia: Vec3,
    /// Length factor ϑ_L of the segment.
    pub length_factor: f64,
}

/// The model scaled to a subject, with joint centres in body frames.
#[derive(Debug, Clone)]
pub struct ScaledModel {
    pub tables: Arc<ModelTables>,
    pub bodies: Vec<Body>,
    /// Joint centre in the proximal body frame (s'_i) and in the distal body frame (s'_j).
    pub joint_centres: Vec<(Vec3, Vec3)>,
    /// ϑ_m.
    pub mass_factor: f64,
    /// The knees' centre slide in the thigh (gait2392's), None for hinge knees (the thesis').
    pub knee_slide: Option<std::sync::Arc<crate::multibody::joints::Slide>>,
    /// The subject's declared height (m), when the trial gives one.
    pub height_m: Option<f64>,
}

#[derive(serde::Deserialize)]
struct SlideRow {
    axis: String,
    knot: usize,
    knee_angle_rad: f64,
    value_m: f64,
}

/// Hip-to-knee distance of the thigh the slide table is given for (Table 5.1's reference
/// thigh, data/model/muscle_frames.csv).
const SLIDE_REFERENCE_THIGH_M: f64 = 0.4312;

impl ScaledModel {
    /// Scale the reference model: per-segment length factors, one mass factor; inertia
    /// factor ϑ_m ϑ_L² (thesis §3.4). Joint centres from the standing geometry.
    pub fn scaled(tables: Arc<ModelTables>, length_factors: &[f64], mass_kg: f64) -> ScaledModel {
        let mass_factor = mass_kg / tables.total_mass();
        let bodies = tables
            .segments
            .iter()
            .zip(length_factors)
            .map(|(s, &l)| Body {
                key: s.key.clone(),
                mass_kg: s.mass_kg * mass_factor,
                inertia: s.inertia * (mass_factor * l * l),
                length_factor: l,
            })
            .collect();
        let joint_centres = tables
            .joints
            .iter()
            .map(|j| {
                let si = (j.standing - tables.segments[j.proximal].com_standing) * length_factors[j.proximal];
                let sj = (j.standing - tables.segments[j.distal].com_standing) * length_factors[j.distal];
                (si, sj)
            })
            .collect();
        ScaledModel {
            tables,
            bodies,
            joint_centres,
            mass_factor,
            knee_slide: None,
            height_m: None,
        }
    }

    /// Total mass (kg).
    pub fn mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.mass_kg).sum()
    }

    /// Multibody joint kind of joint `j`.
    pub fn joint_kind(&self, j: usize) -> JointKind {
        let d = &self.tables.joints[j];
        match d.ty {
            JointType::Spherical => JointKind::Spherical,
            JointType::Universal => JointKind::Universal {
                h_i: d.axis_i.unwrap_or(Vec3::z()),
                h_j: d.axis_j.unwrap_or(Vec3::y()),
            },
            JointType::Revolute => {
                let w = d.axis_j.unwrap_or(Vec3::z());
                // Two unit vectors of the proximal body perpendicular to the axis.
                let k1 = if w.x.abs() < 0.9 { Vec3::x() } else { Vec3::y() };
                let k1 = (k1 - w * w.dot(&k1)).normalize();
                let k2 = w.cross(&k1);
                JointKind::Revolute {
                    w_j: w,
                    k1_i: k1,
                    k2_i: k2,
                }
            }
        }
    }

    /// Give both knees gait2392's sliding centre (data/model/knee_slide_gait2392.csv), scaled
    /// by the subject's thigh length (hip to knee centre) over the table's reference thigh.
    pub fn set_sliding_knees(&mut self) -> Result<()> {
        let path = std::path::Path::new("data/model/knee_slide_gait2392.csv");
        let rows: Vec<SlideRow> = read_csv(&self.tables.files, "model/knee_slide_gait2392.csv")?;
        let spline = |axis: &str| {
            let mut r: Vec<&SlideRow> = rows.iter().filter(|r| r.axis == axis).collect();
            r.sort_by_key(|r| r.knot);
            let x: Vec<f64> = r.iter().map(|r| r.knee_angle_rad).collect();
            let y: Vec<f64> = r.iter().map(|r| r.value_m).collect();
            crate::multibody::spline::SimmSpline::new(&x, &y)
                .ok_or_else(|| Error::format(path, format!("axis {axis}"), "at least 2 knots with increasing angles"))
        };
        let n = self.tables.named;
        let thigh = (self.joint_centres[n.r_hip].1 - self.joint_centres[n.r_knee].0).norm();
        self.knee_slide = Some(std::sync::Arc::new(crate::multibody::joints::Slide {
            x: spline("x")?,
            y: spline("y")?,
            scale: thigh / SLIDE_REFERENCE_THIGH_M,
        }));
        Ok(())
    }

    /// The slide of joint `ji`'s centre, if it has one (the knees with sliding knees).
    pub fn slide_of(&self, ji: usize) -> Option<std::sync::Arc<crate::multibody::joints::Slide>> {
        let n = self.tables.named;
        if ji == n.r_knee || ji == n.l_knee {
            self.knee_slide.clone()
        } else {
            None
        }
    }

    /// Forward kinematics: base pose and the full Cardan angles of every joint
    /// (undriven angles are ignored, i.e. held at 0).
    pub fn forward_kinematics(&self, base_r: &Vec3, base_a: &Mat3, angles: &[Vec3]) -> Config {
        let t = &self.tables;
        let mut rot = vec![Mat3::identity(); t.segments.len()];
        let mut pos = vec![Vec3::zeros(); t.segments.len()];
        rot[t.base] = *base_a;
        pos[t.base] = *base_r;
        for &ji in &t.tree_order {
            let j = &t.joints[ji];
            let mut th = Vec3::zeros();
            for &ax in &j.driven_axes {
                th[ax] = angles[ji][ax];
            }
            let (mut si, sj) = self.joint_centres[ji];
            if let Some(s) = self.slide_of(ji) {
                si += s.at(th.x).0;
            }
            rot[j.distal] = rot[j.proximal] * rotation_zxy(&th);
            pos[j.distal] = pos[j.proximal] + rot[j.proximal] * si - rot[j.distal] * sj;
        }
        Config {
            poses: pos.iter().zip(&rot).map(|(r, a)| Pose::from_matrix(*r, a)).collect(),
        }
    }

    /// The 96 × 96 constraint system: 55 joint rows, 35 joint-driver rows, 6 base rows.
    pub fn system(&self, targets: &DriverTargets) -> System {
        let t = &self.tables;
        let mut c: Vec<Box<dyn Constraint>> = Vec::new();
        for (ji, j) in t.joints.iter().enumerate() {
            let (si, sj) = self.joint_centres[ji];
            c.push(Box::new(Joint {
                name: j.key.clone(),
                i: Some(j.proximal),
                j: j.distal,
                si,
                sj,
                kind: self.joint_kind(ji),
                slide: self.slide_of(ji),
            }));
        }
        for (ji, j) in t.joints.iter().enumerate() {
            c.push(Box::new(CardanDriver {
                name: j.key.clone(),
                i: Some(j.proximal),
                j: j.distal,
                axes: j.driven_axes.clone(),
                targets: targets.joints[ji].clone(),
                is_base: false,
            }));
        }
        c.push(Box::new(PositionDriver {
            name: "pelvis position".into(),
            j: t.base,
            targets: targets.base_position.clone(),
        }));
        c.push(Box::new(CardanDriver {
            name: "pelvis orientation".into(),
            i: None,
            j: t.base,
            axes: vec![0, 1, 2],
            targets: targets.base_rotation.to_vec(),
            is_base: true,
        }));
        System::new(t.segments.len(), c)
    }

    /// The constraint system for `targets` built once, with its named layout and its tree
    /// pattern: what every frame of a motion is solved with.
    pub fn workspace(&self, targets: &DriverTargets) -> Workspace {
        let system = self.system(targets);
        let nj = self.tables.joints.len();
        let range = |c: usize| system.offset(c)..system.offset(c) + system.constraints[c].rows();
        let layout = ConstraintLayout {
            joints: (0..nj).map(range).collect(),
            drivers: (nj..2 * nj).map(range).collect(),
            base_position: range(2 * nj),
            base_rotation: range(2 * nj + 1),
        };
        let pattern = TreePattern::of(&system).map(Arc::new);
        Workspace {
            system,
            layout,
            pattern,
        }
    }
}

/// Where each constraint's rows are in Φ (the order [`ScaledModel::system`] stacks them:
/// joints, drivers, base position, base orientation), by name instead of index arithmetic.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConstraintLayout {
    joints: Vec<std::ops::Range<usize>>,
    drivers: Vec<std::ops::Range<usize>>,
    base_position: std::ops::Range<usize>,
    base_rotation: std::ops::Range<usize>,
}

impl ConstraintLayout {
    /// Rows of joint `ji` (reaction forces and couples).
    pub fn joint(&self, ji: usize) -> std::ops::Range<usize> {
        self.joints[ji].clone()
    }
    /// Rows of the driver of joint `ji` (one per driven axis: the joint torques).
    pub fn driver(&self, ji: usize) -> std::ops::Range<usize> {
        self.drivers[ji].clone()
    }
    /// Rows of the base position driver.
    pub fn base_position(&self) -> std::ops::Range<usize> {
        self.base_position.clone()
    }
    /// Rows of the base orientation driver.
    pub fn base_rotation(&self) -> std::ops::Range<usize> {
        self.base_rotation.clone()
    }
}

/// The per-motion workspace: the constraint system, its layout and its tree pattern.
#[derive(Debug)]
pub struct Workspace {
    pub system: System,
    pub layout: ConstraintLayout,
    pub pattern: Option<Arc<TreePattern>>,
}

/// Prescribed histories of the 41 driven coordinates.
#[derive(Debug, Clone)]
pub struct DriverTargets {
    /// Pelvis CoM x, y, z (m).
    pub base_position: [Arc<dyn TimeFunction>; 3],
    /// Pelvis Cardan angles relative to the lab (rad).
    pub base_rotation: [Arc<dyn TimeFunction>; 3],
    /// Per joint, one history per driven axis (rad).
    pub joints: Vec<Vec<Arc<dyn TimeFunction>>>,
}

impl DriverTargets {
    /// Prescribed Cardan angles of every joint at time `t` (undriven axes 0), for
    /// [`ScaledModel::forward_kinematics`].
    pub fn joint_angles(&self, tables: &ModelTables, t: f64) -> Vec<Vec3> {
        tables
            .joints
            .iter()
            .zip(&self.joints)
            .map(|(j, f)| {
                let mut th = Vec3::zeros();
                for (&ax, f) in j.driven_axes.iter().zip(f) {
                    th[ax] = f.eval3(t).0;
                }
                th
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_load_and_are_self_consistent() {
        let t = ModelTables::process().unwrap();
        assert!((t.total_mass() - 81.516).abs() < 1e-9);
        // Joint centres chain with the segment lengths of Table 3.1.
        let y = |k: &str| t.joints[t.joint(k).unwrap()].standing.y;
        let len = |k: &str| t.segments[t.segment(k).unwrap()].length_m;
        assert!((y("r_knee") - y("r_ankle") - len("r_shank")).abs() < 1e-12);
        assert!((y("r_hip") - y("r_knee") - len("r_thigh")).abs() < 1e-12);
        assert!((y("back") - y("r_hip") - len("pelvis")).abs() < 1e-12);
        assert!((y("torso_neck") - y("back") - len("thorax")).abs() < 1e-12);
        assert!((y("r_shoulder") - y("r_elbow") - len("r_upper_arm")).abs() < 1e-12);
        assert!((y("r_elbow") - y("r_wrist") - len("r_forearm")).abs() < 1e-12);
        assert!((y("neck_head") - y("torso_neck") - len("neck")).abs() < 1e-12);
        assert!((y("r_ankle") - len("r_foot")).abs() < 1e-12, "ankle height = foot L1");
        // The (corrected) CoM distances agree with the standing positions.
        let (path, text) = crate::data::Files::embedded().read("model/segments.csv").unwrap();
        let mut rdr = csv::Reader::from_reader(text.as_bytes());
        for (k, row) in rdr.deserialize::<SegmentRow>().enumerate() {
            let row = row.unwrap();
            let d = (t.segments[k].com_standing - t.com_origin_standing(k)).norm();
            let expect = if row.key == "head" {
                (row.com_distance_m.powi(2) + row.com_distance2_m.unwrap().powi(2)).sqrt()
            } else {
                row.com_distance_m
            };
            assert!(
                (d - expect).abs() < 1e-9,
                "{} ({}): standing CoM offset {d} vs d = {expect}",
                row.key,
                path.display()
            );
        }
        assert_eq!(t.dof_names().len(), 41);
    }

    #[test]
    fn forward_kinematics_satisfies_every_joint() {
        let t = ModelTables::process().unwrap();
        let m = ScaledModel::scaled(t.clone(), &[1.03; 16], 75.0);
        let angles: Vec<Vec3> = (0..15).map(|k| Vec3::new(0.1 * k as f64, -0.05, 0.2)).collect();
        let q = m.forward_kinematics(
            &Vec3::new(0.3, 1.0, 0.1),
            &rotation_zxy(&Vec3::new(0.1, 0.05, -0.2)),
            &angles,
        );
        for (ji, j) in t.joints.iter().enumerate() {
            let (si, sj) = m.joint_centres[ji];
            let d = q.poses[j.proximal].point(&si) - q.poses[j.distal].point(&sj);
            assert!(d.norm() < 1e-12, "{}", j.key);
        }
        assert!((m.mass() - 75.0).abs() < 1e-9);
    }
}
