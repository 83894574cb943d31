//! The assembled constraint system: Φ, Φ_q, ν, γ of all constraints stacked.

use super::Config;
use super::constraint::{Constraint, RowKind};
use nalgebra::{DMatrix, DVector};

/// A stacked set of constraints on `n_bodies` bodies.
#[derive(Debug)]
pub struct System {
    pub n_bodies: usize,
    pub constraints: Vec<Box<dyn Constraint>>,
    offsets: Vec<usize>,
    rows: usize,
}

impl System {
    /// Stack constraints in the given order.
    pub fn new(n_bodies: usize, constraints: Vec<Box<dyn Constraint>>) -> System {
        let mut offsets = Vec::with_capacity(constraints.len());
        let mut rows = 0;
        for c in &constraints {
            offsets.push(rows);
            rows += c.rows();
        }
        System {
            n_bodies,
            constraints,
            offsets,
            rows,
        }
    }
    /// Total rows.
    pub fn rows(&self) -> usize {
        self.rows
    }
    /// Velocity-space columns (6 per body).
    pub fn cols(&self) -> usize {
        6 * self.n_bodies
    }
    /// Row offset of constraint `c`.
    pub fn offset(&self, c: usize) -> usize {
        self.offsets[c]
    }
    /// Row ranges of each kind.
    pub fn rows_of(&self, kind: RowKind) -> Vec<usize> {
        let mut out = Vec::new();
        for (c, k) in self.constraints.iter().enumerate() {
            if k.kind() == kind {
                out.extend(self.offsets[c]..self.offsets[c] + k.rows());
            }
        }
        out
    }
    /// Φ(q, t).
    pub fn phi(&self, q: &Config, t: f64) -> DVector<f64> {
        let mut out = DVector::zeros(self.rows);
        for (c, k) in self.constraints.iter().enumerate() {
            let o = self.offsets[c];
            k.phi(q, t, &mut out.as_mut_slice()[o..o + k.rows()]);
        }
        out
    }
    /// Φ_q(q) (rows × 6n).
    pub fn jacobian(&self, q: &Config) -> DMatrix<f64> {
        let mut j = DMatrix::zeros(self.rows, self.cols());
        self.jacobian_into(q, &mut j);
        j
    }
    /// Φ_q(q) into an existing matrix (overwritten).
    pub fn jacobian_into(&self, q: &Config, j: &mut DMatrix<f64>) {
        j.fill(0.0);
        let cols = self.cols();
        for (c, k) in self.constraints.iter().enumerate() {
            let mut view = j.view_mut((self.offsets[c], 0), (k.rows(), cols));
            k.jacobian(q, &mut view);
        }
    }
    /// ν(q, t).
    pub fn nu(&self, q: &Config, t: f64) -> DVector<f64> {
        let mut out = DVector::zeros(self.rows);
        for (c, k) in self.constraints.iter().enumerate() {
            let o = self.offsets[c];
            k.nu(q, t, &mut out.as_mut_slice()[o..o + k.rows()]);
        }
        out
    }
    /// γ(q, v, t).
    pub fn gamma(&self, q: &Config, v: &DVector<f64>, t: f64) -> DVector<f64> {
        let mut out = DVector::zeros(self.rows);
        for (c, k) in self.constraints.iter().enumerate() {
            let o = self.offsets[c];
            k.gamma(q, v, t, &mut out.as_mut_slice()[o..o + k.rows()]);
        }
        out
    }
}
