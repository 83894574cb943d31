//! Plug-in Gait's subject constants the segments need and a capture may not give — the
//! tibial torsion and the static foot offsets — read back from the vendor's own segment
//! axes when the capture stores them (`RTIO/RTIA/RTIL/RTIP`, `RFOO/…`: each segment's
//! origin and its three axes' ends). The tibia axes Plug-in Gait writes are its proximal
//! tibia, so the turn about the long axis between them and the ankle-based tibia is its
//! torsion; its foot axes against the uncorrected foot give the two offsets. The same
//! comparison, when the subject gives the constants, says whether the vendor's outputs were
//! made with them.

use crate::math::{Mat3, Vec3, is_finite3};
use crate::trial::{MarkerTrack, Side};

/// A vendor segment's O/A/L/P tracks (its origin and three axes' ends), when all four exist.
fn vendor_tracks<'a>(points: &'a [MarkerTrack], stem: &str) -> Option<[&'a [Vec3]; 4]> {
    let get = |s: &str| {
        let name = format!("{stem}{s}");
        points.iter().find(|t| t.name == name).map(|t| t.positions.as_slice())
    };
    Some([get("O")?, get("A")?, get("L")?, get("P")?])
}

/// Those tracks' Plug-in Gait axes at frame k.
fn vendor_axes(tracks: &Option<[&[Vec3]; 4]>, k: usize) -> Option<Mat3> {
    let t = tracks.as_ref()?;
    let p = |i: usize| -> Option<Vec3> { t[i].get(k).copied().filter(is_finite3) };
    let o = p(0)?;
    let cols = [p(1)? - o, p(2)? - o, p(3)? - o];
    let m = Mat3::from_columns(&[cols[0].normalize(), cols[1].normalize(), cols[2].normalize()]);
    // A rotation (the vendor writes unit axes 100 mm long; a gap or a stub is not one).
    ((m.transpose() * m - Mat3::identity()).norm() < 1e-3).then_some(m)
}

/// The median of the finite values, if at least `min` of them.
fn median(mut v: Vec<f64>, min: usize) -> Option<f64> {
    v.retain(|x| x.is_finite());
    if v.len() < min {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// What the vendor's axes imply for one side.
#[derive(Debug, Clone, Copy, Default)]
pub struct Implied {
    /// Tibial torsion (rad, Plug-in Gait's sign).
    pub tibial_torsion_rad: Option<f64>,
    /// Static foot offsets [plantarflexion, rotation] (rad, Plug-in Gait's signs).
    pub foot_offsets_rad: Option<[f64; 2]>,
}

/// The largest rotation (rad) off the long axis between the vendor's tibia and gaitlab's
/// for the torsion to be read from them: the two must be the same tibia but for its turn.
const OFF_AXIS_RAD: f64 = 0.035;

/// The constants the vendor's axes imply on `side`, over `frames`: `shank` the ankle-based
/// tibia, `tracking` the uncorrected foot (ISB axes), both per frame.
pub fn implied(
    points: &[MarkerTrack],
    side: Side,
    frames: &[usize],
    shank_pig: &dyn Fn(usize) -> Mat3,
    tracking_isb: &dyn Fn(usize) -> Mat3,
) -> Implied {
    let p = if side == Side::Right { "R" } else { "L" };
    let mut turns = Vec::new();
    let mut pitches = Vec::new();
    let mut yaws = Vec::new();
    let (tibia, foot_tracks) = (
        vendor_tracks(points, &format!("{p}TI")),
        vendor_tracks(points, &format!("{p}FO")),
    );
    for &k in frames {
        if let Some(tib) = vendor_axes(&tibia, k) {
            let rel = tib.transpose() * shank_pig(k);
            // About Z only: the long axes agree.
            if rel.iter().all(|x| x.is_finite()) && rel[(2, 2)].clamp(-1.0, 1.0).acos() < OFF_AXIS_RAD {
                turns.push(rel[(1, 0)].atan2(rel[(0, 0)]));
            }
        }
        if let Some(foot) = vendor_axes(&foot_tracks, k) {
            // Plug-in Gait's foot axes back to ISB: x = −Z, y = X, z = −Y.
            let isb = Mat3::from_columns(&[-foot.column(2), foot.column(0).into(), -foot.column(1)]);
            let rel = tracking_isb(k).transpose() * isb;
            let x = rel.column(0);
            if x.iter().all(|v| v.is_finite()) {
                pitches.push(x[1].atan2(x[0]));
                yaws.push((-x[2]).clamp(-1.0, 1.0).asin());
            }
        }
    }
    const MIN_FRAMES: usize = 10;
    let sign = if side == Side::Right { 1.0 } else { -1.0 };
    Implied {
        tibial_torsion_rad: median(turns, MIN_FRAMES).map(|t| sign * t),
        foot_offsets_rad: median(pitches, MIN_FRAMES)
            .zip(median(yaws, MIN_FRAMES))
            .map(|(pf, yaw)| [pf, sign * yaw]),
    }
}
