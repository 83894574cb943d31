//! `gaitlab export c3d`: the CGM2.4 capture written back with gaitlab's results as Plug-in
//! Gait outputs, read back by gaitlab's own reader and by an independent one (the `c3d`
//! Python package; skipped, saying so, when it cannot be installed). Skipped without
//! ../shared.

mod common;
#[allow(unused_imports)]
use common::ZipEq;

use gaitlab::trial::c3d::read_file;
use std::path::Path;

fn analysed() -> Option<(gaitlab::trial::Trial, gaitlab::pipeline::Results)> {
    common::run_fixture("c3d-vicon-cgm24-walking.toml", |s| {
        s.optimization.cost = gaitlab::optim::CostChoice::None
    })
}

fn points_of(f: &gaitlab::trial::c3d::C3dFile, label: &str) -> Vec<[f32; 4]> {
    let i = f
        .point_labels()
        .iter()
        .position(|l| l == label)
        .unwrap_or_else(|| panic!("no point {label}"));
    f.points[i].clone()
}

#[test]
fn the_written_c3d_reads_back_with_the_capture_and_the_results() {
    let Some((trial, r)) = analysed() else { return };
    let out = std::env::temp_dir().join(format!("gaitlab-c3d-{}.c3d", std::process::id()));
    let w = gaitlab::export::c3d::write(&out, &trial, &r).unwrap();
    assert!(w.outputs.iter().any(|o| o == "RKneeAngles") && w.outputs.iter().any(|o| o == "LAJC"));
    let f0 = read_file(&trial.markers.path).unwrap();
    let f1 = read_file(&out).unwrap();
    // Intel floating point.
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(bytes[512 + 3], 84, "Intel processor");
    assert!(f1.point_scale < 0.0, "floating-point data");
    // The original points, the vendor's outputs renamed *_vendor: equal to 1e-4 mm.
    let labels1 = f1.point_labels();
    let mut worst: f32 = 0.0;
    for (i, l) in f0.point_labels().iter().enumerate() {
        // The original points come first, in their order.
        assert!(
            labels1[i] == *l || labels1[i] == format!("{l}_vendor"),
            "{l} → {}",
            labels1[i]
        );
        let b = &f1.points[i];
        // Valid: a residual ≥ 0 and finite coordinates (some files store NaN as valid).
        let valid = |p: &[f32; 4]| p[3] >= 0.0 && p[..3].iter().all(|x| x.is_finite());
        for (p, q) in f0.points[i].iter().zip_eq(b) {
            assert_eq!(valid(p), valid(q), "{l}: validity");
            if valid(p) {
                for c in 0..3 {
                    worst = worst.max((p[c] - q[c]).abs());
                }
            }
        }
    }
    assert!(worst < 1e-4, "points differ by {worst} mm");
    // Analogs: equal to the original's stored resolution.
    let (a0, a1) = (f0.analog_scaled().unwrap(), f1.analog_scaled().unwrap());
    assert_eq!(a0.len(), a1.len());
    let scales = f0.param("ANALOG", "SCALE").map(|p| p.numbers()).unwrap_or_default();
    let gen_scale = f0.param("ANALOG", "GEN_SCALE").and_then(|p| p.scalar()).unwrap_or(1.0);
    for (c, (x, y)) in a0.iter().zip_eq(&a1).enumerate() {
        let resolution = (scales.get(c).copied().unwrap_or(1.0) * gen_scale).abs();
        for (u, v) in x.iter().zip_eq(y) {
            assert!(
                (u - v).abs() <= 0.5 * resolution + 1e-6 * u.abs(),
                "analog {c}: {u} vs {v}"
            );
        }
    }
    // Events, plates and the subject, through gaitlab's trial reader.
    let t1 = gaitlab::trial::load_trial(&gaitlab::trial::TrialSource::C3d(out.clone()), &Default::default()).unwrap();
    let t0 = gaitlab::trial::load_trial(
        &gaitlab::trial::TrialSource::C3d(trial.markers.path.clone()),
        &Default::default(),
    )
    .unwrap();
    assert_eq!(t0.file_events.len(), t1.file_events.len());
    for (a, b) in t0.file_events.iter().zip_eq(&t1.file_events) {
        assert_eq!((a.foot, a.kind), (b.foot, b.kind));
        assert!((a.time_s - b.time_s).abs() < 1e-6);
    }
    assert_eq!(t0.plates.len(), t1.plates.len());
    for (p, q) in t0.plates.iter().zip_eq(&t1.plates) {
        let d = p
            .force
            .iter()
            .zip_eq(&q.force)
            .map(|(a, b)| (a - b).amax())
            .fold(0.0, f64::max);
        assert!(d < 1e-3, "{}: plate forces differ by {d} N", p.name);
    }
    assert_eq!(t1.subject.mass_kg, Some(77.625));
    // gaitlab's outputs equal its tables, to 1e-4 of their range.
    let m = r.motion.as_ref().unwrap();
    let col = m.dof_names.iter().position(|d| d == "r_knee_flexion").unwrap();
    let knee = points_of(&f1, "RKneeAngles");
    let d = r.dynamics.as_ref().unwrap();
    let t = &m.calibrated.model.tables;
    let power = points_of(&f1, "RHipPower");
    let (mut range, mut err, mut prange, mut perr) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (k, &fr) in m.frames.iter().enumerate() {
        let ours = m.coordinates[k][col];
        if !ours.is_finite() {
            continue;
        }
        range = range.max(ours.abs());
        err = err.max((knee[fr][0] as f64 - ours).abs());
        let p = d.frames[k].joints[t.named.r_hip].power_w / d.body_mass_kg;
        prange = prange.max(p.abs());
        perr = perr.max((power[fr][2] as f64 - p).abs());
    }
    assert!(err <= 1e-4 * range, "knee angle: {err} of {range}");
    // The knee's ab/adduction and rotation are the independent segments' (not zeros), and
    // each segments output is there whole.
    let seg = r.segments.as_ref().expect("the segments model ran");
    let seg_knee = seg.output("RKneeAngles").unwrap();
    let (mut yz, mut yz_err) = (0.0f64, 0.0f64);
    for (k, &fr) in m.frames.iter().enumerate() {
        for c in [1, 2] {
            if seg_knee[k][c].is_finite() {
                yz = yz.max(seg_knee[k][c].abs());
                yz_err = yz_err.max((knee[fr][c] as f64 - seg_knee[k][c]).abs());
            }
        }
    }
    assert!(
        yz > 1.0 && yz_err <= 1e-4 * yz,
        "knee frontal/transverse: {yz_err} of {yz}"
    );
    let seg_ankle = points_of(&f1, "LAnkleMoment_segments");
    let mid = m.frames[m.frames.len() / 2];
    assert!(seg_ankle[mid][3] >= 0.0, "LAnkleMoment_segments valid in the cycle");
    assert!(perr <= 1e-4 * prange, "hip power: {perr} of {prange}");
    // Outside the analysed frames the outputs are invalid.
    let first = m.frames[0];
    assert!(first == 0 || knee[first - 1][3] < 0.0);
    // The model-output lists name them (and the file's own, renamed).
    let angles = f1.param("POINT", "ANGLES").unwrap().strings();
    assert!(angles.iter().any(|a| a == "RKneeAngles") && angles.iter().any(|a| a == "RKneeAngles_vendor"));
    // An independent reader.
    python_reads(&out, &knee, m.frames[m.frames.len() / 2]);
    std::fs::remove_file(&out).ok();
}

