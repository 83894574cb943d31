//! Position analysis by Newton–Raphson in the velocity space (increments applied as small
//! rotations), then velocities and accelerations from Φ_q v = ν and Φ_q v̇ = γ.

use super::Config;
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

/// Newton–Raphson from `q0` at time `t`, then velocities and accelerations.
pub fn solve_frame(sys: &System, q0: &Config, t: f64, s: &SolveSettings) -> Result<FrameSolution> {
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
        let delta = linear_solve(&jac, &(-&phi))
            .ok_or_else(|| Error::Numerical(format!("t = {t:.3} s: constraint Jacobian cannot be solved")))?;
        q.retract(&delta);
        iterations += 1;
        if delta.amax() < s.tol && sys.phi(&q, t).amax() < s.tol {
            break;
        }
    }
    sys.jacobian_into(&q, &mut jac);
    let nu = sys.nu(&q, t);
    let lu = jac.clone().lu();
    let solve = |b: &DVector<f64>| -> Result<DVector<f64>> {
        lu.solve(b)
            .filter(|x| x.iter().all(|v| v.is_finite()))
            .or_else(|| linear_solve(&jac, b))
            .ok_or_else(|| Error::Numerical(format!("t = {t:.3} s: velocity equations cannot be solved")))
    };
    let v = solve(&nu)?;
    let gamma = sys.gamma(&q, &v, t);
    let vdot = solve(&gamma)?;
    let velocity_residual = (&jac * &v - &nu).amax();
    let acceleration_residual = (&jac * &vdot - &gamma).amax();
    let (rank, condition) = if s.analyze {
        let sv = jac.clone().singular_values();
        let smax = sv.max();
        let smin = sv.min();
        let rank = sv.iter().filter(|&&x| x > 1e-10 * smax).count();
        (Some(rank), Some(if smin > 0.0 { smax / smin } else { f64::INFINITY }))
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
    })
}
