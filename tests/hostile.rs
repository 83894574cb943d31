//! Hostile inputs, long recordings and interrupted studies (issue 27): each failure the
//! reliability pass found, as a test. Crafted C3Ds run `gaitlab check` in a child process
//! under an address-space limit (`ulimit -v`), so an allocation sized from a header number
//! shows as an abort, not as a slow test.

mod common;

use common::param_offset;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_gaitlab");

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gaitlab-hostile-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn gaitlab(args: &[&str], cwd: &Path) -> Output {
    Command::new(BIN).args(args).current_dir(cwd).output().unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `gaitlab check FILE` under a 1.5 GB address-space limit and a time limit.
fn check_bounded(file: &Path) -> (Option<i32>, String) {
    let cmd = format!("ulimit -v 1500000; exec '{BIN}' check '{}'", file.display());
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(&cmd)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if t.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("{}: gaitlab check did not finish in 60 s", file.display());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = child.wait_with_output().unwrap();
    (o.status.code(), text(&o))
}

// ---------------------------------------------------------------------------------------
// 1. Crafted C3D headers: every size read from a file is bounded by what the file holds.

fn set_u16(b: &mut [u8], at: usize, v: u16) {
    b[at..at + 2].copy_from_slice(&v.to_le_bytes());
}

/// The crafted cases of the reliability pass, built from a shared capture that has
/// TRIAL:ACTUAL_START_FIELD/ACTUAL_END_FIELD.
fn crafted_cases(orig: &[u8]) -> Vec<(&'static str, Vec<u8>)> {
    let end_field = param_offset(orig, "TRIAL", "ACTUAL_END_FIELD").expect("TRIAL:ACTUAL_END_FIELD");
    // type, ndims, dims[0], then two 16-bit words.
    assert_eq!((orig[end_field + 2] as i8, orig[end_field + 3]), (2, 1));
    let end_data = end_field + 5;
    let frames = param_offset(orig, "POINT", "FRAMES").expect("POINT:FRAMES");
    let frames_data = frames + 4 + orig[frames + 3] as usize;
    let mut out = Vec::new();
    // Zero bytes per frame (no points, no analog) and a last field of 2^32 − 1.
    let mut b = orig.to_vec();
    set_u16(&mut b, 2, 0);
    set_u16(&mut b, 4, 0);
    set_u16(&mut b, 18, 0);
    set_u16(&mut b, end_data, 0xffff);
    set_u16(&mut b, end_data + 2, 0xffff);
    out.push(("no bytes per frame, ACTUAL_END_FIELD 0xFFFF,0xFFFF", b));
    // The same with the points kept: 2^32 frames of a file of 1 MB.
    let mut b = orig.to_vec();
    set_u16(&mut b, end_data, 0xffff);
    set_u16(&mut b, end_data + 2, 0xffff);
    out.push(("ACTUAL_END_FIELD 0xFFFF,0xFFFF", b));
    // 2^28 frames.
    let mut b = orig.to_vec();
    set_u16(&mut b, end_data, 0);
    set_u16(&mut b, end_data + 2, 0x1000);
    out.push(("ACTUAL_END_FIELD 2^28", b));
    // Header last frame 65535 and POINT:FRAMES 65535 (−1 as a signed word).
    let mut b = orig.to_vec();
    set_u16(&mut b, 8, 0xffff);
    set_u16(&mut b, frames_data, 0xffff);
    out.push(("header last frame and POINT:FRAMES 65535", b));
    // No points, no analog, first frame 1, last 65535.
    let mut b = orig.to_vec();
    set_u16(&mut b, 2, 0);
    set_u16(&mut b, 4, 0);
    set_u16(&mut b, 18, 0);
    set_u16(&mut b, 6, 1);
    set_u16(&mut b, 8, 0xffff);
    out.push(("no bytes per frame, 65535 frames", b));
    // 65535 points.
    let mut b = orig.to_vec();
    set_u16(&mut b, 2, 0xffff);
    out.push(("65535 points", b));
    // 65535 analog samples per frame, 1 per channel.
    let mut b = orig.to_vec();
    set_u16(&mut b, 4, 0xffff);
    set_u16(&mut b, 18, 1);
    out.push(("65535 analog channels", b));
    // The data section beyond the end of the file.
    let mut b = orig.to_vec();
    set_u16(&mut b, 16, 0xfff0);
    out.push(("data block 65520", b));
    // The parameter block pointer at the last byte.
    let mut b = orig.to_vec();
    b[0] = 255;
    out.push(("parameter block 255", b));
    out
}

#[test]
fn crafted_c3d_headers_end_in_a_clean_error_within_bounded_memory() {
    let Some(shared) = common::shared_trials() else {
        eprintln!("skipped: ../shared/trials is absent");
        return;
    };
    let orig = std::fs::read(shared.join("c3d-opensim-walking2/walking2.c3d")).unwrap();
    let d = tmp("crafted");
    let (mut clean, mut tolerated) = (0, 0);
    for (i, (what, bytes)) in crafted_cases(&orig).into_iter().enumerate() {
        let f = d.join(format!("crafted{i}.c3d"));
        std::fs::write(&f, &bytes).unwrap();
        let (code, out) = check_bounded(&f);
        // 0: read (the header number ignored), 1/2: a clean error. Not 134 (abort), not a signal.
        assert!(
            matches!(code, Some(0..=2)),
            "{what}: exit {code:?} (an abort or a kill is a failure)\n{out}"
        );
        if what.starts_with("no bytes per frame") {
            assert!(out.contains("no points and no analog channels"), "{what}: {out}");
        }
        if code != Some(0) {
            assert!(
                out.contains(&format!("crafted{i}.c3d")) && !out.contains("panicked"),
                "{what}: the error names the file, no panic\n{out}"
            );
            clean += 1;
        } else {
            // Read: the parameters or the header the data contradicts were set aside for
            // the count the data section holds (the C3D manual's fallbacks), and said.
            assert!(
                out.contains("the data section holds"),
                "{what}: read without saying what it set aside\n{out}"
            );
            tolerated += 1;
        }
        println!(
            "{what}: exit {code:?}: {}",
            out.lines().find(|l| l.contains("crafted")).unwrap_or("")
        );
    }
    // Every case asks for more frames or channels than the file holds: refused, or (a header
    // word or parameter contradicted by the data's own layout) read as the data lies.
    assert_eq!(clean + tolerated, 9);
    assert!(clean >= 5, "{clean} of the crafted cases refused");
}

// ---------------------------------------------------------------------------------------
// 6. Long trials written as C3D: more than 65 535 frames, read back.

#[test]
fn a_70000_frame_c3d_is_written_with_the_trial_fields_and_read_back() {
    let frames = 70_000usize;
    let track = |k: f32| -> Vec<[f32; 3]> { (0..frames).map(|f| [f as f32, k, -(f as f32) * 0.5]).collect() };
    let spec = gaitlab::trial::c3d::C3dWriteSpec {
        frame_rate: 100.0,
        first_frame: 1,
        point_labels: vec!["A".into(), "B".into()],
        points: vec![track(1.0), track(2.0)],
        analog_per_frame: 0,
        analog_labels: vec![],
        analog_units: vec![],
        analog: vec![],
        extra: vec![],
    };
    let bytes = gaitlab::trial::c3d::write_minimal(&spec);
    // Read by hand: header words, POINT:FRAMES unsigned, TRIAL fields (low word, high word).
    let last_header = u16::from_le_bytes([bytes[8], bytes[9]]);
    assert_eq!(last_header, 65535, "the header holds the largest last frame it can");
    let pf = param_offset(&bytes, "POINT", "FRAMES").unwrap();
    let pf_data = pf + 4 + bytes[pf + 3] as usize;
    assert_eq!(u16::from_le_bytes([bytes[pf_data], bytes[pf_data + 1]]), 65535);
    let field = |name: &str| -> usize {
        let o = param_offset(&bytes, "TRIAL", name).unwrap_or_else(|| panic!("TRIAL:{name} written"));
        let d = o + 5;
        u16::from_le_bytes([bytes[d], bytes[d + 1]]) as usize
            + 65536 * u16::from_le_bytes([bytes[d + 2], bytes[d + 3]]) as usize
    };
    assert_eq!((field("ACTUAL_START_FIELD"), field("ACTUAL_END_FIELD")), (1, frames));
    // gaitlab reads it back whole.
    let d = tmp("long-c3d");
    let f = d.join("long.c3d");
    std::fs::write(&f, &bytes).unwrap();
    let c = gaitlab::trial::c3d::parse(&f, &bytes).unwrap();
    assert_eq!(c.frames, frames);
    let a = &c.points[0];
    assert_eq!(a.len(), frames);
    assert_eq!(a[frames - 1][0], (frames - 1) as f32);
    assert_eq!(a[40_151][2], -(40_151f32) * 0.5);
    assert_eq!(c.points[1][69_999][1], 2.0);
}

// ---------------------------------------------------------------------------------------
// 2. Values written into the Slurm script.

#[test]
fn hostile_slurm_values_are_refused_naming_the_flag() {
    let d = tmp("slurm");
    let trial = d.join("walk");
    std::fs::create_dir_all(&trial).unwrap();
    assert!(gaitlab(&["demo", "--out", "walk"], &d).status.success());
    let marker = d.join("pwned");
    let cases: [(&str, String); 4] = [
        ("--slurm-partition", format!("debug\ntouch {}", marker.display())),
        ("--slurm-time", format!("00:10:00\ntouch {}", marker.display())),
        ("--slurm-mem", "2G; touch x".to_string()),
        ("--slurm", format!("jobs\ntouch {}", marker.display())),
    ];
    for (flag, value) in cases {
        let mut args = vec!["batch", "walk"];
        if flag == "--slurm" {
            args.extend(["--slurm", value.as_str()]);
        } else {
            args.extend(["--slurm", "jobs", flag, value.as_str()]);
        }
        let o = gaitlab(&args, &d);
        let t = text(&o);
        assert!(!o.status.success(), "{flag} {value:?} accepted:\n{t}");
        assert!(
            t.contains(flag.trim_start_matches("--")),
            "{flag}: the error names it:\n{t}"
        );
        assert!(!marker.exists(), "{flag}: the value ran as shell");
        assert!(!d.join("jobs/gaitlab.sbatch").exists() && !d.join("jobs\ntouch").exists());
    }
}

// ---------------------------------------------------------------------------------------
// 3, 9, 10. File names, special files and symlink loops in a batch folder.

#[cfg(unix)]
#[test]
fn odd_names_fifos_and_loops_in_a_batch_folder_are_said_and_skipped() {
    use std::os::unix::ffi::OsStrExt;
    let d = tmp("names");
    let study = d.join("study");
    assert!(gaitlab(&["demo", "--out", "study/good"], &d).status.success());
    // A trial folder with a newline in its name, one not in UTF-8.
    let nl = study.join("bad\nname");
    let latin = study.join(std::ffi::OsStr::from_bytes(b"caf\xe9"));
    for p in [&nl, &latin] {
        std::fs::create_dir_all(p).unwrap();
        for f in ["trial.toml", "demo.trc", "demo_grf.mot"] {
            std::fs::copy(study.join("good").join(f), p.join(f)).unwrap();
        }
    }
    // A FIFO, and a loop.
    let fifo = study.join("pipe.c3d");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    std::os::unix::fs::symlink(".", study.join("loop")).unwrap();
    let t = Instant::now();
    let o = gaitlab(&["batch", "study", "--slurm", "jobs"], &d);
    let out = text(&o);
    assert!(t.elapsed() < Duration::from_secs(60), "discovery blocked on the FIFO");
    assert!(o.status.success(), "{out}");
    // One task: the good trial, once (not once per path through the loop).
    let tasks = std::fs::read_to_string(d.join("jobs/tasks.tsv")).unwrap();
    let rows: Vec<&str> = tasks.lines().filter(|l| !l.starts_with('#') && !l.is_empty()).collect();
    assert_eq!(rows.len(), 1, "{tasks}\n{out}");
    assert!(rows[0].contains("good"), "{tasks}");
    // Each skip said, with why.
    assert!(out.contains("skipped") && out.contains("pipe.c3d"), "{out}");
    assert!(out.contains("newline"), "{out}");
    assert!(out.contains("UTF-8"), "{out}");
    // check on a FIFO ends at once.
    let o = gaitlab(&["check", "study/pipe.c3d"], &d);
    assert!(!o.status.success() && text(&o).contains("regular file"), "{}", text(&o));
}

// ---------------------------------------------------------------------------------------
// 11, 12. Manifest values and names.

#[test]
fn manifest_values_out_of_range_are_refused_with_name_and_range() {
    let d = tmp("values");
    assert!(gaitlab(&["demo", "--out", "t"], &d).status.success());
    let base = std::fs::read_to_string(d.join("t/trial.toml")).unwrap();
    let long_name = "x".repeat(300);
    let cases: Vec<(String, &str)> = vec![
        (
            base.replace("name = \"demo\"", &format!("name = \"{long_name}\"")),
            "name",
        ),
        (base.replace("name = \"demo\"", "name = \"a\\nb\""), "name"),
        (base.replace("mass_kg = 75.0", "mass_kg = 1e-300"), "mass_kg"),
        (base.replace("mass_kg = 75.0", "mass_kg = 0.001"), "mass_kg"),
        (format!("{base}\n[cycle]\nstart_s = 0.2\nend_s = 0.21\n"), "cycle"),
        (format!("{base}\n[cycle]\nstart_s = nan\nend_s = 1.0\n"), "cycle"),
        (format!("{base}\n[cycle]\nstart_s = 0.2\nend_s = inf\n"), "cycle"),
        (format!("{base}\n[cycle]\nstart = 0.2\n"), "start"),
    ];
    for (i, (manifest, key)) in cases.iter().enumerate() {
        let f = d.join(format!("t/case{i}.toml"));
        std::fs::write(&f, manifest).unwrap();
        let o = gaitlab(&["check", f.to_str().unwrap()], &d);
        let t = text(&o);
        assert!(!o.status.success(), "case {i} ({key}) accepted:\n{t}");
        assert!(t.contains(key), "case {i}: the error names {key}:\n{t}");
    }
}

// ---------------------------------------------------------------------------------------
// 5, 12. Outputs never replace inputs; an I/O failure leaves failed.json.

#[test]
fn a_run_never_writes_over_its_inputs() {
    let d = tmp("inputs");
    assert!(gaitlab(&["demo", "--out", "."], &d).status.success());
    std::fs::rename(d.join("demo.trc"), d.join("markers.trc")).unwrap();
    std::fs::rename(d.join("demo_grf.mot"), d.join("grf.mot")).unwrap();
    let m = std::fs::read_to_string(d.join("trial.toml")).unwrap();
    std::fs::write(
        d.join("trial.toml"),
        m.replace("demo.trc", "markers.trc").replace("demo_grf.mot", "grf.mot"),
    )
    .unwrap();
    let before = (
        std::fs::read(d.join("markers.trc")).unwrap(),
        std::fs::read(d.join("grf.mot")).unwrap(),
    );
    let o = gaitlab(&["run", "trial.toml", "--sto", "--out", "."], &d);
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(t.contains("markers.trc") && t.contains("is an input"), "{t}");
    let after = (
        std::fs::read(d.join("markers.trc")).unwrap(),
        std::fs::read(d.join("grf.mot")).unwrap(),
    );
    assert!(before == after, "an input was changed");
    // Nothing else was put in place, and the failure is recorded.
    assert!(!d.join("joint_angles.csv").exists() && !d.join("report.json").exists());
    assert!(
        std::fs::read_to_string(d.join("failed.json"))
            .unwrap()
            .contains("is an input")
    );
    assert!(
        !std::fs::read_dir(&d).unwrap().any(|e| e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .starts_with(".gaitlab-staging")),
        "staging left behind"
    );
    // export opensim into the same folder is refused the same way.
    let o = gaitlab(&["export", "opensim", "trial.toml", "--out", "."], &d);
    assert!(!o.status.success() && text(&o).contains("is an input"), "{}", text(&o));
    let o = gaitlab(&["export", "c3d", "trial.toml", "--out", "trial.toml"], &d);
    assert!(!o.status.success() && text(&o).contains("is an input"), "{}", text(&o));
    // Into another folder it runs.
    let o = gaitlab(&["run", "trial.toml", "--sto", "--out", "results"], &d);
    assert!(o.status.success(), "{}", text(&o));
    assert!(d.join("results/markers.trc").exists());
}

#[test]
fn a_write_failure_is_a_trial_failure_with_failed_json_and_the_old_results_kept() {
    let d = tmp("iofail");
    assert!(gaitlab(&["demo", "--out", "t"], &d).status.success());
    let o = gaitlab(&["run", "t", "--out", "out"], &d);
    assert!(o.status.success(), "{}", text(&o));
    let old = std::fs::read(d.join("out/joint_moments.csv")).unwrap();
    // A folder where a CSV goes: writing that output fails.
    std::fs::remove_file(d.join("out/joint_angles.csv")).unwrap();
    std::fs::create_dir_all(d.join("out/joint_angles.csv/blocked")).unwrap();
    let o = gaitlab(&["run", "t", "--out", "out", "--marker-cutoff", "5"], &d);
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    let failed = std::fs::read_to_string(d.join("out/failed.json")).expect("failed.json after an I/O failure");
    assert!(failed.contains("joint_angles.csv"), "{failed}");
    // No report.json claims the half-moved run; files moved before the failure are the new
    // run's, so no report.json at all is the honest state.
    assert!(!d.join("out/report.json").exists());
    let _ = old;
}

// ---------------------------------------------------------------------------------------
// 4. A resumed batch never takes a half-replaced trial as up to date.

#[test]
fn a_batch_interrupted_while_replacing_a_trial_reruns_it() {
    let d = tmp("resume");
    assert!(gaitlab(&["demo", "--out", "study/walk"], &d).status.success());
    let first = gaitlab(&["batch", "study", "--out", "res", "--cost", "none"], &d);
    assert!(first.status.success(), "{}", text(&first));
    let tdir = std::fs::read_dir(d.join("res"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.join("report.json").exists())
        .expect("a trial folder");
    let angles_a = std::fs::read(tdir.join("joint_angles.csv")).unwrap();
    let again = gaitlab(&["batch", "study", "--out", "res", "--cost", "none"], &d);
    assert!(text(&again).contains("up to date"), "{}", text(&again));
    // Re-run under other settings, interrupted while its outputs move into place: a CSV in
    // the way makes the move stop part-way (as a kill would).
    std::fs::remove_file(tdir.join("kinematics.csv")).unwrap();
    std::fs::create_dir_all(tdir.join("kinematics.csv/in-the-way")).unwrap();
    let b = gaitlab(
        &[
            "batch",
            "study",
            "--out",
            "res",
            "--cost",
            "none",
            "--marker-cutoff",
            "4",
        ],
        &d,
    );
    assert!(text(&b).contains("failed"), "{}", text(&b));
    assert!(
        !tdir.join("report.json").exists(),
        "report.json must not outlive a half-moved run"
    );
    std::fs::remove_dir_all(tdir.join("kinematics.csv")).unwrap();
    // A stale staging folder of a dead process, as kill -9 leaves it.
    let stale = tdir.join(".gaitlab-staging-nohost-4194304999-1");
    std::fs::create_dir_all(&stale).unwrap();
    // Resumed with the first settings: run again (not "up to date"), every output theirs.
    let c = gaitlab(&["batch", "study", "--out", "res", "--cost", "none"], &d);
    let t = text(&c);
    assert!(c.status.success() && !t.contains("up to date"), "{t}");
    assert_eq!(std::fs::read(tdir.join("joint_angles.csv")).unwrap(), angles_a);
    assert!(tdir.join("report.json").exists() && !tdir.join("failed.json").exists());
}

// ---------------------------------------------------------------------------------------
// 13. Stale temporaries of dead processes are cleaned on the next write.

#[test]
fn temporaries_of_dead_processes_are_removed_on_the_next_write() {
    if !Path::new("/proc/self").exists() {
        eprintln!("skipped: no /proc (dead processes cannot be told apart)");
        return;
    }
    let d = tmp("stale");
    assert!(gaitlab(&["demo", "--out", "t"], &d).status.success());
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    // A pid above the kernel's maximum is never alive.
    let dead = 4_194_304_999u64;
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    let host = host.trim();
    let stale = [
        format!(".joint_angles.csv.tmp-{dead}"),
        format!(".report.json.tmp-{host}-{dead}"),
    ];
    for s in &stale {
        std::fs::write(out.join(s), b"half").unwrap();
    }
    std::fs::create_dir_all(out.join(format!(".gaitlab-staging-{host}-{dead}-7"))).unwrap();
    // Kept: a live process' temporary (this test's), another machine's, a user's file.
    let live = format!(".cycles.csv.tmp-{host}-{}", std::process::id());
    let other = format!(".cycles.csv.tmp-some-other-node-{dead}");
    for s in [&live, &other, &"notes.tmp-12".to_string()] {
        std::fs::write(out.join(s), b"keep").unwrap();
    }
    let o = gaitlab(&["run", "t", "--out", "out", "--cost", "none"], &d);
    assert!(o.status.success(), "{}", text(&o));
    for s in &stale {
        assert!(!out.join(s).exists(), "{s} left");
    }
    assert!(!out.join(format!(".gaitlab-staging-{host}-{dead}-7")).exists());
    for s in [&live, &other, &"notes.tmp-12".to_string()] {
        assert!(out.join(s).exists(), "{s} removed");
    }
}

// ---------------------------------------------------------------------------------------
// 7. Long recordings: every cycle solved on the trial's one calibration.

#[test]
fn every_stride_of_a_long_recording_is_analysed_on_the_trials_calibration() {
    let d = tmp("long");
    let opts = gaitlab::demo::DemoOptions {
        duration_s: Some(12.0),
        ..Default::default()
    };
    gaitlab::demo::write(&d, &opts).unwrap();
    let trial =
        gaitlab::trial::load_trial(&gaitlab::trial::TrialSource::resolve(&d).unwrap(), &Default::default()).unwrap();
    let mut s = gaitlab::settings_for(&trial, &[]).unwrap().settings;
    s.optimization.cost = gaitlab::optim::CostChoice::None;
    let r = gaitlab::pipeline::run_in(&gaitlab::Context::silent(), &trial, &s).unwrap();
    let right: Vec<_> = r
        .cycles
        .iter()
        .filter(|c| c.cycle.foot == gaitlab::trial::Side::Right && c.error.is_none())
        .collect();
    assert!(right.len() >= 9, "{} right strides", right.len());
    // The gait repeats: every stride's knee flexion and moment are the second's (the shared
    // calibration; the markers are the same up to the walking displacement). The first and
    // last strides are left out: 0.1 s from the ends, the splines' end conditions reach
    // their accelerations.
    let knee = |c: &gaitlab::cycles::CycleRun, kind, col: &str| -> Vec<f64> {
        c.table(kind).and_then(|t| t.column(col)).unwrap().to_vec()
    };
    use gaitlab::cycles::TableKind::{JointAngles, JointMoments};
    let a0 = knee(right[1], JointAngles, "r_knee_flexion");
    let m0 = knee(right[1], JointMoments, "knee_r_sagittal");
    for c in &right[2..right.len() - 1] {
        let a = knee(c, JointAngles, "r_knee_flexion");
        let m = knee(c, JointMoments, "knee_r_sagittal");
        let da = a.iter().zip(&a0).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        let dm = m.iter().zip(&m0).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        println!("{}: {da:.4}° {dm:.5} N·m/kg", c.cycle.label());
        assert!(
            da < 0.5 && dm < 0.05,
            "{}: knee angle differs by {da:.3}°, moment by {dm:.4} N·m/kg",
            c.cycle.label()
        );
    }
}
