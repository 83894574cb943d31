//! Captures as they come off the capture system, with nothing else given: `check` and `run`
//! agree on every shared trial (one preflight); the body mass estimated from the plates
//! against the stored masses; the marker diameter, leg lengths and widths fitted to the
//! vendor's own joint centres against the values the files store, and gaitlab's joint
//! centres against the vendor's, bare and given. Skipped, saying so, without ../shared.

mod common;

use gaitlab::context::Context;
use gaitlab::pipeline::{Results, Settings};
use gaitlab::trial::manifest::LoadOptions;
use gaitlab::trial::subject::{Key, SubjectSource};
use gaitlab::trial::{Side, Trial, TrialSource};
use std::path::{Path, PathBuf};

fn open(p: &Path) -> gaitlab::error::Result<Trial> {
    gaitlab::session::open(&TrialSource::resolve(p)?, &LoadOptions::default(), None, false)
}

fn settings(t: &Trial) -> Settings {
    let mut s = Settings::for_trial(t).unwrap();
    s.optimization.cost = gaitlab::optim::CostChoice::Sinmf;
    s
}

fn run(t: &Trial) -> gaitlab::error::Result<Results> {
    gaitlab::pipeline::run_in(&Context::silent(), t, &settings(t))
}

/// What `check` promised and what `run` gave, for one trial: None when they agree.
fn disagreement(path: &Path) -> Option<String> {
    let name = path.display().to_string();
    let trial = match open(path) {
        Ok(t) => t,
        // Neither can read it: both say so (check's reader is the same).
        Err(_) => return None,
    };
    let s = settings(&trial);
    let rep = match gaitlab::check::check_in(&Context::silent(), &trial, &s) {
        Ok(r) => r,
        Err(e) => {
            return run(&trial)
                .is_ok()
                .then(|| format!("{name}: check failed ({e}) but run went through"));
        }
    };
    let Some(pre) = rep.preflight.clone() else {
        return Some(format!("{name}: check gave no preflight"));
    };
    let headline = rep.to_text();
    let status = headline
        .lines()
        .find(|l| l.starts_with("status"))
        .unwrap_or("")
        .to_string();
    match run(&trial) {
        Ok(r) => {
            if !pre.kinematics.can {
                return Some(format!("{name}: check said `{status}` but run analysed it"));
            }
            if status.contains("cannot be analysed") {
                return Some(format!("{name}: the headline `{status}` for a trial run analyses"));
            }
            if r.dynamics.is_some() != pre.kinetics.can {
                return Some(format!(
                    "{name}: kinetics promised {} ({:?}), run gave {}",
                    pre.kinetics.can,
                    pre.kinetics.why_not,
                    r.dynamics.is_some()
                ));
            }
            let muscles = !r.optimization.is_empty();
            if muscles != pre.muscles.can {
                return Some(format!(
                    "{name}: muscles promised {}, run gave {}",
                    pre.muscles.can,
                    !r.optimization.is_empty()
                ));
            }
            None
        }
        Err(e) => {
            if pre.kinematics.can {
                return Some(format!("{name}: check said `{status}` but run refused: {e}"));
            }
            if !status.contains("cannot be analysed") {
                return Some(format!("{name}: run refused ({e}) under the headline `{status}`"));
            }
            None
        }
    }
}

#[test]
fn check_and_run_agree_on_every_shared_trial() {
    let Some(shared) = common::shared_trials() else { return };
    let mut all: Vec<PathBuf> = gaitlab::session::discover_trials(std::slice::from_ref(&shared));
    // The OpenSim captures (TRC + MOT) through the fixture manifests that name them.
    for m in ["opensim-subject01.toml", "opensim-rajagopal-walk.toml"] {
        all.push(common::fixture(m));
    }
    assert!(all.len() > 60, "{} trials", all.len());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let found = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(p) = all.get(i) else { break };
                    if let Some(d) = disagreement(p) {
                        found.lock().unwrap().push(d);
                    }
                }
            });
        }
    });
    let found = found.into_inner().unwrap();
    assert!(found.is_empty(), "check and run disagree:\n{}", found.join("\n"));
}

