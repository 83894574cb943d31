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
}

impl Default for KinematicsSettings {
    fn default() -> Self {
        KinematicsSettings {
            tolerance: 1e-10,
            max_iterations: 25,
            analyze: true,
        }
    }
}

/// Everything that controls a run (saved beside every result).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct Settings {
    pub signal: SignalSettings,
    pub kinematics: KinematicsSettings,
}

impl Settings {
    /// Check ranges.
    pub fn validate(&self) -> Result<()> {
        self.signal.validate()?;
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
}

impl Stage {
    /// Human name.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Signal => "filtering",
            Stage::Kinematics => "kinematics",
            Stage::Dynamics => "inverse dynamics",
            Stage::Muscles => "muscles",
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
    let feet = protocol.as_ref().and_then(|p| p.file.feet.as_ref()).map(|f| {
        let idx = |names: &Vec<String>| -> Vec<usize> {
            names
                .iter()
                .filter_map(|n| {
                    let cands = std::iter::once(n.clone()).chain(p_aliases(protocol.as_ref(), n));
                    cands.into_iter().find_map(|c| trial.markers.index(&c))
                })
                .collect()
        };
        [idx(&f.right), idx(&f.left)]
    });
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
    let tr = tracks(&results.prepared);
    let measured = protocol::measure(&proto, &tables, &tr, results.prepared.frames, None)?;
    results.warnings.extend(measured.warnings.iter().cloned());
    if !measured.missing_markers.is_empty() {
        results.warnings.push(format!(
            "markers the protocol needs but the trial lacks: {}",
            measured.missing_markers.join(", ")
        ));
    }
    let lengths = kinematics::measured_lengths(&measured, &proto, &tables, &frames);
    let calibrated = kinematics::calibrate(
        tables.clone(),
        &measured,
        &lengths,
        "dynamic trial (mean over the cycle)",
        mass,
        trial.subject.height_m,
        &proto,
    )?;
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
    let window = kinematics::Window { frames: frames.clone(), rate_hz: results.prepared.rate_hz, cycle };
    let motion = kinematics::consistent(calibrated, &targets, &window,
        &measured_point,
        &solve,
        &mut prog,
    )?;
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
    results.motion = Some(motion);
    Ok(results)
}

fn p_aliases(p: Option<&Protocol>, name: &str) -> Vec<String> {
    p.and_then(|p| p.file.aliases.get(name).cloned()).unwrap_or_default()
}
