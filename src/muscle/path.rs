//! Musculotendon path through body-fixed points (no wrapping): length L_mt, its Jacobian
//! row J_m = ∂L_mt/∂q in the velocity space [ṙ, ω'] of every body, and L̇_mt = J_m v
//! (method.md §9).

use super::PathPoint;
use crate::multibody::Config;
use nalgebra::{DVector, DVectorViewMut};

/// Length of a path (m).
pub fn length(points: &[PathPoint], q: &Config) -> f64 {
    points
        .windows(2)
        .map(|w| (q.poses[w[1].body].point(&w[1].local) - q.poses[w[0].body].point(&w[0].local)).norm())
        .sum()
}

/// Length and Jacobian row (written into `row`, length 6 × bodies, zeroed first).
pub fn length_and_jacobian(points: &[PathPoint], q: &Config, row: &mut DVectorViewMut<f64>) -> f64 {
    row.fill(0.0);
    let mut total = 0.0;
    for w in points.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if a.body == b.body {
            // Both points on one body: constant length, no Jacobian contribution.
            total += (b.local - a.local).norm();
            continue;
        }
        let pa = q.poses[a.body].point(&a.local);
        let pb = q.poses[b.body].point(&b.local);
        let d = pb - pa;
        let len = d.norm();
        total += len;
        if len < 1e-12 {
            continue;
        }
        let u = d / len;
        for (p, sign) in [(a, -1.0), (b, 1.0)] {
            let pose = &q.poses[p.body];
            let w_coef = p.local.cross(&(pose.a.transpose() * u));
            for c in 0..3 {
                row[6 * p.body + c] += sign * u[c];
                row[6 * p.body + 3 + c] += sign * w_coef[c];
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
    use nalgebra::Vector4;

    #[test]
    fn jacobian_matches_finite_differences_with_the_retraction() {
        let pose = |r: Vec3, p: [f64; 4]| Pose::new(r, EulerParams(Vector4::from(p).normalize()));
        let q = Config {
            poses: vec![
                pose(Vec3::new(0.1, 0.9, 0.1), [0.9, 0.1, -0.2, 0.3]),
                pose(Vec3::new(0.05, 0.5, 0.12), [0.8, -0.3, 0.1, 0.2]),
                pose(Vec3::new(0.0, 0.1, 0.1), [0.95, 0.05, 0.3, -0.1]),
            ],
        };
        let pts = vec![
            PathPoint {
                body: 0,
                local: Vec3::new(0.03, -0.05, 0.02),
            },
            PathPoint {
                body: 0,
                local: Vec3::new(0.02, -0.2, 0.03),
            },
            PathPoint {
                body: 1,
                local: Vec3::new(0.04, 0.15, -0.01),
            },
            PathPoint {
                body: 2,
                local: Vec3::new(-0.05, 0.02, 0.0),
            },
        ];
        let mut row = DVector::zeros(18);
        let l = length_and_jacobian(&pts, &q, &mut row.as_view_mut());
        assert!((l - length(&pts, &q)).abs() < 1e-15);
        let eps = 1e-6;
        for k in 0..18 {
            let mut d = DVector::zeros(18);
            d[k] = eps;
            let fd = (length(&pts, &q.retracted(&d)) - length(&pts, &q.retracted(&(-&d)))) / (2.0 * eps);
            assert!((fd - row[k]).abs() < 1e-8, "column {k}: {fd} vs {}", row[k]);
        }
    }
}