/// The capture without the stored mass: the estimate from the plates against it.
fn mass_estimate(t: &mut Trial) -> (f64, f64, String) {
    let stored = t.subject.mass_kg.expect("a stored mass");
    t.subject.mass_kg = None;
    t.subject.sources.remove("mass_kg");
    let r = run(t).unwrap_or_else(|e| panic!("{}: {e}", t.name));
    let est = r.subject.mass_kg.expect("estimated");
    let src = r
        .subject
        .sources
        .get("mass_kg")
        .map(|s| s.to_string())
        .unwrap_or_default();
    (stored, est, src)
}

#[test]
fn the_mass_from_the_plates_agrees_with_the_stored_masses() {
    let Some(shared) = common::shared_trials() else { return };
    let mut lines = Vec::new();
    let captures: Vec<PathBuf> = vec![
        shared.join("c3d-vicon-cgm24-walking/pyCGM2_lower_limb_CGM24_Walking01.c3d"),
        shared.join("c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d"),
        common::fixture("opensim-subject01.toml"),
        common::fixture("opensim-rajagopal-walk.toml"),
    ];
    for p in captures {
        let mut t = open(&p).unwrap();
        let (stored, est, src) = mass_estimate(&mut t);
        let pct = 100.0 * (est - stored) / stored;
        lines.push(format!(
            "{:<40} stored {stored:7.2} kg  estimated {est:7.2} kg  {pct:+5.1} %  ({src})",
            t.name
        ));
        assert_eq!(src, "estimated:plates_walking_impulse");
        // The impulse over whole strides is the body weight: a few per cent off at most
        // (the strides on the plates are not all the same length).
        assert!(pct.abs() < 6.0, "{}", lines.join("\n"));
    }
    println!("{}", lines.join("\n"));
}

/// What a capture may lack: the marker diameter (Vicon files do not store it), the knee and
/// ankle widths, or all of them with the leg lengths.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Lacks {
    Diameter,
    Widths,
    Everything,
}

fn strip(t: &mut Trial, lacks: Lacks) {
    let a = &mut t.subject.anthropometry;
    let gone: &[&str] = match lacks {
        Lacks::Diameter => {
            a.marker_diameter_m = None;
            &["marker_diameter_m"]
        }
        Lacks::Widths => {
            a.knee_width_m = [None, None];
            a.ankle_width_m = [None, None];
            &["knee_width", "ankle_width"]
        }
        Lacks::Everything => {
            a.leg_length_m = [None, None];
            a.knee_width_m = [None, None];
            a.ankle_width_m = [None, None];
            a.marker_diameter_m = None;
            &["leg_length", "knee_width", "ankle_width", "marker_diameter_m"]
        }
    };
    t.subject.sources.retain(|k, _| !gone.iter().any(|g| k.starts_with(g)));
}

fn centres(r: &Results) -> Vec<(String, f64)> {
    r.vendor_joint_centres
        .iter()
        .map(|a| (a.joint.clone(), a.mean_mm))
        .collect()
}

