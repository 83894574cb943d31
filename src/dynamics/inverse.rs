//! Determinate inverse dynamics: Φ_qᵀ λ = g − M v̇ per frame; multipliers turned into joint
//! reaction forces, intersegmental moments (resolved on the joint coordinate system) and
//! the residual wrench on the base body.

use super::{FootReaction, force_vector, mass_times};
use crate::error::{Error, Result};
use crate::kinematics::Motion;
use crate::math::{Mat3, Vec3};
use crate::multibody::drivers::{b_matrix, cardan_zxy};
use crate::multibody::omega;
use crate::warning::{Code, Warning};
use nalgebra::DVector;

pub use crate::settings::DynamicsSettings;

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
    /// Clinical components of the moment (N·m): sagittal (+ extensor / plantarflexor),
    /// frontal (+ abductor / evertor), transverse (+ internal rotator); see [`clinical_moment`].
    pub clinical: Vec3,
    /// Joint power M · (ω_distal − ω_proximal) (W): + generation (the moment turns the
    /// joint the way it rotates), − absorption. The joint centres coincide, so the reaction
    /// force does no work.
    pub power_w: f64,
}

/// A global moment at joint `ji` resolved on its JCS and given clinical signs (N·m).
pub(crate) fn clinical_of(joint: &crate::model::JointDef, ai: &Mat3, aj: &Mat3, moment: &Vec3) -> (Vec3, Vec3) {
    let axes = jcs_axes(ai, aj);
    let jcs = Vec3::new(
        axes.column(0).dot(moment),
        axes.column(1).dot(moment),
        axes.column(2).dot(moment),
    );
    (jcs, clinical_moment(joint, &jcs))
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
    let layout = &motion.workspace.layout;
    let g = force_vector(model, &sol.q, &sol.v, reactions, s.free_moment);
    let rhs = &g - mass_times(model, &sol.vdot);
    // The kinematics' factorisation of Φ_q solves Φ_qᵀ λ = g − M v̇.
    let lambda = sol.solve_transpose(&rhs).ok_or_else(|| {
        Error::Numerical(format!(
            "frame {}: Φ_qᵀ λ = g − M v̇ cannot be solved",
            motion.frames[n] + 1
        ))
    })?;
    let equation_residual = (sol.jacobian.tr_mul(&lambda) - &rhs).amax();
    // Generalized constraint force of the rows `rows` on body k: −Φ_{q_k}ᵀ λ = [f; n'].
    let generalized = |rows: std::ops::Range<usize>, k: usize| -> (Vec3, Vec3) {
        let mut f = Vec3::zeros();
        let mut nb = Vec3::zeros();
        for r in rows {
            let l = lambda[r];
            for d in 0..3 {
                f[d] -= sol.jacobian[(r, 6 * k + d)] * l;
                nb[d] -= sol.jacobian[(r, 6 * k + 3 + d)] * l;
            }
        }
        (f, nb)
    };
    let nj = t.joints.len();
    let mut joints = Vec::with_capacity(nj);
    for (ji, j) in t.joints.iter().enumerate() {
        let (f1, n1) = generalized(layout.joint(ji), j.distal);
        let (f2, n2) = generalized(layout.driver(ji), j.distal);
        let (f, nb) = (f1 + f2, n1 + n2);
        let pose = &sol.q.poses[j.distal];
        let centre = pose.point(&model.joint_centres[ji].1);
        let moment = pose.a * nb - (centre - pose.r).cross(&f);
        let (jcs, clinical) = clinical_of(j, &sol.q.poses[j.proximal].a, &pose.a, &moment);
        let omega_rel = pose.a * omega(&sol.v, j.distal) - sol.q.poses[j.proximal].a * omega(&sol.v, j.proximal);
        // A sliding centre (the knee): the joint force works on the slide too.
        let slide_power = model.slide_of(ji).map_or(0.0, |s| {
            f.dot(&crate::multibody::joints::slide_velocity(
                &s,
                &sol.q,
                &sol.v,
                Some(j.proximal),
                j.distal,
            ))
        });
        joints.push(JointLoad {
            force: f,
            moment,
            centre,
            jcs,
            clinical,
            power_w: moment.dot(&omega_rel) + slide_power,
        });
    }
    let base = t.base;
    let (fp, np) = generalized(layout.base_position(), base);
    let (fo, no) = generalized(layout.base_rotation(), base);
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
    /// Their moments' clinical components (N·m), same order.
    pub newton_euler_clinical: Vec<[Vec3; 3]>,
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
        let idx = t.named.right_leg_distal_first();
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
pub(crate) fn reactions_at(
    prepared: &crate::signal::Prepared,
    tables: &crate::model::ModelTables,
    k: usize,
) -> Vec<FootReaction> {
    let mut out = Vec::new();
    for side in [crate::trial::Side::Right, crate::trial::Side::Left] {
        let f = prepared.foot(side);
        if f.loaded[k] {
            out.push(FootReaction {
                body: tables.named.foot(side),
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
    let rf = t.named.r_foot;
    let leg = t.named.right_leg_distal_first();
    let mut frames = Vec::with_capacity(motion.frames.len());
    let mut ne = Vec::with_capacity(motion.frames.len());
    let mut ne_clinical = Vec::with_capacity(motion.frames.len());
    for (n, &k) in motion.frames.iter().enumerate() {
        if !progress(n, motion.frames.len()) {
            return Err(Error::Cancelled);
        }
        let reactions = reactions_at(prepared, t, k);
        let d = frame(motion, n, &reactions, s)?;
        let sol = &motion.solutions[n];
        let right = reactions.iter().find(|r| r.body == rf);
        let w = super::newton_euler::right_leg(model, &sol.q, &sol.v, &sol.vdot, right, s.free_moment);
        ne_clinical.push(std::array::from_fn(|k| {
            let j = &t.joints[leg[k]];
            clinical_of(j, &sol.q.poses[j.proximal].a, &sol.q.poses[j.distal].a, &w[k].moment).1
        }));
        ne.push(w);
        frames.push(d);
    }
    Ok(Dynamics {
        settings: *s,
        body_mass_kg,
        frames,
        newton_euler: ne,
        newton_euler_clinical: ne_clinical,
    })
}

/// The dynamics stage: inverse dynamics over the motion when the trial has force data
/// (None and a warning otherwise), with the base-residual check.
pub fn stage(
    ctx: &crate::context::Context,
    motion: &Motion,
    prepared: &crate::signal::Prepared,
    body_mass_kg: f64,
    s: &DynamicsSettings,
) -> Result<Option<Dynamics>> {
    use crate::context::Stage;
    if prepared.plates.is_empty() {
        ctx.warn(Warning::new(
            Stage::Dynamics,
            Code::DynamicsSkipped,
            "no force data: inverse dynamics skipped",
        ));
        return Ok(None);
    }
    let mut prog =
        |done: usize, total: usize| ctx.tick(Stage::Dynamics, done, total, 10, "solving the equations of motion");
    let d = solve(motion, prepared, body_mass_kg, s, &mut prog)?;
    // Frames where the base must be held by ~body weight: a foot on the ground off the plates.
    let bw = body_mass_kg * 9.81;
    let big: Vec<f64> = d
        .frames
        .iter()
        .zip(&motion.times)
        .filter(|(f, _)| f.residual_force.norm() > 0.5 * bw)
        .map(|(_, &t)| t)
        .collect();
    if let (Some(a), Some(b)) = (big.first(), big.last()) {
        ctx.warn(Warning::new(
            Stage::Dynamics,
            Code::LargeBaseResidual,
            format!(
                "{} frame(s) between {a:.3} and {b:.3} s have a base residual force above 50 % of body weight: a foot on the ground without force data (off the plates)?",
                big.len()
            ),
        ));
    }
    let n = motion.frames.len();
    ctx.report(Stage::Dynamics, n, n, "inverse dynamics done");
    Ok(Some(d))
}
