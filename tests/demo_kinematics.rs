//! The generated demo trial: regenerating it reproduces the committed files, and the
//! kinematic analysis recovers the generator's motion exactly (no noise) and converges
//! with 2 mm marker noise.

mod common;
#[allow(unused_imports)]
use common::ZipEq;
use gaitlab::demo::{DemoOptions, generate};
use gaitlab::pipeline::{Results, Settings, run};
use gaitlab::trial::manifest::LoadOptions;
use gaitlab::trial::{TrialSource, load_trial};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

fn data_demo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/demo")
}

fn numbers(text: &str) -> Vec<f64> {
    text.split(|c: char| c.is_whitespace() || c == ',')
        .filter_map(|w| w.parse::<f64>().ok())
        .collect()
}

#[test]
fn regenerating_the_demo_reproduces_the_committed_files() {
    let files = generate(&DemoOptions::default()).unwrap();
    for (name, text) in &files.files {
        let committed = std::fs::read_to_string(data_demo().join(name)).unwrap();
        let (a, b) = (numbers(text), numbers(&committed));
        assert_eq!(a.len(), b.len(), "{name}: number count differs");
        let worst = a
            .iter()
            .zip_eq(&b)
            .map(|(x, y)| (x - y).abs() / (1.0 + y.abs()))
            .fold(0.0, f64::max);
        assert!(
            worst < 1e-9,
            "{name}: regenerated values differ by {worst:e} (relative)"
        );
    }
}

fn analyse(dir: &Path, settings: &Settings) -> (gaitlab::trial::Trial, Results) {
    let t = load_trial(&TrialSource::resolve(dir).unwrap(), &LoadOptions::default()).unwrap();
    let r = run(&t, settings, None, &AtomicBool::new(false)).unwrap();
    (t, r)
}

fn demo_settings(trial_dir: &Path) -> Settings {
    let t = load_trial(&TrialSource::resolve(trial_dir).unwrap(), &LoadOptions::default()).unwrap();
    // The manifest's settings (the cut-offs, and the hinge knees the markers were made with).
    let s = Settings::for_trial(&t).unwrap();
    assert_eq!(
        s.kinematics.knee,
        gaitlab::kinematics::KneeModel::Hinge,
        "the demo manifest says hinge"
    );
    s
}

#[test]
fn noise_free_demo_round_trip() {
    let dir = data_demo();
    let (_, r) = analyse(&dir, &demo_settings(&dir));
    let m = r.motion.as_ref().unwrap();
    // Right heel strike to right heel strike at 100 Hz: the frames bracketing the two events.
    let c = r.prepared.cycle.as_ref().unwrap();
    let (a, b) = ((c.start_s * 100.0).floor() as usize, (c.end_s * 100.0).ceil() as usize);
    assert!((1.10..1.14).contains(&(c.end_s - c.start_s)), "{c:?}");
    assert_eq!(m.frames, (a..=b).collect::<Vec<_>>(), "{c:?}");
    for q in &m.quality {
        assert!(q.phi_max < 1e-9, "frame {}: |Φ| = {:e}", q.frame, q.phi_max);
        assert!(
            q.velocity_residual < 1e-9,
            "frame {}: |Φq v − ν| = {:e}",
            q.frame,
            q.velocity_residual
        );
        assert!(q.acceleration_residual < 1e-9);
        assert_eq!(q.rank, Some(96));
        // The Cardan drivers stay well conditioned over the whole motion.
        let c = q.condition.unwrap();
        assert!(c < 100.0, "frame {}: condition number {c}", q.frame);
        assert!(q.marker_rms_m.unwrap() < 1e-6);
    }
    // Recovered coordinates equal the generator's (truth.csv) within 1e-6 rad.
    let truth = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    let mut lines = truth.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &header[1..],
        m.dof_names.iter().map(String::as_str).collect::<Vec<_>>().as_slice()
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    for (i, &k) in m.frames.iter().enumerate() {
        let row = &rows[k];
        assert!((row[0] - m.times[i]).abs() < 1e-9);
        for (d, name) in m.dof_names.iter().enumerate() {
            let err = (m.coordinates[i][d] - row[d + 1]).abs();
            let tol = if name.ends_with("_m") {
                1e-6
            } else {
                1e-6_f64.to_degrees()
            };
            assert!(err < tol, "frame {k} {name}: {} vs {}", m.coordinates[i][d], row[d + 1]);
        }
    }
    // The segment lengths recover the generator's uniform scale 1.81 / 1.75.
    for s in &m.calibrated.scales {
        assert!((s.factor - 1.81 / 1.75).abs() < 1e-6, "{}: {}", s.segment, s.factor);
    }
}

