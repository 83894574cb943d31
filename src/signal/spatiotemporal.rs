//! Spatiotemporal parameters of each gait cycle, from its events and the heel markers.
//!
//! Conventions (those of Vicon Polygon and pyCGM2): for a cycle of foot X from heel strike
//! t0 to t1, the step is the one that ends at t1 (from the opposite foot's strike before t1);
//! lengths are horizontal (the floor plane x–z), along the stride's direction of progression;
//! cadence counts two steps per stride.

use super::cycles::GaitCycle;
use crate::math::{Vec3, is_finite3};
use crate::trial::{Event, EventKind, MarkerTrack, Side};
use serde::Serialize;

/// Spatiotemporal parameters of one cycle. `None` where an event or the heel is missing.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Spatiotemporal {
    pub foot: Side,
    pub index: usize,
    pub start_s: f64,
    pub end_s: f64,
    pub stride_time_s: f64,
    pub cadence_steps_per_min: f64,
    pub stride_length_m: Option<f64>,
    pub walking_speed_m_per_s: Option<f64>,
    pub step_time_s: Option<f64>,
    pub step_length_m: Option<f64>,
    pub step_width_m: Option<f64>,
    pub stance_pct: Option<f64>,
    pub swing_pct: Option<f64>,
    pub double_support_pct: Option<f64>,
    pub opposite_foot_off_pct: Option<f64>,
    pub opposite_foot_contact_pct: Option<f64>,
}

impl Spatiotemporal {
    /// Column names of spatiotemporal.csv after `trial,foot,cycle`.
    pub const COLUMNS: [&'static str; 14] = [
        "start_s",
        "end_s",
        "stride_time_s",
        "cadence_steps_per_min",
        "stride_length_m",
        "walking_speed_m_per_s",
        "step_time_s",
        "step_length_m",
        "step_width_m",
        "stance_pct",
        "swing_pct",
        "double_support_pct",
        "opposite_foot_off_pct",
        "opposite_foot_contact_pct",
    ];
    /// The values in [`Self::COLUMNS`] order (NaN where unknown).
    pub fn values(&self) -> [f64; 14] {
        let o = |v: Option<f64>| v.unwrap_or(f64::NAN);
        [
            self.start_s,
            self.end_s,
            self.stride_time_s,
            self.cadence_steps_per_min,
            o(self.stride_length_m),
            o(self.walking_speed_m_per_s),
            o(self.step_time_s),
            o(self.step_length_m),
            o(self.step_width_m),
            o(self.stance_pct),
            o(self.swing_pct),
            o(self.double_support_pct),
            o(self.opposite_foot_off_pct),
            o(self.opposite_foot_contact_pct),
        ]
    }
}

/// How the subject walked: over ground, or on a treadmill (the body travels less than 1 m),
/// and towards +x (+1) or −x (−1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Walk {
    pub treadmill: bool,
    pub direction: f64,
}

