//! Sorting the points of a recording into physical markers, derived (virtual) points and
//! vendor model outputs, and resolving duplicate labels.

use super::MarkerTrack;
use crate::math::Vec3;
use std::collections::{HashMap, HashSet};

/// How a stored point is used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum PointKind {
    /// A physical marker.
    Marker,
    /// A point computed by the capture software (joint centre, segment axis, CoM, ...).
    Virtual,
}

/// Result of sorting a recording's points.
#[derive(Debug, Default)]
pub struct SortedPoints {
    pub markers: Vec<MarkerTrack>,
    pub virtual_points: Vec<MarkerTrack>,
    pub model_outputs: Vec<String>,
    pub warnings: Vec<String>,
}

/// Classify one label (without looking at the data), given all labels of the file.
pub(crate) fn classify(label: &str, all_labels: &HashSet<String>) -> PointKind {
    let up: String = label
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .collect::<String>()
        .to_ascii_uppercase();
    if label.starts_with('*') {
        return PointKind::Virtual; // unlabelled trajectory
    }
    // Joint centres: RHJC, L_KJC, LAJC_CGM_2.4, R_HJC ...
    for jc in ["HJC", "KJC", "AJC", "EJC", "WJC", "SJC", "FJC", "GHJC"] {
        if up.contains(jc) {
            return PointKind::Virtual;
        }
    }
    if up.starts_with("CENTREOFMASS") || up.starts_with("CENTEROFMASS") {
        return PointKind::Virtual;
    }
    // Motion Analysis Cortex virtual joint points.
    const CORTEX: [&str; 12] = [
        "VMID", "VPEL", "VRHI", "VLHI", "VRKN", "VLKN", "VRAN", "VLAN", "VRHA", "VLHA", "VRTO", "VLTO",
    ];
    if CORTEX.contains(&up.as_str()) {
        return PointKind::Virtual;
    }
    // OpenSim static-trial virtual markers: R.HeelGround, R.KneeJoint, MidASIS, ...
    if label.ends_with("Ground") || label.ends_with("Joint") || label.starts_with("Mid") {
        return PointKind::Virtual;
    }
    // Segment-axis quartets written by Plug-in Gait / pyCGM2: PELO PELA PELL PELP, ...
    if let Some(last) = label.chars().last()
        && matches!(last, 'O' | 'A' | 'L' | 'P')
    {
        let stem = &label[..label.len() - 1];
        if !stem.is_empty()
            && ['O', 'A', 'L', 'P']
                .iter()
                .all(|s| all_labels.contains(&format!("{stem}{s}")))
        {
            return PointKind::Virtual;
        }
    }
    PointKind::Marker
}

/// Sort points: drop model outputs, keep the first non-empty copy of duplicated labels,
/// rename further non-empty copies `NAME#2`, ...
pub(crate) fn sort_points(
    labels: &[String],
    data: Vec<Vec<Vec3>>,
    model_output_labels: &HashSet<String>,
) -> SortedPoints {
    let mut out = SortedPoints::default();
    let all: HashSet<String> = labels.iter().cloned().collect();
    let mut seen: HashMap<String, usize> = HashMap::new();
    let mut empty_duplicates = Vec::new();
    let valid = |p: &Vec<Vec3>| p.iter().any(crate::math::is_finite3);
    // Count how many copies of each label hold data, to decide which copy keeps the name.
    let mut first_with_data: HashMap<&str, usize> = HashMap::new();
    for (i, (l, d)) in labels.iter().zip(&data).enumerate() {
        if valid(d) {
            first_with_data.entry(l.as_str()).or_insert(i);
        }
    }
    let counts: HashMap<&str, usize> = labels.iter().fold(HashMap::new(), |mut m, l| {
        *m.entry(l.as_str()).or_insert(0) += 1;
        m
    });
    for (i, (label, positions)) in labels.iter().zip(data).enumerate() {
        let label = label.trim().to_string();
        if model_output_labels.contains(&label) {
            // A modelled joint centre (pyCGM2's RKJC_CGM_2.4, …) is kept as a derived point:
            // the vendor's own centre to compare gaitlab's with.
            if classify(&label, &all) == PointKind::Virtual && valid(&positions) {
                out.virtual_points.push(MarkerTrack {
                    name: label.clone(),
                    positions,
                });
            }
            out.model_outputs.push(label);
            continue;
        }
        let duplicated = counts.get(label.as_str()).copied().unwrap_or(0) > 1;
        if duplicated && !valid(&positions) {
            empty_duplicates.push(label);
            continue;
        }
        let name = if duplicated && first_with_data.get(label.as_str()) != Some(&i) {
            let n = seen.entry(label.clone()).or_insert(1);
            *n += 1;
            format!("{label}#{n}")
        } else {
            label.clone()
        };
        let track = MarkerTrack { name, positions };
        match classify(&label, &all) {
            PointKind::Marker => out.markers.push(track),
            PointKind::Virtual => out.virtual_points.push(track),
        }
    }
    if !empty_duplicates.is_empty() {
        out.warnings.push(format!(
            "{} empty duplicate point label(s) ignored: {}",
            empty_duplicates.len(),
            empty_duplicates.join(", ")
        ));
    }
    let renamed: Vec<&str> = out
        .markers
        .iter()
        .chain(&out.virtual_points)
        .filter(|m| m.name.contains('#'))
        .map(|m| m.name.as_str())
        .collect();
    if !renamed.is_empty() {
        out.warnings.push(format!(
            "duplicate point labels with data renamed: {}",
            renamed.join(", ")
        ));
    }
    out
}

