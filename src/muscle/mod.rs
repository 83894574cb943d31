//! The 43 Hill-type muscles of the right leg (thesis Chapter 5): the table of
//! data/model/muscles.csv, scaling to the subject, path geometry and the Hill curves.
//!
//! - [`MuscleTables`]: Table 5.1 (corrected, see data/model/CORRECTIONS.md), the frames its
//!   coordinates are expressed in (data/model/muscle_frames.csv) and the anatomical actions
//!   used to test moment-arm signs (data/model/muscle_actions.csv).
//! - [`scaling`]: attachment points and L0, L_T scaled to the subject (Eqs. 5.13–5.17).
//! - [`path`]: musculotendon length, its Jacobian row and lengthening velocity.
//! - [`hill`]: force–length, force–velocity, passive element, pennation.
//! - [`geometry`]: per-frame lengths, velocities, Jacobians and moment arms over a motion.

pub mod calibration;
pub mod geometry;
pub mod hill;
pub mod path;
pub mod scaling;

pub mod stage;

pub use crate::multibody::spline;

use crate::error::{Error, Result};
use crate::math::Vec3;
use crate::model::ModelTables;
use serde::Deserialize;
use std::path::Path;

pub use geometry::MuscleGeometry;
pub use hill::{MuscleSettings, PathModel};
pub use scaling::{Muscle, MuscleSet};

/// A path point in a body: body index (into the model segments) and coordinates; a
/// conditional point is on the path only over a range of a joint angle, a moving point's
/// coordinates are functions of a joint angle (gait2392's quadriceps insertions).
#[derive(Debug, Clone, PartialEq)]
pub struct PathPoint {
    pub body: usize,
    /// Coordinates (for a moving point: at the angle 0).
    pub local: Vec3,
    pub depends: Option<std::sync::Arc<Dependency>>,
}

/// A joint angle a path point depends on: the first Cardan angle (about the proximal body's
/// z axis: flexion at the hip, −flexion at the knee; gait2392's hip_flexion_r and
/// knee_angle_r) of `distal` relative to `proximal`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coordinate {
    pub proximal: usize,
    pub distal: usize,
}

/// How a path point depends on a joint angle.
#[derive(Debug, Clone, PartialEq)]
pub enum Dependency {
    /// On the path while min ≤ angle ≤ max (rad).
    Conditional {
        coordinate: Coordinate,
        min_rad: f64,
        max_rad: f64,
    },
    /// Coordinates x, y, z as SimmSplines of the angle (rad → m).
    Moving {
        coordinate: Coordinate,
        splines: Box<[spline::SimmSpline; 3]>,
    },
}

impl PathPoint {
    /// A point fixed in its body.
    pub fn fixed(body: usize, local: Vec3) -> PathPoint {
        PathPoint {
            body,
            local,
            depends: None,
        }
    }

    /// The point mapped by local ↦ a + s (local − r) (scaling about an anchor), splines too.
    pub fn mapped(&self, r: Vec3, a: Vec3, s: f64) -> PathPoint {
        let depends = self.depends.as_ref().map(|d| {
            std::sync::Arc::new(match d.as_ref() {
                Dependency::Moving { coordinate, splines } => Dependency::Moving {
                    coordinate: *coordinate,
                    splines: Box::new(std::array::from_fn(|c| splines[c].affine(s, a[c] - s * r[c]))),
                }
                .clone(),
                other => other.clone(),
            })
        });
        PathPoint {
            body: self.body,
            local: a + (self.local - r) * s,
            depends,
        }
    }

    /// The coordinate the point depends on, if any.
    pub fn coordinate(&self) -> Option<Coordinate> {
        self.depends.as_ref().map(|d| match d.as_ref() {
            Dependency::Conditional { coordinate, .. } | Dependency::Moving { coordinate, .. } => *coordinate,
        })
    }

    /// Coordinates and their derivative with respect to the angle at `angle` (rad); None
    /// when a conditional point is off the path.
    pub fn local_at(&self, angle: f64) -> Option<(Vec3, Vec3)> {
        match self.depends.as_deref() {
            None => Some((self.local, Vec3::zeros())),
            Some(Dependency::Conditional { min_rad, max_rad, .. }) => {
                (*min_rad <= angle && angle <= *max_rad).then_some((self.local, Vec3::zeros()))
            }
            Some(Dependency::Moving { splines, .. }) => {
                let e: [(f64, f64); 3] = std::array::from_fn(|c| splines[c].eval(angle));
                Some((Vec3::new(e[0].0, e[1].0, e[2].0), Vec3::new(e[0].1, e[1].1, e[2].1)))
            }
        }
    }
}

