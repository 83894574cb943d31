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

/// Solve J x = b: LU for a regular square J, minimum-norm least squares (SVD) otherwise.
pub(crate) fn linear_solve(j: &DMatrix<f64>, b: &DVector<f64>) -> Option<DVector<f64>> {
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

/// Numerical rank (tolerance 1e-10 σ_max) and condition number σ_max/σ_min of Φ_q.
///
/// The extreme singular values are taken from the eigenvalues of the Gram matrix Φ_qᵀΦ_q
/// (a symmetric eigenproblem costs about two thirds of an SVD), whose absolute error
/// ε·σ_max² bounds the relative error of σ_min by about ε·κ²/2: below κ = 1e3 that is
/// under 1e-10 (measured 4e-14 at κ ≈ 14), and Φ_q has full rank. A worse-conditioned
/// Φ_q, or a square one that is not regular, goes to the SVD.
pub fn rank_and_condition(jac: &DMatrix<f64>) -> (usize, f64) {
    if jac.is_square()
        && let Some((lmin, lmax)) = extreme_eigenvalues(gram(jac))
        && lmin > 0.0
        && lmax.is_finite()
    {
        let condition = (lmax / lmin).sqrt();
        if condition < GRAM_CONDITION_LIMIT {
            return (jac.ncols(), condition);
        }
    }
    rank_and_condition_svd(jac)
}

/// JᵀJ from the non-zeros of each row (Φ_q has at most 12 per row).
fn gram(jac: &DMatrix<f64>) -> DMatrix<f64> {
    let n = jac.ncols();
    let mut g = DMatrix::zeros(n, n);
    let mut nz: Vec<(usize, f64)> = Vec::with_capacity(n);
    for r in 0..jac.nrows() {
        nz.clear();
        nz.extend((0..n).map(|c| (c, jac[(r, c)])).filter(|(_, v)| *v != 0.0));
        for &(a, va) in &nz {
            for &(b, vb) in &nz {
                g[(a, b)] += va * vb;
            }
        }
    }
    g
}

/// Smallest and largest eigenvalue of a symmetric matrix: Householder tridiagonalisation,
/// then bisection on Sturm counts (only the two ends of the spectrum are needed).
fn extreme_eigenvalues(g: DMatrix<f64>) -> Option<(f64, f64)> {
    let n = g.nrows();
    if n == 0 {
        return None;
    }
    let (d, e) = nalgebra::linalg::SymmetricTridiagonal::new(g).unpack_tridiagonal();
    let (d, e) = (d.as_slice(), e.as_slice());
    // Gershgorin bounds of the tridiagonal.
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..n {
        let r = if i > 0 { e[i - 1].abs() } else { 0.0 } + if i + 1 < n { e[i].abs() } else { 0.0 };
        lo = lo.min(d[i] - r);
        hi = hi.max(d[i] + r);
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    // Number of eigenvalues below x.
    let below = |x: f64| -> usize {
        let mut count = 0;
        let mut q = 1.0;
        for i in 0..n {
            let e2 = if i > 0 { e[i - 1] * e[i - 1] } else { 0.0 };
            q = d[i] - x - if i > 0 { e2 / q } else { 0.0 };
            if q == 0.0 {
                q = -f64::EPSILON * (hi.abs() + lo.abs()).max(f64::MIN_POSITIVE);
            }
            if q < 0.0 {
                count += 1;
            }
        }
        count
    };
    // The k-th smallest eigenvalue (k = 1 … n) by bisection to the last bit.
    let kth = |k: usize| -> f64 {
        let (mut a, mut b) = (lo, hi);
        for _ in 0..200 {
            let m = 0.5 * (a + b);
            if m <= a || m >= b {
                break;
            }
            if below(m) >= k {
                b = m;
            } else {
                a = m;
            }
        }
        0.5 * (a + b)
    };
    Some((kth(1), kth(n)))
}

/// Largest condition number [`rank_and_condition`] takes from the Gram matrix.
pub(crate) const GRAM_CONDITION_LIMIT: f64 = 1e3;

/// Rank and condition by the SVD (any shape, any conditioning).
pub fn rank_and_condition_svd(jac: &DMatrix<f64>) -> (usize, f64) {
    let sv = jac.clone().singular_values();
    let smax = sv.max();
    let smin = sv.min();
    let rank = sv.iter().filter(|&&x| x > 1e-10 * smax).count();
    (rank, if smin > 0.0 { smax / smin } else { f64::INFINITY })
}

/// Rank and condition of Φ_q for frames as they are solved: `threads − 1` workers take the
/// Jacobians sent to [`Analyzer::push`] while the caller goes on with the next frames, and
/// [`Analyzer::finish`] shares out what is left and returns one result per frame.
pub(crate) struct Analyzer<'scope> {
    tx: Option<std::sync::mpsc::Sender<(usize, DMatrix<f64>)>>,
    queue: std::sync::Arc<Queue>,
    done: std::sync::Arc<Done>,
    workers: Vec<std::thread::ScopedJoinHandle<'scope, ()>>,
}

impl<'scope> Analyzer<'scope> {
    /// Start `threads − 1` workers in `scope`.
    pub fn start<'env>(scope: &'scope std::thread::Scope<'scope, 'env>, threads: usize) -> Analyzer<'scope> {
        let (tx, rx) = std::sync::mpsc::channel::<(usize, DMatrix<f64>)>();
        let queue = std::sync::Arc::new(std::sync::Mutex::new(rx));
        let done = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let workers = (1..threads.max(1))
            .map(|_| {
                let (queue, done) = (queue.clone(), done.clone());
                scope.spawn(move || work(&queue, &done))
            })
            .collect();
        Analyzer {
            tx: Some(tx),
            queue,
            done,
            workers,
        }
    }
    /// Queue frame `index`'s Jacobian.
    pub fn push(&self, index: usize, jac: &DMatrix<f64>) {
        if let Some(tx) = &self.tx {
            let _ = tx.send((index, jac.clone()));
        }
    }
    /// Analyse what is still queued (on this thread too), wait for the workers, and return
    /// (rank, condition) per frame index, for `n` frames.
    pub fn finish(mut self, n: usize) -> Vec<Option<(usize, f64)>> {
        self.tx = None;
        work(&self.queue, &self.done);
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
        let mut out = vec![None; n];
        if let Ok(done) = self.done.lock() {
            for &(i, r) in done.iter() {
                if let Some(slot) = out.get_mut(i) {
                    *slot = Some(r);
                }
            }
        }
        out
    }
}

