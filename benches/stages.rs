//! Criterion benchmarks of the pipeline stages: reading and filtering the largest shared
//! trial, the kinematic consistency of the demo trial, and its inverse dynamics.

use criterion::{Criterion, criterion_group, criterion_main};
use gaitlab::kinematics;
use gaitlab::model::ModelTables;
use gaitlab::pipeline::{self, Settings};
use gaitlab::protocol::Protocol;
use gaitlab::signal;
use gaitlab::trial::{TrialSource, load_trial};
use std::hint::black_box;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

fn demo_settings() -> Settings {
    let mut s = Settings::default();
    s.signal.marker_cutoff_hz = None;
    s.signal.force_cutoff_hz = None;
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

fn consistency(c: &mut Criterion) {
    let trial = demo_trial();
    let s = demo_settings();
    let tables = Arc::new(ModelTables::load().unwrap());
    let proto = Protocol::load("lbl44", &tables).unwrap();
    let prepared = signal::prepare(&trial, &s.signal, pipeline::foot_markers(&trial, Some(&proto))).unwrap();
    let (frames, cycle) = pipeline::cycle_frames(&prepared).unwrap();
    let mut group = c.benchmark_group("demo kinematic consistency (112 frames)");
    for analyze in [true, false] {
        let name = if analyze {
            "with SVD rank/condition"
        } else {
            "without SVD"
        };
        group.bench_function(name, |b| {
            b.iter(|| {
                let mo = pipeline::measure_trial(&trial, &prepared, &proto, &tables, &s.signal, &frames).unwrap();
                let opts = kinematics::CalibrateOptions {
                    neutral: None,
                    knee_axis_correction: true,
                    lengths: &mo.lengths,
                    length_source: "dynamic",
                    mass_kg: 75.0,
                    height_m: Some(1.81),
                };
                let cal = kinematics::calibrate(tables.clone(), &mo.measured, &proto, &opts).unwrap();
                let h = kinematics::histories(&cal, prepared.rate_hz);
                let targets = kinematics::targets(&h, &tables).unwrap();
                let window = kinematics::Window {
                    frames: frames.clone(),
                    rate_hz: prepared.rate_hz,
                    cycle: (cycle.0, cycle.1),
                };
                let solve = gaitlab::multibody::solve::SolveSettings {
                    analyze,
                    ..Default::default()
                };
                black_box(
                    kinematics::consistent(cal, &targets, &window, &|_, _| None, &solve, &mut |_, _| true).unwrap(),
                )
            })
        });
    }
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
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = read_and_filter, consistency, inverse_dynamics, static_optimization
}
criterion_main!(benches);
