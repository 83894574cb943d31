//! Equations of motion in Cartesian coordinates (M v̇ + Φ_qᵀ λ = g), the applied loads
//! (gravity, ground reactions, gyroscopic terms), determinate inverse dynamics with Lagrange
//! multipliers, and an independent Newton–Euler solution of the right leg.

pub mod consistency;
pub mod inverse;
pub mod newton_euler;

use crate::math::Vec3;
use crate::model::ScaledModel;
use crate::multibody::{Config, omega, rdot};
use nalgebra::DVector;

/// Gravity (m/s², global, Y up).
pub const GRAVITY: Vec3 = Vec3::new(0.0, -9.81, 0.0);

/// A ground reaction applied to a foot: force (N, global), centre of pressure (m, global)
/// and free moment about the vertical (N·m).
#[derive(Debug, Clone, Copy)]
pub struct FootReaction {
    pub body: usize,
    pub force: Vec3,
    pub cop: Vec3,
    pub free_moment: f64,
}

impl FootReaction {
    /// Moment of the reaction about a point `o` (global).
    pub fn moment_about(&self, o: &Vec3) -> Vec3 {
        (self.cop - o).cross(&self.force) + Vec3::new(0.0, self.free_moment, 0.0)
    }
}

/// The net external force (global) and moment about the CoM (global) body k needs for
/// its motion: m (a − g) and ḣ = A (J ω̇' + ω' × J ω').
pub(crate) fn required_wrench(
    model: &ScaledModel,
    q: &Config,
    v: &DVector<f64>,
    vdot: &DVector<f64>,
    k: usize,
) -> (Vec3, Vec3) {
    let b = &model.bodies[k];
    let a = rdot(vdot, k);
    let w = omega(v, k);
    let wd = omega(vdot, k);
    let j = b.inertia;
    let hdot = q.poses[k].a * (j.component_mul(&wd) + w.cross(&j.component_mul(&w)));
    ((a - GRAVITY) * b.mass_kg, hdot)
}

/// The whole-body external wrench needed (force, moment about `o`), global.
pub fn whole_body_wrench(
    model: &ScaledModel,
    q: &Config,
    v: &DVector<f64>,
    vdot: &DVector<f64>,
    o: &Vec3,
) -> (Vec3, Vec3) {
    let mut f = Vec3::zeros();
    let mut m = Vec3::zeros();
    for k in 0..model.bodies.len() {
        let (fk, hk) = required_wrench(model, q, v, vdot, k);
        f += fk;
        m += (q.poses[k].r - o).cross(&fk) + hk;
    }
    (f, m)
}

/// Generalized force vector g (96): gravity, ground reactions and −ω̃'J'ω' per body,
/// [f (global); n' (body)], and the mass-matrix product M v̇.
pub(crate) fn force_vector(
    model: &ScaledModel,
    q: &Config,
    v: &DVector<f64>,
    reactions: &[FootReaction],
    free_moment: bool,
) -> DVector<f64> {
    let n = model.bodies.len();
    let mut g = DVector::zeros(6 * n);
    for k in 0..n {
        let b = &model.bodies[k];
        let w = omega(v, k);
        let f = GRAVITY * b.mass_kg;
        let nk = -w.cross(&b.inertia.component_mul(&w));
        g.fixed_rows_mut::<3>(6 * k).copy_from(&f);
        g.fixed_rows_mut::<3>(6 * k + 3).copy_from(&nk);
    }
    for r in reactions {
        let k = r.body;
        let pose = &q.poses[k];
        let mut m = (r.cop - pose.r).cross(&r.force);
        if free_moment {
            m += Vec3::new(0.0, r.free_moment, 0.0);
        }
        let f = g.fixed_rows::<3>(6 * k).into_owned() + r.force;
        let nb = g.fixed_rows::<3>(6 * k + 3).into_owned() + pose.a.transpose() * m;
        g.fixed_rows_mut::<3>(6 * k).copy_from(&f);
        g.fixed_rows_mut::<3>(6 * k + 3).copy_from(&nb);
    }
    g
}

/// M v̇ with M = diag(m I, J') per body.
pub(crate) fn mass_times(model: &ScaledModel, vdot: &DVector<f64>) -> DVector<f64> {
    let mut out = DVector::zeros(vdot.len());
    for (k, b) in model.bodies.iter().enumerate() {
        for c in 0..3 {
            out[6 * k + c] = b.mass_kg * vdot[6 * k + c];
            out[6 * k + 3 + c] = b.inertia[c] * vdot[6 * k + 3 + c];
        }
    }
    out
}
