//! Capture QA against a corruption corpus built from the shared trials (issue 13): each fault
//! is put into a clean capture in memory, and the finding must have the right kind, channel
//! and frame range (± 2 frames), and the run must complete with the fault repaired or the
//! frames excluded. Skips when ../shared is absent.

mod common;

use common::{fixture, shared_trials};
use gaitlab::context::Context;
use gaitlab::math::Vec3;
use gaitlab::pipeline::{Results, Settings};
use gaitlab::signal::qa::{Finding, FindingKind, Severity};
use gaitlab::trial::{Trial, TrialSource, load_trial};

fn trial(name: &str) -> Option<Trial> {
    shared_trials()?;
    Some(load_trial(&TrialSource::resolve(&fixture(name)).unwrap(), &Default::default()).unwrap())
}

/// The CGM2.4 walk through the cluster protocol (thigh and tibia clusters of four).
fn cgm2_trial() -> Option<Trial> {
    let mut t = trial("c3d-vicon-cgm24-walking.toml")?;
    t.protocol = Some("cgm2".into());
    Some(t)
}

fn run(t: &Trial) -> Results {
    let mut s = Settings::for_trial(t).unwrap();
    s.optimization.cost = gaitlab::optim::CostChoice::None;
    gaitlab::pipeline::run_in(&Context::silent(), t, &s).expect("the run completes")
}

fn marker<'a>(t: &'a mut Trial, name: &str) -> &'a mut Vec<Vec3> {
    &mut t.markers.markers.iter_mut().find(|m| m.name == name).unwrap().positions
}

/// The finding of `kind` on `channel` (substring), checked to cover frames a..=b ± 2.
fn expect(r: &Results, kind: FindingKind, channel: &str, a: usize, b: usize) -> Finding {
    let rate = r.prepared.rate_hz;
    let f =
        r.qa.iter()
            .find(|f| f.kind == kind && f.channel.contains(channel))
            .unwrap_or_else(|| panic!("no {kind:?} on {channel}: {:#?}", r.qa))
            .clone();
    let (fa, fb) = ((f.start_s * rate).round() as i64, (f.end_s * rate).round() as i64);
    assert!(
        (fa - a as i64).abs() <= 2 && (fb - b as i64).abs() <= 2,
        "{kind:?} {channel}: frames {fa}–{fb}, expected {a}–{b}"
    );
    f
}

fn cycle_mid(t: &Trial) -> usize {
    let r = run(t);
    let f = &r.motion.as_ref().unwrap().frames;
    f[f.len() / 2]
}

#[test]
fn a_one_kilometre_spike_is_removed_and_the_run_completes() {
    let Some(mut t) = trial("opensim-subject01.toml") else {
        return;
    };
    let k = cycle_mid(&t);
    marker(&mut t, "R.Shank.Front")[k].x += 1000.0;
    let r = run(&t);
    let f = expect(&r, FindingKind::Spike, "R.Shank.Front", k, k);
    assert_eq!(f.severity, Severity::Warn);
    assert!(f.action.contains("refilled"), "{}", f.action);
    // A realistic one too: 30 mm for two frames.
    let Some(mut t) = trial("opensim-subject01.toml") else {
        return;
    };
    for d in 0..2 {
        marker(&mut t, "L.Thigh.Front")[k + d].y += 0.03;
    }
    let r = run(&t);
    expect(&r, FindingKind::Spike, "L.Thigh.Front", k, k + 1);
}

#[test]
fn a_swap_of_two_cluster_markers_is_undone() {
    let Some(mut t) = cgm2_trial() else { return };
    let k = cycle_mid(&t);
    let (a, b) = (k - 10, k + 9);
    let (p, q) = (marker(&mut t, "RTHAP").clone(), marker(&mut t, "RTHAD").clone());
    marker(&mut t, "RTHAP")[a..=b].copy_from_slice(&q[a..=b]);
    marker(&mut t, "RTHAD")[a..=b].copy_from_slice(&p[a..=b]);
    let r = run(&t);
    let f = expect(&r, FindingKind::Swap, "RTHA", a, b);
    assert!(
        f.channel.contains("RTHAP") && f.channel.contains("RTHAD"),
        "{}",
        f.channel
    );
    // Undone: the filtered marker is back on its own path.
    let m = r.prepared.marker("RTHAP").unwrap();
    assert!((m.filtered[k] - p[k]).norm() < 0.01);
}

