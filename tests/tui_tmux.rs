//! Runs tests/tui_tmux.sh (the scripted tmux session) when tmux is installed.

#[test]
fn scripted_tmux_session() {
    if std::process::Command::new("tmux").arg("-V").output().is_err() {
        eprintln!("skipped: tmux is not installed (.ci/run installs it)");
        return;
    }
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/tui_tmux.sh");
    let shared = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/trials");
    let capture = std::env::temp_dir().join(format!("gaitlab-tmux-capture-{}", std::process::id()));
    std::fs::create_dir_all(&capture).unwrap();
    let mut cmd = std::process::Command::new("sh");
    cmd.arg(script).arg(env!("CARGO_BIN_EXE_gaitlab")).arg(&capture);
    if shared.is_dir() {
        cmd.arg(&shared);
    } else {
        eprintln!("the bare-C3D part is skipped: {} is absent", shared.display());
    }
    let out = cmd.output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{text}");
    assert!(out.status.success(), "{text}");
}
