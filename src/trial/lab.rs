//! Laboratory axes: which lab axis is up and which is forward, detected from the data
//! (up from the vertical ground reaction and the plate normals, forward from the travel
//! of the pelvis) or given in the manifest, and the rotation into the ISB frame.

use super::{ForcePlate, MarkerTrack};
use crate::error::{Error, Result};
use crate::math::{Mat3, Vec3, is_finite3, median};
use serde::Serialize;

/// A signed lab axis such as "+Y" or "-Z".
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Axis {
    /// 0 = X, 1 = Y, 2 = Z.
    pub index: usize,
    /// +1 or −1.
    pub sign: f64,
}

impl Axis {
    /// Parse "+X", "-y", "Z".
    pub fn parse(s: &str) -> Option<Axis> {
        let s = s.trim();
        let (sign, rest) = match s.as_bytes().first()? {
            b'+' => (1.0, &s[1..]),
            b'-' => (-1.0, &s[1..]),
            _ => (1.0, s),
        };
        let index = match rest.to_ascii_uppercase().as_str() {
            "X" => 0,
            "Y" => 1,
            "Z" => 2,
            _ => return None,
        };
        Some(Axis { index, sign })
    }
    /// "+Y" style name.
    pub fn name(&self) -> String {
        format!(
            "{}{}",
            if self.sign > 0.0 { '+' } else { '-' },
            ["X", "Y", "Z"][self.index]
        )
    }
    /// Unit vector of this axis in lab coordinates.
    pub fn vector(&self) -> Vec3 {
        let mut v = Vec3::zeros();
        v[self.index] = self.sign;
        v
    }
    fn from_vector(v: &Vec3, exclude: Option<usize>) -> Option<Axis> {
        let mut best = None;
        let mut best_abs = 0.0;
        for i in 0..3 {
            if Some(i) == exclude {
                continue;
            }
            if v[i].abs() > best_abs {
                best_abs = v[i].abs();
                best = Some(Axis {
                    index: i,
                    sign: v[i].signum(),
                });
            }
        }
        best
    }
}

/// The lab's up and forward axes, and how they were found.
#[derive(Debug, Clone, Serialize)]
pub struct LabAxes {
    pub up: Axis,
    pub forward: Axis,
    /// "manifest", or what the detection used.
    pub how: String,
}

impl LabAxes {
    /// Identity mapping (lab already ISB).
    pub fn isb() -> LabAxes {
        LabAxes {
            up: Axis { index: 1, sign: 1.0 },
            forward: Axis { index: 0, sign: 1.0 },
            how: "identity".into(),
        }
    }
    /// Rotation taking lab coordinates to ISB (X forward, Y up, Z = X × Y, to the right).
    pub fn rotation(&self) -> Mat3 {
        let x = self.forward.vector();
        let y = self.up.vector();
        let z = x.cross(&y);
        Mat3::from_rows(&[x.transpose(), y.transpose(), z.transpose()])
    }
}

fn norm_name(s: &str) -> String {
    s.chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .collect::<String>()
        .to_ascii_uppercase()
}

/// Pelvis markers by name: ASIS, PSIS, sacrum.
fn pelvis_groups(markers: &[MarkerTrack]) -> (Vec<&MarkerTrack>, Vec<&MarkerTrack>) {
    let mut front = Vec::new();
    let mut back = Vec::new();
    for m in markers {
        let n = norm_name(&m.name);
        if n.contains("ASI") {
            front.push(m);
        } else if n.contains("PSI") || n.contains("SACR") || n == "VSAC" || n == "S2" || n.ends_with("SACRAL") {
            back.push(m);
        }
    }
    (front, back)
}

fn mean_track(ts: &[&MarkerTrack], k: usize) -> Option<Vec3> {
    let v: Vec<Vec3> = ts.iter().map(|t| t.positions[k]).filter(is_finite3).collect();
    (!v.is_empty()).then(|| v.iter().sum::<Vec3>() / v.len() as f64)
}

