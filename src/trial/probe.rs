//! A look at a capture without opening it as a trial: what it names, and whether the subject
//! stands still in it — what pairing a walk with its static trial needs.

use super::MarkerData;
use crate::error::Result;
use crate::math::Vec3;
use std::path::Path;

pub use super::c3d::C3dSummary;

/// The labels, subjects and frame count of a C3D from its header and parameters alone.
pub fn summary(path: &Path, subject: Option<&str>) -> Result<C3dSummary> {
    if !path.extension().is_some_and(|e| e.eq_ignore_ascii_case("c3d")) {
        // A TRC names no subject: its labels from the markers.
        let m = markers(path, None)?;
        return Ok(C3dSummary {
            labels: m.markers.iter().map(|t| t.name.clone()).collect(),
            subjects: Vec::new(),
            frames: m.frames,
            rate_hz: m.rate_hz,
        });
    }
    super::c3d::read_summary(path, subject)
}

/// The markers of a capture (metres, the file's own axes), `subject`'s in a capture of several.
pub fn markers(path: &Path, subject: Option<&str>) -> Result<MarkerData> {
    super::manifest::read_markers_only(path, subject)
}

/// How much a recording moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stillness {
    /// Travel of the centroid of the markers seen in every frame, first frame to last (m).
    pub travel_m: f64,
    /// How far the markers stray from their own median positions: per marker the 95th
    /// percentile of its distances, then the 75th percentile over markers (m) — small when
    /// the subject stands (a hand may fidget), large for walking on a treadmill, where the
    /// centroid does not travel but the legs and arms swing.
    pub stray_m: f64,
}

/// Below both, a recording is a static trial: the subject stands (m).
const STATIC_TRAVEL_M: f64 = 0.15;
const STATIC_STRAY_M: f64 = 0.08;

impl Stillness {
    /// Measure a recording (NaN-free markers only; both 0 when there are none).
    pub fn of(m: &MarkerData) -> Stillness {
        let finite = |p: &&Vec3| crate::math::is_finite3(p);
        let always: Vec<&super::MarkerTrack> = m
            .markers
            .iter()
            .filter(|t| !t.positions.is_empty() && t.positions.iter().all(crate::math::is_finite3))
            .collect();
        let travel_m = if m.frames < 2 {
            0.0
        } else if always.is_empty() {
            // No marker seen throughout (gaps everywhere): the median over markers of the way
            // from where each is first seen to where it is last seen — not 0, which would call
            // any gappy walk a static.
            let mut d: Vec<f64> = m
                .markers
                .iter()
                .filter_map(|t| {
                    let first = t.positions.iter().find(|p| finite(p))?;
                    let last = t.positions.iter().rev().find(|p| finite(p))?;
                    Some((last - first).norm())
                })
                .collect();
            d.sort_by(f64::total_cmp);
            d.get(d.len() / 2).copied().unwrap_or(0.0)
        } else {
            let centroid = |k: usize| always.iter().map(|t| t.positions[k]).sum::<Vec3>() / always.len() as f64;
            (centroid(m.frames - 1) - centroid(0)).norm()
        };
        let mut strays: Vec<f64> = m
            .markers
            .iter()
            .filter_map(|t| {
                let seen: Vec<&Vec3> = t.positions.iter().filter(finite).collect();
                if seen.len() < 2 {
                    return None;
                }
                let median = |axis: usize| {
                    let mut v: Vec<f64> = seen.iter().map(|p| p[axis]).collect();
                    v.sort_by(f64::total_cmp);
                    v[v.len() / 2]
                };
                let centre = Vec3::new(median(0), median(1), median(2));
                let mut d: Vec<f64> = seen.iter().map(|p| (*p - centre).norm()).collect();
                d.sort_by(f64::total_cmp);
                Some(d[((d.len() - 1) as f64 * 0.95) as usize])
            })
            .collect();
        strays.sort_by(f64::total_cmp);
        let stray_m = match strays.len() {
            0 => 0.0,
            n => strays[((n - 1) as f64 * 0.75) as usize],
        };
        Stillness { travel_m, stray_m }
    }
    /// The subject stands: no travel, and the markers stay where they are.
    pub fn is_static(&self) -> bool {
        self.travel_m < STATIC_TRAVEL_M && self.stray_m < STATIC_STRAY_M
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trial::{LengthUnit, MarkerTrack};

    fn data(f: impl Fn(usize, usize) -> Vec3) -> MarkerData {
        MarkerData {
            path: "x".into(),
            rate_hz: 100.0,
            frames: 200,
            first_frame: 1,
            source_units: LengthUnit::M,
            markers: (0..10)
                .map(|i| MarkerTrack {
                    name: format!("M{i}"),
                    positions: (0..200).map(|k| f(i, k)).collect(),
                })
                .collect(),
            virtual_points: vec![],
            model_outputs: vec![],
            outputs: vec![],
        }
    }

    #[test]
    fn standing_walking_and_a_treadmill_are_told_apart() {
        // Standing: a few millimetres of sway.
        let stand = data(|i, k| Vec3::new(0.003 * (k as f64 * 0.05).sin(), 0.1 * i as f64, 0.0));
        assert!(Stillness::of(&stand).is_static());
        // Walking over ground: 1.2 m/s.
        let walk = data(|i, k| Vec3::new(1.2 * k as f64 / 100.0, 0.1 * i as f64, 0.0));
        assert!(!Stillness::of(&walk).is_static());
        // A treadmill: no travel, but the legs swing ±0.3 m.
        let treadmill = data(|i, k| Vec3::new(0.3 * (k as f64 * 0.06 + i as f64).sin(), 0.1 * i as f64, 0.0));
        let s = Stillness::of(&treadmill);
        assert!(s.travel_m < 0.15 && !s.is_static(), "{s:?}");
        // A walk where every marker has a gap somewhere still travels.
        let gappy = data(|i, k| {
            if k == 10 + 15 * i {
                crate::math::nan3()
            } else {
                Vec3::new(1.2 * k as f64 / 100.0, 0.1 * i as f64, 0.0)
            }
        });
        let s = Stillness::of(&gappy);
        assert!(s.travel_m > 2.0 && !s.is_static(), "{s:?}");
    }
}
