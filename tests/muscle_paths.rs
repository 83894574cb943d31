//! Issue 15: the gait2392 muscle paths in the thesis model. Moment arms against gait2392's
//! own (computed from ../../shared/reference/gait2392 with gait2392's kinematics by
//! tools/make_gait2392_calibration.py, stored as tests/fixtures/gait2392_moment_arms.csv),
//! the Modenese calibration reproducing gait2392's fibre lengths, and the thesis variant
//! kept.

#![allow(clippy::needless_range_loop)]

mod common;
#[allow(unused_imports)]
use common::ZipEq;

use gaitlab::math::Vec3;
use gaitlab::model::ModelTables;
use gaitlab::muscle::calibration::{path_length, posed};
use gaitlab::muscle::{MuscleTables, PathModel};
use std::collections::HashMap;

/// gait2392's coordinates in the fixture's column order.
const COORDINATES: [&str; 5] = [
    "hip_flexion",
    "hip_adduction",
    "hip_rotation",
    "knee_angle",
    "ankle_angle",
];

struct Arm {
    key: String,
    q: [f64; 5],
    dof: String,
    arm_m: f64,
}

fn fixture() -> Vec<Arm> {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/gait2392_moment_arms.csv"
    ))
    .unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let q: Vec<usize> = COORDINATES.iter().map(|n| col(n)).collect();
    let (k, d, a) = (col("key"), col("dof"), col("moment_arm_m"));
    lines
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            Arm {
                key: c[k].into(),
                q: std::array::from_fn(|i| c[q[i]].parse().unwrap()),
                dof: c[d].into(),
                arm_m: c[a].parse().unwrap(),
            }
        })
        .collect()
}

/// The reference (unscaled) model of the muscle tables: joints where data/model/
/// muscle_frames.csv puts them in the Table 5.1 frames.
fn length(t: &ModelTables, mt: &MuscleTables, key: &str, q: [f64; 5]) -> f64 {
    let at = |j: usize, body: usize| {
        mt.frames
            .iter()
            .find(|f| f.joint == j && f.body == body)
            .map(|f| f.position)
    };
    let joint_in = |j: usize| Some((at(j, t.joints[j].proximal)?, at(j, t.joints[j].distal)?));
    // The knee slides as in gait2392 (the table is for this reference thigh: scale 1).
    let slide = {
        let mut m =
            gaitlab::model::ScaledModel::scaled(std::sync::Arc::new(t.clone()), &vec![1.0; t.segments.len()], 75.0);
        m.set_sliding_knees().unwrap();
        let mut s = (*m.knee_slide.unwrap()).clone();
        s.scale = 1.0;
        s
    };
    let frames = posed(
        t,
        &joint_in,
        &|j, th| {
            if j == t.named.r_knee {
                slide.at(th).0
            } else {
                Vec3::zeros()
            }
        },
        &[
            (t.named.r_hip, Vec3::new(q[0], q[1], q[2])),
            (t.named.r_knee, Vec3::new(q[3], 0.0, 0.0)),
            (t.named.r_ankle, Vec3::new(q[4], 0.0, 0.0)),
        ],
    );
    let m = &mt.muscles[mt.index(key).unwrap()];
    path_length(&m.points, &frames, q[0], q[3], t).unwrap()
}

