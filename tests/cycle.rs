//! The whole-cycle muscle solve (`optimization.solve = cycle`): the KKT conditions of the
//! assembled conic problem recomputed here from its data, the cones' membership of the slacks
//! and duals, the equations of motion at every frame, the activation-dynamics bounds checked
//! on the output activations from the frame times alone, the periodic wrap, the limit of
//! instantaneous activation (= frame-by-frame static optimization), and on the Rajagopal
//! trial the EMG-informed mode with every channel held out in turn.
#![allow(clippy::needless_range_loop)]

mod common;
use gaitlab::optim::cycle::{self, ProblemSnapshot};
use gaitlab::optim::static_opt::{self, Cost, SoSettings, SoStatus};
use gaitlab::pipeline::Results;
use gaitlab::settings::{CostVariable, EmgHoldout, SolveMode};
use std::sync::OnceLock;

fn demo() -> &'static Results {
    static R: OnceLock<Results> = OnceLock::new();
    R.get_or_init(common::demo_without_optimization)
}

/// The demo analysed with both legs' muscles, without optimization.
fn demo_both_legs() -> &'static Results {
    static R: OnceLock<Results> = OnceLock::new();
    R.get_or_init(|| {
        let mut st = common::demo_settings(gaitlab::optim::CostChoice::None);
        st.muscles.legs = gaitlab::muscle::hill::Legs::Both;
        gaitlab::pipeline::run(&common::demo_trial(), &st, None, &Default::default()).unwrap()
    })
}

/// The muscle geometry, motion and dynamics of analysed results.
fn parts(
    r: &Results,
) -> (
    &gaitlab::muscle::MuscleGeometry,
    &gaitlab::kinematics::Motion,
    &gaitlab::dynamics::inverse::Dynamics,
) {
    (
        r.muscles.as_ref().unwrap(),
        r.motion.as_ref().unwrap(),
        r.dynamics.as_ref().unwrap(),
    )
}

/// The largest activation difference between two solutions of the same frames.
fn largest_activation_difference(a: &[static_opt::SoFrame], b: &[static_opt::SoFrame]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(a, b)| a.activations.iter().zip(&b.activations).map(|(x, y)| (x - y).abs()))
        .fold(0.0, f64::max)
}

fn period_s(r: &Results) -> Option<f64> {
    r.prepared
        .cycle
        .as_ref()
        .filter(|c| !c.is_stance())
        .map(|c| c.end_s - c.start_s)
}

/// P x, A x and Aᵀ z of a snapshot, P stored as its upper triangle.
fn products(p: &ProblemSnapshot) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = p.x.len();
    let (mut px, mut ax, mut atz) = (vec![0.0; n], vec![0.0; p.b.len()], vec![0.0; n]);
    for c in 0..n {
        for k in p.p.colptr[c]..p.p.colptr[c + 1] {
            let r = p.p.rowval[k];
            assert!(r <= c, "P must be upper triangular");
            px[r] += p.p.nzval[k] * p.x[c];
            if r != c {
                px[c] += p.p.nzval[k] * p.x[r];
            }
        }
        for k in p.a.colptr[c]..p.a.colptr[c + 1] {
            ax[p.a.rowval[k]] += p.a.nzval[k] * p.x[c];
            atz[c] += p.a.nzval[k] * p.z[p.a.rowval[k]];
        }
    }
    (px, ax, atz)
}

