//! Finite-difference checks of every constraint kind: Jacobian blocks (central
//! differences with the retraction) and γ (second time derivative of Φ along a smooth
//! unconstrained trajectory), at random states; relative error < 1e-6.

use gaitlab::math::Vec3;
use gaitlab::multibody::constraint::Constraint;
use gaitlab::multibody::drivers::{CardanDriver, PositionDriver};
use gaitlab::multibody::euler::EulerParams;
use gaitlab::multibody::joints::{Joint, JointKind, Slide};
use gaitlab::multibody::spline::SimmSpline;
use gaitlab::multibody::{Config, Fourier, Pose};
use nalgebra::{DMatrix, DVector, Vector4};
use std::sync::Arc;

struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 % 1_000_000) as f64 / 500_000.0 - 1.0
    }
    fn v3(&mut self) -> Vec3 {
        Vec3::new(self.f(), self.f(), self.f())
    }
}

fn fourier(rng: &mut Rng) -> Arc<Fourier> {
    Arc::new(Fourier {
        period_s: 1.1,
        a0: 0.3 * rng.f(),
        slope: 0.1 * rng.f(),
        cos: vec![0.2 * rng.f(), 0.1 * rng.f()],
        sin: vec![0.2 * rng.f(), 0.05 * rng.f()],
        t0: 0.0,
    })
}

fn constraints(rng: &mut Rng) -> Vec<Box<dyn Constraint>> {
    let mut c: Vec<Box<dyn Constraint>> = vec![
        Box::new(Joint {
            name: "sph".into(),
            i: Some(0),
            j: 1,
            si: rng.v3() * 0.2,
            sj: rng.v3() * 0.2,
            kind: JointKind::Spherical,
            slide: None,
        }),
        Box::new(Joint {
            name: "sph-ground".into(),
            i: None,
            j: 0,
            si: rng.v3(),
            sj: rng.v3() * 0.2,
            kind: JointKind::Spherical,
            slide: None,
        }),
        Box::new(Joint {
            name: "uni".into(),
            i: Some(1),
            j: 2,
            si: rng.v3() * 0.2,
            sj: rng.v3() * 0.2,
            kind: JointKind::Universal {
                h_i: Vec3::z(),
                h_j: Vec3::y(),
            },
            slide: None,
        }),
        Box::new(Joint {
            name: "rev".into(),
            i: Some(0),
            j: 2,
            si: rng.v3() * 0.2,
            sj: rng.v3() * 0.2,
            kind: JointKind::Revolute {
                w_j: Vec3::z(),
                k1_i: Vec3::x(),
                k2_i: Vec3::y(),
            },
            slide: None,
        }),
        // gait2392's knee: the centre slides in the proximal body with the flexion angle
        // (splines with larger swings than the knee's, so every term shows).
        Box::new(Joint {
            name: "rev-sliding".into(),
            i: Some(1),
            j: 0,
            si: rng.v3() * 0.2,
            sj: rng.v3() * 0.2,
            kind: JointKind::Revolute {
                w_j: Vec3::z(),
                k1_i: Vec3::x(),
                k2_i: Vec3::y(),
            },
            slide: Some(Arc::new({
                let knots: Vec<f64> = (0..9).map(|k| -3.2 + 0.8 * k as f64).collect();
                let sx: Vec<f64> = knots.iter().map(|x| 0.03 * (1.3 * x).sin()).collect();
                let sy: Vec<f64> = knots.iter().map(|x| -0.02 * x * x + 0.01 * x).collect();
                Slide {
                    x: SimmSpline::new(&knots, &sx).unwrap(),
                    y: SimmSpline::new(&knots, &sy).unwrap(),
                    scale: 1.1,
                }
            })),
        }),
    ];
    c.push(Box::new(CardanDriver {
        name: "cardan".into(),
        i: Some(1),
        j: 2,
        axes: vec![0, 1, 2],
        targets: vec![fourier(rng), fourier(rng), fourier(rng)],
        is_base: false,
    }));
    c.push(Box::new(CardanDriver {
        name: "cardan-ground-subset".into(),
        i: None,
        j: 0,
        axes: vec![0, 2],
        targets: vec![fourier(rng), fourier(rng)],
        is_base: true,
    }));
    c.push(Box::new(PositionDriver {
        name: "base".into(),
        j: 1,
        targets: [fourier(rng), fourier(rng), fourier(rng)],
    }));
    c
}