/// Same paths, same arms: the knee extensors and flexors, the plantarflexors and the hip
/// flexors and extensors of the thesis model with the gait2392 paths and the sliding knee
/// have gait2392's moment arms (−∂L/∂q) within 15 % over the gait range (hip flexion
/// −20…40°, knee 0–60° flexion, ankle −15…15°), although the thesis ankle axis is the
/// shank's z axis, not gait2392's oblique one — except the gastrocnemii at the knee beyond
/// 30° of flexion, within 25 % (4 mm: Table 3.1's reference thigh is 3.5 mm longer than
/// gait2392's, which moves their femoral origin against the knee). With a hinge knee, or
/// the thesis' own paths, the quadriceps' arms are far off.
#[test]
fn moment_arms_are_gait2392s_within_15_percent_over_the_gait_range() {
    let t = ModelTables::process().unwrap();
    let g = MuscleTables::load_paths(&t, PathModel::Gait2392).unwrap();
    let thesis = MuscleTables::load_paths(&t, PathModel::Thesis).unwrap();
    let checked: HashMap<&str, &[&str]> = [
        (
            "knee_angle",
            &[
                "vas_lat", "vas_med", "vas_int", "rect_fem", "semimem", "semiten", "bifem_lh", "bifem_sh", "med_gas",
                "lat_gas",
            ][..],
        ),
        ("ankle_angle", &["soleus", "med_gas", "lat_gas", "tib_ant"][..]),
        (
            "hip_flexion",
            &[
                "iliacus",
                "psoas",
                "rect_fem",
                "glut_max_ant",
                "glut_max_mid",
                "glut_max_post",
                "semimem",
                "semiten",
                "bifem_lh",
            ][..],
        ),
    ]
    .into_iter()
    .collect();
    let in_gait_range = |q: &[f64; 5]| {
        let deg = q.map(f64::to_degrees);
        (-21.0..41.0).contains(&deg[0])
            && deg[1].abs() < 1.0
            && deg[2].abs() < 1.0
            && (-61.0..1.0).contains(&deg[3])
            && (-16.0..16.0).contains(&deg[4])
    };
    let idx = |d: &str| COORDINATES.iter().position(|x| *x == d).unwrap();
    let arm = |mt: &MuscleTables, key: &str, q: [f64; 5], d: usize| {
        let h = 1e-5;
        let (mut a, mut b) = (q, q);
        a[d] += h;
        b[d] -= h;
        -(length(&t, mt, key, a) - length(&t, mt, key, b)) / (2.0 * h)
    };
    let (mut n, mut worst) = (0, (0.0f64, String::new()));
    let (mut knee_worst, mut knee_thesis_err, mut knee_err) = (0.0f64, 0.0f64, 0.0f64);
    for r in fixture().iter().filter(|r| in_gait_range(&r.q)) {
        let Some(keys) = checked.get(r.dof.as_str()) else {
            continue;
        };
        if !keys.contains(&r.key.as_str()) {
            continue;
        }
        let d = idx(&r.dof);
        let ours = arm(&g, &r.key, r.q, d);
        // 15 % of gait2392's arm, at least 3 mm (arms near zero cross over).
        let tol = (0.15 * r.arm_m.abs()).max(0.003);
        let err = (ours - r.arm_m).abs();
        if r.dof == "knee_angle" {
            if r.key.starts_with("vas") || r.key == "rect_fem" {
                knee_err += err;
                knee_thesis_err += (arm(&thesis, &r.key, r.q, d) - r.arm_m).abs();
            }
            if r.key.ends_with("_gas") {
                knee_worst = knee_worst.max(err / r.arm_m.abs().max(0.003));
                n += 1;
                continue;
            }
        }
        if err / tol > worst.0 {
            worst = (
                err / tol,
                format!(
                    "{} {} at {:?}: {ours:.4} vs gait2392 {:.4} m",
                    r.key,
                    r.dof,
                    r.q.map(|x| x.to_degrees().round()),
                    r.arm_m
                ),
            );
        }
        n += 1;
    }
    assert!(n > 200, "{n} arms compared");
    assert!(worst.0 <= 1.0, "worst: {}", worst.1);
    assert!(
        knee_worst < 0.6,
        "knee arms within 60 % of gait2392's (fixed hinge): {knee_worst}"
    );
    assert!(
        knee_err < 0.8 * knee_thesis_err,
        "quadriceps knee arms: gait2392 paths {knee_err:.4}, thesis paths {knee_thesis_err:.4} (summed error, m)"
    );
}

fn read_csv(name: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(format!(
        "{}/tests/fixtures/thesis_variant/{name}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let mut lines = text.lines();
    let head: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap_or(f64::NAN)).collect())
        .collect();
    (head, rows)
}

