//! Long recordings (issue 27): the demo gait walked on for 15 s to 10 minutes (1 500 to
//! 60 000 frames at 100 Hz, 13 to ~540 strides), each a full `gaitlab run` (SINMF) in a
//! child process of its own, so that its peak memory is its own. Prints, per length, the
//! time of every stage (report.json `timings_ms`), the process' peak memory after each
//! (`memory_peak_mb`), and the time per 1 000 frames: flat when every stage is linear.
//! A plain timing harness, not criterion: the longest run is about a minute.
//!
//! `cargo bench --bench long_recording` (GAITLAB_BENCH_LONG_S="15,60" picks the lengths).

use std::path::Path;
use std::process::Command;
use std::time::Instant;

fn main() {
    let lengths: Vec<f64> = std::env::var("GAITLAB_BENCH_LONG_S")
        .ok()
        .map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![15.0, 60.0, 150.0, 300.0, 600.0]);
    let bin = env!("CARGO_BIN_EXE_gaitlab");
    let root = std::env::temp_dir().join(format!("gaitlab-bench-long-{}", std::process::id()));
    let stages = [
        "signal",
        "measurement",
        "kinematics",
        "dynamics",
        "cycles",
        "muscles",
        "optimization_sinmf",
    ];
    println!(
        "{:>8} {:>7} {:>8} {:>9}  {}  (ms; peak MB after the stage in brackets)",
        "frames",
        "strides",
        "total_s",
        "ms/kframe",
        stages.join(" | ")
    );
    for s in lengths {
        let dir = root.join(format!("{s}s"));
        let opts = gaitlab::demo::DemoOptions {
            duration_s: Some(s),
            ..Default::default()
        };
        if let Err(e) = gaitlab::demo::write(&dir, &opts) {
            eprintln!("{s} s: {e}");
            continue;
        }
        let out = dir.join("out");
        let t = Instant::now();
        let status = Command::new(bin).arg("run").arg(&dir).arg("--out").arg(&out).output();
        let total = t.elapsed().as_secs_f64();
        match status {
            Ok(o) if o.status.success() => {}
            Ok(o) => {
                eprintln!("{s} s: gaitlab run failed: {}", String::from_utf8_lossy(&o.stderr));
                continue;
            }
            Err(e) => {
                eprintln!("{s} s: {e}");
                continue;
            }
        }
        print_row(&out.join("report.json"), (s * 100.0).round() + 1.0, total, &stages);
        let _ = std::fs::remove_dir_all(&dir);
    }
    let _ = std::fs::remove_dir_all(&root);
}

fn print_row(report: &Path, frames: f64, total_s: f64, stages: &[&str]) {
    let Ok(text) = std::fs::read_to_string(report) else {
        eprintln!("{}: not written", report.display());
        return;
    };
    let Ok(r) = serde_json::from_str::<serde_json::Value>(&text) else {
        eprintln!("{}: not JSON", report.display());
        return;
    };
    let strides: u64 = ["right", "left"]
        .iter()
        .filter_map(|k| r["cycle_counts"][k].as_u64())
        .sum();
    let cells: Vec<String> = stages
        .iter()
        .map(|k| {
            format!(
                "{:.0} [{:.0}]",
                r["timings_ms"][k].as_f64().unwrap_or(f64::NAN),
                r["memory_peak_mb"][k].as_f64().unwrap_or(f64::NAN)
            )
        })
        .collect();
    println!(
        "{frames:>8.0} {strides:>7} {total_s:>8.1} {:>9.1}  {}",
        1e3 * total_s / (frames / 1e3),
        cells.join(" | ")
    );
}