/// KKT of min ½xᵀPx + qᵀx, Ax + s = b, s ∈ K = {0}ᵐ¹ × ℝ₊ᵐ² × K_pow(1/3)ᵐ³ × SOC(3)ᵐ⁴ from the data:
/// stationarity, primal feasibility, s ∈ K, z ∈ K*, complementarity.
fn assert_kkt(p: &ProblemSnapshot, what: &str) {
    let (px, ax, atz) = products(p);
    let amax = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let scale = 1.0 + amax(&px).max(amax(&p.q)).max(amax(&atz));
    let dual = (0..p.x.len())
        .map(|i| (px[i] + p.q[i] + atz[i]).abs())
        .fold(0.0, f64::max);
    assert!(dual < 1e-6 * scale, "{what}: stationarity {dual} (scale {scale})");
    let primal = (0..p.b.len())
        .map(|i| (ax[i] + p.s[i] - p.b[i]).abs())
        .fold(0.0, f64::max);
    assert!(primal < 1e-7 * (1.0 + amax(&p.b)), "{what}: primal residual {primal}");
    let (z0, n1) = (p.zero_rows, p.nonnegative_rows);
    for i in 0..z0 {
        assert!(p.s[i].abs() < 1e-9, "{what}: zero-cone slack {i} = {}", p.s[i]);
    }
    for i in z0..z0 + n1 {
        assert!(
            p.s[i] >= -1e-9 && p.z[i] >= -1e-9,
            "{what}: row {i} s {} z {}",
            p.s[i],
            p.z[i]
        );
    }
    let alpha: f64 = 1.0 / 3.0;
    for c in 0..p.power_cones {
        let i = z0 + n1 + 3 * c;
        let (s, z) = (&p.s[i..i + 3], &p.z[i..i + 3]);
        // K_pow(α) = {x^α y^(1−α) ≥ |w|, x, y ≥ 0}; its dual {(u/α)^α (v/(1−α))^(1−α) ≥ |w|}.
        assert!(s[0] >= -1e-9 && s[1] >= -1e-9, "{what}: power cone {c} slack {s:?}");
        let primal_cone = s[0].max(0.0).powf(alpha) * s[1].max(0.0).powf(1.0 - alpha) - s[2].abs();
        assert!(primal_cone > -1e-7, "{what}: slack outside its power cone {c}: {s:?}");
        let dual_cone =
            (z[0].max(0.0) / alpha).powf(alpha) * (z[1].max(0.0) / (1.0 - alpha)).powf(1.0 - alpha) - z[2].abs();
        assert!(dual_cone > -1e-7, "{what}: dual outside the dual power cone {c}: {z:?}");
    }
    for c in 0..p.second_order_cones {
        let i = z0 + n1 + 3 * p.power_cones + 3 * c;
        let (s, z) = (&p.s[i..i + 3], &p.z[i..i + 3]);
        // The second-order cone is self-dual: x0 ≥ ‖(x1, x2)‖ for slack and dual alike.
        assert!(
            s[0] - s[1].hypot(s[2]) > -1e-7,
            "{what}: slack outside its SOC {c}: {s:?}"
        );
        assert!(
            z[0] - z[1].hypot(z[2]) > -1e-7,
            "{what}: dual outside its SOC {c}: {z:?}"
        );
    }
    let gap: f64 = p.s.iter().zip(&p.z).map(|(s, z)| s * z).sum();
    let xpx: f64 = px.iter().zip(&p.x).map(|(a, b)| a * b).sum();
    let qx: f64 = p.q.iter().zip(&p.x).map(|(a, b)| a * b).sum();
    assert!(
        gap.abs() < 1e-6 * (1.0 + xpx.abs() + qx.abs()),
        "{what}: complementarity {gap}"
    );
    // The solver's own summary agrees with this one.
    let k = cycle::kkt_residual(p);
    assert!(k.stationarity_rel < 1e-6 && k.primal_rel < 1e-7, "{what}: {k:?}");
}

/// The activations obey −ā/τ_deact ≤ ȧ ≤ (1 − ā)/τ_act between consecutive frames (midpoint
/// rule), from the frame times and time constants alone; the excitations lie in [0, 1].
fn assert_activation_dynamics(times: &[f64], a: &[Vec<f64>], e: &[Vec<f64>], s: &SoSettings, what: &str) {
    let (ta, td) = (s.activation_time_constant_s, s.deactivation_time_constant_s);
    let mut rising_fastest: f64 = 0.0;
    for k in 0..times.len() - 1 {
        let dt = times[k + 1] - times[k];
        for m in 0..a[k].len() {
            let (a0, a1) = (a[k][m], a[k + 1][m]);
            let (mean, rate) = (0.5 * (a0 + a1), (a1 - a0) / dt);
            assert!(
                rate <= (1.0 - mean) / ta + 1e-6 / dt,
                "{what}: muscle {m} rises too fast at frame {k}"
            );
            assert!(
                rate >= -mean / td - 1e-6 / dt,
                "{what}: muscle {m} falls too fast at frame {k}"
            );
            rising_fastest = rising_fastest.max(rate * ta / (1.0 - mean).max(1e-9));
        }
    }
    for row in e {
        assert!(
            row.iter().all(|x| (0.0..=1.0).contains(x)),
            "{what}: excitation outside [0, 1]"
        );
    }
    assert!(rising_fastest > 0.0, "{what}: no activation ever rises");
}

