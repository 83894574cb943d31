//! Marker sets of other capture systems (issue 28): the Codamotion gait-wand set and the
//! Motion Monitor (IST) set of the c3d.org sample suite, opened bare — the protocol detected
//! from the markers, the static paired, the missing subject values estimated — reach their
//! kinetics, and their joint centres are where anatomy puts them: thighs and shanks of
//! plausible, steady length, knee centres medial of the lateral knee marker, no angle outside
//! gait's range. Skipped, saying so, without ../shared.

mod common;

use gaitlab::context::Context;
use gaitlab::math::Vec3;
use gaitlab::pipeline::{Results, Settings};
use gaitlab::trial::TrialSource;
use gaitlab::warning::Code;
use std::path::PathBuf;

fn suite(rel: &str) -> Option<PathBuf> {
    Some(common::shared_trials()?.join("c3d-sample-suite").join(rel))
}

fn run(rel: &str) -> Option<(gaitlab::trial::Trial, Results)> {
    let p = suite(rel)?;
    let t = gaitlab::session::open(&TrialSource::resolve(&p).unwrap(), &Default::default(), None, false)
        .unwrap_or_else(|e| panic!("{rel}: {e}"));
    let mut s = Settings::for_trial(&t).unwrap();
    s.optimization.cost = gaitlab::optim::CostChoice::None;
    let r = gaitlab::pipeline::run_in(&Context::silent(), &t, &s).unwrap_or_else(|e| panic!("{rel}: {e}"));
    Some((t, r))
}

/// (mean, standard deviation) of |a − b| over the analysed frames (m).
fn distance(r: &Results, a: &str, b: &str) -> (f64, f64) {
    let m = r.measured.as_ref().unwrap();
    let (pa, pb) = (m.point(a).unwrap(), m.point(b).unwrap());
    let frames = &r.motion.as_ref().unwrap().frames;
    let d: Vec<f64> = frames
        .iter()
        .map(|&k| (pa[k] - pb[k]).norm())
        .filter(|d| d.is_finite())
        .collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / d.len() as f64;
    (mean, var.sqrt())
}

/// Thigh and shank of plausible, steady length (mean and SD of the centres' distance).
fn segments_are_plausible(rel: &str, side: &str, r: &Results) -> [(f64, f64); 2] {
    let (thigh, thigh_sd) = distance(r, &format!("{side}_HJC"), &format!("{side}_KJC"));
    let (shank, shank_sd) = distance(r, &format!("{side}_KJC"), &format!("{side}_AJC"));
    assert!(
        (0.30..0.52).contains(&thigh) && thigh_sd < 0.015,
        "{rel} {side} thigh {thigh} ± {thigh_sd}"
    );
    assert!(
        (0.28..0.50).contains(&shank) && shank_sd < 0.015,
        "{rel} {side} shank {shank} ± {shank_sd}"
    );
    [(thigh, thigh_sd), (shank, shank_sd)]
}

fn joint_centres_are_anatomical(rel: &str, protocol: &str, knee_marker: [&str; 2]) {
    let Some((t, r)) = run(rel) else { return };
    assert_eq!(t.protocol.as_deref(), Some(protocol), "{rel}: detected protocol");
    assert!(r.dynamics.is_some(), "{rel}: kinetics");
    for (side, knee) in [("R", knee_marker[0]), ("L", knee_marker[1])] {
        let [(thigh, thigh_sd), (shank, shank_sd)] = segments_are_plausible(rel, side, &r);
        eprintln!(
            "{rel} {side}: thigh {:.0} ± {:.1} mm, shank {:.0} ± {:.1} mm",
            thigh * 1e3,
            thigh_sd * 1e3,
            shank * 1e3,
            shank_sd * 1e3
        );
        // The knee centre 30–80 mm from the lateral knee marker (half a knee width and more).
        let (off, _) = distance(&r, &format!("{side}_KJC"), knee);
        assert!(
            (0.03..0.08).contains(&off),
            "{rel} {side}: knee centre {off} m from {knee}"
        );
    }
    let implausible: Vec<&str> = r
        .warnings
        .iter()
        .filter(|w| w.code == Code::ImplausibleAngle)
        .map(|w| w.message.as_str())
        .collect();
    assert!(implausible.is_empty(), "{rel}: {implausible:#?}");
}

#[test]
fn a_codamotion_gait_wand_capture_gets_anatomical_joint_centres() {
    joint_centres_are_anatomical(
        "sample_00/Codamotion/codamotion_gaitwands_19970212.c3d",
        "codamotion-gait",
        ["R.Knee", "L.Knee"],
    );
}

