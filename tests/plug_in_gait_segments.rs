//! Plug-in Gait on independent segments (`kinematics.model = "both"`) against the outputs
//! Vicon's own Plug-in Gait stored in the captures: the angles within 0.1° RMS on every
//! component of the full-body capture, and every moment and power row at least as well
//! correlated as pyCGM2's CGM1.0 on the same frames (its figures, from the issue, minus
//! 0.02). The two models side by side in vendor_comparison.csv and report.json `models`.

mod common;

use common::shared_trials;
use gaitlab::context::Context;
use gaitlab::pipeline::Settings;
use gaitlab::trial::TrialSource;
use gaitlab::vendor::Agreement;

fn run(path: &std::path::Path, model: Option<&str>) -> gaitlab::pipeline::Results {
    // As the CLI and the TUI open a capture: its protocol detected, its static paired.
    let t = gaitlab::session::open(&TrialSource::resolve(path).unwrap(), &Default::default(), None, true).unwrap();
    let mut s = Settings::for_trial(&t).unwrap();
    if let Some(m) = model {
        s.kinematics.model = serde_json::from_value(serde_json::json!(m)).unwrap();
    }
    gaitlab::pipeline::run_in(&Context::silent(), &t, &s).unwrap()
}

fn find<'a>(a: &'a [Agreement], model: &str, q: &str, joint: &str, side: &str, plane: &str) -> &'a Agreement {
    a.iter()
        .find(|x| {
            x.model == model
                && serde_json::to_value(x.quantity).unwrap() == q
                && x.joint == joint
                && x.side == side
                && x.plane == plane
        })
        .unwrap_or_else(|| panic!("no {model} {q} {joint} {side} {plane}"))
}

/// pyCGM2 CGM1.0 against Vicon on the full-body capture (r over the stance on the plate):
/// (joint, plane, right, left).
const PYCGM2_MOMENT_R: [(&str, &str, f64, f64); 9] = [
    ("hip", "sagittal", 0.922, 0.975),
    ("hip", "frontal", 0.952, 0.992),
    ("hip", "transverse", 0.939, 0.990),
    ("knee", "sagittal", 0.971, 0.995),
    ("knee", "frontal", 0.946, 0.994),
    ("knee", "transverse", 0.873, 0.979),
    ("ankle", "sagittal", 0.998, 0.999),
    ("ankle", "frontal", 0.914, 0.987),
    ("ankle", "transverse", 0.876, 0.975),
];
const PYCGM2_POWER_R: [(&str, f64, f64); 3] = [("hip", 0.875, 0.953), ("knee", 0.925, 0.992), ("ankle", 0.999, 0.999)];

#[test]
fn independent_segments_reproduce_vicons_plug_in_gait_on_the_full_body_capture() {
    let Some(shared) = shared_trials() else { return };
    let r = run(
        &shared.join("c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d"),
        None,
    );
    let seg = r
        .segments
        .as_ref()
        .expect("the segments model ran (model = both by default)");
    assert_eq!(
        seg.markers,
        gaitlab::settings::SegmentMarkers::Raw,
        "vendor outputs: raw markers"
    );
    assert_eq!(seg.frames_without_pose, 0);
    let a = &r.vendor_agreement;
    for side in ["right", "left"] {
        for joint in ["hip", "knee", "ankle"] {
            for plane in ["sagittal", "frontal", "transverse"] {
                let x = find(a, "segments", "angle", joint, side, plane);
                assert!(
                    x.rms <= 0.1 && x.frames > 90,
                    "{joint} {plane} angle, {side}: RMS {:.4}° over {} frames",
                    x.rms,
                    x.frames
                );
            }
        }
        let right = side == "right";
        for (joint, plane, pr, pl) in PYCGM2_MOMENT_R {
            let bar = if right { pr } else { pl } - 0.02;
            let x = find(a, "segments", "moment", joint, side, plane);
            assert!(x.r >= bar, "{joint} {plane} moment, {side}: r {:.3} < {bar:.3}", x.r);
            assert!(x.frames > 40, "compared over the stance on the plate");
        }
        for (joint, pr, pl) in PYCGM2_POWER_R {
            let bar = if right { pr } else { pl } - 0.02;
            let x = find(a, "segments", "power", joint, side, "total");
            assert!(x.r >= bar, "{joint} power, {side}: r {:.3} < {bar:.3}", x.r);
        }
    }
    // The vendor's own segment axes, read back, imply the constants the capture stores (its
    // foot offsets, no torsion) to a hundredth of a degree: the conventions are Vicon's.
    assert_eq!(seg.constants.len(), 6);
    for c in &seg.constants {
        let implied = c.vendor_implied.unwrap_or_else(|| panic!("{}: not read back", c.key));
        assert_eq!(c.source, gaitlab::segments::ConstantSource::Subject, "{}", c.key);
        assert!(
            (implied - c.value).abs().to_degrees() < 0.01,
            "{}: given {:.4}°, the vendor's axes imply {:.4}°",
            c.key,
            c.value.to_degrees(),
            implied.to_degrees()
        );
    }
    // The multibody model is still compared, and the knee's frontal and transverse angles
    // exist only on the segments.
    assert!(a.iter().any(|x| x.model == "multibody"));
    assert!(!a.iter().any(|x| x.model == "multibody"
        && x.joint == "knee"
        && x.plane == "frontal"
        && x.quantity == gaitlab::vendor::Quantity::Angle));
    // Newton's law on the foot: at a frame of single support, the ankle force balances the
    // plate's force and the foot's weight and inertia within a newton or so; here, that the
    // ankle load on the foot opposes the ground reaction in stance.
    let d = seg.dynamics.as_ref().unwrap();
    let ankle = gaitlab::segments::JOINTS.iter().position(|j| *j == "r_ankle").unwrap();
    let stance: Vec<usize> = (0..seg.frames.len())
        .filter(|&i| r.prepared.feet[0].loaded[seg.frames[i]] && r.prepared.feet[0].force[seg.frames[i]].y > 400.0)
        .collect();
    assert!(stance.len() > 20);
    for &i in &stance {
        let f = d.loads[i][ankle].force;
        let grf = r.prepared.feet[0].force[seg.frames[i]];
        assert!(
            (f + grf).norm() < 0.2 * grf.norm(),
            "ankle force {f:?} against the ground reaction {grf:?}"
        );
    }
}

