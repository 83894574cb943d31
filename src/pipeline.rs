//! The one pipeline API the CLI and the TUI use: [`Settings`] in, [`Results`] out, with
//! progress reported through a channel and a cancel flag checked between frames.

use crate::error::{Error, Result};
use crate::kinematics::{self, Motion};
use crate::model::ModelTables;
use crate::multibody::solve::SolveSettings;
use crate::protocol::{self, Measured, Protocol};
use crate::signal::{self, Prepared, SignalSettings};
use crate::trial::Trial;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::time::Instant;

/// Kinematic-analysis settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct KinematicsSettings {
    /// Newton–Raphson tolerance on ‖Φ‖∞ (m, rad). Default 1e-10.
    pub tolerance: f64,
    /// Newton–Raphson iteration limit. Default 25.
    pub max_iterations: usize,
    /// Rank and condition number of Φ_q at every frame (SVD). Default on.
    pub analyze: bool,
    /// Take the static trial's pose as the neutral posture of knees and ankles. Default on.
    pub static_alignment: bool,
    /// Correct each knee's flexion axis for varus–valgus cross-talk (DynaKAD). Default on.
    pub knee_axis_correction: bool,
}

impl Default for KinematicsSettings {
    fn default() -> Self {
        KinematicsSettings {
            tolerance: 1e-10,
            max_iterations: 25,
            analyze: true,
            static_alignment: true,
            knee_axis_correction: true,
        }
    }
}

/// Everything that controls a run (saved beside every result).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct Settings {
    pub signal: SignalSettings,
    pub kinematics: KinematicsSettings,
    pub dynamics: crate::dynamics::inverse::DynamicsSettings,
    pub muscles: crate::muscle::MuscleSettings,
    pub optimization: crate::optim::SoSettings,
}

impl Settings {
    /// Check ranges.
    pub fn validate(&self) -> Result<()> {
        self.signal.validate()?;
        self.muscles.validate()?;
        self.optimization.validate()?;
        if !(self.kinematics.tolerance > 0.0) {
            return Err(Error::setting("kinematics.tolerance", "must be > 0"));
        }
        Ok(())
    }
}

/// Pipeline stages, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    Signal,
    Kinematics,
    Dynamics,
    Muscles,
    Optimization,
}

impl Stage {
    /// Human name.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Signal => "filtering",
            Stage::Kinematics => "kinematics",
            Stage::Dynamics => "inverse dynamics",
            Stage::Muscles => "muscle geometry",
            Stage::Optimization => "static optimization",
        }
    }
}

/// A progress report.
#[derive(Debug, Clone)]
pub struct Progress {
    pub stage: Stage,
    pub done: usize,
    pub total: usize,
    pub message: String,
}

/// What a run produced.
#[derive(Debug, Clone)]
pub struct Results {
    pub settings: Settings,
    pub prepared: Prepared,
    pub protocol: Option<Protocol>,
    pub measured: Option<Measured>,
    pub motion: Option<Motion>,
    pub dynamics: Option<crate::dynamics::inverse::Dynamics>,
    /// Muscle set and per-frame geometry (lengths, Jacobians, moment arms).
    pub muscles: Option<crate::muscle::MuscleGeometry>,
    /// Static optimization, one result per cost run.
    pub optimization: Vec<crate::optim::SoResult>,
    pub timings_ms: BTreeMap<String, f64>,
    pub warnings: Vec<String>,
}

fn report(tx: Option<&Sender<Progress>>, stage: Stage, done: usize, total: usize, message: impl Into<String>) {
    if let Some(tx) = tx {
        let _ = tx.send(Progress {
            stage,
            done,
            total,
            message: message.into(),
        });
    }
}

/// Marker tracks by name for protocol evaluation.
pub fn tracks(prepared: &Prepared) -> protocol::Tracks<'_> {
    prepared
        .markers
        .iter()
        .map(|m| (m.name.as_str(), m.filtered.as_slice()))
        .collect()
}

/// Frames of the analysed cycle.
pub fn cycle_frames(prepared: &Prepared) -> Result<(Vec<usize>, (f64, f64))> {
    let c = prepared
        .cycle
        .as_ref()
        .ok_or_else(|| Error::Trial("no cycle to analyse (see `gaitlab check`)".into()))?;
    let a = (c.start_s * prepared.rate_hz).round() as usize;
    let b = ((c.end_s * prepared.rate_hz).round() as usize).min(prepared.frames.saturating_sub(1));
    Ok(((a..=b).collect(), (c.start_s, c.end_s)))
}

