//! Foot contacts on force plates, their assignment to a foot, gait events, and the
//! analysed cycle.

use crate::math::{Vec3, is_finite3};
use crate::trial::{Event, EventKind, EventSource, ForcePlate, MarkerTrack, Side};
use serde::Serialize;

/// One foot contact on one plate.
#[derive(Debug, Clone, Serialize)]
pub struct Contact {
    /// Plate index in the trial.
    #[serde(skip)]
    pub plate: usize,
    /// Assigned foot; None when no foot markers allow a decision.
    pub foot: Option<Side>,
    pub start_s: f64,
    pub end_s: f64,
    /// Peak vertical force (N).
    pub peak_n: f64,
    /// Loaded already at the first sample (no heel strike recorded).
    pub starts_loaded: bool,
    /// Still loaded at the last sample (no toe off recorded).
    pub ends_loaded: bool,
    /// Mean horizontal COP distance to the assigned foot's markers (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cop_to_foot_m: Option<f64>,
    /// How the foot was decided.
    pub assigned_by: AssignedBy,
    /// Problems found with the contact.
    pub flags: Vec<ContactFlag>,
}

/// Flags compare with their keys, so scripts and tests can match `"both_feet_on_plate"`.
impl PartialEq<str> for ContactFlag {
    fn eq(&self, other: &str) -> bool {
        self.key() == other
    }
}

/// How a contact's foot was decided (serialised "cop", "file", "none").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AssignedBy {
    /// The centre of pressure lies under that foot's markers.
    Cop,
    /// The file names the foot (e.g. an OpenSim GRF column prefix).
    File,
    /// Not assigned.
    None,
}

/// A problem with a plate contact (serialised in snake_case, as before).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ContactFlag {
    BothFeetOnPlate,
    FootPartlyOffPlate,
    FileAssignmentDisagrees,
    /// Loaded with no foot over it (the COP farther than [`MAX_COP_TO_FOOT_M`] from every
    /// foot marker): another person, an object, or the plate's geometry wrong.
    NoFootOver,
}

/// A contact whose COP stays farther than this from every foot marker (m, horizontal, mean
/// over its middle three fifths) is given to no foot: the COP lies under the foot, within
/// about 0.15 m of its nearest marker.
pub const MAX_COP_TO_FOOT_M: f64 = 0.25;

impl ContactFlag {
    /// The stable key (as serialised).
    pub fn key(self) -> &'static str {
        match self {
            ContactFlag::BothFeetOnPlate => "both_feet_on_plate",
            ContactFlag::FootPartlyOffPlate => "foot_partly_off_plate",
            ContactFlag::FileAssignmentDisagrees => "file_assignment_disagrees",
            ContactFlag::NoFootOver => "no_foot_over_plate",
        }
    }
    /// The key as words, for messages.
    pub fn text(self) -> String {
        self.key().replace('_', " ")
    }
}

fn norm(s: &str) -> String {
    s.chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .collect::<String>()
        .to_ascii_uppercase()
}

fn side_and_rest(name: &str) -> Option<(Side, String)> {
    let n = norm(name);
    if let Some(r) = n.strip_prefix("RIGHT") {
        return Some((Side::Right, r.to_string()));
    }
    if let Some(r) = n.strip_prefix("LEFT") {
        return Some((Side::Left, r.to_string()));
    }
    let mut ch = n.chars();
    let side = match ch.next()? {
        'R' => Side::Right,
        'L' => Side::Left,
        _ => return None,
    };
    Some((side, ch.collect()))
}

/// Indices of each foot's markers, recognised by name (heel, toe, ankle, metatarsals,
/// calcaneus, malleoli, midfoot): [right, left].
pub(crate) fn foot_markers_by_name(markers: &[MarkerTrack]) -> [Vec<usize>; 2] {
    const KEYS: [&str; 11] = [
        "HEE", "TOE", "ANK", "MT", "META", "CAL", "MAL", "MIDFOOT", "FMH", "VMH", "FOOT",
    ];
    let mut out = [Vec::new(), Vec::new()];
    for (i, m) in markers.iter().enumerate() {
        let Some((side, rest)) = side_and_rest(&m.name) else {
            continue;
        };
        if rest.starts_with("HMETA") || rest.starts_with("HAND") {
            continue; // hand metacarpals (thesis RH_Meta2, ...)
        }
        if rest == "TO" || KEYS.iter().any(|k| rest.contains(k)) {
            out[if side == Side::Right { 0 } else { 1 }].push(i);
        }
    }
    out
}

/// Centre of pressure of a plate wrench (on the plane through `origin`, Y up).
pub fn cop(origin: &Vec3, f: &Vec3, m: &Vec3) -> Vec3 {
    origin + Vec3::new(m.z / f.y, 0.0, -m.x / f.y)
}

/// Free moment about the vertical at the COP.
pub fn free_moment(f: &Vec3, m: &Vec3) -> f64 {
    let dx = m.z / f.y;
    let dz = -m.x / f.y;
    m.y - (dz * f.x - dx * f.z)
}

