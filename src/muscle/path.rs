//! Musculotendon path through body-fixed, conditional and moving points (no wrapping):
//! length L_mt, its Jacobian row J_m = ∂L_mt/∂q in the velocity space [ṙ, ω'] of every
//! body, and L̇_mt = J_m v (method.md §9).
//!
//! A moving point's position s(θ) in its body depends on a joint angle θ (the first Cardan
//! angle of the joint's relative rotation R = A_pᵀ A_d); its motion adds u · A_b s'(θ) · ∂θ/∂q
//! to the row, with ∂θ/∂q the joint driver's own Jacobian row: −(B⁻¹)₀ on the proximal body's
//! ω' and (B⁻¹ R)₀ on the distal one's. A conditional point joins or leaves the path where
//! its range ends; there the length is continuous when the point lies on the line (as in
//! gait2392) and the row is that of the path on the side where θ is.

use super::{Coordinate, PathPoint};
use crate::math::Vec3;
use crate::multibody::Config;
use crate::multibody::drivers::{b_inverse, cardan_zxy};
use nalgebra::{DVector, DVectorViewMut};

/// The angle of a coordinate and its rows on the proximal and distal bodies' ω'.
fn angle_and_rows(c: &Coordinate, q: &Config) -> (f64, Vec3, Vec3) {
    let (ap, ad) = (&q.poses[c.proximal].a, &q.poses[c.distal].a);
    let rr = ap.transpose() * ad;
    let th = cardan_zxy(&rr);
    let binv = b_inverse(&th);
    let on_distal = (binv * rr).row(0).transpose();
    (th.x, -binv.row(0).transpose(), on_distal)
}

/// Joint angle of a coordinate (rad).
pub fn angle(c: &Coordinate, q: &Config) -> f64 {
    cardan_zxy(&(q.poses[c.proximal].a.transpose() * q.poses[c.distal].a)).x
}

/// Active points at `q`: (point, local coordinates, ∂local/∂θ).
fn active<'a>(points: &'a [PathPoint], q: &Config) -> Vec<(&'a PathPoint, Vec3, Vec3)> {
    points
        .iter()
        .filter_map(|p| {
            let th = p.coordinate().map_or(0.0, |c| angle(&c, q));
            p.local_at(th).map(|(l, dl)| (p, l, dl))
        })
        .collect()
}

/// Length of a path (m).
pub fn length(points: &[PathPoint], q: &Config) -> f64 {
    active(points, q)
        .windows(2)
        .map(|w| (q.poses[w[1].0.body].point(&w[1].1) - q.poses[w[0].0.body].point(&w[0].1)).norm())
        .sum()
}

/// Length and Jacobian row (written into `row`, length 6 × bodies, zeroed first).
pub(crate) fn length_and_jacobian(points: &[PathPoint], q: &Config, row: &mut DVectorViewMut<f64>) -> f64 {
    row.fill(0.0);
    let mut total = 0.0;
    let pts = active(points, q);
    for w in pts.windows(2) {
        let ((a, la, _), (b, lb, _)) = (&w[0], &w[1]);
        if a.body == b.body && a.depends.is_none() && b.depends.is_none() {
            // Both points fixed on one body: constant length, no Jacobian contribution.
            total += (lb - la).norm();
            continue;
        }
        let pa = q.poses[a.body].point(la);
        let pb = q.poses[b.body].point(lb);
        let d = pb - pa;
        let len = d.norm();
        total += len;
        if len < 1e-12 {
            continue;
        }
        let u = d / len;
        for ((p, local, dlocal), sign) in [(&w[0], -1.0), (&w[1], 1.0)] {
            let pose = &q.poses[p.body];
            let w_coef = local.cross(&(pose.a.transpose() * u));
            for c in 0..3 {
                row[6 * p.body + c] += sign * u[c];
                row[6 * p.body + 3 + c] += sign * w_coef[c];
            }
            if let (Some(Coordinate { proximal, distal }), true) = (p.coordinate(), dlocal.norm() > 0.0) {
                let (_, on_p, on_d) = angle_and_rows(&Coordinate { proximal, distal }, q);
                let k = sign * u.dot(&(pose.a * dlocal));
                for c in 0..3 {
                    row[6 * proximal + 3 + c] += k * on_p[c];
                    row[6 * distal + 3 + c] += k * on_d[c];
                }
            }
        }
    }
    total
}

