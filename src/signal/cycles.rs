//! Every gait cycle of a trial: heel strike to the next heel strike of the same foot, each
//! side on its own cycle. Events come from the plates and the file where they exist, else
//! from the markers (Zeni et al. 2008, Gait Posture 27:710–714: heel strike at the heel's
//! most anterior position relative to the body, toe off at the toe's most posterior).

use super::events::{Contact, ContactFlag, Cycle, CycleKind};
use crate::math::is_finite3;
use crate::trial::{Event, EventKind, EventSource, MarkerTrack, Side};
use serde::Serialize;

/// Shortest and longest stride accepted (s): slower than 2.5 s is standing, not walking.
pub(crate) const STRIDE_RANGE_S: (f64, f64) = (0.4, 2.5);

/// One complete gait cycle of one foot.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct GaitCycle {
    pub foot: Side,
    /// 1, 2, … per foot in time order.
    pub index: usize,
    pub start_s: f64,
    pub end_s: f64,
    /// Toe off of `foot` inside the cycle.
    pub toe_off_s: Option<f64>,
    /// Where the opening heel strike, closing heel strike and toe off came from.
    pub start_source: EventSource,
    pub end_source: EventSource,
    pub toe_off_source: Option<EventSource>,
    /// The foot's stance lies on a plate, alone and wholly: joint moments and powers of this
    /// side are valid over the cycle.
    pub kinetics: bool,
    /// Why not, when `kinetics` is false.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub no_kinetics_reason: Option<String>,
    /// Fraction of marker samples present over the cycle.
    pub marker_coverage: f64,
}

impl GaitCycle {
    /// Toe off in % of the cycle.
    pub fn toe_off_pct(&self) -> Option<f64> {
        self.toe_off_s
            .map(|t| 100.0 * (t - self.start_s) / (self.end_s - self.start_s))
    }
    /// "right heel strike (force plate) to the next (kinematic)".
    pub fn source_text(&self) -> String {
        format!(
            "{} heel strike ({}) to the next ({})",
            self.foot.name(),
            source_name(self.start_source),
            source_name(self.end_source)
        )
    }
    /// Short label, e.g. "R2".
    pub fn label(&self) -> String {
        format!("{}{}", if self.foot == Side::Right { "R" } else { "L" }, self.index)
    }
}

/// "force plate", "file event", "kinematic".
pub(crate) fn source_name(s: EventSource) -> &'static str {
    match s {
        EventSource::Force => "force plate",
        EventSource::File => "file event",
        EventSource::Kinematic => "kinematic",
    }
}

/// Heel and toe marker of each foot: the foot markers furthest back and furthest forward on
/// average relative to the foot's centroid, in the direction of progression (indices into
/// `tracks`).
pub(crate) fn heel_and_toe(tracks: &[MarkerTrack], feet: &[Vec<usize>; 2]) -> [Option<(usize, usize)>; 2] {
    let dir = progression_sign(tracks, feet, &body_x(tracks));
    let mut out = [None, None];
    for (si, idx) in feet.iter().enumerate() {
        if idx.is_empty() {
            continue;
        }
        let n = tracks[idx[0]].positions.len();
        let mean_rel = |i: usize| {
            let (mut s, mut c) = (0.0, 0usize);
            for k in 0..n {
                let xs: Vec<f64> = idx.iter().map(|&j| tracks[j].positions[k].x).collect();
                let x = tracks[i].positions[k].x;
                if x.is_finite() && xs.iter().all(|v| v.is_finite()) {
                    s += dir * (x - xs.iter().sum::<f64>() / xs.len() as f64);
                    c += 1;
                }
            }
            if c == 0 { f64::NAN } else { s / c as f64 }
        };
        let rel: Vec<(usize, f64)> = idx
            .iter()
            .map(|&i| (i, mean_rel(i)))
            .filter(|(_, r)| r.is_finite())
            .collect();
        let heel = rel.iter().min_by(|a, b| a.1.total_cmp(&b.1));
        let toe = rel.iter().max_by(|a, b| a.1.total_cmp(&b.1));
        if let (Some(h), Some(t)) = (heel, toe) {
            out[si] = Some((h.0, t.0));
        }
    }
    out
}

