//! The C3D community's reader test files (the c3d.org sample suite in
//! ../shared/trials/c3d-sample-suite): every file that ezc3d reads is read by gaitlab, holding
//! what tests/fixtures/c3d_sample_suite.csv lists (ezc3d 1.7.2's reading: frames, points,
//! analog channels, plate types), and — when the `ezc3d` Python package can be imported or
//! installed — with the same point and analog values as ezc3d reads at the same samples. The
//! big-endian (SGI/MIPS) files, which ezc3d refuses, read as their Intel twins. The quirks
//! gaitlab tolerates are said as warnings; no message carries raw binary.

mod common;

use gaitlab::trial::c3d::{C3dFile, read_file};
use std::path::{Path, PathBuf};

fn suite() -> Option<PathBuf> {
    let p = common::shared_trials()?.join("c3d-sample-suite");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipped: {} is absent", p.display());
        None
    }
}

/// One row of tests/fixtures/c3d_sample_suite.csv.
struct Listed {
    file: String,
    reference: String,
    frames: usize,
    points: usize,
    analog: usize,
    plates: Vec<i64>,
}

fn listing() -> Vec<Listed> {
    let text =
        std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/c3d_sample_suite.csv"))
            .unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("file,"))
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            assert_eq!(c.len(), 6, "{l}");
            let n = |s: &str| s.parse().unwrap_or(0);
            Listed {
                file: c[0].into(),
                reference: c[1].into(),
                frames: n(c[2]),
                points: n(c[3]),
                analog: n(c[4]),
                plates: c[5].split_whitespace().map(|x| x.parse().unwrap()).collect(),
            }
        })
        .collect()
}

fn plate_types(f: &C3dFile) -> Vec<i64> {
    let used = f
        .param("FORCE_PLATFORM", "USED")
        .and_then(|p| p.scalar())
        .unwrap_or(0.0);
    if used <= 0.0 {
        return vec![];
    }
    f.param("FORCE_PLATFORM", "TYPE")
        .map(|p| p.numbers().into_iter().map(|x| x as i64).collect())
        .unwrap_or_default()
}

/// Printable text only: no control character, no U+FFFD standing for bytes.
fn assert_printable(what: &str, text: &str) {
    assert!(
        !text.chars().any(|c| (c.is_control() && c != '\n') || c == '\u{fffd}'),
        "{what}: non-printable characters in {text:?}"
    );
}