/// One muscle as tabulated (Table 5.1 frames, reference model).
#[derive(Debug, Clone)]
pub struct MuscleDef {
    /// Short key (gait2392 style, right side implied), e.g. `soleus`.
    pub key: String,
    pub name: String,
    /// Maximum isometric force F0 (N).
    pub f0_n: f64,
    /// Pennation angle at optimal fibre length α0 (deg).
    pub pennation_deg: f64,
    /// Optimal fibre length L0 (m).
    pub l0_m: f64,
    /// Tendon (slack) length L_T (m).
    pub lt_m: f64,
    /// Origin, via points, insertion.
    pub points: Vec<PathPoint>,
    /// Corrections applied to the printed table (one per changed value).
    pub corrections: Vec<String>,
}

impl MuscleDef {
    /// A muscle's parameters, its path still empty (a table's first row of it).
    fn header(key: &str, name: &str, f0_n: f64, pennation_deg: f64, l0_m: f64, lt_m: f64) -> MuscleDef {
        MuscleDef {
            key: key.into(),
            name: name.into(),
            f0_n,
            pennation_deg,
            l0_m,
            lt_m,
            points: Vec::new(),
            corrections: Vec::new(),
        }
    }
}

/// Where a joint centre lies in a Table 5.1 body frame; `anchor` joints are the points the
/// body's attachment coordinates are scaled about.
#[derive(Debug, Clone)]
pub struct FrameJoint {
    pub body: usize,
    pub joint: usize,
    pub anchor: bool,
    pub position: Vec3,
}

/// A muscle action that must hold over the gait range of motion (moment-arm sign test).
#[derive(Debug, Clone)]
pub struct Action {
    pub muscle: String,
    /// Clinical DOF name, e.g. `r_ankle_dorsiflexion`.
    pub dof: String,
    /// +1: the muscle's pull increases the clinical angle; −1: decreases it.
    pub sign: f64,
    pub source: String,
}

/// The muscle tables of data/model.
#[derive(Debug, Clone)]
pub struct MuscleTables {
    pub muscles: Vec<MuscleDef>,
    pub frames: Vec<FrameJoint>,
    pub actions: Vec<Action>,
}

#[derive(Deserialize)]
struct PointRow {
    key: String,
    name: String,
    f0_n: f64,
    pennation_deg: f64,
    l0_m: f64,
    lt_m: f64,
    point: usize,
    body: String,
    x_m: f64,
    y_m: f64,
    z_m: f64,
    correction: String,
}

#[derive(Deserialize)]
struct FrameRow {
    body: String,
    joint: String,
    role: String,
    x_m: f64,
    y_m: f64,
    z_m: f64,
}

#[derive(Deserialize)]
struct ActionRow {
    key: String,
    dof: String,
    sign: f64,
    source: String,
}

#[derive(Deserialize)]
struct Gait2392Row {
    key: String,
    name: String,
    f0_n: f64,
    pennation_deg: f64,
    l0_m: f64,
    lt_m: f64,
    point: usize,
    body: String,
    kind: String,
    x_m: Option<f64>,
    y_m: Option<f64>,
    z_m: Option<f64>,
    coordinate: String,
    min_rad: Option<f64>,
    max_rad: Option<f64>,
}

#[derive(Deserialize)]
struct KnotRow {
    key: String,
    point: usize,
    axis: String,
    knot: usize,
    knee_angle_rad: f64,
    value_m: f64,
}

impl MuscleTables {
    /// Read and check the paths of `paths` and data/model/muscle_frames.csv and
    /// muscle_actions.csv.
    pub fn load_paths(model: &ModelTables, paths: PathModel) -> Result<MuscleTables> {
        let mut t = Self::load(model)?;
        if paths == PathModel::Gait2392 {
            t.muscles = load_gait2392(model, &t.muscles)?;
        }
        Ok(t)
    }

