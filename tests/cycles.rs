//! Every cycle of each foot, each side on its own cycle, and the spatiotemporal parameters,
//! on the shared trials (skipped, saying so, when ../shared is absent).

mod common;

use gaitlab::cycles::TableKind;
use gaitlab::pipeline::Results;
use gaitlab::trial::Side;

fn run(manifest: &str) -> Option<Results> {
    common::run_fixture(manifest, |s| s.optimization.cost = gaitlab::optim::CostChoice::None).map(|(_, r)| r)
}

fn count(r: &Results, side: Side) -> (usize, usize) {
    let c = r.cycles.iter().filter(|c| c.cycle.foot == side && c.error.is_none());
    let all: Vec<_> = c.collect();
    (all.len(), all.iter().filter(|c| c.cycle.kinetics).count())
}

/// Peak of a column's curve (index = % of cycle) over every cycle of `side`.
fn peaks(r: &Results, side: Side, column: &str) -> Vec<(usize, f64)> {
    r.cycles
        .iter()
        .filter(|c| c.cycle.foot == side)
        .filter_map(|c| c.table(TableKind::JointAngles)?.column(column).map(|v| v.to_vec()))
        .map(|v| {
            let k = (0..v.len()).max_by(|&a, &b| v[a].total_cmp(&v[b])).unwrap();
            (k, v[k])
        })
        .collect()
}

/// Cycles per side (complete, with kinetics) on each trial, as the plates and events of
/// the captures give them: subject01 (treadmill, 2.5 s) and the Rajagopal walk have one
/// stride per foot, both on plates; the CGM2.4 walk four right and three left strides, one
/// left on a plate; the Plug-in Gait walk three and two, its right plate stance flagged
/// (foot partly off the plate).
#[test]
fn every_cycle_of_each_foot_is_found() {
    let expected = [
        ("opensim-subject01.toml", (1, 1), (1, 1)),
        ("opensim-rajagopal-walk.toml", (1, 1), (1, 1)),
        ("c3d-vicon-cgm24-walking.toml", (4, 0), (3, 1)),
        ("c3d-vicon-pig-fullbody-lower.toml", (3, 0), (2, 1)),
    ];
    for (m, right, left) in expected {
        let Some(r) = run(m) else { return };
        assert_eq!(count(&r, Side::Right), right, "{m}: right cycles");
        assert_eq!(count(&r, Side::Left), left, "{m}: left cycles");
        // Every cycle's curves have 101 points and the kinetic tables only with kinetics.
        for c in &r.cycles {
            for t in &c.tables {
                assert!(t.values.iter().all(|v| v.len() == 101));
                assert!(
                    !t.kind.is_kinetic() || c.cycle.kinetics,
                    "{m}: {} has kinetics",
                    c.cycle.label()
                );
                // A cycle keeps its own side's columns and the unsided ones.
                let other = c.cycle.foot.other();
                assert!(
                    t.columns.iter().all(|n| gaitlab::cycles::column_side(n) != Some(other)),
                    "{m}: {:?}",
                    t.columns
                );
            }
        }
        // Left knee flexion peaks in swing on the left's own cycle (normal gait: 65–80 %),
        // and so does the right's.
        for (side, col) in [(Side::Left, "l_knee_flexion"), (Side::Right, "r_knee_flexion")] {
            let p = peaks(&r, side, col);
            assert!(!p.is_empty(), "{m}: no {col}");
            for (k, v) in p {
                assert!((64..=80).contains(&k), "{m}: {col} peaks at {k} % ({v:.1}°)");
                assert!((40.0..80.0).contains(&v), "{m}: {col} peak {v:.1}°");
            }
        }
        // The analysed stride has its own stance on a plate when any has (CGM2.4: no right
        // stance is on a plate, so its left stride L2 is analysed).
        let primary = r.prepared.cycle.clone().unwrap();
        if m.contains("cgm24") {
            assert_eq!(
                (primary.foot, primary.start_s > 2.1 && primary.start_s < 2.12),
                (Side::Left, true),
                "{primary:?}"
            );
        }
        // The analysed (primary) cycle is one of them and gives the same curve: the per-frame
        // right knee angle at the cycle's frames against the normalised one (inside the
        // cycle: the per-frame run ends at the frame nearest each event, the cycle's at the
        // frames bracketing it).
        let primary = r.prepared.cycle.clone().unwrap();
        let own = r
            .cycles
            .iter()
            .find(|c| c.cycle.foot == primary.foot && (c.cycle.start_s - primary.start_s).abs() < 1e-9)
            .unwrap_or_else(|| panic!("{m}: the analysed cycle is not among the cycles"));
        let m_ = r.motion.as_ref().unwrap();
        let col = if primary.foot == Side::Right {
            "r_knee_flexion"
        } else {
            "l_knee_flexion"
        };
        let c = m_.dof_names.iter().position(|d| d == col).unwrap();
        let per_frame: Vec<f64> = m_.coordinates.iter().map(|row| row[c]).collect();
        let curve = own.table(TableKind::JointAngles).unwrap().column(col).unwrap();
        let again = gaitlab::cycles::normalise(&m_.times, &per_frame, primary.start_s, primary.end_s);
        for k in 1..100 {
            assert!(
                (curve[k] - again[k]).abs() < 0.05,
                "{m}: {col} at {k} %: {} vs {}",
                curve[k],
                again[k]
            );
        }
    }
}