fn solve_demo(cost: Cost, s: &SoSettings) -> (static_opt::SoResult, Vec<ProblemSnapshot>) {
    let r = demo();
    let (geo, m, d) = parts(r);
    let ms = gaitlab::muscle::MuscleSettings::default();
    let (so, problems) = cycle::solve_detailed(geo, m, d, cost, (s, &ms), period_s(r), &[]).unwrap();
    // The library entry point solves the same problem.
    let plain = cycle::solve(geo, m, d, cost, s, &ms, period_s(r), &[]).unwrap();
    for (a, b) in so.frames.iter().zip(&plain.frames) {
        for (x, y) in a.activations.iter().zip(&b.activations) {
            assert!((x - y).abs() < 1e-9);
        }
    }
    (so, problems)
}

#[test]
fn whole_cycle_solutions_satisfy_kkt_equations_of_motion_and_activation_dynamics() {
    let r = demo();
    let m = r.motion.as_ref().unwrap();
    for (cost, variable) in [
        (Cost::Sinmf, CostVariable::Activation),
        (Cost::Sinmf, CostVariable::Excitation),
        (Cost::Ciams, CostVariable::Activation),
    ] {
        let s = SoSettings {
            solve: SolveMode::Cycle,
            cost_variable: variable,
            ..Default::default()
        };
        let what = format!("{cost:?} of the {variable:?}");
        let (so, problems) = solve_demo(cost, &s);
        assert_eq!(problems.len(), 1, "one leg: one problem");
        assert_kkt(&problems[0], &what);
        let report = so.cycle.as_ref().unwrap();
        assert!(report.periodic, "{what}: the demo's stride closes on itself");
        assert_eq!(report.intervals, m.frames.len(), "{what}: n − 1 intervals and the wrap");
        // The excitation cost's passes (rate signs re-read) end on a stopping rule.
        assert!(
            report.settled,
            "{what}: {} passes, {} sign changes",
            report.passes, report.sign_changes_last_pass
        );
        for (n, f) in so.frames.iter().enumerate() {
            assert!(
                matches!(f.status, SoStatus::Solved | SoStatus::SolvedWithReserves),
                "{what}: frame {n} {:?}",
                f.status
            );
            assert!(
                f.equation_residual_rel < 1e-6,
                "{what}: frame {n} residual {}",
                f.equation_residual_rel
            );
        }
        let a: Vec<Vec<f64>> = so.frames.iter().map(|f| f.activations.clone()).collect();
        assert_activation_dynamics(&m.times, &a, so.excitations.as_ref().unwrap(), &s, &what);
        // The wrap: the last frame leads into the frame one period after the first.
        let period = period_s(r).unwrap();
        let last = m.times.len() - 1;
        let j = (0..last)
            .find(|&j| m.times[j] + period >= m.times[last] - 1e-9)
            .unwrap();
        let dt = m.times[j] + period - m.times[last];
        for k in 0..a[0].len() {
            let (a0, a1) = (a[last][k], a[j][k]);
            if dt < 1e-6 {
                assert!((a0 - a1).abs() < 1e-6, "{what}: muscle {k} not periodic");
            } else {
                let (mean, rate) = (0.5 * (a0 + a1), (a1 - a0) / dt);
                assert!(rate <= (1.0 - mean) / s.activation_time_constant_s + 1e-6 / dt);
                assert!(rate >= -mean / s.deactivation_time_constant_s - 1e-6 / dt);
            }
        }
    }
}

/// With time constants far below the frame interval the rate bounds never bind: the cycle's
/// optimum is every frame's own, the static optimization's.
#[test]
fn instantaneous_activation_gives_the_frame_by_frame_solution() {
    let r = demo();
    let (geo, m, d) = parts(r);
    let ms = gaitlab::muscle::MuscleSettings::default();
    for cost in [Cost::Sinmf, Cost::Ciams] {
        let s = SoSettings {
            solve: SolveMode::Cycle,
            cost_variable: CostVariable::Activation,
            activation_time_constant_s: 1e-6,
            deactivation_time_constant_s: 1e-6,
            ..Default::default()
        };
        let frames = static_opt::solve(geo, m, d, cost, &s, &ms, &mut |_, _| true).unwrap();
        let (whole, _) = solve_demo(cost, &s);
        let worst = largest_activation_difference(&frames.frames, &whole.frames);
        assert!(worst < 2e-3, "{cost:?}: largest activation difference {worst}");
        // Slower muscles change the answer (the bounds bind somewhere).
        let slow = SoSettings {
            activation_time_constant_s: 0.015,
            deactivation_time_constant_s: 0.06,
            ..s
        };
        let (lagged, _) = solve_demo(cost, &slow);
        let moved = largest_activation_difference(&frames.frames, &lagged.frames);
        assert!(moved > 0.01, "{cost:?}: activation dynamics changed nothing ({moved})");
    }
}

