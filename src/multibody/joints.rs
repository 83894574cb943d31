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
    /// A centre that slides in the proximal body with the joint angle (gait2392's knee).
    pub slide: Option<std::sync::Arc<Slide>>,
}

/// The displacement d(θ) of a joint's centre in the proximal body as a function of the first
/// Cardan angle θ of A_iᵀ A_j (the flexion angle of a revolute joint about z): x and y
/// SimmSplines (m, rad), d(0) = 0, times `scale`. Φ's point rows become
/// r_i + A_i (s'_i + d(θ)) − r_j − A_j s'_j; the Jacobian gains A_i d'(θ) ∂θ/∂q (θ's driver
/// row), γ gains −A_i (2 ω̃'_i d' θ̇ + d'' θ̇²) + A_i d' g_θ (g_θ = −J̇_θ v, the driver's γ) and
/// uses s'_i + d in its ω̃ω̃ term.
#[derive(Debug, Clone, PartialEq)]
pub struct Slide {
    pub x: super::spline::SimmSpline,
    pub y: super::spline::SimmSpline,
    pub scale: f64,
}

impl Slide {
    /// d, d′, d″ at θ.
    pub fn at(&self, th: f64) -> (Vec3, Vec3, Vec3) {
        let (x, y) = (self.x.eval2(th), self.y.eval2(th));
        let k = self.scale;
        (
            Vec3::new(x.0, y.0, 0.0) * k,
            Vec3::new(x.1, y.1, 0.0) * k,
            Vec3::new(x.2, y.2, 0.0) * k,
        )
    }
}

/// Velocity of the distal body's joint point relative to the proximal body's material point
/// under it, A_i d′(θ) θ̇ (zero without a slide): the joint force's power is f · this.
pub(crate) fn slide_velocity(slide: &Slide, q: &Config, v: &DVector<f64>, i: Option<usize>, j: usize) -> Vec3 {
    let (th, _, _, thd, _) = angle_terms(q, i, j, Some(v));
    let (_, ai) = super::constraint::frame(q, i);
    ai * slide.at(th).1 * thd
}

/// θ (first Cardan angle of A_iᵀA_j), its Jacobian rows on ω'_i and ω'_j, θ̇ and g_θ.
fn angle_terms(q: &Config, i: Option<usize>, j: usize, v: Option<&DVector<f64>>) -> (f64, Vec3, Vec3, f64, f64) {
    use super::constraint::{frame, omega_of};
    use super::drivers::{b_dot_thetadot, b_inverse, cardan_zxy};
    let (_, ai) = frame(q, i);
    let (_, aj) = frame(q, Some(j));
    let rr = ai.transpose() * aj;
    let th = cardan_zxy(&rr);
    let binv = b_inverse(&th);
    let on_i = -binv.row(0).transpose();
    let on_j = (binv * rr).row(0).transpose();
    let (mut thd, mut g0) = (0.0, 0.0);
    if let Some(v) = v {
        let (wi, wj) = (omega_of(v, i), omega_of(v, Some(j)));
        let rates = binv * (rr * wj - wi);
        let g = binv * (wi.cross(&(rr * wj)) + b_dot_thetadot(&th, &rates));
        thd = rates[0];
        g0 = g[0];
    }
    (th.x, on_i, on_j, thd, g0)
}

impl Joint {
    /// The centre in the proximal body at configuration q (s'_i, plus the slide).
    pub fn centre_in_proximal(&self, q: &Config) -> Vec3 {
        match &self.slide {
            None => self.si,
            Some(s) => self.si + s.at(angle_terms(q, self.i, self.j, None).0).0,
        }
    }
    fn point_at(&self, q: &Config) -> PointBlock {
        PointBlock {
            i: self.i,
            j: self.j,
            si: self.centre_in_proximal(q),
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
        let p = self.point_at(q).phi(q);
        out[..3].copy_from_slice(p.as_slice());
        for (k, d) in self.dots().iter().enumerate() {
            out[3 + k] = d.value(q);
        }
    }
    fn jacobian(&self, q: &Config, jac: &mut DMatrixViewMut<f64>) {
        self.point_at(q).jacobian(q, jac, 0);
        if let Some(s) = &self.slide {
            let (th, on_i, on_j, _, _) = angle_terms(q, self.i, self.j, None);
            let (_, ai) = super::constraint::frame(q, self.i);
            let dd = ai * s.at(th).1;
            for r in 0..3 {
                super::constraint::put_row(jac, r, self.i, 3, &(on_i * dd[r]));
                super::constraint::put_row(jac, r, Some(self.j), 3, &(on_j * dd[r]));
            }
        }
        for (k, d) in self.dots().iter().enumerate() {
            d.jacobian(q, jac, 3 + k);
        }
    }
    fn nu(&self, _q: &Config, _t: f64, out: &mut [f64]) {
        out.fill(0.0);
    }
    fn gamma(&self, q: &Config, v: &DVector<f64>, _t: f64, out: &mut [f64]) {
        let mut g = self.point_at(q).gamma(q, v);
        if let Some(s) = &self.slide {
            let (th, _, _, thd, g0) = angle_terms(q, self.i, self.j, Some(v));
            let (_, ai) = super::constraint::frame(q, self.i);
            let wi = super::constraint::omega_of(v, self.i);
            let (_, d1, d2) = s.at(th);
            g += ai * (-2.0 * wi.cross(&d1) * thd - d2 * thd * thd + d1 * g0);
        }
        out[..3].copy_from_slice(g.as_slice());
        for (k, d) in self.dots().iter().enumerate() {
            out[3 + k] = d.gamma(q, v);
        }
    }
}
