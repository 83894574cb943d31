//! Dynamic consistency of a run: the base residuals against the thresholds of OpenSim's
//! guidelines (Hicks et al. 2015: residual force ≤ 5 % of the largest external force, its
//! RMS ≤ 2 %; residual moment ≤ 1 % of the centre-of-mass height × the largest external
//! force), reported as QA findings with their likely cause, and the frames whose kinetics are
//! not physical — a marker jump (the kinematics step there), a leg in stance off the plates
//! (its joint loads balance nothing) — masked: empty cells in the tables, gaps in the figures.

use super::inverse::Dynamics;
use crate::kinematics::Motion;
use crate::signal::Prepared;
use crate::signal::qa::{Finding, FindingKind, Severity};
use crate::trial::Side;
use serde::Serialize;

/// Largest residual force over the largest external force (OpenSim's guideline).
pub const RESIDUAL_FORCE_MAX_FRACTION: f64 = 0.05;
/// RMS residual force over the largest external force.
pub const RESIDUAL_FORCE_RMS_FRACTION: f64 = 0.02;
/// Largest residual moment over (centre-of-mass height × largest external force).
pub const RESIDUAL_MOMENT_MAX_FRACTION: f64 = 0.01;
/// A plate load the feet do not account for beyond this (N) is a plate assigned to no foot.
const UNASSIGNED_N: f64 = 50.0;

/// Why a joint's loads are masked over some frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MaskReason {
    /// A marker jump inside the analysed frames: the accelerations there are not physical.
    MarkerJump,
    /// The leg is in stance with no force data for its foot.
    StanceOffPlates,
}

/// One masked run (report.json `kinetics_masked`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MaskedRun {
    pub start_s: f64,
    pub end_s: f64,
    pub reason: MaskReason,
    /// Model joint keys masked.
    pub joints: Vec<String>,
}

/// Per analysed frame and model joint, whether the kinetics there are not physical.
#[derive(Debug, Clone, Default)]
pub struct KineticsMask {
    /// [frame][joint].
    pub joints: Vec<Vec<bool>>,
    pub runs: Vec<MaskedRun>,
}

impl KineticsMask {
    /// Joint `ji` masked at analysed frame `n`.
    pub fn joint(&self, n: usize, ji: usize) -> bool {
        self.joints.get(n).and_then(|f| f.get(ji)).copied().unwrap_or(false)
    }
    /// `v`, or NaN where joint `ji` is masked at frame `n`.
    pub fn value(&self, n: usize, ji: usize, v: f64) -> f64 {
        if self.joint(n, ji) { f64::NAN } else { v }
    }
    /// Any of `joints` (a muscle's crossed joints) masked at frame `n`.
    pub fn any(&self, n: usize, joints: &[usize]) -> bool {
        joints.iter().any(|&ji| self.joint(n, ji))
    }
    /// Number of masked (frame, joint) cells.
    pub fn count(&self) -> usize {
        self.joints.iter().flatten().filter(|&&m| m).count()
    }
}

/// The joints of one leg: the hip and every joint distal to it.
fn leg_joints(motion: &Motion, side: Side) -> Vec<usize> {
    let t = &motion.calibrated.model.tables;
    let hip = if side == Side::Right {
        t.named.r_hip
    } else {
        t.named.l_hip
    };
    let mut bodies = vec![t.joints[hip].distal];
    let mut out = vec![hip];
    for &ji in &t.tree_order {
        let j = &t.joints[ji];
        if ji != hip && bodies.contains(&j.proximal) {
            bodies.push(j.distal);
            out.push(ji);
        }
    }
    out
}

/// Runs of true in a mask, joined across gaps of up to `join` frames.
fn joined_runs(mask: &[bool], join: usize) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    for (a, b) in crate::signal::qa::runs(mask) {
        match out.last_mut() {
            Some(r) if a <= r.1 + join + 1 => r.1 = b,
            _ => out.push((a, b)),
        }
    }
    out
}

/// The mask and the residual findings of a run with dynamics.
pub fn assess(d: &Dynamics, motion: &Motion, prepared: &Prepared, qa: &[Finding]) -> (KineticsMask, Vec<Finding>) {
    let (mask, off_plates) = mask_of(d, motion, prepared, qa);
    let findings = residual_findings(d, motion, prepared, &off_plates);
    (mask, findings)
}