pub(crate) fn inside_outline(c: &[Vec3; 4], p: &Vec3, margin: f64) -> bool {
    // Convex quadrilateral in the horizontal (x, z) plane; `margin` > 0 tolerates points
    // that far outside, < 0 requires them that far inside.
    let cen = (c[0] + c[1] + c[2] + c[3]) / 4.0;
    (0..4).all(|i| {
        let (a, b) = (c[i], c[(i + 1) % 4]);
        let (ex, ez) = (b.x - a.x, b.z - a.z);
        let len = (ex * ex + ez * ez).sqrt();
        let signed = |q: &Vec3| (ex * (q.z - a.z) - ez * (q.x - a.x)) / len;
        signed(&cen).signum() * signed(p) >= -margin
    })
}

/// Detect contacts on every plate from its (filtered) force, and assign feet.
pub(crate) fn detect_contacts(
    plates: &[ForcePlate],
    forces: &[(Vec<Vec3>, Vec<Vec3>)],
    markers: &[MarkerTrack],
    marker_rate_hz: f64,
    foot_markers: &[Vec<usize>; 2],
    threshold_n: f64,
) -> Vec<Contact> {
    let peak_needed = threshold_n.max(50.0);
    let mut contacts = Vec::new();
    for (pi, (plate, (f, m))) in plates.iter().zip(forces).enumerate() {
        // Thresholds on the raw vertical force (filtering would move the onsets earlier);
        // the filtered wrench `f`, `m` gives the COP for the foot assignment.
        let raw = &plate.force;
        let n = raw.len();
        let rate = plate.rate_hz;
        let min_len = (0.04 * rate).ceil() as usize;
        let bridge = (0.02 * rate).ceil() as usize;
        let mut runs: Vec<(usize, usize)> = Vec::new();
        let mut k = 0;
        while k < n {
            if raw[k].y <= threshold_n {
                k += 1;
                continue;
            }
            let a = k;
            while k < n && raw[k].y > threshold_n {
                k += 1;
            }
            match runs.last_mut() {
                Some(last) if a - last.1 <= bridge => last.1 = k,
                _ => runs.push((a, k)),
            }
        }
        for (a, b) in runs {
            let peak = raw[a..b].iter().map(|v| v.y).fold(0.0, f64::max);
            if b - a < min_len || peak < peak_needed {
                continue;
            }
            let cross = |i: usize, j: usize| -> f64 {
                // time where F_y crosses the threshold between samples i and j
                let (yi, yj) = (raw[i].y, raw[j].y);
                let w = if (yj - yi).abs() > 0.0 {
                    (threshold_n - yi) / (yj - yi)
                } else {
                    0.0
                };
                plate.time(i) + w.clamp(0.0, 1.0) * (plate.time(j) - plate.time(i))
            };
            let start_s = if a == 0 { plate.time(0) } else { cross(a - 1, a) };
            let end_s = if b == n { plate.time(n - 1) } else { cross(b - 1, b) };
            let mut c = Contact {
                plate: pi,
                foot: plate.foot,
                start_s,
                end_s,
                peak_n: peak,
                starts_loaded: a == 0,
                ends_loaded: b == n,
                cop_to_foot_m: None,
                assigned_by: if plate.foot.is_some() {
                    AssignedBy::File
                } else {
                    AssignedBy::None
                },
                flags: vec![],
            };
            assign_foot(&mut c, plate, f, m, a, b, markers, marker_rate_hz, foot_markers);
            contacts.push(c);
        }
    }
    contacts.sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
    contacts
}