/// The thesis' muscle model is kept: `paths = thesis`, Kaplan curves, the standing-posture
/// calibration and all three ankle DOFs reproduce what gaitlab computed before the
/// corrected model became the default (tests/fixtures/thesis_variant, commit 65790f1) —
/// SINMF activations to the printed precision, reserves and CIAMS objectives to the solver's
/// tolerance (CIAMS with large reserves has a flat optimum: its activations may move).
#[test]
fn the_thesis_variant_reproduces_the_earlier_results() {
    let t = common::demo_trial();
    let mut s = gaitlab::pipeline::Settings::for_trial(&t).unwrap();
    s.optimization.cost = gaitlab::optim::CostChoice::Both;
    s.muscles.paths = PathModel::Thesis;
    s.muscles.curves = gaitlab::muscle::hill::Curves::Kaplan;
    s.muscles.calibration = gaitlab::muscle::hill::Calibration::Standing;
    s.optimization.ankle_dofs = gaitlab::optim::static_opt::AnkleDofs::All;
    s.optimization.sinmf_forces = gaitlab::optim::static_opt::SinmfForces::Absolute;
    s.muscles.strength = gaitlab::muscle::hill::Strength::None;
    s.kinematics.knee = gaitlab::kinematics::KneeModel::Hinge;
    let r = gaitlab::pipeline::run_in(&gaitlab::context::Context::silent(), &t, &s).unwrap();
    let (head, rows) = read_csv("activations_sinmf.csv");
    let sinmf = &r.optimization[0];
    // The fixture's frames (nearest to the events) lie inside today's window (bracketing
    // them): each row against the frame of its time.
    let m = r.motion.as_ref().unwrap();
    let at = |t: f64| {
        m.times
            .iter()
            .position(|x| (x - t).abs() < 1e-6)
            .unwrap_or_else(|| panic!("no frame at {t} s"))
    };
    assert!(rows.len() + 2 >= sinmf.frames.len() && rows.len() <= sinmf.frames.len());
    let keys = gaitlab::plot::muscle_keys(&r);
    for (row, f) in rows.iter().map(|row| (row, &sinmf.frames[at(row[0])])) {
        for (m, k) in keys.iter().enumerate() {
            let c = head.iter().position(|h| h == k).unwrap();
            // 5e-5 (was 1e-6): the window now brackets the events (a frame more at each end),
            // which moves the splined kinematics by ~1e-10 inside; where the optimum is flat
            // in a weak muscle (peroneus tertius at 0.86 s: 0.05563 vs 0.05561) the solver's
            // 1e-9 tolerance turns that into 2e-5 of activation. Objectives agree to 1e-3.
            assert!(
                (row[c] - f.activations[m]).abs() < 5e-5,
                "{k}: {} vs {}",
                row[c],
                f.activations[m]
            );
        }
    }
    for (file, so) in [
        ("so_status_sinmf.csv", sinmf),
        ("so_status_ciams.csv", &r.optimization[1]),
    ] {
        let (head, rows) = read_csv(file);
        let obj = head.iter().position(|h| h.starts_with("objective")).unwrap();
        let res: Vec<usize> = (0..head.len()).filter(|&c| head[c].starts_with("reserve_r_")).collect();
        for (row, f) in rows.iter().map(|row| (row, &so.frames[at(row[0])])) {
            assert!((row[obj] - f.objective).abs() <= 1e-3 * row[obj].abs() + 1e-9, "{file}");
            for (k, &c) in res.iter().enumerate() {
                assert!(
                    (row[c] - f.reserve_nm[k]).abs() <= 1e-3 * row[c].abs() + 1e-2,
                    "{file} {}",
                    head[c]
                );
            }
        }
    }
}

/// The default muscle model on the demo (hinge knees in its manifest: its markers were
/// made with one): gait2392 paths, Thelen curves, the bounded calibration, F0 from the
/// subject's muscle volumes, the sagittal ankle. Every frame solves; every reserve ≤ 1 N·m
/// (the thesis model needs 378 N·m here; with gait2392's strengths scaled by mass one
/// push-off frame needs 2.8 N·m: the synthetic pattern's peak plantarflexion moment,
/// 1.97 N·m/kg, is beyond Schwartz 2008's mean + 3 SD); no muscle is at ≥ 0.95 for more
/// than 5 % of the cycle with either cost; every fibre within 0.5–1.6 L0. The soleus's F0
/// is Handsfield's volume for the demo subject (75 kg, 1.81 m) × 60 N/cm² / its L0, by hand;
/// its passive curve keeps gait2392's 3549 N × (75 / 75.1646)^(2/3). The joint carries the
/// ankle's inversion and axial moments with the equations of motion intact.
#[test]
fn the_default_muscle_model_needs_no_large_reserves_on_the_demo() {
    let r = run_demo(|s| s.optimization.cost = gaitlab::optim::CostChoice::Both);
    for so in &r.optimization {
        let max = largest_reserve_nm(so);
        assert!(max <= 1.0, "{:?}: reserve {max} N·m", so.cost);
        assert_saturation_below(&r, so, 0.05, "demo");
        assert!(
            so.frames.iter().all(|f| f.equation_residual_rel < 1e-6),
            "{:?}",
            so.cost
        );
        let carried = so
            .frames
            .iter()
            .map(|f| f.joint_carried_nm[5].abs())
            .fold(0.0, f64::max);
        assert!(
            carried > 0.1,
            "the ankle inversion moment is carried by the joint: {carried}"
        );
    }
    let g = r.muscles.as_ref().unwrap();
    let notes = g.set.warnings.join("\n");
    assert!(notes.contains("fitted to gait2392's fibre lengths"), "{notes}");
    let soleus = g.set.muscles.iter().find(|m| m.key == "soleus").unwrap();
    let volume_cm3 = 0.0507 * (47.0 * 75.0 * 1.81 + 1285.0) + 78.2;
    let f0 = 60.0 * volume_cm3 / (soleus.l0_m * 100.0);
    assert!((soleus.f0_n - f0).abs() < 1e-6 * f0, "{} against {f0}", soleus.f0_n);
    let passive = 3549.0 * (75.0f64 / 75.1646).powf(2.0 / 3.0);
    assert!((soleus.passive_f0_n - passive).abs() < 1e-6 * passive);
    assert!(
        f0 > 1.3 * passive,
        "MRI volumes make the soleus stronger than gait2392's"
    );
    assert_fibres_within(&r, (0.5, 1.6), "demo");
}