/// Spatiotemporal parameters within normal adult ranges, and stance % equal to the plate
/// contact's duration over the cycle's where the events come from the plate.
#[test]
fn spatiotemporal_parameters_are_normal_and_match_the_events() {
    for m in ["opensim-subject01.toml", "opensim-rajagopal-walk.toml"] {
        let Some(r) = run(m) else { return };
        let st = &r.prepared.spatiotemporal;
        assert_eq!(st.len(), r.prepared.cycles.len());
        for s in st {
            let what = format!("{m} {}{}", s.foot.name(), s.index);
            assert!(
                (85.0..=130.0).contains(&s.cadence_steps_per_min),
                "{what}: cadence {s:?}"
            );
            let v = s.walking_speed_m_per_s.unwrap();
            assert!((0.9..=1.6).contains(&v), "{what}: speed {v}");
            let l = s.stride_length_m.unwrap();
            assert!((1.1..=1.7).contains(&l), "{what}: stride {l}");
            assert!((v - l / s.stride_time_s).abs() < 1e-9);
            let stance = s.stance_pct.unwrap();
            assert!((55.0..=68.0).contains(&stance), "{what}: stance {stance}");
            assert!((s.swing_pct.unwrap() + stance - 100.0).abs() < 1e-9);
            let ds = s.double_support_pct.unwrap();
            assert!((15.0..=35.0).contains(&ds), "{what}: double support {ds}");
            let w = s.step_width_m.unwrap();
            assert!((0.03..=0.25).contains(&w), "{what}: step width {w}");
            let step = s.step_length_m.unwrap();
            assert!((0.4 * l..=0.6 * l).contains(&step), "{what}: step {step} of stride {l}");
            // The plate contact of this foot that starts the cycle.
            let c = r
                .prepared
                .contacts
                .iter()
                .find(|c| c.foot == Some(s.foot) && (c.start_s - s.start_s).abs() < 1e-6)
                .unwrap_or_else(|| panic!("{what}: no plate contact at the strike"));
            let from_contact = 100.0 * (c.end_s - c.start_s) / s.stride_time_s;
            assert!(
                (stance - from_contact).abs() < 1.0,
                "{what}: {stance} vs {from_contact}"
            );
        }
        // subject01 walks on a treadmill, the Rajagopal subject over ground at ≈ 1.25 m/s.
        assert_eq!(r.prepared.walk.treadmill, m.contains("subject01"));
        if m.contains("rajagopal") {
            let v = st[0].walking_speed_m_per_s.unwrap();
            assert!((v - 1.25).abs() < 0.05, "{v}");
        }
    }
}

/// The joint figures plot the other side on its own cycle with its own toe-off line.
#[test]
fn figures_plot_each_side_on_its_own_cycle() {
    let Some(r) = run("opensim-rajagopal-walk.toml") else {
        return;
    };
    let f = gaitlab::plot::joint_angles(&r);
    let knee = f.panels.iter().find(|p| p.title.starts_with("knee flexion")).unwrap();
    let left = knee
        .series
        .iter()
        .find(|s| s.label == "left (own cycle)")
        .expect("left on its own cycle");
    let (k, _) = left.points.iter().copied().fold(
        (0.0, f64::NEG_INFINITY),
        |best, (x, y)| if y > best.1 { (x, y) } else { best },
    );
    assert!((64.0..=80.0).contains(&k), "left knee peak at {k} %");
    let labels: Vec<&str> = knee.events.iter().map(|e| e.0.as_str()).collect();
    assert!(
        labels.contains(&"toe off, right") && labels.contains(&"toe off, left"),
        "{labels:?}"
    );
    let f = gaitlab::plot::joint_moments(&r);
    assert!(f.panels[0].series.iter().any(|s| s.label == "left (own cycle)"));
    // The left foot's vertical reaction on its own cycle: loaded from its strike, unloaded in
    // its swing.
    let f = gaitlab::plot::ground_reactions(&r);
    let left = f.panels[1]
        .series
        .iter()
        .find(|s| s.label == "left (own cycle)")
        .expect("left GRF on its own cycle");
    let at = |pct: f64| {
        left.points
            .iter()
            .find(|(x, _)| (*x - pct).abs() < 0.5)
            .map(|p| p.1)
            .unwrap()
    };
    assert!(at(20.0) > 60.0, "left vertical GRF at 20 %: {} % BW", at(20.0));
    assert!(at(85.0).abs() < 2.0, "left vertical GRF in swing: {} % BW", at(85.0));
}
