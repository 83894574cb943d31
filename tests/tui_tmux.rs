//! Runs tests/tui_tmux.sh (the scripted tmux session) when tmux is installed.

#[test]
fn scripted_tmux_session() {
    if std::process::Command::new("tmux").arg("-V").output().is_err() {
        eprintln!("skipped: tmux is not installed (.ci/run installs it)");
        return;
    }
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/tui_tmux.sh");
    let out = std::process::Command::new("sh")
        .arg(script)
        .arg(env!("CARGO_BIN_EXE_gaitlab"))
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{text}");
    assert!(out.status.success(), "{text}");
}
