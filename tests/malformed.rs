//! Malformed input gives a one-line error naming the file and the line, column,
//! parameter or key at fault — never a panic.

use gaitlab::trial::manifest::LoadOptions;
use gaitlab::trial::{TrialSource, load_trial};
use std::path::{Path, PathBuf};

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gaitlab-malformed-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

const TRC_OK: &str = "PathFileType\t4\t(X/Y/Z)\tw.trc\nDataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n100\t100\t3\t2\tmm\t100\t1\t3\nFrame#\tTime\tA\t\t\tB\t\t\n\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n\n1\t0.00\t1\t2\t3\t4\t5\t6\n2\t0.01\t1\t2\t3\t4\t5\t6\n3\t0.02\t1\t2\t3\t4\t5\t6\n";

fn open_err(path: &Path) -> String {
    let r =
        std::panic::catch_unwind(|| TrialSource::resolve(path).and_then(|s| load_trial(&s, &LoadOptions::default())));
    let e = r.expect("reader panicked").expect_err("malformed input was accepted");
    let msg = e.to_string();
    assert!(!msg.contains('\n'), "error is not one line: {msg}");
    msg
}

fn manifest(d: &Path, body: &str) -> PathBuf {
    let p = d.join("trial.toml");
    std::fs::write(&p, body).unwrap();
    p
}

fn trc_case(name: &str, text: &str) -> String {
    let d = dir(name);
    std::fs::write(d.join("w.trc"), text).unwrap();
    let m = manifest(&d, "[subject]\nmass_kg = 70\n[markers]\nfile = \"w.trc\"\n");
    open_err(&m)
}

#[test]
fn truncated_trc_names_the_frame_count() {
    let text = TRC_OK.rsplit_once("3\t0.02").unwrap().0.to_string();
    let e = trc_case("trunc", &text);
    assert!(
        e.contains("w.trc") && e.contains("NumFrames 3") && e.contains("2 frames"),
        "{e}"
    );
}

#[test]
fn wrong_column_count_names_the_line() {
    let e = trc_case(
        "cols",
        &TRC_OK.replace("2\t0.01\t1\t2\t3\t4\t5\t6", "2\t0.01\t1\t2\t3\t4\t5"),
    );
    assert!(
        e.contains("w.trc") && e.contains("line 8") && e.contains("expected 8 columns"),
        "{e}"
    );
}

#[test]
fn non_numeric_cell_names_line_column_and_marker() {
    let e = trc_case("nan", &TRC_OK.replace("3\t0.02\t1\t2\t3\t4", "3\t0.02\t1\t2\t3\tx4"));
    assert!(e.contains("line 9, column 6 (B X)") && e.contains("'x4'"), "{e}");
}

#[test]
fn unknown_units_are_named() {
    let e = trc_case("units", &TRC_OK.replace("\tmm\t", "\tinch\t"));
    assert!(e.contains("line 3") && e.contains("'inch'"), "{e}");
}

