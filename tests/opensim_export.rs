//! `gaitlab export opensim` against OpenSim's own reading of the shared C3D force plates
//! (tools/opensim_reference.py: ezc3d's ForcePlatform, which OpenSim's C3DFileAdapter
//! calls; the files in tests/fixtures/opensim). Skipped, saying so, without ../shared.

mod common;
#[allow(unused_imports)]
use common::ZipEq;

use gaitlab::math::Vec3;
use std::path::Path;

fn read_reference(p: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(p).unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<String> = lines.next().unwrap().split(',').map(str::to_string).collect();
    let rows = lines
        .map(|l| l.split(',').map(|c| c.parse::<f64>().unwrap()).collect())
        .collect();
    (header, rows)
}

/// grf.mot: (columns, rows).
fn read_mot(p: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(p).unwrap();
    let mut it = text.lines().skip_while(|l| *l != "endheader").skip(1);
    let header: Vec<String> = it.next().unwrap().split('\t').map(str::to_string).collect();
    let rows = it
        .map(|l| l.split('\t').map(|c| c.parse::<f64>().unwrap()).collect())
        .collect();
    (header, rows)
}

struct Worst {
    force_n: f64,
    cop_m: f64,
    torque_nm: f64,
    samples: usize,
}

fn compare(capture: &str, reference: &str) -> Option<Worst> {
    let shared = common::shared_trials()?;
    let path = shared.join(capture);
    let src = gaitlab::trial::TrialSource::resolve(&path).unwrap();
    // OpenSim's reader does not remove FORCE_PLATFORM:ZERO baselines (gaitlab does, as the
    // C3D standard says: on Vicon_analysis 0.34 N, 2.0 mm of COP, 0.05 N·m).
    let opts = gaitlab::trial::manifest::LoadOptions {
        c3d_zero_baseline: false,
        ..Default::default()
    };
    let trial = gaitlab::session::open(&src, &opts, None, false).unwrap();
    let mut s = gaitlab::pipeline::Settings::for_trial(&trial).unwrap();
    s.signal.marker_cutoff_hz = None;
    s.signal.force_cutoff_hz = None;
    // OpenSim reads the plates as recorded: no baseline removed (gaitlab removes an unloaded
    // baseline above 10 N by default and says so in README.txt).
    s.signal.qa.force_offset_n = f64::INFINITY;
    let prepared = gaitlab::pipeline::prepare_in(&gaitlab::context::Context::silent(), &trial, &s).unwrap();
    let out = std::env::temp_dir().join(format!("gaitlab-osim-{}-{}", std::process::id(), reference));
    gaitlab::export::opensim::write_interchange(&out, &trial, &prepared, true).unwrap();
    let (mh, mot) = read_mot(&out.join("grf.mot"));
    let col = |n: &str| mh.iter().position(|c| c == n).unwrap();
    let rate = 1.0 / (mot[1][0] - mot[0][0]);
    let (rh, rows) = read_reference(
        &common::fixture("")
            .join("../opensim")
            .join(format!("{reference}_plates.csv")),
    );
    let rcol = |n: &str| rh.iter().position(|c| c == n).unwrap();
    let rot = trial.lab.rotation();
    let v = |row: &[f64], name: &str| {
        let i = rcol(&format!("{name}x"));
        rot * Vec3::new(row[i], row[i + 1], row[i + 2])
    };
    let mut w = Worst {
        force_n: 0.0,
        cop_m: 0.0,
        torque_nm: 0.0,
        samples: 0,
    };
    let threshold = s.signal.contact_threshold_n;
    for row in &rows {
        let t = row[0];
        let k = (t * rate).round() as usize;
        if k >= mot.len() || (mot[k][0] - t).abs() > 1e-6 {
            continue;
        }
        for side in [gaitlab::trial::Side::Right, gaitlab::trial::Side::Left] {
            // The plates this foot stands on at t (gaitlab's assignment).
            let on: Vec<usize> = prepared
                .contacts
                .iter()
                .filter(|c| c.foot == Some(side) && t >= c.start_s && t <= c.end_s)
                .map(|c| c.plate)
                .collect();
            if on.len() != 1 {
                continue;
            }
            let p = format!("p{}_", on[0] + 1);
            let f = v(row, &format!("{p}f"));
            // Near the threshold gaitlab writes zeros; compare where the foot is loaded.
            if f.y <= threshold + 5.0 {
                continue;
            }
            let pre = if side == gaitlab::trial::Side::Right { "" } else { "1_" };
            let g = |n: &str| {
                let i = col(&format!("{pre}{n}x"));
                Vec3::new(mot[k][i], mot[k][i + 1], mot[k][i + 2])
            };
            w.force_n = w.force_n.max((g("ground_force_v") - f).amax());
            if f.y.abs() > 50.0 {
                let cop = v(row, &format!("{p}cop"));
                let d = g("ground_force_p") - cop;
                // On the floor: the horizontal position is what the plate gives.
                w.cop_m = w.cop_m.max(Vec3::new(d.x, 0.0, d.z).norm());
                let tz = v(row, &format!("{p}tz"));
                w.torque_nm = w
                    .torque_nm
                    .max((g("ground_torque_") - Vec3::new(0.0, tz.y, 0.0)).amax());
            }
            w.samples += 1;
        }
    }
    std::fs::remove_dir_all(&out).ok();
    eprintln!(
        "{capture}: {} samples, max |ΔF| {:.3} N, |ΔCOP| {:.2} mm, |ΔT| {:.4} N·m",
        w.samples,
        w.force_n,
        w.cop_m * 1e3,
        w.torque_nm
    );
    Some(w)
}