/// The `c3d` Python package reads the file: its labels, and RKneeAngles at one frame.
fn python_reads(path: &Path, knee: &[[f32; 4]], frame: usize) {
    let has = |py: &str| {
        std::process::Command::new("python3")
            .args(["-c", py])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !has("import c3d") {
        let _ = std::process::Command::new("python3")
            .args(["-m", "pip", "install", "-q", "c3d"])
            .output();
        if !has("import c3d") {
            eprintln!("skipped the independent reader: the Python package `c3d` cannot be installed here");
            return;
        }
    }
    let script = format!(
        "import c3d, json\nwith open({p:?}, 'rb') as h:\n    r = c3d.Reader(h)\n    labels = [l.strip() for l in r.point_labels]\n    i = labels.index('RKneeAngles')\n    for k, (_, pts, _) in enumerate(r.read_frames()):\n        if k == {frame}:\n            print(json.dumps({{'n': len(labels), 'x': float(pts[i][0]), 'res': float(pts[i][3])}}))\n",
        p = path.display().to_string()
    );
    let o = std::process::Command::new("python3")
        .args(["-W", "ignore", "-c", &script])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{text}{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_str(text.trim()).unwrap();
    assert!(v["res"].as_f64().unwrap() >= 0.0, "valid at the analysed frame");
    let x = v["x"].as_f64().unwrap();
    assert!(
        (x - knee[frame][0] as f64).abs() < 1e-4,
        "python c3d: {x} vs {}",
        knee[frame][0]
    );
}

#[test]
fn an_unwritable_c3d_path_fails_first() {
    let dir = std::env::temp_dir().join(format!("gaitlab-c3d-unwritable-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let blocker = dir.join("file");
    std::fs::write(&blocker, b"x").unwrap();
    let r = std::process::Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args([
            "export",
            "c3d",
            "demo",
            "--out",
            blocker.join("out.c3d").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(2));
    assert_eq!(std::fs::read(&blocker).unwrap(), b"x");
    std::fs::remove_dir_all(&dir).ok();
}