/// Jacobians waiting for their analysis, by frame index.
type Queue = std::sync::Mutex<std::sync::mpsc::Receiver<(usize, DMatrix<f64>)>>;
/// (frame index, (rank, condition)) of the analysed frames.
type Done = std::sync::Mutex<Vec<(usize, (usize, f64))>>;

fn work(queue: &Queue, done: &Done) {
    loop {
        let next = match queue.lock() {
            Ok(rx) => rx.recv(),
            Err(_) => return,
        };
        let Ok((i, jac)) = next else { return };
        let r = rank_and_condition(&jac);
        if let Ok(mut d) = done.lock() {
            d.push((i, r));
        }
    }
}

/// Newton–Raphson from `q0` at time `t`, then velocities and accelerations (the system's
/// tree pattern is found on each call: a loop over frames uses [`solve_frame_with`]).
pub fn solve_frame(sys: &System, q0: &Config, t: f64, s: &SolveSettings) -> Result<FrameSolution> {
    let pattern = TreePattern::of(sys).map(std::sync::Arc::new);
    solve_frame_with(sys, pattern.as_ref(), q0, t, s)
}

/// Newton–Raphson from `q0` at time `t`, then velocities and accelerations, with one
/// factorisation of Φ_q per iteration (block-triangular when `pattern` is given).
pub(crate) fn solve_frame_with(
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