    /// Read and check data/model/muscles.csv (the thesis' paths), muscle_frames.csv and
    /// muscle_actions.csv.
    pub fn load(model: &ModelTables) -> Result<MuscleTables> {
        let path = Path::new("data/model/muscles.csv");
        let rows: Vec<PointRow> = crate::model::read_csv(&model.files, "model/muscles.csv")?;
        let mut muscles: Vec<MuscleDef> = Vec::new();
        for (i, r) in rows.iter().enumerate() {
            let at = format!("line {}", i + 2);
            let body = model
                .segment(&r.body)
                .ok_or_else(|| Error::format(path, &at, format!("unknown body '{}'", r.body)))?;
            let header = MuscleDef::header(&r.key, &r.name, r.f0_n, r.pennation_deg, r.l0_m, r.lt_m);
            let m = muscle_of_row(&mut muscles, path, &at, header, r.point)?;
            m.points.push(PathPoint::fixed(body, Vec3::new(r.x_m, r.y_m, r.z_m)));
            if !r.correction.trim().is_empty() {
                m.corrections
                    .push(format!("point {}: {}", r.point, r.correction.trim()));
            }
        }
        for m in &muscles {
            if m.points.len() < 2 {
                return Err(Error::format(path, &m.key, "a muscle path needs at least 2 points"));
            }
        }
        let fpath = Path::new("data/model/muscle_frames.csv");
        let frows: Vec<FrameRow> = crate::model::read_csv(&model.files, "model/muscle_frames.csv")?;
        let mut frames = Vec::new();
        for (i, r) in frows.iter().enumerate() {
            let at = format!("line {}", i + 2);
            let body = model
                .segment(&r.body)
                .ok_or_else(|| Error::format(fpath, &at, format!("unknown body '{}'", r.body)))?;
            let joint = model
                .joint(&r.joint)
                .ok_or_else(|| Error::format(fpath, &at, format!("unknown joint '{}'", r.joint)))?;
            let j = &model.joints[joint];
            if j.proximal != body && j.distal != body {
                return Err(Error::format(
                    fpath,
                    &at,
                    format!("{} does not touch {}", r.joint, r.body),
                ));
            }
            frames.push(FrameJoint {
                body,
                joint,
                anchor: match r.role.as_str() {
                    "anchor" => true,
                    "distal" => false,
                    o => {
                        return Err(Error::format(
                            fpath,
                            &at,
                            format!("role '{o}': expected anchor or distal"),
                        ));
                    }
                },
                position: Vec3::new(r.x_m, r.y_m, r.z_m),
            });
        }
        for m in &muscles {
            for p in &m.points {
                if !frames.iter().any(|f| f.body == p.body && f.anchor) {
                    return Err(Error::format(
                        fpath,
                        &m.key,
                        format!("no anchor joint for body {}", model.segments[p.body].key),
                    ));
                }
            }
        }
        let apath = Path::new("data/model/muscle_actions.csv");
        let arows: Vec<ActionRow> = crate::model::read_csv(&model.files, "model/muscle_actions.csv")?;
        let dofs = model.dof_names();
        let mut actions = Vec::new();
        for (i, r) in arows.into_iter().enumerate() {
            let at = format!("line {}", i + 2);
            if !muscles.iter().any(|m| m.key == r.key) {
                return Err(Error::format(apath, &at, format!("unknown muscle '{}'", r.key)));
            }
            if !dofs.contains(&r.dof) {
                return Err(Error::format(apath, &at, format!("unknown DOF '{}'", r.dof)));
            }
            actions.push(Action {
                muscle: r.key,
                dof: r.dof,
                sign: r.sign.signum(),
                source: r.source,
            });
        }
        Ok(MuscleTables {
            muscles,
            frames,
            actions,
        })
    }

