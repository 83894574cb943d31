//! Technical clusters (CAST) on synthetic data, and the consistent kinematics of the two
//! OpenSim shared trials (skipping cleanly when ../shared/trials is absent).

mod common;
use common::{fixture, shared_trials};
use gaitlab::math::{Mat3, Vec3};
use gaitlab::multibody::drivers::rotation_zxy;
use gaitlab::pipeline::{Settings, run};
use gaitlab::protocol::cluster::ClusterLandmark;
use gaitlab::trial::{TrialSource, load_trial};
use std::sync::atomic::AtomicBool;

struct Rng(u64);
impl Rng {
    fn normal(&mut self) -> f64 {
        let mut u = || {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (a, b) = (u(), u());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
}

fn cluster() -> (Vec<Vec3>, Vec3) {
    // Four markers on a thigh shell and a landmark 20 cm away (knee epicondyle), static pose.
    let markers = vec![
        Vec3::new(0.05, 0.70, 0.15),
        Vec3::new(0.02, 0.62, 0.17),
        Vec3::new(-0.04, 0.66, 0.16),
        Vec3::new(0.01, 0.56, 0.18),
    ];
    (markers, Vec3::new(0.0, 0.48, 0.14))
}

fn pose(k: usize) -> (Mat3, Vec3) {
    let t = k as f64 * 0.01;
    (
        rotation_zxy(&Vec3::new(0.8 * (3.0 * t).sin(), 0.2 * t.cos(), 0.3 * (2.0 * t).sin())),
        Vec3::new(1.2 * t, 0.02 * (5.0 * t).sin(), -0.1 * t),
    )
}

#[test]
fn landmark_recovered_from_a_rigidly_moving_cluster() {
    let (m, l) = cluster();
    let c = ClusterLandmark {
        reference: m.clone(),
        landmark: l,
    };
    for k in 0..200 {
        let (r, p) = pose(k);
        let truth = r * l + p;
        let moved: Vec<Vec3> = m.iter().map(|x| r * x + p).collect();
        let e = (c.reconstruct(&moved).unwrap() - truth).norm();
        assert!(e < 1e-9, "frame {k}: {e:e} m");
        // One marker missing: three remain, still exact.
        let mut partial = moved.clone();
        partial[k % 4] = gaitlab::math::nan3();
        let e = (c.reconstruct(&partial).unwrap() - truth).norm();
        assert!(e < 1e-9, "frame {k}, marker {} missing: {e:e} m", k % 4);
        // Two missing: not enough for a rigid fit.
        partial[(k + 1) % 4] = gaitlab::math::nan3();
        assert!(c.reconstruct(&partial).is_none());
    }
}

#[test]
fn cluster_accuracy_with_marker_noise() {
    // 0.5 mm noise per coordinate on the moving markers: with four markers the landmark error
    // is about σ·(lever / cluster radius), ~1 mm here; with one marker missing a little more.
    let (m, l) = cluster();
    let c = ClusterLandmark {
        reference: m.clone(),
        landmark: l,
    };
    let mut rng = Rng(0xA5A5_5A5A_1234_5678);
    let (mut sq4, mut sq3) = (0.0, 0.0);
    let n = 2000;
    for k in 0..n {
        let (r, p) = pose(k);
        let truth = r * l + p;
        let moved: Vec<Vec3> = m
            .iter()
            .map(|x| r * x + p + Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 5e-4)
            .collect();
        sq4 += (c.reconstruct(&moved).unwrap() - truth).norm_squared();
        let mut partial = moved.clone();
        partial[k % 4] = gaitlab::math::nan3();
        sq3 += (c.reconstruct(&partial).unwrap() - truth).norm_squared();
    }
    let (rms4, rms3) = ((sq4 / n as f64).sqrt(), (sq3 / n as f64).sqrt());
    assert!(rms4 > 1e-4 && rms4 < 2.5e-3, "4 markers: RMS {rms4} m");
    assert!(rms3 >= rms4 && rms3 < 4e-3, "3 markers: RMS {rms3} m");
}

fn check_real(manifest: &str) {
    let t = load_trial(&TrialSource::resolve(&fixture(manifest)).unwrap(), &Default::default()).unwrap();
    let r = run(&t, &Settings::default(), None, &AtomicBool::new(false)).unwrap();
    let m = r.motion.as_ref().unwrap();
    let (frames, _) = gaitlab::pipeline::cycle_frames(&r.prepared).unwrap();
    assert_eq!(m.frames, frames, "{manifest}: every frame of the cycle solved");
    assert!(
        m.max_constraint_violation() < 1e-9,
        "{manifest}: |Φ| {}",
        m.max_constraint_violation()
    );
    let rms = m.rms_marker_error_m().unwrap();
    assert!(rms < 0.03, "{manifest}: marker RMS {rms} m");
    let knee = m.dof_names.iter().position(|n| n == "r_knee_flexion").unwrap();
    let (i, peak) = m
        .coordinates
        .iter()
        .map(|c| c[knee])
        .enumerate()
        .fold((0, f64::MIN), |b, (i, v)| if v > b.1 { (i, v) } else { b });
    let toe_off = r.prepared.cycle.as_ref().unwrap().toe_off_pct.unwrap();
    assert!(
        m.cycle_pct[i] > toe_off,
        "{manifest}: knee peak at {:.0} % before toe off {toe_off:.0} %",
        m.cycle_pct[i]
    );
    assert!(
        (50.0..=75.0).contains(&peak),
        "{manifest}: knee flexion peak {peak:.1}°"
    );
}

#[test]
fn opensim_subject01_kinematics() {
    if shared_trials().is_none() {
        return;
    }
    check_real("opensim-subject01.toml");
}

#[test]
fn opensim_rajagopal_kinematics() {
    if shared_trials().is_none() {
        return;
    }
    check_real("opensim-rajagopal-walk.toml");
}
