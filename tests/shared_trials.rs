//! `gaitlab check` on every shared trial reports what the trials' READMEs say: frames,
//! rates, markers, plates, contact intervals with their foot, and events. Skips, saying
//! why, when ../shared/trials is absent.

mod common;
#[allow(unused_imports)]
use common::ZipEq;
use common::{close, fixture, shared_trials};
use gaitlab::check::{CheckReport, check};
use gaitlab::signal::SignalSettings;
use gaitlab::trial::manifest::LoadOptions;
use gaitlab::trial::{EventKind, Side, TrialSource, load_trial};
use std::path::Path;

fn report(path: &Path, mass: Option<f64>) -> CheckReport {
    report_and_trial(path, mass).0
}

fn report_and_trial(path: &Path, mass: Option<f64>) -> (CheckReport, gaitlab::trial::Trial) {
    let t = load_trial(
        &TrialSource::resolve(path).unwrap(),
        &LoadOptions {
            mass_kg: mass,
            ..Default::default()
        },
    )
    .unwrap();
    (check(&t, &SignalSettings::default()).unwrap(), t)
}

/// Events stored in the file, on the README's time base (s from the first frame).
fn file_events(t: &gaitlab::trial::Trial, expected: &[(Side, EventKind, f64)]) {
    assert_eq!(t.file_events.len(), expected.len(), "{}: {:?}", t.name, t.file_events);
    for (e, &(foot, kind, time)) in t.file_events.iter().zip_eq(expected) {
        assert_eq!((e.foot, e.kind), (foot, kind), "{} event at {time}", t.name);
        close(e.time_s, time, 0.001, "file event time");
    }
}

/// (plate index, foot, start, end) within 12 ms (the READMEs' onsets: 20 N after crossing 50 N).
fn contacts(r: &CheckReport, expected: &[(usize, Side, f64, f64)]) {
    let n: usize = r.plates.iter().map(|p| p.contacts.len()).sum();
    assert_eq!(
        n,
        expected.len(),
        "{}: contacts {:#?}",
        r.trial,
        r.plates.iter().map(|p| &p.contacts).collect::<Vec<_>>()
    );
    for &(pi, foot, a, b) in expected {
        let c = r.plates[pi]
            .contacts
            .iter()
            .find(|c| (c.start_s - a).abs() < 0.012)
            .unwrap_or_else(|| panic!("{}: no contact at {a} s on plate {}", r.trial, r.plates[pi].name));
        assert_eq!(c.foot, Some(foot), "{} plate {} at {a} s", r.trial, r.plates[pi].name);
        close(c.end_s, b, 0.012, &format!("{} contact end", r.trial));
    }
}

fn events(r: &CheckReport, expected: &[(Side, EventKind, f64)]) {
    for &(foot, kind, t) in expected {
        assert!(
            // 20 ms: a file event merged with the force-plate event of the same foot keeps the latter.
            r.events
                .iter()
                .any(|e| e.foot == foot && e.kind == kind && (e.time_s - t).abs() < 0.02),
            "{}: no {} {} at {t} s in {:?}",
            r.trial,
            foot.name(),
            kind.name(),
            r.events
                .iter()
                .map(|e| (e.foot.name(), e.kind.name(), e.time_s))
                .collect::<Vec<_>>()
        );
    }
}

#[test]
fn opensim_subject01() {
    let Some(_) = shared_trials() else { return };
    let r = report(&fixture("opensim-subject01.toml"), None);
    assert!(r.ok, "{:?}", r.errors);
    assert_eq!(
        (r.frames, r.marker_rate_hz, r.markers.len(), r.plates.len()),
        (151, 60.0, 41, 2)
    );
    assert_eq!(r.lab.up.name(), "+Y");
    assert_eq!(r.static_trial.as_ref().unwrap().markers.len(), 49);
    let (l, rt) = (0, 1); // plates sorted by name: 1_ground (left), ground (right)
    assert_eq!(r.plates[rt].name, "ground");
    contacts(
        &r,
        &[
            (rt, Side::Right, 0.0, 0.165),
            (rt, Side::Right, 0.618, 1.410),
            (rt, Side::Right, 1.853, 2.5),
            (l, Side::Left, 0.0, 0.788),
            (l, Side::Left, 1.247, 2.018),
            (l, Side::Left, 2.460, 2.5),
        ],
    );
    let c = r.cycle.unwrap();
    close(c.start_s, 0.618, 0.01, "cycle start");
    close(c.end_s, 1.853, 0.01, "cycle end");
}