#[test]
fn measurements_fitted_to_the_vendor_centres_reproduce_the_stored_ones() {
    let Some(shared) = common::shared_trials() else { return };
    // (capture, the marker diameter its maker used: the fixture manifests give it).
    let cases = [
        (
            shared.join("c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d"),
            0.016,
        ),
        (
            shared.join("c3d-vicon-cgm24-walking/pyCGM2_lower_limb_CGM24_Walking01.c3d"),
            0.014,
        ),
    ];
    let mut table = vec![format!(
        "{:<40} {:<22} {:>9} {:>9} {:>8}",
        "capture (lacking)", "value", "given", "fitted", "error"
    )];
    for (path, diameter) in cases {
        let mut given = open(&path).unwrap();
        given.subject.anthropometry.marker_diameter_m = Some(diameter);
        given
            .subject
            .sources
            .insert("marker_diameter_m".into(), SubjectSource::Manifest);
        let rg = run(&given).unwrap();
        for lacks in [Lacks::Diameter, Lacks::Widths, Lacks::Everything] {
            let mut bare = given.clone();
            strip(&mut bare, lacks);
            let rb = run(&bare).unwrap();
            let label = format!("{} ({lacks:?})", given.name);
            let keys: Vec<(Key, f64)> = match lacks {
                Lacks::Diameter => vec![(Key::MarkerDiameter, 1.0e-3)],
                Lacks::Widths => [Side::Right, Side::Left]
                    .iter()
                    .flat_map(|&s| [(Key::KneeWidth(s), 3e-3), (Key::AnkleWidth(s), 3e-3)])
                    .collect(),
                // Leg lengths and the radius together are not told apart by the hips alone: the
                // values are reported, the centres below are what must hold.
                Lacks::Everything => [Side::Right, Side::Left]
                    .iter()
                    .flat_map(|&s| {
                        [
                            (Key::LegLength(s), 1.0),
                            (Key::KneeWidth(s), 1.0),
                            (Key::AnkleWidth(s), 1.0),
                        ]
                    })
                    .chain([(Key::MarkerDiameter, 1.0)])
                    .collect(),
            };
            for (k, tolerance) in keys {
                let (Some(g), Some(f)) = (k.get(&rg.subject), k.get(&rb.subject)) else {
                    continue;
                };
                let src = rb
                    .subject
                    .sources
                    .get(&k.name())
                    .map(|s| s.to_string())
                    .unwrap_or_default();
                table.push(format!(
                    "{label:<40} {:<22} {:>7.1}mm {:>7.1}mm {:>+6.1}mm  {src}",
                    k.name(),
                    g * 1e3,
                    f * 1e3,
                    (f - g) * 1e3
                ));
                assert!(src.starts_with("estimated:") || src == "default", "{}: {src}", k.name());
                assert!((f - g).abs() <= tolerance, "{}", table.join("\n"));
            }
            // gaitlab's centres against the vendor's: bare as near as given.
            let (cg, cb) = (centres(&rg), centres(&rb));
            assert!(!cg.is_empty() && cg.len() == cb.len());
            for ((j, g), (_, b)) in cg.iter().zip(&cb) {
                table.push(format!(
                    "{label:<40} {:<22} {:>7.1}mm {:>7.1}mm {:>+6.1}mm  (to the vendor's centre, mean)",
                    format!("{j} centre"),
                    g,
                    b,
                    b - g
                ));
                assert!(b - g < 5.0, "{}", table.join("\n"));
            }
        }
    }
    println!("{}", table.join("\n"));
}