/// `cubic_cone = soc` (two rotated second-order cones per muscle and frame instead of a
/// power cone) is the same whole-cycle CIAMS problem: the same activations and cost.
#[test]
fn ciams_over_the_whole_cycle_is_the_same_with_second_order_cones() {
    use gaitlab::optim::CubicCone;
    let power = SoSettings {
        solve: SolveMode::Cycle,
        ..Default::default()
    };
    let soc = SoSettings {
        cubic_cone: CubicCone::Soc,
        ..power
    };
    let (a, pa) = solve_demo(Cost::Ciams, &power);
    let (b, pb) = solve_demo(Cost::Ciams, &soc);
    assert!(
        pa[0].power_cones > 0 && pa[0].second_order_cones == 0,
        "power cones by default"
    );
    assert_eq!(pb[0].power_cones, 0, "no power cone with cubic_cone = soc");
    assert_eq!(
        pb[0].second_order_cones,
        2 * pa[0].power_cones,
        "two SOCs per power cone"
    );
    let worst = largest_activation_difference(&a.frames, &b.frames);
    assert!(worst < 2e-3, "largest activation difference {worst}");
    let cost = |r: &static_opt::SoResult| r.frames.iter().map(|f| f.objective).sum::<f64>();
    let (ca, cb) = (cost(&a), cost(&b));
    assert!((ca - cb).abs() <= 1e-3 * ca.abs(), "cost {ca} (power) vs {cb} (SOC)");
}

/// `Ends::masked`: a frame whose leg's kinetics step (a marker jump) is decoupled from its
/// neighbours — with either cost variable its activations are the frame-by-frame static
/// optimization's of that frame and its excitation is its activation — while the frames
/// around it keep their activation dynamics, and the report counts it.
#[test]
fn a_masked_frame_is_solved_on_its_own() {
    let r = demo();
    let (geo, m, d) = parts(r);
    let ms = gaitlab::muscle::MuscleSettings::default();
    let n = m.frames.len();
    let k = n / 2;
    let joints = m.calibrated.model.tables.joints.len();
    let mut masked = vec![vec![false; joints]; n];
    masked[k] = vec![true; joints];
    for variable in [CostVariable::Activation, CostVariable::Excitation] {
        let s = SoSettings {
            solve: SolveMode::Cycle,
            cost_variable: variable,
            ..Default::default()
        };
        let ends = cycle::Ends {
            period_s: period_s(r),
            free_joints: Vec::new(),
            masked: masked.clone(),
        };
        let so = cycle::solve(geo, m, d, Cost::Sinmf, &s, &ms, ends, &[]).unwrap();
        let frames = static_opt::solve(geo, m, d, Cost::Sinmf, &s, &ms, &mut |_, _| true).unwrap();
        let report = so.cycle.as_ref().unwrap();
        assert_eq!(report.decoupled_frames, 1);
        assert!(report.periodic, "{variable:?}: the wrap does not touch frame {k}");
        let worst = largest_activation_difference(&frames.frames[k..=k], &so.frames[k..=k]);
        assert!(
            worst < 2e-3,
            "{variable:?}: frame {k} differs from its own static optimization by {worst}"
        );
        let coupled = largest_activation_difference(&frames.frames[k - 2..=k - 1], &so.frames[k - 2..=k - 1]);
        assert!(
            coupled > 2e-3,
            "{variable:?}: its neighbours look decoupled too ({coupled})"
        );
        let e = so.excitations.as_ref().unwrap();
        for (x, y) in e[k].iter().zip(&so.frames[k].activations) {
            assert!((x - y.clamp(0.0, 1.0)).abs() < 1e-12);
        }
        // The intervals that do not touch frame k keep the activation-dynamics bounds.
        let a: Vec<Vec<f64>> = so.frames.iter().map(|f| f.activations.clone()).collect();
        assert_activation_dynamics(&m.times[..k], &a[..k], &e[..k], &s, "before the masked frame");
    }
}