/// Run the pipeline up to the kinematics.
pub fn run(
    trial: &Trial,
    settings: &Settings,
    progress: Option<&Sender<Progress>>,
    cancel: &AtomicBool,
) -> Result<Results> {
    settings.validate()?;
    let mut timings = BTreeMap::new();
    let mut warnings = Vec::new();
    let tables = Arc::new(ModelTables::load()?);
    // Signal stage (the protocol's foot markers assign the plates).
    let t0 = Instant::now();
    report(progress, Stage::Signal, 0, 1, "filtering markers and forces");
    let protocol = match &trial.protocol {
        Some(name) => Some(Protocol::load(name, &tables)?),
        None => None,
    };
    let feet = foot_markers(trial, protocol.as_ref());
    let prepared = signal::prepare(trial, &settings.signal, feet)?;
    warnings.extend(prepared.warnings.iter().cloned());
    timings.insert("signal".into(), t0.elapsed().as_secs_f64() * 1e3);
    report(progress, Stage::Signal, 1, 1, "filtered");
    if cancel.load(Ordering::Relaxed) {
        return Err(Error::Cancelled);
    }
    let mut results = Results {
        settings: settings.clone(),
        prepared,
        protocol,
        measured: None,
        motion: None,
        dynamics: None,
        muscles: None,
        optimization: Vec::new(),
        timings_ms: timings,
        warnings,
    };
    let Some(proto) = results.protocol.clone() else {
        results
            .warnings
            .push("no marker protocol named in the manifest: only the signal stage was run".into());
        return Ok(results);
    };
    // Kinematics.
    let t1 = Instant::now();
    let mass = trial
        .subject
        .mass_kg
        .ok_or_else(|| Error::Trial("subject mass unknown: give [subject] mass_kg or --mass".into()))?;
    let (frames, cycle) = cycle_frames(&results.prepared)?;
    let mo = measure_trial(trial, &results.prepared, &proto, &tables, &settings.signal, &frames)?;
    results.warnings.extend(mo.warnings.iter().cloned());
    let measured = mo.measured;
    let neutral = if settings.kinematics.static_alignment {
        mo.static_measured.as_ref()
    } else {
        None
    };
    let opts = kinematics::CalibrateOptions {
        neutral,
        knee_axis_correction: settings.kinematics.knee_axis_correction,
        lengths: &mo.lengths,
        length_source: &mo.length_source,
        mass_kg: mass,
        height_m: trial.subject.height_m,
    };
    let calibrated = kinematics::calibrate(tables.clone(), &measured, &proto, &opts)?;
    for (knee, deg) in &calibrated.knee_axis_rotation_deg {
        if deg.abs() > 15.0 {
            results.warnings.push(format!(
                "{knee}: the thigh frame had to turn {deg:.0}° about its long axis to remove varus–valgus cross-talk; the knee markers or the thigh cluster are probably misplaced"
            ));
        }
    }
    let hist = kinematics::histories(&calibrated, results.prepared.rate_hz);
    let targets = kinematics::targets(&hist, &tables)?;
    let solve = SolveSettings {
        tol: settings.kinematics.tolerance,
        max_iterations: settings.kinematics.max_iterations,
        analyze: settings.kinematics.analyze,
    };
    let measured_point = |name: &str, k: usize| -> Option<crate::math::Vec3> {
        measured.point(name).map(|v| v[k]).filter(crate::math::is_finite3)
    };
    let mut prog = |done: usize, total: usize| {
        if done.is_multiple_of(10) {
            report(
                progress,
                Stage::Kinematics,
                done,
                total,
                "solving positions, velocities, accelerations",
            );
        }
        !cancel.load(Ordering::Relaxed)
    };
    let window = kinematics::Window {
        frames: frames.clone(),
        rate_hz: results.prepared.rate_hz,
        cycle,
    };
    let motion = kinematics::consistent(calibrated, &targets, &window, &measured_point, &solve, &mut prog)?;
    results
        .timings_ms
        .insert("kinematics".into(), t1.elapsed().as_secs_f64() * 1e3);
    report(
        progress,
        Stage::Kinematics,
        frames.len(),
        frames.len(),
        "kinematics consistent",
    );
    results.measured = Some(measured);
    // Inverse dynamics (needs ground reactions).
    if trial.plates.is_empty() {
        results.warnings.push("no force data: inverse dynamics skipped".into());
    } else {
        let t2 = Instant::now();
        let mut prog = |done: usize, total: usize| {
            if done.is_multiple_of(10) {
                report(
                    progress,
                    Stage::Dynamics,
                    done,
                    total,
                    "solving the equations of motion",
                );
            }
            !cancel.load(Ordering::Relaxed)
        };
        let d = crate::dynamics::inverse::solve(&motion, &results.prepared, mass, &settings.dynamics, &mut prog)?;
        results
            .timings_ms
            .insert("dynamics".into(), t2.elapsed().as_secs_f64() * 1e3);
        // Frames where the base must be held by ~body weight: a foot on the ground off the plates.
        let bw = mass * 9.81;
        let big: Vec<f64> = d
            .frames
            .iter()
            .zip(&motion.times)
            .filter(|(f, _)| f.residual_force.norm() > 0.5 * bw)
            .map(|(_, &t)| t)
            .collect();
        if let (Some(a), Some(b)) = (big.first(), big.last()) {
            results.warnings.push(format!(
                "{} frame(s) between {a:.3} and {b:.3} s have a base residual force above 50 % of body weight: a foot on the ground without force data (off the plates)?",
                big.len()
            ));
        }
        report(
            progress,
            Stage::Dynamics,
            motion.frames.len(),
            motion.frames.len(),
            "inverse dynamics done",
        );
        results.dynamics = Some(d);
    }
    results.motion = Some(motion);
    optimize(&mut results, settings, progress, cancel)?;
    Ok(results)
}

