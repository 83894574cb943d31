//! Factorisation of the square constraint Jacobian Φ_q of a tree-structured model, kept per
//! frame and reused for velocities, accelerations, the Lagrange multipliers and the
//! muscles' moment arms.
//!
//! In a tree, each body j but the base is placed by the rows of its joint and its driver
//! (6 rows that touch only j and its parent i), and the base by its 6 base rows. Ordering
//! the row groups and the bodies root first makes Φ_q block lower triangular with 6×6
//! diagonal blocks D_j = ∂Φ_j/∂v_j, so Φ_q x = b is solved by substitution down the tree and
//! Φ_qᵀ y = g up the tree, with sixteen 6×6 LU factorisations instead of one 96×96 one.
//! det Φ_q = ±Π det D_j: Φ_q is regular exactly when every D_j is. Constraint sets that are
//! not such a tree (or a singular block) fall back to a dense LU, then to least squares.

use super::system::System;
use nalgebra::{DMatrix, DVector, LU, Matrix6, U6, Vector6};

/// The tree structure of a constraint system: which 6 rows place which body, and the
/// body they are relative to.
#[derive(Debug, Clone)]
pub struct TreePattern {
    /// Bodies, every parent before its children.
    order: Vec<usize>,
    /// Per body: its 6 rows (ascending) and its parent (None = ground).
    rows: Vec<[usize; 6]>,
    parent: Vec<Option<usize>>,
}

impl TreePattern {
    /// The pattern of `sys`, or None when its rows do not place each body exactly once
    /// relative to a single other body (a closed loop, a missing driver, ...).
    pub fn of(sys: &System) -> Option<TreePattern> {
        let n = sys.n_bodies;
        if sys.rows() != 6 * n {
            return None;
        }
        let mut rows: Vec<Vec<usize>> = vec![Vec::new(); n];
        let mut parent: Vec<Option<Option<usize>>> = vec![None; n];
        for (c, k) in sys.constraints.iter().enumerate() {
            let (i, j) = k.bodies();
            if j >= n || i == Some(j) || i.is_some_and(|i| i >= n) {
                return None;
            }
            match parent[j] {
                None => parent[j] = Some(i),
                Some(p) if p == i => {}
                Some(_) => return None,
            }
            let o = sys.offset(c);
            rows[j].extend(o..o + k.rows());
        }
        let mut out_rows = Vec::with_capacity(n);
        let mut out_parent = Vec::with_capacity(n);
        for (r, p) in rows.iter().zip(&parent) {
            let r: [usize; 6] = r.as_slice().try_into().ok()?;
            out_rows.push(r);
            out_parent.push((*p)?);
        }
        // Root-first order; a cycle in the parent links leaves bodies unplaced.
        let mut order = Vec::with_capacity(n);
        let mut placed = vec![false; n];
        while order.len() < n {
            let before = order.len();
            for b in 0..n {
                if !placed[b] && out_parent[b].is_none_or(|p| placed[p]) {
                    placed[b] = true;
                    order.push(b);
                }
            }
            if order.len() == before {
                return None;
            }
        }
        Some(TreePattern {
            order,
            rows: out_rows,
            parent: out_parent,
        })
    }
}

/// One body's blocks: the LU of D_j and the coupling block P_j = ∂Φ_j/∂v_parent.
#[derive(Debug, Clone)]
pub struct BodyBlock {
    d: LU<f64, U6, U6>,
    p: Matrix6<f64>,
}

/// A factorised Φ_q.
#[derive(Debug, Clone)]
pub enum Factor {
    /// Block-triangular (tree) factorisation.
    Tree {
        pattern: std::sync::Arc<TreePattern>,
        blocks: Vec<BodyBlock>,
    },
    /// Dense LU with partial pivoting (square, regular, not a tree).
    Dense(LU<f64, nalgebra::Dyn, nalgebra::Dyn>),
}

fn block(j: &DMatrix<f64>, rows: &[usize; 6], body: usize) -> Matrix6<f64> {
    Matrix6::from_fn(|r, c| j[(rows[r], 6 * body + c)])
}

