//! Cartesian multibody kinematics with Euler parameters (Nikravesh): configurations,
//! one constraint trait with the coincident-point and dot-product blocks, spherical /
//! universal / revolute joints, Cardan-angle and base drivers, the assembled system and
//! its position, velocity and acceleration analyses.

pub mod constraint;
pub mod drivers;
pub mod euler;
pub mod factor;
pub mod joints;
pub mod solve;
pub mod spline;
pub mod system;

use crate::math::{Mat3, Vec3};
use euler::EulerParams;
use nalgebra::DVector;

/// Pose of one body: CoM position (global), Euler parameters and the cached rotation matrix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub r: Vec3,
    pub p: EulerParams,
    pub a: Mat3,
}

impl Pose {
    /// A pose from position and Euler parameters.
    pub fn new(r: Vec3, p: EulerParams) -> Pose {
        Pose { r, p, a: p.a() }
    }
    /// A pose from position and rotation matrix.
    pub fn from_matrix(r: Vec3, a: &Mat3) -> Pose {
        Pose::new(r, EulerParams::from_matrix(a))
    }
    /// Global position of a body-fixed point s'.
    pub fn point(&self, s: &Vec3) -> Vec3 {
        self.r + self.a * s
    }
}

/// A configuration q: the pose of every body.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    pub poses: Vec<Pose>,
}

impl Config {
    /// Number of bodies.
    pub fn n(&self) -> usize {
        self.poses.len()
    }
    /// Apply a velocity-space increment [Δr_k, Δπ'_k] (exact retraction).
    pub fn retract(&mut self, delta: &DVector<f64>) {
        for (k, pose) in self.poses.iter_mut().enumerate() {
            let dr = Vec3::new(delta[6 * k], delta[6 * k + 1], delta[6 * k + 2]);
            let dpi = Vec3::new(delta[6 * k + 3], delta[6 * k + 4], delta[6 * k + 5]);
            *pose = Pose::new(pose.r + dr, pose.p.retract(&dpi));
        }
    }
    /// Copy retracted by `delta`.
    pub fn retracted(&self, delta: &DVector<f64>) -> Config {
        let mut c = self.clone();
        c.retract(delta);
        c
    }
}

/// ṙ of body k in a velocity vector [ṙ_1, ω'_1, ...].
pub fn rdot(v: &DVector<f64>, k: usize) -> Vec3 {
    Vec3::new(v[6 * k], v[6 * k + 1], v[6 * k + 2])
}

/// ω' (body components) of body k in a velocity vector.
pub fn omega(v: &DVector<f64>, k: usize) -> Vec3 {
    Vec3::new(v[6 * k + 3], v[6 * k + 4], v[6 * k + 5])
}

/// A prescribed function of time with its first two derivatives.
pub trait TimeFunction: Send + Sync + std::fmt::Debug {
    /// (value, first derivative, second derivative) at `t`.
    fn eval3(&self, t: f64) -> (f64, f64, f64);
}

impl TimeFunction for crate::signal::spline::CubicSpline {
    fn eval3(&self, t: f64) -> (f64, f64, f64) {
        crate::signal::spline::CubicSpline::eval3(self, t)
    }
}

/// A constant.
#[derive(Debug, Clone, Copy)]
pub struct Constant(pub f64);

impl TimeFunction for Constant {
    fn eval3(&self, _t: f64) -> (f64, f64, f64) {
        (self.0, 0.0, 0.0)
    }
}

/// Fourier series a0 + Σ (a_k cos kωt + b_k sin kωt) plus a linear trend.
#[derive(Debug, Clone)]
pub struct Fourier {
    pub period_s: f64,
    pub a0: f64,
    pub slope: f64,
    pub cos: Vec<f64>,
    pub sin: Vec<f64>,
    /// Time of phase 0.
    pub t0: f64,
}

impl TimeFunction for Fourier {
    fn eval3(&self, t: f64) -> (f64, f64, f64) {
        let w = 2.0 * std::f64::consts::PI / self.period_s;
        let tt = t - self.t0;
        let (mut v, mut d, mut dd) = (self.a0 + self.slope * tt, self.slope, 0.0);
        for (k, (a, b)) in self.cos.iter().zip(&self.sin).enumerate() {
            let kw = (k + 1) as f64 * w;
            let (s, c) = (kw * tt).sin_cos();
            v += a * c + b * s;
            d += kw * (-a * s + b * c);
            dd += -kw * kw * (a * c + b * s);
        }
        (v, d, dd)
    }
}