/// Parameters of every cycle. `heels[side]` is the heel marker's (filtered) track of the
/// right and the left foot, sampled at `rate_hz` from time 0. On a treadmill the speed is
/// the belt's, read from the stance heel's backward velocity in single support (median),
/// and the stride length is that speed × the stride time; step lengths and widths are the
/// distances between the heels as over ground.
pub(crate) fn compute(
    cycles: &[GaitCycle],
    events: &[Event],
    heels: [Option<&MarkerTrack>; 2],
    rate_hz: f64,
    walk: Walk,
) -> Vec<Spatiotemporal> {
    let at = |side: Side, t: f64| -> Option<Vec3> {
        let track = heels[if side == Side::Right { 0 } else { 1 }]?;
        let k = (t * rate_hz).round();
        if k < 0.0 {
            return None;
        }
        track.positions.get(k as usize).copied().filter(is_finite3)
    };
    let horizontal = |v: Vec3| Vec3::new(v.x, 0.0, v.z);
    cycles
        .iter()
        .map(|c| {
            let (t0, t1) = (c.start_s, c.end_s);
            let t = t1 - t0;
            let pct = |x: f64| 100.0 * (x - t0) / t;
            let other = c.foot.other();
            let (opposite_off, opposite_contact) = opposite_off_contact(events, c);
            let (stride_length_m, dir) = if walk.treadmill {
                let belt = belt_speed(
                    heels[if c.foot == Side::Right { 0 } else { 1 }],
                    rate_hz,
                    c,
                    (opposite_off, opposite_contact),
                );
                (belt.map(|v| v * t), Some(Vec3::new(walk.direction, 0.0, 0.0)))
            } else {
                let stride = match (at(c.foot, t0), at(c.foot, t1)) {
                    (Some(a), Some(b)) => Some(horizontal(b - a)),
                    _ => None,
                };
                (
                    stride.map(|s| s.norm()),
                    stride.filter(|s| s.norm() > 1e-6).map(|s| s / s.norm()),
                )
            };
            // The opposite heel at its strike before t1 and at t1 itself.
            let (step_length_m, step_width_m) = match (dir, opposite_contact, at(c.foot, t1)) {
                (Some(d), Some(oc), Some(heel_end)) => {
                    let step_len = at(other, t1).map(|h| horizontal(heel_end - h).dot(&d));
                    let width = at(other, oc).map(|h| {
                        let v = horizontal(heel_end - h);
                        (v - d * v.dot(&d)).norm()
                    });
                    (step_len, width)
                }
                _ => (None, None),
            };
            let stance_pct = c.toe_off_s.map(pct);
            let double_support_pct = match (opposite_off, opposite_contact, c.toe_off_s) {
                (Some(off), Some(on), Some(to)) if on < to => Some(100.0 * ((off - t0) + (to - on)) / t),
                _ => None,
            };
            Spatiotemporal {
                foot: c.foot,
                index: c.index,
                start_s: t0,
                end_s: t1,
                stride_time_s: t,
                cadence_steps_per_min: 120.0 / t,
                stride_length_m,
                walking_speed_m_per_s: stride_length_m.map(|l| l / t),
                step_time_s: opposite_contact.map(|oc| t1 - oc),
                step_length_m,
                step_width_m,
                stance_pct,
                swing_pct: stance_pct.map(|s| 100.0 - s),
                double_support_pct,
                opposite_foot_off_pct: opposite_off.map(pct),
                opposite_foot_contact_pct: opposite_contact.map(pct),
            }
        })
        .collect()
}

/// The opposite foot's toe off and heel strike inside the cycle's stance (single support).
fn opposite_off_contact(events: &[Event], c: &GaitCycle) -> (Option<f64>, Option<f64>) {
    let other = c.foot.other();
    let find = |kind: EventKind, a: f64, b: f64| {
        events
            .iter()
            .filter(|e| e.foot == other && e.kind == kind && e.time_s > a && e.time_s < b)
            .map(|e| e.time_s)
            .next()
    };
    (
        find(EventKind::ToeOff, c.start_s, c.toe_off_s.unwrap_or(c.end_s)),
        find(EventKind::HeelStrike, c.start_s, c.end_s),
    )
}

