//! Newton–Euler from the feet up on the independent segments: foot, shank, thigh of each
//! leg with Dempster's parameters as Plug-in Gait uses them (data/segments/
//! dempster-plug-in-gait.csv: mass fraction, centre of mass from the proximal joint, radius
//! of gyration about it; no inertia about the long axis), the plates' reaction on the foot
//! at its centre of pressure with its free moment. Velocities and accelerations are central
//! differences over the whole trial, so the analysed cycle's ends have neighbours.
//!
//! Each joint's moment is the one the proximal segment exerts on the distal one, about the
//! joint centre — the multibody model's definition — and Plug-in Gait reports it on the
//! distal segment's axes (the proximal tibia at the knee, the foot at the ankle);
//! the powers are M · (ω_distal − ω_proximal).

use super::{LegPoses, finite_mat};
use crate::dynamics::inverse::clinical_moment;
use crate::error::{Error, Result};
use crate::math::{Mat3, Vec3, is_finite3, nan3};
use crate::model::ModelTables;
use crate::signal::FootLoad;
use crate::trial::Side;
use serde::Deserialize;

const GRAVITY: Vec3 = Vec3::new(0.0, -9.81, 0.0);

#[derive(Debug, Clone, Deserialize)]
struct BspRow {
    segment: String,
    mass_fraction: f64,
    com_from_proximal: f64,
    radius_of_gyration: f64,
}

/// Dempster's parameters of thigh, shank and foot.
#[derive(Debug, Clone, Copy)]
pub struct BodySegments {
    /// [thigh, shank, foot]: (mass fraction, CoM from proximal / length, radius of gyration / length).
    pub rows: [(f64, f64, f64); 3],
}

impl BodySegments {
    /// From data/segments/dempster-plug-in-gait.csv.
    pub fn load(tables: &ModelTables) -> Result<BodySegments> {
        let rows: Vec<BspRow> = crate::model::read_csv(&tables.files, "segments/dempster-plug-in-gait.csv")?;
        let get = |name: &str| {
            rows.iter()
                .find(|r| r.segment == name)
                .map(|r| (r.mass_fraction, r.com_from_proximal, r.radius_of_gyration))
                .ok_or_else(|| {
                    Error::Trial(format!(
                        "data/segments/dempster-plug-in-gait.csv: no row for segment '{name}'"
                    ))
                })
        };
        Ok(BodySegments {
            rows: [get("thigh")?, get("shank")?, get("foot")?],
        })
    }
}

/// One joint's load at one frame.
#[derive(Debug, Clone, Copy)]
pub struct SegmentJointLoad {
    /// Force on the distal segment (N, global).
    pub force: Vec3,
    /// Moment on the distal segment about the joint centre (N·m, global).
    pub moment: Vec3,
    /// Clinical components on the distal segment's axes (N·m; gaitlab's signs: + extensor /
    /// plantarflexor, + abductor / evertor, + internal rotator).
    pub clinical: Vec3,
    /// M · ω_rel (W).
    pub power_w: f64,
}

/// The segments' inverse dynamics over the analysed frames.
#[derive(Debug, Clone)]
pub struct SegmentDynamics {
    pub body_mass_kg: f64,
    /// Per analysed frame, per joint of [`super::JOINTS`] (right hip, knee, ankle, left …).
    pub loads: Vec<[SegmentJointLoad; 6]>,
    /// Model joint index of each of [`super::JOINTS`].
    pub joints: [usize; 6],
    /// Plug-in Gait outputs (its units and signs: N·mm/kg, W/kg in z): `RHipMoment`, …
    pub outputs: Vec<(String, Vec<[f64; 3]>)>,
}

impl SegmentDynamics {
    /// A Plug-in Gait output by name.
    pub fn output(&self, name: &str) -> Option<&Vec<[f64; 3]>> {
        self.outputs.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }
    /// The load of a model joint at an analysed frame.
    pub fn load(&self, i: usize, joint: usize) -> Option<&SegmentJointLoad> {
        let j = self.joints.iter().position(|&x| x == joint)?;
        self.loads.get(i).map(|l| &l[j])
    }
}

/// Angular velocity (global) at frame k of a rotation track, by the central difference
/// log(R_{k+1} R_{k−1}ᵀ) / 2h (one-sided at the ends).
fn omega(track: &dyn Fn(usize) -> Mat3, n: usize, k: usize, h: f64) -> Vec3 {
    let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
    if a == b {
        return nan3();
    }
    let d = track(b) * track(a).transpose();
    let r = nalgebra::Rotation3::from_matrix_unchecked(d);
    r.scaled_axis() / ((b - a) as f64 * h)
}