/// Detect the lab axes (any of `up` / `forward` may be given).
pub(crate) fn detect(
    markers: &[MarkerTrack],
    plates: &[ForcePlate],
    given_up: Option<Axis>,
    given_forward: Option<Axis>,
    default_up: Axis,
) -> Result<LabAxes> {
    let mut how = Vec::new();
    let marker_median = |axis: usize| median(markers.iter().flat_map(|m| m.positions.iter().map(move |p| p[axis])));
    let up = match given_up {
        Some(u) => {
            how.push("up from the manifest".to_string());
            u
        }
        None => {
            // Plate normals (C3D corners), else the axis carrying the vertical force.
            let mut normal = Vec3::zeros();
            let mut floor_pts: Vec<Vec3> = Vec::new();
            for p in plates {
                if let Some(c) = p.corners {
                    let n = (c[0] - c[1]).cross(&(c[0] - c[3]));
                    normal += if normal.dot(&n) < 0.0 { -n } else { n };
                    floor_pts.extend(c);
                }
            }
            let axis = if normal.norm() > 0.0 {
                how.push("up along the plate normal".into());
                Axis::from_vector(&normal, None).map(|a| a.index)
            } else if !plates.is_empty() {
                let mut sums = Vec3::zeros();
                for p in plates {
                    for f in &p.force {
                        sums += f.abs();
                    }
                    floor_pts.push(p.origin);
                }
                how.push("up along the largest ground-reaction component".into());
                Axis::from_vector(&sums, None).map(|a| a.index)
            } else {
                None
            };
            match axis {
                Some(i) => {
                    let floor = median(floor_pts.iter().map(|p| p[i]));
                    let sign = match (marker_median(i), floor) {
                        (Some(m), Some(f)) if (m - f).abs() > 0.05 => (m - f).signum(),
                        _ => {
                            // Fall back to the direction of the mean ground reaction.
                            let s: f64 = plates.iter().flat_map(|p| p.force.iter().map(|f| f[i])).sum();
                            if s == 0.0 { 1.0 } else { s.signum() }
                        }
                    };
                    how.push("sign: markers above the floor".into());
                    Axis { index: i, sign }
                }
                None => {
                    how.push(format!("up {} by convention (no force data)", default_up.name()));
                    default_up
                }
            }
        }
    };
    let forward = match given_forward {
        Some(f) => {
            if f.index == up.index {
                return Err(Error::setting(
                    "lab.forward",
                    format!("{} is parallel to up {}", f.name(), up.name()),
                ));
            }
            how.push("forward from the manifest".into());
            f
        }
        None => {
            let horizontal = |v: Vec3| {
                let mut h = v;
                h[up.index] = 0.0;
                h
            };
            let (front, back) = pelvis_groups(markers);
            let all: Vec<&MarkerTrack> = front.iter().chain(back.iter()).copied().collect();
            let frames = markers.first().map_or(0, |m| m.positions.len());
            let valid: Vec<(usize, Vec3)> = (0..frames)
                .filter_map(|k| mean_track(&all, k).map(|p| (k, p)))
                .collect();
            let travel = match (valid.first(), valid.last()) {
                (Some(a), Some(b)) => horizontal(b.1 - a.1),
                _ => Vec3::zeros(),
            };
            if travel.norm() > 0.5 {
                how.push(format!("forward from the pelvis' travel ({:.2} m)", travel.norm()));
                // travel.norm() > 0.5 was checked just above.
                #[allow(clippy::expect_used)]
                Axis::from_vector(&travel, Some(up.index)).expect("non-zero travel")
            } else {
                let mut ant = Vec3::zeros();
                for k in 0..frames {
                    if let (Some(f), Some(b)) = (mean_track(&front, k), mean_track(&back, k)) {
                        ant += horizontal(f - b);
                    }
                }
                if ant.norm() > 0.0 {
                    how.push("forward from the pelvis' anterior direction (subject does not travel)".into());
                    #[allow(clippy::expect_used)] // ant.norm() > 0 was checked just above
                    Axis::from_vector(&ant, Some(up.index)).expect("non-zero")
                } else if let Some(t) = markers_travel(markers, &horizontal) {
                    // No pelvis markers (a cluster set): every marker travels with the subject.
                    how.push(format!(
                        "forward from the markers' travel ({:.2} m; no pelvis markers)",
                        t.norm()
                    ));
                    #[allow(clippy::expect_used)] // markers_travel returns only a travel > 0.5 m
                    Axis::from_vector(&t, Some(up.index)).expect("non-zero travel")
                } else {
                    let x = Axis {
                        index: if up.index == 0 { 1 } else { 0 },
                        sign: 1.0,
                    };
                    how.push(format!("forward {} by convention (no pelvis markers)", x.name()));
                    x
                }
            }
        }
    };
    Ok(LabAxes {
        up,
        forward,
        how: how.join("; "),
    })
}

