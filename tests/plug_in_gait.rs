//! Plug-in Gait lower body (data/protocols/pig-lower.toml) on the Vicon full-body capture:
//! the Davis hip centres and the chord-function knee and ankle centres against the joint
//! centres Vicon's own Plug-in Gait stored in the same C3D (RFEP/LFEP = hip, RFEO/LFEO = knee,
//! RTIO/LTIO = ankle), the run reaching inverse dynamics and static optimization, and a
//! missing subject measurement named in the error.

mod common;
#[allow(unused_imports)]
use common::ZipEq;

use common::{fixture, shared_trials};
use gaitlab::context::Context;
use gaitlab::pipeline::Settings;
use gaitlab::trial::{Trial, TrialSource, load_trial};

fn pig_trial() -> Option<Trial> {
    shared_trials()?;
    let m = fixture("c3d-vicon-pig-fullbody-lower.toml");
    Some(load_trial(&TrialSource::resolve(&m).unwrap(), &Default::default()).unwrap())
}

#[test]
fn davis_and_chord_function_reproduce_vicons_joint_centres() {
    let Some(t) = pig_trial() else { return };
    let a = t.subject.anthropometry;
    assert_eq!(
        a.leg_length_m,
        [Some(0.8), Some(0.8)],
        "PROCESSING leg lengths (mm → m)"
    );
    assert_eq!(a.knee_width_m, [Some(0.105), Some(0.105)]);
    assert_eq!(a.ankle_width_m, [Some(0.055), Some(0.055)]);
    // Unfiltered markers, as Vicon's model outputs are computed from the markers as stored.
    let mut s = Settings::for_trial(&t).unwrap();
    s.signal.marker_cutoff_hz = None;
    let tables = gaitlab::model::ModelTables::process().unwrap();
    let proto = gaitlab::protocol::Protocol::load("pig-lower", &tables).unwrap();
    let ctx = Context::silent();
    let feet = gaitlab::protocol::measurement::foot_markers(&t, Some(&proto));
    let prepared = gaitlab::signal::stage(&ctx, &t, &s.signal, &s.cycle, feet).unwrap();
    let all: Vec<usize> = (0..prepared.frames).collect();
    let mo = gaitlab::protocol::measurement::stage(&ctx, &t, &prepared, &proto, &tables, &s.signal, &all).unwrap();
    for (ours, vicon) in [
        ("R_HJC", "RFEP"),
        ("L_HJC", "LFEP"),
        ("R_KJC", "RFEO"),
        ("L_KJC", "LFEO"),
        ("R_AJC", "RTIO"),
        ("L_AJC", "LTIO"),
    ] {
        let mine = mo.measured.point(ours).unwrap();
        let theirs = &t
            .markers
            .virtual_points
            .iter()
            .find(|p| p.name == vicon)
            .unwrap()
            .positions;
        let d: Vec<f64> = mine
            .iter()
            .zip_eq(theirs)
            .map(|(a, b)| (a - b).norm())
            .filter(|d| d.is_finite())
            .collect();
        assert!(d.len() > 300, "{ours}: frames compared");
        let worst = d.iter().cloned().fold(0.0, f64::max);
        assert!(worst < 1e-4, "{ours} vs Vicon's {vicon}: {:.3} mm", worst * 1e3);
    }
}

#[test]
fn a_plug_in_gait_capture_runs_to_the_static_optimization() {
    let Some(t) = pig_trial() else { return };
    let r = gaitlab::pipeline::run_in(&Context::silent(), &t, &Settings::for_trial(&t).unwrap()).unwrap();
    let m = r.motion.as_ref().expect("kinematics ran");
    assert!(m.max_constraint_violation() < 1e-9);
    let d = r.dynamics.as_ref().expect("inverse dynamics ran");
    let (ne, _) = d.newton_euler_max_diff(m);
    assert!(ne < 1e-9, "Newton–Euler agrees: {ne}");
    assert!(!r.optimization.is_empty() && r.optimization[0].frames.len() == m.frames.len());
    let locked = &r.measured.as_ref().unwrap().locked;
    assert!(
        locked.iter().any(|s| s == "thorax"),
        "the trunk moves with the pelvis: {locked:?}"
    );
}

#[test]
fn a_missing_marker_diameter_is_estimated_from_the_vendor_hip_centres() {
    let Some(mut t) = pig_trial() else { return };
    t.subject.anthropometry.marker_diameter_m = None;
    let r = gaitlab::pipeline::run_in(&Context::silent(), &t, &Settings::for_trial(&t).unwrap()).unwrap();
    // The capture was processed with 16 mm markers (its PROCESSING group of the full-body
    // file says so); Davis's hip centre moves with the marker radius, so the stored RFEP/LFEP
    // give it back.
    let d = r.subject.anthropometry.marker_diameter_m.unwrap();
    assert!((d - 0.016).abs() < 2e-4, "{d}");
    assert!(
        r.subject.sources["marker_diameter_m"]
            .to_string()
            .starts_with("estimated:")
    );
    let w = r
        .warnings
        .iter()
        .find(|w| w.code == gaitlab::warning::Code::SubjectAssumed)
        .expect("the assumption is said");
    assert!(
        w.message.contains("marker_diameter_m") && w.message.contains("--marker-diameter"),
        "{w:?}"
    );
    assert!(r.dynamics.is_some());
}