fn derivative(v: &dyn Fn(usize) -> Vec3, n: usize, k: usize, h: f64) -> Vec3 {
    let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
    if a == b {
        return nan3();
    }
    (v(b) - v(a)) / ((b - a) as f64 * h)
}

/// Kinematic state of one segment at one frame.
struct State {
    com: Vec3,
    acc: Vec3,
    omega: Vec3,
    alpha: Vec3,
    axes: Mat3,
    mass: f64,
    /// Inertia about the CoM on the segment's Plug-in Gait axes (X, Y transverse; Z long).
    inertia: Vec3,
}

impl State {
    /// Rate of change of the angular momentum about the CoM (global).
    fn h_dot(&self) -> Vec3 {
        let i_g = self.axes * Mat3::from_diagonal(&self.inertia) * self.axes.transpose();
        i_g * self.alpha + self.omega.cross(&(i_g * self.omega))
    }
}

/// The segment's ends and rotation on its Plug-in Gait axes, per leg pose.
type Ends = fn(&LegPoses) -> (Vec3, Vec3, Mat3);
const SEGMENT_ENDS: [Ends; 3] = [
    |l| (l.hip, l.knee, l.thigh),
    |l| (l.knee, l.ankle, l.shank),
    |l| (l.ankle, l.toe, l.foot),
];

fn state(
    all: &[(Mat3, [LegPoses; 2])],
    side: usize,
    segment: usize,
    k: usize,
    h: f64,
    bsp: &BodySegments,
    mass_kg: f64,
) -> State {
    let n = all.len();
    let (m_frac, com_frac, k_frac) = bsp.rows[segment];
    let ends = SEGMENT_ENDS[segment];
    let com = |f: usize| {
        let (p, d, _) = ends(&all[f].1[side]);
        p + (d - p) * com_frac
    };
    let axes = |f: usize| ends(&all[f].1[side]).2;
    let (p, d, a) = ends(&all[k].1[side]);
    let length = (d - p).norm();
    let mass = m_frac * mass_kg;
    let i_t = mass * (k_frac * length).powi(2);
    let vel = |f: usize| derivative(&com, n, f, h);
    let w = |f: usize| omega(&axes, n, f, h);
    State {
        com: com(k),
        acc: derivative(&vel, n, k, h),
        omega: w(k),
        alpha: derivative(&w, n, k, h),
        axes: a,
        mass,
        inertia: Vec3::new(i_t, i_t, 0.0),
    }
}

/// The plates' reaction on one foot at frame k: force, CoP, free moment (about global y).
fn reaction(feet: &[FootLoad; 2], side: Side, k: usize) -> Option<(Vec3, Vec3, f64)> {
    let f = &feet[side.index()];
    (f.loaded.get(k).copied().unwrap_or(false)).then(|| (f.force[k], f.cop[k], f.free_moment[k]))
}

/// What Newton–Euler reads beside the poses and the reactions.
#[derive(Debug, Clone, Copy)]
pub struct Body<'a> {
    pub mass_kg: f64,
    pub segments: &'a BodySegments,
    /// The outputs' conversion to Plug-in Gait's conventions (data/vendor/plug-in-gait.csv).
    pub mapping: &'a [crate::vendor::MapRow],
}

/// Newton–Euler from the feet up at every analysed frame; `all` holds every trial frame's
/// poses (for the differences), `frames` the analysed ones, `feet` the loads on each foot at
/// the marker rate ([right, left]).
pub fn solve(
    tables: &ModelTables,
    all: &[(Mat3, [LegPoses; 2])],
    frames: &[usize],
    rate_hz: f64,
    feet: &[FootLoad; 2],
    body: &Body,
) -> Result<SegmentDynamics> {
    solve_with(tables, all, frames, rate_hz, &|side, k| reaction(feet, side, k), body)
}

/// The reaction on a foot at a frame, if loaded: force (N), CoP (m), free moment (N·m).
pub type Reaction<'a> = &'a dyn Fn(Side, usize) -> Option<(Vec3, Vec3, f64)>;