#[test]
fn opensim_rajagopal_walk() {
    let Some(_) = shared_trials() else { return };
    let r = report(&fixture("opensim-rajagopal-walk.toml"), None);
    assert!(r.ok, "{:?}", r.errors);
    assert_eq!(
        (r.frames, r.marker_rate_hz, r.markers.len(), r.plates.len()),
        (238, 100.0, 41, 2)
    );
    let st = r.static_trial.as_ref().unwrap();
    assert_eq!((st.frames, st.markers.len()), (287, 47)); // 64 points, 17 of them virtual
    contacts(
        &r,
        &[
            (1, Side::Right, 0.268, 1.024),
            (1, Side::Right, 1.412, 2.168),
            (0, Side::Left, 0.837, 1.590),
        ],
    );
    let c = r.cycle.unwrap();
    close(c.start_s, 0.268, 0.01, "cycle start");
    close(c.end_s, 1.412, 0.01, "cycle end");
}

#[test]
fn c3d_opensim_walking2() {
    let Some(dir) = shared_trials() else { return };
    let r = report(&dir.join("c3d-opensim-walking2/walking2.c3d"), None);
    assert_eq!((r.frames, r.marker_rate_hz), (1249, 250.0));
    assert_eq!(r.markers.len() + r.virtual_points.len(), 44);
    assert!(
        ["LHJC", "RKJC", "RAJC"]
            .iter()
            .all(|v| r.virtual_points.iter().any(|p| p == v))
    );
    assert!(r.plates.iter().all(|p| p.plate_type == 2));
    contacts(&r, &[(0, Side::Right, 2.675, 3.244), (1, Side::Left, 2.251, 2.751)]);
    assert!(r.plates[0].notes.iter().any(|n| n.contains("ORIGIN")));
    // No events in the file: the plates' and the markers' (Zeni) only.
    assert!(r.events.iter().all(|e| e.source != gaitlab::trial::EventSource::File));
}

#[test]
fn c3d_vicon_cgm24() {
    let Some(dir) = shared_trials() else { return };
    let (r, t) = report_and_trial(
        &dir.join("c3d-vicon-cgm24-walking/pyCGM2_lower_limb_CGM24_Walking01.c3d"),
        None,
    );
    assert_eq!((r.frames, r.marker_rate_hz, r.first_frame), (493, 100.0, 63));
    assert_eq!(r.markers.len(), 28, "{:?}", r.markers);
    assert_eq!(r.model_outputs.len(), 71);
    assert_eq!(r.subject.mass_kg, Some(77.625));
    assert_eq!(r.lab.forward.name(), "-Y");
    contacts(&r, &[(0, Side::Left, 2.112, 2.760)]);
    use EventKind::*;
    use Side::*;
    let expected = [
        (Right, HeelStrike, 0.46),
        (Left, ToeOff, 0.57),
        (Left, HeelStrike, 0.97),
        (Right, ToeOff, 1.08),
        (Right, HeelStrike, 1.58),
        (Left, ToeOff, 1.65),
        (Left, HeelStrike, 2.112),
        (Right, ToeOff, 2.16),
        (Right, HeelStrike, 2.71),
        (Left, ToeOff, 2.76),
        (Left, HeelStrike, 3.18),
        (Right, ToeOff, 3.25),
        (Right, HeelStrike, 3.76),
        (Left, ToeOff, 3.80),
        (Left, HeelStrike, 4.22),
        (Right, ToeOff, 4.30),
        (Right, HeelStrike, 4.80),
    ];
    file_events(&t, &expected);
    events(&r, &expected);
    assert_eq!(r.events.len(), 17);
}

