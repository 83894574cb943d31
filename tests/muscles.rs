//! Muscles and static optimization: moment arms from the Jacobian against finite
//! differences of the path length through the model's forward kinematics, moment-arm signs
//! against the anatomical actions of every muscle over the demo's range of motion, SINMF
//! optimality (KKT checked without clarabel), equations of motion at every solved frame,
//! reserves-only and strong-muscle limits, power-cone vs second-order-cone CIAMS,
//! infeasible frames reported, and both costs on the OpenSim shared trials.
#![allow(clippy::needless_range_loop)]

mod common;
#[allow(unused_imports)]
use common::ZipEq;
use common::{fixture, shared_trials};
use gaitlab::multibody::drivers::cardan_zxy;
use gaitlab::muscle::{MuscleGeometry, MuscleSettings, MuscleTables, path};
use gaitlab::optim::static_opt::{self, Cost, CostChoice, CubicCone, SoResult, SoSettings, SoStatus};
use gaitlab::pipeline::{Results, Settings, run};
use gaitlab::trial::{TrialSource, load_trial};
use std::sync::OnceLock;
use std::sync::atomic::AtomicBool;

fn demo() -> &'static Results {
    static R: OnceLock<Results> = OnceLock::new();
    R.get_or_init(common::demo_without_optimization)
}

/// The demo with gaitlab's sliding knees and both legs' muscles (86).
fn demo_both_sliding() -> &'static Results {
    static R: OnceLock<Results> = OnceLock::new();
    R.get_or_init(|| {
        let mut s = common::demo_settings(CostChoice::None);
        s.kinematics.knee = gaitlab::kinematics::KneeModel::Sliding;
        s.muscles.legs = gaitlab::muscle::hill::Legs::Both;
        run(&common::demo_trial(), &s, None, &AtomicBool::new(false)).unwrap()
    })
}

fn geo(r: &Results) -> &MuscleGeometry {
    r.muscles.as_ref().expect("muscle geometry")
}

fn so(r: &Results, cost: Cost, s: &SoSettings, ms: &MuscleSettings) -> SoResult {
    static_opt::solve(
        geo(r),
        r.motion.as_ref().unwrap(),
        r.dynamics.as_ref().unwrap(),
        cost,
        s,
        ms,
        &mut |_, _| true,
    )
    .unwrap()
}

#[test]
fn moment_arms_equal_minus_dl_dtheta_through_forward_kinematics() {
    moment_arms_by_finite_differences(demo(), 43);
    // Sliding knees (the centre moves with flexion) and the left leg's mirrored muscles.
    moment_arms_by_finite_differences(demo_both_sliding(), 86);
}

