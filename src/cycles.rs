//! Every gait cycle of a trial analysed on its own and time-normalised to 0–100 % (101
//! points): the kinematics of every cycle, the kinetics of the cycles whose foot is on a
//! plate. Each cycle is a window of the signal stage's output run through the measurement,
//! kinematics and inverse-dynamics stages, so a cycle's curves are those a run over that
//! cycle alone gives. A cycle that fails is kept with its reason and the others go on.
//!
//! One subject, one model: the cycles share the analysed cycle's calibration (segment
//! lengths, joint centres, marker offsets, knee-axis correction) and its driver histories,
//! and each solves only its own frames — so a trial of N frames and S strides costs
//! O(N + S·stride), not a calibration of the whole recording per stride (a 10-minute
//! treadmill recording has ~500). Without an analysed cycle each cycle is calibrated alone.

use crate::context::Context;
use crate::dynamics::inverse::{Dynamics, DynamicsSettings};
use crate::kinematics::{KinematicsSettings, Motion};
use crate::model::ModelTables;
use crate::protocol::Protocol;
use crate::signal::cycles::GaitCycle;
use crate::signal::{Prepared, SignalSettings};
use crate::trial::{Side, Trial};
use serde::Serialize;
use std::sync::Arc;

/// Points of a normalised cycle (0, 1, …, 100 %).
pub(crate) const POINTS: usize = 101;

/// The joint tables that have per-cycle curves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TableKind {
    /// joint_angles (deg).
    JointAngles,
    /// joint_moments (N·m/kg).
    JointMoments,
    /// joint_powers (W/kg).
    JointPowers,
    /// activations of the first cost's muscles (fraction of maximum, 0–1): every cycle with
    /// kinetics, the leg of its foot.
    Activations,
}

impl TableKind {
    pub const ALL: [TableKind; 4] = [
        TableKind::JointAngles,
        TableKind::JointMoments,
        TableKind::JointPowers,
        TableKind::Activations,
    ];
    /// The joint tables (the segments model and the vendor's outputs have these only).
    pub const JOINTS: [TableKind; 3] = [TableKind::JointAngles, TableKind::JointMoments, TableKind::JointPowers];
    /// The table's file stem ("joint_angles").
    pub fn key(self) -> &'static str {
        match self {
            TableKind::JointAngles => "joint_angles",
            TableKind::JointMoments => "joint_moments",
            TableKind::JointPowers => "joint_powers",
            TableKind::Activations => "activations",
        }
    }
    /// Unit of every column.
    pub fn unit(self) -> &'static str {
        match self {
            TableKind::JointAngles => "deg",
            TableKind::JointMoments => "N·m/kg",
            TableKind::JointPowers => "W/kg",
            TableKind::Activations => "fraction of maximum",
        }
    }
    /// Kinetics (needs the foot on a plate).
    pub fn is_kinetic(self) -> bool {
        self != TableKind::JointAngles
    }
}

/// "r_knee" → "knee_r" (joint keys as the moment and power columns spell them).
pub fn joint_stem(key: &str) -> String {
    match key.split_once('_') {
        Some((s @ ("r" | "l"), rest)) => format!("{rest}_{s}"),
        _ => key.to_string(),
    }
}

/// The side a column belongs to: a `r`/`l` token in its name (`r_knee_flexion`,
/// `knee_l_sagittal`, `hip_r_power`); None for the pelvis, trunk and translations.
pub fn column_side(name: &str) -> Option<Side> {
    name.split('_').find_map(|t| match t {
        "r" => Some(Side::Right),
        "l" => Some(Side::Left),
        _ => None,
    })
}

/// The column without its side token: `r_knee_flexion` → `knee_flexion`.
pub(crate) fn column_variable(name: &str) -> String {
    name.split('_')
        .filter(|t| *t != "r" && *t != "l")
        .collect::<Vec<_>>()
        .join("_")
}

