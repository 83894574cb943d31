//! Capture QA on the raw recording, before anything is filtered: marker spikes, label swaps
//! (within a segment and left/right), segments that stop being rigid, gaps and how they were
//! filled, and the force plates' NaN samples, unloaded offset, clipping and the body mass
//! their weight implies. What is found is repaired where the repair is sure (a spike removed
//! and refilled, a swap undone, a long gap in a segment's marker refilled rigidly from the
//! others) and reported as [`Finding`]s either way.

use crate::math::{Vec3, is_finite3, kabsch, nan3};
use crate::trial::{ForcePlate, MarkerTrack};
use serde::Serialize;

/// What a finding is (stable snake_case names: report.json and `check --json`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FindingKind {
    /// A marker leaves its path for a few frames and comes back.
    Spike,
    /// A marker steps to another place and stays (not explained as a swap).
    Jump,
    /// Two markers exchange trajectories (same segment, or left/right).
    Swap,
    /// A marker moves against the other markers of its segment.
    Rigidity,
    /// A gap and how it was filled.
    GapFilled,
    /// A gap left open (too long to fill).
    Gap,
    /// A plate's baseline is not zero while unloaded.
    ForceOffset,
    /// A plate contact that starts or ends loaded (the record cuts a step).
    LoadedAtEdge,
    /// Both feet on one plate.
    DoubleContact,
    /// The foot partly off the plate.
    FootOffPlate,
    /// The file's own foot assignment of a plate disagrees with the markers.
    AssignmentDisagrees,
    /// The centre of pressure outside the plate.
    CopOutside,
    /// A force channel flat at its extreme (saturated amplifier).
    Clipping,
    /// NaN or infinite samples.
    Nan,
    /// The body mass disagrees with the weight the plates measure.
    MassMismatch,
    /// The plates' heel strikes lag the markers' (a synchronisation fault).
    EventLag,
    /// A subject value no source gave was estimated or a default assumed: the results rest
    /// on it.
    Assumed,
    /// A plate loaded with no foot over it: its load is given to no foot.
    PlateUnassigned,
    /// The base residual force beyond OpenSim's dynamic-consistency guideline.
    ResidualForce,
    /// The base residual moment beyond OpenSim's dynamic-consistency guideline.
    ResidualMoment,
}

impl FindingKind {
    /// The stable snake_case name (as serialised).
    pub fn name(self) -> String {
        serde_json::to_value(self)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default()
    }
}

/// How serious a finding is: `error` makes a trial `bad`, `warn` makes it `check`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Severity {
    Info,
    Warn,
    Error,
}

impl Severity {
    pub fn name(self) -> &'static str {
        match self {
            Severity::Info => "info",
            Severity::Warn => "warn",
            Severity::Error => "error",
        }
    }
}

/// One QA finding.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Finding {
    pub kind: FindingKind,
    /// Marker, marker pair ("RKNE/LKNE") or plate.
    pub channel: String,
    pub start_s: f64,
    pub end_s: f64,
    pub severity: Severity,
    /// What the pipeline did about it.
    pub action: String,
    /// What was seen, with numbers.
    pub detail: String,
}

/// One-word trial status from the findings: `good`, `check` (warnings) or `bad` (errors).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TrialStatus {
    Good,
    Check,
    Bad,
}

impl TrialStatus {
    pub fn of(findings: &[Finding]) -> TrialStatus {
        match findings.iter().map(|f| f.severity).max() {
            Some(Severity::Error) => TrialStatus::Bad,
            Some(Severity::Warn) => TrialStatus::Check,
            _ => TrialStatus::Good,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            TrialStatus::Good => "good",
            TrialStatus::Check => "check",
            TrialStatus::Bad => "bad",
        }
    }
}

pub use crate::settings::QaSettings;

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn median3(v: &[Vec3]) -> Vec3 {
    let c = |i: usize| median(&mut v.iter().map(|p| p[i]).collect::<Vec<_>>());
    Vec3::new(c(0), c(1), c(2))
}

