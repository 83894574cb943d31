//! Criterion benchmarks of the whole-cycle muscle solve (`optimization.solve = cycle`) on the
//! Rajagopal walking trial's stride (118 frames at 100 Hz): one leg's 43 muscles and both
//! legs' 86, SINMF of the activations (one solve), of the excitations (sign passes) and
//! CIAMS, beside the frame-by-frame static optimization of the same frames. Skipped when
//! ../shared is absent.

use criterion::{Criterion, criterion_group, criterion_main};
use gaitlab::muscle::hill::Legs;
use gaitlab::optim::static_opt::{self, Cost, SoSettings};
use gaitlab::optim::{CostChoice, cycle};
use gaitlab::pipeline::{Results, Settings, run};
use gaitlab::settings::{CostVariable, SolveMode};
use gaitlab::trial::{TrialSource, load_trial};
use std::hint::black_box;
use std::path::PathBuf;

fn rajagopal(legs: Legs) -> Option<Results> {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/trials/opensim-rajagopal-walk.toml");
    let shared = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/trials/opensim-rajagopal-walk");
    if !shared.is_dir() {
        eprintln!("skipped: {} absent", shared.display());
        return None;
    }
    let trial = load_trial(&TrialSource::resolve(&manifest).ok()?, &Default::default()).ok()?;
    let mut s = Settings::default();
    s.optimization.cost = CostChoice::None;
    s.muscles.legs = legs;
    run(&trial, &s, None, &Default::default()).ok()
}

fn period(r: &Results) -> Option<f64> {
    r.prepared
        .cycle
        .as_ref()
        .filter(|c| !c.is_stance())
        .map(|c| c.end_s - c.start_s)
}

fn whole_cycle(c: &mut Criterion) {
    for (legs, label) in [
        (Legs::Right, "one leg, 43 muscles"),
        (Legs::Both, "both legs, 86 muscles"),
    ] {
        let Some(r) = rajagopal(legs) else {
            return;
        };
        let (geo, m, d) = (
            r.muscles.as_ref().unwrap(),
            r.motion.as_ref().unwrap(),
            r.dynamics.as_ref().unwrap(),
        );
        let ms = r.settings.muscles;
        let mut group = c.benchmark_group(format!("Rajagopal stride ({} frames), {label}", m.frames.len()));
        group.sample_size(10);
        for (name, cost, variable) in [
            ("cycle SINMF of activations", Cost::Sinmf, CostVariable::Activation),
            ("cycle SINMF of excitations", Cost::Sinmf, CostVariable::Excitation),
            ("cycle CIAMS", Cost::Ciams, CostVariable::Activation),
        ] {
            let s = SoSettings {
                solve: SolveMode::Cycle,
                cost_variable: variable,
                ..Default::default()
            };
            group.bench_function(name, |b| {
                b.iter(|| black_box(cycle::solve(geo, m, d, cost, &s, &ms, period(&r), &[]).unwrap()))
            });
        }
        // Compliant tendons: the fixed point, one whole-cycle solve per pass.
        let compliant = gaitlab::muscle::MuscleSettings {
            tendon: gaitlab::settings::Tendon::Compliant,
            ..ms
        };
        let s = SoSettings {
            solve: SolveMode::Cycle,
            ..Default::default()
        };
        group.bench_function("cycle SINMF of activations, compliant tendons", |b| {
            b.iter(|| black_box(cycle::solve(geo, m, d, Cost::Sinmf, &s, &compliant, period(&r), &[]).unwrap()))
        });
        let s = SoSettings::default();
        group.bench_function("frame by frame SINMF", |b| {
            b.iter(|| black_box(static_opt::solve(geo, m, d, Cost::Sinmf, &s, &ms, &mut |_, _| true).unwrap()))
        });
        group.finish();
    }
}

criterion_group!(benches, whole_cycle);
criterion_main!(benches);
