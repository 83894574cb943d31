//! The stage chain: re-running only the optimization (what the TUI does when the cost, F0
//! scale, reserves or passive setting change) gives exactly the numbers of a full run, on
//! the demo and on subject01; and the block-tree factorisation of Φ_q solves what a dense
//! LU solves.

mod common;
#[allow(unused_imports)]
use common::ZipEq;

use common::{demo_settings, demo_trial, fixture, shared_trials};
use gaitlab::optim::CostChoice;
use gaitlab::pipeline::{Results, Settings, optimize, run};
use std::sync::atomic::AtomicBool;

fn same_bits(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

fn assert_same_optimization(full: &Results, reopt: &Results, what: &str) {
    assert_eq!(full.optimization.len(), reopt.optimization.len(), "{what}: costs");
    for (a, b) in full.optimization.iter().zip_eq(&reopt.optimization) {
        assert_eq!(a.cost, b.cost);
        for (n, (fa, fb)) in a.frames.iter().zip_eq(&b.frames).enumerate() {
            assert_eq!(fa.status, fb.status, "{what}: frame {n} status");
            assert_eq!(fa.solver_status, fb.solver_status, "{what}: frame {n} solver status");
            assert_eq!(fa.iterations, fb.iterations, "{what}: frame {n} iterations");
            assert!(same_bits(fa.objective, fb.objective), "{what}: frame {n} objective");
            for (x, y) in fa
                .activations
                .iter()
                .chain(&fa.fibre_force_n)
                .chain(&fa.reserve_nm)
                .zip(fb.activations.iter().chain(&fb.fibre_force_n).chain(&fb.reserve_nm))
            {
                assert!(same_bits(*x, *y), "{what}: frame {n}: {x} vs {y}");
            }
        }
    }
    let (ga, gb) = (full.muscles.as_ref().unwrap(), reopt.muscles.as_ref().unwrap());
    for (fa, fb) in ga.frames.iter().zip_eq(&gb.frames) {
        assert!(
            fa.moment_arms_m
                .iter()
                .zip_eq(fb.moment_arms_m.iter())
                .all(|(x, y)| same_bits(*x, *y))
        );
    }
    let wa: Vec<_> = full
        .warnings
        .iter()
        .map(|w| (w.stage, w.code, w.message.clone()))
        .collect();
    let wb: Vec<_> = reopt
        .warnings
        .iter()
        .map(|w| (w.stage, w.code, w.message.clone()))
        .collect();
    assert_eq!(wa, wb, "{what}: the same warnings, none left over from the first cost");
}

fn check_reoptimization(trial: &gaitlab::trial::Trial, base: Settings, what: &str) {
    let cancel = AtomicBool::new(false);
    let first = run(trial, &base, None, &cancel).unwrap();
    for change in ["cost", "f0 scale", "reserves"] {
        let mut s = base.clone();
        match change {
            "cost" => s.optimization.cost = CostChoice::Ciams,
            "f0 scale" => s.muscles.f0_scale = 1.5,
            _ => s.optimization.reserves = !s.optimization.reserves,
        }
        let full = run(trial, &s, None, &cancel).unwrap();
        let mut reopt = first.clone();
        optimize(&mut reopt, &s, None, &cancel).unwrap();
        assert_eq!(reopt.settings, full.settings, "{what}, {change}: settings recorded");
        assert_same_optimization(&full, &reopt, &format!("{what}, {change}"));
    }
}

#[test]
fn optimization_only_rerun_equals_a_full_run_on_the_demo() {
    check_reoptimization(&demo_trial(), demo_settings(CostChoice::Sinmf), "demo");
}

#[test]
fn optimization_only_rerun_equals_a_full_run_on_subject01() {
    if shared_trials().is_none() {
        return;
    }
    let m = fixture("opensim-subject01.toml");
    let t =
        gaitlab::trial::load_trial(&gaitlab::trial::TrialSource::resolve(&m).unwrap(), &Default::default()).unwrap();
    let s = Settings::for_trial(&t).unwrap();
    check_reoptimization(&t, s, "subject01");
}

#[test]
fn tree_factorisation_solves_what_dense_lu_solves() {
    let r = common::demo_without_optimization();
    let m = r.motion.as_ref().unwrap();
    assert!(m.workspace.pattern.is_some(), "the model's constraints form a tree");
    for (n, sol) in m.solutions.iter().enumerate().step_by(7) {
        let f = sol.factor.as_ref().unwrap();
        assert!(f.is_tree(), "frame {n}: tree factorisation used");
        let j = &sol.jacobian;
        let b = nalgebra::DVector::from_fn(j.nrows(), |i, _| ((i * 7919) % 97) as f64 / 97.0 - 0.5);
        let lu = j.clone().lu();
        let (x, x_ref) = (f.solve(&b).unwrap(), lu.solve(&b).unwrap());
        let y = f.solve_transpose(&b).unwrap();
        let y_ref = j.transpose().lu().solve(&b).unwrap();
        let scale = x_ref.amax().max(y_ref.amax());
        assert!((&x - &x_ref).amax() < 1e-12 * scale, "frame {n}: Φ_q x = b");
        assert!((&y - &y_ref).amax() < 1e-12 * scale, "frame {n}: Φ_qᵀ y = b");
        assert!(
            (j * &x - &b).amax() < 1e-12 && (j.tr_mul(&y) - &b).amax() < 1e-12,
            "frame {n}: residuals"
        );
    }
}

#[test]
fn condition_from_the_gram_matrix_equals_the_svd() {
    use gaitlab::multibody::solve::{rank_and_condition, rank_and_condition_svd};
    let r = common::demo_without_optimization();
    let m = r.motion.as_ref().unwrap();
    for (n, sol) in m.solutions.iter().enumerate() {
        let (rank, cond) = rank_and_condition(&sol.jacobian);
        let (rank_svd, cond_svd) = rank_and_condition_svd(&sol.jacobian);
        assert_eq!(rank, rank_svd, "frame {n}");
        assert!(
            ((cond - cond_svd) / cond_svd).abs() < 1e-12,
            "frame {n}: {cond} vs {cond_svd}"
        );
        assert_eq!(m.quality[n].condition, Some(cond), "frame {n}: the report's value");
    }
    // Badly conditioned and singular matrices go to the SVD (the Gram would square κ).
    let mut a = nalgebra::DMatrix::<f64>::identity(6, 6);
    a[(5, 5)] = 1e-7;
    let (rank, cond) = rank_and_condition(&a);
    assert_eq!(rank, 6);
    assert!((cond / 1e7 - 1.0).abs() < 1e-9, "{cond}");
    a[(5, 5)] = 0.0;
    let (rank, cond) = rank_and_condition(&a);
    assert_eq!((rank, cond), (5, f64::INFINITY));
}