/// Median horizontal speed of the stance heel over single support (else 15–45 % of the
/// cycle): the belt's speed when the foot is planted on it.
fn belt_speed(
    heel: Option<&MarkerTrack>,
    rate_hz: f64,
    c: &GaitCycle,
    (off, on): (Option<f64>, Option<f64>),
) -> Option<f64> {
    let heel = heel?;
    let span = c.end_s - c.start_s;
    let (a, b) = match (off, on) {
        (Some(a), Some(b)) if b > a => (a, b),
        _ => (c.start_s + 0.15 * span, c.start_s + 0.45 * span),
    };
    let (ka, kb) = ((a * rate_hz).ceil() as usize, (b * rate_hz).floor() as usize);
    let p = &heel.positions;
    let mut v: Vec<f64> = (ka.max(1)..kb.min(p.len().saturating_sub(1)))
        .map(|k| {
            let d = (p[k + 1] - p[k - 1]) * (0.5 * rate_hz);
            (d.x * d.x + d.z * d.z).sqrt()
        })
        .filter(|x| x.is_finite())
        .collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trial::EventSource;

    #[test]
    fn a_regular_walk_gives_its_own_parameters() {
        // 1.2 m/s, stride 1.0 s (1.2 m), steps 0.5 s, feet 0.1 m either side of the line,
        // toe off at 60 %, the opposite foot off at 10 % and on at 50 %.
        let rate = 100.0;
        let n = 400;
        let heel = |offset_s: f64, z: f64| MarkerTrack {
            name: "heel".into(),
            positions: (0..n)
                .map(|k| {
                    let t = k as f64 / rate;
                    // The heel stands still from its strike to 60 % and then moves to the
                    // next footprint.
                    let cycles = ((t - offset_s) / 1.0).floor();
                    let phase = (t - offset_s) - cycles;
                    let x = 1.2 * cycles + if phase < 0.6 { 0.0 } else { 1.2 * (phase - 0.6) / 0.4 };
                    Vec3::new(x + 1.2 * offset_s, 0.0, z)
                })
                .collect(),
        };
        let right = heel(0.0, 0.1);
        let left = heel(0.5, -0.1);
        let mut events = Vec::new();
        for i in 0..4 {
            let t = i as f64;
            for (foot, o) in [(Side::Right, 0.0), (Side::Left, 0.5)] {
                for (kind, dt) in [(EventKind::HeelStrike, 0.0), (EventKind::ToeOff, 0.6)] {
                    events.push(Event {
                        foot,
                        kind,
                        time_s: t + o + dt,
                        source: EventSource::File,
                        label: None,
                    });
                }
            }
        }
        events.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
        let cycle = GaitCycle {
            foot: Side::Right,
            index: 1,
            start_s: 1.0,
            end_s: 2.0,
            toe_off_s: Some(1.6),
            start_source: EventSource::File,
            end_source: EventSource::File,
            toe_off_source: Some(EventSource::File),
            kinetics: false,
            no_kinetics_reason: None,
            marker_coverage: 1.0,
        };
        let over_ground = Walk {
            treadmill: false,
            direction: 1.0,
        };
        let s = &compute(
            std::slice::from_ref(&cycle),
            &events,
            [Some(&right), Some(&left)],
            rate,
            over_ground,
        )[0];
        let close = |a: Option<f64>, b: f64| (a.unwrap() - b).abs() < 1e-9;
        assert!((s.cadence_steps_per_min - 120.0).abs() < 1e-9);
        assert!(close(s.stride_length_m, 1.2), "{s:?}");
        assert!(close(s.walking_speed_m_per_s, 1.2));
        assert!(close(s.step_time_s, 0.5));
        assert!(close(s.step_length_m, 0.6), "{s:?}");
        assert!(close(s.step_width_m, 0.2));
        assert!(close(s.stance_pct, 60.0));
        assert!(close(s.swing_pct, 40.0));
        assert!(close(s.opposite_foot_off_pct, 10.0));
        assert!(close(s.opposite_foot_contact_pct, 50.0));
        // (10 − 0) + (60 − 50) = 20 %.
        assert!(close(s.double_support_pct, 20.0));
        // The same walk on a treadmill at 1.2 m/s: every marker carried back by the belt.
        let belt = |m: &MarkerTrack| MarkerTrack {
            name: m.name.clone(),
            positions: m
                .positions
                .iter()
                .enumerate()
                .map(|(k, p)| p - Vec3::new(1.2 * k as f64 / rate, 0.0, 0.0))
                .collect(),
        };
        let (rt, lt) = (belt(&right), belt(&left));
        let treadmill = Walk {
            treadmill: true,
            direction: 1.0,
        };
        let s = &compute(&[cycle], &events, [Some(&rt), Some(&lt)], rate, treadmill)[0];
        assert!((s.walking_speed_m_per_s.unwrap() - 1.2).abs() < 1e-6, "{s:?}");
        assert!((s.stride_length_m.unwrap() - 1.2).abs() < 1e-6);
        assert!(close(s.step_width_m, 0.2));
        assert!(close(s.stance_pct, 60.0));
    }
}