/// Remove spikes from one marker track in place; returns the spikes (first frame, last
/// frame, departure in m) and the unpaired jumps (frame of the step).
pub(crate) fn remove_spikes(
    track: &mut [Vec3],
    rate_hz: f64,
    s: &QaSettings,
) -> (Vec<(usize, usize, f64)>, Vec<usize>) {
    let n = track.len();
    if n < 8 {
        return (Vec::new(), Vec::new());
    }
    let vel: Vec<Vec3> = (0..n - 1)
        .map(|k| {
            if is_finite3(&track[k]) && is_finite3(&track[k + 1]) {
                track[k + 1] - track[k]
            } else {
                nan3()
            }
        })
        .collect();
    // Each step against the median of the steps around it.
    let dev: Vec<Option<Vec3>> = (0..vel.len())
        .map(|k| {
            if !is_finite3(&vel[k]) {
                return None;
            }
            let w: Vec<Vec3> = (k.saturating_sub(3)..=(k + 3).min(vel.len() - 1))
                .filter(|&j| j != k && is_finite3(&vel[j]))
                .map(|j| vel[j])
                .collect();
            (w.len() >= 3).then(|| vel[k] - median3(&w))
        })
        .collect();
    let mut norms: Vec<f64> = dev.iter().flatten().map(|d| d.norm()).collect();
    let noise = 1.4826 * median(&mut norms);
    let dt = 1.0 / rate_hz;
    let thr = (s.spike_acceleration_m_s2 * dt * dt).max(10.0 * noise);
    let jumps: Vec<usize> = (0..dev.len())
        .filter(|&k| dev[k].is_some_and(|d| d.norm() > thr))
        .collect();
    let max_len = (s.max_spike_s * rate_hz).round().max(1.0) as usize;
    let mut spikes = Vec::new();
    let mut unpaired = Vec::new();
    let mut used = vec![false; jumps.len()];
    for a in 0..jumps.len() {
        if used[a] {
            continue;
        }
        let (ja, da) = (jumps[a], dev[jumps[a]].unwrap_or_default());
        // The step back: opposite and of similar size, soon after.
        let back = (a + 1..jumps.len())
            .take_while(|&b| jumps[b] - ja <= max_len)
            .find(|&b| {
                let db = dev[jumps[b]].unwrap_or_default();
                !used[b] && da.dot(&db) < 0.0 && (da + db).norm() < 0.5 * da.norm().max(db.norm())
            });
        match back {
            Some(b) if departure(track, ja + 1, jumps[b]) > s.spike_min_m => {
                let off = departure(track, ja + 1, jumps[b]);
                used[a] = true;
                used[b] = true;
                // Steps for the intervening jumps of the same excursion are absorbed.
                for u in used.iter_mut().take(b).skip(a + 1) {
                    *u = true;
                }
                let (first, last) = (ja + 1, jumps[b]);
                for p in track.iter_mut().take(last + 1).skip(first) {
                    *p = nan3();
                }
                spikes.push((first, last, off));
            }
            Some(_) => {}
            None => {
                // A jump is a one-frame step in position of centimetres, far larger than the
                // steps either side (fast real motion — a toe at toe-off — changes its
                // velocity over several frames; the filter is split at a jump, so this errs
                // on the side of not splitting).
                let size = |k: usize| dev.get(k).copied().flatten().map_or(0.0, |d| d.norm());
                let here = da.norm();
                let beside = size(ja.wrapping_sub(1)).max(size(ja + 1));
                if here > 3.0 * s.spike_min_m && here > 3.0 * beside {
                    unpaired.push(ja + 1);
                }
            }
        }
    }
    (spikes, unpaired)
}

/// Largest distance of frames a..=b from the straight path between frames a−1 and b+1 (m).
pub(crate) fn departure(track: &[Vec3], a: usize, b: usize) -> f64 {
    if a == 0 || b + 1 >= track.len() {
        return 0.0;
    }
    let (pa, pb) = (track[a - 1], track[b + 1]);
    let len = b + 1 - a;
    (a..=b)
        .map(|k| {
            let w = (k + 1 - a) as f64 / (len + 1) as f64;
            (track[k] - (pa * (1.0 - w) + pb * w)).norm()
        })
        .filter(|d| d.is_finite())
        .fold(0.0, f64::max)
}

/// Median inter-marker distances of a group (robust to short swaps and spikes).
fn reference_distances(tracks: &[&[Vec3]]) -> Vec<Vec<f64>> {
    let m = tracks.len();
    let mut r = vec![vec![f64::NAN; m]; m];
    for i in 0..m {
        for j in i + 1..m {
            let mut d: Vec<f64> = tracks[i]
                .iter()
                .zip(tracks[j])
                .filter(|(a, b)| is_finite3(a) && is_finite3(b))
                .map(|(a, b)| (a - b).norm())
                .collect();
            let v = median(&mut d);
            r[i][j] = v;
            r[j][i] = v;
        }
    }
    r
}

/// Runs of true in a mask: (first, last) inclusive.
pub fn runs(mask: &[bool]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut k = 0;
    while k < mask.len() {
        if mask[k] {
            let a = k;
            while k < mask.len() && mask[k] {
                k += 1;
            }
            out.push((a, k - 1));
        } else {
            k += 1;
        }
    }
    out
}

/// A group of markers on one segment (indices into the recording's markers).
#[derive(Debug, Clone)]
pub(crate) struct Group {
    pub segment: String,
    pub markers: Vec<usize>,
}

/// Per marker of a group and frame: (distances to the other markers out of tolerance,
/// distances that could be judged).
fn violations(markers: &[MarkerTrack], g: &Group, refd: &[Vec<f64>], tol: f64) -> Vec<Vec<(usize, usize)>> {
    let n = markers.first().map_or(0, |m| m.positions.len());
    g.markers
        .iter()
        .enumerate()
        .map(|(a, &ia)| {
            (0..n)
                .map(|k| {
                    let p = markers[ia].positions[k];
                    if !is_finite3(&p) {
                        return (0, 0);
                    }
                    g.markers
                        .iter()
                        .enumerate()
                        .filter(|&(b, &ib)| b != a && is_finite3(&markers[ib].positions[k]) && refd[a][b].is_finite())
                        .fold((0, 0), |(bad, all), (b, &ib)| {
                            let off = ((p - markers[ib].positions[k]).norm() - refd[a][b]).abs() > tol;
                            (bad + usize::from(off), all + 1)
                        })
                })
                .collect()
        })
        .collect()
}