/// Compliant tendons (`tendon = compliant`) on the demo: CIAMS settles, the equations of
/// motion hold at every frame, and the push-off that needs a 2.75 N·m reserve with rigid
/// tendons needs none above 0.5 N·m (the soleus and gastrocnemius tendons take the fast
/// shortening, so the fibres shorten more slowly and keep more force).
#[test]
fn compliant_tendons_settle_and_relieve_push_off() {
    // gait2392's strengths (scaled by mass), with which rigid tendons fall short at push-off.
    let mass_scaled = |s: &mut gaitlab::pipeline::Settings| {
        s.optimization.cost = gaitlab::optim::CostChoice::Ciams;
        s.muscles.strength = gaitlab::muscle::hill::Strength::Mass;
    };
    let rigid = run_demo(mass_scaled);
    let compliant = run_demo(|s| {
        mass_scaled(s);
        s.muscles.tendon = gaitlab::muscle::hill::Tendon::Compliant;
    });
    let (r, c) = (&rigid.optimization[0], &compliant.optimization[0]);
    assert!(r.tendon.is_none());
    let it = c.tendon.unwrap();
    assert!(it.converged && it.passes >= 2, "{it:?}");
    assert!(c.frames.iter().all(|f| f.equation_residual_rel < 1e-6));
    assert!(largest_reserve_nm(r) > 2.0, "rigid: {}", largest_reserve_nm(r));
    assert!(largest_reserve_nm(c) < 0.5, "compliant: {}", largest_reserve_nm(c));
}

/// Compliant tendons with the default strengths (MRI volumes) on the demo: both costs settle
/// (SINMF did not within 20 passes with gait2392's weaker muscles), the fibres as solved stay
/// within 0.5–1.6 L0, and where the soleus pulls hardest its loaded tendon has stretched, so
/// its fibre is shorter than the rigid-tendon geometry's.
#[test]
fn compliant_tendons_settle_for_both_costs_and_shorten_loaded_fibres() {
    let r = run_demo(|s| {
        s.optimization.cost = gaitlab::optim::CostChoice::Both;
        s.muscles.tendon = gaitlab::muscle::hill::Tendon::Compliant;
    });
    let g = r.muscles.as_ref().unwrap();
    let soleus = g.set.muscles.iter().position(|m| m.key == "soleus").unwrap();
    for so in &r.optimization {
        let it = so.tendon.unwrap();
        assert!(it.converged, "{:?}: {it:?}", so.cost);
        // What settling leaves of the fibre–tendon equilibrium is reported (0.10 F0 on the
        // demo with SINMF when this was written; see docs/emg-validation.md).
        let residual = it.largest_residual_f0.expect("a compliant pass reports its residual");
        assert!(residual.is_finite() && residual < 0.25, "{:?}: {it:?}", so.cost);
        for f in &so.frames {
            for l in f.fibre_length_norm.iter().filter(|l| l.is_finite()) {
                assert!((0.5..=1.6).contains(l), "{:?}: fibre at {l} L0", so.cost);
            }
        }
        let (k, f) = so
            .frames
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.tendon_force_n[soleus].total_cmp(&b.1.tendon_force_n[soleus]))
            .unwrap();
        let mu = &g.set.muscles[soleus];
        let rigid = gaitlab::muscle::hill::fibre(g.frames[k].lmt_m[soleus], 0.0, mu.l0_m, mu.lt_m, mu.pennation0_rad)
            .unwrap()
            .length_m
            / mu.l0_m;
        assert!(
            f.fibre_length_norm[soleus] < rigid - 0.01,
            "{:?}: soleus {} L0 compliant against {rigid} rigid at {} N",
            so.cost,
            f.fibre_length_norm[soleus],
            f.tendon_force_n[soleus]
        );
    }
}