/// +1 when the subject walks towards +x, −1 towards −x (a walk the lab mapping did not
/// turn, or a return walk). Over ground the body's own travel says it; on a treadmill (less
/// than 1 m of travel) the feet do: relative to the body a foot swings forward fast and
/// goes back slowly in the longer stance, so its relative velocity is skewed towards the
/// direction of progression.
pub(crate) fn progression_sign(tracks: &[MarkerTrack], feet: &[Vec<usize>; 2], body: &[f64]) -> f64 {
    let finite: Vec<f64> = body.iter().copied().filter(|x| x.is_finite()).collect();
    if let (Some(a), Some(b)) = (finite.first(), finite.last())
        && (b - a).abs() > 1.0
    {
        return (b - a).signum();
    }
    let mut skew = 0.0;
    for &i in feet.iter().flatten() {
        let p = &tracks[i].positions;
        for k in 1..p.len().min(body.len()) {
            let v = (p[k].x - body[k]) - (p[k - 1].x - body[k - 1]);
            if v.is_finite() {
                skew += v * v * v;
            }
        }
    }
    if skew < 0.0 { -1.0 } else { 1.0 }
}

/// The body's forward position per frame: mean x of the markers present.
pub(crate) fn body_x(tracks: &[MarkerTrack]) -> Vec<f64> {
    let n = tracks.first().map_or(0, |m| m.positions.len());
    (0..n)
        .map(|k| {
            let (s, c) = tracks
                .iter()
                .map(|m| m.positions[k])
                .filter(is_finite3)
                .fold((0.0, 0usize), |(s, c), p| (s + p.x, c + 1));
            if c == 0 { f64::NAN } else { s / c as f64 }
        })
        .collect()
}

/// Least excursion of a heel (toe) relative to the pelvis within ±0.6 s of a kinematic event
/// (m): a subject standing still sways by millimetres and makes no steps.
const MIN_STEP_EXCURSION_M: f64 = 0.10;

/// Heel strikes and toe offs from the markers (Zeni): extrema of the heel's and the toe's
/// forward distance from the body, taken in the direction of progression. An extremum counts
/// when it is the largest within ±0.15 s and lies on the right side of the body (heel ahead
/// at strike, toe behind at toe off), and when the foot travels to it (see
/// [`MIN_STEP_EXCURSION_M`]).
pub(crate) fn kinematic_events(tracks: &[MarkerTrack], feet: &[Vec<usize>; 2], rate_hz: f64) -> Vec<Event> {
    let body = body_x(tracks);
    let n = body.len();
    let mut out = Vec::new();
    if n < 10 {
        return out;
    }
    let dir = progression_sign(tracks, feet, &body);
    let half = ((0.15 * rate_hz).round() as usize).max(2);
    let swing = ((0.6 * rate_hz).round() as usize).max(half);
    let ht = heel_and_toe(tracks, feet);
    for (si, side) in [Side::Right, Side::Left].into_iter().enumerate() {
        let Some((heel, toe)) = ht[si] else { continue };
        for (marker, kind) in [(heel, EventKind::HeelStrike), (toe, EventKind::ToeOff)] {
            // Heel strike at a maximum of d, toe off at a minimum: maximise s·d.
            let s = if kind == EventKind::HeelStrike { 1.0 } else { -1.0 };
            let d: Vec<f64> = (0..n)
                .map(|k| s * dir * (tracks[marker].positions[k].x - body[k]))
                .collect();
            for k in half..n.saturating_sub(half) {
                if !(d[k] > 0.0) {
                    continue;
                }
                let window = &d[k - half..=k + half];
                if window.iter().any(|v| !v.is_finite()) {
                    continue;
                }
                // A step needs the foot to have travelled: the heel (toe) swings through
                // ~0.5 m relative to the pelvis in walking, a few millimetres in standing.
                let reach = &d[k.saturating_sub(swing)..(k + swing + 1).min(n)];
                let lowest = reach
                    .iter()
                    .copied()
                    .filter(|v| v.is_finite())
                    .fold(f64::INFINITY, f64::min);
                if !(d[k] - lowest >= MIN_STEP_EXCURSION_M) {
                    continue;
                }
                // The largest in the window; the first of equal values.
                let is_max = window
                    .iter()
                    .enumerate()
                    .all(|(j, &v)| v < d[k] || (v == d[k] && j + k - half >= k));
                if is_max {
                    out.push(Event {
                        foot: side,
                        kind,
                        time_s: k as f64 / rate_hz,
                        source: EventSource::Kinematic,
                        label: None,
                    });
                }
            }
        }
    }
    out.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    out
}