/// The vendor's label for a hip, knee or ankle centre of a side, among the derived points.
pub fn vendor_centre<'a>(trial: &'a super::Trial, side: char, joint: &str) -> Option<&'a MarkerTrack> {
    // Joint centres (RHJC, R_HJC, RHJC_CGM_2.4), Cortex's virtual points (VRHI), and
    // Plug-in Gait's segment origins: the femur's proximal point is the hip centre, its
    // origin the knee centre, the tibia's origin the ankle centre.
    let (code, cortex, pig) = match joint {
        "hip" => ("HJC", "HI", "FEP"),
        "knee" => ("KJC", "KN", "FEO"),
        "ankle" => ("AJC", "AN", "TIO"),
        _ => return None,
    };
    let norm = |s: &str| -> String {
        s.chars()
            .filter(|c| c.is_ascii_alphanumeric())
            .collect::<String>()
            .to_ascii_uppercase()
    };
    let points = &trial.markers.virtual_points;
    let exact = format!("{side}{code}");
    points
        .iter()
        .find(|p| norm(&p.name) == exact)
        .or_else(|| points.iter().find(|p| norm(&p.name).starts_with(&exact)))
        .or_else(|| points.iter().find(|p| norm(&p.name) == format!("V{side}{cortex}")))
        .or_else(|| points.iter().find(|p| norm(&p.name) == format!("{side}{pig}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(v: &[&str]) -> HashSet<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn segment_axes_and_joint_centres_are_virtual() {
        let all = set(&["PELO", "PELA", "PELL", "PELP", "RASI", "RHJC", "LTOE", "LTOA"]);
        assert_eq!(classify("PELA", &all), PointKind::Virtual);
        assert_eq!(classify("RHJC", &all), PointKind::Virtual);
        assert_eq!(classify("RASI", &all), PointKind::Marker);
        // LTOE is a marker even though LTOA exists: no full quartet.
        assert_eq!(classify("LTOE", &all), PointKind::Marker);
        assert_eq!(classify("V.Sacral", &all), PointKind::Marker);
        assert_eq!(classify("VSAC", &all), PointKind::Marker);
        assert_eq!(classify("VRKN", &all), PointKind::Virtual);
        assert_eq!(classify("R.KneeJoint", &all), PointKind::Virtual);
    }

    #[test]
    fn empty_duplicates_are_dropped_and_full_ones_renamed() {
        let labels: Vec<String> = ["RKNE", "RKNE", "VMID", "VMID"].iter().map(|s| s.to_string()).collect();
        let full = vec![Vec3::new(1.0, 2.0, 3.0); 3];
        let empty = vec![crate::math::nan3(); 3];
        let data = vec![full.clone(), empty, full.clone(), full];
        let s = sort_points(&labels, data, &HashSet::new());
        assert_eq!(s.markers.len(), 1);
        assert_eq!(s.markers[0].name, "RKNE");
        let names: Vec<&str> = s.virtual_points.iter().map(|m| m.name.as_str()).collect();
        assert_eq!(names, vec!["VMID", "VMID#2"]);
        assert_eq!(s.warnings.len(), 2);
    }
}