#[allow(clippy::too_many_arguments)]
fn assign_foot(
    c: &mut Contact,
    plate: &ForcePlate,
    f: &[Vec3],
    m: &[Vec3],
    a: usize,
    b: usize,
    markers: &[MarkerTrack],
    marker_rate_hz: f64,
    foot_markers: &[Vec<usize>; 2],
) {
    let len = b - a;
    let (s0, s1) = (a + len / 5, b - len / 5);
    let step = ((s1 - s0) / 40).max(1);
    let frames = markers.first().map_or(0, |t| t.positions.len());
    let mut dist = [0.0f64; 2];
    let mut count = [0usize; 2];
    for s in (s0..s1).step_by(step) {
        let p = cop(&plate.origin, &f[s], &m[s]);
        let fr = (plate.time(s) * marker_rate_hz).round();
        if fr < 0.0 || fr as usize >= frames {
            continue;
        }
        let fr = fr as usize;
        for side in 0..2 {
            let d = foot_markers[side]
                .iter()
                .map(|&i| markers[i].positions[fr])
                .filter(is_finite3)
                .map(|q| ((q.x - p.x).powi(2) + (q.z - p.z).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min);
            if d.is_finite() {
                dist[side] += d;
                count[side] += 1;
            }
        }
    }
    let mean = |s: usize| (count[s] > 0).then(|| dist[s] / count[s] as f64);
    let by_cop = match (mean(0), mean(1)) {
        (Some(r), Some(l)) => Some(if r <= l { (Side::Right, r) } else { (Side::Left, l) }),
        (Some(r), None) => Some((Side::Right, r)),
        (None, Some(l)) => Some((Side::Left, l)),
        _ => None,
    };
    if let Some((_, d)) = by_cop
        && d > MAX_COP_TO_FOOT_M
        && plate.foot.is_none()
    {
        c.cop_to_foot_m = Some(d);
        c.flags.push(ContactFlag::NoFootOver);
        return;
    }
    if let Some((side, d)) = by_cop {
        if let Some(file) = plate.foot
            && file != side
        {
            c.flags.push(ContactFlag::FileAssignmentDisagrees);
        }
        c.foot = Some(side);
        c.cop_to_foot_m = Some(d);
        c.assigned_by = AssignedBy::Cop;
    }
    // Geometry flags need the plate outline.
    let (Some(corners), Some(side)) = (plate.corners, c.foot) else {
        return;
    };
    let own = if side == Side::Right { 0 } else { 1 };
    let mut off = 0usize;
    let mut other_on = 0usize;
    let mut checked = 0usize;
    let floor = plate.origin.y;
    for s in (s0..s1).step_by(step) {
        let fr = (plate.time(s) * marker_rate_hz).round();
        if fr < 0.0 || fr as usize >= frames {
            continue;
        }
        let fr = fr as usize;
        checked += 1;
        let own_pts: Vec<Vec3> = foot_markers[own]
            .iter()
            .map(|&i| markers[i].positions[fr])
            .filter(is_finite3)
            .collect();
        if own_pts.iter().any(|q| !inside_outline(&corners, q, 0.02)) {
            off += 1;
        }
        let other_pts: Vec<Vec3> = foot_markers[1 - own]
            .iter()
            .map(|&i| markers[i].positions[fr])
            .filter(is_finite3)
            .collect();
        if !other_pts.is_empty()
            && other_pts
                .iter()
                .all(|q| q.y - floor < 0.12 && inside_outline(&corners, q, -0.01))
        {
            other_on += 1;
        }
    }
    if checked > 0 && off * 4 > checked {
        c.flags.push(ContactFlag::FootPartlyOffPlate);
    }
    if checked > 0 && other_on * 4 > checked {
        c.flags.push(ContactFlag::BothFeetOnPlate);
    }
}

/// Heel-strike and toe-off events from contacts (per foot, overlapping contacts merged).
pub(crate) fn contact_events(contacts: &[Contact]) -> Vec<Event> {
    let mut out = Vec::new();
    for side in [Side::Right, Side::Left] {
        let mut iv: Vec<(f64, f64, bool, bool)> = contacts
            .iter()
            .filter(|c| c.foot == Some(side))
            .map(|c| (c.start_s, c.end_s, c.starts_loaded, c.ends_loaded))
            .collect();
        iv.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut merged: Vec<(f64, f64, bool, bool)> = Vec::new();
        for i in iv {
            match merged.last_mut() {
                Some(last) if i.0 <= last.1 + 0.02 => {
                    if i.1 > last.1 {
                        last.1 = i.1;
                        last.3 = i.3;
                    }
                }
                _ => merged.push(i),
            }
        }
        for (s, e, sl, el) in merged {
            if !sl {
                out.push(Event {
                    foot: side,
                    kind: EventKind::HeelStrike,
                    time_s: s,
                    source: EventSource::Force,
                    label: None,
                });
            }
            if !el {
                out.push(Event {
                    foot: side,
                    kind: EventKind::ToeOff,
                    time_s: e,
                    source: EventSource::Force,
                    label: None,
                });
            }
        }
    }
    out.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    out
}

/// Merge force and file events: a file event within `tol_s` of a force event of the
/// same foot and kind is the same event.
pub(crate) fn merge_events(force: &[Event], file: &[Event], tol_s: f64) -> Vec<Event> {
    let mut out: Vec<Event> = force.to_vec();
    for e in file {
        let dup = force
            .iter()
            .any(|f| f.foot == e.foot && f.kind == e.kind && (f.time_s - e.time_s).abs() <= tol_s);
        if !dup {
            out.push(e.clone());
        }
    }
    out.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    out
}

/// What kind of interval is analysed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CycleKind {
    /// Heel strike to the next heel strike of the same foot.
    Stride,
    /// Heel strike to toe off (no full stride recorded).
    Stance,
    /// Given in the manifest.
    Manual,
}

/// The analysed interval.
#[derive(Debug, Clone, Serialize)]
pub struct Cycle {
    pub start_s: f64,
    pub end_s: f64,
    pub foot: Side,
    pub kind: CycleKind,
    /// Toe off of `foot` inside the interval.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub toe_off_s: Option<f64>,
    /// Toe off as % of the interval.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub toe_off_pct: Option<f64>,
    /// How it was chosen.
    pub source: String,
}

impl Cycle {
    /// Only a stance (heel strike to toe off) is analysed, not a stride.
    pub fn is_stance(&self) -> bool {
        self.kind == CycleKind::Stance
    }
    /// % of the cycle at time `t`.
    pub fn pct(&self, t: f64) -> f64 {
        100.0 * (t - self.start_s) / (self.end_s - self.start_s)
    }
}