/// Muscle geometry and static optimization on finished kinematics and dynamics: what has
/// to be re-run when only muscle or optimization settings change.
pub fn optimize(
    results: &mut Results,
    settings: &Settings,
    progress: Option<&Sender<Progress>>,
    cancel: &AtomicBool,
) -> Result<()> {
    settings.validate()?;
    results.settings.muscles = settings.muscles;
    results.settings.optimization = settings.optimization;
    results.optimization.clear();
    results
        .warnings
        .retain(|w| !w.starts_with("muscles:") && !w.starts_with("static optimization"));
    let Some(motion) = results.motion.as_ref() else {
        return Ok(());
    };
    let t0 = Instant::now();
    report(progress, Stage::Muscles, 0, motion.frames.len(), "scaling muscles");
    let model = &motion.calibrated.model;
    let tables = crate::muscle::MuscleTables::load(&model.tables)?;
    let set = crate::muscle::scaling::scale(&tables, model, settings.muscles.standing_fibre_range)?;
    let adjusted: Vec<&str> = set
        .muscles
        .iter()
        .filter(|m| m.tendon_adjusted)
        .map(|m| m.key.as_str())
        .collect();
    if !adjusted.is_empty() {
        results.warnings.push(format!(
            "muscles: {} tendon length(s) adjusted so the standing fibre length lies in {:.2}–{:.2} L0 ({}); see report.json muscles.scaling",
            adjusted.len(),
            settings.muscles.standing_fibre_range.0,
            settings.muscles.standing_fibre_range.1,
            adjusted.join(", ")
        ));
    }
    let mut prog = |done: usize, total: usize| {
        if done.is_multiple_of(20) {
            report(progress, Stage::Muscles, done, total, "muscle paths and moment arms");
        }
        !cancel.load(Ordering::Relaxed)
    };
    let geo = crate::muscle::geometry::analyse(motion, set, &mut prog)?;
    results
        .timings_ms
        .insert("muscles".into(), t0.elapsed().as_secs_f64() * 1e3);
    if let Some(dynamics) = results.dynamics.as_ref() {
        for cost in settings.optimization.cost.costs() {
            let t1 = Instant::now();
            let mut prog = |done: usize, total: usize| {
                if done.is_multiple_of(10) {
                    report(
                        progress,
                        Stage::Optimization,
                        done,
                        total,
                        format!("{} frame by frame", cost.key().to_uppercase()),
                    );
                }
                !cancel.load(Ordering::Relaxed)
            };
            let so = crate::optim::static_opt::solve(
                &geo,
                motion,
                dynamics,
                cost,
                &settings.optimization,
                &settings.muscles,
                &mut prog,
            )?;
            results
                .timings_ms
                .insert(format!("optimization_{}", cost.key()), t1.elapsed().as_secs_f64() * 1e3);
            let (inf, fail) = (
                so.count(crate::optim::SoStatus::Infeasible),
                so.count(crate::optim::SoStatus::SolverFailure),
            );
            let res = so.count(crate::optim::SoStatus::SolvedWithReserves);
            if inf + fail > 0 {
                results.warnings.push(format!(
                    "static optimization ({}): {inf} infeasible and {fail} failed frame(s) of {}; see so_status_{}.csv",
                    cost.key(),
                    so.frames.len(),
                    cost.key()
                ));
            }
            if res > 0 {
                results.warnings.push(format!(
                    "static optimization ({}): {res} frame(s) needed reserve torques above {} N·m",
                    cost.key(),
                    settings.optimization.reserve_threshold_nm
                ));
            }
            report(progress, Stage::Optimization, so.frames.len(), so.frames.len(), "done");
            results.optimization.push(so);
        }
    } else if settings.optimization.cost != crate::optim::CostChoice::None {
        results
            .warnings
            .push("static optimization skipped: no inverse dynamics (no force data)".into());
    }
    results.muscles = Some(geo);
    Ok(())
}