/// Per-frame joint series of a motion: (table, column names, values[column][frame]).
/// Moments and powers only with dynamics, NaN where `mask` calls them not physical. Column
/// names as in joint_angles.csv, joint_moments.csv and joint_powers.csv.
pub(crate) fn joint_series(
    m: &Motion,
    d: Option<&Dynamics>,
    mask: Option<&crate::dynamics::consistency::KineticsMask>,
) -> Vec<(TableKind, Vec<String>, Vec<Vec<f64>>)> {
    let masked = |n: usize, ji: usize, v: f64| mask.map_or(v, |k| k.value(n, ji, v));
    let mut out = Vec::new();
    // Angles: skip the pelvis translations (m, not deg).
    let (mut names, mut cols) = (Vec::new(), Vec::new());
    for (c, n) in m.dof_names.iter().enumerate() {
        if n.ends_with("_m") {
            continue;
        }
        names.push(n.clone());
        cols.push(m.coordinates.iter().map(|row| row[c]).collect());
    }
    for side in [Side::Right, Side::Left] {
        names.push(format!("{}_foot_progression", side.letter()));
        cols.push(foot_progression_deg(m, side));
    }
    out.push((TableKind::JointAngles, names, cols));
    let Some(d) = d else { return out };
    let t = &m.calibrated.model.tables;
    let kg = d.body_mass_kg;
    let (mut names, mut cols) = (Vec::new(), Vec::new());
    for (ji, j) in t.joints.iter().enumerate() {
        for (c, plane) in ["sagittal", "frontal", "transverse"].iter().enumerate() {
            names.push(format!("{}_{plane}", joint_stem(&j.key)));
            cols.push(
                d.frames
                    .iter()
                    .enumerate()
                    .map(|(n, f)| masked(n, ji, f.joints[ji].clinical[c] / kg))
                    .collect(),
            );
        }
    }
    out.push((TableKind::JointMoments, names, cols));
    let n = &t.named;
    let legs = [n.r_ankle, n.r_knee, n.r_hip, n.l_ankle, n.l_knee, n.l_hip];
    let names = legs
        .iter()
        .map(|&ji| format!("{}_power", joint_stem(&t.joints[ji].key)))
        .collect();
    let cols = legs
        .iter()
        .map(|&ji| {
            d.frames
                .iter()
                .enumerate()
                .map(|(n, f)| masked(n, ji, f.joints[ji].power_w / kg))
                .collect()
        })
        .collect();
    out.push((TableKind::JointPowers, names, cols));
    out
}

/// The foot progression angle per frame (deg, + internal, both sides): the angle about the
/// vertical from the direction of progression to the foot's long axis (its body X). The
/// direction of progression is the pelvis' horizontal travel over the motion's window, or
/// its mean heading when it travels less than 0.2 m (a treadmill): a walkway laid at an
/// angle to the lab's axes is measured along the walk, not along the nearest lab axis.
pub(crate) fn foot_progression_deg(m: &Motion, side: Side) -> Vec<f64> {
    let t = &m.calibrated.model.tables;
    let (Some(pelvis), foot) = (t.segment("pelvis"), t.named.foot(side)) else {
        return vec![f64::NAN; m.solutions.len()];
    };
    let flat = |v: crate::math::Vec3| crate::math::Vec3::new(v.x, 0.0, v.z);
    let travel = match (m.solutions.first(), m.solutions.last()) {
        (Some(a), Some(b)) => flat(b.q.poses[pelvis].r - a.q.poses[pelvis].r),
        _ => return Vec::new(),
    };
    let heading = if travel.norm() > 0.2 {
        travel
    } else {
        m.solutions
            .iter()
            .map(|s| flat(s.q.poses[pelvis].a.column(0).into_owned()))
            .sum::<crate::math::Vec3>()
    };
    let Some(d) = heading.try_normalize(1e-9) else {
        return vec![f64::NAN; m.solutions.len()];
    };
    // Right: internal = the toe turned toward the left (−Z) = a positive turn about +Y.
    let sign = if side == Side::Right { 1.0 } else { -1.0 };
    m.solutions
        .iter()
        .map(|s| {
            let f = flat(s.q.poses[foot].a.column(0).into_owned());
            let turn = d.cross(&f).y.atan2(d.dot(&f));
            sign * turn.to_degrees()
        })
        .collect()
}

/// Linear interpolation of `(times, values)` at the 101 points of `start..end`; NaN outside
/// the samples or next to a NaN sample.
pub fn normalise(times: &[f64], values: &[f64], start: f64, end: f64) -> Vec<f64> {
    (0..POINTS)
        .map(|k| {
            let t = start + (end - start) * k as f64 / (POINTS - 1) as f64;
            let i = times.partition_point(|&x| x < t);
            if i < times.len() && (times[i] - t).abs() < 1e-9 {
                return values[i];
            }
            // Up to half a sample beyond the first or last: that sample.
            let half = if times.len() > 1 {
                0.5 * (times[1] - times[0]).abs()
            } else {
                0.0
            };
            if i == 0 {
                return if times[0] - t <= half { values[0] } else { f64::NAN };
            }
            if i >= times.len() {
                return if t - times[times.len() - 1] <= half {
                    values[times.len() - 1]
                } else {
                    f64::NAN
                };
            }
            let (t0, t1) = (times[i - 1], times[i]);
            let w = (t - t0) / (t1 - t0);
            values[i - 1] * (1.0 - w) + values[i] * w
        })
        .collect()
}