#[test]
fn broken_c3d_header_and_parameter_block() {
    let d = dir("c3d");
    // Not a C3D: wrong key byte.
    let mut bytes = vec![0u8; 1024];
    bytes[0] = 2;
    bytes[1] = 0x11;
    std::fs::write(d.join("a.c3d"), &bytes).unwrap();
    let e = open_err(&d.join("a.c3d"));
    assert!(e.contains("a.c3d") && e.contains("header byte 2"), "{e}");
    // Too short for a header.
    std::fs::write(d.join("b.c3d"), [2u8, 0x50, 0]).unwrap();
    let e = open_err(&d.join("b.c3d"));
    assert!(e.contains("b.c3d") && e.contains("header"), "{e}");
    // A valid file whose parameter section is then damaged.
    let spec = gaitlab::trial::c3d::C3dWriteSpec {
        frame_rate: 100.0,
        first_frame: 1,
        point_labels: vec!["RASI".into()],
        points: vec![vec![[1.0, 2.0, 3.0]; 20]],
        ..Default::default()
    };
    let good = gaitlab::trial::c3d::write_minimal(&spec);
    let mut bad = good.clone();
    bad[512 + 3] = 99; // processor type
    std::fs::write(d.join("c.c3d"), &bad).unwrap();
    let e = open_err(&d.join("c.c3d"));
    assert!(e.contains("c.c3d") && e.contains("processor type 99"), "{e}");
    // A parameter whose data type byte is invalid.
    let mut bad = good.clone();
    let pos = find(&bad, b"USED").unwrap();
    bad[pos + 4 + 2] = 7; // after name and offset: the type byte
    std::fs::write(d.join("d.c3d"), &bad).unwrap();
    let e = open_err(&d.join("d.c3d"));
    assert!(
        e.contains("d.c3d") && e.contains("parameter POINT:USED") && e.contains("data type 7"),
        "{e}"
    );
    // Data section cut short.
    let cut = &good[..good.len() - 512];
    std::fs::write(d.join("e.c3d"), cut).unwrap();
    let e = open_err(&d.join("e.c3d"));
    assert!(
        e.contains("e.c3d") && e.contains("data section") && e.contains("truncated"),
        "{e}"
    );
    // Random bytes after a valid key never panic.
    for seed in 0..200u32 {
        let mut b = good.clone();
        let mut x = seed.wrapping_mul(2654435761).wrapping_add(12345);
        for _ in 0..8 {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            let i = 2 + (x as usize) % (b.len() - 2);
            b[i] = (x >> 24) as u8;
        }
        let p = d.join("f.c3d");
        std::fs::write(&p, &b).unwrap();
        let r =
            std::panic::catch_unwind(|| TrialSource::resolve(&p).and_then(|s| load_trial(&s, &LoadOptions::default())));
        assert!(r.is_ok(), "panic on corrupted C3D (seed {seed})");
    }
}

fn find(h: &[u8], n: &[u8]) -> Option<usize> {
    h.windows(n.len()).position(|w| w == n)
}

#[test]
fn mot_without_force_columns() {
    let d = dir("mot");
    std::fs::write(d.join("w.trc"), TRC_OK).unwrap();
    std::fs::write(
        d.join("g.mot"),
        "g\nversion=1\nnRows=2\nnColumns=2\nendheader\ntime\tknee_angle\n0\t1\n0.01\t2\n",
    )
    .unwrap();
    let m = manifest(
        &d,
        "[subject]\nmass_kg = 70\n[markers]\nfile = \"w.trc\"\n[forces]\nfile = \"g.mot\"\n",
    );
    let e = open_err(&m);
    assert!(
        e.contains("g.mot") && e.contains("no ground-reaction force columns"),
        "{e}"
    );
}

#[test]
fn manifest_mass_and_missing_file() {
    let d = dir("manifest");
    std::fs::write(d.join("w.trc"), TRC_OK).unwrap();
    let m = manifest(&d, "[subject]\nmass_kg = -3\n[markers]\nfile = \"w.trc\"\n");
    let e = open_err(&m);
    assert!(
        e.contains("trial.toml") && e.contains("key subject.mass_kg") && e.contains("-3"),
        "{e}"
    );
    let m = manifest(&d, "[subject]\nmass_kg = 0\n[markers]\nfile = \"w.trc\"\n");
    assert!(open_err(&m).contains("key subject.mass_kg"));
    let m = manifest(&d, "[subject]\nmass_kg = 70\n[markers]\nfile = \"nowhere.trc\"\n");
    let e = open_err(&m);
    assert!(e.contains("key markers.file") && e.contains("nowhere.trc"), "{e}");
    let m = manifest(
        &d,
        "[subject]\nmass_kg = 70\nheight = 1.8\n[markers]\nfile = \"w.trc\"\n",
    );
    let e = open_err(&m);
    assert!(
        e.contains("trial.toml") && e.contains("line 3") && e.contains("height"),
        "{e}"
    );
    let m = manifest(
        &d,
        "[subject]\nmass_kg = 70\n[markers]\nfile = \"w.trc\"\n[lab]\nup = \"+W\"\n",
    );
    assert!(open_err(&m).contains("key lab.up"));
    assert!(open_err(&d.join("nothing.toml")).contains("nothing.toml"));
}