/// The protocol applied to a trial: the dynamic measurement, the static one (if any),
/// the cluster calibration and the segment lengths used for scaling.
#[derive(Debug, Clone)]
pub struct MeasureOutput {
    pub measured: Measured,
    pub static_measured: Option<Measured>,
    pub calibration: protocol::Calibration,
    /// Per segment: (measured length, reference length).
    pub lengths: Vec<Option<(f64, f64)>>,
    pub length_source: String,
    pub warnings: Vec<String>,
}

/// Apply the protocol: calibrate clusters and measure segment lengths on the static trial
/// when there is one, then measure the dynamic trial.
pub fn measure_trial(
    trial: &Trial,
    prepared: &Prepared,
    proto: &Protocol,
    tables: &ModelTables,
    signal: &SignalSettings,
    frames: &[usize],
) -> Result<MeasureOutput> {
    let mut warnings = Vec::new();
    let mut static_measured = None;
    let mut calibration = protocol::Calibration::new();
    if let Some(st) = &trial.static_markers {
        let mut w = Vec::new();
        let sp = signal::prepare_markers(st, signal, &mut w)?;
        warnings.extend(w.into_iter().map(|x| format!("static: {x}")));
        let tr: protocol::Tracks = sp.iter().map(|m| (m.name.as_str(), m.filtered.as_slice())).collect();
        let sm = protocol::measure(proto, tables, &tr, st.frames, None)?;
        if !sm.missing_markers.is_empty() {
            warnings.push(format!(
                "static trial lacks markers the protocol needs: {}",
                sm.missing_markers.join(", ")
            ));
        }
        let (cal, w2) = protocol::calibrate_clusters(proto, &sm);
        warnings.extend(w2);
        calibration = cal;
        static_measured = Some(sm);
    } else if proto.uses_clusters() {
        warnings.push(format!("protocol {} rebuilds landmarks from clusters calibrated on a static trial, but the manifest names none ([markers] static)", proto.file.name));
    }
    let tr = tracks(prepared);
    let measured = protocol::measure(proto, tables, &tr, prepared.frames, Some(&calibration))?;
    warnings.extend(measured.warnings.iter().cloned());
    if !measured.missing_markers.is_empty() {
        warnings.push(format!(
            "markers the protocol needs but the trial lacks: {}",
            measured.missing_markers.join(", ")
        ));
    }
    // CAST check: a landmark rebuilt from its cluster against the same marker when the
    // walking trial has it too (a cluster or marker moved between the trials?).
    for (name, l) in &proto.file.landmarks {
        let (Some(_), Some(sdef)) = (&l.cluster, &l.static_def) else {
            continue;
        };
        let (Some(rebuilt), Some(direct)) = (measured.point(name), tr.get(sdef.as_str())) else {
            continue;
        };
        let d: Vec<f64> = rebuilt
            .iter()
            .zip(direct.iter())
            .map(|(a, b)| (a - b).norm())
            .filter(|x| x.is_finite())
            .collect();
        if !d.is_empty() {
            let mean = d.iter().sum::<f64>() / d.len() as f64;
            if mean > 0.01 {
                warnings.push(format!(
                    "{name}: rebuilt from its cluster it lies {:.0} mm from {sdef} measured in the walking trial (cluster or marker moved between the trials?)",
                    mean * 1e3
                ));
            }
        }
    }
    let (lengths, length_source) = match &static_measured {
        Some(sm) => {
            let all: Vec<usize> = (0..sm.frames).collect();
            (
                kinematics::measured_lengths(sm, proto, tables, &all),
                "static trial".to_string(),
            )
        }
        None => (
            kinematics::measured_lengths(&measured, proto, tables, frames),
            "dynamic trial (mean over the cycle)".to_string(),
        ),
    };
    Ok(MeasureOutput {
        measured,
        static_measured,
        calibration,
        lengths,
        length_source,
        warnings,
    })
}

/// Indices of the protocol's foot markers in the trial: [right, left].
pub fn foot_markers(trial: &Trial, protocol: Option<&Protocol>) -> Option<[Vec<usize>; 2]> {
    let p = protocol?;
    let f = p.file.feet.as_ref()?;
    let idx = |names: &Vec<String>| -> Vec<usize> {
        names
            .iter()
            .filter_map(|n| {
                std::iter::once(n.clone())
                    .chain(p_aliases(Some(p), n))
                    .find_map(|c| trial.markers.index(&c))
            })
            .collect()
    };
    Some([idx(&f.right), idx(&f.left)])
}

fn p_aliases(p: Option<&Protocol>, name: &str) -> Vec<String> {
    p.and_then(|p| p.file.aliases.get(name).cloned()).unwrap_or_default()
}
