//! Determinate inverse dynamics: multibody vs Newton–Euler, base residuals, whole-body
//! momentum, a static posture computed by hand, and the shape of the right-leg moments
//! on the OpenSim shared trials.

mod common;
#[allow(unused_imports)]
use common::ZipEq;
use common::{fixture, shared_trials};
use gaitlab::dynamics::inverse::{clinical_moment, jcs_axes};
use gaitlab::dynamics::{FootReaction, GRAVITY};
use gaitlab::math::Vec3;
use gaitlab::pipeline::{Results, Settings, run};
use gaitlab::trial::{TrialSource, load_trial};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

fn analyse(path: &std::path::Path, settings: &Settings) -> (gaitlab::trial::Trial, Results) {
    let t = load_trial(&TrialSource::resolve(path).unwrap(), &Default::default()).unwrap();
    let r = run(&t, settings, None, &AtomicBool::new(false)).unwrap();
    (t, r)
}

fn demo() -> (gaitlab::trial::Trial, Results) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/demo");
    let mut s = Settings::default();
    s.signal.marker_cutoff_hz = None;
    s.signal.force_cutoff_hz = None;
    analyse(&dir, &s)
}

#[test]
fn demo_multibody_equals_newton_euler_and_residuals_vanish() {
    let (t, r) = demo();
    let (m, d) = (r.motion.as_ref().unwrap(), r.dynamics.as_ref().unwrap());
    let kg = t.subject.mass_kg.unwrap();
    let tables = &m.calibrated.model.tables;
    for (n, (f, ne)) in d.frames.iter().zip_eq(&d.newton_euler).enumerate() {
        assert!(f.equation_residual < 1e-8 * f.rhs.amax().max(1.0));
        for (k, key) in ["r_ankle", "r_knee", "r_hip"].iter().enumerate() {
            let ji = tables.joint(key).unwrap();
            let j = &tables.joints[ji];
            let q = &m.solutions[n].q;
            let axes = jcs_axes(&q.poses[j.proximal].a, &q.poses[j.distal].a);
            let proj = |v: &Vec3| Vec3::new(axes.column(0).dot(v), axes.column(1).dot(v), axes.column(2).dot(v));
            let mb = clinical_moment(j, &proj(&f.joints[ji].moment)) / kg;
            let nem = clinical_moment(j, &proj(&ne[k].moment)) / kg;
            assert!(
                (mb - nem).amax() < 1e-6,
                "frame {n} {key}: multibody {mb:?} vs Newton–Euler {nem:?} N·m/kg"
            );
            assert!((f.joints[ji].force - ne[k].force).amax() / kg < 1e-6);
        }
        // Base residual below 1 % of body weight (the demo's reactions come from its dynamics).
        assert!(
            f.residual_force.norm() < 0.01 * kg * 9.81,
            "frame {n}: residual {} N",
            f.residual_force.norm()
        );
    }
}

#[test]
fn base_residual_is_the_whole_body_momentum_balance() {
    let (_, r) = demo();
    let (m, d) = (r.motion.as_ref().unwrap(), r.dynamics.as_ref().unwrap());
    let model = &m.calibrated.model;
    let o = Vec3::new(0.3, -0.2, 0.7); // any fixed point
    for (n, f) in d.frames.iter().enumerate() {
        let s = &m.solutions[n];
        let (need_f, need_m) = gaitlab::dynamics::whole_body_wrench(model, &s.q, &s.v, &s.vdot, &o);
        let grf: Vec3 = f.reactions.iter().map(|r| r.force).sum();
        let grm: Vec3 = f.reactions.iter().map(|r| r.moment_about(&o)).sum();
        let base = &s.q.poses[model.tables.base];
        assert!((f.residual_force - (need_f - grf)).amax() < 1e-8, "frame {n}");
        let moment = (base.r - o).cross(&f.residual_force) + f.residual_moment;
        assert!(
            (moment - (need_m - grm)).amax() < 1e-8,
            "frame {n}: {moment:?} vs {:?}",
            need_m - grm
        );
    }
}