/// The subject's horizontal travel from the markers alone: the component-wise median of
/// each marker's displacement from its first to its last recorded frame (robust to a few
/// markers that drop out or are static, such as a lab reference marker); None below 0.5 m.
fn markers_travel(markers: &[MarkerTrack], horizontal: &dyn Fn(Vec3) -> Vec3) -> Option<Vec3> {
    let moves: Vec<Vec3> = markers
        .iter()
        .filter_map(|m| {
            let mut valid = m.positions.iter().filter(|p| crate::math::is_finite3(p));
            let first = *valid.next()?;
            let last = valid.next_back()?;
            Some(horizontal(last - first))
        })
        .collect();
    let t = Vec3::new(
        median(moves.iter().map(|v| v[0]))?,
        median(moves.iter().map(|v| v[1]))?,
        median(moves.iter().map(|v| v[2]))?,
    );
    (t.norm() > 0.5).then_some(t)
}

/// Rotate marker tracks into the ISB frame.
pub(crate) fn map_tracks(r: &Mat3, tracks: &mut [MarkerTrack]) {
    for t in tracks {
        for p in t.positions.iter_mut() {
            *p = r * *p;
        }
    }
}

/// Rotate plates into the ISB frame and make the force the reaction on the subject
/// (vertical component positive while loaded).
pub(crate) fn map_plates(r: &Mat3, plates: &mut [ForcePlate], threshold_n: f64) {
    for p in plates {
        p.origin = r * p.origin;
        if let Some(c) = p.corners.as_mut() {
            for v in c.iter_mut() {
                *v = r * *v;
            }
        }
        for f in p.force.iter_mut() {
            *f = r * *f;
        }
        for m in p.moment.iter_mut() {
            *m = r * *m;
        }
        // The sign of the large vertical loads decides (a baseline offset must not).
        let peak = p.force.iter().map(|f| f.y.abs()).fold(0.0, f64::max);
        let vertical: f64 = p
            .force
            .iter()
            .map(|f| f.y)
            .filter(|y| y.abs() > (0.5 * peak).max(threshold_n))
            .sum();
        if vertical < 0.0 {
            for f in p.force.iter_mut() {
                *f = -*f;
            }
            for m in p.moment.iter_mut() {
                *m = -*m;
            }
            p.notes
                .push("force channels give the load on the plate; negated to the reaction on the subject".into());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_is_proper_and_maps_axes() {
        let lab = LabAxes {
            up: Axis::parse("+Z").unwrap(),
            forward: Axis::parse("-Y").unwrap(),
            how: String::new(),
        };
        let r = lab.rotation();
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        assert_eq!(r * Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, 1.0, 0.0));
        assert_eq!(r * Vec3::new(0.0, -1.0, 0.0), Vec3::new(1.0, 0.0, 0.0));
        // Walking along −Y with Z up: the subject's right is −X.
        assert_eq!(r * Vec3::new(-1.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 1.0));
        assert!(Axis::parse("+W").is_none());
    }
}