/// On a capture with a marker jump (the OpenSim walking2 C3D: LTH1, LLFC, LMFC jump at 2.464 s)
/// the whole-cycle solve of both legs confines the reserves the jump's frames need to them
/// and the few frames beside them, as frame by frame (without the decoupling they reach the
/// stride's first frame, 1.4 N·m; before the legs' free ends too, 64 frames over 0–27 % and
/// 84–100 % of the stride, against frame by frame's 6).
#[test]
fn a_marker_jump_does_not_spread_reserves_over_the_cycle() {
    let Some(r) = walking2(|st| {
        st.muscles.legs = gaitlab::muscle::hill::Legs::Both;
        st.optimization.solve = SolveMode::Cycle;
    }) else {
        return;
    };
    let m = r.motion.as_ref().unwrap();
    let jump: Vec<usize> = (0..m.times.len())
        .filter(|&n| {
            r.kinetics_mask.runs.iter().any(|run| {
                run.reason == gaitlab::dynamics::consistency::MaskReason::MarkerJump
                    && (run.start_s - 1e-9..=run.end_s + 1e-9).contains(&m.times[n])
            })
        })
        .collect();
    assert!(!jump.is_empty(), "the jump is masked");
    let so = &r.optimization[0];
    for (n, f) in so.frames.iter().enumerate() {
        let largest = f.reserve_nm.iter().fold(0.0_f64, |a, x| a.max(x.abs()));
        let near = jump.iter().any(|&j| j.abs_diff(n) <= 6);
        assert!(
            near || largest <= 1.0,
            "frame {n} ({:.3} s): reserve {largest} N·m",
            m.times[n]
        );
    }
    assert!(so.cycle.as_ref().unwrap().decoupled_frames >= jump.len());
}

/// Compliant tendons over the whole cycle: static optimization's fixed point with a
/// whole-cycle solve per pass. It converges, keeps the equations of motion and the
/// activation-dynamics bounds, stretches the loaded tendons (shorter fibres than rigid), and
/// with instantaneous activation ends where the frame-by-frame fixed point ends.
#[test]
fn compliant_tendons_over_the_whole_cycle_converge_to_the_frames_fixed_point() {
    let r = demo();
    let (geo, m, d) = parts(r);
    let rigid = gaitlab::muscle::MuscleSettings::default();
    let compliant = gaitlab::muscle::MuscleSettings {
        tendon: gaitlab::settings::Tendon::Compliant,
        ..rigid
    };
    let s = SoSettings {
        solve: SolveMode::Cycle,
        ..Default::default()
    };
    let stiff = cycle::solve(geo, m, d, Cost::Sinmf, &s, &rigid, period_s(r), &[]).unwrap();
    let soft = cycle::solve(geo, m, d, Cost::Sinmf, &s, &compliant, period_s(r), &[]).unwrap();
    assert!(stiff.tendon.is_none());
    let it = soft.tendon.expect("compliant tendons report their passes");
    assert!(
        it.converged && it.passes >= 2 && it.passes <= cycle::CYCLE_TENDON_PASSES,
        "{it:?}"
    );
    assert!(it.largest_change_f0 < 0.01, "{it:?}");
    for (n, f) in soft.frames.iter().enumerate() {
        assert!(
            f.equation_residual_rel < 1e-6,
            "frame {n}: residual {}",
            f.equation_residual_rel
        );
    }
    let a: Vec<Vec<f64>> = soft.frames.iter().map(|f| f.activations.clone()).collect();
    assert_activation_dynamics(&m.times, &a, soft.excitations.as_ref().unwrap(), &s, "compliant");
    // A tendon carrying a tenth of F0 or more is stretched: its fibre is shorter than rigid.
    let mut loaded = 0;
    for (fs, fc) in stiff.frames.iter().zip(&soft.frames) {
        for (k, mu) in geo.set.muscles.iter().enumerate() {
            if fc.tendon_force_n[k] > 0.1 * mu.f0_n && fs.fibre_length_norm[k].is_finite() {
                loaded += 1;
                assert!(
                    fc.fibre_length_norm[k] < fs.fibre_length_norm[k] - 1e-4,
                    "{}: fibre {} compliant, {} rigid",
                    mu.name,
                    fc.fibre_length_norm[k],
                    fs.fibre_length_norm[k]
                );
            }
        }
    }
    assert!(loaded > 50, "only {loaded} loaded muscle-frames");
    // Instantaneous activation: the frame-by-frame fixed point.
    let instant = SoSettings {
        activation_time_constant_s: 1e-6,
        deactivation_time_constant_s: 1e-6,
        ..s
    };
    let whole = cycle::solve(geo, m, d, Cost::Sinmf, &instant, &compliant, period_s(r), &[]).unwrap();
    let frames = static_opt::solve(geo, m, d, Cost::Sinmf, &instant, &compliant, &mut |_, _| true).unwrap();
    let worst = largest_activation_difference(&frames.frames, &whole.frames);
    eprintln!("compliant cycle: {it:?}, {loaded} loaded muscle-frames, frames fixed point within {worst}");
    assert!(
        worst < 1e-3,
        "largest activation difference from the frames' fixed point {worst}"
    );
}

