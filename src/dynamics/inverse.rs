//! Determinate inverse dynamics: Φ_qᵀ λ = g − M v̇ per frame; multipliers turned into joint
//! reaction forces, intersegmental moments (resolved on the joint coordinate system) and
//! the residual wrench on the base body.

use super::{FootReaction, force_vector, mass_times};
use crate::error::{Error, Result};
use crate::kinematics::Motion;
use crate::math::{Mat3, Vec3};
use crate::multibody::drivers::{b_matrix, cardan_zxy};
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

/// Inverse-dynamics settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DynamicsSettings {
    /// Apply the free moment of the ground reaction (the thesis omits it). Default on.
    pub free_moment: bool,
}

impl Default for DynamicsSettings {
    fn default() -> Self {
        DynamicsSettings { free_moment: true }
    }
}

/// The intersegmental wrench at one joint: exerted by the proximal on the distal body.
#[derive(Debug, Clone, Copy)]
pub struct JointLoad {
    /// Reaction force on the distal body (N, global).
    pub force: Vec3,
    /// Moment about the joint centre on the distal body (N·m, global).
    pub moment: Vec3,
    /// Joint centre (m, global).
    pub centre: Vec3,
    /// Moment projected on the joint coordinate system axes (ζ_i, floating, η_j), N·m.
    pub jcs: Vec3,
}

/// Inverse dynamics of one frame.
#[derive(Debug, Clone)]
pub struct FrameDynamics {
    pub joints: Vec<JointLoad>,
    /// Residual force on the base body (N, global): what an external agent must apply.
    pub residual_force: Vec3,
    /// Residual moment about the base CoM (N·m, global).
    pub residual_moment: Vec3,
    /// ‖Φ_qᵀλ − (g − M v̇)‖∞.
    pub equation_residual: f64,
    /// Multipliers λ.
    pub lambda: DVector<f64>,
    /// Right-hand side g − M v̇.
    pub rhs: DVector<f64>,
    pub reactions: Vec<FootReaction>,
}

/// Joint coordinate system axes (global) of joint (i → j): columns ζ_i, floating, η_j.
pub fn jcs_axes(ai: &Mat3, aj: &Mat3) -> Mat3 {
    let th = cardan_zxy(&(ai.transpose() * aj));
    ai * b_matrix(&th)
}

/// Inverse dynamics of frame `n` of a motion.
pub fn frame(motion: &Motion, n: usize, reactions: &[FootReaction], s: &DynamicsSettings) -> Result<FrameDynamics> {
    let model = &motion.calibrated.model;
    let t = &model.tables;
    let sol = &motion.solutions[n];
    let sys = model.system(&motion.targets);
    let g = force_vector(model, &sol.q, &sol.v, reactions, s.free_moment);
    let rhs = &g - mass_times(model, &sol.vdot);
    let jt = sol.jacobian.transpose();
    let lambda = jt
        .clone()
        .lu()
        .solve(&rhs)
        .filter(|x| x.iter().all(|v| v.is_finite()))
        .or_else(|| crate::multibody::solve::linear_solve(&jt, &rhs))
        .ok_or_else(|| {
            Error::Numerical(format!(
                "frame {}: Φ_qᵀ λ = g − M v̇ cannot be solved",
                motion.frames[n] + 1
            ))
        })?;
    let equation_residual = (&jt * &lambda - &rhs).amax();
    // Generalized constraint force of constraint c on body k: −Φ_{q_k,c}ᵀ λ_c = [f; n'].
    let generalized = |c: usize, k: usize| -> (Vec3, Vec3) {
        let o = sys.offset(c);
        let rows = sys.constraints[c].rows();
        let mut f = Vec3::zeros();
        let mut nb = Vec3::zeros();
        for r in 0..rows {
            let l = lambda[o + r];
            for d in 0..3 {
                f[d] -= sol.jacobian[(o + r, 6 * k + d)] * l;
                nb[d] -= sol.jacobian[(o + r, 6 * k + 3 + d)] * l;
            }
        }
        (f, nb)
    };
    let nj = t.joints.len();
    let mut joints = Vec::with_capacity(nj);
    for (ji, j) in t.joints.iter().enumerate() {
        let (f1, n1) = generalized(ji, j.distal);
        let (f2, n2) = generalized(nj + ji, j.distal);
        let (f, nb) = (f1 + f2, n1 + n2);
        let pose = &sol.q.poses[j.distal];
        let centre = pose.point(&model.joint_centres[ji].1);
        let moment = pose.a * nb - (centre - pose.r).cross(&f);
        let axes = jcs_axes(&sol.q.poses[j.proximal].a, &pose.a);
        let jcs = Vec3::new(
            axes.column(0).dot(&moment),
            axes.column(1).dot(&moment),
            axes.column(2).dot(&moment),
        );
        joints.push(JointLoad {
            force: f,
            moment,
            centre,
            jcs,
        });
    }
    let base = t.base;
    let (fp, np) = generalized(2 * nj, base);
    let (fo, no) = generalized(2 * nj + 1, base);
    Ok(FrameDynamics {
        joints,
        residual_force: fp + fo,
        residual_moment: sol.q.poses[base].a * (np + no),
        equation_residual,
        lambda,
        rhs,
        reactions: reactions.to_vec(),
    })
}

