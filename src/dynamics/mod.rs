//! Equations of motion in Cartesian coordinates and inverse dynamics.

use crate::math::Vec3;
use crate::model::ScaledModel;
use crate::multibody::{Config, omega, rdot};
use nalgebra::DVector;

/// Gravity (m/s², global, Y up).
pub const GRAVITY: Vec3 = Vec3::new(0.0, -9.81, 0.0);

/// The net external force (global) and moment about the CoM (global) body k needs for
/// its motion: m (a − g) and ḣ = A (J ω̇' + ω' × J ω').
pub fn required_wrench(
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
    let jw = j.component_mul(&w);
    let hdot = q.poses[k].a * (j.component_mul(&wd) + w.cross(&jw));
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