    /// These right-leg tables with the left leg's appended: every muscle mirrored in the
    /// sagittal plane (z → −z, r_ bodies → l_, conditional and moving points following the
    /// left joints' angles), keys suffixed `_l`; the frames' and actions' left counterparts.
    pub fn with_left_leg(&self, model: &ModelTables) -> Result<MuscleTables> {
        let path = Path::new("data/model/muscle_frames.csv");
        let left_body = |b: usize| -> Result<usize> {
            let key = &model.segments[b].key;
            match key.strip_prefix("r_") {
                None => Ok(b),
                Some(rest) => model
                    .segment(&format!("l_{rest}"))
                    .ok_or_else(|| Error::format(path, key, "no left counterpart of this body")),
            }
        };
        let left_joint = |j: usize| -> Result<usize> {
            let key = &model.joints[j].key;
            match key.strip_prefix("r_") {
                None => Ok(j),
                Some(rest) => model
                    .joint(&format!("l_{rest}"))
                    .ok_or_else(|| Error::format(path, key, "no left counterpart of this joint")),
            }
        };
        let flip = |v: Vec3| Vec3::new(v.x, v.y, -v.z);
        let mut out = self.clone();
        for m in &self.muscles {
            let mut points = Vec::with_capacity(m.points.len());
            for p in &m.points {
                let depends = match p.depends.as_deref() {
                    None => None,
                    Some(d) => {
                        let mirror = |c: &Coordinate| -> Result<Coordinate> {
                            Ok(Coordinate {
                                proximal: left_body(c.proximal)?,
                                distal: left_body(c.distal)?,
                            })
                        };
                        Some(std::sync::Arc::new(match d {
                            Dependency::Conditional {
                                coordinate,
                                min_rad,
                                max_rad,
                            } => Dependency::Conditional {
                                coordinate: mirror(coordinate)?,
                                min_rad: *min_rad,
                                max_rad: *max_rad,
                            },
                            Dependency::Moving { coordinate, splines } => Dependency::Moving {
                                coordinate: mirror(coordinate)?,
                                splines: Box::new([
                                    splines[0].clone(),
                                    splines[1].clone(),
                                    splines[2].affine(-1.0, 0.0),
                                ]),
                            },
                        }))
                    }
                };
                points.push(PathPoint {
                    body: left_body(p.body)?,
                    local: flip(p.local),
                    depends,
                });
            }
            out.muscles.push(MuscleDef {
                key: format!("{}_l", m.key),
                name: format!("{} (left)", m.name),
                points,
                ..m.clone()
            });
        }
        for f in &self.frames {
            let (body, joint) = (left_body(f.body)?, left_joint(f.joint)?);
            if body == f.body && joint == f.joint {
                continue; // the pelvis lists both hips already
            }
            out.frames.push(FrameJoint {
                body,
                joint,
                anchor: f.anchor,
                position: flip(f.position),
            });
        }
        for a in &self.actions {
            out.actions.push(Action {
                muscle: format!("{}_l", a.muscle),
                dof: a.dof.replacen("r_", "l_", 1),
                sign: a.sign,
                source: a.source.clone(),
            });
        }
        Ok(out)
    }

    /// Index of a muscle by key.
    pub fn index(&self, key: &str) -> Option<usize> {
        self.muscles.iter().position(|m| m.key == key)
    }
}

/// The muscle a table row's point belongs to: a new muscle (its parameters checked) when the
/// key changes, the current one otherwise; the rows of a muscle must be contiguous and its
/// points numbered 1, 2, … in order.
fn muscle_of_row<'m>(
    muscles: &'m mut Vec<MuscleDef>,
    path: &Path,
    at: &str,
    header: MuscleDef,
    point: usize,
) -> Result<&'m mut MuscleDef> {
    if muscles.last().is_none_or(|m| m.key != header.key) {
        if muscles.iter().any(|m| m.key == header.key) {
            return Err(Error::format(
                path,
                at,
                format!("muscle '{}' is not contiguous", header.key),
            ));
        }
        let h = &header;
        if !(h.f0_n > 0.0 && h.l0_m > 0.0 && h.lt_m >= 0.0 && (0.0..60.0).contains(&h.pennation_deg)) {
            return Err(Error::format(
                path,
                at,
                format!(
                    "'{}': expected F0 > 0, L0 > 0, LT ≥ 0 and 0 ≤ α0 < 60°, got {}, {}, {}, {}",
                    h.key, h.f0_n, h.l0_m, h.lt_m, h.pennation_deg
                ),
            ));
        }
        muscles.push(header);
    }
    let Some(m) = muscles.last_mut() else {
        return Err(Error::format(path, at, "no muscle"));
    };
    if point != m.points.len() + 1 {
        return Err(Error::format(
            path,
            at,
            format!("'{}': point {point} follows point {}", m.key, m.points.len()),
        ));
    }
    Ok(m)
}

