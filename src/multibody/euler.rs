//! Euler parameters p = (e0, e1, e2, e3): rotation matrix A, the G and L matrices of
//! Nikravesh, Shepperd's extraction from a matrix, products and retraction.

use crate::math::{Mat3, Vec3, skew};
use nalgebra::{Matrix3x4, Vector4};

/// Unit Euler parameters (a unit quaternion, scalar first).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EulerParams(pub Vector4<f64>);

impl EulerParams {
    /// The identity rotation.
    pub fn identity() -> Self {
        EulerParams(Vector4::new(1.0, 0.0, 0.0, 0.0))
    }
    /// e0.
    pub fn e0(&self) -> f64 {
        self.0[0]
    }
    /// (e1, e2, e3).
    pub fn e(&self) -> Vec3 {
        Vec3::new(self.0[1], self.0[2], self.0[3])
    }
    /// A(p) = (2e0² − 1) I + 2 (e eᵀ + e0 ẽ): body components → global.
    pub fn a(&self) -> Mat3 {
        let e0 = self.e0();
        let e = self.e();
        Mat3::identity() * (2.0 * e0 * e0 - 1.0) + (e * e.transpose() + skew(&e) * e0) * 2.0
    }
    /// G(p) = [−e, ẽ + e0 I].
    pub fn g(&self) -> Matrix3x4<f64> {
        let (e0, e) = (self.e0(), self.e());
        let m = skew(&e) + Mat3::identity() * e0;
        let mut g = Matrix3x4::zeros();
        g.set_column(0, &(-e));
        g.fixed_view_mut::<3, 3>(0, 1).copy_from(&m);
        g
    }
    /// L(p) = [−e, −ẽ + e0 I].
    pub fn l(&self) -> Matrix3x4<f64> {
        let (e0, e) = (self.e0(), self.e());
        let m = -skew(&e) + Mat3::identity() * e0;
        let mut l = Matrix3x4::zeros();
        l.set_column(0, &(-e));
        l.fixed_view_mut::<3, 3>(0, 1).copy_from(&m);
        l
    }
    /// Hamilton product p ⊗ q: A(p ⊗ q) = A(p) A(q).
    pub fn mul(&self, q: &EulerParams) -> EulerParams {
        let (p0, pe) = (self.e0(), self.e());
        let (q0, qe) = (q.e0(), q.e());
        let s = p0 * q0 - pe.dot(&qe);
        let v = qe * p0 + pe * q0 + pe.cross(&qe);
        EulerParams(Vector4::new(s, v.x, v.y, v.z))
    }
    /// Conjugate (inverse rotation).
    pub fn conj(&self) -> EulerParams {
        EulerParams(Vector4::new(self.0[0], -self.0[1], -self.0[2], -self.0[3]))
    }
    /// Rotation by the vector φ (axis φ/|φ|, angle |φ|).
    pub fn from_rotation_vector(phi: &Vec3) -> EulerParams {
        let a = phi.norm();
        if a < 1e-300 {
            return EulerParams::identity();
        }
        let s = (0.5 * a).sin() / a;
        EulerParams(Vector4::new((0.5 * a).cos(), phi.x * s, phi.y * s, phi.z * s))
    }
    /// The increment of a body-frame small rotation: A_new = A exp(Δπ̃').
    pub fn retract(&self, dpi_body: &Vec3) -> EulerParams {
        self.mul(&EulerParams::from_rotation_vector(dpi_body)).normalized()
    }
    /// Renormalised to unit length.
    pub fn normalized(&self) -> EulerParams {
        EulerParams(self.0 / self.0.norm())
    }
    /// Shepperd's method: Euler parameters of a rotation matrix (largest-pivot branch).
    pub fn from_matrix(a: &Mat3) -> EulerParams {
        let tr = a.trace();
        let d = [tr, a[(0, 0)], a[(1, 1)], a[(2, 2)]];
        let (imax, _) = d
            .iter()
            .enumerate()
            .fold((0, f64::MIN), |b, (i, &v)| if v > b.1 { (i, v) } else { b });
        let p = match imax {
            0 => {
                let e0 = 0.5 * (1.0 + tr).sqrt();
                let k = 0.25 / e0;
                Vector4::new(
                    e0,
                    (a[(2, 1)] - a[(1, 2)]) * k,
                    (a[(0, 2)] - a[(2, 0)]) * k,
                    (a[(1, 0)] - a[(0, 1)]) * k,
                )
            }
            1 => {
                let e1 = 0.5 * (1.0 + 2.0 * a[(0, 0)] - tr).sqrt();
                let k = 0.25 / e1;
                Vector4::new(
                    (a[(2, 1)] - a[(1, 2)]) * k,
                    e1,
                    (a[(0, 1)] + a[(1, 0)]) * k,
                    (a[(0, 2)] + a[(2, 0)]) * k,
                )
            }
            2 => {
                let e2 = 0.5 * (1.0 + 2.0 * a[(1, 1)] - tr).sqrt();
                let k = 0.25 / e2;
                Vector4::new(
                    (a[(0, 2)] - a[(2, 0)]) * k,
                    (a[(0, 1)] + a[(1, 0)]) * k,
                    e2,
                    (a[(1, 2)] + a[(2, 1)]) * k,
                )
            }
            _ => {
                let e3 = 0.5 * (1.0 + 2.0 * a[(2, 2)] - tr).sqrt();
                let k = 0.25 / e3;
                Vector4::new(
                    (a[(1, 0)] - a[(0, 1)]) * k,
                    (a[(0, 2)] + a[(2, 0)]) * k,
                    (a[(1, 2)] + a[(2, 1)]) * k,
                    e3,
                )
            }
        };
        let p = EulerParams(p).normalized();
        if p.0[0] < 0.0 { EulerParams(-p.0) } else { p }
    }
    /// Same rotation with the sign that is continuous with `prev` (pᵀp_prev ≥ 0).
    pub fn continuous_with(&self, prev: &EulerParams) -> EulerParams {
        if self.0.dot(&prev.0) < 0.0 {
            EulerParams(-self.0)
        } else {
            *self
        }
    }
    /// Rotation vector (axis × angle, angle in [0, π]).
    pub fn rotation_vector(&self) -> Vec3 {
        let p = if self.0[0] < 0.0 { -self.0 } else { self.0 };
        let e = Vec3::new(p[1], p[2], p[3]);
        let s = e.norm();
        if s < 1e-15 {
            return e * 2.0;
        }
        let angle = 2.0 * s.atan2(p[0]);
        e * (angle / s)
    }
}