/// One table of one cycle, normalised: `values[column]` has 101 points.
#[derive(Debug, Clone, PartialEq)]
pub struct NormTable {
    pub kind: TableKind,
    pub columns: Vec<String>,
    pub values: Vec<Vec<f64>>,
}

impl NormTable {
    /// A column's curve.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.columns
            .iter()
            .position(|c| c == name)
            .map(|i| self.values[i].as_slice())
    }
}

/// The outcome of one cycle.
#[derive(Debug, Clone)]
pub struct CycleRun {
    pub cycle: GaitCycle,
    /// Its curves: the cycle's side and the unsided columns; kinetic tables only when the
    /// foot was on a plate.
    pub tables: Vec<NormTable>,
    /// RMS marker error over the cycle (m).
    pub marker_rms_m: Option<f64>,
    /// Largest residual force at the base over the cycle (N), with dynamics.
    pub residual_force_max_n: Option<f64>,
    /// Why the cycle gave no curves.
    pub error: Option<String>,
    /// Why a cycle with kinetics has no muscle activations (None when it has them or has no
    /// kinetics).
    pub muscle_note: Option<String>,
}

impl CycleRun {
    /// A cycle found but not analysed, and why.
    pub fn not_run(cycle: &GaitCycle, reason: impl Into<String>) -> CycleRun {
        CycleRun {
            cycle: cycle.clone(),
            tables: Vec::new(),
            marker_rms_m: None,
            residual_force_max_n: None,
            error: Some(reason.into()),
            muscle_note: None,
        }
    }
    /// The table of one kind.
    pub fn table(&self, kind: TableKind) -> Option<&NormTable> {
        self.tables.iter().find(|t| t.kind == kind)
    }
}

/// What every cycle needs besides its frames.
pub struct CycleInputs<'a> {
    pub trial: &'a Trial,
    pub prepared: &'a Prepared,
    pub protocol: &'a Protocol,
    pub tables: Arc<ModelTables>,
    pub signal: &'a SignalSettings,
    pub kinematics: &'a KinematicsSettings,
    pub dynamics: &'a DynamicsSettings,
    /// The subject as the run uses it (no kinetics when its mass is unknown).
    pub subject: &'a crate::trial::Subject,
    /// The analysed cycle's motion and dynamics (its window is the cycle's, bracketed by
    /// frames): that cycle's curves come from them instead of a second run.
    pub primary: Option<(&'a Motion, Option<&'a Dynamics>)>,
    /// The trial's measurement (the markers the fit follows), with `primary`.
    pub measured: Option<&'a crate::protocol::Measured>,
    /// The muscles of a cycle with kinetics (the pipeline's muscle and optimization stages,
    /// given from above so this module stays below them): column names and values per
    /// column and frame, or why not.
    pub muscles: Option<&'a MuscleCurves<'a>>,
}

/// What [`CycleInputs::muscles`] computes for a cycle from its motion, dynamics and the
/// kinetics mask of its frames.
pub type MuscleCurves<'a> = dyn Fn(
        &GaitCycle,
        &Motion,
        &Dynamics,
        &crate::dynamics::consistency::KineticsMask,
    ) -> std::result::Result<(Vec<String>, Vec<Vec<f64>>), String>
    + Sync
    + 'a;

/// Analyse every cycle of `inputs.prepared.cycles`, on up to `ctx.threads` threads.
pub fn analyse(ctx: &Context, inputs: &CycleInputs) -> Vec<CycleRun> {
    let cycles = &inputs.prepared.cycles;
    let mut out: Vec<Option<CycleRun>> = vec![None; cycles.len()];
    let next = std::sync::atomic::AtomicUsize::new(0);
    let threads = ctx.threads.clamp(1, cycles.len().max(1));
    let quiet = ctx.quiet();
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        if i >= cycles.len() || ctx.cancelled() {
                            break;
                        }
                        let c = &cycles[i];
                        let run = match primary_of(inputs, c) {
                            Some((m, d)) => curves(c, m, d.filter(|_| c.kinetics), inputs),
                            None => one(&quiet, inputs, c),
                        };
                        mine.push((i, run));
                    }
                    mine
                })
            })
            .collect();
        for h in handles {
            if let Ok(mine) = h.join() {
                for (i, r) in mine {
                    out[i] = Some(r);
                }
            }
        }
    });
    out.into_iter()
        .zip(cycles)
        .map(|(r, c)| r.unwrap_or_else(|| CycleRun::not_run(c, "not analysed (cancelled or the analysis panicked)")))
        .collect()
}

