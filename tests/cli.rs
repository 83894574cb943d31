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
    assert!(
        e.contains("signal.marker_cutoff_hz") && e.contains("'fast'") && !e.contains("panicked"),
        "{e}"
    );
}

/// `gaitlab settings` prints the settings in force with each value's source: the demo's own
/// manifest, a flag, a settings file and a deprecated alias (with its note).
#[test]
fn settings_prints_the_effective_settings_with_their_sources() {
    let dir = std::env::temp_dir().join(format!("gaitlab-cli-settings-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("over.toml");
    std::fs::write(
        &file,
        "[optimization]\ncost = \"ciams\"\n[signal.qa]\nspike_min_m = 0.02\n",
    )
    .unwrap();
    let out = gaitlab(&[
        "settings",
        "demo",
        "--settings",
        file.to_str().unwrap(),
        "--force-cutoff-hz",
        "12",
        "--muscles",
        "both",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let line = |key: &str| {
        text.lines()
            .find(|l| l.starts_with(&format!("{key} =")))
            .unwrap_or_else(|| panic!("no {key} in\n{text}"))
            .to_string()
    };
    // The demo manifest sets the knee and the marker cut-off; the rest as given.
    assert!(
        line("knee").contains("hinge") && line("knee").contains("# manifest"),
        "{text}"
    );
    assert!(line("force_cutoff_hz").contains("12") && line("force_cutoff_hz").contains("# flag --force-cutoff-hz"));
    assert!(
        line("cost").contains("ciams") && line("cost").contains("# file"),
        "{text}"
    );
    assert!(line("spike_min_m").contains("0.02") && line("spike_min_m").contains("# file"));
    assert!(
        line("legs").contains("both") && line("legs").contains("# flag --muscles"),
        "{text}"
    );
    assert!(line("free_moment").contains("# default"), "{text}");
    assert!(text.contains("--muscles is now --legs"), "{text}");
    // The same as JSON.
    let out = gaitlab(&["settings", "demo", "--json", "--cost", "both"]);
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["optimization"]["cost"]["value"], "both");
    assert_eq!(j["optimization"]["cost"]["source"], "flag --cost");
    assert_eq!(j["signal"]["pad_s"]["source"], "default");
    // A wrong path in --set is refused by name.
    let bad = gaitlab(&["settings", "demo", "--set", "signal.pad=1"]);
    let e = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(2), "{e}");
    assert!(
        e.contains("signal.pad") && e.contains("did you mean signal.pad_s"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
