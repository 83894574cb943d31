//! The classical Newton–Euler free-body solution of the right leg, foot → shank → thigh
//! (thesis Eqs. 4.1–4.5): an independent check of the multibody inverse dynamics that
//! uses the consistent kinematics and the ground reaction, not the constraint equations.

use super::{FootReaction, GRAVITY};
use crate::math::Vec3;
use crate::model::ScaledModel;
use crate::multibody::{Config, omega, rdot};
use nalgebra::DVector;

/// Force and couple exerted on the distal segment by the proximal one at a joint (global).
#[derive(Debug, Clone, Copy)]
pub struct Wrench {
    pub force: Vec3,
    pub moment: Vec3,
    pub centre: Vec3,
}

/// Right ankle, knee and hip wrenches by Newton–Euler.
pub(crate) fn right_leg(
    model: &ScaledModel,
    q: &Config,
    v: &DVector<f64>,
    vdot: &DVector<f64>,
    reaction: Option<&FootReaction>,
    free_moment: bool,
) -> [Wrench; 3] {
    let t = &model.tables;
    let n = &t.named;
    let (foot, shank, thigh) = (n.r_foot, n.r_shank, n.r_thigh);
    let (ankle, knee, hip) = (n.r_ankle, n.r_knee, n.r_hip);
    // Newton's and Euler's equations of one body: m (a − g) and ḣ (global).
    let body = |k: usize| -> (Vec3, Vec3) {
        let b = &model.bodies[k];
        let (w, wd) = (omega(v, k), omega(vdot, k));
        let j = b.inertia;
        let hdot_local = Vec3::new(
            j.x * wd.x - (j.y - j.z) * w.y * w.z,
            j.y * wd.y - (j.z - j.x) * w.z * w.x,
            j.z * wd.z - (j.x - j.y) * w.x * w.y,
        );
        ((rdot(vdot, k) - GRAVITY) * b.mass_kg, q.poses[k].a * hdot_local)
    };
    let centre = |ji: usize| -> Vec3 {
        let d = t.joints[ji].distal;
        q.poses[d].point(&model.joint_centres[ji].1)
    };
    let (pa, pk, ph) = (centre(ankle), centre(knee), centre(hip));
    // Foot (4.3).
    let (ma1, h1) = body(foot);
    let r1 = q.poses[foot].r;
    let (f_grf, m_grf) = match reaction {
        Some(r) => {
            let mut m = (r.cop - r1).cross(&r.force);
            if free_moment {
                m += Vec3::new(0.0, r.free_moment, 0.0);
            }
            (r.force, m)
        }
        None => (Vec3::zeros(), Vec3::zeros()),
    };
    let f_ankle = ma1 - f_grf;
    let n_ankle = h1 - m_grf - (pa - r1).cross(&f_ankle);
    // Shank (4.4).
    let (ma2, h2) = body(shank);
    let r2 = q.poses[shank].r;
    let f_knee = ma2 + f_ankle;
    let n_knee = h2 - (pk - r2).cross(&f_knee) + (pa - r2).cross(&f_ankle) + n_ankle;
    // Thigh (4.5).
    let (ma3, h3) = body(thigh);
    let r3 = q.poses[thigh].r;
    let f_hip = ma3 + f_knee;
    let n_hip = h3 - (ph - r3).cross(&f_hip) + (pk - r3).cross(&f_knee) + n_knee;
    [
        Wrench {
            force: f_ankle,
            moment: n_ankle,
            centre: pa,
        },
        Wrench {
            force: f_knee,
            moment: n_knee,
            centre: pk,
        },
        Wrench {
            force: f_hip,
            moment: n_hip,
            centre: ph,
        },
    ]
}