fn moment_arms_by_finite_differences(r: &Results, muscles: usize) {
    let (m, g) = (r.motion.as_ref().unwrap(), geo(r));
    assert_eq!(g.set.muscles.len(), muscles);
    let model = &m.calibrated.model;
    let t = &model.tables;
    let mut checked = 0;
    for n in (0..m.frames.len()).step_by(15) {
        let q = &m.solutions[n].q;
        let angles: Vec<_> = t
            .joints
            .iter()
            .map(|j| cardan_zxy(&(q.poses[j.proximal].a.transpose() * q.poses[j.distal].a)))
            .collect();
        let base = &q.poses[t.base];
        let fk = |angles: &[gaitlab::math::Vec3]| model.forward_kinematics(&base.r, &base.a, angles);
        // Forward kinematics reproduces the consistent configuration.
        for (a, b) in fk(&angles).poses.iter().zip_eq(&q.poses) {
            assert!((a.r - b.r).amax() < 1e-9);
        }
        for (k, d) in g.dofs.iter().enumerate() {
            let ax = t.joints[d.joint].driven_axes[k - g.dofs.iter().position(|x| x.joint == d.joint).unwrap()];
            for (mi, mu) in g.set.muscles.iter().enumerate() {
                let h = 1e-6;
                let mut plus = angles.clone();
                plus[d.joint][ax] += h;
                let mut minus = angles.clone();
                minus[d.joint][ax] -= h;
                let dl = (path::length(&mu.points, &fk(&plus)) - path::length(&mu.points, &fk(&minus))) / (2.0 * h);
                let fd_arm = -d.sign * dl;
                let arm = g.frames[n].moment_arms_m[(k, mi)];
                assert!(
                    (arm - fd_arm).abs() < 1e-7,
                    "frame {n} {} about {}: Jacobian {arm} m vs finite difference {fd_arm} m",
                    mu.key,
                    d.name
                );
                if !g.crosses(mi, k) {
                    assert!(
                        arm.abs() < 1e-12,
                        "{} does not cross {} but has arm {arm}",
                        mu.key,
                        d.name
                    );
                }
                checked += 1;
            }
        }
        // L̇_mt = J_m v against the length differentiated along v with the retraction.
        let v = &m.solutions[n].v;
        for (mi, mu) in g.set.muscles.iter().enumerate() {
            let h = 1e-6;
            let fd = (path::length(&mu.points, &q.retracted(&(v * h)))
                - path::length(&mu.points, &q.retracted(&(v * -h))))
                / (2.0 * h);
            let lv = g.frames[n].lmt_dot_m_per_s[mi];
            assert!((fd - lv).abs() < 1e-7, "{}: L̇_mt {lv} vs {fd}", mu.key);
        }
    }
    assert!(checked > muscles * 7 * 5);
}

#[test]
fn moment_arm_signs_agree_with_every_muscles_action_over_the_demo() {
    action_signs(demo(), false);
    // The left leg's mirrored muscles act the same way about the left DOFs (the left
    // clinical angles are mirrored too), with sliding knees.
    action_signs(demo_both_sliding(), true);
}