/// The analysed cycle's motion when `cycle` is that cycle.
fn primary_of<'a>(inp: &CycleInputs<'a>, cycle: &GaitCycle) -> Option<(&'a Motion, Option<&'a Dynamics>)> {
    let c = inp.prepared.cycle.as_ref()?;
    let same = c.foot == cycle.foot && (c.start_s - cycle.start_s).abs() < 1e-9 && (c.end_s - cycle.end_s).abs() < 1e-9;
    inp.primary.filter(|_| same)
}

fn one(ctx: &Context, inp: &CycleInputs, cycle: &GaitCycle) -> CycleRun {
    let failed = |e: String| CycleRun::not_run(cycle, e);
    let p = inp.prepared;
    let frames = p.frames_bracketing(cycle.start_s, cycle.end_s);
    let motion = match (inp.primary, inp.measured) {
        (Some((primary, _)), Some(measured)) => {
            let window = crate::kinematics::Window {
                frames,
                rate_hz: p.rate_hz,
                cycle: (cycle.start_s, cycle.end_s),
            };
            let point = |name: &str, k: usize| -> Option<crate::math::Vec3> {
                measured.point(name).map(|v| v[k]).filter(crate::math::is_finite3)
            };
            let solve = crate::multibody::solve::SolveSettings {
                tol: inp.kinematics.tolerance,
                max_iterations: inp.kinematics.max_iterations,
                analyze: false,
            };
            crate::kinematics::solve_window(
                &crate::kinematics::Shared::of(primary),
                &window,
                &point,
                &solve,
                1,
                &mut |_, _| !ctx.cancelled(),
            )
            .map_err(|e| format!("kinematics: {e}"))
        }
        _ => calibrated_alone(ctx, inp, cycle, frames),
    };
    let motion = match motion {
        Ok(m) => m,
        Err(e) => return failed(e),
    };
    let dynamics = if let (true, Some(mass)) = (cycle.kinetics, inp.subject.mass_kg) {
        match crate::dynamics::inverse::stage(ctx, &motion, p, mass, inp.dynamics) {
            Ok(d) => d,
            Err(e) => return failed(format!("dynamics: {e}")),
        }
    } else {
        None
    };
    curves(cycle, &motion, dynamics.as_ref(), inp)
}

/// A cycle's motion from a measurement and calibration of its own.
fn calibrated_alone(ctx: &Context, inp: &CycleInputs, cycle: &GaitCycle, frames: Vec<usize>) -> Result<Motion, String> {
    let p = inp.prepared;
    let measure =
        crate::protocol::measurement::stage(ctx, inp.trial, p, inp.protocol, &inp.tables, inp.signal, &frames)
            .map_err(|e| format!("measurement: {e}"))?;
    let window = crate::kinematics::Window {
        frames,
        rate_hz: p.rate_hz,
        cycle: (cycle.start_s, cycle.end_s),
    };
    crate::kinematics::stage(
        ctx,
        inp.tables.clone(),
        inp.protocol,
        &measure,
        inp.subject,
        &window,
        // The rank and condition of Φ_q are reported for the analysed cycle only.
        &KinematicsSettings {
            analyze: false,
            ..*inp.kinematics
        },
    )
    .map_err(|e| format!("kinematics: {e}"))
}

/// A cycle's normalised curves from a motion over its window.
fn curves(cycle: &GaitCycle, motion: &Motion, dynamics: Option<&Dynamics>, inp: &CycleInputs) -> CycleRun {
    let prepared = inp.prepared;
    let keep = |name: &str| column_side(name).is_none_or(|s| s == cycle.foot);
    // The frames QA calls not physical (a marker jump, a leg off the plates) are gaps.
    let mask = dynamics.map(|d| crate::dynamics::consistency::mask_of(d, motion, prepared, &prepared.qa).0);
    let mut series = joint_series(motion, dynamics, mask.as_ref());
    let mut muscle_note = None;
    if let (Some(d), Some(muscles), Some(mask)) = (dynamics, inp.muscles, mask.as_ref()) {
        match muscles(cycle, motion, d, mask) {
            Ok((names, cols)) => series.push((TableKind::Activations, names, cols)),
            Err(why) => muscle_note = Some(why),
        }
    }
    let tables = series
        .into_iter()
        .map(|(kind, names, cols)| {
            let (columns, values): (Vec<String>, Vec<Vec<f64>>) = names
                .into_iter()
                .zip(cols)
                .filter(|(n, _)| keep(n))
                .map(|(n, v)| {
                    let curve = normalise(&motion.times, &v, cycle.start_s, cycle.end_s);
                    (n, curve)
                })
                .unzip();
            NormTable { kind, columns, values }
        })
        .collect();
    CycleRun {
        cycle: cycle.clone(),
        tables,
        marker_rms_m: motion.rms_marker_error_m(),
        residual_force_max_n: dynamics.map(|d| d.residual_max().0),
        error: None,
        muscle_note,
    }
}