#[test]
fn a_left_right_swap_is_undone() {
    let Some(mut t) = cgm2_trial() else { return };
    let k = cycle_mid(&t);
    let (a, b) = (k - 10, k + 9);
    let (p, q) = (marker(&mut t, "RKNE").clone(), marker(&mut t, "LKNE").clone());
    marker(&mut t, "RKNE")[a..=b].copy_from_slice(&q[a..=b]);
    marker(&mut t, "LKNE")[a..=b].copy_from_slice(&p[a..=b]);
    let r = run(&t);
    let f = expect(&r, FindingKind::Swap, "KNE", a, b);
    assert!(
        f.channel.contains("RKNE") && f.channel.contains("LKNE"),
        "{}",
        f.channel
    );
}

/// A 15-frame dropout of a thigh-cluster marker (longer than the spline fills): refilled
/// rigidly from the cluster, so the knee centre it carries has no jump larger than its
/// frame-to-frame motion around the gap.
#[test]
fn a_cluster_dropout_is_refilled_without_a_jump_in_the_landmark() {
    let Some(clean) = cgm2_trial() else { return };
    let k = cycle_mid(&clean);
    let mut t = clean.clone();
    let (a, b) = (k - 7, k + 7);
    for i in a..=b {
        marker(&mut t, "RTHAP")[i] = Vec3::from_element(f64::NAN);
    }
    let r = run(&t);
    let f = expect(&r, FindingKind::GapFilled, "RTHAP", a, b);
    assert!(f.action.contains("rigidly"), "{}", f.action);
    let kjc = r.measured.as_ref().unwrap().point("R_KJC").unwrap();
    let step = |i: usize| (kjc[i + 1] - kjc[i]).norm();
    let around = (a - 10..a - 1).chain(b + 1..b + 10).map(step).fold(0.0, f64::max);
    let inside = (a - 1..=b).map(step).fold(0.0, f64::max);
    assert!(
        inside <= 1.5 * around,
        "largest step in the gap {inside} m, around it {around} m"
    );
}

#[test]
fn force_faults_are_found_and_repaired() {
    let Some(clean) = trial("opensim-subject01.toml") else {
        return;
    };
    // Offset: 40 N on one plate's vertical force, throughout.
    let mut t = clean.clone();
    for f in t.plates[0].force.iter_mut() {
        f.y += 40.0;
    }
    let r = run(&t);
    let f =
        r.qa.iter()
            .find(|f| f.kind == FindingKind::ForceOffset)
            .expect("offset found");
    assert!(f.detail.contains("40.0 N"), "{}", f.detail);
    let clean_run = run(&clean);
    let (fo, fc) = (&r.prepared.feet, &clean_run.prepared.feet);
    let worst = (0..fo[0].force.len())
        .map(|k| (fo[0].force[k] - fc[0].force[k]).norm())
        .fold(0.0, f64::max);
    assert!(
        worst < 1.0,
        "after the baseline is removed the foot load is the clean one ({worst} N)"
    );
    // Drift: 0 N at the start rising to 30 N at the end.
    let mut t = clean.clone();
    let n = t.plates[1].samples() as f64;
    for (k, f) in t.plates[1].force.iter_mut().enumerate() {
        f.y += 30.0 * k as f64 / n;
    }
    let r = run(&t);
    let f = r.qa.iter().find(|f| f.detail.contains("drift")).unwrap_or_else(|| {
        panic!(
            "drift found: {:#?}",
            r.qa.iter().filter(|f| f.severity != Severity::Info).collect::<Vec<_>>()
        )
    });
    assert_eq!(
        (f.kind, f.channel.as_str()),
        (FindingKind::ForceOffset, t.plates[1].name.as_str())
    );
    // NaN samples in a stance: interpolated, the run completes with finite forces.
    let mut t = clean.clone();
    let p = &mut t.plates[0];
    let peak = (0..p.samples())
        .max_by(|&a, &b| p.force[a].y.total_cmp(&p.force[b].y))
        .unwrap();
    for k in peak..peak + 5 {
        p.force[k] = Vec3::from_element(f64::NAN);
    }
    let r = run(&t);
    assert!(
        !r.qa.iter().any(|f| f.detail.contains("drift")),
        "a stance of NaN is no drift"
    );
    let f = r.qa.iter().find(|f| f.kind == FindingKind::Nan).expect("NaN found");
    assert!(f.detail.contains("5 NaN/inf sample(s)"), "{}", f.detail);
    let frame = 1.0 / r.prepared.rate_hz;
    let (p0, pr) = (t.plates[0].start_time_s, t.plates[0].rate_hz);
    assert!(
        (f.start_s - (p0 + peak as f64 / pr)).abs() <= 2.0 * frame
            && (f.end_s - (p0 + (peak + 4) as f64 / pr)).abs() <= 2.0 * frame,
        "{f:?}"
    );
    assert!(
        r.prepared
            .feet
            .iter()
            .all(|l| l.force.iter().all(|v| v.iter().all(|x| x.is_finite())))
    );
    // Clipping: the vertical force flat at 85 % of its peak.
    let mut t = clean.clone();
    let p = &mut t.plates[1];
    let top = p.force.iter().map(|f| f.y).fold(0.0, f64::max) * 0.85;
    let clipped: Vec<usize> = (0..p.samples()).filter(|&k| p.force[k].y > top).collect();
    for &k in &clipped {
        p.force[k].y = top;
    }
    let r = run(&t);
    let f =
        r.qa.iter()
            .find(|f| f.kind == FindingKind::Clipping)
            .expect("clipping found");
    assert_eq!(f.severity, Severity::Error);
    let (p0, pr) = (t.plates[1].start_time_s, t.plates[1].rate_hz);
    let first_run_end = clipped
        .windows(2)
        .position(|w| w[1] != w[0] + 1)
        .map_or(clipped[clipped.len() - 1], |i| clipped[i]);
    let frame = 1.0 / r.prepared.rate_hz;
    assert!(
        (f.start_s - (p0 + clipped[0] as f64 / pr)).abs() <= 2.0 * frame
            && (f.end_s - (p0 + first_run_end as f64 / pr)).abs() <= 2.0 * frame,
        "{f:?} against samples {}…{first_run_end}",
        clipped[0]
    );
    assert!(
        f.channel.contains(&t.plates[1].name) && f.channel.contains("Fy"),
        "{}",
        f.channel
    );
}