#[test]
fn a_motion_monitor_capture_with_its_static_gets_anatomical_joint_centres() {
    joint_centres_are_anatomical(
        "sample_00/Innovative Sports Training/Gait with EMG.c3d",
        "ist-motion-monitor",
        ["RLFC", "LLFC"],
    );
}

/// `protocol new` on every shared static with a shipped protocol: the generated protocol's
/// hip, knee and ankle centres lie within 5 mm (mean over the analysed frames) of the
/// shipped one's on the same walk.
#[test]
fn a_generated_protocol_places_the_joint_centres_of_the_shipped_one() {
    let Some(shared) = common::shared_trials() else { return };
    let ist = shared.join("c3d-sample-suite/sample_00/Innovative Sports Training");
    let own = |p: &str| (shared.join(p), shared.join(p));
    let (walking2, cgm24, mac, pig3, coda) = (
        own("c3d-opensim-walking2/walking2.c3d"),
        own("c3d-vicon-cgm24-walking/pyCGM2_lower_limb_CGM24_Walking01.c3d"),
        own("c3d-mac-walk1/Walk1.c3d"),
        own("c3d-vicon-pig-3fp/Vicon_analysis.c3d"),
        own("c3d-sample-suite/sample_00/Codamotion/codamotion_gaitwands_19970212.c3d"),
    );
    // Captures without a static: the walk's own names (its landmarks are worn in the walk).
    let cases: [(&str, PathBuf, PathBuf); 9] = [
        ("", walking2.0, walking2.1),
        ("", cgm24.0, cgm24.1),
        ("", mac.0, mac.1),
        ("", pig3.0, pig3.1),
        ("", coda.0, coda.1),
        (
            "opensim-subject01.toml",
            shared.join("opensim-subject01/subject01_static.trc"),
            shared.join("opensim-subject01/subject01_walk1.trc"),
        ),
        (
            "opensim-rajagopal-walk.toml",
            shared.join("opensim-rajagopal-walk/static_walk_1.trc"),
            shared.join("opensim-rajagopal-walk/motion_capture_walk.trc"),
        ),
        (
            "c3d-vicon-pig-fullbody-lower.toml",
            shared.join("c3d-vicon-pig-fullbody/PiG_Calibration-FlatFoot-Full.c3d"),
            shared.join("c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d"),
        ),
        ("", ist.join("Static Pose.c3d"), ist.join("Gait with EMG.c3d")),
    ];
    let tables = gaitlab::model::ModelTables::process().unwrap();
    let dir = std::env::temp_dir().join(format!("gaitlab-protocol-new-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (manifest, stat, walk) in cases {
        let t = if manifest.is_empty() {
            gaitlab::session::open(&TrialSource::resolve(&walk).unwrap(), &Default::default(), None, false).unwrap()
        } else {
            gaitlab::trial::load_trial(
                &TrialSource::resolve(&common::fixture(manifest)).unwrap(),
                &Default::default(),
            )
            .unwrap()
        };
        let shipped = t.protocol.clone().unwrap();
        let out = dir.join(format!("generated-{}.toml", shipped));
        let g = gaitlab::protocol::generate::from_files(&stat, Some(&walk), "generated", &tables)
            .unwrap_or_else(|e| panic!("{}: {e}", stat.display()));
        gaitlab::protocol::generate::write(&out, &g).unwrap();
        let mut s = Settings::for_trial(&t).unwrap();
        s.optimization.cost = gaitlab::optim::CostChoice::None;
        let a = gaitlab::pipeline::run_in(&Context::silent(), &t, &s).unwrap();
        let mut tg = t.clone();
        tg.protocol = Some(out.to_string_lossy().into_owned());
        let b = gaitlab::pipeline::run_in(&Context::silent(), &tg, &s)
            .unwrap_or_else(|e| panic!("{shipped} generated: {e}\n{}", g.toml));
        let frames = &a.motion.as_ref().unwrap().frames;
        for c in ["R_HJC", "L_HJC", "R_KJC", "L_KJC", "R_AJC", "L_AJC"] {
            let (pa, pb) = (
                a.measured.as_ref().unwrap().point(c).unwrap(),
                b.measured.as_ref().unwrap().point(c).unwrap(),
            );
            let d: Vec<f64> = frames
                .iter()
                .map(|&k| (pa[k] - pb[k]).norm())
                .filter(|x| x.is_finite())
                .collect();
            let mean = d.iter().sum::<f64>() / d.len().max(1) as f64;
            eprintln!("{shipped} {c}: generated {:.2} mm from shipped", mean * 1e3);
            assert!(
                !d.is_empty() && mean < 0.005,
                "{shipped} {c}: {:.1} mm\n{}",
                mean * 1e3,
                g.toml
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A bare capture no shipped protocol fits (subject01 with its markers renamed `Right_…`,
/// `Left_…`): the protocol is generated from the static beside it, said in a warning, and
/// the run reaches its kinetics with the joint centres of the shipped protocol on the
/// original names.
#[test]
fn a_capture_no_shipped_protocol_fits_runs_on_a_generated_one() {
    let dir = std::env::temp_dir().join(format!("gaitlab-renamed-{}", std::process::id()));
    let Some(walk) = common::renamed_subject01(&dir) else {
        return;
    };
    let t = gaitlab::session::open(&TrialSource::resolve(&walk).unwrap(), &Default::default(), None, true)
        .unwrap_or_else(|e| panic!("{e}"));
    let note = t
        .warnings
        .iter()
        .find(|w| w.contains("generated from the static trial's marker names"))
        .unwrap_or_else(|| panic!("{:#?}", t.warnings));
    assert!(note.contains("protocol new"), "{note}");
    let mut s = Settings::for_trial(&t).unwrap();
    s.optimization.cost = gaitlab::optim::CostChoice::None;
    let r = gaitlab::pipeline::run_in(&Context::silent(), &t, &s).unwrap();
    assert!(r.dynamics.is_some());
    let orig = gaitlab::trial::load_trial(
        &TrialSource::resolve(&common::fixture("opensim-subject01.toml")).unwrap(),
        &Default::default(),
    )
    .unwrap();
    let o = gaitlab::pipeline::run_in(&Context::silent(), &orig, &Settings::for_trial(&orig).unwrap()).unwrap();
    let frames = &o.motion.as_ref().unwrap().frames;
    for c in ["R_HJC", "R_KJC", "R_AJC", "L_KJC"] {
        let (a, b) = (
            o.measured.as_ref().unwrap().point(c).unwrap(),
            r.measured.as_ref().unwrap().point(c).unwrap(),
        );
        let k = frames[frames.len() / 2];
        assert!((a[k] - b[k]).norm() < 0.005, "{c}: {} mm", (a[k] - b[k]).norm() * 1e3);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The shipped cluster-functional protocol with the marker names of another cluster capture.
fn functional_protocol_for(names: &[(&str, &str)], feet: [&str; 2], out: &std::path::Path) -> PathBuf {
    let root = env!("CARGO_MANIFEST_DIR");
    let mut s = std::fs::read_to_string(format!("{root}/data/protocols/cluster-functional.toml")).unwrap();
    for (a, b) in names {
        s = s.replace(a, b);
    }
    // The set's own marker table and feet.
    let cut = s.find("[feet]").unwrap();
    s.truncate(cut);
    s = s.replace("[aliases]\nPV4 = [\"pv4\", \"PV4\"]\n", "");
    s.push_str(&format!("[feet]\nright = [{}]\nleft = [{}]\n", feet[0], feet[1]));
    let path = out.join("functional.toml");
    std::fs::write(&path, s).unwrap();
    path
}

/// Functional joint centres (SCoRE hips, helical-axis knees and ankles) found from the
/// clusters of the OpenSim walking2 capture alone, against the same capture's anatomical
/// centres (Harrington hips, condyle and malleolus midpoints) on the same frames.
#[test]
fn functional_joint_centres_agree_with_the_anatomical_ones_of_a_cluster_capture() {
    let Some(shared) = common::shared_trials() else { return };
    let walk = shared.join("c3d-opensim-walking2/walking2.c3d");
    let dir = std::env::temp_dir().join(format!("gaitlab-functional-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut names = vec![(
        "\"PV1\", \"PV2\", \"PV3\", \"PV4\"",
        "\"RASI\", \"LASI\", \"RPSI\", \"LPSI\"",
    )];
    let owned: Vec<(String, String)> = ["R", "L"]
        .iter()
        .flat_map(|s| {
            [
                (
                    format!("\"{s}TH1\", \"{s}TH2\", \"{s}TH3\", \"{s}TH4\""),
                    format!("\"{s}TH1\", \"{s}TH2\", \"{s}TH3\""),
                ),
                (
                    format!("\"{s}SK1\", \"{s}SK2\", \"{s}SK3\", \"{s}SK4\""),
                    format!("\"{s}TB1\", \"{s}TB2\", \"{s}TB3\""),
                ),
                (
                    format!("\"{s}FT1\", \"{s}FT2\", \"{s}FT3\""),
                    format!("\"{s}CAL\", \"{s}MT1\", \"{s}MT2\""),
                ),
            ]
        })
        .collect();
    names.extend(owned.iter().map(|(a, b)| (a.as_str(), b.as_str())));
    let proto = functional_protocol_for(
        &names,
        ["\"RCAL\", \"RMT1\", \"RMT2\"", "\"LCAL\", \"LMT1\", \"LMT2\""],
        &dir,
    );
    let open = |protocol: Option<&str>| {
        let source = TrialSource::resolve(&walk).unwrap();
        let t = gaitlab::session::open(&source, &Default::default(), protocol, false).unwrap();
        let mut s = Settings::for_trial(&t).unwrap();
        s.optimization.cost = gaitlab::optim::CostChoice::None;
        gaitlab::pipeline::run_in(&Context::silent(), &t, &s).unwrap()
    };
    let anatomical = open(None);
    let functional = open(Some(proto.to_str().unwrap()));
    let (a, f) = (
        anatomical.measured.as_ref().unwrap(),
        functional.measured.as_ref().unwrap(),
    );
    let frames = &anatomical.motion.as_ref().unwrap().frames;
    let mut total = 0.0;
    for c in ["R_HJC", "L_HJC", "R_KJC", "L_KJC", "R_AJC", "L_AJC"] {
        let (pa, pf) = (a.point(c).unwrap(), f.point(c).unwrap());
        let d: Vec<Vec3> = frames
            .iter()
            .map(|&k| pf[k] - pa[k])
            .filter(|v| v.iter().all(|x| x.is_finite()))
            .collect();
        assert!(
            d.len() * 10 >= frames.len() * 9,
            "{c}: {} of {} frames",
            d.len(),
            frames.len()
        );
        let mean = d.iter().sum::<Vec3>() / d.len() as f64;
        eprintln!(
            "{c}: functional − anatomical (x anterior, y up, z right) {:.0} {:.0} {:.0} mm (|{:.0}|)",
            mean.x * 1e3,
            mean.y * 1e3,
            mean.z * 1e3,
            mean.norm() * 1e3
        );
        // Gait-only functional centres: 20–40 mm is what the literature finds (Piazza et al.
        // 2004: reduced hip range; soft tissue on thigh clusters).
        assert!(
            mean.norm() < 0.06,
            "{c}: {:.0} mm from the anatomical centre",
            mean.norm() * 1e3
        );
        total += mean.norm();
    }
    assert!(total / 6.0 < 0.045, "mean distance {:.0} mm", total / 6.0 * 1e3);
    for seg in ["r_thigh", "l_thigh", "r_shank", "l_shank"] {
        let length = |r: &Results| {
            let scales = &r.motion.as_ref().unwrap().calibrated.scales;
            scales.iter().find(|s| s.segment == seg).unwrap().length_m
        };
        let (la, lf) = (length(&anatomical), length(&functional));
        eprintln!("{seg}: anatomical {:.0} mm, functional {:.0} mm", la * 1e3, lf * 1e3);
        // Walking2: the SCoRE hips lie 25–30 mm below Harrington's, the thighs ~10 % shorter.
        assert!((lf / la - 1.0).abs() < 0.12, "{seg}: {la} vs {lf}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The Eb015 four-marker cluster capture of the sample suite, in every storage format it
/// comes in (DEC/Intel/MIPS, integer/real): the cluster-functional protocol detected, the
/// kinetics reached, plausible steady segments, and the same joint centres from every file.
#[test]
fn a_cluster_capture_without_anatomical_markers_reaches_its_kinetics_in_every_format() {
    let files = [
        "sample_01/Eb015pi.c3d",
        "sample_01/Eb015pr.c3d",
        "sample_01/Eb015vi.c3d",
        "sample_01/Eb015vr.c3d",
        "sample_01/Eb015si.c3d",
        "sample_01/Eb015sr.c3d",
        "sample_08/EB015PI.c3d",
    ];
    let mut first: Option<(Vec<Vec3>, usize)> = None;
    for rel in files {
        let Some((t, r)) = run(rel) else { return };
        assert_eq!(t.protocol.as_deref(), Some("cluster-functional"), "{rel}");
        assert!(r.dynamics.is_some(), "{rel}: kinetics");
        for side in ["R", "L"] {
            segments_are_plausible(rel, side, &r);
        }
        let m = r.measured.as_ref().unwrap();
        let centres: Vec<Vec3> = ["R_HJC", "L_HJC", "R_KJC", "L_KJC", "R_AJC", "L_AJC"]
            .iter()
            .map(|c| m.point(c).unwrap()[200])
            .collect();
        match &first {
            None => first = Some((centres, r.motion.as_ref().unwrap().frames.len())),
            Some((c0, n0)) => {
                for (a, b) in c0.iter().zip(&centres) {
                    assert!(
                        (a - b).norm() < 0.002,
                        "{rel}: {} mm from Eb015pi's",
                        (a - b).norm() * 1e3
                    );
                }
                assert_eq!(*n0, r.motion.as_ref().unwrap().frames.len(), "{rel}: analysed frames");
            }
        }
    }
}