/// Frames where a marker has any distance to its group out of tolerance (swap candidates:
/// a swapped pair may keep its distance to a marker equidistant from both).
fn any_mask(markers: &[MarkerTrack], g: &Group, refd: &[Vec<f64>], tol: f64) -> Vec<Vec<bool>> {
    violations(markers, g, refd, tol)
        .into_iter()
        .map(|v| v.into_iter().map(|(bad, _)| bad > 0).collect())
        .collect()
}

/// Frames where a marker is off its group: most of its (at least two) distances out.
fn off_mask(markers: &[MarkerTrack], g: &Group, refd: &[Vec<f64>], tol: f64) -> Vec<Vec<bool>> {
    violations(markers, g, refd, tol)
        .into_iter()
        .map(|v| v.into_iter().map(|(bad, all)| all >= 2 && 2 * bad > all).collect())
        .collect()
}

/// Marker `ia` placed at `p` fits group `g` at frame k (judged against the group's other
/// markers, `exclude` left out: a swap partner whose own position is in question).
#[allow(clippy::too_many_arguments)]
fn consistent(
    markers: &[MarkerTrack],
    g: &Group,
    refd: &[Vec<f64>],
    ia: usize,
    exclude: usize,
    p: &Vec3,
    k: usize,
    tol: f64,
) -> bool {
    let Some(a) = g.markers.iter().position(|&m| m == ia) else {
        return false;
    };
    let others: Vec<(Vec3, f64)> = g
        .markers
        .iter()
        .enumerate()
        .filter(|&(b, &m)| b != a && m != exclude)
        .map(|(b, &ib)| (markers[ib].positions[k], refd[a][b]))
        .collect();
    let usable: Vec<&(Vec3, f64)> = others.iter().filter(|(q, r)| is_finite3(q) && r.is_finite()).collect();
    // Every distance within tolerance: a swap must explain the whole departure.
    is_finite3(p) && !usable.is_empty() && usable.iter().all(|(q, r)| ((p - q).norm() - r).abs() <= tol)
}

/// The other side's name of a marker (R… ↔ L…), if it follows that convention.
fn mirror(name: &str) -> Option<String> {
    let mut c = name.chars();
    match c.next()? {
        'R' => Some(format!("L{}", c.as_str())),
        'L' => Some(format!("R{}", c.as_str())),
        'r' => Some(format!("l{}", c.as_str())),
        'l' => Some(format!("r{}", c.as_str())),
        _ => None,
    }
}

/// Find and undo label swaps, and report segments whose markers stop moving together.
/// `markers` are the raw tracks; swaps are undone in place, and a marker that moves against
/// its segment is removed over those frames.
pub(crate) fn swaps_and_rigidity(
    markers: &mut [MarkerTrack],
    groups: &[Group],
    rate_hz: f64,
    s: &QaSettings,
) -> Vec<Finding> {
    let t = |k: usize| k as f64 / rate_hz;
    // 0. Exchanges the distances cannot see (two markers of a three-marker cluster about
    //    equidistant from the third: a swap is a reflection that keeps every distance) are
    //    found by the exchange itself: in one frame each marker lands where the other was
    //    heading.
    let (mut out, mut swapped) = label_exchanges(markers, groups, rate_hz);
    let refs: Vec<Vec<Vec<f64>>> = groups
        .iter()
        .map(|g| {
            let tr: Vec<&[Vec3]> = g.markers.iter().map(|&i| markers[i].positions.as_slice()).collect();
            reference_distances(&tr)
        })
        .collect();
    let tol = s.rigidity_tolerance_m;
    let masks: Vec<Vec<Vec<bool>>> = groups
        .iter()
        .zip(&refs)
        .map(|(g, r)| any_mask(markers, g, r, tol))
        .collect();
    // 1. Swaps: two markers out of place over the same frames (of one segment, or a marker
    //    and its mirror on the other side) that both fit once exchanged.
    let mut candidates: Vec<((usize, usize), (usize, usize))> = Vec::new(); // ((group, pos), (group, pos))
    for (gi, g) in groups.iter().enumerate() {
        for a in 0..g.markers.len() {
            for b in a + 1..g.markers.len() {
                candidates.push(((gi, a), (gi, b)));
            }
            if let Some(mn) = mirror(&markers[g.markers[a]].name) {
                for (gj, h) in groups.iter().enumerate().filter(|(gj, _)| *gj > gi) {
                    if let Some(b) = h.markers.iter().position(|&m| markers[m].name == mn) {
                        candidates.push(((gi, a), (gj, b)));
                    }
                }
            }
        }
    }
    for ((gi, a), (gj, b)) in candidates {
        let (ia, ib) = (groups[gi].markers[a], groups[gj].markers[b]);
        let both: Vec<bool> = masks[gi][a]
            .iter()
            .zip(&masks[gj][b])
            .enumerate()
            .map(|(k, (x, y))| *x && *y && !swapped[ia][k] && !swapped[ib][k])
            .collect();
        for (k0, k1) in runs(&both) {
            if k1 - k0 + 1 < 2 {
                continue;
            }
            let fits = (k0..=k1).all(|k| {
                let (pa, pb) = (markers[ia].positions[k], markers[ib].positions[k]);
                consistent(markers, &groups[gi], &refs[gi], ia, ib, &pb, k, tol)
                    && consistent(markers, &groups[gj], &refs[gj], ib, ia, &pa, k, tol)
            });
            if !fits {
                continue;
            }
            out.push(undo_swap(markers, &mut swapped, (ia, ib), (k0, k1), rate_hz, ""));
        }
    }
    // 2. Rigidity: after the swaps, a marker still off against most of its segment.
    for (gi, g) in groups.iter().enumerate() {
        let mask = off_mask(markers, g, &refs[gi], tol);
        for (a, &ia) in g.markers.iter().enumerate() {
            for (k0, k1) in runs(&mask[a]) {
                if k1 - k0 + 1 < 3 {
                    continue; // a frame or two: the spike finder's
                }
                for p in markers[ia].positions.iter_mut().take(k1 + 1).skip(k0) {
                    *p = nan3();
                }
                out.push(Finding {
                    kind: FindingKind::Rigidity,
                    channel: markers[ia].name.clone(),
                    start_s: t(k0),
                    end_s: t(k1),
                    severity: Severity::Warn,
                    action: "marker removed over these frames (refilled from its segment where possible)".into(),
                    detail: format!(
                        "{} moves against the other markers of {} by more than {:.0} mm for {} frame(s)",
                        markers[ia].name,
                        g.segment,
                        tol * 1e3,
                        k1 - k0 + 1
                    ),
                });
            }
        }
    }
    out
}