/// Mean and sample SD per point of the given curves (NaN-aware; `n` counts the finite).
pub(crate) fn mean_sd(curves: &[&[f64]]) -> (Vec<f64>, Vec<f64>, Vec<usize>) {
    let mut mean = vec![f64::NAN; POINTS];
    let mut sd = vec![f64::NAN; POINTS];
    let mut count = vec![0; POINTS];
    for k in 0..POINTS {
        let v: Vec<f64> = curves
            .iter()
            .filter_map(|c| c.get(k).copied())
            .filter(|x| x.is_finite())
            .collect();
        count[k] = v.len();
        if v.is_empty() {
            continue;
        }
        let m = v.iter().sum::<f64>() / v.len() as f64;
        mean[k] = m;
        sd[k] = if v.len() > 1 {
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
        } else {
            0.0
        };
    }
    (mean, sd, count)
}

/// The curves of one table and side over a set of cycles: columns and, per cycle, its
/// curves (`values[column][point]`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SideCurves {
    pub columns: Vec<String>,
    /// (trial, cycle label, values[column][point]).
    pub cycles: Vec<(String, String, Vec<Vec<f64>>)>,
}

impl SideCurves {
    /// Mean, SD and count per column and point.
    pub fn mean_sd(&self) -> Vec<(Vec<f64>, Vec<f64>, Vec<usize>)> {
        (0..self.columns.len())
            .map(|c| {
                let curves: Vec<&[f64]> = self.cycles.iter().map(|(_, _, v)| v[c].as_slice()).collect();
                mean_sd(&curves)
            })
            .collect()
    }
    /// Add another set with the same columns (a column missing there is NaN).
    pub fn extend(&mut self, other: SideCurves) {
        if self.columns.is_empty() {
            self.columns = other.columns.clone();
        }
        for (trial, label, vals) in other.cycles {
            let v = self
                .columns
                .iter()
                .map(|c| {
                    other
                        .columns
                        .iter()
                        .position(|o| o == c)
                        .map_or_else(|| vec![f64::NAN; POINTS], |i| vals[i].clone())
                })
                .collect();
            self.cycles.push((trial, label, v));
        }
    }
}

/// A trial's curves of one table and side, from its cycle runs.
pub(crate) fn side_curves(trial: &str, runs: &[CycleRun], kind: TableKind, side: Side) -> SideCurves {
    let mut out = SideCurves::default();
    for c in runs.iter().filter(|c| c.cycle.foot == side) {
        if let Some(t) = c.table(kind) {
            out.extend(SideCurves {
                columns: t.columns.clone(),
                cycles: vec![(trial.to_string(), c.cycle.label(), t.values.clone())],
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_know_their_side() {
        assert_eq!(column_side("r_knee_flexion"), Some(Side::Right));
        assert_eq!(column_side("knee_l_sagittal"), Some(Side::Left));
        assert_eq!(column_side("hip_r_power"), Some(Side::Right));
        assert_eq!(column_side("pelvis_tilt"), None);
        assert_eq!(column_variable("l_knee_flexion"), "knee_flexion");
        assert_eq!(column_variable("knee_l_sagittal"), "knee_sagittal");
        assert_eq!(joint_stem("r_knee"), "knee_r");
    }

    #[test]
    fn normalising_a_line_gives_the_line() {
        let times: Vec<f64> = (0..50).map(|k| 0.3 + k as f64 / 40.0).collect();
        let values: Vec<f64> = times.iter().map(|t| 2.0 * t - 1.0).collect();
        let c = normalise(&times, &values, 0.5, 1.3);
        assert_eq!(c.len(), POINTS);
        for (k, v) in c.iter().enumerate() {
            let t = 0.5 + 0.8 * k as f64 / 100.0;
            assert!((v - (2.0 * t - 1.0)).abs() < 1e-12);
        }
        assert!(normalise(&times, &values, 0.0, 1.0)[0].is_nan());
        let (m, sd, n) = mean_sd(&[&[1.0; POINTS], &[3.0; POINTS]]);
        assert_eq!((m[50], n[50]), (2.0, 2));
        assert!((sd[50] - 2f64.sqrt()).abs() < 1e-12);
    }
}