/// [`solve`] with the feet's reactions from `reaction` (a test's, or the plates').
pub fn solve_with(
    tables: &ModelTables,
    all: &[(Mat3, [LegPoses; 2])],
    frames: &[usize],
    rate_hz: f64,
    reaction: Reaction,
    body: &Body,
) -> Result<SegmentDynamics> {
    let (mass_kg, bsp) = (body.mass_kg, body.segments);
    let h = 1.0 / rate_hz;
    let joints = super::JOINTS.map(|k| tables.joint(k).unwrap_or(usize::MAX));
    if joints.contains(&usize::MAX) {
        return Err(Error::Trial("the model lacks a hip, knee or ankle joint".into()));
    }
    let blank = SegmentJointLoad {
        force: nan3(),
        moment: nan3(),
        clinical: nan3(),
        power_w: f64::NAN,
    };
    let mut loads = Vec::with_capacity(frames.len());
    for &k in frames {
        let mut frame = [blank; 6];
        let pelvis_omega = omega(&|f: usize| all[f].0, all.len(), k, h);
        for (s, side) in [Side::Right, Side::Left].into_iter().enumerate() {
            let leg = &all[k].1[s];
            let states: Vec<State> = (0..3).map(|seg| state(all, s, seg, k, h, bsp, mass_kg)).collect();
            // Distal load carried up: force and moment (about the distal joint) the distal
            // segment exerts on this one — at the foot, the plates'.
            let (mut f_dist, mut m_dist, mut at) = match reaction(side, k) {
                Some((f, cop, free)) => (f, Vec3::new(0.0, free, 0.0), cop),
                None => (Vec3::zeros(), Vec3::zeros(), leg.ankle),
            };
            // Foot (2), shank (1), thigh (0): the joint at each one's proximal end.
            let prox_centre = [leg.hip, leg.knee, leg.ankle];
            let omegas: Vec<Vec3> = states.iter().map(|st| st.omega).collect();
            for seg in (0..3).rev() {
                let st = &states[seg];
                let c = prox_centre[seg];
                let force = st.mass * (st.acc - GRAVITY) - f_dist;
                let moment = st.h_dot() - (c - st.com).cross(&force) - (at - st.com).cross(&f_dist) - m_dist;
                let distal_axes = match seg {
                    1 => leg.shank_proximal,
                    _ => st.axes,
                };
                let joint = s * 3 + seg;
                let proximal_omega = if seg == 0 { pelvis_omega } else { omegas[seg - 1] };
                frame[joint] = SegmentJointLoad {
                    force,
                    moment,
                    clinical: clinical_on(tables, joints[joint], &distal_axes, seg == 2, &moment),
                    power_w: moment.dot(&(st.omega - proximal_omega)),
                };
                // This segment pushes back on the one above with −force, −moment about c.
                f_dist = -force;
                m_dist = -moment;
                at = c;
            }
        }
        loads.push(frame);
    }
    let outputs = pig_outputs(tables, body.mapping, &loads, &joints, mass_kg);
    Ok(SegmentDynamics {
        body_mass_kg: mass_kg,
        loads,
        joints,
        outputs,
    })
}

/// A moment's clinical components on a distal segment's axes: its flexion (Y), ab/adduction
/// (X) and long (Z) axes of Plug-in Gait (the foot's X is dorsal, its long axis Z), placed as
/// gaitlab's JCS projections (ζ right, ξ anterior, η long) and given the joint's signs.
fn clinical_on(tables: &ModelTables, joint: usize, axes: &Mat3, foot: bool, m: &Vec3) -> Vec3 {
    if !finite_mat(axes) || !is_finite3(m) {
        return nan3();
    }
    let col = |i: usize| -> Vec3 { axes.column(i).into() };
    let (right, anterior, long) = if foot {
        (-col(1), -col(2), col(0))
    } else {
        (-col(1), col(0), col(2))
    };
    let proj = Vec3::new(right.dot(m), anterior.dot(m), long.dot(m));
    clinical_moment(&tables.joints[joint], &proj)
}

