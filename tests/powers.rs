//! Joint powers checked by the work–energy balance of the whole body: at every frame,
//! d(T + V)/dt = Σ joint powers + the power of the ground reactions + the power of the
//! residual wrench on the base (the joint reaction forces do no work: the joint centres
//! coincide; with gaitlab's default sliding knees the knee force also works on the slide,
//! which the knee's power includes). T, V and their rates come from the consistent v and v̇,
//! not from finite differences, so the balance holds to the solver's precision.

mod common;
#[allow(unused_imports)]
use common::ZipEq;

use gaitlab::math::Vec3;
use gaitlab::multibody::{omega, rdot};

#[test]
fn joint_powers_close_the_work_energy_balance_of_the_demo() {
    for knee in [
        gaitlab::kinematics::KneeModel::Hinge,
        gaitlab::kinematics::KneeModel::Sliding,
    ] {
        let mut s = common::demo_settings(gaitlab::optim::CostChoice::None);
        s.kinematics.knee = knee;
        let r = gaitlab::pipeline::run(&common::demo_trial(), &s, None, &Default::default()).unwrap();
        balance(&r, knee);
    }
}

fn balance(r: &gaitlab::pipeline::Results, knee: gaitlab::kinematics::KneeModel) {
    let (m, d) = (r.motion.as_ref().unwrap(), r.dynamics.as_ref().unwrap());
    let model = &m.calibrated.model;
    let base = model.tables.base;
    let g = Vec3::new(0.0, -9.81, 0.0);
    let mut worst: f64 = 0.0;
    let mut scale: f64 = 0.0;
    for (sol, f) in m.solutions.iter().zip_eq(&d.frames) {
        let (v, vd) = (&sol.v, &sol.vdot);
        // d(T + V)/dt = Σ m v·(a − g) + ω'·J ω̇'.
        let energy_rate: f64 = model
            .bodies
            .iter()
            .enumerate()
            .map(|(k, b)| {
                let (w, wd) = (omega(v, k), omega(vd, k));
                b.mass_kg * rdot(v, k).dot(&(rdot(vd, k) - g)) + w.dot(&b.inertia.component_mul(&wd))
            })
            .sum();
        let joints: f64 = f.joints.iter().map(|j| j.power_w).sum();
        let ground: f64 = f
            .reactions
            .iter()
            .map(|rx| {
                let pose = &sol.q.poses[rx.body];
                let w = pose.a * omega(v, rx.body);
                let v_cop = rdot(v, rx.body) + w.cross(&(rx.cop - pose.r));
                rx.force.dot(&v_cop) + rx.free_moment * w.y
            })
            .sum();
        let pose = &sol.q.poses[base];
        let residual = f.residual_force.dot(&rdot(v, base)) + f.residual_moment.dot(&(pose.a * omega(v, base)));
        worst = worst.max((energy_rate - joints - ground - residual).abs());
        scale = scale.max(energy_rate.abs()).max(joints.abs());
    }
    assert!(
        scale > 50.0,
        "the demo's power flows are of a walking adult ({scale} W)"
    );
    assert!(
        worst < 1e-6 * scale,
        "{knee:?} knees: work–energy balance off by {worst} W (scale {scale} W)"
    );
}