/// The marker-based estimates (data/subject/estimates.csv: leg length from |ASI − ANK|,
/// widths per leg length), used when a capture stores neither the values nor the vendor's
/// centres, against every shared capture that stores the true values: their errors, and
/// bounds on them (the factors are population means: a subject is off by what makes them
/// differ, which is why each estimate is said and the capture marked `check`).
#[test]
fn the_marker_based_estimates_are_within_their_stated_errors_where_the_values_are_known() {
    let Some(shared) = common::shared_trials() else { return };
    let mut table = Vec::new();
    let mut errors: std::collections::BTreeMap<&str, Vec<f64>> = Default::default();
    for p in gaitlab::session::discover_trials(&[shared]) {
        let Ok(given) = open(&p) else { continue };
        let from_file = |k: &str| {
            given
                .subject
                .sources
                .get(k)
                .is_some_and(|s| *s != SubjectSource::Default && !s.is_assumed())
        };
        if given.protocol.is_none() || !from_file("leg_length_m.right") || !from_file("knee_width_m.right") {
            continue;
        }
        let mut bare = given.clone();
        strip(&mut bare, Lacks::Everything);
        // No vendor centres to fit to: the markers alone.
        bare.markers.virtual_points.clear();
        let mut s = settings(&bare);
        s.optimization.cost = gaitlab::optim::CostChoice::None;
        let Ok(r) = gaitlab::pipeline::run_in(&Context::silent(), &bare, &s) else {
            continue;
        };
        for (what, k) in [
            ("leg length", Key::LegLength(Side::Right)),
            ("leg length", Key::LegLength(Side::Left)),
            ("knee width", Key::KneeWidth(Side::Right)),
            ("knee width", Key::KneeWidth(Side::Left)),
            ("ankle width", Key::AnkleWidth(Side::Right)),
            ("ankle width", Key::AnkleWidth(Side::Left)),
        ] {
            let (Some(truth), Some(est)) = (k.get(&given.subject), k.get(&r.subject)) else {
                continue;
            };
            let src = r
                .subject
                .sources
                .get(&k.name())
                .map(|s| s.to_string())
                .unwrap_or_default();
            assert!(
                src == "estimated:markers" || src == "estimated:leg_length_ratio",
                "{}: {} from {src}",
                given.name,
                k.name()
            );
            let pct = 100.0 * (est - truth) / truth;
            errors.entry(what).or_default().push(pct);
            table.push(format!(
                "{:<34} {:<20} true {:6.1} mm  estimated {:6.1} mm  {pct:+6.1} %",
                given.name,
                k.name(),
                truth * 1e3,
                est * 1e3
            ));
        }
    }
    assert!(
        errors.get("leg length").is_some_and(|e| e.len() >= 4),
        "{}",
        table.join("\n")
    );
    let mut summary = Vec::new();
    for (what, bound) in [("leg length", 6.0), ("knee width", 15.0), ("ankle width", 25.0)] {
        let e = &errors[what];
        let mean_abs = e.iter().map(|x| x.abs()).sum::<f64>() / e.len() as f64;
        let bias = e.iter().sum::<f64>() / e.len() as f64;
        summary.push(format!(
            "{what}: n = {}, mean |error| {mean_abs:.1} %, bias {bias:+.1} %",
            e.len()
        ));
        assert!(
            mean_abs < bound,
            "{what}: {mean_abs:.1} % ≥ {bound} %\n{}",
            table.join("\n")
        );
    }
    println!("{}\n{}", table.join("\n"), summary.join("\n"));
}

/// `--cycle L1` (or `[cycle] side = "left"`) analyses a left stride, and the muscles are the
/// left leg's; a stride the capture does not hold is said and another one taken.
#[test]
fn a_left_stride_is_analysed_with_the_left_legs_muscles() {
    let Some(shared) = common::shared_trials() else { return };
    let t = open(&shared.join("c3d-vicon-cgm24-walking/pyCGM2_lower_limb_CGM24_Walking01.c3d")).unwrap();
    let mut s = settings(&t);
    s.cycle.label = Some(gaitlab::settings::CycleLabel {
        side: gaitlab::settings::CycleSide::Left,
        index: 1,
    });
    let r = gaitlab::pipeline::run_in(&Context::silent(), &t, &s).unwrap();
    let c = r.prepared.cycle.as_ref().unwrap();
    assert_eq!(c.foot, Side::Left);
    let first_left = r.prepared.cycles.iter().find(|c| c.foot == Side::Left).unwrap();
    assert!((c.start_s - first_left.start_s).abs() < 1e-9, "the first left stride");
    let geo = r.muscles.as_ref().unwrap();
    assert!(!geo.set.muscles.is_empty());
    assert!(geo.set.muscles.iter().all(|m| m.key.ends_with("_l")), "left muscles");
    assert!(!r.optimization.is_empty() && r.dynamics.is_some());
    // By side in the manifest's words, through the settings layer.
    let mut layer = gaitlab::settings::Layer::new(gaitlab::settings::Origin::Flag, "");
    layer.set_cycle("left", "").unwrap();
    let e = gaitlab::pipeline::settings_for(&t, &[layer]).unwrap();
    let r = gaitlab::pipeline::run_in(&Context::silent(), &t, &e.settings).unwrap();
    assert_eq!(r.prepared.cycle.as_ref().unwrap().foot, Side::Left);
    // L9 is not there: said, and a stride chosen freely.
    s.cycle.label = Some(gaitlab::settings::CycleLabel {
        side: gaitlab::settings::CycleSide::Left,
        index: 9,
    });
    let r = gaitlab::pipeline::run_in(&Context::silent(), &t, &s).unwrap();
    assert!(
        r.warnings.iter().any(|w| w.message.contains("L9")),
        "{:?}",
        r.warning_messages()
    );
}