/// Both legs' 86 muscles: two independent problems (one per leg), each optimal, and the
/// same answer for the right leg as the right leg alone.
#[test]
fn both_legs_split_into_one_problem_per_leg() {
    let r = demo_both_legs();
    let (geo, m, d) = parts(r);
    let parts = cycle::components(geo);
    assert_eq!(parts.len(), 2);
    for p in &parts {
        assert_eq!(p.muscles.len(), 43);
        assert_eq!(p.dofs.len(), 7);
        let left = geo.set.muscles[p.muscles[0]].key.ends_with("_l");
        assert!(
            p.muscles
                .iter()
                .all(|&i| geo.set.muscles[i].key.ends_with("_l") == left)
        );
    }
    let s = SoSettings {
        solve: SolveMode::Cycle,
        ..Default::default()
    };
    let ms = gaitlab::muscle::MuscleSettings::default();
    let (both, problems) = cycle::solve_detailed(geo, m, d, Cost::Sinmf, (&s, &ms), period_s(r), &[]).unwrap();
    assert_eq!(problems.len(), 2);
    for p in &problems {
        assert_kkt(p, "both legs");
    }
    assert_eq!(both.cycle.as_ref().unwrap().components, 2);
    for (n, f) in both.frames.iter().enumerate() {
        assert!(f.equation_residual_rel < 1e-6, "frame {n}: {}", f.equation_residual_rel);
    }
    let (right, _) = solve_demo(Cost::Sinmf, &s);
    let right_keys: Vec<&str> = demo()
        .muscles
        .as_ref()
        .unwrap()
        .set
        .muscles
        .iter()
        .map(|m| m.key.as_str())
        .collect();
    let mut worst: f64 = 0.0;
    for (fb, fr) in both.frames.iter().zip(&right.frames) {
        for (i, k) in right_keys.iter().enumerate() {
            let j = geo.set.muscles.iter().position(|m| m.key == *k).unwrap();
            worst = worst.max((fb.activations[j] - fr.activations[i]).abs());
        }
    }
    assert!(worst < 1e-4, "right leg alone vs within both: {worst}");
}

/// `Ends::free_joints`: a leg crossing one is solved with free ends (its activations at the
/// wrap change, the report is no longer periodic) while the other leg keeps its wrapped answer.
#[test]
fn a_leg_on_free_joints_keeps_free_ends_and_the_other_leg_its_wrap() {
    let r = demo_both_legs();
    let (geo, m, d) = parts(r);
    let s = SoSettings {
        solve: SolveMode::Cycle,
        ..Default::default()
    };
    let ms = gaitlab::muscle::MuscleSettings::default();
    let wrapped = cycle::solve(geo, m, d, Cost::Sinmf, &s, &ms, period_s(r), &[]).unwrap();
    let left_joints: Vec<usize> = geo
        .dofs
        .iter()
        .filter(|k| k.name.starts_with("l_"))
        .map(|k| k.joint)
        .collect();
    let ends = cycle::Ends {
        period_s: period_s(r),
        free_joints: left_joints,
        masked: Vec::new(),
    };
    let freed = cycle::solve(geo, m, d, Cost::Sinmf, &s, &ms, ends, &[]).unwrap();
    assert!(wrapped.cycle.as_ref().unwrap().periodic);
    assert!(!freed.cycle.as_ref().unwrap().periodic);
    let (mut right, mut left): (f64, f64) = (0.0, 0.0);
    for (fw, ff) in wrapped.frames.iter().zip(&freed.frames) {
        for (j, mu) in geo.set.muscles.iter().enumerate() {
            let diff = (fw.activations[j] - ff.activations[j]).abs();
            if mu.key.ends_with("_l") {
                left = left.max(diff);
            } else {
                right = right.max(diff);
            }
        }
    }
    assert!(right < 1e-6, "the right leg's answer moved by {right}");
    assert!(left > 1e-4, "the left leg's ends freed changed nothing ({left})");
}