#[test]
fn the_chord_function_meets_its_three_conditions() {
    use gaitlab::math::Vec3;
    use gaitlab::protocol::recipes::chord;
    let hip = Vec3::new(0.02, 0.90, 0.08);
    let knee_marker = Vec3::new(0.0, 0.50, 0.16);
    let wand = Vec3::new(0.05, 0.70, 0.19);
    let delta = 0.0605;
    let j = chord(&hip, &knee_marker, &wand, delta).unwrap();
    assert!(
        ((j - knee_marker).norm() - delta).abs() < 1e-12,
        "at width/2 + radius from the marker"
    );
    assert!(
        (j - knee_marker).dot(&(j - hip)).abs() < 1e-12,
        "offset ⟂ the line to the proximal centre"
    );
    let normal = (wand - knee_marker).cross(&(hip - knee_marker));
    assert!(
        (j - knee_marker).dot(&normal).abs() < 1e-12,
        "in the plane of hip, marker and wand"
    );
    // Medial of the marker: on the other side of the hip–marker line from the lateral wand.
    let u = (hip - knee_marker).normalize();
    let side = |p: Vec3| {
        let v = p - knee_marker;
        v - u * v.dot(&u)
    };
    assert!(side(j).dot(&side(wand)) < 0.0);
    assert!(
        chord(&hip, &knee_marker, &wand, 0.5).is_none(),
        "a width longer than the thigh is refused"
    );
}

/// gaitlab against the Plug-in Gait outputs Vicon stored in the capture: the rows that meet
/// issue 12's bar today are asserted here; the whole table (and what does not meet it yet)
/// is written to vendor_comparison.csv.
#[test]
fn kinematics_and_distal_kinetics_agree_with_the_vendors_plug_in_gait() {
    let Some(t) = pig_trial() else { return };
    let r = gaitlab::pipeline::run_in(&Context::silent(), &t, &Settings::for_trial(&t).unwrap()).unwrap();
    let find = |q: &str, joint: &str, side: &str, plane: &str| {
        r.vendor_agreement
            .iter()
            .find(|a| {
                serde_json::to_value(a.quantity).unwrap() == q && a.joint == joint && a.side == side && a.plane == plane
            })
            .unwrap_or_else(|| panic!("{q} {joint} {side} {plane} compared"))
    };
    for side in ["right", "left"] {
        for joint in ["hip", "knee", "ankle"] {
            let a = find("angle", joint, side, "sagittal");
            assert!(
                a.r >= 0.98 && a.rms <= 3.0,
                "sagittal {joint} angle, {side}: r {} rms {}°",
                a.r,
                a.rms
            );
        }
        for plane in ["frontal", "transverse"] {
            let a = find("angle", "hip", side, plane);
            assert!(
                a.r >= 0.9 && a.rms <= 3.0,
                "{plane} hip angle, {side}: r {} rms {}°",
                a.r,
                a.rms
            );
            // The foot tracked as Plug-in Gait tracks it (ankle centre to toe, static offsets).
            let a = find("angle", "ankle", side, plane);
            assert!(
                a.r >= 0.9 && a.rms <= 3.0,
                "{plane} ankle angle, {side}: r {} rms {}°",
                a.r,
                a.rms
            );
        }
        for joint in ["knee", "ankle"] {
            let a = find("moment", joint, side, "sagittal");
            assert!(
                a.r >= 0.95 && a.rms <= 0.10,
                "sagittal {joint} moment, {side}: r {} rms {}",
                a.r,
                a.rms
            );
            assert!(a.frames > 40, "compared over the stance on the plate");
        }
        let a = find("power", "ankle", side, "total");
        assert!(a.r >= 0.95, "ankle power, {side}: r {}", a.r);
    }
    assert!(
        r.vendor
            .iter()
            .all(|s| s.values.len() == r.motion.as_ref().unwrap().frames.len())
    );
    // A sound capture raises no kinematic QA finding.
    use gaitlab::warning::Code;
    assert!(
        !r.warnings
            .iter()
            .any(|w| matches!(w.code, Code::ImplausibleAngle | Code::MarkerOffModel)),
        "{:?}",
        r.warning_messages()
    );
}

fn gaitlab(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(args)
        .output()
        .unwrap()
}

/// `gaitlab run CAPTURE --out <temp> ARGS…`: asserts success, returns report.json (the
/// output folder is removed).
fn run_capture(capture: &std::path::Path, args: &[&str]) -> serde_json::Value {
    let out = std::env::temp_dir().join(format!(
        "gaitlab-run-{}-{}",
        capture.file_stem().unwrap().to_string_lossy(),
        std::process::id()
    ));
    let mut all = vec!["run", capture.to_str().unwrap(), "--out", out.to_str().unwrap()];
    all.extend_from_slice(args);
    let run = gaitlab(&all);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let report = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let _ = std::fs::remove_dir_all(&out);
    report
}

/// Every frame of the static optimization has a solution (with or without reserves: the
/// sharing of the right leg's muscles is issue 15's).
fn every_frame_solved(report: &serde_json::Value) {
    let so = &report["so"]["sinmf"];
    let n = so["frames"].as_u64().unwrap();
    let solved = so["frames_solved"].as_u64().unwrap() + so["frames_with_reserves"].as_u64().unwrap();
    assert!(n > 0 && solved == n, "{so}");
}