/// Label exchanges within a segment's markers seen in time: at frame k marker a lands where
/// b was heading (its position extrapolated from k−2, k−1) and b where a was heading, while
/// each is far from its own extrapolation (more than three quarters of their distance
/// apart, which must exceed 30 mm). The frames between two exchanges are swapped; an odd
/// exchange runs to the record's end, and the labels held most of the time are taken as
/// right. Each swap found is undone in place. Returns the findings and, per marker, the
/// frames exchanged.
fn label_exchanges(markers: &mut [MarkerTrack], groups: &[Group], rate_hz: f64) -> (Vec<Finding>, Vec<Vec<bool>>) {
    const MIN_SEPARATION_M: f64 = 0.03;
    let n = markers.first().map_or(0, |m| m.positions.len());
    let mut swapped = vec![vec![false; n]; markers.len()];
    let mut out = Vec::new();
    let heading = |p: &[Vec3], k: usize| -> Option<Vec3> {
        let a = p[k - 1];
        if !is_finite3(&a) {
            return None;
        }
        Some(match k.checked_sub(2).map(|j| p[j]).filter(is_finite3) {
            Some(b) => 2.0 * a - b,
            None => a,
        })
    };
    for g in groups {
        for (x, &ia) in g.markers.iter().enumerate() {
            for &ib in &g.markers[x + 1..] {
                let (pa, pb) = (&markers[ia].positions, &markers[ib].positions);
                let events: Vec<usize> = (1..n)
                    .filter(|&k| {
                        let (Some(ha), Some(hb)) = (heading(pa, k), heading(pb, k)) else {
                            return false;
                        };
                        let (a, b) = (pa[k], pb[k]);
                        if !is_finite3(&a) || !is_finite3(&b) {
                            return false;
                        }
                        let d = (pa[k - 1] - pb[k - 1]).norm();
                        d > MIN_SEPARATION_M
                            && (a - hb).norm() < 0.25 * d
                            && (b - ha).norm() < 0.25 * d
                            && (a - ha).norm() > 0.75 * d
                            && (b - hb).norm() > 0.75 * d
                    })
                    .collect();
                if events.is_empty() {
                    continue;
                }
                let mut mask = vec![false; n];
                for (e, &k0) in events.iter().enumerate().step_by(2) {
                    let k1 = events.get(e + 1).copied().unwrap_or(n);
                    mask[k0..k1].iter_mut().for_each(|m| *m = true);
                }
                if 2 * mask.iter().filter(|&&m| m).count() > n {
                    mask.iter_mut().for_each(|m| *m = !*m);
                }
                for (k0, k1) in runs(&mask) {
                    if (k0..=k1).any(|k| swapped[ia][k] || swapped[ib][k]) {
                        continue;
                    }
                    let how = format!(" of {} (each jumped onto the other's path)", g.segment);
                    out.push(undo_swap(markers, &mut swapped, (ia, ib), (k0, k1), rate_hz, &how));
                }
            }
        }
    }
    (out, swapped)
}

/// Exchange two markers' trajectories over frames k0..=k1, mark those frames swapped, and
/// say so (`how`: what found it, appended to the detail).
fn undo_swap(
    markers: &mut [MarkerTrack],
    swapped: &mut [Vec<bool>],
    (ia, ib): (usize, usize),
    (k0, k1): (usize, usize),
    rate_hz: f64,
    how: &str,
) -> Finding {
    for k in k0..=k1 {
        let pa = markers[ia].positions[k];
        markers[ia].positions[k] = markers[ib].positions[k];
        markers[ib].positions[k] = pa;
        swapped[ia][k] = true;
        swapped[ib][k] = true;
    }
    Finding {
        kind: FindingKind::Swap,
        channel: format!("{}/{}", markers[ia].name, markers[ib].name),
        start_s: k0 as f64 / rate_hz,
        end_s: k1 as f64 / rate_hz,
        severity: Severity::Warn,
        action: "swap undone".into(),
        detail: format!(
            "{} and {} exchanged trajectories for {} frame(s){how}",
            markers[ia].name,
            markers[ib].name,
            k1 - k0 + 1
        ),
    }
}