/// Lengthening velocity L̇_mt = J_m v (m/s).
pub fn velocity(row: &DVector<f64>, v: &DVector<f64>) -> f64 {
    row.dot(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;
    use crate::multibody::Pose;
    use crate::multibody::euler::EulerParams;
    use crate::muscle::Dependency;
    use crate::muscle::spline::SimmSpline;
    use nalgebra::Vector4;
    use std::sync::Arc;

    fn config() -> Config {
        let pose = |r: Vec3, p: [f64; 4]| Pose::new(r, EulerParams(Vector4::from(p).normalize()));
        Config {
            poses: vec![
                pose(Vec3::new(0.1, 0.9, 0.1), [0.9, 0.1, -0.2, 0.3]),
                pose(Vec3::new(0.05, 0.5, 0.12), [0.8, -0.3, 0.1, 0.2]),
                pose(Vec3::new(0.0, 0.1, 0.1), [0.95, 0.05, 0.3, -0.1]),
            ],
        }
    }

    fn check_fd(pts: &[PathPoint], q: &Config) {
        let mut row = DVector::zeros(18);
        let l = length_and_jacobian(pts, q, &mut row.as_view_mut());
        assert!((l - length(pts, q)).abs() < 1e-15);
        let eps = 1e-6;
        for k in 0..18 {
            let mut d = DVector::zeros(18);
            d[k] = eps;
            let fd = (length(pts, &q.retracted(&d)) - length(pts, &q.retracted(&(-&d)))) / (2.0 * eps);
            assert!((fd - row[k]).abs() < 1e-8, "column {k}: {fd} vs {}", row[k]);
        }
    }

    #[test]
    fn jacobian_matches_finite_differences_with_the_retraction() {
        let pts = vec![
            PathPoint::fixed(0, Vec3::new(0.03, -0.05, 0.02)),
            PathPoint::fixed(0, Vec3::new(0.02, -0.2, 0.03)),
            PathPoint::fixed(1, Vec3::new(0.04, 0.15, -0.01)),
            PathPoint::fixed(2, Vec3::new(-0.05, 0.02, 0.0)),
        ];
        check_fd(&pts, &config());
    }

    /// A moving point on body 1 whose coordinates follow the angle of body 1 relative to
    /// body 0 (and one relative to bodies 1–2): the angle's derivative enters the row, and
    /// the whole row still equals finite differences. A conditional point is on the path
    /// only inside its range.
    #[test]
    fn moving_and_conditional_points_match_finite_differences() {
        let q = config();
        let knee = Coordinate { proximal: 0, distal: 1 };
        let th = angle(&knee, &q);
        let knots: Vec<f64> = (0..9).map(|k| th - 1.0 + 0.25 * k as f64).collect();
        let spline = |a: f64, b: f64, c: f64| {
            SimmSpline::new(
                &knots,
                &knots.iter().map(|x| a + b * x + c * x * x * x).collect::<Vec<_>>(),
            )
            .unwrap()
        };
        let moving = PathPoint {
            body: 1,
            local: Vec3::zeros(),
            depends: Some(Arc::new(Dependency::Moving {
                coordinate: knee,
                splines: Box::new([
                    spline(0.04, 0.03, 0.01),
                    spline(0.12, -0.05, 0.02),
                    spline(-0.01, 0.02, -0.03),
                ]),
            })),
        };
        let mut other = moving.clone();
        other.body = 2;
        if let Some(Dependency::Moving { splines, .. }) = other.depends.as_deref() {
            other.depends = Some(Arc::new(Dependency::Moving {
                coordinate: Coordinate { proximal: 1, distal: 2 },
                splines: splines.clone(),
            }));
        }
        let cond = |min: f64, max: f64| PathPoint {
            body: 0,
            local: Vec3::new(0.05, -0.3, 0.02),
            depends: Some(Arc::new(Dependency::Conditional {
                coordinate: knee,
                min_rad: min,
                max_rad: max,
            })),
        };
        let pts = vec![
            PathPoint::fixed(0, Vec3::new(0.03, -0.05, 0.02)),
            cond(th - 0.5, th + 0.5),
            moving.clone(),
            other,
            PathPoint::fixed(2, Vec3::new(-0.05, 0.02, 0.0)),
        ];
        check_fd(&pts, &q);
        // Off its range the conditional point leaves the path.
        let mut off = pts.clone();
        off[1] = cond(th + 0.5, th + 1.0);
        let without = [pts[0].clone(), pts[2].clone(), pts[3].clone(), pts[4].clone()];
        assert!((length(&off, &q) - length(&without, &q)).abs() < 1e-15);
        assert!((length(&pts, &q) - length(&without, &q)).abs() > 1e-4);
    }
}