#[test]
fn a_bare_c3d_runs_without_a_manifest_and_a_foreign_marker_set_is_told_why_not() {
    let Some(shared) = shared_trials() else { return };
    let out = std::env::temp_dir().join(format!("gaitlab-pig-nomanifest-{}", std::process::id()));
    let capture = shared.join("c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d");
    let cap = capture.to_str().unwrap();
    // Protocol chosen by the markers, static trial found beside the capture; the marker
    // diameter (not stored in this file) given on the command line.
    let o = gaitlab(&["run", cap, "--marker-diameter", "0.016", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["protocol"], "pig-fullbody");
    let warnings = report["import_notes"].to_string();
    assert!(
        warnings.contains("chosen by the markers") && warnings.contains("static trial found"),
        "{warnings}"
    );
    assert!(out.join("vendor_comparison.csv").is_file() && out.join("joint_powers.csv").is_file());
    let _ = std::fs::remove_dir_all(&out);
    // Without the marker diameter: estimated from the vendor's hip centres stored in the
    // file (the capture was processed with 16 mm markers), said in a warning naming where to
    // give it, and the trial rests on it (status check).
    let o = gaitlab(&["run", cap, "--out", out.to_str().unwrap()]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{e}");
    assert!(
        e.contains("marker_diameter_m = 16.0 mm assumed") && e.contains("--marker-diameter"),
        "{e}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(
        report["subject_sources"]["marker_diameter_m"],
        "estimated:vendor_joint_centres"
    );
    assert_eq!(report["subject_sources"]["mass_kg"], "c3d");
    let d = report["subject"]["anthropometry"]["marker_diameter_m"]
        .as_f64()
        .unwrap();
    assert!((d - 0.016).abs() < 2e-4, "{d}");
    assert_eq!(report["qa_status"], "check");
    // A marker set no shipped protocol fits (here the Helen Hayes capture with its knee,
    // ankle and wand markers renamed): the best candidates, and what each lacks.
    let walk = shared.join("c3d-mac-walk1/Walk1.c3d");
    let mut t = load_trial(&TrialSource::resolve(&walk).unwrap(), &Default::default()).unwrap();
    for m in t.markers.markers.iter_mut() {
        if ["RKNE", "LKNE", "RANK", "LANK", "RTHI", "LTHI"].contains(&m.name.as_str()) {
            m.name = format!("X{}", m.name);
        }
    }
    let tables = gaitlab::model::ModelTables::process().unwrap();
    let e = gaitlab::protocol::measurement::detect_protocol(&t, &tables)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no marker protocol matches") && e.contains("helen-hayes (") && e.contains("missing"),
        "{e}"
    );
    assert!(e.contains("RKNE") && e.contains("--protocol"), "{e}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_cgm24_capture_agrees_with_its_cgm1_outputs() {
    if shared_trials().is_none() {
        return;
    }
    let m = fixture("c3d-vicon-cgm24-walking.toml");
    let t = load_trial(&TrialSource::resolve(&m).unwrap(), &Default::default()).unwrap();
    let r = gaitlab::pipeline::run_in(&Context::silent(), &t, &Settings::for_trial(&t).unwrap()).unwrap();
    let get = |q: &str, joint: &str, side: &str, plane: &str| {
        r.vendor_agreement
            .iter()
            .find(|a| {
                serde_json::to_value(a.quantity).unwrap() == q && a.joint == joint && a.side == side && a.plane == plane
            })
            .cloned()
    };
    for side in ["right", "left"] {
        for joint in ["hip", "knee", "ankle"] {
            let a = get("angle", joint, side, "sagittal").unwrap();
            assert!(
                a.r >= 0.98 && a.rms <= 3.0,
                "sagittal {joint} angle, {side}: r {} rms {}°",
                a.r,
                a.rms
            );
        }
        for plane in ["frontal", "transverse"] {
            let a = get("angle", "hip", side, plane).unwrap();
            assert!(a.r >= 0.95, "{plane} hip angle, {side}: r {}", a.r);
            // No static here: the foot offsets are the walk's mean (warned), the pattern holds.
            let a = get("angle", "ankle", side, plane).unwrap();
            assert!(a.r >= 0.9, "{plane} ankle angle, {side}: r {}", a.r);
        }
    }
    // Only the left foot is on a plate within the analysed stride.
    for joint in ["hip", "knee", "ankle"] {
        let a = get("moment", joint, "left", "sagittal").unwrap();
        assert!(
            a.r >= 0.95 && a.rms <= 0.12,
            "sagittal {joint} moment, left: r {} rms {}",
            a.r,
            a.rms
        );
        let p = get("power", joint, "left", "total").unwrap();
        assert!(p.r >= 0.9, "{joint} power, left: r {}", p.r);
    }
}

/// A lab whose capture software names the Plug-in Gait markers differently writes its own
/// protocol from docs/formats.md: the shipped pig-lower with an [aliases] table. It gives
/// the same joint centres as pig-lower on the original names.
#[test]
fn a_protocol_written_from_the_docs_with_aliases_reproduces_pig_lower() {
    let Some(t) = pig_trial() else { return };
    let shipped =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/data/protocols/pig-lower.toml")).unwrap();
    let markers = [
        "RASI", "LASI", "RPSI", "LPSI", "RTHI", "LTHI", "RKNE", "LKNE", "RTIB", "LTIB", "RANK", "LANK", "RHEE", "LHEE",
        "RTOE", "LTOE",
    ];
    // The lab's names: "R_ASIS"-style with a prefix, e.g. RASI → lab.RASI.
    let mut renamed = t.clone();
    for m in renamed.markers.markers.iter_mut() {
        if markers.contains(&m.name.as_str()) {
            m.name = format!("lab.{}", m.name);
        }
    }
    let aliases: String = markers.iter().map(|m| format!("{m} = [\"lab.{m}\"]\n")).collect();
    let own = shipped
        .replace("name = \"pig-lower\"", "name = \"my-lab-pig\"")
        .replace("[landmarks]", &format!("[aliases]\n{aliases}\n[landmarks]"));
    let dir = std::env::temp_dir().join(format!("gaitlab-own-protocol-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("my-lab-pig.toml");
    std::fs::write(&path, own).unwrap();
    let tables = gaitlab::model::ModelTables::process().unwrap();
    let ctx = Context::silent();
    let centres = |trial: &Trial, protocol: &gaitlab::protocol::Protocol| {
        let s = Settings::for_trial(trial).unwrap();
        let feet = gaitlab::protocol::measurement::foot_markers(trial, Some(protocol));
        let prepared = gaitlab::signal::stage(&ctx, trial, &s.signal, &s.cycle, feet).unwrap();
        let all: Vec<usize> = (0..prepared.frames).collect();
        let mo =
            gaitlab::protocol::measurement::stage(&ctx, trial, &prepared, protocol, &tables, &s.signal, &all).unwrap();
        assert!(
            mo.measured.missing_markers.is_empty(),
            "{:?}",
            mo.measured.missing_markers
        );
        ["R_HJC", "L_HJC", "R_KJC", "L_KJC", "R_AJC", "L_AJC"].map(|n| mo.measured.point(n).unwrap().clone())
    };
    let reference = centres(&t, &gaitlab::protocol::Protocol::load("pig-lower", &tables).unwrap());
    let mine = centres(
        &renamed,
        &gaitlab::protocol::Protocol::load(path.to_str().unwrap(), &tables).unwrap(),
    );
    for (a, b) in reference.iter().zip_eq(&mine) {
        for (p, q) in a.iter().zip_eq(b) {
            assert!((p - q).norm() < 1e-12 || (p.x.is_nan() && q.x.is_nan()));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_older_plug_in_gait_capture_with_a_sacrum_marker_runs_given_the_subject() {
    let Some(shared) = shared_trials() else { return };
    let capture = shared.join("c3d-vicon-pig-3fp/Vicon_analysis.c3d");
    let cap = capture.to_str().unwrap();
    let out = std::env::temp_dir().join(format!("gaitlab-pig-3fp-{}", std::process::id()));
    let o = out.to_str().unwrap();
    // The file stores neither the mass nor the Plug-in Gait measurements. Bare, it still
    // reaches its kinetics: the mass from the plates' impulse, the leg lengths and marker
    // diameter from the vendor's hip centres, the widths from its knee and ankle centres —
    // each said, each source in report.json, the trial at status check.
    let run = gaitlab(&["run", cap, "--out", o]);
    let e = String::from_utf8_lossy(&run.stderr).to_string();
    assert!(run.status.success(), "{e}");
    for needle in [
        "mass_kg = ",
        "leg_length_m.right = ",
        "knee_width_m.right = ",
        "ankle_width_m.left = ",
        "marker_diameter_m = ",
        "--leg-length",
        "--knee-width",
    ] {
        assert!(e.contains(needle), "{needle}: {e}");
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert!(out.join("joint_moments.csv").exists());
    assert_eq!(report["qa_status"], "check");
    let sources = &report["subject_sources"];
    for key in [
        "mass_kg",
        "leg_length_m.right",
        "knee_width_m.left",
        "ankle_width_m.right",
        "marker_diameter_m",
    ] {
        assert!(
            sources[key].as_str().unwrap().starts_with("estimated:"),
            "{key}: {sources}"
        );
    }
    let mass = report["subject"]["mass_kg"].as_f64().unwrap();
    assert!(
        (mass - 65.5).abs() / 65.5 < 0.03,
        "the impulse mass {mass} kg against 65.5 kg"
    );
    let _ = std::fs::remove_dir_all(&out);
    let measurements = [
        "--leg-length",
        "0.85",
        "--knee-width",
        "0.10",
        "--ankle-width",
        "0.07",
        "--marker-diameter",
        "0.014",
    ];
    let mut args = vec!["run", cap, "--out", o, "--mass", "65.5"];
    args.extend(measurements);
    let run = gaitlab(&args);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(
        report["protocol"], "pig-lower-sacr",
        "chosen by its markers (SACR, no heels)"
    );
    assert!(report["so"]["sinmf"]["frames_solved"].as_u64().unwrap() > 0);
    // Trunk markers but no arms or head: the thorax is tracked, the rest rides on it.
    let locked = report["locked_segments"].to_string();
    assert!(
        !locked.contains("thorax") && locked.contains("r_upper_arm") && locked.contains("head"),
        "{locked}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_helen_hayes_capture_runs_given_the_subject() {
    let Some(shared) = shared_trials() else { return };
    let report = run_capture(
        &shared.join("c3d-mac-walk1/Walk1.c3d"),
        &[
            "--mass",
            "70",
            "--leg-length",
            "0.9",
            "--knee-width",
            "0.1",
            "--ankle-width",
            "0.07",
            "--marker-diameter",
            "0.025",
        ],
    );
    assert_eq!(
        report["protocol"], "helen-hayes-fullbody",
        "VSAC, the shank wand and R.TO through the aliases; shoulder, elbow and wrist markers"
    );
    every_frame_solved(&report);
    // The trunk and arms are tracked; hands, head and neck ride on their parents.
    let mut locked: Vec<String> = serde_json::from_value(report["locked_segments"].clone()).unwrap();
    locked.sort();
    assert_eq!(locked, ["head", "l_hand", "neck", "r_hand"]);
    // With the subject values guessed and no static trial, this capture's thighs come out
    // turned 90° (the knee and thigh markers do not span a frontal plane for the chord
    // function): the QA says so instead of handing over the angles silently.
    let w = report["warnings"].to_string();
    assert!(
        w.contains("r_hip_internal_rotation is") && w.contains("median over the cycle"),
        "{w}"
    );
    assert!(w.contains("from the fitted model"), "{w}");
    // Cortex stored its own joint centres (VRHI, VRKN, VRAN…): the hips agree, the knee and
    // ankle centres the chord function put off the wands' plane do not, and a warning says so.
    let centre = |joint: &str| -> f64 {
        report["vendor_joint_centres"]
            .as_array()
            .unwrap()
            .iter()
            .find(|a| a["joint"] == joint)
            .unwrap_or_else(|| panic!("no vendor centre for {joint}"))["mean_mm"]
            .as_f64()
            .unwrap()
    };
    for hip in ["r_hip", "l_hip"] {
        assert!(centre(hip) < 25.0, "{hip}: {} mm", centre(hip));
    }
    for far in ["r_knee", "l_knee", "r_ankle", "l_ankle"] {
        assert!(centre(far) > 60.0, "{far}: {} mm", centre(far));
    }
    assert!(w.contains("from the capture software's VRKN"), "{w}");
}

/// pyCGM2 stored its CGM2.4 joint centres in the capture (RHJC_CGM_2.4, …, as modelled
/// markers): gaitlab's fitted centres lie within 25 mm (hips), 15 mm (knees) and 30 mm
/// (ankles) of them on average — the model's constant segment lengths and one-DOF knee
/// keep them from coinciding — and no warning is raised.
#[test]
fn the_cgm24_joint_centres_agree_with_pycgm2s_own() {
    if shared_trials().is_none() {
        return;
    }
    let report = run_capture(&fixture("c3d-vicon-cgm24-walking.toml"), &["--cost", "none"]);
    let all = report["vendor_joint_centres"].as_array().unwrap();
    assert_eq!(all.len(), 6, "{all:?}");
    for a in all {
        let (joint, mean) = (a["joint"].as_str().unwrap(), a["mean_mm"].as_f64().unwrap());
        let limit = if joint.ends_with("hip") {
            25.0
        } else if joint.ends_with("knee") {
            15.0
        } else {
            30.0
        };
        assert!(a["vendor_point"].as_str().unwrap().ends_with("JC_CGM_2.4"), "{a}");
        assert!(mean < limit, "{joint}: {mean} mm from pyCGM2's");
    }
    assert!(!report["warnings"].to_string().contains("capture software"));
}

#[test]
fn the_walking2_cluster_capture_runs_given_the_mass() {
    let Some(shared) = shared_trials() else { return };
    let report = run_capture(&shared.join("c3d-opensim-walking2/walking2.c3d"), &["--mass", "72"]);
    assert_eq!(report["protocol"], "walking2-clusters");
    // The analysed stride is the left's (no complete right one), so are the muscles
    // (`muscles = auto`). The left thigh cluster and knee markers jump at 2.464 s (QA
    // `jump`, filtered on each side): the step in the thigh's kinematics makes its
    // accelerations, and the hip moment there, meaningless, and the frames at it are
    // infeasible — every other frame solves.
    assert_eq!(report["muscles"]["legs"], "left");
    let so = &report["so"]["sinmf"];
    let (start, end) = (
        report["cycle"]["start_s"].as_f64().unwrap(),
        report["cycle"]["end_s"].as_f64().unwrap(),
    );
    let jumps: Vec<f64> = report["qa"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|q| q["kind"] == "jump" && q["channel"].as_str().is_some_and(|c| c.starts_with('L')))
        .map(|q| q["start_s"].as_f64().unwrap())
        .collect();
    for pct in so["infeasible_cycle_pct"].as_array().unwrap() {
        let t = start + pct.as_f64().unwrap() / 100.0 * (end - start);
        assert!(
            jumps.iter().any(|j| (t - j).abs() <= 0.02),
            "infeasible at {t:.3} s, no marker jump within 20 ms: {jumps:?}"
        );
    }
    let n = so["frames"].as_u64().unwrap();
    let solved = so["frames_solved"].as_u64().unwrap() + so["frames_with_reserves"].as_u64().unwrap();
    assert!(n > 200 && solved + 3 >= n, "{so}");
    // The jump is said where the kinetics are read: a warning with the markers and times.
    let said: Vec<String> = report["warnings_detail"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|w| w["code"] == "kinetics_at_jump")
        .map(|w| w["message"].as_str().unwrap().to_string())
        .collect();
    assert!(
        said.len() == 1 && said[0].contains("LTH1") && said[0].contains("2.464 s"),
        "{said:?}"
    );
    // The right leg's muscles, asked for, solve every frame.
    let right = run_capture(
        &shared.join("c3d-opensim-walking2/walking2.c3d"),
        &["--mass", "72", "--muscles", "right"],
    );
    every_frame_solved(&right);
}

#[test]
fn a_static_trial_of_another_marker_set_is_refused() {
    let Some(shared) = shared_trials() else { return };
    let capture = shared.join("c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d");
    let foreign = shared.join("c3d-opensim-walking2/walking2.c3d");
    let out = std::env::temp_dir().join(format!("gaitlab-foreign-static-{}", std::process::id()));
    let o = gaitlab(&[
        "run",
        capture.to_str().unwrap(),
        "--marker-diameter",
        "0.016",
        "--static",
        foreign.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "refused");
    assert!(
        e.contains("static trial") && e.contains("another marker set") && e.contains("RKNE"),
        "{e}"
    );
    assert!(!out.join("report.json").exists(), "nothing written");
}

#[test]
fn init_writes_a_manifest_per_dynamic_trial_with_the_static_paired() {
    let Some(shared) = shared_trials() else { return };
    let dir = std::env::temp_dir().join(format!("gaitlab-init-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for f in ["PiG_Motion-FlatFoot-Full.c3d", "PiG_Calibration-FlatFoot-Full.c3d"] {
        std::fs::copy(shared.join("c3d-vicon-pig-fullbody").join(f), dir.join(f)).unwrap();
    }
    let entries = gaitlab::session::init(&dir, false).unwrap();
    assert_eq!(entries.len(), 2, "{entries:?}");
    // The static is recognised by what it holds (still, the walk's markers): no manifest of its own.
    let cal = entries
        .iter()
        .find(|e| e.capture.ends_with("PiG_Calibration-FlatFoot-Full.c3d"))
        .unwrap();
    assert!(cal.manifest.is_none() && cal.note.contains("static"), "{cal:?}");
    let walk = entries
        .iter()
        .find(|e| e.capture.ends_with("PiG_Motion-FlatFoot-Full.c3d"))
        .unwrap();
    let manifest = walk.manifest.clone().expect("written");
    let t = load_trial(&TrialSource::resolve(&manifest).unwrap(), &Default::default()).unwrap();
    assert_eq!(
        t.protocol.as_deref(),
        Some("pig-fullbody"),
        "the full-body set has arms and trunk"
    );
    assert!(t.static_markers.is_some(), "static paired");
    assert_eq!(t.subject.anthropometry.elbow_width_m, [Some(0.08), Some(0.08)]);
    assert_eq!(t.subject.mass_kg, Some(47.5));
    assert!(!t.plates.is_empty());
    // Kept on a second run; replaced with force.
    let walk_of = |entries: Vec<gaitlab::session::InitEntry>| {
        entries
            .into_iter()
            .find(|e| e.capture.ends_with("PiG_Motion-FlatFoot-Full.c3d"))
            .unwrap()
    };
    let again = walk_of(gaitlab::session::init(&dir, false).unwrap());
    assert!(again.manifest.is_none() && again.note.contains("exists"), "{again:?}");
    assert!(walk_of(gaitlab::session::init(&dir, true).unwrap()).manifest.is_some());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The CGM2.4 capture without a manifest: its clusters choose `cgm2`, which (with no static
/// trial in the file set) calibrates them on the walk itself, says so, and is compared with
/// the CGM2.4 outputs pyCGM2 stored (CGM1 powers: its CGM2.4 powers are empty).
#[test]
fn the_cgm24_capture_runs_bare_through_cgm2_against_its_cgm24_outputs() {
    let Some(shared) = shared_trials() else { return };
    let report = run_capture(
        &shared.join("c3d-vicon-cgm24-walking/pyCGM2_lower_limb_CGM24_Walking01.c3d"),
        &["--marker-diameter", "0.014"],
    );
    assert_eq!(report["protocol"], "cgm2", "chosen by THAP/TIAP/FMH");
    let w = report["warnings"].to_string();
    assert!(w.contains("calibrated on") && w.contains("walking trial itself"), "{w}");
    every_frame_solved(&report);
    let rows = report["vendor"].as_array().unwrap();
    let get = |q: &str, joint: &str, side: &str, plane: &str| {
        rows.iter()
            .find(|a| a["quantity"] == q && a["joint"] == joint && a["side"] == side && a["plane"] == plane)
            .unwrap_or_else(|| panic!("{q} {joint} {side} {plane}"))
    };
    for side in ["right", "left"] {
        for joint in ["hip", "knee", "ankle"] {
            let a = get("angle", joint, side, "sagittal");
            assert!(a["source"].as_str().unwrap().contains("_CGM_2.4"), "{a}");
            assert!(
                a["r"].as_f64().unwrap() >= 0.96 && a["rms"].as_f64().unwrap() <= 4.0,
                "{a}"
            );
        }
    }
    for joint in ["hip", "knee", "ankle"] {
        let a = get("moment", joint, "left", "sagittal");
        assert!(
            a["r"].as_f64().unwrap() >= 0.95 && a["rms"].as_f64().unwrap() <= 0.2,
            "{a}"
        );
    }
    let p = get("power", "ankle", "left", "total");
    assert_eq!(p["source"], "LAnklePower.sum", "falls back to CGM1 where CGM2.4 is NaN");
}

/// Plug-in Gait's foot: tracked from the ankle centre to the toe marker, turned by the
/// static trial's offsets onto the heel–toe foot, made level when the static is "foot flat".
#[test]
fn the_foot_is_tracked_ankle_to_toe_with_the_static_offsets() {
    let Some(t) = pig_trial() else { return };
    assert_eq!(
        t.subject.anthropometry.flat_foot,
        Some(true),
        "the fixture says FlatFoot"
    );
    let s = Settings::for_trial(&t).unwrap();
    let tables = gaitlab::model::ModelTables::process().unwrap();
    let proto = gaitlab::protocol::Protocol::load("pig-lower", &tables).unwrap();
    let ctx = Context::silent();
    let feet = gaitlab::protocol::measurement::foot_markers(&t, Some(&proto));
    let prepared = gaitlab::signal::stage(&ctx, &t, &s.signal, &s.cycle, feet).unwrap();
    let all: Vec<usize> = (0..prepared.frames).collect();
    let mo = gaitlab::protocol::measurement::stage(&ctx, &t, &prepared, &proto, &tables, &s.signal, &all).unwrap();
    let foot = tables.segment("r_foot").unwrap();
    let shank = tables.segment("r_shank").unwrap();
    // Static: the anatomical (heel–toe) frame, level.
    let st = mo.static_measured.as_ref().unwrap();
    let st_foot = st.segment_frames[foot].as_ref().unwrap();
    let level = st_foot
        .iter()
        .filter(|m| m[(0, 0)].is_finite())
        .map(|m| m[(1, 0)].abs())
        .fold(0.0, f64::max);
    assert!(level < 1e-12, "flat foot: ξ has no vertical component ({level})");
    // The offsets against those Vicon's Plug-in Gait computed from the same static trial and
    // stored in the walking trial (PROCESSING RStaticPlantFlex, RStaticRotOff, … radians).
    for (si, seg) in ["r_foot", "l_foot"].into_iter().enumerate() {
        let ours = gaitlab::protocol::foot_offset_angles(&mo.calibration.frame_offsets[seg], si == 0);
        let vicon = t.subject.anthropometry.vendor_foot_offsets_rad[si].expect("stored");
        for (what, a, b) in [("plantarflexion", ours[0], vicon[0]), ("rotation", ours[1], vicon[1])] {
            assert!(
                (a - b).to_degrees().abs() < 0.03,
                "{seg} {what} offset: {:.3}° (Vicon {:.3}°)",
                a.to_degrees(),
                b.to_degrees()
            );
        }
    }
    let r = mo.calibration.frame_offsets["r_foot"];
    // Walking: tracking frame (ankle centre → toe, shank's ζ) times the offset.
    let m = &mo.measured;
    let (ajc, toe) = (m.point("R_AJC").unwrap(), m.point("RTOE").unwrap());
    let shank_frames = m.segment_frames[shank].as_ref().unwrap();
    let foot_frames = m.segment_frames[foot].as_ref().unwrap();
    let mut checked = 0;
    for k in 0..m.frames {
        let x = (toe[k] - ajc[k]).normalize();
        let y = shank_frames[k].column(2).cross(&x).normalize();
        let tracking = gaitlab::math::Mat3::from_columns(&[x, y, x.cross(&y)]);
        if tracking[(0, 0)].is_finite() && foot_frames[k][(0, 0)].is_finite() {
            assert!((tracking * r - foot_frames[k]).norm() < 1e-9, "frame {k}");
            checked += 1;
        }
    }
    assert!(checked > 200);
    // Not flat: the static heel–toe line keeps its slope.
    let mut t2 = t.clone();
    t2.subject.anthropometry.flat_foot = Some(false);
    let mo2 = gaitlab::protocol::measurement::stage(&ctx, &t2, &prepared, &proto, &tables, &s.signal, &all).unwrap();
    let f2 = mo2.static_measured.as_ref().unwrap().segment_frames[foot]
        .as_ref()
        .unwrap();
    assert!(f2.iter().any(|m| m[(1, 0)].abs() > 1e-3));
}

/// The full-body set: the thorax tracked from CLAV/STRN/C7/T10 and the arms from the shoulder,
/// elbow (chord with the elbow width across the arm's plane) and wrist-bar markers; the
/// head and neck ride on the thorax.
#[test]
fn the_full_body_set_tracks_the_thorax_and_the_arms() {
    let Some(shared) = shared_trials() else { return };
    let capture = shared.join("c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d");
    let report = run_capture(
        &capture,
        &["--marker-diameter", "0.016", "--flat-foot", "--cost", "none"],
    );
    assert_eq!(report["protocol"], "pig-fullbody");
    let mut locked: Vec<&str> = report["locked_segments"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    locked.sort();
    assert_eq!(locked, ["head", "neck"]);
    // Arm markers follow the fitted arms within 2 cm (the wrist-bar markers sit on the
    // wrist's back, not on its centre, and the elbow and wrist are universal joints).
    let rms = &report["marker_rms_m"];
    for m in [
        "RELB", "LELB", "RWRA", "LWRB", "RFIN", "LFIN", "CLAV", "C7", "STRN", "T10",
    ] {
        let e = rms[m].as_f64().unwrap_or_else(|| panic!("{m} on the model"));
        assert!(e < 0.02, "{m}: {e} m");
    }
    // The elbow centre: medial of the elbow marker by half the elbow width plus the marker
    // radius (PROCESSING ElbowWidth 80 mm), and elbows flexed as in walking.
    let t = load_trial(&TrialSource::resolve(&capture).unwrap(), &Default::default()).unwrap();
    assert_eq!(t.subject.anthropometry.elbow_width_m[0], Some(0.08));
    let mut t = t;
    t.subject.anthropometry.marker_diameter_m = Some(0.016);
    let s = Settings::for_trial(&t).unwrap();
    let tables = gaitlab::model::ModelTables::process().unwrap();
    let proto = gaitlab::protocol::Protocol::load("pig-fullbody", &tables).unwrap();
    let ctx = Context::silent();
    let feet = gaitlab::protocol::measurement::foot_markers(&t, Some(&proto));
    let prepared = gaitlab::signal::stage(&ctx, &t, &s.signal, &s.cycle, feet).unwrap();
    let all: Vec<usize> = (0..prepared.frames).collect();
    let mo = gaitlab::protocol::measurement::stage(&ctx, &t, &prepared, &proto, &tables, &s.signal, &all).unwrap();
    let m = &mo.measured;
    let thorax = m.segment_frames[tables.segment("thorax").unwrap()].as_ref().unwrap();
    let mut n = 0;
    for (ejc, elb, sign) in [("R_EJC", "RELB", 1.0), ("L_EJC", "LELB", -1.0)] {
        let (j, e) = (m.point(ejc).unwrap(), m.point(elb).unwrap());
        for k in 0..m.frames {
            let d = e[k] - j[k];
            if d.x.is_finite() && thorax[k][(0, 0)].is_finite() {
                assert!((d.norm() - 0.048).abs() < 1e-9, "{ejc}: {}", d.norm());
                assert!(sign * (thorax[k].transpose() * d).z > 0.0, "{elb} lateral of {ejc}");
                n += 1;
            }
        }
    }
    assert!(n > 300);
}

/// A static trial with medial knee and ankle markers measures the widths (and the leg
/// length) the subject record lacks: here the medial markers are placed where the chord
/// function's centres mirror the lateral ones (so the true widths are the PROCESSING ones),
/// the widths are removed, and the run measures them back and rebuilds the same centres.
#[test]
fn missing_widths_are_measured_on_a_static_trial_with_medial_markers() {
    let Some(t) = pig_trial() else { return };
    let s = Settings::for_trial(&t).unwrap();
    let tables = gaitlab::model::ModelTables::process().unwrap();
    let proto = gaitlab::protocol::Protocol::load("pig-lower", &tables).unwrap();
    let ctx = Context::silent();
    let feet = gaitlab::protocol::measurement::foot_markers(&t, Some(&proto));
    let prepared = gaitlab::signal::stage(&ctx, &t, &s.signal, &s.cycle, feet).unwrap();
    let all: Vec<usize> = (0..prepared.frames).collect();
    let reference =
        gaitlab::protocol::measurement::stage(&ctx, &t, &prepared, &proto, &tables, &s.signal, &all).unwrap();
    let st_ref = reference.static_measured.as_ref().unwrap();
    let mut t2 = t.clone();
    let st = t2.static_markers.as_mut().unwrap();
    for (lateral, centre, medial) in [
        ("RKNE", "R_KJC", "RKNM"),
        ("LKNE", "L_KJC", "LKNM"),
        ("RANK", "R_AJC", "RMED"),
        ("LANK", "L_AJC", "LMED"),
    ] {
        let lat = st.markers.iter().find(|m| m.name == lateral).unwrap().clone();
        let c = st_ref.point(centre).unwrap();
        let mut m = lat.clone();
        m.name = medial.into();
        m.positions = lat.positions.iter().zip_eq(c).map(|(l, c)| c * 2.0 - l).collect();
        st.markers.push(m);
    }
    let a = &mut t2.subject.anthropometry;
    a.knee_width_m = [None, None];
    a.ankle_width_m = [None, None];
    // The stage's warnings, through the context.
    let sink = gaitlab::context::Warnings::new();
    let mo = gaitlab::protocol::measurement::stage(
        &ctx.with_warnings(&sink),
        &t2,
        &prepared,
        &proto,
        &tables,
        &s.signal,
        &all,
    )
    .unwrap();
    let warnings = sink.take();
    let got = |key: &str, side: &str| {
        mo.subject_measured
            .iter()
            .find(|m| m.key == key && m.side.as_deref() == Some(side))
            .unwrap_or_else(|| panic!("{key} {side} measured: {:?}", mo.subject_measured))
            .value_m
    };
    for side in ["right", "left"] {
        assert!(
            (got("knee_width_m", side) - 0.105).abs() < 5e-4,
            "{side} knee {}",
            got("knee_width_m", side)
        );
        assert!(
            (got("ankle_width_m", side) - 0.055).abs() < 5e-4,
            "{side} ankle {}",
            got("ankle_width_m", side)
        );
    }
    // The leg length is a tape measure, not taken from markers: still asked for.
    assert!(mo.subject_measured.iter().all(|m| m.key != "leg_length_m"));
    assert!(warnings.iter().any(|w| {
        w.message
            .contains("knee_width_m (right) not given: measured on the static trial")
    }));
    for centre in ["R_KJC", "L_KJC", "R_AJC", "L_AJC"] {
        let (a, b) = (
            mo.measured.point(centre).unwrap(),
            reference.measured.point(centre).unwrap(),
        );
        let worst = a
            .iter()
            .zip_eq(b)
            .map(|(p, q)| (p - q).norm())
            .filter(|d| d.is_finite())
            .fold(0.0, f64::max);
        assert!(worst < 1e-3, "{centre}: {worst} m");
    }
}