#[test]
fn a_body_mass_twenty_percent_off_is_flagged() {
    let Some(mut t) = trial("opensim-subject01.toml") else {
        return;
    };
    let m = t.subject.mass_kg.unwrap();
    assert!(
        !run(&t).qa.iter().any(|f| f.kind == FindingKind::MassMismatch),
        "the true mass passes"
    );
    t.subject.mass_kg = Some(m * 1.2);
    let r = run(&t);
    let f =
        r.qa.iter()
            .find(|f| f.kind == FindingKind::MassMismatch)
            .expect("mass flagged");
    assert_eq!(f.severity, Severity::Error);
    assert!(f.detail.contains(&format!("{:.1} kg", m * 1.2)), "{}", f.detail);
    // The base residual beyond OpenSim's thresholds names the mass as its likely cause.
    let res =
        r.qa.iter()
            .find(|f| f.kind == FindingKind::ResidualForce && f.action.contains("body-mass"))
            .unwrap_or_else(|| panic!("no residual finding blaming the mass: {:#?}", r.qa));
    assert_eq!(res.severity, Severity::Warn);
}

/// False alarms are a defect too: the clean shared trials raise no error.
#[test]
fn clean_trials_raise_no_error() {
    for name in [
        "opensim-subject01.toml",
        "opensim-rajagopal-walk.toml",
        "c3d-vicon-pig-fullbody-lower.toml",
        "c3d-vicon-cgm24-walking.toml",
    ] {
        let Some(t) = trial(name) else { return };
        let r = run(&t);
        let errors: Vec<&Finding> = r.qa.iter().filter(|f| f.severity == Severity::Error).collect();
        assert!(errors.is_empty(), "{name}: {errors:#?}");
        let swaps: Vec<&Finding> = r.qa.iter().filter(|f| f.kind == FindingKind::Swap).collect();
        assert!(
            swaps.is_empty(),
            "{name}: no marker swapped in a clean capture: {swaps:#?}"
        );
        assert!(
            r.motion.as_ref().unwrap().excluded.is_empty(),
            "{name}: no frame excluded"
        );
    }
}

