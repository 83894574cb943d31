//! Technical clusters (CAST): a landmark recorded only in the static trial is expressed
//! relative to three or more markers on the same segment, then rebuilt frame by frame in
//! the dynamic trial by a least-squares rigid fit (SVD / Kabsch) that tolerates a missing
//! cluster marker when four or more are used.

use crate::math::{Mat3, Vec3, is_finite3};
use std::collections::BTreeMap;

/// One calibrated cluster landmark.
#[derive(Debug, Clone)]
pub struct ClusterLandmark {
    /// Cluster marker positions in the static trial (mean over its frames; NaN if missing there).
    pub reference: Vec<Vec3>,
    /// Landmark position in the static trial.
    pub landmark: Vec3,
}

/// What a static trial calibrates: cluster landmarks by name, and per segment with a
/// `static_frame` the rotation from its tracking frame to its anatomical frame.
#[derive(Debug, Clone, Default)]
pub struct StaticCalibration {
    pub landmarks: BTreeMap<String, ClusterLandmark>,
    /// Segment → R with anatomical = tracking · R (Plug-in Gait's foot offsets).
    pub frame_offsets: BTreeMap<String, Mat3>,
}

impl StaticCalibration {
    pub fn new() -> Self {
        Self::default()
    }
    /// A calibrated cluster landmark.
    pub fn get(&self, name: &str) -> Option<&ClusterLandmark> {
        self.landmarks.get(name)
    }
    pub fn insert(&mut self, name: String, landmark: ClusterLandmark) {
        self.landmarks.insert(name, landmark);
    }
    /// Nothing calibrated.
    pub fn is_empty(&self) -> bool {
        self.landmarks.is_empty() && self.frame_offsets.is_empty()
    }
}

/// The rotation nearest to `m` (polar decomposition by SVD): the mean of rotations made
/// a rotation again.
pub(crate) fn nearest_rotation(m: &Mat3) -> Option<Mat3> {
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let d = (u * vt).determinant().signum();
    Some(u * Mat3::from_diagonal(&Vec3::new(1.0, 1.0, d)) * vt)
}

pub use crate::math::kabsch;

impl ClusterLandmark {
    /// Rebuild the landmark from the cluster markers of one dynamic frame (NaN = missing);
    /// None when fewer than three usable markers remain.
    pub fn reconstruct(&self, dynamic: &[Vec3]) -> Option<Vec3> {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for (r, d) in self.reference.iter().zip(dynamic) {
            if is_finite3(r) && is_finite3(d) {
                a.push(*r);
                b.push(*d);
            }
        }
        let (rot, t) = kabsch(&a, &b)?;
        Some(rot * self.landmark + t)
    }
}