/// A manifest's protocol file resolves beside the manifest, wherever the command runs.
#[test]
fn a_protocol_file_named_in_a_manifest_resolves_beside_it() {
    let Some(shared) = common::shared_trials() else { return };
    let dir = std::env::temp_dir().join(format!("gaitlab-protocol-beside-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("protocols")).unwrap();
    let protocol =
        std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/protocols/pig-fullbody.toml"))
            .unwrap();
    std::fs::write(dir.join("protocols/our-pig.toml"), protocol).unwrap();
    let capture = shared.join("c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d");
    let manifest = dir.join("walk.toml");
    std::fs::write(
        &manifest,
        format!(
            "name = \"walk\"\n[subject]\nmarker_diameter_m = 0.016\n[markers]\nfile = {:?}\nprotocol = \"protocols/our-pig.toml\"\n[forces]\nfile = {:?}\n",
            capture.display().to_string(),
            capture.display().to_string()
        ),
    )
    .unwrap();
    let t = open(&manifest).unwrap();
    let named = PathBuf::from(t.protocol.clone().unwrap());
    assert!(named.is_absolute() && named.starts_with(&dir), "{}", named.display());
    assert!(t.input_files().iter().any(|p| p.ends_with("protocols/our-pig.toml")));
    let r = run(&t).unwrap();
    assert!(r.dynamics.is_some());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A static is paired by what it holds: the walk's markers, still, the walk's subject; one of
/// another subject (where both files name one) is refused with the reason.
#[test]
fn a_static_is_paired_by_content_and_one_of_another_subject_is_refused() {
    let Some(shared) = common::shared_trials() else { return };
    let folder = shared.join("c3d-vicon-pig-fullbody");
    let walk = open(&folder.join("PiG_Motion-FlatFoot-Full.c3d")).unwrap();
    let paired = walk.static_markers.as_ref().expect("paired");
    assert!(paired.path.ends_with("PiG_Calibration-FlatFoot-Full.c3d"));
    assert!(
        walk.warnings
            .iter()
            .any(|w| w.contains("static trial found beside the capture")),
        "{:?}",
        walk.warnings
    );
    let tables = gaitlab::model::ModelTables::process().unwrap();
    let p = gaitlab::protocol::Protocol::load(walk.protocol.as_deref().unwrap(), &tables).unwrap();
    let cal = folder.join("PiG_Calibration-FlatFoot-Full.c3d");
    assert_eq!(gaitlab::session::static_verdict(&walk, Some(&p), &cal), Ok(()));
    // The walk itself moves: not a static.
    let own = folder.join("PiG_Motion-FlatFoot-Full.c3d");
    let e = gaitlab::session::static_verdict(&walk, Some(&p), &own).unwrap_err();
    assert!(e.contains("moves"), "{e}");
    // Another subject's static.
    let summary = gaitlab::trial::probe::summary(&cal, None).unwrap();
    if summary.subjects.is_empty() {
        eprintln!("the calibration names no subject: the subject check is not exercised here");
        return;
    }
    let mut other = walk.clone();
    other.subject_names = vec!["Somebody Else".into()];
    let e = gaitlab::session::static_verdict(&other, Some(&p), &cal).unwrap_err();
    assert!(e.contains("another subject") && e.contains("Somebody Else"), "{e}");
}
