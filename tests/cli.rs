//! The command line's own parsing: every flag `gaitlab run --help` lists is accepted and lands
//! in the settings report.json records (a clap type mismatch panics only when the flag is used).

fn gaitlab(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn cut_offs_on_the_command_line_reach_the_settings() {
    let out = std::env::temp_dir().join(format!("gaitlab-cli-cutoff-{}", std::process::id()));
    let o = out.to_str().unwrap();
    let run = gaitlab(&[
        "run",
        "demo",
        "--cost",
        "none",
        "--marker-cutoff",
        "6",
        "--force-cutoff",
        "none",
        "--out",
        o,
    ]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["settings"]["signal"]["marker_cutoff_hz"], 6.0);
    assert_eq!(report["settings"]["signal"]["force_cutoff_hz"], "none");
    let _ = std::fs::remove_dir_all(&out);
    // A value that is neither: a usage error naming it, not a panic.
    let bad = gaitlab(&["run", "demo", "--marker-cutoff", "fast", "--out", o]);
    let e = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(2), "{e}");
    assert!(e.contains("'fast' is not a cut-off") && !e.contains("panicked"), "{e}");
}