/// The TUI's QA view: the finding's marker, as recorded and repaired, zoomed to it.
#[test]
fn the_qa_view_zooms_to_the_finding() {
    let Some(mut t) = trial("opensim-subject01.toml") else {
        return;
    };
    let k = cycle_mid(&t);
    marker(&mut t, "R.Shank.Front")[k].x += 1000.0;
    let r = run(&t);
    let i = r.qa.iter().position(|f| f.kind == FindingKind::Spike).unwrap();
    let fig = gaitlab::plot::qa_finding(&r, i);
    assert!(
        fig.title.contains("R.Shank.Front") && fig.panels.len() == 3,
        "{}",
        fig.title
    );
    let ts = k as f64 / r.prepared.rate_hz;
    for p in &fig.panels {
        for s in &p.series {
            assert!(s.points.iter().all(|(x, _)| (x - ts).abs() <= 0.31), "zoomed to ±0.3 s");
        }
    }
    // The recorded spike's departure from the repaired path is in the plot (1 km), and
    // elsewhere the two agree.
    let x = &fig.panels[0].series[0];
    assert!(x.points.iter().any(|(_, y)| y.abs() > 1e5));
    assert!(x.points.iter().filter(|(_, y)| y.abs() < 5.0).count() > x.points.len() / 2);
    // A small spike (40 mm) is shown at its own size: the axis spans tens of millimetres,
    // not the metre the marker walks in the window.
    let Some(mut t) = trial("opensim-subject01.toml") else {
        return;
    };
    marker(&mut t, "R.Shank.Front")[k].y += 0.04;
    let r = run(&t);
    let i =
        r.qa.iter()
            .position(|f| f.kind == FindingKind::Spike && f.channel.starts_with("R.Shank.Front"))
            .unwrap_or_else(|| {
                panic!(
                    "the 40 mm spike found: {:?}",
                    r.qa.iter().map(|f| (&f.kind, &f.channel)).collect::<Vec<_>>()
                )
            });
    let fig = gaitlab::plot::qa_finding(&r, i);
    let ((_, _), (y0, y1)) = fig.panels[1].bounds();
    assert!(y1 - y0 < 60.0 && y1 > 15.0, "Y axis {y0}..{y1} mm");
}

/// The plates shifted 0.15 s late against the cameras, and a plate outline in the wrong
/// place: the lag and the centre of pressure outside the plate are reported.
#[test]
fn a_synchronisation_lag_and_a_misplaced_plate_are_found() {
    let Some(clean) = trial("c3d-vicon-pig-fullbody-lower.toml") else {
        return;
    };
    let mut t = clean.clone();
    for p in t.plates.iter_mut() {
        p.start_time_s += 0.15;
    }
    let r = run(&t);
    let f =
        r.qa.iter()
            .find(|f| f.kind == FindingKind::EventLag)
            .expect("lag found");
    assert!(f.detail.contains("lag"), "{}", f.detail);
    assert!(
        !run(&clean).qa.iter().any(|f| f.kind == FindingKind::EventLag),
        "no lag on the clean capture"
    );
    let mut t = clean.clone();
    let c = t.plates[0].corners.as_mut().expect("C3D plates have corners");
    for v in c.iter_mut() {
        v.x += 0.45;
    }
    let r = run(&t);
    let f =
        r.qa.iter()
            .find(|f| f.kind == FindingKind::CopOutside)
            .expect("COP outside found");
    assert_eq!(f.channel, t.plates[0].name);
}