/// The events cycles are made of: the plates' and the file's, and for a foot whose file
/// events hold fewer than two heel strikes the markers' where neither has an event of the
/// same kind within 0.15 s.
pub(crate) fn with_kinematic(events: &[Event], kinematic: &[Event]) -> Vec<Event> {
    let mut out: Vec<Event> = events.to_vec();
    for foot in [Side::Right, Side::Left] {
        let file_strikes = events
            .iter()
            .filter(|e| e.foot == foot && e.kind == EventKind::HeelStrike && e.source == EventSource::File)
            .count();
        if file_strikes >= 2 {
            continue;
        }
        for k in kinematic.iter().filter(|e| e.foot == foot) {
            let near = events
                .iter()
                .any(|e| e.foot == foot && e.kind == k.kind && (e.time_s - k.time_s).abs() < 0.15);
            if !near {
                out.push(k.clone());
            }
        }
    }
    out.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    out
}

/// Every complete cycle of each foot: consecutive heel strikes 0.4–2.5 s apart with at most
/// one toe off of that foot between them and markers present for at least half the samples
/// (`coverage(a, b)` is that fraction). Kinetics are valid when the foot's stance is one
/// plate contact of that foot, starting within 60 ms of the heel strike, not loaded at an
/// edge and with the foot wholly on the plate.
pub(crate) fn all_cycles(events: &[Event], contacts: &[Contact], coverage: &dyn Fn(f64, f64) -> f64) -> Vec<GaitCycle> {
    let mut out = Vec::new();
    for foot in [Side::Right, Side::Left] {
        let strikes: Vec<&Event> = events
            .iter()
            .filter(|e| e.foot == foot && e.kind == EventKind::HeelStrike)
            .collect();
        let mut index = 0;
        for w in strikes.windows(2) {
            let (a, b) = (w[0].time_s, w[1].time_s);
            if !(STRIDE_RANGE_S.0..=STRIDE_RANGE_S.1).contains(&(b - a)) {
                continue;
            }
            let offs: Vec<&Event> = events
                .iter()
                .filter(|e| e.foot == foot && e.kind == EventKind::ToeOff && e.time_s > a && e.time_s < b)
                .collect();
            if offs.len() > 1 {
                continue;
            }
            let cov = coverage(a, b);
            if cov < 0.5 {
                continue;
            }
            let toe_off = offs.first().map(|e| (e.time_s, e.source));
            let (kinetics, reason) = stance_on_plate(foot, a, toe_off.map(|t| t.0), contacts);
            index += 1;
            out.push(GaitCycle {
                foot,
                index,
                start_s: a,
                end_s: b,
                toe_off_s: toe_off.map(|t| t.0),
                start_source: w[0].source,
                end_source: w[1].source,
                toe_off_source: toe_off.map(|t| t.1),
                kinetics,
                no_kinetics_reason: reason,
                marker_coverage: cov,
            });
        }
    }
    out
}

fn stance_on_plate(foot: Side, hs: f64, to: Option<f64>, contacts: &[Contact]) -> (bool, Option<String>) {
    let Some(c) = contacts
        .iter()
        .find(|c| c.foot == Some(foot) && (c.start_s - hs).abs() < 0.06)
    else {
        return (false, Some("the stance is not on a force plate".into()));
    };
    if c.starts_loaded || c.ends_loaded {
        return (false, Some("the plate contact is cut by the recording's edge".into()));
    }
    if c.flags.contains(&ContactFlag::FootPartlyOffPlate) {
        return (false, Some("the foot is partly off the plate".into()));
    }
    if c.flags.contains(&ContactFlag::BothFeetOnPlate) {
        return (false, Some("both feet are on the plate".into()));
    }
    if let Some(to) = to
        && (c.end_s - to).abs() > 0.06
    {
        return (
            false,
            Some(format!(
                "the plate contact ends at {:.3} s, the toe off is at {to:.3} s: part of the stance is off the plate",
                c.end_s
            )),
        );
    }
    (true, None)
}