#[test]
fn every_file_ezc3d_reads_is_read_holding_what_the_listing_says() {
    let Some(dir) = suite() else { return };
    let rows = listing();
    assert!(rows.len() >= 70, "the listing names the suite's 70 files");
    let mut table = String::from("file | frames | points | analog | plates | tolerated\n");
    let mut wrong = Vec::new();
    for r in &rows {
        let path = dir.join(&r.file);
        let read = read_file(&path);
        if r.reference == "none" {
            // No reference reading: read (with what it tolerated said) or refused readably.
            match &read {
                Ok(f) => f.notes.iter().for_each(|n| assert_printable(&r.file, n)),
                Err(e) => assert_printable(&r.file, &e.to_string()),
            }
            continue;
        }
        let f = read.unwrap_or_else(|e| panic!("{}: {} reads it, gaitlab refuses: {e}", r.file, r.reference));
        let points = if r.file.ends_with("phasespace_sample.c3d") {
            // Its parameter section is empty: ezc3d keeps no points (POINT:USED absent),
            // gaitlab the header's 40, numbered, with a note saying so.
            assert!(f.notes.iter().any(|n| n.contains("no parameters")), "{:?}", f.notes);
            0
        } else {
            f.n_points
        };
        if (f.frames, points, f.analog_raw.len()) != (r.frames, r.points, r.analog) {
            wrong.push(format!(
                "{}: frames, points, analog channels {:?}, listed {:?}",
                r.file,
                (f.frames, points, f.analog_raw.len()),
                (r.frames, r.points, r.analog)
            ));
        }
        if plate_types(&f) != r.plates {
            wrong.push(format!(
                "{}: plate types {:?}, listed {:?}",
                r.file,
                plate_types(&f),
                r.plates
            ));
        }
        for n in &f.notes {
            assert_printable(&r.file, n);
        }
        table.push_str(&format!(
            "{} | {} | {} | {} | {:?} | {}\n",
            r.file,
            f.frames,
            f.n_points,
            f.analog_raw.len(),
            r.plates,
            f.notes.join("; ")
        ));
    }
    eprintln!("{table}");
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

#[test]
fn big_endian_files_read_as_their_intel_twins() {
    let Some(dir) = suite() else { return };
    for (mips, intel) in [
        ("sample_01/Eb015si.c3d", "sample_01/Eb015pi.c3d"),
        ("sample_01/Eb015sr.c3d", "sample_01/Eb015pr.c3d"),
        ("sample_02/sgi_int.c3d", "sample_02/pc_int.c3d"),
        ("sample_02/sgi_real.c3d", "sample_02/pc_real.c3d"),
    ] {
        let (m, i) = (
            read_file(&dir.join(mips)).unwrap(),
            read_file(&dir.join(intel)).unwrap(),
        );
        assert_eq!(m.processor, gaitlab::trial::c3d::Processor::Mips, "{mips}");
        assert_eq!(
            (m.frames, m.n_points, m.analog_raw.len()),
            (i.frames, i.n_points, i.analog_raw.len()),
            "{mips}"
        );
        assert_eq!(m.point_labels(), i.point_labels(), "{mips}: labels");
        assert_eq!(m.frame_rate, i.frame_rate, "{mips}");
        let mut compared = 0;
        for (a, b) in m.points.iter().zip(&i.points) {
            for (p, q) in a.iter().zip(b) {
                if p[3] >= 0.0 && q[3] >= 0.0 {
                    for k in 0..3 {
                        assert!(
                            (p[k] - q[k]).abs() <= 1e-3 * (1.0 + q[k].abs()),
                            "{mips}: {p:?} vs {q:?}"
                        );
                    }
                    compared += 1;
                }
            }
        }
        assert!(compared > 1000, "{mips}: {compared} samples compared");
        let (am, ai) = (m.analog_scaled().unwrap(), i.analog_scaled().unwrap());
        for (a, b) in am.iter().zip(&ai) {
            for (x, y) in a.iter().zip(b) {
                assert!((x - y).abs() <= 1e-6 * (1.0 + y.abs()), "{mips}: analog {x} vs {y}");
            }
        }
        assert_eq!(plate_types(&m), plate_types(&i), "{mips}");
    }
}

#[test]
fn the_quirks_tolerated_are_said() {
    let Some(dir) = suite() else { return };
    let notes = |f: &str| {
        read_file(&dir.join(f))
            .unwrap_or_else(|e| panic!("{f}: {e}"))
            .notes
            .join(" | ")
    };
    for (file, says) in [
        ("sample_11/evart.c3d", "ANALOG:SCALE: 24 values for 28 analog channels"),
        (
            "sample_06/MACsample.c3d",
            "ANALOG:OFFSET: 0 values for 16 analog channels",
        ),
        ("sample_13/Dance.c3d", "the data section holds 499: 499 read"),
        ("sample_15/FP1.C3D", "POINT:UNITS 'mete' read as m"),
        ("sample_24/MotionMonitorC3D.c3d", "read as 16 channels × 7 samples"),
        ("sample_18/bad_parameter_section.c3d", "has no name"),
        ("sample_20/phasespace_sample.c3d", "no parameters"),
    ] {
        let n = notes(file);
        assert!(n.contains(says), "{file}: expected a note with {says:?}, got {n:?}");
        assert_printable(file, &n);
    }
    // The units: FP1's points are in metres.
    let f = read_file(&dir.join("sample_15/FP1.C3D")).unwrap();
    assert_eq!(f.point_units().unwrap(), gaitlab::trial::LengthUnit::M);
    // And they reach the trial's warnings (check and the TUI show them).
    let t = gaitlab::trial::c3d::read(&dir.join("sample_11/evart.c3d")).unwrap();
    assert!(
        t.warnings.iter().any(|w| w.contains("ANALOG:SCALE")),
        "{:?}",
        t.warnings
    );
}

#[test]
fn no_message_of_any_suite_file_carries_raw_binary() {
    let Some(dir) = suite() else { return };
    for r in listing() {
        let path = dir.join(&r.file);
        match gaitlab::trial::c3d::read(&path) {
            Ok(t) => t.warnings.iter().for_each(|w| assert_printable(&r.file, w)),
            Err(e) => assert_printable(&r.file, &e.to_string()),
        }
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_gaitlab"))
            .arg("check")
            .arg(&path)
            .output()
            .unwrap();
        assert!(o.status.code().is_some_and(|c| c <= 2), "{}: {:?}", r.file, o.status);
        assert_printable(&r.file, &String::from_utf8_lossy(&o.stderr));
    }
}

/// Mean frame-to-frame step of the valid point coordinates (file units): small for a reading
/// aligned with the data, large (random) for a misaligned one.
fn mean_step(f: &C3dFile) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for track in &f.points {
        for w in track.windows(2) {
            if w[0][3] >= 0.0 && w[1][3] >= 0.0 {
                sum += (w[1][0] - w[0][0]).abs() as f64;
                n += 1;
            }
        }
    }
    sum / n.max(1) as f64
}