/// Fill the gaps of each group marker longer than `max_gap` from the other markers of its
/// segment: their mean shape (frames where all are present, Procrustes-averaged) placed by a
/// least-squares rigid fit, the fill blended onto the marker's own positions at both gap
/// edges so the filled track does not jump. Returns (marker, first, last) of every fill.
pub(crate) fn rigid_fill(markers: &mut [MarkerTrack], groups: &[Group], max_gap: usize) -> Vec<(usize, usize, usize)> {
    let mut filled = Vec::new();
    for g in groups {
        if g.markers.len() < 4 {
            continue; // three others are needed for a rigid fit
        }
        let n = markers[g.markers[0]].positions.len();
        let complete: Vec<usize> = (0..n)
            .filter(|&k| g.markers.iter().all(|&i| is_finite3(&markers[i].positions[k])))
            .collect();
        if complete.len() < 10 {
            continue;
        }
        // Mean shape.
        let mut shape: Vec<Vec3> = g.markers.iter().map(|&i| markers[i].positions[complete[0]]).collect();
        for _pass in 0..2 {
            let mut sum = vec![Vec3::zeros(); shape.len()];
            let mut cnt = 0usize;
            for &k in &complete {
                let here: Vec<Vec3> = g.markers.iter().map(|&i| markers[i].positions[k]).collect();
                if let Some((r, tr)) = kabsch(&here, &shape) {
                    for (s, h) in sum.iter_mut().zip(&here) {
                        *s += r * h + tr;
                    }
                    cnt += 1;
                }
            }
            if cnt == 0 {
                break;
            }
            shape = sum.iter().map(|s| s / cnt as f64).collect();
        }
        for (a, &ia) in g.markers.iter().enumerate() {
            let mask: Vec<bool> = markers[ia].positions.iter().map(|p| !is_finite3(p)).collect();
            for (k0, k1) in runs(&mask) {
                if k1 - k0 < max_gap || k0 == 0 || k1 + 1 >= n {
                    continue; // short gaps: spline; edge gaps: nothing to blend onto
                }
                let predict = |k: usize| -> Option<Vec3> {
                    let (mut from, mut to) = (Vec::new(), Vec::new());
                    for (b, &ib) in g.markers.iter().enumerate() {
                        let p = markers[ib].positions[k];
                        if b != a && is_finite3(&p) {
                            from.push(shape[b]);
                            to.push(p);
                        }
                    }
                    let (r, tr) = kabsch(&from, &to)?;
                    Some(r * shape[a] + tr)
                };
                // Predictions from the gap's edge before to the edge after.
                let preds: Vec<Option<Vec3>> = (k0 - 1..=k1 + 1).map(predict).collect();
                let (Some(pa), Some(pb)) = (preds[0], preds[preds.len() - 1]) else {
                    continue;
                };
                let d0 = markers[ia].positions[k0 - 1] - pa;
                let d1 = markers[ia].positions[k1 + 1] - pb;
                let span = (k1 + 2 - k0) as f64;
                let mut all = true;
                for k in k0..=k1 {
                    match preds[k + 1 - k0] {
                        Some(p) => {
                            let w = (k + 1 - k0) as f64 / span;
                            markers[ia].positions[k] = p + d0 * (1.0 - w) + d1 * w;
                        }
                        None => all = false,
                    }
                }
                if all {
                    filled.push((ia, k0, k1));
                }
            }
        }
    }
    filled
}

/// Replace NaN/inf samples of a plate by linear interpolation between finite neighbours
/// (zero at the record's ends); returns the runs replaced (first, last sample).
pub(crate) fn repair_plate_nan(p: &mut ForcePlate) -> Vec<(usize, usize)> {
    let n = p.samples();
    let bad: Vec<bool> = (0..n)
        .map(|k| !(is_finite3(&p.force[k]) && is_finite3(&p.moment[k])))
        .collect();
    let r = runs(&bad);
    for &(a, b) in &r {
        let (fa, ma) = if a > 0 {
            (p.force[a - 1], p.moment[a - 1])
        } else {
            (Vec3::zeros(), Vec3::zeros())
        };
        let (fb, mb) = if b + 1 < n {
            (p.force[b + 1], p.moment[b + 1])
        } else {
            (Vec3::zeros(), Vec3::zeros())
        };
        for k in a..=b {
            let w = (k + 1 - a) as f64 / (b + 2 - a) as f64;
            p.force[k] = fa * (1.0 - w) + fb * w;
            p.moment[k] = ma * (1.0 - w) + mb * w;
        }
    }
    r
}

/// The unloaded baseline of a plate: (force, moment) medians over the samples at its
/// unloaded level (`trial::unloaded_level`, within 5 N), or None for a plate that has no
/// such level (loaded all along: a static trial).
pub(crate) fn unloaded_baseline(p: &ForcePlate, up: usize) -> Option<(Vec3, Vec3)> {
    let vertical: Vec<f64> = p.force.iter().map(|f| f[up]).collect();
    let level = crate::trial::unloaded_level(&vertical)?;
    let quiet: Vec<usize> = (0..p.samples())
        .filter(|&k| is_finite3(&p.force[k]) && is_finite3(&p.moment[k]) && (p.force[k][up] - level).abs() <= 5.0)
        .collect();
    if quiet.is_empty() {
        return None;
    }
    let f: Vec<Vec3> = quiet.iter().map(|&k| p.force[k]).collect();
    let m: Vec<Vec3> = quiet.iter().map(|&k| p.moment[k]).collect();
    Some((median3(&f), median3(&m)))
}

