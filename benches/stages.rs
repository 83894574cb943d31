//! Criterion benchmarks of the pipeline stages: reading and filtering the largest shared
//! trial, the protocol + kinematics stages of the demo and of subject01 (1 and 2 threads
//! for the per-frame SVD analysis), subject01's whole run, the demo's inverse dynamics,
//! muscle geometry and static optimization.

use criterion::{Criterion, criterion_group, criterion_main};
use gaitlab::context::Context;
use gaitlab::kinematics;
use gaitlab::model::ModelTables;
use gaitlab::pipeline::{self, Settings};
use gaitlab::protocol::{Protocol, measurement};
use gaitlab::signal;
use gaitlab::trial::{TrialSource, load_trial};
use std::hint::black_box;
use std::path::PathBuf;

use std::sync::atomic::AtomicBool;

fn demo_settings() -> Settings {
    let mut s = Settings::default();
    s.signal.marker_cutoff_hz = None;
    s.signal.force_cutoff_hz = None;
    // The demo's markers were made with hinge knees (its manifest says so).
    s.kinematics.knee = gaitlab::kinematics::KneeModel::Hinge;
    s
}

fn demo_trial() -> gaitlab::trial::Trial {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/demo");
    load_trial(&TrialSource::resolve(&dir).unwrap(), &Default::default()).unwrap()
}

fn read_and_filter(c: &mut Criterion) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/trials/c3d-vicon-pig-3fp/Vicon_analysis.c3d");
    if !path.exists() {
        eprintln!("skipped read_and_filter: {} absent", path.display());
        return;
    }
    let src = TrialSource::resolve(&path).unwrap();
    c.bench_function(
        "read + filter Vicon_analysis.c3d (2.4 MB, 694 frames, 3 plates at 1800 Hz)",
        |b| {
            b.iter(|| {
                let t = load_trial(&src, &Default::default()).unwrap();
                black_box(signal::prepare(&t, &Default::default(), None).unwrap())
            })
        },
    );
}

/// Protocol + kinematics stages of a trial, exactly as `pipeline::run_in` calls them.
fn kinematics_stages(ctx: &Context, trial: &gaitlab::trial::Trial, s: &Settings) -> gaitlab::kinematics::Motion {
    let tables = ModelTables::process().unwrap();
    let proto = Protocol::load(trial.protocol.as_ref().unwrap(), &tables).unwrap();
    let feet = measurement::foot_markers(trial, Some(&proto));
    let prepared = signal::stage(ctx, trial, &s.signal, &s.cycle, feet).unwrap();
    let (frames, cycle) = prepared.cycle_frames().unwrap();
    let mo = measurement::stage(ctx, trial, &prepared, &proto, &tables, &s.signal, &frames).unwrap();
    let window = kinematics::Window {
        frames,
        rate_hz: prepared.rate_hz,
        cycle,
    };
    kinematics::stage(ctx, tables, &proto, &mo, &trial.subject, &window, &s.kinematics).unwrap()
}

fn consistency(c: &mut Criterion) {
    let trial = demo_trial();
    let s = demo_settings();
    let mut group = c.benchmark_group("demo kinematic consistency (112 frames)");
    for analyze in [true, false] {
        let name = if analyze {
            "with rank/condition"
        } else {
            "without rank/condition"
        };
        let mut s = s.clone();
        s.kinematics.analyze = analyze;
        group.bench_function(name, |b| {
            b.iter(|| black_box(kinematics_stages(&Context::silent(), &trial, &s)))
        });
    }
    group.finish();
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/trials/opensim-subject01.toml");
    let shared = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/trials/opensim-subject01");
    if !shared.is_dir() {
        eprintln!("skipped subject01 benchmarks: {} absent", shared.display());
        return;
    }
    let trial = load_trial(&TrialSource::resolve(&manifest).unwrap(), &Default::default()).unwrap();
    let s = Settings::for_trial(&trial).unwrap();
    let mut group = c.benchmark_group("subject01 (75 frames)");
    for threads in [1, 2] {
        let ctx = Context::silent().with_threads(threads);
        group.bench_function(format!("protocol + kinematics stages, {threads} thread(s)"), |b| {
            b.iter(|| black_box(kinematics_stages(&ctx, &trial, &s)))
        });
    }
    group.bench_function("whole run, SINMF", |b| {
        b.iter(|| black_box(pipeline::run_in(&Context::silent(), &trial, &s).unwrap()))
    });
    group.finish();
}

fn inverse_dynamics(c: &mut Criterion) {
    let trial = demo_trial();
    let r = pipeline::run(&trial, &demo_settings(), None, &AtomicBool::new(false)).unwrap();
    let m = r.motion.as_ref().unwrap();
    c.bench_function("demo inverse dynamics + Newton–Euler (112 frames)", |b| {
        b.iter(|| {
            black_box(
                gaitlab::dynamics::inverse::solve(m, &r.prepared, 75.0, &Default::default(), &mut |_, _| true).unwrap(),
            )
        })
    });
}