/// Rajagopal's walk: the left foot is on the ground without force data at 0.26–0.43 s and
/// the base residual reaches about 1.2 body weights. QA flags it against OpenSim's
/// thresholds with that cause, and the left leg's moments, powers and the muscle forces
/// crossing it are masked there — empty cells in the tables, gaps in the figures — while
/// the right leg keeps its values.
#[test]
fn residuals_beyond_the_guidelines_are_flagged_and_unphysical_kinetics_masked() {
    let Some(t) = trial("opensim-rajagopal-walk.toml") else {
        return;
    };
    let r = run(&t);
    let f =
        r.qa.iter()
            .find(|f| f.kind == FindingKind::ResidualForce && f.action.contains("off the plates"))
            .unwrap_or_else(|| panic!("{:#?}", r.qa));
    assert_eq!(f.severity, Severity::Warn);
    assert!(f.start_s < 0.3 && f.end_s > 0.4, "{f:?}");
    let m = r.motion.as_ref().unwrap();
    let tables = &m.calibrated.model.tables;
    let (lk, rk) = (tables.named.l_knee, tables.named.r_knee);
    let inside: Vec<usize> = (0..m.times.len())
        .filter(|&n| (0.3..=0.4).contains(&m.times[n]))
        .collect();
    assert!(!inside.is_empty());
    for &n in &inside {
        assert!(
            r.kinetics_mask.joint(n, lk) && !r.kinetics_mask.joint(n, rk),
            "frame {n}"
        );
    }
    let outside = (0..m.times.len()).find(|&n| m.times[n] > 0.8).unwrap();
    assert!(!r.kinetics_mask.joint(outside, lk));
    // The tables: empty left-knee cells there, numbers on the right.
    let dir = std::env::temp_dir().join(format!("gaitlab-mask-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    gaitlab::export::tables::write_dynamics(&dir, &r).unwrap();
    let text = std::fs::read_to_string(dir.join("joint_moments.csv")).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("{name}: {header:?}"))
    };
    let (l, rr) = (col("knee_l_sagittal"), col("knee_r_sagittal"));
    let rows: Vec<Vec<String>> = lines.map(|l| l.split(',').map(str::to_string).collect()).collect();
    for &n in &inside {
        assert!(
            rows[n][l].is_empty() && !rows[n][rr].is_empty(),
            "row {n}: {:?}",
            rows[n]
        );
    }
    assert!(!rows[outside][l].is_empty());
    // The figure: a gap in the left knee's line.
    let fig = gaitlab::plot::joint_moments(&r);
    let knee = fig
        .panels
        .iter()
        .find(|p| p.title.to_lowercase().contains("knee") && p.title.contains("sagittal"))
        .unwrap_or_else(|| panic!("{:?}", fig.panels.iter().map(|p| &p.title).collect::<Vec<_>>()));
    let left = knee
        .series
        .iter()
        .find(|s| s.label.to_lowercase().starts_with("left"))
        .unwrap_or_else(|| panic!("{:?}", knee.series.iter().map(|s| &s.label).collect::<Vec<_>>()));
    let at = |x: f64| left.points.iter().find(|p| (p.0 - x).abs() < 1e-9).map(|p| p.1);
    assert!(at(m.cycle_pct[inside[0]]).is_none_or(f64::is_nan));
}