/// The gait2392 muscles (same keys and order as the thesis' table `thesis`).
fn load_gait2392(model: &ModelTables, thesis: &[MuscleDef]) -> Result<Vec<MuscleDef>> {
    let path = Path::new("data/model/muscles_gait2392.csv");
    let kpath = Path::new("data/model/moving_points_gait2392.csv");
    let rows: Vec<Gait2392Row> = crate::model::read_csv(&model.files, "model/muscles_gait2392.csv")?;
    let knots: Vec<KnotRow> = crate::model::read_csv(&model.files, "model/moving_points_gait2392.csv")?;
    let joint_of = |name: &str| -> Option<Coordinate> {
        let j = match name {
            "knee" => model.named.r_knee,
            "hip" => model.named.r_hip,
            _ => return None,
        };
        Some(Coordinate {
            proximal: model.joints[j].proximal,
            distal: model.joints[j].distal,
        })
    };
    let mut out: Vec<MuscleDef> = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        let at = format!("line {}", i + 2);
        let body = model
            .segment(&r.body)
            .ok_or_else(|| Error::format(path, &at, format!("unknown body '{}'", r.body)))?;
        let header = MuscleDef::header(&r.key, &r.name, r.f0_n, r.pennation_deg, r.l0_m, r.lt_m);
        let m = muscle_of_row(&mut out, path, &at, header, r.point)?;
        let coordinate = || {
            joint_of(&r.coordinate).ok_or_else(|| {
                Error::format(
                    path,
                    &at,
                    format!("coordinate '{}': expected knee or hip", r.coordinate),
                )
            })
        };
        let fixed = || match (r.x_m, r.y_m, r.z_m) {
            (Some(x), Some(y), Some(z)) => Ok(Vec3::new(x, y, z)),
            _ => Err(Error::format(
                path,
                &at,
                "a fixed or conditional point needs x_m, y_m and z_m",
            )),
        };
        let point = match r.kind.as_str() {
            "fixed" => PathPoint::fixed(body, fixed()?),
            "conditional" => {
                let (Some(min_rad), Some(max_rad)) = (r.min_rad, r.max_rad) else {
                    return Err(Error::format(
                        path,
                        &at,
                        "a conditional point needs min_rad and max_rad",
                    ));
                };
                PathPoint {
                    body,
                    local: fixed()?,
                    depends: Some(std::sync::Arc::new(Dependency::Conditional {
                        coordinate: coordinate()?,
                        min_rad,
                        max_rad,
                    })),
                }
            }
            "moving" => {
                let mut axes = Vec::new();
                for axis in ["x", "y", "z"] {
                    let mut k: Vec<&KnotRow> = knots
                        .iter()
                        .filter(|k| k.key == r.key && k.point == r.point && k.axis == axis)
                        .collect();
                    k.sort_by_key(|k| k.knot);
                    let x: Vec<f64> = k.iter().map(|k| k.knee_angle_rad).collect();
                    let y: Vec<f64> = k.iter().map(|k| k.value_m).collect();
                    axes.push(spline::SimmSpline::new(&x, &y).ok_or_else(|| {
                        Error::format(
                            kpath,
                            format!("{} point {} axis {axis}", r.key, r.point),
                            format!("{} knots: expected at least 2 with increasing angles", x.len()),
                        )
                    })?);
                }
                let [sx, sy, sz]: [spline::SimmSpline; 3] = axes
                    .try_into()
                    .map_err(|_| Error::format(kpath, &r.key, "three axes"))?;
                let at0 = Vec3::new(sx.eval(0.0).0, sy.eval(0.0).0, sz.eval(0.0).0);
                PathPoint {
                    body,
                    local: at0,
                    depends: Some(std::sync::Arc::new(Dependency::Moving {
                        coordinate: coordinate()?,
                        splines: Box::new([sx, sy, sz]),
                    })),
                }
            }
            o => {
                return Err(Error::format(
                    path,
                    &at,
                    format!("kind '{o}': expected fixed, conditional or moving"),
                ));
            }
        };
        m.points.push(point);
    }
    let keys: Vec<&str> = thesis.iter().map(|m| m.key.as_str()).collect();
    let got: Vec<&str> = out.iter().map(|m| m.key.as_str()).collect();
    if keys != got {
        return Err(Error::format(
            path,
            "muscles",
            "the gait2392 table must list the thesis table's muscles in its order",
        ));
    }
    Ok(out)
}