fn static_optimization(c: &mut Criterion) {
    use gaitlab::optim::static_opt::{self, Cost, SoSettings, StaticOptimizer};
    let trial = demo_trial();
    let r = pipeline::run(&trial, &demo_settings(), None, &AtomicBool::new(false)).unwrap();
    let (m, d, g) = (
        r.motion.as_ref().unwrap(),
        r.dynamics.as_ref().unwrap(),
        r.muscles.as_ref().unwrap(),
    );
    let so = SoSettings::default();
    let ms = gaitlab::muscle::MuscleSettings::default();
    c.bench_function("demo muscle geometry + moment arms (112 frames)", |b| {
        b.iter(|| black_box(gaitlab::muscle::geometry::analyse(m, g.set.clone(), &mut |_, _| true).unwrap()))
    });
    // The thesis' fixed-point paths, for comparison with the default gait2392 paths
    // (conditional and moving points).
    let model = &m.calibrated.model;
    let thesis = gaitlab::muscle::MuscleTables::load_paths(&model.tables, gaitlab::muscle::PathModel::Thesis).unwrap();
    let thesis_set = gaitlab::muscle::scaling::scale(&thesis, model, (0.7, 1.0)).unwrap();
    c.bench_function("demo muscle geometry + moment arms, thesis paths (112 frames)", |b| {
        b.iter(|| black_box(gaitlab::muscle::geometry::analyse(m, thesis_set.clone(), &mut |_, _| true).unwrap()))
    });
    for cost in [Cost::Sinmf, Cost::Ciams] {
        // One frame of loading response (muscles alone suffice there), solver reused.
        let mut opt = StaticOptimizer::new(g, cost, &so, &ms);
        let n = 20;
        opt.frame(&static_opt::input(g, m, d, n)).unwrap();
        c.bench_function(
            &format!("static optimization {} one frame (reused solver)", cost.key()),
            |b| b.iter(|| black_box(opt.frame(&static_opt::input(g, m, d, n)).unwrap())),
        );
        c.bench_function(
            &format!("static optimization {} whole cycle (112 frames)", cost.key()),
            |b| b.iter(|| black_box(static_opt::solve(g, m, d, cost, &so, &ms, &mut |_, _| true).unwrap())),
        );
    }
    // Compliant tendons: passes over the cycle until the tendon forces settle (CIAMS settles;
    // SINMF may run its 20 passes).
    let compliant = gaitlab::muscle::MuscleSettings {
        tendon: gaitlab::muscle::hill::Tendon::Compliant,
        ..ms
    };
    c.bench_function(
        "static optimization ciams whole cycle, compliant tendons (112 frames)",
        |b| b.iter(|| black_box(static_opt::solve(g, m, d, Cost::Ciams, &so, &compliant, &mut |_, _| true).unwrap())),
    );
}

/// Static optimization of both legs (86 muscles, 14 DOFs) with the sliding knees.
fn static_optimization_both_legs(c: &mut Criterion) {
    use gaitlab::optim::static_opt::{self, Cost, SoSettings, StaticOptimizer};
    let trial = demo_trial();
    let mut s = demo_settings();
    s.kinematics.knee = gaitlab::kinematics::KneeModel::Sliding;
    s.muscles.legs = gaitlab::muscle::hill::Legs::Both;
    let r = pipeline::run(&trial, &s, None, &AtomicBool::new(false)).unwrap();
    let (m, d, g) = (
        r.motion.as_ref().unwrap(),
        r.dynamics.as_ref().unwrap(),
        r.muscles.as_ref().unwrap(),
    );
    let so = SoSettings::default();
    c.bench_function("demo muscle geometry, both legs, sliding knees (112 frames)", |b| {
        b.iter(|| black_box(gaitlab::muscle::geometry::analyse(m, g.set.clone(), &mut |_, _| true).unwrap()))
    });
    for cost in [Cost::Sinmf, Cost::Ciams] {
        let mut opt = StaticOptimizer::new(g, cost, &so, &s.muscles);
        let n = 20;
        opt.frame(&static_opt::input(g, m, d, n)).unwrap();
        c.bench_function(
            &format!(
                "static optimization {} one frame, both legs (reused solver)",
                cost.key()
            ),
            |b| b.iter(|| black_box(opt.frame(&static_opt::input(g, m, d, n)).unwrap())),
        );
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = read_and_filter, consistency, inverse_dynamics, static_optimization, static_optimization_both_legs
}
criterion_main!(benches);