#[test]
fn c3d_vicon_pig_3fp() {
    let Some(dir) = shared_trials() else { return };
    let (r, t) = report_and_trial(&dir.join("c3d-vicon-pig-3fp/Vicon_analysis.c3d"), Some(65.5));
    assert_eq!(
        (r.frames, r.marker_rate_hz, r.markers.len(), r.plates.len()),
        (694, 120.0, 19, 3)
    );
    contacts(
        &r,
        &[
            (0, Side::Right, 2.668, 3.292),
            (1, Side::Left, 3.197, 3.826),
            (2, Side::Right, 3.710, 4.324),
        ],
    );
    assert!(
        r.plates.iter().all(|p| p.notes.iter().any(|n| n.contains("N·mm"))),
        "moment-unit quirk not handled"
    );
    assert_eq!(t.file_events.len(), 17);
    assert_eq!(r.events.len(), 17);
    let c = r.cycle.unwrap();
    close(c.start_s, 2.668, 0.01, "cycle start");
    close(c.end_s, 3.710, 0.01, "cycle end");
}

#[test]
fn c3d_vicon_pig_fullbody() {
    let Some(_) = shared_trials() else { return };
    let (r, t) = report_and_trial(&fixture("c3d-vicon-pig-fullbody.toml"), None);
    assert_eq!(
        (r.frames, r.marker_rate_hz, r.first_frame, r.markers.len()),
        (315, 100.0, 148, 35)
    );
    assert_eq!(r.subject.mass_kg, Some(47.5));
    contacts(&r, &[(0, Side::Right, 1.081, 1.675), (1, Side::Left, 1.583, 2.190)]);
    use EventKind::*;
    use Side::*;
    let mut expected: Vec<(Side, EventKind, f64)> = vec![
        (Right, HeelStrike, 0.06),
        (Left, HeelStrike, 0.55),
        (Right, ToeOff, 0.65),
        (Right, HeelStrike, 1.07),
        (Left, ToeOff, 1.18),
        (Left, HeelStrike, 1.58),
        (Right, ToeOff, 1.67),
        (Right, HeelStrike, 2.10),
        (Left, ToeOff, 2.19),
        (Left, HeelStrike, 2.58),
        (Right, ToeOff, 2.70),
        (Right, HeelStrike, 3.12),
    ];
    expected.sort_by(|a, b| a.2.total_cmp(&b.2));
    file_events(&t, &expected);
    assert_eq!(r.static_trial.as_ref().unwrap().frames, 94);
}

#[test]
fn c3d_mac_walk1_type4() {
    let Some(dir) = shared_trials() else { return };
    let (r, t) = report_and_trial(&dir.join("c3d-mac-walk1/Walk1.c3d"), None);
    assert_eq!(
        (r.frames, r.marker_rate_hz, r.markers.len(), r.plates.len()),
        (151, 60.0, 25, 2)
    );
    assert!(r.plates.iter().all(|p| p.plate_type == 4));
    contacts(&r, &[(0, Side::Left, 0.562, 1.283), (1, Side::Right, 1.148, 1.880)]);
    // Peak forces as README (CAL_MATRIX applied): 956 N and 1012 N within 1.5 %.
    close(r.plates[0].contacts[0].peak_n, 956.0, 15.0, "FP1 peak");
    close(r.plates[1].contacts[0].peak_n, 1012.0, 15.0, "FP2 peak");
    use EventKind::*;
    use Side::*;
    // EVENT:CONTEXTS carries the codes (LHS, RTO, ...); LABELS is empty.
    file_events(
        &t,
        &[
            (Left, HeelStrike, 0.5667),
            (Right, ToeOff, 0.7333),
            (Right, HeelStrike, 1.15),
            (Left, ToeOff, 1.30),
            (Left, HeelStrike, 1.75),
            (Right, ToeOff, 1.90),
            (Right, HeelStrike, 2.3167),
            (Left, ToeOff, 2.4667),
        ],
    );
    assert_eq!(r.events.len(), 8);
}

