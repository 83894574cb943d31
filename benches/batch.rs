//! Batch scaling: 40 trials (the five fixture manifests over the shared trials, cycled)
//! with 1 and with 2 trials at a time, each trial a full `gaitlab run` (SINMF) written to
//! disk. Prints the wall time per trial and the throughput ratio. A plain timing harness,
//! not criterion: one batch is ~20 s, and the ratio is the figure wanted.
//!
//! `cargo bench --bench batch` (needs ../shared; says so and stops without it).

use gaitlab::batch::{Task, run_all};
use gaitlab::context::Context;
use std::path::PathBuf;
use std::time::Instant;

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    if !root.join("../shared/trials").is_dir() {
        eprintln!("skipped: ../shared/trials is absent");
        return;
    }
    let manifests: Vec<PathBuf> = [
        "opensim-subject01.toml",
        "opensim-rajagopal-walk.toml",
        "c3d-vicon-cgm24-walking.toml",
        "c3d-vicon-pig-fullbody-lower.toml",
    ]
    .iter()
    .map(|m| root.join("tests/fixtures/trials").join(m))
    .collect();
    let n: usize = std::env::var("GAITLAB_BENCH_TRIALS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(40);
    let tasks: Vec<Task> = (0..n)
        .map(|i| Task {
            id: format!("t{i:02}"),
            path: manifests[i % manifests.len()].clone(),
        })
        .collect();
    let o = gaitlab::settings::Layer::new(gaitlab::settings::Origin::Flag, "");
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut secs = Vec::new();
    // (trials at a time, thread budget): one trial at a time on one core, one at a time
    // with every core for its per-frame work, two at a time on one core each.
    for (jobs, budget) in [(1, 1), (1, cores), (2, 2)] {
        let out = std::env::temp_dir().join(format!("gaitlab-bench-batch-{jobs}-{budget}"));
        let _ = std::fs::remove_dir_all(&out);
        std::fs::create_dir_all(&out).unwrap();
        let t0 = Instant::now();
        let ctx = Context::silent().with_threads(budget);
        let r = run_all(&ctx, &tasks, &out, &o, jobs, true, &|_| {});
        let s = t0.elapsed().as_secs_f64();
        let failed = r
            .iter()
            .filter(|(o, _)| matches!(o, gaitlab::batch::TrialOutcome::Failed(_)))
            .count();
        println!(
            "batch/{n} trials/jobs {jobs}, {budget} thread(s) in all: {s:.2} s wall, {:.3} s per trial, {:.2} trials/s, {failed} failed",
            s / n as f64,
            n as f64 / s
        );
        secs.push(s);
        let _ = std::fs::remove_dir_all(&out);
    }
    println!(
        "batch/throughput jobs 2 ÷ jobs 1 (one thread per trial): {:.2}×; ÷ jobs 1 using every core: {:.2}×",
        secs[0] / secs[2],
        secs[1] / secs[2]
    );
}
