//! Drivers: relative Cardan angles in the ISB Z-X-Y sequence (any subset of the three)
//! between two bodies or a body and the ground, and the prescribed position of a body.

use super::constraint::{Constraint, RowKind, frame, omega_of, put, put_row};
use super::{Config, TimeFunction};
use crate::math::{Mat3, Vec3};
use nalgebra::{DMatrixViewMut, DVector};
use std::f64::consts::PI;
use std::sync::Arc;

/// Cardan angles of R = R_Z(θ1) R_X(θ2) R_Y(θ3).
pub fn cardan_zxy(r: &Mat3) -> Vec3 {
    let t1 = (-r[(0, 1)]).atan2(r[(1, 1)]);
    let t2 = r[(2, 1)].clamp(-1.0, 1.0).asin();
    let t3 = (-r[(2, 0)]).atan2(r[(2, 2)]);
    Vec3::new(t1, t2, t3)
}

/// R_Z(θ1) R_X(θ2) R_Y(θ3).
pub fn rotation_zxy(t: &Vec3) -> Mat3 {
    let (s1, c1) = t.x.sin_cos();
    let (s2, c2) = t.y.sin_cos();
    let (s3, c3) = t.z.sin_cos();
    let rz = Mat3::new(c1, -s1, 0.0, s1, c1, 0.0, 0.0, 0.0, 1.0);
    let rx = Mat3::new(1.0, 0.0, 0.0, 0.0, c2, -s2, 0.0, s2, c2);
    let ry = Mat3::new(c3, 0.0, s3, 0.0, 1.0, 0.0, -s3, 0.0, c3);
    rz * rx * ry
}

/// B(θ): columns are the joint-coordinate-system axes in frame i, ω_r = B θ̇.
pub(crate) fn b_matrix(t: &Vec3) -> Mat3 {
    let (s1, c1) = t.x.sin_cos();
    let (s2, c2) = t.y.sin_cos();
    Mat3::new(0.0, c1, -s1 * c2, 0.0, s1, c1 * c2, 1.0, 0.0, s2)
}

/// B(θ)⁻¹ in closed form (singular at θ2 = ±90°).
pub(crate) fn b_inverse(t: &Vec3) -> Mat3 {
    let (s1, c1) = t.x.sin_cos();
    let (s2, c2) = t.y.sin_cos();
    Mat3::new(s1 * s2 / c2, -c1 * s2 / c2, 1.0, c1, s1, 0.0, -s1 / c2, c1 / c2, 0.0)
}

/// Ḃ θ̇.
pub(crate) fn b_dot_thetadot(t: &Vec3, td: &Vec3) -> Vec3 {
    let (s1, c1) = t.x.sin_cos();
    let (s2, c2) = t.y.sin_cos();
    let col2 = Vec3::new(-s1, c1, 0.0) * td.x;
    let col3 = Vec3::new(
        -c1 * c2 * td.x + s1 * s2 * td.y,
        -s1 * c2 * td.x - c1 * s2 * td.y,
        c2 * td.y,
    );
    col2 * td.y + col3 * td.z
}

fn wrap_near(angle: f64, reference: f64) -> f64 {
    let mut a = angle - reference;
    while a > PI {
        a -= 2.0 * PI;
    }
    while a <= -PI {
        a += 2.0 * PI;
    }
    a
}

/// Relative Cardan angles of body j with respect to body i (or the ground) driven to
/// prescribed histories for the subset `axes` of {0, 1, 2}.
#[derive(Debug, Clone)]
pub struct CardanDriver {
    pub name: String,
    pub i: Option<usize>,
    pub j: usize,
    /// Driven angles (0 = about ζ_i, 1 = floating axis, 2 = about η_j).
    pub axes: Vec<usize>,
    /// One history per driven angle (rad).
    pub targets: Vec<Arc<dyn TimeFunction>>,
    /// Base-body driver (its multipliers are residuals) rather than a joint driver.
    pub is_base: bool,
}

impl CardanDriver {
    /// R = A_iᵀ A_j.
    pub fn relative(&self, q: &Config) -> Mat3 {
        let (_, ai) = frame(q, self.i);
        let (_, aj) = frame(q, Some(self.j));
        ai.transpose() * aj
    }
    /// Current angles θ(R).
    pub fn angles(&self, q: &Config) -> Vec3 {
        cardan_zxy(&self.relative(q))
    }
}