/// The COP lies under the assigned foot's markers in mid-stance, and the vertical impulse of
/// a stance is about body weight × stance time.
#[test]
fn c3d_cop_under_foot_and_vertical_impulse() {
    let Some(dir) = shared_trials() else { return };
    for (path, mass) in [
        (
            dir.join("c3d-vicon-cgm24-walking/pyCGM2_lower_limb_CGM24_Walking01.c3d"),
            77.625,
        ),
        (dir.join("c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d"), 47.5),
        (dir.join("c3d-mac-walk1/Walk1.c3d"), 0.0),
    ] {
        let t = load_trial(&TrialSource::resolve(&path).unwrap(), &LoadOptions::default()).unwrap();
        let p = gaitlab::signal::prepare(&t, &SignalSettings::default(), None).unwrap();
        for c in &p.contacts {
            assert!(
                c.cop_to_foot_m.unwrap() < 0.07,
                "{}: COP {:?} m from the foot markers",
                path.display(),
                c.cop_to_foot_m
            );
            let plate = &t.plates[c.plate];
            let (a, b) = ((c.start_s * plate.rate_hz) as usize, (c.end_s * plate.rate_hz) as usize);
            let impulse: f64 = plate.force[a..b].iter().map(|f| f.y).sum::<f64>() / plate.rate_hz;
            // A foot partly off the plate (flagged) loads it only in part.
            if mass > 0.0 && !c.flags.iter().any(|f| f == "foot_partly_off_plate") {
                let ratio = impulse / (mass * 9.81 * (c.end_s - c.start_s));
                assert!(
                    (0.75..1.1).contains(&ratio),
                    "{}: impulse / (BW × stance) = {ratio}",
                    path.display()
                );
            }
        }
    }
}

#[test]
fn check_cli_json_has_the_contract_keys() {
    let Some(dir) = shared_trials() else { return };
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(["check", "--json"])
        .arg(dir.join("c3d-vicon-pig-3fp/Vicon_analysis.c3d"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in [
        "ok",
        "frames",
        "marker_rate_hz",
        "duration_s",
        "markers",
        "gaps",
        "plates",
        "events",
        "cycle",
        "warnings",
    ] {
        assert!(v.get(k).is_some(), "missing key {k}");
    }
    let c = &v["plates"][0]["contacts"][0];
    assert!(c["foot"].is_string() && c["start_s"].is_number() && c["end_s"].is_number());
    let e = &v["events"][0];
    assert!(e["foot"].is_string() && e["kind"].is_string() && e["time_s"].is_number());
    assert!(v["cycle"]["start_s"].is_number() && v["cycle"]["end_s"].is_number());
    // A static (calibration) trial is recognised as one (issue 12; it used to be reported as
    // a walk without a cycle and exit non-zero).
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(["check", "--json"])
        .arg(dir.join("c3d-vicon-pig-fullbody/PiG_Calibration-FlatFoot-Full.c3d"))
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["static_capture"], true);
    assert!(v["travel_m"].as_f64().unwrap() < 0.05);
    // … and says what it calibrates: the foot offsets (Vicon's own, stored in the walk:
    // 9.33° and 6.64° of plantarflexion) and the measurements it takes.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(["check", "--marker-diameter", "0.016", "--flat-foot"])
        .arg(dir.join("c3d-vicon-pig-fullbody/PiG_Calibration-FlatFoot-Full.c3d"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("static offset r_foot: plantarflexion 9.32°")
            && text.contains("static offset l_foot: plantarflexion 6.64°"),
        "{text}"
    );
    assert!(text.contains("measured inter_asis_m: 199.9 mm"), "{text}");
    // A non-analysable input exits non-zero with the reason: a recording of 5 frames.
    let demo = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/data/demo/demo.trc")).unwrap();
    let lines: Vec<&str> = demo.lines().collect();
    let tmp = std::env::temp_dir().join(format!("gaitlab-short-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let head = lines[2].replacen("136\t44", "5\t44", 1).replacen("1\t136", "1\t5", 1);
    let trc: Vec<&str> = [lines[0], lines[1], head.as_str(), lines[3], lines[4], lines[5]]
        .into_iter()
        .chain(lines[6..11].iter().copied())
        .collect();
    std::fs::write(tmp.join("short.trc"), trc.join("\n") + "\n").unwrap();
    std::fs::write(
        tmp.join("trial.toml"),
        "name = \"short\"\n[markers]\nfile = \"short.trc\"\n",
    )
    .unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(["check", "--json"])
        .arg(tmp.join("trial.toml"))
        .output()
        .unwrap();
    assert!(!out.status.success(), "{}", String::from_utf8_lossy(&out.stdout));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["ok"], false);
    assert!(v["errors"].to_string().contains("too few"), "{}", v["errors"]);
    let _ = std::fs::remove_dir_all(&tmp);
}
