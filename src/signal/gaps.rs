//! Marker gaps: found, short ones filled by a cubic spline, long ones reported and left.

use super::spline::CubicSpline;
use crate::math::{Vec3, is_finite3};
use serde::Serialize;

/// A run of missing frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Gap {
    pub start: usize,
    pub len: usize,
    /// Filled by interpolation.
    pub filled: bool,
}

/// Gap summary of one marker.
#[derive(Debug, Clone, Default, Serialize)]
pub struct GapReport {
    /// Number of runs of missing frames (leading and trailing ones included).
    pub count: usize,
    /// Longest run (frames).
    pub longest_frames: usize,
    /// Longest run (s).
    pub longest_s: f64,
    /// Frames missing in the raw data.
    pub missing_frames: usize,
    /// Runs filled by spline interpolation.
    pub filled: usize,
    /// Runs left missing (longer than the threshold, or at the ends of the trial).
    pub unfilled: usize,
    /// The runs.
    #[serde(skip)]
    pub gaps: Vec<Gap>,
}

/// Runs of missing frames.
pub(crate) fn find_gaps(track: &[Vec3]) -> Vec<Gap> {
    let mut gaps = Vec::new();
    let mut k = 0;
    while k < track.len() {
        if is_finite3(&track[k]) {
            k += 1;
            continue;
        }
        let start = k;
        while k < track.len() && !is_finite3(&track[k]) {
            k += 1;
        }
        gaps.push(Gap {
            start,
            len: k - start,
            filled: false,
        });
    }
    gaps
}

/// Fill interior gaps of at most `max_gap_frames` frames by a not-a-knot spline through
/// the valid samples; return the report (computed on the raw data).
pub(crate) fn fill_short_gaps(track: &mut [Vec3], max_gap_frames: usize, rate_hz: f64) -> GapReport {
    let n = track.len();
    let mut gaps = find_gaps(track);
    let mut rep = GapReport {
        count: gaps.len(),
        longest_frames: gaps.iter().map(|g| g.len).max().unwrap_or(0),
        missing_frames: gaps.iter().map(|g| g.len).sum(),
        ..Default::default()
    };
    rep.longest_s = rep.longest_frames as f64 / rate_hz;
    let fillable: Vec<usize> = gaps
        .iter()
        .enumerate()
        .filter(|(_, g)| g.start > 0 && g.start + g.len < n && g.len <= max_gap_frames)
        .map(|(i, _)| i)
        .collect();
    if !fillable.is_empty() {
        let valid: Vec<usize> = (0..n).filter(|&k| is_finite3(&track[k])).collect();
        if valid.len() >= 4 {
            let x: Vec<f64> = valid.iter().map(|&k| k as f64).collect();
            let splines: Vec<CubicSpline> = (0..3)
                .map(|c| {
                    let y: Vec<f64> = valid.iter().map(|&k| track[k][c]).collect();
                    {
                        // The samples are the finite ones, at increasing frame times.
                        #[allow(clippy::expect_used)]
                        CubicSpline::new(&x, &y).expect("valid samples are finite and increasing")
                    }
                })
                .collect();
            for &i in &fillable {
                let g = gaps[i];
                for k in g.start..g.start + g.len {
                    track[k] = Vec3::new(
                        splines[0].eval(k as f64),
                        splines[1].eval(k as f64),
                        splines[2].eval(k as f64),
                    );
                }
                gaps[i].filled = true;
            }
        }
    }
    rep.filled = gaps.iter().filter(|g| g.filled).count();
    rep.unfilled = rep.count - rep.filled;
    rep.gaps = gaps;
    rep
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::nan3;

    #[test]
    fn short_gaps_filled_long_and_end_gaps_kept() {
        let mut t: Vec<Vec3> = (0..40).map(|k| Vec3::new(k as f64, (k * k) as f64, 1.0)).collect();
        t[0] = nan3();
        for k in 10..12 {
            t[k] = nan3();
        }
        for k in 20..30 {
            t[k] = nan3();
        }
        let r = fill_short_gaps(&mut t, 5, 100.0);
        assert_eq!(r.count, 3);
        assert_eq!(r.filled, 1);
        assert_eq!(r.unfilled, 2);
        assert_eq!(r.longest_frames, 10);
        assert!((t[10].y - 100.0).abs() < 1e-9, "quadratic recovered: {}", t[10].y);
        assert!(t[25].x.is_nan() && t[0].x.is_nan());
    }
}
