//! Marker sets of other capture systems (issue 28): the Codamotion gait-wand set and the
//! Motion Monitor (IST) set of the c3d.org sample suite, opened bare — the protocol detected
//! from the markers, the static paired, the missing subject values estimated — reach their
//! kinetics, and their joint centres are where anatomy puts them: thighs and shanks of
//! plausible, steady length, knee centres medial of the lateral knee marker, no angle outside
//! gait's range. Skipped, saying so, without ../shared.

mod common;

use gaitlab::context::Context;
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

fn joint_centres_are_anatomical(rel: &str, protocol: &str, knee_marker: [&str; 2]) {
    let Some((t, r)) = run(rel) else { return };
    assert_eq!(t.protocol.as_deref(), Some(protocol), "{rel}: detected protocol");
    assert!(r.dynamics.is_some(), "{rel}: kinetics");
    for (side, knee) in [("R", knee_marker[0]), ("L", knee_marker[1])] {
        let (thigh, thigh_sd) = distance(&r, &format!("{side}_HJC"), &format!("{side}_KJC"));
        let (shank, shank_sd) = distance(&r, &format!("{side}_KJC"), &format!("{side}_AJC"));
        eprintln!(
            "{rel} {side}: thigh {:.0} ± {:.1} mm, shank {:.0} ± {:.1} mm",
            thigh * 1e3,
            thigh_sd * 1e3,
            shank * 1e3,
            shank_sd * 1e3
        );
        assert!(
            (0.30..0.52).contains(&thigh) && thigh_sd < 0.015,
            "{rel} {side} thigh {thigh} ± {thigh_sd}"
        );
        assert!(
            (0.28..0.50).contains(&shank) && shank_sd < 0.015,
            "{rel} {side} shank {shank} ± {shank_sd}"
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