#[test]
fn noisy_demo_still_converges_at_every_frame() {
    let dir = std::env::temp_dir().join(format!("gaitlab-demo-noise-{}", std::process::id()));
    gaitlab::demo::write(
        &dir,
        &DemoOptions {
            noise_mm: 2.0,
            seed: 7,
            duration_s: None,
        },
    )
    .unwrap();
    let mut s = Settings::default();
    s.signal.marker_cutoff_hz = Some(6.0);
    s.signal.force_cutoff_hz = None;
    let (_, r) = analyse(&dir, &s);
    let m = r.motion.as_ref().unwrap();
    assert!((113..=115).contains(&m.frames.len()), "{} frames", m.frames.len());
    assert!(m.max_constraint_violation() < 1e-9);
    let rms = m.rms_marker_error_m().unwrap();
    assert!(rms < 0.01, "marker RMS {rms} m with 2 mm noise");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn position_analysis_converges_from_a_perturbed_start() {
    // Newton–Raphson from a configuration several centimetres and degrees away.
    let dir = data_demo();
    let (_, r) = analyse(&dir, &demo_settings(&dir));
    let m = r.motion.as_ref().unwrap();
    let sol = &m.solutions[40];
    let model = &m.calibrated.model;
    let hist = gaitlab::kinematics::histories(&m.calibrated, 100.0);
    let targets = gaitlab::kinematics::targets(&hist, &model.tables).unwrap();
    let sys = model.system(&targets);
    let mut q = sol.q.clone();
    let delta = nalgebra::DVector::from_fn(96, |i, _| 0.03 * ((i * 7919 % 13) as f64 / 6.0 - 1.0));
    q.retract(&delta);
    let t = m.times[40];
    let s = gaitlab::multibody::solve::solve_frame(&sys, &q, t, &Default::default()).unwrap();
    assert!(s.iterations >= 2 && s.phi_max < 1e-10);
    for (a, b) in s.q.poses.iter().zip_eq(&sol.q.poses) {
        assert!((a.r - b.r).norm() < 1e-8 && (a.a - b.a).norm() < 1e-8);
    }
}

/// Without the subject's mass the demo gets the same kinematics — to the last bit (the mass
/// enters only the kinetics) — and a mass estimated from the plates' impulse over the
/// strides, said in a warning; never a fixed guess.
#[test]
fn without_a_mass_the_kinematics_are_the_same_and_the_mass_comes_from_the_plates() {
    let s = demo_settings(&data_demo());
    let (mut t, with) = analyse(&data_demo(), &s);
    let true_mass = t.subject.mass_kg.unwrap();
    t.subject.mass_kg = None;
    let without = run(&t, &s, None, &AtomicBool::new(false)).unwrap();
    let (a, b) = (with.motion.as_ref().unwrap(), without.motion.as_ref().unwrap());
    assert_eq!(a.coordinates, b.coordinates);
    assert!(with.dynamics.is_some() && without.dynamics.is_some());
    let estimated = without.subject.mass_kg.unwrap();
    assert!(
        (estimated - true_mass).abs() / true_mass < 0.03,
        "{estimated} kg against {true_mass} kg"
    );
    assert!(without.subject.sources["mass_kg"].to_string().starts_with("estimated:"));
    assert!(
        without
            .warnings
            .iter()
            .any(|w| w.code == gaitlab::warning::Code::SubjectAssumed && w.message.contains("mass_kg")),
        "{:?}",
        without.warnings
    );
    // With no plates either (the events kept, as a file would store them), nothing can
    // give the mass: kinematics only.
    t.file_events = with.prepared.events.clone();
    t.plates.clear();
    let bare = run(&t, &s, None, &AtomicBool::new(false)).unwrap();
    assert_eq!(bare.motion.as_ref().unwrap().coordinates, a.coordinates);
    assert!(bare.dynamics.is_none() && bare.optimization.is_empty());
}