#[test]
fn holdout_settings_read_and_refuse_what_they_cannot_hold() {
    assert_eq!(EmgHoldout::parse("all").unwrap(), EmgHoldout::All);
    assert_eq!(EmgHoldout::parse(" none ").unwrap(), EmgHoldout::None);
    let ch = EmgHoldout::parse("GMED").unwrap();
    assert_eq!(ch.channel(), Some("GMED"));
    assert_eq!(ch.text(), "GMED");
    let long = "x".repeat(gaitlab::settings::HOLDOUT_NAME_MAX + 1);
    let err = EmgHoldout::parse(&long).unwrap_err();
    assert!(err.contains("at most"), "{err}");
    // Through the settings layers, as `--emg-holdout GMED` gives it.
    let s: gaitlab::pipeline::Settings = toml::from_str("[optimization]\nemg_holdout = \"GMED\"").unwrap();
    assert_eq!(s.optimization.emg_holdout.channel(), Some("GMED"));
    assert!(s.optimization.emg_tracking() && s.optimization.whole_cycle());
}

/// Rajagopal with its 10 EMG channels: the EMG-informed solve holding each channel out in
/// turn scores every channel from a run that did not track it; the tracked solution is
/// closer to the EMG than the solve without EMG; an unknown channel is refused by name.
#[test]
fn emg_informed_holdout_scores_each_channel_from_a_run_that_did_not_see_it() {
    let Some(_) = common::shared_trials() else {
        return;
    };
    let trial = gaitlab::trial::load_trial(
        &gaitlab::trial::TrialSource::resolve(&common::fixture("opensim-rajagopal-walk.toml")).unwrap(),
        &Default::default(),
    )
    .unwrap();
    let mut s = gaitlab::pipeline::Settings::default();
    s.optimization.solve = SolveMode::Cycle;
    let plain = gaitlab::pipeline::run(&trial, &s, None, &Default::default()).unwrap();
    s.optimization.emg_informed = true;
    s.optimization.emg_holdout = EmgHoldout::All;
    let informed = gaitlab::pipeline::run(&trial, &s, None, &Default::default()).unwrap();
    let (p, i) = (
        &plain.emg.as_ref().unwrap().agreement[0],
        &informed.emg.as_ref().unwrap().agreement[0],
    );
    assert_eq!(p.signal, "excitation");
    assert_eq!(i.tracked.len(), 10, "{:?}", i.tracked);
    assert!(
        i.mean_r > p.mean_r + 0.02,
        "tracking: r {} vs {} without EMG",
        i.mean_r,
        p.mean_r
    );
    let so = &informed.optimization[0];
    assert_eq!(so.holdout.len(), 10);
    for run in &so.holdout {
        assert_eq!(run.report.held_out, vec![run.channel.clone()]);
        assert!(
            run.report.emg_scales.iter().all(|(c, _)| *c != run.channel),
            "{}: its scale was fitted",
            run.channel
        );
    }
    let h = i.holdout.as_ref().unwrap();
    assert_eq!(h.agreement.len(), 10);
    // An excitation is compared with the EMG led by the delay less the activation dynamics'
    // share (50 ms − (15 + 60)/2 ms by default).
    assert!((i.delay_s - 0.0125).abs() < 1e-12, "{}", i.delay_s);
    assert!(h.mean_on_off.is_finite() && h.mean_r.is_finite());
    // Every row is its channel's score in its own run, not the tracked run's.
    let keys: Vec<String> = informed
        .muscles
        .as_ref()
        .unwrap()
        .set
        .muscles
        .iter()
        .map(|m| m.key.clone())
        .collect();
    let m = informed.motion.as_ref().unwrap();
    for (row, run) in h.agreement.iter().zip(&so.holdout) {
        let own = gaitlab::emg::agree(
            informed.emg.as_ref().unwrap(),
            "sinmf",
            &keys,
            &run.excitations,
            &m.times,
            1.0 / (m.times[1] - m.times[0]),
            i.delay_s,
        );
        let r = own.agreement.iter().find(|a| a.channel == row.channel).unwrap();
        assert_eq!(row.channel, run.channel);
        assert!((r.r - row.r).abs() < 1e-12 && (r.on_off - row.on_off).abs() < 1e-12);
    }
    s.optimization.emg_holdout = EmgHoldout::parse("NOPE").unwrap();
    let err = gaitlab::pipeline::run(&trial, &s, None, &Default::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("NOPE") && err.contains("GMED"), "{err}");
}