fn random_config(rng: &mut Rng) -> Config {
    // Keep relative rotations away from the Cardan singularity (|θ2| < 90°).
    let poses = (0..3)
        .map(|_| {
            let p = EulerParams(Vector4::new(1.0, 0.3 * rng.f(), 0.3 * rng.f(), 0.3 * rng.f())).normalized();
            Pose::new(rng.v3(), p)
        })
        .collect();
    Config { poses }
}

fn phi(c: &dyn Constraint, q: &Config, t: f64) -> DVector<f64> {
    let mut out = DVector::zeros(c.rows());
    c.phi(q, t, out.as_mut_slice());
    out
}

#[test]
fn jacobians_match_central_differences() {
    let mut rng = Rng(0x9e3779b97f4a7c15);
    for trial in 0..20 {
        let cs = constraints(&mut rng);
        let q = random_config(&mut rng);
        let t = 0.37 + 0.1 * trial as f64;
        for c in &cs {
            let mut j = DMatrix::zeros(c.rows(), 18);
            c.jacobian(&q, &mut j.view_mut((0, 0), (c.rows(), 18)));
            let eps = 1e-6;
            let mut fd = DMatrix::zeros(c.rows(), 18);
            for k in 0..18 {
                let mut d = DVector::zeros(18);
                d[k] = eps;
                let p = phi(c.as_ref(), &q.retracted(&d), t);
                let m = phi(c.as_ref(), &q.retracted(&(-&d)), t);
                fd.set_column(k, &((p - m) / (2.0 * eps)));
            }
            let err = (&fd - &j).amax() / j.amax().max(1.0);
            assert!(err < 1e-6, "{}: Jacobian relative error {err:e}", c.label());
        }
    }
}

#[test]
fn gamma_matches_second_derivative_along_a_trajectory() {
    let mut rng = Rng(0x2545f4914f6cdd1d);
    for trial in 0..20 {
        let cs = constraints(&mut rng);
        let q0 = random_config(&mut rng);
        let (v, vdot) = (
            DVector::from_fn(18, |_, _| rng.f()),
            DVector::from_fn(18, |_, _| rng.f()),
        );
        let t0 = 0.21 + 0.07 * trial as f64;
        // q(τ) = q0 ⊕ (v τ + ½ v̇ τ²): at τ = 0, velocity v and acceleration v̇ exactly.
        let at = |tau: f64| q0.retracted(&(&v * tau + &vdot * (0.5 * tau * tau)));
        let h = 1e-4;
        for c in &cs {
            let n = c.rows();
            let ddphi = (phi(c.as_ref(), &at(h), t0 + h) - phi(c.as_ref(), &q0, t0) * 2.0
                + phi(c.as_ref(), &at(-h), t0 - h))
                / (h * h);
            let mut j = DMatrix::zeros(n, 18);
            c.jacobian(&q0, &mut j.view_mut((0, 0), (n, 18)));
            let mut g = DVector::zeros(n);
            c.gamma(&q0, &v, t0, g.as_mut_slice());
            let predicted = &j * &vdot - &g;
            let err = (&ddphi - &predicted).amax() / predicted.amax().max(1.0);
            assert!(err < 1e-6, "{}: γ relative error {err:e}", c.label());
            // ν: dΦ/dt along the same trajectory = Φ_q v − ν.
            let dphi = (phi(c.as_ref(), &at(h), t0 + h) - phi(c.as_ref(), &at(-h), t0 - h)) / (2.0 * h);
            let mut nu = DVector::zeros(n);
            c.nu(&q0, t0, nu.as_mut_slice());
            let err = (&dphi - (&j * &v - &nu)).amax() / dphi.amax().max(1.0);
            assert!(err < 1e-6, "{}: ν relative error {err:e}", c.label());
        }
    }
}