/// The loads as Plug-in Gait outputs (N·mm/kg; W/kg in z) through data/vendor/plug-in-gait.csv.
fn pig_outputs(
    tables: &ModelTables,
    mapping: &[crate::vendor::MapRow],
    loads: &[[SegmentJointLoad; 6]],
    joints: &[usize; 6],
    mass_kg: f64,
) -> Vec<(String, Vec<[f64; 3]>)> {
    let mut out: Vec<(String, Vec<[f64; 3]>)> = Vec::new();
    for row in mapping {
        if row.kind == crate::vendor::Quantity::Angle {
            continue;
        }
        let Some(j) = tables
            .joint(&row.joint)
            .and_then(|ji| joints.iter().position(|&x| x == ji))
        else {
            continue;
        };
        let c = row.component_index();
        let k = match out.iter().position(|(n, _)| *n == row.output) {
            Some(k) => k,
            None => {
                out.push((row.output.clone(), vec![[0.0; 3]; loads.len()]));
                out.len() - 1
            }
        };
        for (i, l) in loads.iter().enumerate() {
            let ours = match row.kind {
                crate::vendor::Quantity::Power => l[j].power_w / mass_kg,
                _ => l[j].clinical[row.plane.min(2)] / mass_kg,
            };
            out[k].1[i][c] = ours / (row.sign * row.scale);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    fn rot(axis: Vec3, rad: f64) -> Mat3 {
        Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), rad).into_inner()
    }

    #[test]
    fn the_central_difference_of_a_steady_turn_is_its_angular_velocity() {
        let w = Vec3::new(0.3, -1.2, 2.0);
        let r0 = rot(Vec3::new(1.0, 0.2, 0.0), 0.4);
        let track = |k: usize| rot(w, w.norm() * k as f64 * 0.01 / w.norm() * w.norm()) * r0;
        let got = omega(&track, 10, 5, 0.01);
        assert!((got - w).norm() < 1e-9, "{got:?}");
    }

    /// A leg standing still on a plate: Newton's law for the whole leg — the hip force
    /// holds the ground reaction and the three segments' weight — and for the foot, whose
    /// ankle moment balances the reaction's and the foot's weight's.
    #[test]
    fn a_still_leg_on_a_plate_balances_the_reaction_and_its_weight() {
        let tables = ModelTables::process().unwrap();
        let bsp = BodySegments::load(&tables).unwrap();
        let mass = 70.0;
        let pig = |a: Mat3| super::super::pig_axes(&a);
        let foot_isb = Mat3::identity();
        let leg = LegPoses {
            thigh: pig(rot(Vec3::z(), 0.2)),
            shank: pig(rot(Vec3::z(), -0.1)),
            shank_proximal: pig(rot(Vec3::z(), -0.1)),
            foot: super::super::pig_foot_axes(&foot_isb),
            hip: Vec3::new(0.0, 0.9, 0.1),
            knee: Vec3::new(0.08, 0.5, 0.1),
            ankle: Vec3::new(0.04, 0.08, 0.1),
            toe: Vec3::new(0.19, 0.03, 0.12),
        };
        let all = vec![(pig(Mat3::identity()), [leg, leg]); 7];
        let grf = Vec3::new(30.0, 650.0, -15.0);
        let cop = Vec3::new(0.1, 0.0, 0.11);
        let free = 1.5;
        let reaction = |side: Side, _k: usize| (side == Side::Right).then_some((grf, cop, free));
        let mapping = crate::vendor::mapping(&tables).unwrap();
        let body = Body {
            mass_kg: mass,
            segments: &bsp,
            mapping: &mapping,
        };
        let d = solve_with(&tables, &all, &[3], 100.0, &reaction, &body).unwrap();
        let weight: f64 = bsp.rows.iter().map(|r| r.0 * mass * 9.81).sum();
        let hip = d.loads[0][0].force;
        let expect = -grf + Vec3::new(0.0, weight, 0.0);
        assert!((hip - expect).norm() < 1e-9, "hip force {hip:?} against {expect:?}");
        // The ankle moment on the foot about the ankle centre.
        let (m_foot, c_foot) = (bsp.rows[2].0 * mass, bsp.rows[2].1);
        let com = leg.ankle + (leg.toe - leg.ankle) * c_foot;
        let expect_m =
            -(cop - leg.ankle).cross(&grf) - Vec3::new(0.0, free, 0.0) - (com - leg.ankle).cross(&(m_foot * GRAVITY));
        let m = d.loads[0][2].moment;
        assert!((m - expect_m).norm() < 1e-9, "ankle moment {m:?} against {expect_m:?}");
        // A still joint does no work; the unloaded left leg carries only its own weight.
        assert!(d.loads[0].iter().all(|l| l.power_w.abs() < 1e-9));
        assert!((d.loads[0][3].force - Vec3::new(0.0, weight, 0.0)).norm() < 1e-9);
    }
}