fn action_signs(r: &Results, left: bool) {
    let (m, g) = (r.motion.as_ref().unwrap(), geo(r));
    let mut tables = MuscleTables::load(&m.calibrated.model.tables).unwrap();
    if left {
        tables = tables.with_left_leg(&m.calibrated.model.tables).unwrap();
    }
    let mut covered = std::collections::BTreeSet::new();
    let mut failures = Vec::new();
    for a in &tables.actions {
        let mi = g.set.muscles.iter().position(|x| x.key == a.muscle).unwrap();
        let k = g.dofs.iter().position(|d| d.name == a.dof).unwrap();
        covered.insert(a.muscle.clone());
        let wrong: Vec<f64> = g
            .frames
            .iter()
            .zip_eq(&m.cycle_pct)
            .filter(|(f, _)| f.moment_arms_m[(k, mi)] * a.sign <= 0.0)
            .map(|(_, p)| *p)
            .collect();
        if !wrong.is_empty() {
            failures.push(format!(
                "{} {} sign {:+}: wrong at {} frames ({:.0}–{:.0} %) [{}]",
                a.muscle,
                a.dof,
                a.sign,
                wrong.len(),
                wrong[0],
                wrong[wrong.len() - 1],
                a.source
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert_eq!(
        covered.len(),
        if left { 86 } else { 43 },
        "every muscle has at least one tested action"
    );
}

fn check_solved_frames(res: &SoResult, what: &str) {
    for (n, f) in res.frames.iter().enumerate() {
        if matches!(f.status, SoStatus::Solved | SoStatus::SolvedWithReserves) {
            assert!(
                f.equation_residual_rel < 1e-6,
                "{what} frame {n}: residual {}",
                f.equation_residual_rel
            );
            assert!(
                f.activations.iter().all(|a| (0.0..=1.0).contains(a)),
                "{what} frame {n}"
            );
        }
    }
}

#[test]
fn demo_without_reserves_reports_infeasible_frames_and_with_reserves_solves_all() {
    let r = demo();
    let ms = MuscleSettings::default();
    let none = SoSettings {
        reserves: false,
        ..Default::default()
    };
    // Half-strength muscles (the MRI-volume strengths solve every demo frame on their own).
    let weak = MuscleSettings {
        f0_scale: 0.5,
        ..MuscleSettings::default()
    };
    let res = so(r, Cost::Sinmf, &none, &weak);
    assert_eq!(
        res.frames.len(),
        r.motion.as_ref().unwrap().frames.len(),
        "no frame dropped"
    );
    let infeasible: Vec<_> = res.frames.iter().filter(|f| f.status == SoStatus::Infeasible).collect();
    assert!(
        !infeasible.is_empty(),
        "F0 × 0.5 without reserves should leave unsolvable frames"
    );
    for f in &infeasible {
        assert!(
            f.activations.iter().all(|a| a.is_nan()),
            "no activations for an infeasible frame"
        );
        assert!(
            !f.unmet.is_empty(),
            "an infeasible frame names the equations it cannot meet"
        );
    }
    assert_eq!(res.count(SoStatus::SolverFailure), 0);
    check_solved_frames(&res, "sinmf without reserves");
    for cost in [Cost::Sinmf, Cost::Ciams] {
        let res = so(r, cost, &SoSettings::default(), &ms);
        assert_eq!(
            res.count(SoStatus::Solved) + res.count(SoStatus::SolvedWithReserves),
            res.frames.len(),
            "{cost:?} with reserves solves every frame"
        );
        check_solved_frames(&res, cost.key());
    }
}

/// KKT of min Σ w_m a_m² + W Σ r_k² s.t. E a + r = τ, 0 ≤ a ≤ 1, from the problem data only.
#[test]
fn sinmf_satisfies_the_kkt_conditions_checked_without_clarabel() {
    let r = demo();
    let g = geo(r);
    let (m, d) = (r.motion.as_ref().unwrap(), r.dynamics.as_ref().unwrap());
    let ms = MuscleSettings::default();
    use static_opt::SinmfForces;
    for (reserves, forces) in [
        (true, SinmfForces::Activation),
        (false, SinmfForces::Activation),
        (true, SinmfForces::Normalised),
        (false, SinmfForces::Normalised),
        (true, SinmfForces::Absolute),
        (false, SinmfForces::Absolute),
        (true, SinmfForces::Volume),
        (false, SinmfForces::Volume),
    ] {
        // Every DOF a muscle equation (the joint-carried ankle rows are checked by the
        // reserves-alone test below).
        let s = SoSettings {
            reserves,
            tolerance: 1e-10,
            ankle_dofs: static_opt::AnkleDofs::All,
            sinmf_forces: forces,
            ..Default::default()
        };
        let res = so(r, Cost::Sinmf, &s, &ms);
        let mut tested = 0;
        for n in (0..m.frames.len()).step_by(7) {
            let f = &res.frames[n];
            if !matches!(f.status, SoStatus::Solved | SoStatus::SolvedWithReserves) {
                continue;
            }
            let h = static_opt::hill_frame(g, &g.frames[n], &ms);
            let red = static_opt::reduced(g, &g.frames[n], &h, &d.frames[n].lambda);
            let nd = g.dofs.len();
            // Weights of the objective: a², (F/F0)² = (f_LV a)², F² in the solver's scaling, or V a²
            // (F_ref = 1000 N).
            // Volume: F0 L0 of each muscle over the set's mean, from the muscle table.
            let volumes: Vec<f64> = g.set.muscles.iter().map(|mu| mu.f0_n * mu.l0_m).collect();
            let mean_volume = volumes.iter().sum::<f64>() / volumes.len() as f64;
            let w: Vec<f64> = (0..h.flv.len())
                .map(|i| match forces {
                    SinmfForces::Volume => volumes[i] / mean_volume,
                    SinmfForces::Activation => 1.0,
                    SinmfForces::Normalised => h.flv[i].powi(2),
                    SinmfForces::Absolute => (h.f0_n[i] * h.flv[i] / s.reference_force_n).powi(2),
                })
                .collect();
            let a = &f.activations;
            let rv: Vec<f64> = g.dofs.iter().zip_eq(&f.reserve_nm).map(|(d, t)| -d.sign * t).collect();
            // Primal feasibility.
            for k in 0..nd {
                let lhs: f64 = (0..a.len()).map(|i| red.e[(k, i)] * a[i]).sum::<f64>() + rv[k];
                assert!((lhs - red.tau[k]).abs() < 1e-6 * red.tau.amax().max(1.0));
            }
            // Multipliers ν of the equalities, by least squares over the stationarity rows of
            // the free variables: strictly interior activations (2 w a + Eᵀν = 0) and the
            // reserves (2 W r + ν = 0).
            let interior: Vec<usize> = (0..a.len()).filter(|&i| a[i] > 1e-4 && a[i] < 1.0 - 1e-4).collect();
            let nrows = interior.len() + if reserves { nd } else { 0 };
            let mut at = nalgebra::DMatrix::zeros(nrows, nd);
            let mut rhs = nalgebra::DVector::zeros(nrows);
            for (row, &i) in interior.iter().enumerate() {
                for k in 0..nd {
                    at[(row, k)] = red.e[(k, i)];
                }
                rhs[row] = -2.0 * w[i] * a[i];
            }
            if reserves {
                for k in 0..nd {
                    at[(interior.len() + k, k)] = 1.0;
                    rhs[interior.len() + k] = -2.0 * s.reserve_weight * rv[k];
                }
            }
            let nu = at.clone().svd(true, true).solve(&rhs, 1e-12).unwrap();
            let fit = (&at * &nu - &rhs).amax();
            assert!(
                fit < 1e-3 * rhs.amax().max(1e-6),
                "frame {n}: stationarity of the free variables fails by {fit}"
            );
            let gscale = (0..a.len())
                .map(|i| 2.0 * w[i] * a[i] + (0..nd).map(|k| (red.e[(k, i)] * nu[k]).abs()).sum::<f64>())
                .fold(0.0, f64::max);
            for i in 0..a.len() {
                // Stationarity: 2 w a + Eᵀν − μ_lo + μ_hi = 0 with μ ≥ 0 complementary.
                let terms: Vec<f64> = (0..nd).map(|k| red.e[(k, i)] * nu[k]).collect();
                let gi = 2.0 * w[i] * a[i] + terms.iter().sum::<f64>();
                let tol = 1e-3 * (2.0 * w[i] * a[i] + terms.iter().map(|x| x.abs()).sum::<f64>()) + 1e-5 * gscale;
                if a[i] > 1e-4 && a[i] < 1.0 - 1e-4 {
                    assert!(gi.abs() < tol, "frame {n} muscle {i}: interior gradient {gi}");
                } else if a[i] <= 1e-4 {
                    assert!(gi > -tol, "frame {n} muscle {i} at 0: gradient {gi} (should be ≥ 0)");
                } else {
                    assert!(gi < tol, "frame {n} muscle {i} at 1: gradient {gi} (should be ≤ 0)");
                }
            }
            tested += 1;
        }
        assert!(tested >= 5, "tested {tested} frames (reserves {reserves})");
    }
}

#[test]
fn reserves_alone_reproduce_the_driver_torques_and_strong_muscles_need_none() {
    let r = demo();
    let s = SoSettings::default();
    // Muscles that can produce no force: the reserves are the determinate driver torques.
    let weak = MuscleSettings {
        f0_scale: 1e-9,
        passive: false,
        ..Default::default()
    };
    let res = so(r, Cost::Sinmf, &s, &weak);
    for f in &res.frames {
        // Reserve plus joint-carried moment (the ankle's inversion and axial rotation by
        // default) is the driver torque on every DOF.
        for ((r, j), t) in f
            .reserve_nm
            .iter()
            .zip_eq(&f.joint_carried_nm)
            .zip_eq(&f.driver_torque_nm)
        {
            assert!(
                (r + j - t).abs() < 1e-5 + 1e-7 * t.abs(),
                "reserve {r} + joint {j} vs driver {t}"
            );
        }
        assert!(f.reserve_nm[5] == 0.0 && f.reserve_nm[6] == 0.0);
    }
    // Muscles 100 × stronger (no passive forces): the reserves vanish.
    let strong = MuscleSettings {
        f0_scale: 100.0,
        passive: false,
        ..Default::default()
    };
    for cost in [Cost::Sinmf, Cost::Ciams] {
        let res = so(r, cost, &s, &strong);
        let worst = res
            .frames
            .iter()
            .flat_map(|f| f.reserve_nm.iter().map(|r| r.abs()))
            .fold(0.0, f64::max);
        assert!(worst < 0.05, "{cost:?}: largest reserve {worst} N·m with F0 × 100");
        assert_eq!(res.count(SoStatus::Solved), res.frames.len(), "{cost:?}");
    }
}

#[test]
fn ciams_power_cones_and_second_order_cones_agree() {
    let r = demo();
    let ms = MuscleSettings::default();
    let p = so(r, Cost::Ciams, &SoSettings::default(), &ms);
    let q = so(
        r,
        Cost::Ciams,
        &SoSettings {
            cubic_cone: CubicCone::Soc,
            ..Default::default()
        },
        &ms,
    );
    let g = geo(r);
    let mut compared = 0;
    for (n, (a, b)) in p.frames.iter().zip_eq(&q.frames).enumerate() {
        assert_eq!(a.status, b.status, "frame {n}");
        // Within the reduced accuracy of an AlmostSolved frame only the objective is compared.
        assert!(
            (a.objective - b.objective).abs() <= 1e-3 * a.objective.abs().max(1e-9),
            "frame {n}"
        );
        if a.solver_status.is_almost() || b.solver_status.is_almost() {
            continue;
        }
        // Compare forces: a muscle with no force capacity (f_L f_V ≈ 0) has an activation
        // that only the 1e-8 regularisation fixes.
        for (i, (x, y)) in a.fibre_force_n.iter().zip_eq(&b.fibre_force_n).enumerate() {
            let f0 = g.set.muscles[i].f0_n;
            assert!(
                (x - y).abs() < 1e-3 * f0,
                "frame {n} muscle {i}: power {x} N vs SOC {y} N"
            );
        }
        assert!(
            (a.objective - b.objective).abs() <= 2e-4 * a.objective.abs().max(1e-9),
            "frame {n}: {} {} vs {} {}",
            a.objective,
            a.solver_status,
            b.objective,
            b.solver_status
        );
        compared += 1;
    }
    assert!(
        compared * 10 >= p.frames.len() * 8,
        "only {compared} frames fully solved by both"
    );
}

#[test]
fn both_costs_run_to_the_end_on_the_opensim_trials() {
    let Some(_) = shared_trials() else { return };
    for name in ["opensim-subject01.toml", "opensim-rajagopal-walk.toml"] {
        let t = load_trial(&TrialSource::resolve(&fixture(name)).unwrap(), &Default::default()).unwrap();
        let mut s = Settings::default();
        s.optimization.cost = CostChoice::Both;
        let r = run(&t, &s, None, &AtomicBool::new(false)).unwrap();
        assert_eq!(r.optimization.len(), 2);
        for res in &r.optimization {
            assert_eq!(res.frames.len(), r.motion.as_ref().unwrap().frames.len());
            assert_eq!(
                res.count(SoStatus::Infeasible) + res.count(SoStatus::SolverFailure),
                0,
                "{name}"
            );
            check_solved_frames(res, name);
            eprintln!(
                "{name} {}: {} solved, {} with reserves",
                res.cost.key(),
                res.count(SoStatus::Solved),
                res.count(SoStatus::SolvedWithReserves)
            );
        }
    }
}