/// The indices of `times` at which `side`'s foot is in stance (after its heel strike, before
/// its toe off, by `events`) but on no plate contact of that foot (`contacts`, ± `tolerance_s`):
/// there the foot's ground reaction is not measured, and that leg's joint moments and muscle
/// forces lack it. A contact of undecided foot counts as measuring either. Without events of
/// that foot nothing is reported.
pub(crate) fn unmeasured_stance(
    events: &[Event],
    contacts: &[Contact],
    side: Side,
    times: &[f64],
    tolerance_s: f64,
) -> Vec<usize> {
    let mut mine: Vec<&Event> = events.iter().filter(|e| e.foot == side).collect();
    mine.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    if mine.is_empty() {
        return Vec::new();
    }
    let in_stance = |t: f64| match mine.iter().rev().find(|e| e.time_s <= t) {
        Some(e) => e.kind == EventKind::HeelStrike,
        None => mine[0].kind == EventKind::ToeOff,
    };
    let measured = |t: f64| {
        contacts.iter().any(|c| {
            // A contact of unknown foot may be this one's; one with no foot over it is not.
            c.foot.is_none_or(|f| f == side)
                && !c.flags.contains(&ContactFlag::NoFootOver)
                && c.start_s - tolerance_s <= t
                && t <= c.end_s + tolerance_s
        })
    };
    (0..times.len())
        .filter(|&k| in_stance(times[k]) && !measured(times[k]))
        .collect()
}

/// Choose the analysed cycle: the manifest's, else the right stride best covered by
/// force data, else a left stride, else a right (then left) stance on a plate.
pub(crate) fn choose_cycle(
    events: &[Event],
    contacts: &[Contact],
    requested: &crate::trial::CycleRequest,
    strides: &[GaitCycle],
    duration_s: f64,
    marker_coverage: &dyn Fn(f64, f64) -> f64,
    warnings: &mut Vec<crate::warning::Warning>,
) -> Option<Cycle> {
    let toe_off = |foot: Side, a: f64, b: f64| {
        events
            .iter()
            .filter(|e| e.foot == foot && e.kind == EventKind::ToeOff && e.time_s > a && e.time_s < b)
            .map(|e| e.time_s)
            .next()
    };
    let finish = |mut c: Cycle| {
        c.toe_off_s = toe_off(c.foot, c.start_s, c.end_s);
        c.toe_off_pct = c.toe_off_s.map(|t| c.pct(t));
        c
    };
    if requested.start_s.is_some() || requested.end_s.is_some() {
        let start_s = requested.start_s.unwrap_or(0.0).max(0.0);
        let end_s = requested.end_s.unwrap_or(duration_s).min(duration_s);
        if end_s > start_s {
            return Some(finish(Cycle {
                start_s,
                end_s,
                foot: Side::Right,
                kind: CycleKind::Manual,
                toe_off_s: None,
                toe_off_pct: None,
                source: "manifest [cycle]".into(),
            }));
        }
        warnings.push(cycle_warning(format!(
            "manifest cycle {start_s}–{end_s} s lies outside the trial; choosing one from the events"
        )));
    }
    if let Some(label) = requested.label {
        let side = Side::from(label.side);
        match strides
            .iter()
            .find(|g| g.foot == side && g.index == label.index as usize)
        {
            Some(g) => {
                return Some(finish(Cycle {
                    start_s: g.start_s,
                    end_s: g.end_s,
                    foot: side,
                    kind: CycleKind::Stride,
                    toe_off_s: None,
                    toe_off_pct: None,
                    source: format!("stride {label} as asked ([cycle] label)"),
                }));
            }
            None => {
                let listed: Vec<String> = strides.iter().map(|g| g.label()).collect();
                warnings.push(cycle_warning(format!(
                    "no stride {label} in the trial (it has {}): choosing one from the events",
                    if listed.is_empty() {
                        "none".to_string()
                    } else {
                        listed.join(", ")
                    }
                )));
            }
        }
    }
    // `[cycle] side`: that foot's strides (and stances) alone.
    let feet: Vec<Side> = match requested.side.or(requested.label.map(|l| l.side)) {
        Some(s) => vec![Side::from(s)],
        None => vec![Side::Right, Side::Left],
    };
    let plate_overlap = |a: f64, b: f64| -> f64 {
        contacts
            .iter()
            .map(|c| (c.end_s.min(b) - c.start_s.max(a)).max(0.0))
            .sum()
    };
    for &foot in &feet {
        let hs: Vec<&Event> = events
            .iter()
            .filter(|e| e.foot == foot && e.kind == EventKind::HeelStrike)
            .collect();
        let mut best: Option<(f64, Cycle)> = None;
        for w in hs.windows(2) {
            let (a, b) = (w[0].time_s, w[1].time_s);
            let d = b - a;
            if !(0.4..=2.5).contains(&d) || marker_coverage(a, b) < 0.5 {
                continue;
            }
            let score = plate_overlap(a, b)
                + if w[0].source == EventSource::Force { 10.0 } else { 0.0 }
                + marker_coverage(a, b);
            let src = format!(
                "{} heel strike ({}) to the next ({})",
                foot.name(),
                source_name(w[0].source),
                source_name(w[1].source)
            );
            let c = Cycle {
                start_s: a,
                end_s: b,
                foot,
                kind: CycleKind::Stride,
                toe_off_s: None,
                toe_off_pct: None,
                source: src,
            };
            if best.as_ref().is_none_or(|(s, _)| score > *s + 1e-9) {
                best = Some((score, c));
            }
        }
        if let Some((_, c)) = best {
            if foot == Side::Left && feet.len() > 1 {
                warnings.push(cycle_warning(
                    "no complete right stride: a left stride is analysed".into(),
                ));
            }
            return Some(finish(c));
        }
    }
    for &foot in &feet {
        if let Some(c) = contacts
            .iter()
            .find(|c| c.foot == Some(foot) && !c.starts_loaded && !c.ends_loaded)
        {
            warnings.push(cycle_warning(format!(
                "no complete stride recorded: the {} stance on a plate is analysed",
                foot.name()
            )));
            return Some(finish(Cycle {
                start_s: c.start_s,
                end_s: c.end_s,
                foot,
                kind: CycleKind::Stance,
                toe_off_s: None,
                toe_off_pct: None,
                source: format!("{} stance on a plate", foot.name()),
            }));
        }
    }
    None
}