#[test]
fn static_posture_matches_hand_computed_loads() {
    use gaitlab::model::{DriverTargets, ModelTables, ScaledModel};
    use gaitlab::multibody::{Constant, TimeFunction};
    use std::sync::Arc;
    let tables = ModelTables::process().unwrap();
    let model = ScaledModel::scaled(tables.clone(), &[1.0; 16], 80.0);
    let c = |v: f64| -> Arc<dyn TimeFunction> { Arc::new(Constant(v)) };
    let targets = DriverTargets {
        base_position: [c(0.0), c(1.006), c(0.0)],
        base_rotation: [c(0.0), c(0.0), c(0.0)],
        joints: tables
            .joints
            .iter()
            .map(|j| j.driven_axes.iter().map(|_| c(0.0)).collect())
            .collect(),
    };
    let q0 = model.forward_kinematics(
        &Vec3::new(0.0, 1.006, 0.0),
        &gaitlab::math::Mat3::identity(),
        &vec![Vec3::zeros(); 15],
    );
    let sol = gaitlab::multibody::solve::solve_frame(&model.system(&targets), &q0, 0.0, &Default::default()).unwrap();
    assert!(sol.v.amax() < 1e-12 && sol.vdot.amax() < 1e-12);
    // The whole weight on the right foot at the point under the whole-body CoM.
    let com: Vec3 = (0..16)
        .map(|k| sol.q.poses[k].r * model.bodies[k].mass_kg)
        .sum::<Vec3>()
        / model.mass();
    let w = -GRAVITY * model.mass();
    let rf = tables.segment("r_foot").unwrap();
    let reaction = FootReaction {
        body: rf,
        force: w,
        cop: Vec3::new(com.x, 0.0, com.z),
        free_moment: 0.0,
    };
    let motion = gaitlab::kinematics::Motion {
        calibrated: std::sync::Arc::new(gaitlab::kinematics::Calibrated {
            model: model.clone(),
            scales: vec![],
            frames: vec![],
            com: vec![],
            markers: vec![],
            locked: vec![false; 16],
            knee_axis_rotation_deg: vec![],
        }),
        workspace: std::sync::Arc::new(model.workspace(&targets)),
        targets,
        frames: vec![0],
        times: vec![0.0],
        cycle_pct: vec![0.0],
        solutions: vec![sol.clone()],
        quality: vec![],
        dof_names: tables.dof_names(),
        coordinates: vec![],
        excluded: vec![],
    };
    let d = gaitlab::dynamics::inverse::frame(&motion, 0, &[reaction], &Default::default()).unwrap();
    assert!(
        d.residual_force.norm() < 1e-9 && d.residual_moment.norm() < 1e-9,
        "{:?} {:?}",
        d.residual_force,
        d.residual_moment
    );
    // Each joint carries the weight of the bodies distal to it (minus the reaction, for the
    // right-leg joints), and the moment of those weights about its centre.
    let distal_of = |ji: usize| -> Vec<usize> {
        let mut set = vec![tables.joints[ji].distal];
        loop {
            let before = set.len();
            for j in &tables.joints {
                if set.contains(&j.proximal) && !set.contains(&j.distal) {
                    set.push(j.distal);
                }
            }
            if set.len() == before {
                break;
            }
        }
        set
    };
    for (ji, j) in tables.joints.iter().enumerate() {
        let sub = distal_of(ji);
        let p = d.joints[ji].centre;
        let mut force = Vec3::zeros();
        let mut moment = Vec3::zeros();
        for &k in &sub {
            let wk = GRAVITY * model.bodies[k].mass_kg;
            force -= wk;
            moment -= (sol.q.poses[k].r - p).cross(&wk);
        }
        if sub.contains(&rf) {
            force -= w;
            moment -= (reaction.cop - p).cross(&w);
        }
        assert!(
            (d.joints[ji].force - force).norm() < 1e-8,
            "{}: force {:?} vs {force:?}",
            j.key,
            d.joints[ji].force
        );
        assert!(
            (d.joints[ji].moment - moment).norm() < 1e-8,
            "{}: moment {:?} vs {moment:?}",
            j.key,
            d.joints[ji].moment
        );
    }
}

fn sagittal(r: &Results, kg: f64, key: &str) -> Vec<(f64, f64)> {
    let (m, d) = (r.motion.as_ref().unwrap(), r.dynamics.as_ref().unwrap());
    let t = &m.calibrated.model.tables;
    let ji = t.joint(key).unwrap();
    d.frames
        .iter()
        .enumerate()
        .map(|(n, f)| (m.cycle_pct[n], clinical_moment(&t.joints[ji], &f.joints[ji].jcs).x / kg))
        .collect()
}

fn normal_gait_shape(manifest: &str) {
    let (t, r) = analyse(&fixture(manifest), &Settings::default());
    let kg = t.subject.mass_kg.unwrap();
    let toe_off = r.prepared.cycle.as_ref().unwrap().toe_off_pct.unwrap();
    let ankle = sagittal(&r, kg, "r_ankle");
    let (p_at, p) = ankle
        .iter()
        .fold((0.0, f64::MIN), |b, &(c, v)| if v > b.1 { (c, v) } else { b });
    assert!(
        (1.2..=1.8).contains(&p),
        "{manifest}: ankle plantarflexor peak {p:.2} N·m/kg"
    );
    assert!(
        p_at > 0.5 * toe_off && p_at < toe_off,
        "{manifest}: ankle peak at {p_at:.0} % (toe off {toe_off:.0} %)"
    );
    let knee = sagittal(&r, kg, "r_knee");
    let early_knee = knee
        .iter()
        .filter(|(c, _)| *c < 0.3 * toe_off)
        .map(|x| x.1)
        .fold(f64::MIN, f64::max);
    assert!(
        early_knee > 0.2,
        "{manifest}: no knee extensor moment in early stance ({early_knee:.2})"
    );
    let hip = sagittal(&r, kg, "r_hip");
    let early_hip = hip
        .iter()
        .filter(|(c, _)| *c < 0.3 * toe_off)
        .map(|x| x.1)
        .fold(f64::MIN, f64::max);
    let late_hip = hip
        .iter()
        .filter(|(c, _)| *c > 0.6 * toe_off && *c < toe_off)
        .map(|x| x.1)
        .fold(f64::MAX, f64::min);
    assert!(
        early_hip > 0.2,
        "{manifest}: hip extensor moment in early stance {early_hip:.2}"
    );
    assert!(
        late_hip < -0.2,
        "{manifest}: hip flexor moment in late stance {late_hip:.2}"
    );
}

#[test]
fn opensim_subject01_moments_have_the_shape_of_normal_gait() {
    if shared_trials().is_none() {
        return;
    }
    normal_gait_shape("opensim-subject01.toml");
}

#[test]
fn opensim_rajagopal_moments_have_the_shape_of_normal_gait() {
    if shared_trials().is_none() {
        return;
    }
    normal_gait_shape("opensim-rajagopal-walk.toml");
}
