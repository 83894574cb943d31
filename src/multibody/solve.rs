//! Position analysis by Newton–Raphson in the velocity space (increments applied as small
//! rotations), then velocities and accelerations from Φ_q v = ν and Φ_q v̇ = γ.

use super::Config;
use super::factor::{Factor, TreePattern};
use super::system::System;
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};

/// Settings of the kinematic analysis.
#[derive(Debug, Clone, Copy)]
pub struct SolveSettings {
    /// Convergence tolerance on ‖Φ‖∞ and on the increment (m, rad). Default 1e-10.
    pub tol: f64,
    /// Iteration limit. Default 25.
    pub max_iterations: usize,
    /// Compute the numerical rank and condition number of Φ_q (SVD) at each frame.
    pub analyze: bool,
}

impl Default for SolveSettings {
    fn default() -> Self {
        SolveSettings {
            tol: 1e-10,
            max_iterations: 25,
            analyze: true,
        }
    }
}

/// The consistent kinematics of one frame.
#[derive(Debug, Clone)]
pub struct FrameSolution {
    pub q: Config,
    pub v: DVector<f64>,
    pub vdot: DVector<f64>,
    pub iterations: usize,
    /// ‖Φ‖∞ at the solution.
    pub phi_max: f64,
    /// ‖Φ_q v − ν‖∞.
    pub velocity_residual: f64,
    /// ‖Φ_q v̇ − γ‖∞.
    pub acceleration_residual: f64,
    /// Numerical rank of Φ_q (tolerance 1e-10 σ_max), when analysed.
    pub rank: Option<usize>,
    /// σ_max / σ_min of Φ_q, when analysed.
    pub condition: Option<f64>,
    /// Φ_q at the solution.
    pub jacobian: DMatrix<f64>,
    /// Its factorisation (None only when Φ_q is singular and least squares was used).
    pub factor: Option<Factor>,
}

impl FrameSolution {
    /// Solve Φ_qᵀ y = g with the kept factorisation (least squares if Φ_q is singular).
    pub fn solve_transpose(&self, g: &DVector<f64>) -> Option<DVector<f64>> {
        self.factor
            .as_ref()
            .and_then(|f| f.solve_transpose(g))
            .or_else(|| linear_solve(&self.jacobian.transpose(), g))
    }
}

/// Numerical rank (tolerance 1e-10 σ_max) and condition number σ_max/σ_min of Φ_q (SVD).
pub fn rank_and_condition(jac: &DMatrix<f64>) -> (usize, f64) {
    let sv = jac.clone().singular_values();
    let smax = sv.max();
    let smin = sv.min();
    let rank = sv.iter().filter(|&&x| x > 1e-10 * smax).count();
    (rank, if smin > 0.0 { smax / smin } else { f64::INFINITY })
}

/// Fill rank and condition of every solution, on up to `threads` threads (the SVDs are
/// independent and are most of the cost of the kinematic analysis).
pub fn analyze_all(solutions: &mut [FrameSolution], threads: usize) {
    let chunk = solutions.len().div_ceil(threads.max(1)).max(1);
    std::thread::scope(|scope| {
        for part in solutions.chunks_mut(chunk) {
            scope.spawn(move || {
                for s in part {
                    let (rank, condition) = rank_and_condition(&s.jacobian);
                    s.rank = Some(rank);
                    s.condition = Some(condition);
                }
            });
        }
    });
}

/// Solve J x = b: LU for a regular square J, minimum-norm least squares (SVD) otherwise.
pub fn linear_solve(j: &DMatrix<f64>, b: &DVector<f64>) -> Option<DVector<f64>> {
    if j.is_square()
        && let Some(x) = j.clone().lu().solve(b)
        && x.iter().all(|v| v.is_finite())
    {
        return Some(x);
    }
    let svd = j.clone().svd(true, true);
    let smax = svd.singular_values.max();
    svd.solve(b, 1e-10 * smax.max(1e-300)).ok()
}

/// Newton–Raphson from `q0` at time `t`, then velocities and accelerations (the system's
/// tree pattern is found on each call: a loop over frames uses [`solve_frame_with`]).
pub fn solve_frame(sys: &System, q0: &Config, t: f64, s: &SolveSettings) -> Result<FrameSolution> {
    let pattern = TreePattern::of(sys).map(std::sync::Arc::new);
    solve_frame_with(sys, pattern.as_ref(), q0, t, s)
}

/// Newton–Raphson from `q0` at time `t`, then velocities and accelerations, with one
/// factorisation of Φ_q per iteration (block-triangular when `pattern` is given).
pub fn solve_frame_with(
    sys: &System,
    pattern: Option<&std::sync::Arc<TreePattern>>,
    q0: &Config,
    t: f64,
    s: &SolveSettings,
) -> Result<FrameSolution> {
    let mut q = q0.clone();
    let mut jac = DMatrix::zeros(sys.rows(), sys.cols());
    let mut last = f64::INFINITY;
    let mut worse = 0;
    let mut iterations = 0;
    loop {
        let phi = sys.phi(&q, t);
        let norm = phi.amax();
        if !norm.is_finite() {
            return Err(Error::Numerical(format!(
                "t = {t:.3} s: constraint violation is not finite"
            )));
        }
        if norm < s.tol {
            break;
        }
        if iterations >= s.max_iterations {
            return Err(Error::Numerical(format!(
                "t = {t:.3} s: position analysis did not converge in {} iterations (‖Φ‖∞ = {norm:.3e})",
                s.max_iterations
            )));
        }
        worse = if norm >= last { worse + 1 } else { 0 };
        if worse >= 3 {
            return Err(Error::Numerical(format!(
                "t = {t:.3} s: Newton step does not decrease ‖Φ‖ (stuck at {norm:.3e})"
            )));
        }
        last = norm;
        sys.jacobian_into(&q, &mut jac);
        let rhs = -&phi;
        let delta = Factor::new(&jac, pattern)
            .and_then(|f| f.solve(&rhs))
            .or_else(|| linear_solve(&jac, &rhs))
            .ok_or_else(|| Error::Numerical(format!("t = {t:.3} s: constraint Jacobian cannot be solved")))?;
        q.retract(&delta);
        iterations += 1;
        if delta.amax() < s.tol && sys.phi(&q, t).amax() < s.tol {
            break;
        }
    }
    sys.jacobian_into(&q, &mut jac);
    let nu = sys.nu(&q, t);
    let factor = Factor::new(&jac, pattern);
    let solve = |b: &DVector<f64>| -> Result<DVector<f64>> {
        factor
            .as_ref()
            .and_then(|f| f.solve(b))
            .or_else(|| linear_solve(&jac, b))
            .ok_or_else(|| Error::Numerical(format!("t = {t:.3} s: velocity equations cannot be solved")))
    };
    let v = solve(&nu)?;
    let gamma = sys.gamma(&q, &v, t);
    let vdot = solve(&gamma)?;
    let velocity_residual = (&jac * &v - &nu).amax();
    let acceleration_residual = (&jac * &vdot - &gamma).amax();
    let (rank, condition) = if s.analyze {
        let (r, c) = rank_and_condition(&jac);
        (Some(r), Some(c))
    } else {
        (None, None)
    };
    Ok(FrameSolution {
        phi_max: sys.phi(&q, t).amax(),
        q,
        v,
        vdot,
        iterations,
        velocity_residual,
        acceleration_residual,
        rank,
        condition,
        jacobian: jac,
        factor,
    })
}
