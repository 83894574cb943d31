//! The constraint trait and its two building blocks: a point common to two bodies (P)
//! and the dot product of two body-fixed vectors (D). Jacobians are in the velocity space
//! (ṙ, ω′) of each body; a body index of None is the ground (fixed, identity frame).

use super::{Config, omega};
use crate::math::{Mat3, Vec3, skew};
use nalgebra::{DMatrixViewMut, DVector};

/// What a group of rows is, for reporting and for the dynamics.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowKind {
    /// A kinematic joint (reaction forces / couples).
    Joint,
    /// A driver of relative motion (joint torques).
    Driver,
    /// The prescribed motion of the base body (residuals).
    Base,
}

/// A group of constraint equations Φ(q, t) = 0.
pub trait Constraint: Send + Sync + std::fmt::Debug {
    /// Name for messages.
    fn label(&self) -> String;
    /// Number of rows.
    fn rows(&self) -> usize;
    /// Kind of rows.
    fn kind(&self) -> RowKind;
    /// Bodies whose columns the rows touch (None = ground).
    fn bodies(&self) -> (Option<usize>, usize);
    /// Φ at (q, t).
    fn phi(&self, q: &Config, t: f64, out: &mut [f64]);
    /// Write Φ_q (rows × 6n, zero outside this constraint's bodies).
    fn jacobian(&self, q: &Config, jac: &mut DMatrixViewMut<f64>);
    /// ν = −Φ_t.
    fn nu(&self, q: &Config, t: f64, out: &mut [f64]);
    /// γ such that Φ_q v̇ = γ.
    fn gamma(&self, q: &Config, v: &DVector<f64>, t: f64, out: &mut [f64]);
}

/// (r, A) of a body or of the ground.
pub fn frame(q: &Config, i: Option<usize>) -> (Vec3, Mat3) {
    match i {
        Some(k) => (q.poses[k].r, q.poses[k].a),
        None => (Vec3::zeros(), Mat3::identity()),
    }
}

/// ω' of a body or of the ground.
pub(crate) fn omega_of(v: &DVector<f64>, i: Option<usize>) -> Vec3 {
    i.map_or(Vec3::zeros(), |k| omega(v, k))
}

/// Write a 1×3 or 3×3 block at (row, 6k + off).
pub fn put(jac: &mut DMatrixViewMut<f64>, row: usize, body: Option<usize>, off: usize, m: &Mat3, nrows: usize) {
    if let Some(k) = body {
        for r in 0..nrows {
            for c in 0..3 {
                jac[(row + r, 6 * k + off + c)] += m[(r, c)];
            }
        }
    }
}

/// Write one row vector at (row, 6k + off).
pub(crate) fn put_row(jac: &mut DMatrixViewMut<f64>, row: usize, body: Option<usize>, off: usize, v: &Vec3) {
    if let Some(k) = body {
        for c in 0..3 {
            jac[(row, 6 * k + off + c)] += v[c];
        }
    }
}

/// Block P: the point s'_i of body i coincides with s'_j of body j (3 rows).
#[derive(Debug, Clone, Copy)]
pub(crate) struct PointBlock {
    pub i: Option<usize>,
    pub j: usize,
    pub si: Vec3,
    pub sj: Vec3,
}

impl PointBlock {
    /// Φ = r_i + A_i s'_i − r_j − A_j s'_j.
    pub fn phi(&self, q: &Config) -> Vec3 {
        let (ri, ai) = frame(q, self.i);
        let (rj, aj) = frame(q, Some(self.j));
        ri + ai * self.si - rj - aj * self.sj
    }
    /// Blocks: ṙ_i I, ω'_i −A_i s̃'_i, ṙ_j −I, ω'_j A_j s̃'_j.
    pub fn jacobian(&self, q: &Config, jac: &mut DMatrixViewMut<f64>, row: usize) {
        let (_, ai) = frame(q, self.i);
        let (_, aj) = frame(q, Some(self.j));
        put(jac, row, self.i, 0, &Mat3::identity(), 3);
        put(jac, row, self.i, 3, &(-ai * skew(&self.si)), 3);
        put(jac, row, Some(self.j), 0, &(-Mat3::identity()), 3);
        put(jac, row, Some(self.j), 3, &(aj * skew(&self.sj)), 3);
    }
    /// γ = −A_i ω̃'_i ω̃'_i s'_i + A_j ω̃'_j ω̃'_j s'_j.
    pub fn gamma(&self, q: &Config, v: &DVector<f64>) -> Vec3 {
        let (_, ai) = frame(q, self.i);
        let (_, aj) = frame(q, Some(self.j));
        let (wi, wj) = (omega_of(v, self.i), omega_of(v, Some(self.j)));
        -ai * wi.cross(&wi.cross(&self.si)) + aj * wj.cross(&wj.cross(&self.sj))
    }
}

/// Block D: (A_i a')ᵀ (A_j b') = c (one row; c = 0 for joints).
#[derive(Debug, Clone, Copy)]
pub(crate) struct DotBlock {
    pub i: Option<usize>,
    pub j: usize,
    pub a: Vec3,
    pub b: Vec3,
}

impl DotBlock {
    /// aᵀb (without the prescribed value).
    pub fn value(&self, q: &Config) -> f64 {
        let (_, ai) = frame(q, self.i);
        let (_, aj) = frame(q, Some(self.j));
        (ai * self.a).dot(&(aj * self.b))
    }
    /// Blocks: ω'_i −bᵀA_i ã', ω'_j −aᵀA_j b̃'.
    pub fn jacobian(&self, q: &Config, jac: &mut DMatrixViewMut<f64>, row: usize) {
        let (_, ai) = frame(q, self.i);
        let (_, aj) = frame(q, Some(self.j));
        let (ag, bg) = (ai * self.a, aj * self.b);
        put_row(jac, row, self.i, 3, &self.a.cross(&(ai.transpose() * bg)));
        put_row(jac, row, Some(self.j), 3, &self.b.cross(&(aj.transpose() * ag)));
    }
    /// γ = −bᵀA_i ω̃ω̃ a' − aᵀA_j ω̃ω̃ b' − 2 ȧᵀḃ (c̈ not included).
    pub fn gamma(&self, q: &Config, v: &DVector<f64>) -> f64 {
        let (_, ai) = frame(q, self.i);
        let (_, aj) = frame(q, Some(self.j));
        let (wi, wj) = (omega_of(v, self.i), omega_of(v, Some(self.j)));
        let (ag, bg) = (ai * self.a, aj * self.b);
        let adot = ai * wi.cross(&self.a);
        let bdot = aj * wj.cross(&self.b);
        -bg.dot(&(ai * wi.cross(&wi.cross(&self.a))))
            - ag.dot(&(aj * wj.cross(&wj.cross(&self.b))))
            - 2.0 * adot.dot(&bdot)
    }
}