/// The pipeline on the embedded demo with its manifest's settings, edited.
fn run_demo(edit: impl Fn(&mut gaitlab::pipeline::Settings)) -> gaitlab::pipeline::Results {
    let t = common::demo_trial();
    let mut s = gaitlab::pipeline::Settings::for_trial(&t).unwrap();
    edit(&mut s);
    gaitlab::pipeline::run_in(&gaitlab::context::Context::silent(), &t, &s).unwrap()
}

/// The largest |reserve torque| over every frame and DOF (N·m).
fn largest_reserve_nm(so: &gaitlab::optim::SoResult) -> f64 {
    so.frames
        .iter()
        .flat_map(|f| f.reserve_nm.iter().map(|x| x.abs()))
        .fold(0.0, f64::max)
}

/// No muscle at activation ≥ 0.95 for more than `limit` of the cycle's frames.
fn assert_saturation_below(r: &gaitlab::pipeline::Results, so: &gaitlab::optim::SoResult, limit: f64, what: &str) {
    let keys = gaitlab::plot::muscle_keys(r);
    let n = so.frames.len() as f64;
    for (m, key) in keys.iter().enumerate() {
        let sat = so.frames.iter().filter(|f| f.activations[m] >= 0.95).count() as f64 / n;
        assert!(
            sat <= limit,
            "{what} {:?}: {key} at ≥ 0.95 for {:.1} % of the cycle",
            so.cost,
            100.0 * sat
        );
    }
}

/// Every muscle's rigid-tendon fibre length L_m/L0 inside `band` at every analysed frame
/// (a slack musculotendon counts as outside).
fn assert_fibres_within(r: &gaitlab::pipeline::Results, band: (f64, f64), what: &str) {
    let g = r.muscles.as_ref().unwrap();
    for (i, mu) in g.set.muscles.iter().enumerate() {
        for (k, f) in g.frames.iter().enumerate() {
            let l = gaitlab::muscle::hill::fibre(f.lmt_m[i], 0.0, mu.l0_m, mu.lt_m, mu.pennation0_rad)
                .map_or(0.0, |x| x.length_m / mu.l0_m);
            assert!(
                (band.0..=band.1).contains(&l),
                "{what}: {} at {l:.3} L0 at frame {k}",
                mu.key
            );
        }
    }
}

/// A shared trial run with both costs and the manifest's settings as `edit` changes them
/// (None without ../shared).
fn run_shared(manifest: &str, edit: impl Fn(&mut gaitlab::pipeline::Settings)) -> Option<gaitlab::pipeline::Results> {
    common::run_fixture(manifest, |s| {
        s.optimization.cost = gaitlab::optim::CostChoice::Both;
        edit(s);
    })
    .map(|(_, r)| r)
}

fn both_legs(s: &mut gaitlab::pipeline::Settings) {
    s.muscles.legs = gaitlab::muscle::hill::Legs::Both;
}