fn cycle_warning(message: String) -> crate::warning::Warning {
    crate::warning::Warning::new(
        crate::context::Stage::Signal,
        crate::warning::Code::CycleSubstituted,
        message,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;

    fn ev(foot: Side, kind: EventKind, t: f64, source: EventSource) -> Event {
        Event {
            foot,
            kind,
            time_s: t,
            source,
            label: None,
        }
    }

    /// A clean 800 N plate contact of `foot` from `start_s` to `end_s`.
    fn contact(foot: Option<Side>, start_s: f64, end_s: f64) -> Contact {
        Contact {
            plate: 0,
            foot,
            start_s,
            end_s,
            peak_n: 800.0,
            starts_loaded: false,
            ends_loaded: false,
            cop_to_foot_m: Some(0.01),
            assigned_by: super::super::events::AssignedBy::Cop,
            flags: vec![],
        }
    }

    /// A synthetic walk at 1 m/s, stride 1.1 s: heel ahead of the body by a sine.
    fn walk(rate: f64, n: usize) -> (Vec<MarkerTrack>, [Vec<usize>; 2]) {
        let mut tracks = Vec::new();
        for phase in [0.0, 0.5] {
            let heel: Vec<Vec3> = (0..n)
                .map(|k| {
                    let t = k as f64 / rate;
                    Vec3::new(
                        t + 0.3 * (2.0 * std::f64::consts::PI * (t / 1.1 - phase)).cos(),
                        0.05,
                        0.0,
                    )
                })
                .collect();
            let toe: Vec<Vec3> = heel.iter().map(|p| p + Vec3::new(0.2, 0.0, 0.0)).collect();
            tracks.push(MarkerTrack {
                name: "heel".into(),
                positions: heel,
            });
            tracks.push(MarkerTrack {
                name: "toe".into(),
                positions: toe,
            });
        }
        // The body: a pelvis marker at x = t.
        tracks.push(MarkerTrack {
            name: "pelvis".into(),
            positions: (0..n).map(|k| Vec3::new(k as f64 / rate, 1.0, 0.0)).collect(),
        });
        (tracks, [vec![0, 1], vec![2, 3]])
    }

    #[test]
    fn zeni_events_fall_on_the_heels_extremes() {
        let rate = 100.0;
        let (tracks, feet) = walk(rate, 400);
        let e = kinematic_events(&tracks, &feet, rate);
        let right_hs: Vec<f64> = e
            .iter()
            .filter(|e| e.foot == Side::Right && e.kind == EventKind::HeelStrike)
            .map(|e| e.time_s)
            .collect();
        // The feet's swings cancel in the body's mean: strikes at the heel's phase 0.
        assert!(right_hs.len() >= 2, "{right_hs:?}");
        for w in right_hs.windows(2) {
            assert!((w[1] - w[0] - 1.1).abs() < 0.02, "{right_hs:?}");
        }
        let left_hs: Vec<f64> = e
            .iter()
            .filter(|e| e.foot == Side::Left && e.kind == EventKind::HeelStrike)
            .map(|e| e.time_s)
            .collect();
        // Left strikes half a stride after the right's.
        let lag = (left_hs[0] - right_hs[0]).rem_euclid(1.1);
        assert!((lag - 0.55).abs() < 0.03, "{lag}");
    }

    #[test]
    fn cycles_take_plate_kinetics_only_for_a_clean_stance() {
        use crate::trial::Side::*;
        use EventKind::*;
        use EventSource::*;
        let events = vec![
            ev(Right, HeelStrike, 0.1, Force),
            ev(Left, ToeOff, 0.2, Kinematic),
            ev(Left, HeelStrike, 0.65, Kinematic),
            ev(Right, ToeOff, 0.8, Force),
            ev(Right, HeelStrike, 1.2, Kinematic),
            ev(Left, ToeOff, 1.3, Kinematic),
            ev(Left, HeelStrike, 1.75, Kinematic),
            ev(Right, HeelStrike, 4.0, Kinematic),
        ];
        let c = all_cycles(&events, &[contact(Some(Right), 0.1, 0.8)], &|_, _| 1.0);
        // 1.2 → 4.0 is no stride.
        assert_eq!(c.len(), 2, "{c:?}");
        assert_eq!((c[0].foot, c[0].kinetics, c[0].toe_off_s), (Right, true, Some(0.8)));
        assert!((c[0].toe_off_pct().unwrap() - 63.636).abs() < 0.01);
        assert_eq!((c[1].foot, c[1].kinetics), (Left, false));
        assert_eq!(c[1].start_source, Kinematic);
        assert_eq!(c[0].label(), "R1");
    }

    /// Stance between a foot's strike and toe off, minus its plate contacts: the right foot
    /// strikes on a plate (0.1–0.8 s) and again off it at 1.2 s; the left is in stance from
    /// the start (its first event a toe off) with no plate, and an undecided contact covers
    /// it from 0.15 s.
    #[test]
    fn unmeasured_stance_is_stance_off_the_feet_own_contacts() {
        use crate::trial::Side::*;
        use EventKind::*;
        use EventSource::*;
        let events = vec![
            ev(Right, HeelStrike, 0.1, Force),
            ev(Left, ToeOff, 0.2, Kinematic),
            ev(Right, ToeOff, 0.8, Force),
            ev(Right, HeelStrike, 1.2, Kinematic),
        ];
        let times: Vec<f64> = (0..15).map(|k| k as f64 * 0.1).collect();
        let right = [contact(Some(Right), 0.1, 0.8)];
        let at = |k: Vec<usize>| k.iter().map(|&i| times[i]).collect::<Vec<f64>>();
        // Right: before 0.1 s it is in swing (its first event a strike); 1.2 s on, off plate.
        assert_eq!(unmeasured_stance(&events, &right, Right, &times, 1e-9), [12, 13, 14]);
        // Left: 0.0–0.1 s (0.2 s is its toe off, stance up to it) off every plate.
        assert_eq!(at(unmeasured_stance(&events, &right, Left, &times, 1e-9)), [0.0, 0.1]);
        let undecided = [contact(Some(Right), 0.1, 0.8), contact(None, 0.05, 0.3)];
        assert_eq!(at(unmeasured_stance(&events, &undecided, Left, &times, 1e-9)), [0.0]);
        // A foot without events: nothing to say.
        assert!(unmeasured_stance(&[], &right, Left, &times, 1e-9).is_empty());
    }

    #[test]
    fn file_events_keep_kinematic_ones_out() {
        use crate::trial::Side::*;
        use EventKind::*;
        use EventSource::*;
        let file = vec![ev(Right, HeelStrike, 0.1, File), ev(Right, HeelStrike, 1.2, File)];
        let kin = vec![
            ev(Right, HeelStrike, 2.3, Kinematic),
            ev(Left, HeelStrike, 0.65, Kinematic),
            ev(Left, HeelStrike, 0.1, Kinematic),
        ];
        let e = with_kinematic(&file, &kin);
        assert_eq!(e.len(), 4);
        assert!(e.iter().all(|e| !(e.foot == Right && e.source == Kinematic)));
    }
}