/// The mask alone (a cycle's curves), with the frames where a leg is off the plates.
pub fn mask_of(d: &Dynamics, motion: &Motion, prepared: &Prepared, qa: &[Finding]) -> (KineticsMask, Vec<bool>) {
    let t = &motion.calibrated.model.tables;
    let n = d.frames.len();
    let nj = t.joints.len();
    let rate = prepared.rate_hz.max(1.0);
    let mut mask = KineticsMask {
        joints: vec![vec![false; nj]; n],
        runs: Vec::new(),
    };
    let keys = |js: &[usize]| js.iter().map(|&j| t.joints[j].key.clone()).collect::<Vec<_>>();
    // Marker jumps: every joint over ± 20 ms (at least 3 frames) around the jump.
    let half = (3.0 / rate).max(0.02);
    let all: Vec<usize> = (0..nj).collect();
    let mut jump = vec![false; n];
    for f in qa.iter().filter(|f| f.kind == FindingKind::Jump) {
        for (i, &ts) in motion.times.iter().enumerate() {
            if (ts - f.start_s).abs() <= half {
                jump[i] = true;
            }
        }
    }
    for (a, b) in joined_runs(&jump, 0) {
        for row in &mut mask.joints[a..=b] {
            row.iter_mut().for_each(|m| *m = true);
        }
        mask.runs.push(MaskedRun {
            start_s: motion.times[a],
            end_s: motion.times[b],
            reason: MaskReason::MarkerJump,
            joints: keys(&all),
        });
    }
    // A leg in stance off the plates: by the events (stance with no contact of that foot),
    // and by the residual itself — the base held up by more than a quarter of body weight
    // while a foot without force data is on the ground (the lower of the unloaded feet).
    let tolerance_s = 1.0 / rate;
    let bw = d.body_mass_kg * 9.81;
    let mut by_side = [vec![false; n], vec![false; n]];
    for (s, side) in [Side::Right, Side::Left].into_iter().enumerate() {
        let frames = crate::signal::cycles::unmeasured_stance(
            &prepared.events,
            &prepared.contacts,
            side,
            &motion.times,
            tolerance_s,
        );
        for &i in &frames {
            by_side[s][i] = true;
        }
    }
    for (i, f) in d.frames.iter().enumerate() {
        let k = motion.frames[i];
        if by_side[0][i] || by_side[1][i] || f.residual_force.y <= 0.25 * bw {
            continue;
        }
        let height = |side: Side| motion.solutions[i].q.poses[t.named.foot(side)].r.y;
        let unloaded: Vec<(usize, Side)> = [Side::Right, Side::Left]
            .into_iter()
            .enumerate()
            .filter(|(_, side)| !prepared.foot(*side).loaded.get(k).copied().unwrap_or(false))
            .collect();
        if let Some(&(s, _)) = unloaded.iter().min_by(|a, b| height(a.1).total_cmp(&height(b.1))) {
            by_side[s][i] = true;
        }
    }
    let mut off_plates = vec![false; n];
    for (s, side) in [Side::Right, Side::Left].into_iter().enumerate() {
        let leg = leg_joints(motion, side);
        for (i, &m) in by_side[s].iter().enumerate() {
            off_plates[i] |= m;
        }
        for (a, b) in joined_runs(&by_side[s], 0) {
            for row in &mut mask.joints[a..=b] {
                for &ji in &leg {
                    row[ji] = true;
                }
            }
            mask.runs.push(MaskedRun {
                start_s: motion.times[a],
                end_s: motion.times[b],
                reason: MaskReason::StanceOffPlates,
                joints: keys(&leg),
            });
        }
    }
    (mask, off_plates)
}

/// Plate vertical load the feet do not account for at trial frame `k` (N).
fn unassigned_load(prepared: &Prepared, k: usize) -> f64 {
    let ts = k as f64 / prepared.rate_hz.max(1.0);
    let plates: f64 = prepared
        .plates
        .iter()
        .filter_map(|p| {
            let s = ((ts - p.start_time_s) * p.rate_hz).round();
            (s >= 0.0).then(|| p.force.get(s as usize)).flatten().map(|f| f.y)
        })
        .filter(|y| y.is_finite())
        .sum();
    let feet: f64 = prepared.feet.iter().map(|f| f.force.get(k).map_or(0.0, |v| v.y)).sum();
    plates - feet
}