#[test]
fn grf_mot_agrees_with_opensims_reading_of_the_plates() {
    for (capture, reference) in [
        (
            "c3d-vicon-cgm24-walking/pyCGM2_lower_limb_CGM24_Walking01.c3d",
            "pyCGM2_lower_limb_CGM24_Walking01",
        ),
        (
            "c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d",
            "PiG_Motion-FlatFoot-Full",
        ),
        ("c3d-opensim-walking2/walking2.c3d", "walking2"),
        ("c3d-vicon-pig-3fp/Vicon_analysis.c3d", "Vicon_analysis"),
        ("c3d-mac-walk1/Walk1.c3d", "Walk1"),
    ] {
        let Some(w) = compare(capture, reference) else { return };
        assert!(w.samples > 50, "{capture}: {} samples compared", w.samples);
        assert!(w.force_n < 0.5, "{capture}: force {} N", w.force_n);
        assert!(w.cop_m < 0.002, "{capture}: COP {} m", w.cop_m);
        assert!(w.torque_nm < 0.02, "{capture}: torque {} N·m", w.torque_nm);
    }
}

fn gaitlab(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(args)
        .output()
        .unwrap()
}

/// The demo without its force file: markers.trc and README.txt, no grf.mot, and the user is
/// told why; markers.trc reads back through gaitlab's TRC reader (mm → m, Y up) unchanged.
#[test]
fn a_trial_without_plates_gets_markers_and_the_reason() {
    let dir = std::env::temp_dir().join(format!("gaitlab-osim-noplates-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let demo = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/demo");
    std::fs::copy(demo.join("demo.trc"), dir.join("demo.trc")).unwrap();
    let manifest =
        "name = \"no plates\"\n[subject]\nmass_kg = 75.0\n[markers]\nfile = \"demo.trc\"\nprotocol = \"lbl44\"\n";
    std::fs::write(dir.join("trial.toml"), manifest).unwrap();
    let out = dir.join("out");
    let r = gaitlab(&[
        "export",
        "opensim",
        dir.join("trial.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--raw",
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    assert!(err.contains("no grf.mot written: the trial has no force data"), "{err}");
    assert!(out.join("markers.trc").is_file() && out.join("README.txt").is_file());
    assert!(!out.join("grf.mot").exists() && !out.join("external_loads.xml").exists());
    let readme = std::fs::read_to_string(out.join("README.txt")).unwrap();
    assert!(readme.contains("no grf.mot written"), "{readme}");
    // Round trip: the markers as recorded (--raw) equal the demo's file.
    let a = gaitlab::trial::trc::read(&demo.join("demo.trc")).unwrap();
    let b = gaitlab::trial::trc::read(&out.join("markers.trc")).unwrap();
    assert_eq!(a.labels, b.labels);
    let mut worst: f64 = 0.0;
    for (x, y) in a.data.iter().zip_eq(&b.data) {
        for (p, q) in x.iter().zip_eq(y) {
            worst = worst.max((p - q).amax());
        }
    }
    assert!(worst < 1e-6, "markers differ by {worst} m");
    std::fs::remove_dir_all(&dir).ok();
}

/// An output path that cannot be written fails before anything is written or read.
#[test]
fn an_unwritable_output_fails_first() {
    let dir = std::env::temp_dir().join(format!("gaitlab-osim-unwritable-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // A file where the output folder should be.
    let blocker = dir.join("out");
    std::fs::write(&blocker, b"a file").unwrap();
    let target = blocker.join("sub");
    let r = gaitlab(&["export", "opensim", "demo", "--out", target.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains(&blocker.display().to_string()) || err.contains("sub"),
        "{err}"
    );
    assert_eq!(std::fs::read(&blocker).unwrap(), b"a file");
    std::fs::remove_dir_all(&dir).ok();
}

/// The external loads name the two feet and grf.mot's columns; grf.mot carries the demo's
/// exact ground reactions (its own file) at the plate rate.
#[test]
fn external_loads_and_the_demos_reactions() {
    let dir = std::env::temp_dir().join(format!("gaitlab-osim-demo-{}", std::process::id()));
    let r = gaitlab(&["export", "opensim", "demo", "--out", dir.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let xml = std::fs::read_to_string(dir.join("external_loads.xml")).unwrap();
    let doc = roxmltree::Document::parse(&xml).unwrap();
    let forces: Vec<_> = doc
        .descendants()
        .filter(|n| n.tag_name().name() == "ExternalForce")
        .collect();
    assert_eq!(forces.len(), 2);
    let text = |n: &roxmltree::Node, tag: &str| {
        n.children()
            .find(|c| c.tag_name().name() == tag)
            .and_then(|c| c.text())
            .unwrap_or("")
            .to_string()
    };
    assert_eq!(text(&forces[0], "applied_to_body"), "calcn_r");
    assert_eq!(text(&forces[1], "applied_to_body"), "calcn_l");
    assert_eq!(text(&forces[1], "force_identifier"), "1_ground_force_v");
    assert_eq!(text(&forces[0], "force_expressed_in_body"), "ground");
    let (h, rows) = read_mot(&dir.join("grf.mot"));
    assert_eq!(h.len(), 19);
    // The right foot's peak vertical force is about body weight or more.
    let vy = h.iter().position(|c| c == "ground_force_vy").unwrap();
    let peak = rows.iter().map(|r| r[vy]).fold(0.0, f64::max);
    assert!((700.0..1200.0).contains(&peak), "{peak}");
    // Zero while unloaded: every column of a foot together.
    let py = h.iter().position(|c| c == "ground_force_py").unwrap();
    assert!(rows.iter().all(|r| r[vy] != 0.0 || (r[py] == 0.0 && r[vy + 1] == 0.0)));
    std::fs::remove_dir_all(&dir).ok();
}
