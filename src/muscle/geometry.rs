//! Muscle geometry over a consistent motion: musculotendon lengths and velocities, Jacobian
//! rows, and moment arms about the right leg's seven DOFs.
//!
//! Moment arms come from the Jacobian: with Φ_q square and regular, the velocity that moves
//! driver coordinate θ_k at unit rate with every other driver held and every joint kept is
//! v_k = Φ_q⁻¹ e_k, so ∂L_mt/∂θ_k = J_m v_k = (Φ_q⁻ᵀ J_mᵀ)_k. The same solve Φ_qᵀ μ = J_mᵀ
//! turns each muscle into generalized driver loads for the static optimization.
//! Moment arm about a clinical angle: r = −∂L_mt/∂θ (positive when shortening the muscle
//! increases the angle).

use super::{MuscleSet, path};
use crate::error::{Error, Result};
use crate::kinematics::Motion;
use nalgebra::DMatrix;

/// The joints whose drivers the muscles replace (hip, knee, ankle).
pub(crate) fn right_leg_joints(t: &crate::model::ModelTables) -> [usize; 3] {
    [t.named.r_hip, t.named.r_knee, t.named.r_ankle]
}

/// The left leg's joints with muscles (hip, knee, ankle).
pub(crate) fn left_leg_joints(t: &crate::model::ModelTables) -> [usize; 3] {
    [t.named.l_hip, t.named.l_knee, t.named.l_ankle]
}

/// A right-leg DOF whose driver is replaced by the muscles.
#[derive(Debug, Clone)]
pub struct LegDof {
    /// Clinical name, e.g. `r_knee_flexion`.
    pub name: String,
    /// Row of the driver in the constraint system.
    pub row: usize,
    /// Clinical angle = sign × Cardan angle.
    pub sign: f64,
    /// Model joint index.
    pub joint: usize,
}

/// Geometry of one frame.
#[derive(Debug, Clone)]
pub struct GeometryFrame {
    /// L_mt per muscle (m).
    pub lmt_m: Vec<f64>,
    /// L̇_mt per muscle (m/s, lengthening positive).
    pub lmt_dot_m_per_s: Vec<f64>,
    /// J_m rows (muscles × 6·bodies).
    pub jacobian: DMatrix<f64>,
    /// Φ_q⁻ᵀ J_mᵀ (constraint rows × muscles).
    pub partials: DMatrix<f64>,
    /// Moment arms about the clinical right-leg DOFs (DOFs × muscles), m.
    pub moment_arms_m: DMatrix<f64>,
}

/// Muscle geometry over the analysed frames.
#[derive(Debug, Clone)]
pub struct MuscleGeometry {
    pub set: MuscleSet,
    pub dofs: Vec<LegDof>,
    pub frames: Vec<GeometryFrame>,
}

impl MuscleGeometry {
    /// Whether muscle `m` crosses the joint of DOF `k` (moment arms elsewhere are zero).
    pub fn crosses(&self, m: usize, k: usize) -> bool {
        self.set.muscles[m].crossed_joints.contains(&self.dofs[k].joint)
    }
}

/// The seven DOFs of each leg with muscles, in joint order hip, knee, ankle: the right
/// leg's with `right`, then the left leg's with `left`.
pub(crate) fn leg_dofs(motion: &Motion, right: bool, left: bool) -> Vec<LegDof> {
    let t = &motion.calibrated.model.tables;
    let mut out = Vec::new();
    let mut joints = Vec::new();
    if right {
        joints.extend(right_leg_joints(t));
    }
    if left {
        joints.extend(left_leg_joints(t));
    }
    for ji in joints {
        let j = &t.joints[ji];
        let rows = motion.workspace.layout.driver(ji);
        for (row, (name, sign)) in rows.zip(j.dof_names.iter().zip(&j.dof_signs)) {
            out.push(LegDof {
                name: format!("{}_{name}", j.key),
                row,
                sign: *sign,
                joint: ji,
            });
        }
    }
    out
}

/// Geometry of frame `n` of a motion.
pub fn frame(motion: &Motion, set: &MuscleSet, dofs: &[LegDof], n: usize) -> Result<GeometryFrame> {
    let sol = &motion.solutions[n];
    let nm = set.muscles.len();
    let cols = sol.v.len();
    let mut jac = DMatrix::zeros(cols, nm); // Jᵀ, one column per muscle
    let mut lmt = Vec::with_capacity(nm);
    let mut vel = Vec::with_capacity(nm);
    for (m, mu) in set.muscles.iter().enumerate() {
        let mut col = jac.column_mut(m);
        let l = path::length_and_jacobian(&mu.points, &sol.q, &mut col);
        lmt.push(l);
        vel.push(jac.column(m).dot(&sol.v));
    }
    // The kinematics' factorisation of Φ_q solves Φ_qᵀ μ = J_mᵀ for all muscles.
    let partials = sol
        .factor
        .as_ref()
        .and_then(|f| f.solve_transpose_columns(&jac))
        .ok_or_else(|| {
            Error::Numerical(format!(
                "frame {}: Φ_q is singular, moment arms undefined",
                motion.frames[n] + 1
            ))
        })?;
    let mut arms = DMatrix::zeros(dofs.len(), nm);
    for (k, d) in dofs.iter().enumerate() {
        for m in 0..nm {
            arms[(k, m)] = -d.sign * partials[(d.row, m)];
        }
    }
    Ok(GeometryFrame {
        lmt_m: lmt,
        lmt_dot_m_per_s: vel,
        jacobian: jac.transpose(),
        partials,
        moment_arms_m: arms,
    })
}

/// Geometry over every analysed frame, reusing the per-frame geometry of `previous` when it
/// was computed for the same motion and the same muscle paths (the paths do not depend on
/// the cost, F0, reserves or passive settings, so the optimization alone re-runs fast).
pub(crate) fn analyse_reusing(
    motion: &Motion,
    set: MuscleSet,
    previous: Option<&MuscleGeometry>,
    progress: &mut dyn FnMut(usize, usize) -> bool,
) -> Result<MuscleGeometry> {
    if let Some(p) = previous
        && p.frames.len() == motion.frames.len()
        && p.set.muscles.len() == set.muscles.len()
        && p.set
            .muscles
            .iter()
            .zip(&set.muscles)
            .all(|(a, b)| a.points == b.points)
    {
        return Ok(MuscleGeometry {
            set,
            dofs: p.dofs.clone(),
            frames: p.frames.clone(),
        });
    }
    analyse(motion, set, progress)
}

/// Geometry over every analysed frame.
pub fn analyse(
    motion: &Motion,
    set: MuscleSet,
    progress: &mut dyn FnMut(usize, usize) -> bool,
) -> Result<MuscleGeometry> {
    let left = set.muscles.iter().any(|m| m.key.ends_with("_l"));
    let right = set.muscles.iter().any(|m| !m.key.ends_with("_l"));
    let dofs = leg_dofs(motion, right, left);
    let mut frames = Vec::with_capacity(motion.frames.len());
    for n in 0..motion.frames.len() {
        if !progress(n, motion.frames.len()) {
            return Err(Error::Cancelled);
        }
        frames.push(frame(motion, &set, &dofs, n)?);
    }
    Ok(MuscleGeometry { set, dofs, frames })
}