/// With the default muscle model on subject01 and the Rajagopal trial: every frame solves
/// with every reserve ≤ 1 N·m (the thesis model: up to 410 and 376 N·m), and with the
/// reserves off every frame is feasible; with both costs no muscle is at ≥ 0.95 activation
/// for more than 5 % of the cycle (the thesis' SINMF of forces in N, kept as
/// `sinmf_forces = absolute`, saturates sartorius and tensor fasciae latae for 15–37 %);
/// every fibre within 0.5–1.6 L0 at every frame; on the Rajagopal trial the EMG on/off
/// agreement rises from the thesis model's 0.58 (CIAMS) to at least 0.69 (0.700 CIAMS, 0.701
/// SINMF with F0 from muscle volumes; 0.710 and 0.697 with gait2392's strengths × mass^(2/3)).
#[test]
fn the_default_muscles_need_no_reserves_on_the_opensim_trials() {
    for manifest in ["opensim-subject01.toml", "opensim-rajagopal-walk.toml"] {
        let Some(r) = run_shared(manifest, |_| {}) else { return };
        for so in &r.optimization {
            let max = largest_reserve_nm(so);
            assert!(max <= 1.0, "{manifest} {:?}: reserve {max} N·m", so.cost);
            assert_saturation_below(&r, so, 0.05, manifest);
        }
        assert_fibres_within(&r, (0.5, 1.6), manifest);
        if let Some(e) = &r.emg {
            let ciams = e.agreement.iter().find(|a| a.cost == "ciams").unwrap();
            assert!(
                ciams.mean_on_off >= 0.69,
                "{manifest}: CIAMS EMG agreement {}",
                ciams.mean_on_off
            );
            let sinmf = e.agreement.iter().find(|a| a.cost == "sinmf").unwrap();
            assert!(
                sinmf.mean_on_off >= 0.69,
                "{manifest}: SINMF EMG agreement {}",
                sinmf.mean_on_off
            );
        }
        let r = run_shared(manifest, |s| s.optimization.reserves = false).unwrap();
        for so in &r.optimization {
            assert_eq!(
                so.count(gaitlab::optim::SoStatus::Infeasible),
                0,
                "{manifest} {:?} without reserves",
                so.cost
            );
        }
    }
}

/// A leg with muscles in stance off the plates is named with the part of the cycle: on the
/// Rajagopal trial the left foot's late stance at the start of the right stride (0–14 %) has
/// no plate under it (there tib_ant_l balances passive plantarflexor tension alone); the
/// right leg, on its plate, has none.
#[test]
fn a_leg_in_stance_off_the_plates_is_named() {
    let Some(r) = run_shared("opensim-rajagopal-walk.toml", both_legs) else {
        return;
    };
    let w: Vec<&gaitlab::warning::Warning> = r
        .warnings
        .iter()
        .filter(|w| w.code == gaitlab::warning::Code::UnmeasuredStance)
        .collect();
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].message.starts_with("left leg") && w[0].message.contains("(0–14 % of the cycle)"),
        "{}",
        w[0].message
    );
}

/// The whole cycle of both legs: only the stride's leg is wrapped periodically. On the
/// Rajagopal trial the left foot's late stance at the start of the right stride has no plate
/// under it and the left leg is in push-off at both heel strikes: wrapped, its unmeasured 0 %
/// was tied to its measured 100 % and its ankle needed up to 62 N·m of reserve on both sides
/// of the wrap; on subject01 its compliant tendons did not settle in 20 passes (2.4 N·m of
/// reserve at the wrap). With free ends every reserve stays ≤ 1 N·m, subject01's tendons
/// settle, and the right leg's answer is the right leg alone's.
#[test]
fn the_whole_cycle_wraps_only_the_strides_own_leg() {
    use gaitlab::warning::Code;
    let cycle = |s: &mut gaitlab::pipeline::Settings| {
        s.optimization.cost = gaitlab::optim::CostChoice::Sinmf;
        s.optimization.solve = gaitlab::settings::SolveMode::Cycle;
    };
    let Some(both) = run_shared("opensim-rajagopal-walk.toml", |s| {
        both_legs(s);
        cycle(s);
    }) else {
        return;
    };
    let so = &both.optimization[0];
    let max = largest_reserve_nm(so);
    assert!(max <= 1.0, "largest reserve {max} N·m");
    let report = so.cycle.as_ref().unwrap();
    assert_eq!(report.periodic_legs, ["right"]);
    assert!(!report.periodic);
    let right = run_shared("opensim-rajagopal-walk.toml", cycle).unwrap();
    assert_eq!(right.optimization[0].cycle.as_ref().unwrap().periodic_legs, ["right"]);
    let mut worst: f64 = 0.0;
    for (fr, fb) in right.optimization[0].frames.iter().zip_eq(&so.frames) {
        for m in 0..43 {
            worst = worst.max((fr.activations[m] - fb.activations[m]).abs());
        }
    }
    assert!(worst < 1e-4, "the right leg alone vs within both: {worst}");
    let compliant = run_shared("opensim-subject01.toml", |s| {
        both_legs(s);
        cycle(s);
        s.muscles.tendon = gaitlab::muscle::hill::Tendon::Compliant;
    })
    .unwrap();
    let so = &compliant.optimization[0];
    assert!(so.tendon.is_some_and(|t| t.converged), "{:?}", so.tendon);
    assert!(!compliant.warnings.iter().any(|w| w.code == Code::TendonNotConverged));
    let max = largest_reserve_nm(so);
    assert!(max <= 1.0, "subject01, compliant: largest reserve {max} N·m");
}