/// Clinical components of a joint moment: sagittal (+ extensor / plantarflexor), frontal
/// (+ abductor / evertor), transverse (+ internal rotator), from the JCS projections and the
/// signs of the clinical angles in data/model/joints.csv (see docs/outputs.md).
pub fn clinical_moment(joint: &crate::model::JointDef, jcs: &Vec3) -> Vec3 {
    // Sign of the clinical angle for each Cardan axis (undriven axes follow the side rule).
    let side = if joint.key.starts_with("l_") { -1.0 } else { 1.0 };
    let mut sign = [1.0, side, side];
    for (a, &ax) in joint.driven_axes.iter().enumerate() {
        sign[ax] = joint.dof_signs[a];
    }
    Vec3::new(-sign[0] * jcs.x, -sign[1] * jcs.y, sign[2] * jcs.z)
}

/// Inverse dynamics over all frames of a motion, with the Newton–Euler check of the right leg.
#[derive(Debug, Clone)]
pub struct Dynamics {
    pub settings: DynamicsSettings,
    pub body_mass_kg: f64,
    pub frames: Vec<FrameDynamics>,
    /// Right ankle, knee, hip by Newton–Euler, per frame.
    pub newton_euler: Vec<[super::newton_euler::Wrench; 3]>,
}

impl Dynamics {
    /// Largest residual force (N) and moment (N·m) over the frames.
    pub fn residual_max(&self) -> (f64, f64) {
        self.frames.iter().fold((0.0f64, 0.0f64), |(f, m), d| {
            (f.max(d.residual_force.norm()), m.max(d.residual_moment.norm()))
        })
    }
    /// RMS residual force (N) and moment (N·m).
    pub fn residual_rms(&self) -> (f64, f64) {
        let n = self.frames.len().max(1) as f64;
        let (f, m) = self.frames.iter().fold((0.0, 0.0), |(f, m), d| {
            (
                f + d.residual_force.norm_squared(),
                m + d.residual_moment.norm_squared(),
            )
        });
        ((f / n).sqrt(), (m / n).sqrt())
    }
    /// Largest difference between the multibody and Newton–Euler right-leg moments,
    /// all three global components (N·m/kg), and forces (N/kg).
    pub fn newton_euler_max_diff(&self, motion: &Motion) -> (f64, f64) {
        let t = &motion.calibrated.model.tables;
        let idx = [
            t.joint("r_ankle").expect("model"),
            t.joint("r_knee").expect("model"),
            t.joint("r_hip").expect("model"),
        ];
        let mut dm: f64 = 0.0;
        let mut df: f64 = 0.0;
        for (d, ne) in self.frames.iter().zip(&self.newton_euler) {
            for (k, &ji) in idx.iter().enumerate() {
                dm = dm.max((d.joints[ji].moment - ne[k].moment).amax());
                df = df.max((d.joints[ji].force - ne[k].force).amax());
            }
        }
        (dm / self.body_mass_kg, df / self.body_mass_kg)
    }
}

/// The foot reactions of trial frame `k`.
pub fn reactions_at(
    prepared: &crate::signal::Prepared,
    tables: &crate::model::ModelTables,
    k: usize,
) -> Vec<FootReaction> {
    let mut out = Vec::new();
    for (side, key) in [
        (crate::trial::Side::Right, "r_foot"),
        (crate::trial::Side::Left, "l_foot"),
    ] {
        let f = prepared.foot(side);
        if f.loaded[k] {
            out.push(FootReaction {
                body: tables.segment(key).expect("model"),
                force: f.force[k],
                cop: f.cop[k],
                free_moment: f.free_moment[k],
            });
        }
    }
    out
}

/// Inverse dynamics of every analysed frame.
pub fn solve(
    motion: &Motion,
    prepared: &crate::signal::Prepared,
    body_mass_kg: f64,
    s: &DynamicsSettings,
    progress: &mut dyn FnMut(usize, usize) -> bool,
) -> Result<Dynamics> {
    let model = &motion.calibrated.model;
    let t = &model.tables;
    let rf = t.segment("r_foot").expect("model");
    let mut frames = Vec::with_capacity(motion.frames.len());
    let mut ne = Vec::with_capacity(motion.frames.len());
    for (n, &k) in motion.frames.iter().enumerate() {
        if !progress(n, motion.frames.len()) {
            return Err(Error::Cancelled);
        }
        let reactions = reactions_at(prepared, t, k);
        let d = frame(motion, n, &reactions, s)?;
        let sol = &motion.solutions[n];
        let right = reactions.iter().find(|r| r.body == rf);
        ne.push(super::newton_euler::right_leg(
            model,
            &sol.q,
            &sol.v,
            &sol.vdot,
            right,
            s.free_moment,
        ));
        frames.push(d);
    }
    Ok(Dynamics {
        settings: *s,
        body_mass_kg,
        frames,
        newton_euler: ne,
    })
}