impl Factor {
    /// Factorise `jac` (= Φ_q of the system `pattern` was taken from); None when singular.
    pub fn new(jac: &DMatrix<f64>, pattern: Option<&std::sync::Arc<TreePattern>>) -> Option<Factor> {
        if let Some(pat) = pattern {
            let mut blocks = Vec::with_capacity(pat.rows.len());
            let mut regular = true;
            for (b, rows) in pat.rows.iter().enumerate() {
                let d = block(jac, rows, b).lu();
                regular &= d.is_invertible() && d.u().diagonal().iter().all(|x| x.is_finite());
                let p = pat.parent[b].map_or(Matrix6::zeros(), |pb| block(jac, rows, pb));
                blocks.push(BodyBlock { d, p });
            }
            if regular {
                return Some(Factor::Tree {
                    pattern: pat.clone(),
                    blocks,
                });
            }
        }
        if !jac.is_square() {
            return None;
        }
        let lu = jac.clone().lu();
        lu.is_invertible().then_some(Factor::Dense(lu))
    }

    /// Solve Φ_q x = b (None if the result is not finite).
    pub fn solve(&self, b: &DVector<f64>) -> Option<DVector<f64>> {
        let x = match self {
            Factor::Dense(lu) => lu.solve(b)?,
            Factor::Tree { pattern, blocks } => {
                let mut x = DVector::zeros(b.len());
                for &body in &pattern.order {
                    let rows = &pattern.rows[body];
                    let mut rhs = Vector6::from_fn(|r, _| b[rows[r]]);
                    if let Some(p) = pattern.parent[body] {
                        let xp = Vector6::from_fn(|r, _| x[6 * p + r]);
                        rhs -= blocks[body].p * xp;
                    }
                    let xb = blocks[body].d.solve(&rhs)?;
                    x.rows_mut(6 * body, 6).copy_from(&xb);
                }
                x
            }
        };
        x.iter().all(|v| v.is_finite()).then_some(x)
    }

    /// Solve Φ_qᵀ y = g (None if the result is not finite).
    pub fn solve_transpose(&self, g: &DVector<f64>) -> Option<DVector<f64>> {
        let y = match self {
            Factor::Dense(lu) => {
                // Φ_qᵀ y = g with Φ_q = Pᵀ L U: Uᵀ Lᵀ (P y) = g.
                let mut y = g.clone();
                lu.u().tr_solve_upper_triangular_mut(&mut y).then_some(())?;
                lu.l().tr_solve_lower_triangular_mut(&mut y).then_some(())?;
                lu.p().inv_permute_rows(&mut y);
                y
            }
            Factor::Tree { pattern, blocks } => {
                // Leaves first: Dᵀ_j y_j = g_j − Σ_children P_kᵀ y_k.
                let n = pattern.rows.len();
                let mut acc: Vec<Vector6<f64>> = (0..n).map(|b| Vector6::from_fn(|r, _| g[6 * b + r])).collect();
                let mut y = DVector::zeros(g.len());
                for &body in pattern.order.iter().rev() {
                    let yb = tr_solve(&blocks[body].d, &acc[body])?;
                    for (r, &row) in pattern.rows[body].iter().enumerate() {
                        y[row] = yb[r];
                    }
                    if let Some(p) = pattern.parent[body] {
                        acc[p] -= blocks[body].p.transpose() * yb;
                    }
                }
                y
            }
        };
        y.iter().all(|v| v.is_finite()).then_some(y)
    }

    /// Solve Φ_qᵀ Y = G column by column.
    pub fn solve_transpose_columns(&self, g: &DMatrix<f64>) -> Option<DMatrix<f64>> {
        let mut out = DMatrix::zeros(g.nrows(), g.ncols());
        for c in 0..g.ncols() {
            let y = self.solve_transpose(&g.column(c).into_owned())?;
            out.set_column(c, &y);
        }
        Some(out)
    }

    /// Whether this is the tree factorisation (for the report and the benchmarks).
    pub fn is_tree(&self) -> bool {
        matches!(self, Factor::Tree { .. })
    }
}

/// Solve Dᵀ y = b for a 6×6 LU D = Pᵀ L U.
fn tr_solve(d: &LU<f64, U6, U6>, b: &Vector6<f64>) -> Option<Vector6<f64>> {
    let mut y = *b;
    if !d.u().tr_solve_upper_triangular_mut(&mut y) {
        return None;
    }
    if !d.l().tr_solve_lower_triangular_mut(&mut y) {
        return None;
    }
    d.p().inv_permute_rows(&mut y);
    Some(y)
}
