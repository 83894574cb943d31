//! Kinematic joints: spherical (3 rows), universal (4) and revolute (5).

use super::Config;
use super::constraint::{Constraint, DotBlock, PointBlock, RowKind};
use crate::math::Vec3;
use nalgebra::{DMatrixViewMut, DVector};

/// The kind of a joint and its axes (body components).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointKind {
    /// Three rotational DOF.
    Spherical,
    /// Two DOF about h_i (fixed in the proximal body) and h_j (fixed in the distal body), h_i ⊥ h_j.
    Universal { h_i: Vec3, h_j: Vec3 },
    /// One DOF about w (w'_j in the distal body); k1, k2 ⊥ w fixed in the proximal body.
    Revolute { w_j: Vec3, k1_i: Vec3, k2_i: Vec3 },
}

impl JointKind {
    /// Number of constraint rows.
    pub fn rows(&self) -> usize {
        match self {
            JointKind::Spherical => 3,
            JointKind::Universal { .. } => 4,
            JointKind::Revolute { .. } => 5,
        }
    }
}

/// A joint between a proximal body i and a distal body j with centre s'_i, s'_j.
#[derive(Debug, Clone)]
pub struct Joint {
    pub name: String,
    pub i: Option<usize>,
    pub j: usize,
    pub si: Vec3,
    pub sj: Vec3,
    pub kind: JointKind,
}

impl Joint {
    fn point(&self) -> PointBlock {
        PointBlock {
            i: self.i,
            j: self.j,
            si: self.si,
            sj: self.sj,
        }
    }
    fn dots(&self) -> Vec<DotBlock> {
        match self.kind {
            JointKind::Spherical => vec![],
            JointKind::Universal { h_i, h_j } => vec![DotBlock {
                i: self.i,
                j: self.j,
                a: h_i,
                b: h_j,
            }],
            JointKind::Revolute { w_j, k1_i, k2_i } => vec![
                DotBlock {
                    i: self.i,
                    j: self.j,
                    a: k1_i,
                    b: w_j,
                },
                DotBlock {
                    i: self.i,
                    j: self.j,
                    a: k2_i,
                    b: w_j,
                },
            ],
        }
    }
}

impl Constraint for Joint {
    fn label(&self) -> String {
        format!("joint {}", self.name)
    }
    fn rows(&self) -> usize {
        self.kind.rows()
    }
    fn kind(&self) -> RowKind {
        RowKind::Joint
    }
    fn bodies(&self) -> (Option<usize>, usize) {
        (self.i, self.j)
    }
    fn phi(&self, q: &Config, _t: f64, out: &mut [f64]) {
        let p = self.point().phi(q);
        out[..3].copy_from_slice(p.as_slice());
        for (k, d) in self.dots().iter().enumerate() {
            out[3 + k] = d.value(q);
        }
    }
    fn jacobian(&self, q: &Config, jac: &mut DMatrixViewMut<f64>) {
        self.point().jacobian(q, jac, 0);
        for (k, d) in self.dots().iter().enumerate() {
            d.jacobian(q, jac, 3 + k);
        }
    }
    fn nu(&self, _q: &Config, _t: f64, out: &mut [f64]) {
        out.fill(0.0);
    }
    fn gamma(&self, q: &Config, v: &DVector<f64>, _t: f64, out: &mut [f64]) {
        let g = self.point().gamma(q, v);
        out[..3].copy_from_slice(g.as_slice());
        for (k, d) in self.dots().iter().enumerate() {
            out[3 + k] = d.gamma(q, v);
        }
    }
}
