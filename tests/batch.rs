//! `gaitlab batch` on the shared trials: one summary row per trial (failures with their
//! reason), merged cycles and mean ± SD tables, session.svg, up-to-date skipping, and the
//! same results from a Slurm job array on a real single-node Slurm (skipped, saying so,
//! when ../shared is absent or Slurm cannot run here).

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn gaitlab(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_gaitlab")).args(args).output().unwrap()
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gaitlab-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

use common::csv_rows;

/// The six trials: the five fixture manifests and a C3D that cannot be read (walking2.c3d
/// cut short, written to `dir`).
fn six_trials(shared: &Path, dir: &Path) -> Vec<String> {
    let bytes = std::fs::read(shared.join("c3d-opensim-walking2/walking2.c3d")).unwrap();
    std::fs::create_dir_all(dir).unwrap();
    let truncated = dir.join("truncated.c3d");
    std::fs::write(&truncated, &bytes[..3000]).unwrap();
    vec![
        common::fixture("").display().to_string(),
        truncated.display().to_string(),
    ]
}

fn column(h: &[String], name: &str) -> usize {
    h.iter()
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no column {name} in {h:?}"))
}

#[test]
fn a_batch_summarises_every_trial_and_skips_what_is_up_to_date() {
    let Some(shared) = common::shared_trials() else { return };
    let out = temp("batch");
    let o = out.to_str().unwrap().to_string();
    let norm = shared.join("../reference/normative/schwartz2008_curves.csv");
    let mut args: Vec<String> = vec!["batch".into()];
    let broken = temp("batch-broken");
    args.extend(six_trials(&shared, &broken));
    args.extend([
        "--out".into(),
        o.clone(),
        "--jobs".into(),
        "2".into(),
        "--cost".into(),
        "none".into(),
    ]);
    args.extend(["--normative".into(), norm.display().to_string()]);
    let argv: Vec<&str> = args.iter().map(String::as_str).collect();
    let r = gaitlab(&argv);
    let stdout = String::from_utf8_lossy(&r.stdout).to_string();
    let stderr = String::from_utf8_lossy(&r.stderr).to_string();
    // A failed trial makes the exit code 1, and is named with its reason.
    assert_eq!(r.status.code(), Some(1), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("failed  truncated: ") && stdout.contains("past the end of the file"),
        "{stdout}"
    );
    let (h, rows) = csv_rows(&out.join("summary.csv"));
    assert_eq!(rows.len(), 6, "{rows:?}");
    let (status, reason, cr, cl) = (
        column(&h, "status"),
        column(&h, "reason"),
        column(&h, "cycles_right"),
        column(&h, "cycles_left"),
    );
    let row = |id: &str| {
        rows.iter()
            .find(|r| r[0] == id)
            .unwrap_or_else(|| panic!("no row {id}"))
    };
    assert_eq!(row("truncated")[status], "failed");
    assert!(row("truncated")[reason].contains("truncated.c3d"));
    for (id, right, left) in [
        ("opensim-subject01", "1", "1"),
        ("opensim-rajagopal-walk", "1", "1"),
        ("c3d-vicon-cgm24-walking", "4", "3"),
        ("c3d-vicon-pig-fullbody-lower", "3", "2"),
        // Its manifest gives no marker diameter: fitted to the stored joint centres.
        ("c3d-vicon-pig-fullbody", "3", "2"),
    ] {
        let r = row(id);
        assert_eq!(
            (r[status].as_str(), r[cr].as_str(), r[cl].as_str()),
            ("ok", right, left),
            "{id}: {r:?}"
        );
    }
    // cycles.csv: one row per cycle of every analysed trial, with its spatiotemporal values.
    let (ch, cycles) = csv_rows(&out.join("cycles.csv"));
    assert_eq!(cycles.len(), 9 + 7 + 5, "{} cycles", cycles.len());
    let cad = column(&ch, "cadence_steps_per_min");
    assert!(
        cycles
            .iter()
            .all(|c| c[cad].parse::<f64>().is_ok_and(|v| (80.0..140.0).contains(&v)))
    );
    // normalized/: mean and SD over every right cycle of every trial.
    let (nh, n) = csv_rows(&out.join("normalized/joint_angles_right.csv"));
    assert_eq!(n.len(), 101);
    assert_eq!(
        n[0][column(&nh, "n")],
        "12",
        "right cycles with kinematics: 1 + 1 + 4 + 3 + 3"
    );
    let (_, mom) = csv_rows(&out.join("normalized/joint_moments_left.csv"));
    // Left kinetics: subject01, Rajagopal, CGM2.4 and the two Plug-in Gait manifests one each.
    assert_eq!(mom[50][1], "5");
    // No cost asked (`--cost none`): no muscles, no activation tables.
    assert!(!out.join("normalized/activations_left.csv").exists());
    // The mean is the mean of the trials' own cycle curves.
    let (kh, k) = csv_rows(&out.join("opensim-subject01/cycles/joint_angles_right.csv"));
    assert_eq!(k.len(), 101);
    let kc = column(&kh, "r_knee_flexion");
    let subject01: f64 = k[70][kc].parse().unwrap();
    assert!((50.0..75.0).contains(&subject01), "{subject01}");
    // session.svg: an SVG with the 24 panels of the clinical panel and grey normative bands.
    let svg = std::fs::read_to_string(out.join("session.svg")).unwrap();
    let doc = roxmltree::Document::parse(&svg).expect("session.svg is XML");
    let texts: Vec<&str> = doc.descendants().filter_map(|n| n.text()).collect();
    for t in [
        "knee flexion",
        "hip moment (+ extensor)",
        "ankle power (+ generation)",
        "pelvic obliquity (+ up)",
    ] {
        assert!(texts.iter().any(|x| x.contains(t)), "session.svg lacks {t}");
    }
    assert!(
        texts
            .iter()
            .any(|x| x.contains("normative schwartz2008_curves.csv (Free)"))
    );
    let grey = doc
        .descendants()
        .filter(|n| n.tag_name().name() == "polygon" && n.attribute("fill") == Some("#C8C8C8"))
        .count();
    assert_eq!(grey, 16, "normative bands: 8 angles, 5 moments, 3 powers");
    // Again: everything up to date, nothing re-run; --force re-runs.
    let r = gaitlab(&argv);
    assert_eq!(r.status.code(), Some(1));
    let (h, rows) = csv_rows(&out.join("summary.csv"));
    let run = column(&h, "run");
    let ok: Vec<&Vec<String>> = rows.iter().filter(|r| r[1] == "ok").collect();
    assert!(ok.iter().all(|r| r[run] == "up to date"), "{rows:?}");
    // Other settings are not up to date.
    let mut changed = args.clone();
    changed.extend(["--marker-cutoff".into(), "5".into()]);
    let argv2: Vec<&str> = changed.iter().map(String::as_str).collect();
    gaitlab(&argv2);
    let (h, rows) = csv_rows(&out.join("summary.csv"));
    let run = column(&h, "run");
    assert!(
        rows.iter().filter(|r| r[1] == "ok").all(|r| r[run] == "ran"),
        "{rows:?}"
    );
    std::fs::remove_dir_all(&out).ok();
    std::fs::remove_dir_all(&broken).ok();
}

/// Start a single-node Slurm with ../shared/tools/slurm-local.sh; None (saying why) when
/// it cannot run here.
fn slurm(shared: &Path, state: &Path) -> Option<String> {
    let tool = shared.join("../tools/slurm-local.sh");
    if !tool.is_file() {
        eprintln!("skipped: {} is absent", tool.display());
        return None;
    }
    let r = Command::new("bash").arg(&tool).arg("start").arg(state).output().ok()?;
    let text = String::from_utf8_lossy(&r.stdout).to_string();
    match text.lines().find_map(|l| l.strip_prefix("export SLURM_CONF=")) {
        Some(conf) if r.status.success() => Some(conf.trim().to_string()),
        _ => {
            eprintln!(
                "skipped: Slurm could not be started here (slurm-wlm and munge are needed; .ci/run installs them): {}",
                String::from_utf8_lossy(&r.stderr)
            );
            None
        }
    }
}

struct StopSlurm(PathBuf, PathBuf);
impl Drop for StopSlurm {
    fn drop(&mut self) {
        let _ = Command::new("bash").arg(&self.0).arg("stop").arg(&self.1).output();
    }
}

/// With a cost, every cycle with kinetics of every trial has its leg's muscles, pooled at the
/// top like the joint tables (as many cycles with muscles as with kinetics, per side).
#[test]
fn a_batch_pools_every_strides_muscles() {
    let Some(_) = common::shared_trials() else { return };
    let out = temp("batch-muscles");
    let trials =
        ["opensim-subject01.toml", "opensim-rajagopal-walk.toml"].map(|m| common::fixture(m).display().to_string());
    let mut args: Vec<&str> = vec!["batch"];
    args.extend(trials.iter().map(String::as_str));
    let o = out.display().to_string();
    args.extend(["--out", &o, "--cost", "sinmf", "--solve", "cycle"]);
    let r = gaitlab(&args);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stdout));
    for side in ["right", "left"] {
        let (ah, act) = csv_rows(&out.join(format!("normalized/activations_{side}.csv")));
        let (_, mom) = csv_rows(&out.join(format!("normalized/joint_moments_{side}.csv")));
        assert_eq!(act.len(), 101);
        assert_eq!(
            act[50][1], mom[50][1],
            "{side}: cycles with muscles = cycles with kinetics"
        );
        let suffix = if side == "right" { "_r_mean" } else { "_l_mean" };
        let sol = column(&ah, &format!("soleus{suffix}"));
        // The soleus works in stance (its push-off peak) and rests in swing.
        let peak =
            |range: std::ops::Range<usize>| range.map(|k| act[k][sol].parse::<f64>().unwrap()).fold(0.0, f64::max);
        let (stance, swing) = (peak(30..60), peak(70..95));
        assert!(
            stance > 0.03 && swing < stance / 3.0,
            "{side} soleus: peak {stance} in 30–60 %, {swing} in 70–95 %"
        );
    }
    // Each trial's own cycles, and the analysed stride among them.
    let (_, own) = csv_rows(&out.join("opensim-rajagopal-walk/cycles/activations_right.csv"));
    assert_eq!(own.len() % 101, 0);
    // The session report has them in a section of their own, the session figure a row.
    let html = out.with_extension("html");
    let r = gaitlab(&["report", &o, "--out", html.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let text = std::fs::read_to_string(&html).unwrap();
    assert!(
        text.contains("id=\"activations\"") && text.contains("soleus activation"),
        "no muscle section in the report"
    );
    let svg = std::fs::read_to_string(out.join("session.svg")).unwrap();
    assert!(svg.contains("soleus activation"), "session.svg has no muscle row");
    std::fs::remove_dir_all(&out).ok();
    std::fs::remove_file(&html).ok();
}

#[test]
fn a_slurm_job_array_gives_what_a_local_batch_gives() {
    let Some(shared) = common::shared_trials() else { return };
    let state = temp("slurm-state");
    let Some(conf) = slurm(&shared, &state) else { return };
    let _stop = StopSlurm(shared.join("../tools/slurm-local.sh"), state.clone());
    let (local, array) = (temp("batch-local"), temp("batch-slurm"));
    let broken = temp("slurm-broken");
    let trials = six_trials(&shared, &broken);
    let settings = ["--cost", "sinmf"];
    // The array: a script and a task list, submitted and waited for.
    let mut args: Vec<String> = vec!["batch".into()];
    args.extend(trials.iter().cloned());
    args.extend(["--slurm".into(), array.display().to_string()]);
    args.extend(settings.iter().map(|s| s.to_string()));
    let argv: Vec<&str> = args.iter().map(String::as_str).collect();
    let r = gaitlab(&argv);
    let stdout = String::from_utf8_lossy(&r.stdout).to_string();
    assert!(r.status.success(), "{stdout}{}", String::from_utf8_lossy(&r.stderr));
    let script = array.join("gaitlab-array.sh");
    assert!(
        stdout.contains(&format!("sbatch {}", std::fs::canonicalize(&script).unwrap().display())),
        "{stdout}"
    );
    let text = std::fs::read_to_string(&script).unwrap();
    assert!(
        text.contains("#SBATCH --array=0-5") && text.contains("%A_%a.out"),
        "{text}"
    );
    // The flags travel as a settings file the tasks read (`--settings`), not as arguments.
    assert!(text.contains("--settings '"), "{text}");
    let layer = std::fs::read_to_string(array.join("settings.toml")).unwrap();
    let parsed: toml::Value = toml::from_str(&layer).expect("settings.toml parses");
    assert_eq!(parsed["optimization"]["cost"].as_str(), Some("sinmf"), "{layer}");
    let sub = Command::new("sbatch")
        .env("SLURM_CONF", &conf)
        .arg("--wait")
        .arg(&script)
        .output()
        .expect("sbatch");
    // The array fails as a whole when one task fails (the truncated C3D).
    let said = String::from_utf8_lossy(&sub.stdout).to_string();
    assert!(
        said.contains("Submitted batch job"),
        "{said}{}",
        String::from_utf8_lossy(&sub.stderr)
    );
    let merged = gaitlab(&["batch", "--merge", array.to_str().unwrap()]);
    let m = String::from_utf8_lossy(&merged.stdout).to_string();
    assert!(m.contains("5 trials analysed, 1 failed, 0 missing"), "{m}");
    assert!(m.contains("failed  truncated: "), "{m}");
    // The same trials locally.
    let mut args: Vec<String> = vec!["batch".into()];
    args.extend(trials.iter().cloned());
    args.extend(["--out".into(), local.display().to_string()]);
    args.extend(settings.iter().map(|s| s.to_string()));
    let argv: Vec<&str> = args.iter().map(String::as_str).collect();
    gaitlab(&argv);
    // Equal: summary (but for this run's outcome and the seconds), cycles and means.
    let strip = |p: &Path| {
        let (h, rows) = csv_rows(p);
        let skip = [column(&h, "run"), column(&h, "seconds")];
        rows.into_iter()
            .map(|r| {
                r.into_iter()
                    .enumerate()
                    .filter(|(i, _)| !skip.contains(i))
                    .map(|(_, c)| c)
                    .collect::<Vec<_>>()
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(strip(&array.join("summary.csv")), strip(&local.join("summary.csv")));
    for f in [
        "cycles.csv",
        "spatiotemporal_summary.csv",
        "normalized/joint_angles_right.csv",
        "normalized/joint_angles_left.csv",
        "normalized/joint_moments_left.csv",
        "normalized/joint_powers_right.csv",
    ] {
        let a = std::fs::read_to_string(array.join(f)).unwrap();
        let b = std::fs::read_to_string(local.join(f)).unwrap();
        assert_eq!(a, b, "{f} differs between the Slurm array and the local batch");
    }
    // The array's logs are where the script says.
    let logs = std::fs::read_dir(array.join("logs")).unwrap().count();
    assert!(logs >= 6, "{logs} log files");
    for d in [&local, &array, &broken] {
        std::fs::remove_dir_all(d).ok();
    }
}

/// A trial that produces no analysis (an EMG-only recording: no markers) is `failed` with
/// its reason in a batch, not `ran`.
#[test]
fn a_trial_that_produces_no_analysis_is_a_failure() {
    let Some(shared) = common::shared_trials() else {
        eprintln!("skipped: ../shared/trials is absent");
        return;
    };
    let dir = temp("batch-emg-only");
    std::fs::create_dir_all(&dir).unwrap();
    let emg = shared.join("c3d-sample-suite/sample_00/Cometa Systems/EMG Data Cometa.c3d");
    std::fs::copy(&emg, dir.join("emg_only.c3d")).unwrap();
    let out = dir.join("out");
    let r = gaitlab(&[
        "batch",
        dir.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--cost",
        "none",
    ]);
    let stdout = String::from_utf8_lossy(&r.stdout).to_string();
    assert_eq!(
        r.status.code(),
        Some(1),
        "{stdout}{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let (h, rows) = csv_rows(&out.join("summary.csv"));
    let (status, reason) = (column(&h, "status"), column(&h, "reason"));
    assert_eq!(rows.len(), 1, "{rows:?}");
    assert_eq!(rows[0][status], "failed", "{rows:?}");
    assert!(
        rows[0][reason].contains("no markers to analyse") || rows[0][reason].contains("no analysis"),
        "{rows:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