/// Half-strength muscles without reserves cannot make some demo frames' moments: the whole
/// cycle has no solution, so the frames are solved one by one (each infeasible frame named
/// with what it cannot meet) and a warning says so — one bad frame does not sink the others.
#[test]
fn an_infeasible_cycle_falls_back_to_frame_by_frame_and_says_so() {
    let mut s = common::demo_settings(gaitlab::optim::CostChoice::Sinmf);
    s.optimization.solve = SolveMode::Cycle;
    s.optimization.reserves = false;
    s.muscles.f0_scale = 0.5;
    let r = gaitlab::pipeline::run(&common::demo_trial(), &s, None, &Default::default()).unwrap();
    let w = r
        .warnings
        .iter()
        .find(|w| w.code == gaitlab::warning::Code::CycleSolveFallback)
        .expect("a fallback warning");
    assert!(w.message.contains("one by one"), "{}", w.message);
    let so = &r.optimization[0];
    assert!(so.cycle.is_none() && so.excitations.is_none());
    let infeasible: Vec<_> = so.frames.iter().filter(|f| f.status == SoStatus::Infeasible).collect();
    assert!(!infeasible.is_empty() && infeasible.iter().all(|f| !f.unmet.is_empty()));
    assert!(so.frames.iter().any(|f| f.status == SoStatus::Solved));
}

/// `so` solved over the whole cycle (not frame by frame), every frame solved, its KKT
/// residuals small: its cycle report.
fn solved_over_the_whole_cycle(so: &static_opt::SoResult) -> &gaitlab::optim::CycleReport {
    let c = so
        .cycle
        .as_ref()
        .expect("solved over the whole cycle, not frame by frame");
    assert!(so.frames.iter().all(|f| f.status.solved()), "every frame solved");
    assert!(c.kkt.stationarity_rel < 1e-6 && c.kkt.primal_rel < 1e-6, "{:?}", c.kkt);
    c
}

/// A whole-cycle CIAMS whose power cones stall (clarabel: InsufficientProgress on
/// c3d-vicon-cgm24-walking, also with its 10 × looser retry) is solved over the whole cycle
/// in second-order cones — the same problem — rather than frame by frame, and says so; the
/// result records the form it was solved in. Skipped without ../shared.
#[test]
fn a_stalled_power_cone_cycle_is_solved_in_second_order_cones() {
    use gaitlab::optim::CubicCone;
    use gaitlab::warning::Code;
    let Some((_, r)) = common::run_fixture("c3d-vicon-cgm24-walking.toml", |s| {
        s.optimization.cost = gaitlab::optim::CostChoice::Ciams;
        s.optimization.solve = SolveMode::Cycle;
    }) else {
        return;
    };
    let so = &r.optimization[0];
    solved_over_the_whole_cycle(so);
    let fell_back = r
        .warnings
        .iter()
        .any(|w| w.code == Code::CycleSolveFallback && w.message.contains("second-order cones"));
    // Should a later clarabel solve the power-cone form here, it must say nothing of a switch.
    assert_eq!(so.settings.cubic_cone == CubicCone::Soc, fell_back, "{:?}", r.warnings);
    assert!(
        !r.warnings.iter().any(|w| w.message.contains("one by one")),
        "fell back to frame by frame: {:?}",
        r.warnings
    );
}

/// walking2 (a bare C3D: its static paired, its subject read from the file) run with its
/// own settings as `edit` changes them; None, saying so, without ../shared.
fn walking2(edit: impl Fn(&mut gaitlab::pipeline::Settings)) -> Option<Results> {
    let shared = common::shared_trials()?;
    let src = gaitlab::trial::TrialSource::resolve(&shared.join("c3d-opensim-walking2/walking2.c3d")).unwrap();
    let t = gaitlab::session::open(&src, &Default::default(), None, false).unwrap();
    let mut st = gaitlab::pipeline::Settings::for_trial(&t).unwrap();
    edit(&mut st);
    Some(gaitlab::pipeline::run_in(&gaitlab::context::Context::silent(), &t, &st).unwrap())
}

/// A pass of the excitation cost that clarabel fails (walking2: pass 2 "PrimalInfeasible"
/// after pass 1 solved — the constraints do not change between passes, so the certificate is
/// numerical) keeps the last solved pass over the whole cycle, unsettled and said, rather
/// than solving the frames one by one. Skipped without ../shared.
#[test]
fn a_failed_later_pass_keeps_the_last_solved_pass() {
    use gaitlab::warning::Code;
    let Some(r) = walking2(|st| {
        st.optimization.solve = SolveMode::Cycle;
        st.optimization.cost_variable = CostVariable::Excitation;
    }) else {
        return;
    };
    let so = &r.optimization[0];
    let c = solved_over_the_whole_cycle(so);
    assert!(so.excitations.is_some());
    if let Some(failed) = c.failed_pass {
        assert!(c.passes >= 2 && !c.settled, "{c:?}");
        assert!(
            r.warnings
                .iter()
                .any(|w| w.code == Code::CycleNotSettled && w.message.contains(&failed.to_string())),
            "{:?}",
            r.warnings
        );
    }
}