/// Orthonormalise a nearly orthogonal matrix (polar decomposition via SVD), keeping det +1.
pub(crate) fn orthonormalize(m: &Mat3) -> Mat3 {
    let svd = m.svd(true, true);
    // Both factors were asked for (svd(true, true)), so both are present.
    #[allow(clippy::expect_used)]
    let (u, vt) = (svd.u.expect("u"), svd.v_t.expect("v_t"));
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        let mut u2 = u;
        u2.column_mut(2).neg_mut();
        r = u2 * vt;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rand_p(seed: u64) -> EulerParams {
        let mut x = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 10_000) as f64 / 5_000.0 - 1.0
        };
        EulerParams(Vector4::new(next(), next(), next(), next())).normalized()
    }

    #[test]
    fn identities_of_method_md_13_1() {
        for s in 0..50 {
            let p = rand_p(s);
            let (a, g, l) = (p.a(), p.g(), p.l());
            assert!((a - g * l.transpose()).norm() < 1e-14);
            assert!((g * p.0).norm() < 1e-14 && (l * p.0).norm() < 1e-14);
            assert!((l * l.transpose() - Mat3::identity()).norm() < 1e-14);
            assert!((a.transpose() * a - Mat3::identity()).norm() < 1e-14);
            assert!((a.determinant() - 1.0).abs() < 1e-14);
            let q = EulerParams::from_matrix(&a);
            assert!((q.a() - a).norm() < 1e-13, "Shepperd round trip");
            let r = rand_p(s + 1000);
            assert!((p.mul(&r).a() - a * r.a()).norm() < 1e-14);
            let v = Vec3::new(0.3, -0.2, 0.5) * (s as f64 / 10.0);
            assert!(
                (EulerParams::from_rotation_vector(&v).rotation_vector() - v).norm() < 1e-12
                    || v.norm() > std::f64::consts::PI
            );
        }
    }

    #[test]
    fn angular_velocity_from_pdot() {
        // ω' = 2 L ṗ on p(t) = p0 ⊗ exp(ω' t / 2) with constant body ω'.
        let p0 = rand_p(7);
        let w = Vec3::new(0.4, -1.1, 0.7);
        let h = 1e-6;
        let pp = p0.retract(&(w * h));
        let pm = p0.retract(&(-w * h));
        let pdot = (pp.0 - pm.0) / (2.0 * h);
        assert!((p0.l() * pdot * 2.0 - w).norm() < 1e-8);
    }
}