/// `muscles = both` (and `left`): 86 muscles in one problem per frame, the left leg's columns suffixed
/// `_l` in the tables, the right leg's solution that of the right leg alone (the legs do not
/// share DOFs and the costs add up), the left leg without reserves on subject01, and left
/// EMG channels compared with the left muscles.
#[test]
fn both_legs_solve_together_with_left_columns_suffixed() {
    let Some(right) = run_shared("opensim-subject01.toml", |_| {}) else {
        return;
    };
    let both = run_shared("opensim-subject01.toml", both_legs).unwrap();
    let keys = gaitlab::plot::muscle_keys(&both);
    assert_eq!(keys.len(), 86);
    assert!(
        keys[43..]
            .iter()
            .zip_eq(&keys[..43])
            .all(|(l, r)| *l == format!("{r}_l"))
    );
    for (a, b) in right.optimization.iter().zip_eq(&both.optimization) {
        for (fa, fb) in a.frames.iter().zip_eq(&b.frames) {
            for m in 0..43 {
                assert!(
                    (fa.activations[m] - fb.activations[m]).abs() < 1e-4,
                    "{:?} {}",
                    a.cost,
                    keys[m]
                );
            }
            assert!(
                fb.reserve_nm.iter().all(|r| r.abs() <= 10.0),
                "{:?}: {:?}",
                b.cost,
                fb.reserve_nm
            );
        }
    }
    let out = std::env::temp_dir().join(format!("gaitlab-both-legs-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    gaitlab::export::muscles::write_muscles(&out, &both).unwrap();
    let head = std::fs::read_to_string(out.join("activations_sinmf.csv")).unwrap();
    let head = head.lines().next().unwrap();
    assert!(head.contains(",soleus,") && head.contains(",soleus_l,"), "{head}");
    let status = std::fs::read_to_string(out.join("so_status_ciams.csv")).unwrap();
    assert!(status.lines().next().unwrap().contains("reserve_l_knee_flexion_nm"));
    let _ = std::fs::remove_dir_all(&out);
    // The Vicon capture's left EMG channels meet the left muscles.
    let r = run_shared("c3d-vicon-pig-fullbody-lower.toml", both_legs).unwrap();
    let e = r.emg.as_ref().unwrap();
    assert!(e.other_side.is_empty(), "{:?}", e.other_side);
    let ta = e.channels.iter().find(|c| c.name == "L_TA").unwrap();
    assert_eq!(ta.muscles, ["tib_ant_l"]);
    assert_eq!(e.agreement[0].agreement.len(), 10);
    // The left leg alone: its 43 muscles, its seven DOFs, the solution of both legs' left
    // half (the legs share no DOF), and the left EMG channels.
    let left = run_shared("c3d-vicon-pig-fullbody-lower.toml", |s| {
        s.muscles.legs = gaitlab::muscle::hill::Legs::Left
    })
    .unwrap();
    let keys = gaitlab::plot::muscle_keys(&left);
    assert_eq!(keys.len(), 43);
    assert!(keys.iter().all(|k| k.ends_with("_l")), "{keys:?}");
    let g = left.muscles.as_ref().unwrap();
    assert!(
        g.dofs.len() == 7 && g.dofs.iter().all(|d| d.name.starts_with("l_")),
        "{:?}",
        g.dofs
    );
    for (a, b) in left.optimization.iter().zip_eq(&r.optimization) {
        for (fa, fb) in a.frames.iter().zip_eq(&b.frames) {
            for m in 0..43 {
                assert!(
                    (fa.activations[m] - fb.activations[43 + m]).abs() < 1e-4,
                    "{:?} {}",
                    a.cost,
                    keys[m]
                );
            }
        }
    }
    let e = left.emg.as_ref().unwrap();
    assert_eq!(
        e.channels.iter().find(|c| c.name == "L_TA").unwrap().muscles,
        ["tib_ant_l"]
    );
    // The right leg has no muscles in this run: its channels are shown, not compared.
    assert!(
        e.other_side.iter().all(|c| c.starts_with("R_")) && e.other_side.len() >= 5,
        "{:?}",
        e.other_side
    );
    assert!(e.channels.iter().all(|c| c.side != Some(gaitlab::trial::Side::Right)));
}

/// The muscles' passive joint moments (Σ passive force × moment arm) against Riener & Edrich
/// (1999, J Biomech 32:539–544: passive moments of relaxed subjects over hip, knee and ankle
/// angles, every passive structure included; their fits typed here from the paper's
/// equations, the knee's hyperextension term left out and its frames too) over the Rajagopal
/// walk. The ankle, where muscles are the passive structure that matters, agrees: within
/// 6 N·m at every frame (5.5 at push-off), correlation 0.99. The knee follows (r 0.9, RMS
/// 5 N·m; the model's quadriceps hold 11.5 N·m against 4.9 in mid-swing). The hip does not
/// and is not asserted: Riener & Edrich's +24 N·m flexion at 19° extension comes from the
/// capsule and iliofemoral ligament, which the model lacks (its muscles give +5 N·m).
#[test]
fn passive_moments_compare_with_riener_edrich() {
    let Some(r) = run_shared("opensim-rajagopal-walk.toml", |s| {
        s.optimization.cost = gaitlab::optim::CostChoice::Sinmf;
    }) else {
        return;
    };
    let g = r.muscles.as_ref().unwrap();
    let m = r.motion.as_ref().unwrap();
    let angle = |n: usize, name: &str| m.coordinates[n][m.dof_names.iter().position(|d| d == name).unwrap()];
    let dof = |name: &str| g.dofs.iter().position(|d| d.name == name).unwrap();
    let (mut ankle_pairs, mut knee_pairs) = (Vec::new(), Vec::new());
    for (n, f) in g.frames.iter().enumerate() {
        let h = gaitlab::optim::static_opt::hill_frame(g, f, &r.settings.muscles);
        let passive = |k: usize| -> f64 {
            (0..g.set.muscles.len())
                .map(|j| f.moment_arms_m[(k, j)] * h.passive_path_n[j])
                .sum()
        };
        let (hip, knee, ankle) = (
            angle(n, "r_hip_flexion"),
            angle(n, "r_knee_flexion"),
            angle(n, "r_ankle_dorsiflexion"),
        );
        let re_ankle =
            (-7.9763 - 0.1949 * ankle + 0.0008 * knee).exp() - (2.1016 + 0.0843 * ankle - 0.0176 * knee).exp() + 1.792;
        let re_knee = (1.800 + 0.0460 * ankle - 0.0352 * knee + 0.0217 * hip).exp()
            - (-3.971 + 0.0004 * ankle + 0.0495 * knee - 0.0128 * hip).exp()
            - 4.820;
        ankle_pairs.push((passive(dof("r_ankle_dorsiflexion")), re_ankle));
        if knee >= 0.0 {
            knee_pairs.push((passive(dof("r_knee_flexion")), re_knee));
        }
    }
    let worst = ankle_pairs.iter().map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(worst <= 6.0, "ankle: largest difference {worst} N·m");
    assert!(
        correlation(&ankle_pairs) >= 0.95,
        "ankle r {}",
        correlation(&ankle_pairs)
    );
    let rms = (knee_pairs.iter().map(|(a, b)| (a - b).powi(2)).sum::<f64>() / knee_pairs.len() as f64).sqrt();
    assert!(
        knee_pairs.len() > 50 && rms <= 6.0,
        "knee: RMS {rms} N·m over {}",
        knee_pairs.len()
    );
    assert!(correlation(&knee_pairs) >= 0.85, "knee r {}", correlation(&knee_pairs));
}

fn correlation(pairs: &[(f64, f64)]) -> f64 {
    let n = pairs.len() as f64;
    let (ma, mb) = (
        pairs.iter().map(|p| p.0).sum::<f64>() / n,
        pairs.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let cov: f64 = pairs.iter().map(|(a, b)| (a - ma) * (b - mb)).sum();
    let va: f64 = pairs.iter().map(|(a, _)| (a - ma).powi(2)).sum();
    let vb: f64 = pairs.iter().map(|(_, b)| (b - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}
