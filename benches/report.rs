//! Writing the session report: a batch output of the shared Vicon captures (full-body and
//! CGM2.4 walks, made once here by `gaitlab batch`), read, scored against the Schwartz 2008
//! workbook and written as one HTML file; and the comparison of the two with SPM.

use criterion::{Criterion, criterion_group, criterion_main};
use std::path::PathBuf;
use std::process::Command;

fn report(c: &mut Criterion) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let trials = root.join("../shared/trials");
    let workbook = root.join("../shared/reference/normative/Formatted- Schwartz2008.xlsx");
    if !trials.is_dir() || !workbook.is_file() {
        eprintln!("skipped report: ../shared is absent");
        return;
    }
    let bin = root.join("target/release/gaitlab");
    if !bin.is_file() {
        eprintln!("skipped report: build the binary first (cargo build --release)");
        return;
    }
    let tmp = std::env::temp_dir().join(format!("gaitlab-bench-report-{}", std::process::id()));
    let (a, b) = (tmp.join("a"), tmp.join("b"));
    for (out, t) in [(&a, "c3d-vicon-pig-fullbody"), (&b, "c3d-vicon-cgm24-walking")] {
        let ok = Command::new(&bin)
            .args([
                "batch",
                trials.join(t).to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "--cost",
                "none",
            ])
            .output()
            .is_ok_and(|o| o.status.success());
        if !ok {
            eprintln!("skipped report: the batch of {t} failed");
            return;
        }
    }
    let normative = gaitlab::normative::load(&workbook, None).unwrap();
    let o = gaitlab::report::ReportOptions {
        title: None,
        normative: Some(&normative),
        model: Default::default(),
    };
    let mut group = c.benchmark_group("session report");
    group.sample_size(20);
    group.bench_function("read the Schwartz 2008 workbook", |bch| {
        bch.iter(|| gaitlab::normative::load(&workbook, None).unwrap())
    });
    group.bench_function("one session (the full-body capture) to report.html", |bch| {
        bch.iter(|| gaitlab::report::write_session(&a, &tmp.join("report.html"), &o).unwrap())
    });
    group.bench_function("two sessions compared, SPM of every panel variable", |bch| {
        bch.iter(|| gaitlab::report::write_comparison(&a, &b, &tmp.join("cmp").join("compare.html"), &o).unwrap())
    });
    group.finish();
    let _ = std::fs::remove_dir_all(&tmp);
}

criterion_group!(benches, report);
criterion_main!(benches);