/// A frame whose constraint solve fails does not stop the run: allowed a single Newton
/// step, frames that need more are solved again from the drivers' pose (with four times the
/// iterations) and reported; the run completes with every frame accounted for.
#[test]
fn a_frame_that_fails_to_solve_is_solved_again_and_reported() {
    let Some(t) = trial("opensim-subject01.toml") else {
        return;
    };
    let mut s = Settings::for_trial(&t).unwrap();
    s.optimization.cost = gaitlab::optim::CostChoice::None;
    s.kinematics.max_iterations = 1;
    let r = gaitlab::pipeline::run_in(&Context::silent(), &t, &s).expect("the run completes");
    let m = r.motion.as_ref().unwrap();
    assert!(!m.excluded.is_empty(), "some frames needed a second solve");
    for e in &m.excluded {
        assert!(
            m.frames.contains(&e.frame) && e.reason.contains("drivers' pose"),
            "{e:?}"
        );
    }
    assert_eq!(m.solutions.len(), m.frames.len());
    let out = std::env::temp_dir().join(format!("gaitlab-excluded-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    gaitlab::export::tables::write_report(&out, &t, &r, &gaitlab::settings::Effective::defaults()).unwrap();
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["frames_excluded"].as_array().unwrap().len(), m.excluded.len());
    let _ = std::fs::remove_dir_all(&out);
}

/// A marker that steps 5 cm and stays (a relabel): reported as a jump, and the filter runs on
/// each side of it instead of smearing the step over the cut-off's time scale.
#[test]
fn the_filter_does_not_run_across_a_jump() {
    let Some(mut t) = trial("opensim-subject01.toml") else {
        return;
    };
    let k = t.markers.frames / 2;
    for p in marker(&mut t, "R.Toe.Tip")[k..].iter_mut() {
        p.z += 0.05;
    }
    let s = Settings::for_trial(&t).unwrap();
    let p = gaitlab::signal::prepare(&t, &s.signal, None).unwrap();
    let f = p.qa.iter().find(|f| f.kind == FindingKind::Jump).expect("jump found");
    assert_eq!(f.channel, "R.Toe.Tip");
    assert!(((f.start_s * p.rate_hz).round() as i64 - k as i64).abs() <= 2);
    let m = p.marker("R.Toe.Tip").unwrap();
    for i in [k - 2, k - 1, k, k + 1] {
        let d = (m.filtered[i] - m.raw[i]).norm();
        assert!(d < 0.01, "frame {i}: filtered {d} m from the recorded track");
    }
}

/// NaN samples in a force file that is not a C3D (an OpenSim .mot): repaired, and said — a
/// finding over the frames, severity by length — not set to zero as if the plate were unloaded.
#[test]
fn nan_samples_in_a_mot_are_findings_not_silent_zeros() {
    let Some(shared) = shared_trials() else { return };
    let Some(t) = trial("opensim-subject01.toml") else {
        return;
    };
    let clean = run(&t);
    let m = clean.motion.as_ref().unwrap();
    let t_mid = m.times[m.times.len() / 2];
    let src = shared.join("opensim-subject01");
    let text = std::fs::read_to_string(src.join("subject01_walk1_grf.mot")).unwrap();
    // 12 rows (20 ms at 600 Hz) from the middle of the analysed cycle: every column NaN.
    let mut hit = Vec::new();
    let lines: Vec<String> = text
        .lines()
        .map(|l| {
            let mut cells: Vec<&str> = l.split('\t').collect();
            match cells[0].trim().parse::<f64>() {
                Ok(time) if time >= t_mid && hit.len() < 12 && cells.len() > 10 => {
                    hit.push(time);
                    for c in cells.iter_mut().skip(1) {
                        *c = "nan";
                    }
                    cells.join("\t")
                }
                _ => l.to_string(),
            }
        })
        .collect();
    assert_eq!(hit.len(), 12);
    let dir = std::env::temp_dir().join(format!("gaitlab-qa-nan-mot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("grf.mot"), lines.join("\n") + "\n").unwrap();
    let manifest = format!(
        "name = \"subject01_nan\"\n[subject]\nmass_kg = 72.6\nheight_m = 1.8034\n[markers]\nfile = {:?}\nprotocol = \"opensim-gait2354\"\nstatic = {:?}\n[forces]\nfile = \"grf.mot\"\n",
        src.join("subject01_walk1.trc").display().to_string(),
        src.join("subject01_static.trc").display().to_string()
    );
    std::fs::write(dir.join("trial.toml"), manifest).unwrap();
    let t = load_trial(
        &TrialSource::resolve(&dir.join("trial.toml")).unwrap(),
        &Default::default(),
    )
    .unwrap();
    let r = run(&t);
    let nan: Vec<&Finding> = r.qa.iter().filter(|f| f.kind == FindingKind::Nan).collect();
    let loaded = nan
        .iter()
        .find(|f| f.severity != Severity::Info)
        .unwrap_or_else(|| panic!("a finding for the NaN run in the stance: {nan:#?}"));
    assert!(loaded.action.contains("interpolated"), "{}", loaded.action);
    assert!(
        (loaded.start_s - hit[0]).abs() < 0.01 && (loaded.end_s - hit[11]).abs() < 0.01,
        "{loaded:?} vs {}–{}",
        hit[0],
        hit[11]
    );
    assert!(loaded.detail.contains("12 NaN"), "{}", loaded.detail);
}

/// A subject who stands still at the end of the record: the markers' (Zeni) events need the
/// feet to travel, so none fall in the standing part; the walk's own strikes stay.
#[test]
fn standing_still_at_the_end_makes_no_kinematic_heel_strikes() {
    let Some(mut t) = trial("opensim-subject01.toml") else {
        return;
    };
    let walk = run(&t);
    let walk_strikes = walk
        .prepared
        .events
        .iter()
        .filter(|e| e.kind == gaitlab::trial::EventKind::HeelStrike)
        .count();
    let (n, rate) = (t.markers.frames, t.markers.rate_hz);
    let extra = (3.0 * rate) as usize;
    for m in t.markers.markers.iter_mut() {
        let last = *m.positions.last().unwrap();
        for k in 0..extra {
            // 2 mm of postural sway at 0.7 Hz.
            let sway = 0.002 * (2.0 * std::f64::consts::PI * 0.7 * k as f64 / rate).sin();
            m.positions.push(last + Vec3::new(sway, 0.0, 0.5 * sway));
        }
    }
    t.markers.frames = n + extra;
    let r = run(&t);
    let end_s = (n - 1) as f64 / rate;
    let late: Vec<_> = r
        .prepared
        .events
        .iter()
        .filter(|e| e.source == gaitlab::trial::EventSource::Kinematic && e.time_s > end_s + 0.2)
        .collect();
    assert!(late.is_empty(), "events while standing: {late:#?}");
    let strikes = r
        .prepared
        .events
        .iter()
        .filter(|e| e.kind == gaitlab::trial::EventKind::HeelStrike)
        .count();
    assert_eq!(strikes, walk_strikes, "the walk's strikes are kept");
}

/// Two markers of subject01's three-marker thigh cluster exchanged for 20 frames: the
/// cluster's distances barely change (a reflection), so the swap is found by the exchange in
/// time and undone, not left as two jumps.
#[test]
fn a_swap_inside_a_three_marker_cluster_is_undone() {
    let Some(mut t) = trial("opensim-subject01.toml") else {
        return;
    };
    let k = cycle_mid(&t);
    let (a, b) = (k - 10, k + 9);
    let (p, q) = (
        marker(&mut t, "R.Thigh.Front").clone(),
        marker(&mut t, "R.Thigh.Rear").clone(),
    );
    marker(&mut t, "R.Thigh.Front")[a..=b].copy_from_slice(&q[a..=b]);
    marker(&mut t, "R.Thigh.Rear")[a..=b].copy_from_slice(&p[a..=b]);
    let r = run(&t);
    let f = expect(&r, FindingKind::Swap, "R.Thigh", a, b);
    assert!(
        f.channel.contains("R.Thigh.Front") && f.channel.contains("R.Thigh.Rear"),
        "{}",
        f.channel
    );
    assert!(
        !r.qa
            .iter()
            .any(|f| f.kind == FindingKind::Jump && f.channel.starts_with("R.Thigh")),
        "{:#?}",
        r.qa
    );
    let m = r.prepared.marker("R.Thigh.Front").unwrap();
    assert!((m.filtered[k] - p[k]).norm() < 0.01);
}

/// The Vicon full-body walk with FORCE_PLATFORM:ZERO set to frames 1–10 (plate 1 unloaded
/// there) and ANALOG:OFFSET of plate 1's vertical channel raised by 150: a constant offset
/// over the whole record, the ZERO window's mean equal to the plate's level between steps.
/// It is removed as an offset (not kept as a "load"): the forces come out as in the clean
/// file and QA raises no clipping at the offset level.
#[test]
fn a_constant_offset_in_the_zero_window_is_removed_not_taken_for_a_load() {
    let Some(clean) = trial("c3d-vicon-pig-fullbody-lower.toml") else {
        return;
    };
    let src = shared_trials()
        .unwrap()
        .join("c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d");
    let orig = std::fs::read(&src).unwrap();
    let data_at = |b: &[u8], g: &str, n: &str| {
        let op = common::param_offset(b, g, n).unwrap_or_else(|| panic!("{g}:{n}"));
        op + 4 + b[op + 3] as usize
    };
    let set_i16 = |b: &mut Vec<u8>, at: usize, v: i16| b[at..at + 2].copy_from_slice(&v.to_le_bytes());
    let dir = std::env::temp_dir().join(format!("gaitlab-zero-offset-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let read_plates = |b: &[u8], name: &str| {
        let p = dir.join(name);
        std::fs::write(&p, b).unwrap();
        load_trial(&TrialSource::resolve(&p).unwrap(), &Default::default())
            .unwrap()
            .plates
    };
    let mut zeroed = orig.clone();
    let z = data_at(&zeroed, "FORCE_PLATFORM", "ZERO");
    set_i16(&mut zeroed, z, 1);
    set_i16(&mut zeroed, z + 2, 10);
    let mut offset = zeroed.clone();
    // FORCE_PLATFORM:CHANNEL of plate 1 is 1–6 (Fx Fy Fz Mx My Mz): Fz is analog channel 3.
    let o = data_at(&offset, "ANALOG", "OFFSET");
    set_i16(&mut offset, o + 2 * 2, 150);
    let with_window = read_plates(&zeroed, "window.c3d");
    let with_offset = read_plates(&offset, "offset.c3d");
    let _ = std::fs::remove_dir_all(&dir);
    let peak = |p: &gaitlab::trial::ForcePlate| p.force.iter().map(|f| f.y).fold(f64::NEG_INFINITY, f64::max);
    // The window alone changes nothing (plate 1 is unloaded there), and the offset is undone.
    let p0 = peak(&clean.plates[0]);
    assert!(
        (peak(&with_window[0]) - p0).abs() < 2.0,
        "{} vs {p0}",
        peak(&with_window[0])
    );
    assert!(
        (peak(&with_offset[0]) - p0).abs() < 2.0,
        "peak {:.1} N with the offset, {p0:.1} N clean; notes {:?}",
        peak(&with_offset[0]),
        with_offset[0].notes
    );
    assert!(
        with_offset[0].notes.iter().any(|n| n.contains("constant offset")),
        "{:?}",
        with_offset[0].notes
    );
    let mut t = clean.clone();
    t.plates = with_offset;
    let r = run(&t);
    let clipping: Vec<&Finding> = r.qa.iter().filter(|f| f.kind == FindingKind::Clipping).collect();
    assert!(clipping.is_empty(), "{clipping:#?}");
}

/// A marker jump inside the analysed cycle: every joint's kinetics masked over ± 20 ms
/// around it (the accelerations step there), the frames away from it kept.
#[test]
fn kinetics_at_a_marker_jump_are_masked() {
    let Some(mut t) = trial("opensim-subject01.toml") else {
        return;
    };
    let k = cycle_mid(&t);
    for p in marker(&mut t, "R.Toe.Tip")[k..].iter_mut() {
        p.z += 0.05;
    }
    let r = run(&t);
    let m = r.motion.as_ref().unwrap();
    let n = m.frames.iter().position(|&f| f == k).unwrap();
    let hip = m.calibrated.model.tables.named.l_hip;
    assert!(r.kinetics_mask.joint(n, hip), "{:?}", r.kinetics_mask.runs);
    assert!(!r.kinetics_mask.joint(n - 10, hip) && !r.kinetics_mask.joint(n + 10, hip));
    // Every cycle with kinetics over the jump has a gap there in its normalised moments.
    let tk = k as f64 / r.prepared.rate_hz;
    let mut seen = 0;
    for c in r
        .cycles
        .iter()
        .filter(|c| c.cycle.start_s < tk - 0.05 && tk + 0.05 < c.cycle.end_s)
    {
        let Some(table) = c
            .tables
            .iter()
            .find(|t| t.kind == gaitlab::cycles::TableKind::JointMoments)
        else {
            continue;
        };
        let pct = ((tk - c.cycle.start_s) / (c.cycle.end_s - c.cycle.start_s) * 100.0).round() as usize;
        let col = table.columns.iter().position(|n| n.starts_with("hip_")).unwrap();
        assert!(table.values[col][pct].is_nan(), "{} at {pct} %", table.columns[col]);
        assert!(table.values[col][(pct + 30) % 101].is_finite());
        seen += 1;
    }
    assert!(seen > 0, "a cycle with kinetics spans the jump");
}

/// A loaded plate with no foot over it (the full-body walk's analysed plate moved 1 m
/// sideways): given to no foot and said (`plate_unassigned`), and the base residual beyond
/// the thresholds is put down to it, the leg without its load masked.
#[test]
fn a_plate_with_no_foot_over_it_is_given_to_none_and_blamed_for_the_residual() {
    let Some(mut t) = trial("c3d-vicon-pig-fullbody-lower.toml") else {
        return;
    };
    // The plate the analysed stance is on.
    let m = run(&t);
    let times = &m.motion.as_ref().unwrap().times;
    let (t0, t1) = (times[0], times[times.len() - 1]);
    let load = |p: &gaitlab::trial::ForcePlate| -> f64 {
        (0..p.samples())
            .filter(|&k| (t0..=t1).contains(&p.time(k)))
            .map(|k| p.force[k].y.abs())
            .fold(0.0, f64::max)
    };
    let i = (0..t.plates.len())
        .max_by(|&a, &b| load(&t.plates[a]).total_cmp(&load(&t.plates[b])))
        .unwrap();
    let p = &mut t.plates[i];
    for v in p.corners.as_mut().expect("C3D plates have corners").iter_mut() {
        v.z += 1.0;
    }
    p.origin.z += 1.0;
    let name = p.name.clone();
    let r = run(&t);
    let u =
        r.qa.iter()
            .find(|f| f.kind == FindingKind::PlateUnassigned)
            .unwrap_or_else(|| panic!("{:#?}", r.qa));
    assert_eq!(u.channel, name);
    let f =
        r.qa.iter()
            .find(|f| f.kind == FindingKind::ResidualForce && f.action.contains("assigned to no foot"))
            .unwrap_or_else(|| {
                panic!(
                    "{:#?}",
                    r.qa.iter()
                        .filter(|f| f.kind == FindingKind::ResidualForce)
                        .collect::<Vec<_>>()
                )
            });
    assert_eq!(f.severity, Severity::Warn);
    assert!(!r.kinetics_mask.runs.is_empty(), "the leg without its load is masked");
}