/// Runs of at least `min_len` samples flat at a force channel's extreme (clipping).
pub(crate) fn clipped_runs(p: &ForcePlate, min_len: usize) -> Vec<(usize, usize, usize, f64)> {
    let mut out = Vec::new();
    for c in 0..3 {
        let v: Vec<f64> = p.force.iter().map(|f| f[c]).collect();
        let (lo, hi) = v
            .iter()
            .filter(|x| x.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
        if !(hi > lo) {
            continue;
        }
        for extreme in [hi, lo] {
            if extreme.abs() < 50.0 {
                continue; // a quiet channel's extreme is noise, not a rail
            }
            let at: Vec<bool> = v
                .iter()
                .map(|&x| (x - extreme).abs() <= 1e-9 * extreme.abs().max(1.0))
                .collect();
            for (a, b) in runs(&at) {
                if b + 1 - a >= min_len {
                    out.push((c, a, b, extreme));
                }
            }
        }
    }
    out
}

/// Marker QA and repair of a recording: swaps undone and segments' stray frames removed
/// (with `groups`), spikes removed, long gaps of segment markers refilled rigidly. The
/// returned recording goes on to the spline fill of short gaps and the filter, with the
/// frames of unexplained jumps (per marker) that the filter must not run across.
pub(crate) fn repair_markers(
    data: &crate::trial::MarkerData,
    groups: &[Group],
    max_gap: usize,
    s: &QaSettings,
) -> (crate::trial::MarkerData, Vec<Finding>, Vec<Vec<usize>>) {
    let rate = data.rate_hz;
    let t = |k: usize| k as f64 / rate;
    let mut out = data.clone();
    let mut findings = swaps_and_rigidity(&mut out.markers, groups, rate, s);
    let mut breaks = vec![Vec::new(); out.markers.len()];
    for (m, brk) in out.markers.iter_mut().zip(breaks.iter_mut()) {
        let (spikes, jumps) = remove_spikes(&mut m.positions, rate, s);
        for (a, b, off) in spikes {
            let len = b + 1 - a;
            findings.push(Finding {
                kind: FindingKind::Spike,
                channel: m.name.clone(),
                start_s: t(a),
                end_s: t(b),
                severity: Severity::Warn,
                action: if len <= max_gap {
                    "removed; refilled by spline".into()
                } else {
                    "removed; refilled from its segment if it has three other markers, else left as a gap".into()
                },
                detail: format!(
                    "{} left its path by up to {:.0} mm for {len} frame(s)",
                    m.name,
                    off * 1e3
                ),
            });
        }
        for k in jumps {
            brk.push(k);
            findings.push(Finding {
                kind: FindingKind::Jump,
                channel: m.name.clone(),
                start_s: t(k),
                end_s: t(k),
                severity: Severity::Info,
                action: "filtered on each side, not across it".into(),
                detail: format!(
                    "{} steps to another place and stays (a relabelled or reconstructed-again marker?)",
                    m.name
                ),
            });
        }
    }
    for (i, a, b) in rigid_fill(&mut out.markers, groups, max_gap) {
        let seg = groups
            .iter()
            .find(|g| g.markers.contains(&i))
            .map_or("", |g| g.segment.as_str());
        findings.push(Finding {
            kind: FindingKind::GapFilled,
            channel: out.markers[i].name.clone(),
            start_s: t(a),
            end_s: t(b),
            severity: Severity::Info,
            action: format!("filled rigidly from the other markers of {seg}, blended onto both edges"),
            detail: format!("{} frame(s) missing", b + 1 - a),
        });
    }
    // Gaps that stay (the spline fills those up to max_gap frames).
    for m in &out.markers {
        let mask: Vec<bool> = m.positions.iter().map(|p| !is_finite3(p)).collect();
        for (a, b) in runs(&mask) {
            let len = b + 1 - a;
            let edge = a == 0 || b + 1 == mask.len();
            findings.push(Finding {
                kind: if len <= max_gap && !edge {
                    FindingKind::GapFilled
                } else {
                    FindingKind::Gap
                },
                channel: m.name.clone(),
                start_s: t(a),
                end_s: t(b),
                severity: Severity::Info,
                action: if len <= max_gap && !edge {
                    "filled by spline".into()
                } else {
                    "left as a gap".into()
                },
                detail: format!("{len} frame(s) missing"),
            });
        }
    }
    (out, findings, breaks)
}

/// Force QA and repair: NaN samples interpolated, an unloaded offset removed, clipping
/// reported.
pub(crate) fn repair_plates(plates: &[ForcePlate], s: &QaSettings) -> (Vec<ForcePlate>, Vec<Finding>) {
    let mut out = plates.to_vec();
    let mut findings = Vec::new();
    for p in out.iter_mut() {
        let (t0, rate) = (p.start_time_s, p.rate_hz);
        let t = move |k: usize| t0 + k as f64 / rate;
        let (name, end) = (p.name.clone(), t(p.samples().saturating_sub(1)));
        // An offset or a drift concerns the whole record of the plate.
        let whole_plate = |action: &str, detail: String| Finding {
            kind: FindingKind::ForceOffset,
            channel: name.clone(),
            start_s: t(0),
            end_s: end,
            severity: Severity::Warn,
            action: action.into(),
            detail,
        };
        // Which NaN runs lie where the plate is loaded (a neighbour above 20 N): those are
        // missing force; the others are an unloaded plate the file leaves empty.
        let loaded_at = |p: &ForcePlate, k: usize| p.force.get(k).is_some_and(|f| is_finite3(f) && f.norm() > 20.0);
        let nan_all = {
            let before = p.clone();
            let r = repair_plate_nan(p);
            r.into_iter()
                .map(|(a, b)| {
                    let loaded = (a > 0 && loaded_at(&before, a - 1)) || loaded_at(&before, b + 1);
                    (a, b, loaded)
                })
                .collect::<Vec<_>>()
        };
        let unloaded: Vec<(usize, usize)> = nan_all.iter().filter(|r| !r.2).map(|r| (r.0, r.1)).collect();
        if !unloaded.is_empty() {
            let total: usize = unloaded.iter().map(|(a, b)| b + 1 - a).sum();
            findings.push(Finding {
                kind: FindingKind::Nan,
                channel: p.name.clone(),
                start_s: t(unloaded[0].0),
                end_s: t(unloaded[unloaded.len() - 1].1),
                severity: Severity::Info,
                action: "bridged between the unloaded samples either side".into(),
                detail: format!(
                    "{total} NaN/inf sample(s) in {} run(s) while the plate is unloaded",
                    unloaded.len()
                ),
            });
        }
        let nan: Vec<(usize, usize)> = nan_all.iter().filter(|r| r.2).map(|r| (r.0, r.1)).collect();
        if !nan.is_empty() {
            let total: usize = nan.iter().map(|(a, b)| b + 1 - a).sum();
            let longest = nan.iter().map(|(a, b)| b + 1 - a).max().unwrap_or(0) as f64 / p.rate_hz;
            findings.push(Finding {
                kind: FindingKind::Nan,
                channel: p.name.clone(),
                start_s: t(nan[0].0),
                end_s: t(nan[nan.len() - 1].1),
                // Up to 20 ms of missing force is a blip; more is missing data in a stance.
                severity: if longest <= 0.02 {
                    Severity::Warn
                } else {
                    Severity::Error
                },
                action: "interpolated linearly (treated as a gap)".into(),
                detail: format!(
                    "{total} NaN/inf sample(s) in {} run(s), longest {:.1} ms",
                    nan.len(),
                    longest * 1e3
                ),
            });
        }
        if let Some((f0, m0)) = unloaded_baseline(p, 1)
            && f0.norm() > s.force_offset_n
        {
            for (f, m) in p.force.iter_mut().zip(p.moment.iter_mut()) {
                *f -= f0;
                *m -= m0;
            }
            findings.push(whole_plate(
                "baseline subtracted (zero the plates before the next trial)",
                format!(
                    "unloaded baseline ({:.1}, {:.1}, {:.1}) N, vertical {:.1} N",
                    f0.x, f0.y, f0.z, f0.y
                ),
            ));
        }
        // Drift: the unloaded level in the earliest against the latest quarter of the
        // unloaded samples.
        let quiet: Vec<f64> = p
            .force
            .iter()
            .map(|f| f.y)
            .filter(|y| y.abs() < 2.0 * s.force_offset_n + 20.0)
            .collect();
        let q = quiet.len() / 4;
        if q >= 25
            && let (a, b) = (
                median(&mut quiet[..q].to_vec()),
                median(&mut quiet[quiet.len() - q..].to_vec()),
            )
            && (b - a).abs() > s.force_offset_n
        {
            findings.push(whole_plate(
                "none: the vertical force drifts through the trial (zero the plates, check the amplifiers)",
                format!("unloaded vertical force {a:.1} N at the start, {b:.1} N at the end (drift)"),
            ));
        }
        let min_len = ((0.005 * p.rate_hz).round() as usize).max(4);
        for (c, a, b, v) in clipped_runs(p, min_len) {
            findings.push(Finding {
                kind: FindingKind::Clipping,
                channel: format!("{} F{}", p.name, ["x", "y", "z"][c]),
                start_s: t(a),
                end_s: t(b),
                severity: Severity::Error,
                action: "none: the force is wrong there (raise the amplifier range)".into(),
                detail: format!("{} samples flat at {v:.1} N", b + 1 - a),
            });
        }
    }
    (out, findings)
}

/// The body mass the plates weigh (kg) and from how many stances: each clean stance on a
/// plate (foot assigned, not cut by the record, no flag) carries half a stride's vertical
/// impulse in steady walking, so m ≈ 2 ∫Fz dt / (g · stride time), the stride time from that
/// foot's heel strikes.
pub(crate) fn mass_from_plates(prepared: &super::Prepared) -> Option<(f64, usize)> {
    const G: f64 = 9.81;
    let mut estimates = Vec::new();
    for c in &prepared.contacts {
        let Some(foot) = c.foot else { continue };
        if c.starts_loaded || c.ends_loaded || !c.flags.is_empty() {
            continue;
        }
        let strikes: Vec<f64> = prepared
            .events
            .iter()
            .filter(|e| e.foot == foot && e.kind == crate::trial::EventKind::HeelStrike)
            .map(|e| e.time_s)
            .collect();
        let Some(i) = strikes.iter().position(|t| (t - c.start_s).abs() < 0.06) else {
            continue;
        };
        // The stride of this heel strike, else the trial's median stride (a foot with one
        // plate strike and no second one: the other foot's strides).
        let stride = if i + 1 < strikes.len() {
            strikes[i + 1] - strikes[i]
        } else if i > 0 {
            strikes[i] - strikes[i - 1]
        } else {
            match median_stride_s(prepared) {
                Some(s) => s,
                None => continue,
            }
        };
        if !(0.6..2.5).contains(&stride) {
            continue;
        }
        let p = &prepared.plates[c.plate];
        let (a, b) = (
            ((c.start_s - p.start_time_s) * p.rate_hz).floor().max(0.0) as usize,
            (((c.end_s - p.start_time_s) * p.rate_hz).ceil() as usize).min(p.force.len()),
        );
        let impulse: f64 = p.force[a..b].iter().map(|f| f.y.max(0.0)).sum::<f64>() / p.rate_hz;
        estimates.push(2.0 * impulse / (G * stride));
    }
    if estimates.is_empty() {
        return None;
    }
    let n = estimates.len();
    Some((estimates.iter().sum::<f64>() / n as f64, n))
}

/// A finding per subject value the results rest on that no source gave.
pub fn assumed_findings(subject: &crate::trial::Subject, duration_s: f64) -> Vec<Finding> {
    subject
        .assumed()
        .into_iter()
        .map(|(k, v, src)| Finding {
            kind: FindingKind::Assumed,
            channel: k.name(),
            start_s: 0.0,
            end_s: duration_s,
            severity: Severity::Warn,
            action: format!("{src} value used; give the measured one"),
            detail: format!("{} = {v:.4} ({src})", k.name()),
        })
        .collect()
}

/// The median duration of the trial's complete strides (either foot), if any.
fn median_stride_s(prepared: &super::Prepared) -> Option<f64> {
    let mut d: Vec<f64> = prepared.cycles.iter().map(|c| c.end_s - c.start_s).collect();
    if d.is_empty() {
        return None;
    }
    d.sort_by(f64::total_cmp);
    Some(d[d.len() / 2])
}

/// All QA findings of a prepared trial: the signal stage's, and the body mass (when known)
/// against the plates' weight.
pub fn findings(prepared: &super::Prepared, mass_kg: Option<f64>) -> Vec<Finding> {
    let mut out = prepared.qa.clone();
    out.extend(mass_kg.and_then(|m| mass_check(prepared, m, &prepared.settings.qa)));
    out
}

/// A finding when the subject's mass disagrees with the plates' weight.
pub(crate) fn mass_check(prepared: &super::Prepared, mass_kg: f64, s: &QaSettings) -> Option<Finding> {
    let (est, n) = mass_from_plates(prepared)?;
    let off = (mass_kg - est) / est;
    (off.abs() > s.mass_tolerance).then(|| Finding {
        kind: FindingKind::MassMismatch,
        channel: "subject".into(),
        start_s: 0.0,
        end_s: prepared.frames as f64 / prepared.rate_hz,
        severity: if off.abs() > 3.0 * s.mass_tolerance {
            Severity::Error
        } else {
            Severity::Warn
        },
        action: "none: per-kg results scale with the mass given — check it".into(),
        detail: format!(
            "body mass {mass_kg:.1} kg, the plates weigh {est:.1} kg ({:+.0} %, from {n} stance(s))",
            100.0 * off
        ),
    })
}

/// Force-plate heel strikes against the markers' own (Zeni et al. 2008: the heel — the foot
/// marker furthest back — at its most anterior relative to the body's marker centroid): per
/// clean plate strike, (foot, plate time − marker time) in s. A lag that all strikes share
/// is a synchronisation fault between the two systems.
pub(crate) fn event_lags(
    tracks: &[MarkerTrack],
    feet: &[Vec<usize>; 2],
    contacts: &[super::events::Contact],
    rate_hz: f64,
) -> Vec<(crate::trial::Side, f64)> {
    use crate::trial::Side;
    let n = tracks.first().map_or(0, |m| m.positions.len());
    if n < 10 {
        return Vec::new();
    }
    let body = super::cycles::body_x(tracks);
    let heel_toe = super::cycles::heel_and_toe(tracks, feet);
    let mut out = Vec::new();
    for (si, side) in [Side::Right, Side::Left].into_iter().enumerate() {
        let Some((heel, _)) = heel_toe[si] else {
            continue;
        };
        let dir = super::cycles::progression_sign(tracks, feet, &body);
        let d: Vec<f64> = (0..n).map(|k| dir * (tracks[heel].positions[k].x - body[k])).collect();
        let strikes: Vec<f64> = (3..n.saturating_sub(3))
            .filter(|&k| d[k].is_finite() && (1..=3).all(|j| d[k] >= d[k - j] && d[k] > d[k + j]))
            .map(|k| k as f64 / rate_hz)
            .collect();
        for c in contacts.iter().filter(|c| c.foot == Some(side) && !c.starts_loaded) {
            if let Some(t) = strikes
                .iter()
                .copied()
                .filter(|t| (t - c.start_s).abs() < 0.25)
                .min_by(|a, b| (a - c.start_s).abs().total_cmp(&(b - c.start_s).abs()))
            {
                out.push((side, c.start_s - t));
            }
        }
    }
    out
}