#[test]
fn the_model_setting_chooses_the_models_and_the_segments_write_their_tables() {
    let Some(shared) = shared_trials() else { return };
    let capture = shared.join("c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d");
    let r = run(&capture, Some("multibody"));
    assert!(r.segments.is_none() && r.vendor_agreement.iter().all(|a| a.model == "multibody"));
    let out = std::env::temp_dir().join(format!("gaitlab-segments-{}", std::process::id()));
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args([
            "run",
            capture.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--model",
            "both",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "joint_angles_segments.csv",
        "joint_moments_segments.csv",
        "joint_powers_segments.csv",
    ] {
        let text = std::fs::read_to_string(out.join(f)).unwrap();
        let header = text.lines().next().unwrap();
        assert!(header.starts_with("time_s,cycle_pct,"), "{f}: {header}");
        assert!(text.lines().count() > 90, "{f}");
    }
    let angles = std::fs::read_to_string(out.join("joint_angles_segments.csv")).unwrap();
    assert!(angles.lines().next().unwrap().contains("r_knee_adduction"));
    let moments = std::fs::read_to_string(out.join("joint_moments_segments.csv")).unwrap();
    let multibody = std::fs::read_to_string(out.join("joint_moments.csv")).unwrap();
    let cols = |t: &str| {
        t.lines()
            .next()
            .unwrap()
            .split(',')
            .map(str::to_string)
            .collect::<Vec<_>>()
    };
    for c in cols(&moments) {
        assert!(cols(&multibody).contains(&c), "{c}: a column of joint_moments.csv");
    }
    // Every cycle per model: the segments' cycles/ and normalized/ tables beside the
    // multibody model's, the same cycles.
    for d in ["cycles", "normalized"] {
        let seg = std::fs::read_to_string(out.join(d).join("joint_angles_segments_right.csv")).unwrap();
        let mb = std::fs::read_to_string(out.join(d).join("joint_angles_right.csv")).unwrap();
        assert_eq!(seg.lines().count(), mb.lines().count(), "{d}: the same cycles");
        assert!(seg.lines().next().unwrap().contains("r_knee_adduction"), "{d}");
    }
    let cmp = std::fs::read_to_string(out.join("vendor_comparison.csv")).unwrap();
    assert!(cmp.lines().next().unwrap().ends_with(",model"));
    assert!(cmp.contains(",segments") && cmp.contains(",multibody"));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let models = &report["models"];
    assert_eq!(models["segments"]["markers"], "raw");
    assert!(models["multibody"]["max_constraint_violation"].as_f64().unwrap() < 1e-9);
    // Independent segments keep their landmarks' distances: a thigh varies by millimetres.
    for l in models["segments"]["segment_lengths"].as_array().unwrap() {
        assert!(l["sd_m"].as_f64().unwrap() < 0.015, "{l}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_other_plug_in_gait_captures_reach_their_segment_kinetics() {
    let Some(shared) = shared_trials() else { return };
    // The CGM2.4 walk (its CGM1 outputs) and the older 3-plate capture: the kinetics rows
    // the vendor has, at the bars where pyCGM2 has no figure: moments ≥ 0.90 and
    // powers ≥ 0.95 on the CGM2.4 walk (its left stance is the one on a plate); on the
    // 3-plate capture, whose subject measurements are estimated, the sagittal moments.
    let cgm = run(&common::fixture("c3d-vicon-cgm24-walking.toml"), None);
    let a = &cgm.vendor_agreement;
    // Its thigh and shank rotation offsets (PROCESSING ThighRotation, ShankRotation) turn
    // the chord function's centres as Plug-in Gait does: the hips then match Vicon's CGM1
    // exactly and the knee's flexion and ab/adduction within 0.2°. (The knee's rotation and
    // the ankle do not: the file's tibial torsion and static foot offsets are pyCGM2's
    // CGM2.4 run's, not those of the CGM1 run whose outputs it also stores.)
    for side in ["right", "left"] {
        for plane in ["sagittal", "frontal", "transverse"] {
            let x = find(a, "segments", "angle", "hip", side, plane);
            assert!(
                x.rms <= 0.1,
                "CGM2.4 walk: hip {plane} angle, {side}: RMS {:.3}°",
                x.rms
            );
        }
        for (plane, bar) in [("sagittal", 0.1), ("frontal", 0.2)] {
            let x = find(a, "segments", "angle", "knee", side, plane);
            assert!(
                x.rms <= bar,
                "CGM2.4 walk: knee {plane} angle, {side}: RMS {:.3}°",
                x.rms
            );
        }
    }
    // And the file says so: its tibial torsions are not those of its CGM1 outputs.
    let said: Vec<&gaitlab::warning::Warning> = cgm
        .warnings
        .iter()
        .filter(|w| w.code == gaitlab::warning::Code::VendorConstants)
        .collect();
    for side in ["right", "left"] {
        assert!(
            said.iter()
                .any(|w| w.message.contains(&format!("tibial_torsion_rad.{side}"))),
            "{said:?}"
        );
    }
    for joint in ["hip", "knee", "ankle"] {
        for plane in ["sagittal", "frontal", "transverse"] {
            let x = find(a, "segments", "moment", joint, "left", plane);
            assert!(x.r >= 0.90, "CGM2.4 walk: {joint} {plane} moment r {:.3}", x.r);
        }
        let p = find(a, "segments", "power", joint, "left", "total");
        assert!(p.r >= 0.95, "CGM2.4 walk: {joint} power r {:.3}", p.r);
    }
    // With the constants read back from its CGM1 axes (`segment_constants = "vendor"`),
    // the knee's rotation matches too and the ankle comes within a degree (a foot roll
    // Plug-in Gait's two offsets do not carry remains).
    let t = gaitlab::session::open(
        &TrialSource::resolve(&common::fixture("c3d-vicon-cgm24-walking.toml")).unwrap(),
        &Default::default(),
        None,
        true,
    )
    .unwrap();
    let mut s = Settings::for_trial(&t).unwrap();
    s.kinematics.segment_constants = gaitlab::settings::SegmentConstants::Vendor;
    let v = gaitlab::pipeline::run_in(&Context::silent(), &t, &s).unwrap();
    for side in ["right", "left"] {
        let x = find(&v.vendor_agreement, "segments", "angle", "knee", side, "transverse");
        assert!(
            x.rms <= 0.1,
            "knee rotation with the vendor's constants, {side}: {:.3}°",
            x.rms
        );
        for plane in ["sagittal", "frontal", "transverse"] {
            let x = find(&v.vendor_agreement, "segments", "angle", "ankle", side, plane);
            assert!(
                x.rms <= 1.0 && x.r >= 0.99,
                "ankle {plane}, {side}: r {:.3} RMS {:.3}°",
                x.r,
                x.rms
            );
        }
    }
    let old = run(&shared.join("c3d-vicon-pig-3fp/Vicon_analysis.c3d"), None);
    assert!(old.segments.is_some());
    for side in ["right", "left"] {
        for joint in ["hip", "knee", "ankle"] {
            let x = find(&old.vendor_agreement, "segments", "moment", joint, side, "sagittal");
            assert!(
                x.r >= 0.90,
                "3-plate capture: {joint} sagittal moment, {side}: r {:.3}",
                x.r
            );
        }
    }
}