/// The residual findings: runs of frames beyond the guideline thresholds, each with its
/// likely cause; the RMS over the frames.
fn residual_findings(d: &Dynamics, motion: &Motion, prepared: &Prepared, off_plates: &[bool]) -> Vec<Finding> {
    let n = d.frames.len();
    if n == 0 {
        return Vec::new();
    }
    let external = d
        .frames
        .iter()
        .map(|f| f.reactions.iter().map(|r| r.force).sum::<crate::math::Vec3>().norm())
        .fold(0.0, f64::max);
    if external < 1.0 {
        return Vec::new();
    }
    let model = &motion.calibrated.model;
    let mass: f64 = model.bodies.iter().map(|b| b.mass_kg).sum();
    let com_height = motion
        .solutions
        .iter()
        .map(|s| {
            s.q.poses
                .iter()
                .zip(&model.bodies)
                .map(|(p, b)| p.r.y * b.mass_kg)
                .sum::<f64>()
                / mass
        })
        .sum::<f64>()
        / n as f64;
    let unassigned: Vec<bool> = motion
        .frames
        .iter()
        .map(|&k| unassigned_load(prepared, k) > UNASSIGNED_N)
        .collect();
    let bw = d.body_mass_kg * 9.81;
    // A body-mass error shows as a vertical residual of one sign through the cycle.
    let vertical: Vec<f64> = d.frames.iter().map(|f| f.residual_force.y).collect();
    let mean_vertical = vertical.iter().sum::<f64>() / n as f64;
    let same_sign = vertical.iter().filter(|v| v.signum() == mean_vertical.signum()).count();
    let mass_error = mean_vertical.abs() > 0.05 * bw && same_sign * 10 >= n * 9;
    // The likely cause per frame: 1 a plate assigned to no foot, else 0 a foot off the
    // plates, else 2 none found (the body-mass error, when there is one, concerns every frame).
    let class: Vec<u8> = (0..n)
        .map(|i| {
            // A loaded plate no foot is given explains a foot "off the plates" too.
            if unassigned[i] {
                1
            } else if off_plates[i] {
                0
            } else {
                2
            }
        })
        .collect();
    let cause = |c: u8| -> (Severity, String) {
        match c {
            0 => (
                Severity::Warn,
                "a foot on the ground off the plates (its leg's kinetics are masked there)".into(),
            ),
            1 => (
                Severity::Warn,
                "a plate loaded but assigned to no foot (check the plate assignment)".into(),
            ),
            _ if mass_error => (
                Severity::Warn,
                format!(
                    "a body-mass error: the vertical residual averages {mean_vertical:+.0} N ({:+.0} % of body weight) with one sign through the cycle",
                    100.0 * mean_vertical / bw
                ),
            ),
            _ => (
                Severity::Info,
                "no capture fault found: marker noise and segment inertias (what a residual reduction would adjust)"
                    .into(),
            ),
        }
    };
    let mut out = Vec::new();
    let join = (0.05 * prepared.rate_hz).round() as usize;
    let force: Vec<f64> = d.frames.iter().map(|f| f.residual_force.norm()).collect();
    let moment: Vec<f64> = d.frames.iter().map(|f| f.residual_moment.norm()).collect();
    let force_limit = RESIDUAL_FORCE_MAX_FRACTION * external;
    let moment_limit = RESIDUAL_MOMENT_MAX_FRACTION * com_height * external;
    for (kind, values, limit, unit, what) in [
        (
            FindingKind::ResidualForce,
            &force,
            force_limit,
            "N",
            "5 % of the largest external force",
        ),
        (
            FindingKind::ResidualMoment,
            &moment,
            moment_limit,
            "N·m",
            "1 % of centre-of-mass height × largest external force",
        ),
    ] {
        for c in 0..3u8 {
            let over: Vec<bool> = values.iter().zip(&class).map(|(&v, &k)| v > limit && k == c).collect();
            for (a, b) in joined_runs(&over, join) {
                let peak = values[a..=b].iter().copied().fold(0.0, f64::max);
                let (severity, why) = cause(c);
                out.push(Finding {
                kind,
                channel: "base".into(),
                start_s: motion.times[a],
                end_s: motion.times[b],
                severity,
                action: format!("likely cause: {why}"),
                detail: format!(
                    "residual up to {peak:.0} {unit} over {} frame(s), above {limit:.1} {unit} ({what} = {external:.0} N)",
                    b + 1 - a
                ),
            });
            }
        }
    }
    let rms = (force.iter().map(|f| f * f).sum::<f64>() / n as f64).sqrt();
    if rms > RESIDUAL_FORCE_RMS_FRACTION * external {
        // Its cause: the class that carries most of the squared residual.
        let share = |c: u8| -> f64 {
            force
                .iter()
                .zip(&class)
                .filter(|(_, k)| **k == c)
                .map(|(f, _)| f * f)
                .sum()
        };
        let main = (0..3u8).max_by(|&a, &b| share(a).total_cmp(&share(b))).unwrap_or(2);
        let (severity, why) = cause(main);
        out.push(Finding {
            kind: FindingKind::ResidualForce,
            channel: "base (RMS)".into(),
            start_s: motion.times[0],
            end_s: motion.times[n - 1],
            severity,
            action: format!("likely cause: {why}"),
            detail: format!(
                "RMS residual force {rms:.0} N, above {:.0} N (2 % of the largest external force)",
                RESIDUAL_FORCE_RMS_FRACTION * external
            ),
        });
    }
    out
}