impl Constraint for CardanDriver {
    fn label(&self) -> String {
        format!("driver {}", self.name)
    }
    fn rows(&self) -> usize {
        self.axes.len()
    }
    fn kind(&self) -> RowKind {
        if self.is_base { RowKind::Base } else { RowKind::Driver }
    }
    fn bodies(&self) -> (Option<usize>, usize) {
        (self.i, self.j)
    }
    fn phi(&self, q: &Config, t: f64, out: &mut [f64]) {
        let th = self.angles(q);
        for (r, (&ax, f)) in self.axes.iter().zip(&self.targets).enumerate() {
            let target = f.eval3(t).0;
            out[r] = wrap_near(th[ax], target);
        }
    }
    fn jacobian(&self, q: &Config, jac: &mut DMatrixViewMut<f64>) {
        let rr = self.relative(q);
        let binv = b_inverse(&cardan_zxy(&rr));
        let bi = -binv;
        let bj = binv * rr;
        for (r, &ax) in self.axes.iter().enumerate() {
            put_row(jac, r, self.i, 3, &bi.row(ax).transpose());
            put_row(jac, r, Some(self.j), 3, &bj.row(ax).transpose());
        }
    }
    fn nu(&self, _q: &Config, t: f64, out: &mut [f64]) {
        for (r, f) in self.targets.iter().enumerate() {
            out[r] = f.eval3(t).1;
        }
    }
    fn gamma(&self, q: &Config, v: &DVector<f64>, t: f64, out: &mut [f64]) {
        let rr = self.relative(q);
        let th = cardan_zxy(&rr);
        let binv = b_inverse(&th);
        let (wi, wj) = (omega_of(v, self.i), omega_of(v, Some(self.j)));
        let wr = rr * wj - wi;
        let thd = binv * wr;
        let g = binv * (wi.cross(&(rr * wj)) + b_dot_thetadot(&th, &thd));
        for (r, (&ax, f)) in self.axes.iter().zip(&self.targets).enumerate() {
            out[r] = f.eval3(t).2 + g[ax];
        }
    }
}

/// Prescribed CoM position of a body: r_j − r*(t) = 0 (3 rows, the base body).
#[derive(Debug, Clone)]
pub struct PositionDriver {
    pub name: String,
    pub j: usize,
    pub targets: [Arc<dyn TimeFunction>; 3],
}

impl Constraint for PositionDriver {
    fn label(&self) -> String {
        format!("driver {}", self.name)
    }
    fn rows(&self) -> usize {
        3
    }
    fn kind(&self) -> RowKind {
        RowKind::Base
    }
    fn bodies(&self) -> (Option<usize>, usize) {
        (None, self.j)
    }
    fn phi(&self, q: &Config, t: f64, out: &mut [f64]) {
        for c in 0..3 {
            out[c] = q.poses[self.j].r[c] - self.targets[c].eval3(t).0;
        }
    }
    fn jacobian(&self, _q: &Config, jac: &mut DMatrixViewMut<f64>) {
        put(jac, 0, Some(self.j), 0, &Mat3::identity(), 3);
    }
    fn nu(&self, _q: &Config, t: f64, out: &mut [f64]) {
        for c in 0..3 {
            out[c] = self.targets[c].eval3(t).1;
        }
    }
    fn gamma(&self, _q: &Config, _v: &DVector<f64>, t: f64, out: &mut [f64]) {
        for c in 0..3 {
            out[c] = self.targets[c].eval3(t).2;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cardan_round_trip_and_b_inverse() {
        for (a, b, c) in [(0.3, -0.2, 0.5), (-1.2, 0.7, -2.9), (2.5, -1.3, 0.1)] {
            let t = Vec3::new(a, b, c);
            let r = rotation_zxy(&t);
            assert!((cardan_zxy(&r) - t).norm() < 1e-12);
            assert!((b_matrix(&t) * b_inverse(&t) - Mat3::identity()).norm() < 1e-12);
        }
    }

    #[test]
    fn b_maps_angle_rates_to_relative_angular_velocity() {
        // ω_r from finite differences of R(θ(t)) equals B θ̇.
        let t0 = Vec3::new(0.4, -0.3, 1.1);
        let td = Vec3::new(0.7, -1.3, 0.5);
        let h = 1e-6;
        let rp = rotation_zxy(&(t0 + td * h));
        let rm = rotation_zxy(&(t0 - td * h));
        let rdot = (rp - rm) / (2.0 * h);
        let w = rdot * rotation_zxy(&t0).transpose(); // ω̃ in frame i
        let wv = Vec3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
        assert!((wv - b_matrix(&t0) * td).norm() < 1e-8);
    }
}