/// ezc3d's readings of the suite (tests/fixtures/ezc3d_dump.py), or None when the Python
/// package cannot be imported or installed here.
fn ezc3d_readings(dir: &Path) -> Option<Vec<serde_json::Value>> {
    let has = || {
        std::process::Command::new("python3")
            .args(["-c", "import ezc3d, numpy"])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !has() {
        let _ = std::process::Command::new("python3")
            .args(["-m", "pip", "install", "-q", "ezc3d"])
            .output();
        if !has() {
            eprintln!("skipped the value comparison: the Python package `ezc3d` cannot be installed here");
            return None;
        }
    }
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/ezc3d_dump.py");
    let o = std::process::Command::new("python3")
        .args(["-W", "ignore"])
        .arg(&script)
        .arg(dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    Some(serde_json::from_slice(&o.stdout).unwrap())
}

#[test]
fn point_and_analog_values_agree_with_ezc3d() {
    let Some(dir) = suite() else { return };
    let Some(readings) = ezc3d_readings(&dir) else { return };
    let mut files = 0;
    // The files the listing reads by their header because ezc3d misaligns them.
    let by_header: Vec<String> = listing()
        .into_iter()
        .filter(|l| l.reference == "header")
        .map(|l| l.file)
        .collect();
    for r in readings.iter().filter(|r| r.get("error").is_none()) {
        let name = r["file"].as_str().unwrap();
        let f = read_file(&dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        if by_header.iter().any(|h| h == name) {
            // ezc3d misreads them (see the listing); gaitlab's reading is the smooth one
            // (ezc3d's steps 107–927 mm a frame).
            assert!(mean_step(&f) < 100.0, "{name}: {} per frame", mean_step(&f));
            continue;
        }
        if name.ends_with("phasespace_sample.c3d") {
            continue; // ezc3d keeps no values without parameters
        }
        assert_eq!(f.frames as u64, r["frames"].as_u64().unwrap(), "{name}");
        for v in r["point_values"].as_array().unwrap() {
            let (i, k) = (v[0].as_u64().unwrap() as usize, v[1].as_u64().unwrap() as usize);
            let p = f.points[i][k];
            for a in 0..3 {
                let e = v[2][a].as_f64().unwrap();
                assert!(
                    (p[a] as f64 - e).abs() <= 1e-3 * (1.0 + e.abs()),
                    "{name}: point {i} frame {k}: {p:?} vs ezc3d {e}"
                );
            }
        }
        let analog = f.analog_scaled().unwrap();
        let offsets = f.param("ANALOG", "OFFSET").map(|p| p.numbers()).unwrap_or_default();
        for v in r["analog_values"].as_array().unwrap() {
            let (c, k) = (v[0].as_u64().unwrap() as usize, v[1].as_u64().unwrap() as usize);
            // ezc3d takes |OFFSET|; the manual reads a negative offset as stored, or as
            // unsigned when ANALOG:FORMAT is UNSIGNED (128analogchannels): not compared.
            if offsets.get(c).is_some_and(|o| *o < 0.0) {
                continue;
            }
            let e = v[2].as_f64().unwrap();
            let x = analog[c][k];
            assert!(
                (x - e).abs() <= 1e-4 * (1.0 + e.abs()),
                "{name}: analog channel {c} sample {k}: {x} vs ezc3d {e}"
            );
        }
        files += 1;
    }
    assert!(files >= 50, "{files} files compared");
}
