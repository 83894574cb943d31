//! The one pipeline API the CLI, the TUI, `check` and the benchmarks use: [`Settings`] in,
//! [`Results`] out. [`run_in`] is the stage chain
//!
//! `signal::stage → protocol::measurement::stage → kinematics::stage → dynamics::inverse::stage
//!  → muscle::stage::stage → optim::stage::stage`,
//!
//! each stage a function of its inputs and settings, with one [`Context`] carrying progress
//! and cancellation. [`optimize_in`] re-runs the last two on finished results, reusing the
//! muscle geometry (it depends only on the motion).

use crate::error::{Error, Result};
use crate::kinematics::{self, Motion};
use crate::model::ModelTables;
use crate::protocol::{self, Measured, Protocol};
use crate::signal::{self, Prepared};
use crate::trial::Trial;
use crate::warning::{Code, Warning};
use std::collections::BTreeMap;

use std::sync::atomic::AtomicBool;
use std::sync::mpsc::Sender;
use std::time::Instant;

pub use crate::context::{Context, Progress, Stage, Warnings};
pub use crate::kinematics::KinematicsSettings;

pub use crate::settings::{Settings, Upstream};
pub use preflight::{Preflight, Reach};

mod preflight;

/// The effective settings of `trial`: the defaults, its manifest's layer, then `layers`
/// (a settings file, flags, TUI edits) in order — with where each value came from.
pub fn settings_for(trial: &Trial, layers: &[crate::settings::Layer]) -> Result<crate::settings::Effective> {
    let mut all = vec![trial.settings.clone()];
    all.extend(layers.iter().cloned());
    crate::settings::Layers::new(all).resolve()
}

/// `settings` against what `trial` holds: the cut-offs below the Nyquist frequencies of its
/// markers and plates, the EMG band below its EMG's.
pub fn validate_for(trial: &Trial, settings: &Settings) -> Result<()> {
    let plates = trial.plates.iter().map(|p| p.rate_hz).fold(f64::INFINITY, f64::min);
    // No markers (an analog-only recording): no marker cut-off to check against its rate.
    let marker_rate = (!trial.markers.markers.is_empty()).then_some(trial.markers.rate_hz);
    settings
        .signal
        .validate_rates(marker_rate, plates.is_finite().then_some(plates))?;
    if let Some(e) = &trial.emg {
        let rate = e.channels.iter().map(|c| c.rate_hz).fold(f64::INFINITY, f64::min);
        if rate.is_finite() && !(settings.emg.lowpass_hz < rate / 2.0) {
            return Err(Error::setting(
                "emg.lowpass_hz",
                format!(
                    "{} Hz: expected a band edge below the Nyquist frequency {} Hz of the EMG at {rate} Hz ({})",
                    settings.emg.lowpass_hz,
                    rate / 2.0,
                    e.path.display()
                ),
            ));
        }
    }
    Ok(())
}

impl Settings {
    /// The defaults with a trial's manifest settings applied (see [`settings_for`]).
    pub fn for_trial(t: &Trial) -> Result<Settings> {
        Ok(settings_for(t, &[])?.settings)
    }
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
    /// The process' peak resident memory after each stage (MB; Linux, else empty): what a
    /// long recording costs (report.json `memory_peak_mb`).
    pub memory_peak_mb: BTreeMap<String, f64>,
    pub warnings: Vec<Warning>,
    /// Plug-in Gait on independent segments (`kinematics.model` both or segments, where the
    /// protocol defines the leg segments from markers).
    pub segments: Option<crate::segments::SegmentResults>,
    /// The vendor's own angles, moments and powers stored in the trial (C3D model outputs),
    /// in gaitlab's conventions at the analysed frames.
    pub vendor: Vec<crate::vendor::VendorSeries>,
    /// How gaitlab agrees with them.
    pub vendor_agreement: Vec<crate::vendor::Agreement>,
    /// gaitlab's hip, knee and ankle centres against the ones the capture software stored.
    pub vendor_joint_centres: Vec<crate::vendor::JointCentreAgreement>,
    /// Subject measurements not given and measured on the static trial.
    pub subject_measured: Vec<crate::protocol::measurement::SubjectMeasurement>,
    /// Capture QA findings: the signal stage's, the body mass against the plates, and the
    /// base residuals against OpenSim's dynamic-consistency thresholds.
    pub qa: Vec<crate::signal::qa::Finding>,
    /// Frames and joints whose kinetics QA calls not physical (a marker jump, a leg in
    /// stance off the plates): written as empty cells and drawn as gaps.
    pub kinetics_mask: crate::dynamics::consistency::KineticsMask,
    /// EMG envelopes at the analysed frames and their agreement with the activations.
    pub emg: Option<crate::emg::EmgResults>,
    /// Every complete cycle of each foot on its own, time-normalised (kinematics always,
    /// kinetics where the foot is on a plate). The analysed cycle above is one of them.
    pub cycles: Vec<crate::cycles::CycleRun>,
    /// The subject as the run used it: the trial's values with what was estimated, each
    /// value's source in `sources`.
    pub subject: crate::trial::Subject,
    /// What the trial could give, decided before the stages that cost.
    pub preflight: Preflight,
}

impl Results {
    /// Record a stage's time and the peak memory so far.
    fn timed(&mut self, stage: &str, ms: f64) {
        timed(&mut self.timings_ms, &mut self.memory_peak_mb, stage, ms);
    }
    /// The warnings' messages (report.json `warnings`).
    pub fn warning_messages(&self) -> Vec<String> {
        crate::warning::messages(&self.warnings)
    }
    /// Only a stance (not a full stride) is analysed.
    pub fn stance_only(&self) -> bool {
        self.prepared.cycle.as_ref().is_some_and(|c| c.is_stance())
    }
}

/// Frames of the analysed cycle (see [`Prepared::cycle_frames`]).
pub fn cycle_frames(prepared: &Prepared) -> Result<(Vec<usize>, (f64, f64))> {
    prepared.cycle_frames()
}

fn timed(timings: &mut BTreeMap<String, f64>, memory: &mut BTreeMap<String, f64>, stage: &str, ms: f64) {
    timings.insert(stage.to_string(), ms);
    if let Some(mb) = crate::io::peak_memory_mb() {
        memory.insert(stage.to_string(), mb);
    }
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Run the whole chain (see [`run_in`]) reporting to `progress`, watching `cancel`.
pub fn run(
    trial: &Trial,
    settings: &Settings,
    progress: Option<&Sender<Progress>>,
    cancel: &AtomicBool,
) -> Result<Results> {
    run_in(&Context::new(progress, cancel), trial, settings)
}

/// The stage chain, as far as the trial allows (see [`preflight`]): a trial that cannot give
/// kinematics (no protocol fits, no cycle, a static) is refused with the preflight's reason,
/// without force data (or a mass) it stops after the kinematics. Every stage reports its
/// warnings through the context; they are the results' `warnings`, in order.
pub fn run_in(ctx: &Context, trial: &Trial, settings: &Settings) -> Result<Results> {
    settings.validate()?;
    let sink = Warnings::new();
    let ctx = ctx.with_warnings(&sink);
    let tables = ModelTables::of(ctx.data)?;
    let ready = preflight::run(&ctx, trial, settings, &tables)?;
    if let Some(why) = &ready.preflight.kinematics.why_not {
        return Err(Error::Trial(format!("{}: cannot be analysed: {why}", trial.name)));
    }
    if ctx.cancelled() {
        return Err(Error::Cancelled);
    }
    let (mut results, measure) = results_of(trial, settings, ready);
    if let Some(measure) = measure {
        motion_part(&ctx, trial, settings, &tables, &mut results, measure)?;
    }
    results.warnings = sink.take();
    let duration = results.prepared.frames as f64 / results.prepared.rate_hz.max(1.0);
    results
        .qa
        .extend(signal::qa::assumed_findings(&results.subject, duration));
    if ctx.cancelled() {
        return Err(Error::Cancelled);
    }
    if settings.optimization.emg_tracking() && trial.emg.is_some() {
        // The EMG-informed solve reads the envelopes, which need the muscles: the geometry
        // first (no cost), the EMG, then the solve (reusing the geometry).
        let mut geometry_only = settings.clone();
        geometry_only.optimization.cost = crate::optim::CostChoice::None;
        optimize_in(&ctx, &mut results, &geometry_only)?;
        emg_stage(trial, &mut results, settings);
        optimize_in(&ctx, &mut results, settings)?;
    } else {
        optimize_in(&ctx, &mut results, settings)?;
        emg_stage(trial, &mut results, settings);
    }
    // After the optimization, so that the analysed stride's muscles are its run's.
    let t = Instant::now();
    results.cycles = cycles_of(&ctx, trial, &tables, &results, settings);
    results.timed("cycles", ms_since(t));
    results.warnings.extend(sink.take());
    Ok(results)
}

/// Every cycle of the trial (see [`crate::cycles::analyse`]), each with kinetics also with
/// its leg's muscles ([`stride_activations`]; the analysed stride's from its own run when that
/// run solved the same problem, [`analysed_stride_activations`]).
fn cycles_of(
    ctx: &Context,
    trial: &Trial,
    tables: &std::sync::Arc<ModelTables>,
    results: &Results,
    settings: &Settings,
) -> Vec<crate::cycles::CycleRun> {
    let analysed = analysed_stride_activations(results, settings);
    let stride_muscles = |c: &crate::signal::cycles::GaitCycle,
                          m: &Motion,
                          d: &crate::dynamics::inverse::Dynamics,
                          mask: &crate::dynamics::consistency::KineticsMask| {
        // The analysed stride's cycle is given the run's own motion (`CycleInputs::primary`).
        match analysed.as_ref() {
            Some(cols) if results.motion.as_ref().is_some_and(|own| std::ptr::eq(own, m)) => Ok(cols.clone()),
            _ => stride_activations(c, (m, d, mask), settings),
        }
    };
    match (results.protocol.as_ref(), results.motion.as_ref()) {
        (Some(proto), Some(m)) => crate::cycles::analyse(
            ctx,
            &crate::cycles::CycleInputs {
                trial,
                prepared: &results.prepared,
                protocol: proto,
                tables: tables.clone(),
                signal: &settings.signal,
                kinematics: &settings.kinematics,
                dynamics: &settings.dynamics,
                subject: &results.subject,
                primary: Some((m, results.dynamics.as_ref())),
                measured: results.measured.as_ref(),
                muscles: Some(&stride_muscles),
            },
        ),
        _ => Vec::new(),
    }
}

/// Re-run on finished results what changed muscle, optimization or EMG settings make stale:
/// the muscles and optimization (the geometry reused when its paths are unchanged; not for an
/// EMG edit alone), the EMG when its settings changed (and the EMG-informed solve after it),
/// and every stride's muscles (the cycles again) when the muscle or optimization settings
/// changed.
pub fn reoptimize_in(ctx: &Context, trial: &Trial, results: &mut Results, settings: &Settings) -> Result<()> {
    let emg_changed = results.settings.emg != settings.emg;
    let strides_stale =
        results.settings.muscles != settings.muscles || results.settings.optimization != settings.optimization;
    // An EMG edit alone re-scores the solutions it has (a whole-cycle solve with compliant
    // tendons takes seconds); only the EMG-informed mode, which tracks the EMG, re-solves.
    if strides_stale || !emg_changed {
        optimize_in(ctx, results, settings)?;
    }
    if emg_changed {
        emg_stage(trial, results, settings);
        if settings.optimization.emg_tracking() {
            optimize_in(ctx, results, settings)?;
        }
    }
    if strides_stale && !results.cycles.is_empty() {
        let t = Instant::now();
        let tables = ModelTables::of(ctx.data)?;
        results.cycles = cycles_of(&ctx.quiet(), trial, &tables, results, settings);
        results.timed("cycles", ms_since(t));
    }
    Ok(())
}

/// An analog-only recording (no markers): nothing to analyse, but its EMG over the whole
/// record for the EMG view (the TUI shows it; `run` refuses the trial, saying why). The
/// envelopes are sampled at 100 Hz; the channels map to the right leg's muscles by name.
pub fn analog_only_in(ctx: &Context, trial: &Trial, settings: &Settings) -> Result<Results> {
    settings.validate()?;
    let sink = Warnings::new();
    let ctx = &ctx.with_warnings(&sink);
    let tables = ModelTables::of(ctx.data)?;
    let ready = preflight::run(ctx, trial, settings, &tables)?;
    let (mut results, _) = results_of(trial, settings, ready);
    let Some(rec) = &trial.emg else {
        return Err(Error::Trial(format!(
            "{}, and no analog channel in volts to show",
            crate::trial::no_markers_message(trial)
        )));
    };
    let covered_s = rec
        .channels
        .iter()
        .map(|c| c.values_v.len().saturating_sub(1) as f64 / c.rate_hz)
        .fold(f64::INFINITY, f64::min);
    const DISPLAY_HZ: f64 = 100.0;
    let n = if covered_s.is_finite() {
        (covered_s * DISPLAY_HZ).floor() as usize + 1
    } else {
        0
    };
    let times: Vec<f64> = (0..n).map(|k| rec.start_time_s + k as f64 / DISPLAY_HZ).collect();
    let keys: Vec<String> = crate::muscle::MuscleTables::load(&tables)?
        .muscles
        .iter()
        .map(|m| m.key.clone())
        .collect();
    let e = crate::emg::envelopes(&tables.files, rec, &times, &keys, &settings.emg)?;
    results.settings.emg = settings.emg;
    results.emg = Some(e);
    results.warnings = sink.take();
    Ok(results)
}

/// What `trial` can give with `settings` (see [`Preflight`]): the signal stage and the
/// protocol's measurement, nothing that costs more. `check` prints it; [`run_in`] follows it.
pub fn preflight_in(ctx: &Context, trial: &Trial, settings: &Settings) -> Result<Preflight> {
    settings.validate()?;
    let tables = ModelTables::of(ctx.data)?;
    Ok(preflight::run(ctx, trial, settings, &tables)?.preflight)
}

/// The preflight with what it computed (the signal stage, the protocol's measurement), for
/// `check`, which reports on them without running further.
pub(crate) fn ready_in(
    ctx: &Context,
    trial: &Trial,
    settings: &Settings,
    tables: &std::sync::Arc<ModelTables>,
) -> Result<preflight::Ready> {
    preflight::run(ctx, trial, settings, tables)
}

/// The results as far as the preflight took them, and the measurement the kinematics start from.
fn results_of(
    trial: &Trial,
    settings: &Settings,
    ready: preflight::Ready,
) -> (Results, Option<protocol::measurement::MeasureOutput>) {
    let mut timings = BTreeMap::new();
    timings.insert("signal".to_string(), ready.signal_ms);
    // QA compares the mass given against the plates (an estimate from them would agree by construction).
    let qa = signal::qa::findings(&ready.prepared, trial.subject.mass_kg);
    let results = Results {
        settings: settings.clone(),
        prepared: ready.prepared,
        protocol: ready.protocol,
        measured: None,
        motion: None,
        dynamics: None,
        muscles: None,
        optimization: Vec::new(),
        segments: None,
        timings_ms: timings,
        memory_peak_mb: BTreeMap::new(),
        warnings: Vec::new(),
        vendor: Vec::new(),
        vendor_agreement: Vec::new(),
        vendor_joint_centres: Vec::new(),
        subject_measured: Vec::new(),
        qa,
        kinetics_mask: Default::default(),
        emg: None,
        cycles: Vec::new(),
        subject: ready.subject,
        preflight: ready.preflight,
    };
    let mut results = results;
    results.timed("signal", ready.signal_ms);
    results.timed("measurement", ready.measure_ms);
    (results, ready.measure)
}

/// The subject as the run uses it: the trial's values, the mass estimated from the plates
/// when no source gives it (the walk's stance impulse over its strides; a static trial on a
/// plate was read when the trial opened), each assumption said.
pub fn subject_for(ctx: &Context, trial: &Trial, prepared: &Prepared) -> crate::trial::Subject {
    use crate::trial::subject::{Key, SubjectSource};
    let mut s = trial.subject.clone();
    if s.mass_kg.is_none()
        && let Some((kg, n)) = signal::qa::mass_from_plates(prepared)
        && Key::MassKg.valid(kg).is_ok()
    {
        let source = SubjectSource::Estimated("plates_walking_impulse".into());
        let how = format!("the plates' vertical impulse over {n} stance(s): 2·∫Fy dt / (g · stride time)");
        ctx.warn(Warning::new(
            Stage::Signal,
            Code::SubjectAssumed,
            crate::trial::subject::assumed_message(Key::MassKg, kg, &source, &how),
        ));
        s.mass_kg = Some(kg);
        s.source = source.to_string();
        s.sources.insert(Key::MassKg.name(), source);
    }
    s
}

/// Kinematics and inverse dynamics of the analysed cycle from the preflight's measurement
/// (the multibody model, the independent segments or both, as `kinematics.model` says),
/// and the comparison with the vendor's own outputs and joint centres.
fn motion_part(
    ctx: &Context,
    trial: &Trial,
    settings: &Settings,
    tables: &std::sync::Arc<ModelTables>,
    results: &mut Results,
    measure: protocol::measurement::MeasureOutput,
) -> Result<()> {
    let Some(proto) = results.protocol.as_ref() else {
        return Ok(());
    };
    let t1 = Instant::now();
    let (frames, cycle) = results.prepared.cycle_frames()?;
    let motion = if settings.kinematics.model.multibody() {
        let window = kinematics::Window {
            frames: frames.clone(),
            rate_hz: results.prepared.rate_hz,
            cycle,
        };
        let m = kinematics::stage(
            ctx,
            tables.clone(),
            proto,
            &measure,
            &results.subject,
            &window,
            &settings.kinematics,
        )?;
        results.timed("kinematics", ms_since(t1));
        Some(m)
    } else {
        None
    };
    let segment_inputs = measure_raw_inputs(&measure);
    results.measured = Some(measure.measured);
    results.subject_measured = measure.subject_measured;
    let t2 = Instant::now();
    let dynamics = match (&motion, results.preflight.kinetics.can, results.subject.mass_kg) {
        (Some(motion), true, Some(mass)) => {
            crate::dynamics::inverse::stage(ctx, motion, &results.prepared, mass, &settings.dynamics)?
        }
        // The capture is still checked and its kinematics shown; kinetics need the mass and plates.
        _ => {
            if let Some(why) = &results.preflight.kinetics.why_not {
                ctx.warn(Warning::new(
                    Stage::Dynamics,
                    Code::DynamicsSkipped,
                    format!("no kinetics: {why} — kinematics and QA only"),
                ));
            }
            None
        }
    };
    results.kinetics_mask = Default::default();
    results.qa.retain(|f| {
        !matches!(
            f.kind,
            signal::qa::FindingKind::ResidualForce | signal::qa::FindingKind::ResidualMoment
        )
    });
    if let (Some(d), Some(motion)) = (&dynamics, &motion) {
        results.timed("dynamics", ms_since(t2));
        ctx.warn_all(kinetics_at_jumps(&results.qa, motion, results.prepared.rate_hz));
        let (mask, findings) = crate::dynamics::consistency::assess(d, motion, &results.prepared, &results.qa);
        results.kinetics_mask = mask;
        results.qa.extend(findings);
    }
    let t3 = Instant::now();
    results.segments = segments_part(ctx, trial, settings, tables, results, &segment_inputs, (&frames, cycle))?;
    results.timed("segments", ms_since(t3));
    vendor_part(ctx, trial, motion.as_ref(), dynamics.as_ref(), tables, &frames, results);
    results.dynamics = dynamics;
    results.motion = motion;
    Ok(())
}

/// What the segments model needs of the protocol stage beyond the dynamic measurement.
struct MeasureInputs {
    calibration: protocol::Calibration,
    subject: crate::trial::Anthropometry,
}

fn measure_raw_inputs(m: &protocol::measurement::MeasureOutput) -> MeasureInputs {
    MeasureInputs {
        calibration: m.calibration.clone(),
        subject: m.subject,
    }
}

/// Plug-in Gait on independent segments over the analysed `frames`, on the markers the
/// settings choose (as recorded, re-measured, or the filtered measurement).
fn segments_part(
    ctx: &Context,
    trial: &Trial,
    settings: &Settings,
    tables: &std::sync::Arc<ModelTables>,
    results: &Results,
    inputs: &MeasureInputs,
    (frames, cycle): (&[usize], (f64, f64)),
) -> Result<Option<crate::segments::SegmentResults>> {
    let (Some(proto), Some(filtered)) = (results.protocol.as_ref(), results.measured.as_ref()) else {
        return Ok(None);
    };
    if !settings.kinematics.model.segments() {
        return Ok(None);
    }
    let markers = crate::segments::markers_for(settings.kinematics.segment_markers, !trial.markers.outputs.is_empty());
    let (raw, unfiltered);
    let mut feet = &results.prepared.feet;
    let measured = match markers {
        crate::settings::SegmentMarkers::Raw => {
            let tracks: protocol::Tracks = results
                .prepared
                .markers
                .iter()
                .map(|m| (m.name.as_str(), m.raw.as_slice()))
                .collect();
            raw = protocol::measure(
                proto,
                tables,
                &tracks,
                results.prepared.frames,
                Some(&inputs.calibration),
                &inputs.subject,
            )?;
            // The plates unfiltered too: Vicon's kinetics are the recorded wrench's.
            unfiltered = signal::unfiltered_foot_loads(trial, &results.prepared);
            feet = &unfiltered;
            &raw
        }
        _ => filtered,
    };
    crate::segments::stage(
        ctx,
        settings.kinematics.model,
        &crate::segments::SegmentInputs {
            protocol: proto,
            tables,
            measured,
            markers,
            subject: &inputs.subject,
            frames,
            cycle,
            prepared: &results.prepared,
            feet,
            mass_kg: results.subject.mass_kg,
            kinetics: results.preflight.kinetics.can,
            cycles: &results.prepared.cycles,
            vendor_points: &trial.markers.virtual_points,
            constants: settings.kinematics.segment_constants,
        },
    )
}

/// The vendor's own outputs and joint centres stored in the capture, against gaitlab's.
fn vendor_part(
    ctx: &Context,
    trial: &Trial,
    motion: Option<&Motion>,
    dynamics: Option<&crate::dynamics::inverse::Dynamics>,
    tables: &ModelTables,
    frames: &[usize],
    results: &mut Results,
) {
    let suffixes = results
        .protocol
        .as_ref()
        .map(|p| p.file.vendor_output_suffixes.clone())
        .unwrap_or_default();
    match crate::vendor::series(trial, tables, frames, &suffixes) {
        Ok(v) => {
            results.vendor_agreement =
                motion.map_or_else(Vec::new, |m| crate::vendor::compare(&v, m, dynamics, &results.prepared));
            if let Some(seg) = &results.segments {
                results
                    .vendor_agreement
                    .extend(crate::segments::vendor::compare(&v, seg, tables, &results.prepared));
            }
            results.vendor = v;
        }
        Err(e) => ctx.warn(Warning::new(
            Stage::Dynamics,
            Code::VendorMapping,
            format!("vendor outputs: {e}"),
        )),
    }
    let Some(motion) = motion else { return };
    results.vendor_joint_centres = crate::vendor::joint_centres(trial, motion);
    for a in results
        .vendor_joint_centres
        .iter()
        .filter(|a| a.mean_mm > VENDOR_CENTRE_MM)
    {
        ctx.warn(Warning::new(
            Stage::Kinematics,
            Code::VendorJointCentre,
            format!(
                "{}: gaitlab's centre lies {:.0} mm (mean; max {:.0}) from the capture software's {} over {} frames — a subject measurement, the marker placement (a wand off the plane the protocol assumes) or the protocol differs",
                a.joint, a.mean_mm, a.max_mm, a.vendor_point, a.frames
            ),
        ));
    }
}

/// The signal stage alone (filtered markers, plates, contacts, events, cycles, foot loads)
/// with the trial's protocol assigning the plates to the feet: what the OpenSim export
/// reads.
pub fn prepare_in(ctx: &Context, trial: &Trial, settings: &Settings) -> Result<Prepared> {
    settings.validate()?;
    let tables = ModelTables::of(ctx.data)?;
    let protocol = match &trial.protocol {
        Some(name) => Some(Protocol::load(name, &tables)?),
        None => None,
    };
    prepare_with(ctx, trial, settings, protocol.as_ref())
}

fn prepare_with(ctx: &Context, trial: &Trial, settings: &Settings, protocol: Option<&Protocol>) -> Result<Prepared> {
    // The protocol's foot markers assign the plates.
    let feet = protocol::measurement::foot_markers(trial, protocol);
    let groups = crate::protocol::measurement::segment_groups(trial, protocol);
    signal::stage_with_groups(ctx, trial, &settings.signal, &settings.cycle, feet, &groups)
}

/// EMG: envelopes at the analysed frames and their agreement with every cost's activations
/// (nothing without EMG). Run by [`run_in`], and again after [`optimize_in`] when only the EMG
/// settings changed; the agreement alone follows every optimization.
pub fn emg_stage(trial: &Trial, results: &mut Results, settings: &Settings) {
    results.settings.emg = settings.emg;
    results.emg = None;
    results
        .warnings
        .retain(|w| !matches!(w.code, Code::EmgRefused | Code::EmgNoMvc));
    let (Some(rec), Some(m), Some(geo)) = (&trial.emg, results.motion.as_ref(), results.muscles.as_ref()) else {
        return;
    };
    let keys: Vec<String> = geo.set.muscles.iter().map(|m| m.key.clone()).collect();
    match crate::emg::envelopes(&m.calibrated.model.tables.files, rec, &m.times, &keys, &settings.emg) {
        Ok(e) => {
            if !e.no_mvc.is_empty() {
                results.warnings.push(Warning::new(
                    Stage::Optimization,
                    Code::EmgNoMvc,
                    format!(
                        "EMG channels {} are not in the MVC trial(s): normalised to their peak over the cycle",
                        e.no_mvc.join(", ")
                    ),
                ));
            }
            // A bare C3D's voltage channels count as EMG only when some map to muscles.
            if rec.declared || !e.channels.is_empty() || !e.other_side.is_empty() {
                results.emg = Some(e)
            }
        }
        Err(e) => results.warnings.push(Warning::new(
            Stage::Optimization,
            Code::EmgRefused,
            format!("EMG refused: {e}"),
        )),
    }
    emg_agreement(results);
}

/// Re-run the muscle and optimization stages (see [`optimize_in`]).
pub fn optimize(
    results: &mut Results,
    settings: &Settings,
    progress: Option<&Sender<Progress>>,
    cancel: &AtomicBool,
) -> Result<()> {
    optimize_in(&Context::new(progress, cancel), results, settings)
}

/// Muscle scaling and static optimization on finished kinematics and dynamics: what has
/// to be re-run when only muscle or optimization settings change. The muscle geometry of
/// `results` is reused when its paths are unchanged.
pub fn optimize_in(ctx: &Context, results: &mut Results, settings: &Settings) -> Result<()> {
    settings.validate()?;
    results.settings.muscles = settings.muscles;
    results.settings.optimization = settings.optimization;
    results.optimization.clear();
    // The EMG's own warnings stay with the EMG, which this does not re-read.
    results
        .warnings
        .retain(|w| w.stage < Stage::Muscles || matches!(w.code, Code::EmgRefused | Code::EmgNoMvc));
    let Some(motion) = results.motion.as_ref() else {
        return Ok(());
    };
    let t0 = Instant::now();
    // `legs = auto`: the muscles of the analysed stride's leg.
    let mut muscles = settings.muscles;
    muscles.legs = muscles.legs.resolve(results.prepared.cycle.as_ref().map(|c| c.foot));
    let sink = Warnings::new();
    let ctx = ctx.with_warnings(&sink);
    let geo = crate::muscle::stage::stage(&ctx, motion, &muscles, results.muscles.as_ref())?;
    timed(
        &mut results.timings_ms,
        &mut results.memory_peak_mb,
        "muscles",
        ms_since(t0),
    );
    let stride = results.prepared.cycle.as_ref().filter(|c| !c.is_stance());
    let mut ends = crate::optim::cycle::Ends::of_mask(
        stride.map(|c| c.end_s - c.start_s),
        &results.kinetics_mask,
        &motion.times,
    );
    // The other leg than the stride's foot's keeps free ends (see `Ends::free_joints`).
    let tables = &motion.calibrated.model.tables;
    match stride.map(|c| c.foot) {
        Some(crate::trial::Side::Right) => ends
            .free_joints
            .extend(crate::muscle::geometry::left_leg_joints(tables)),
        Some(crate::trial::Side::Left) => ends
            .free_joints
            .extend(crate::muscle::geometry::right_leg_joints(tables)),
        None => {}
    }
    let whole = crate::optim::stage::WholeCycle {
        ends,
        tracked: tracked_emg(results.emg.as_ref(), &geo, &motion.times, &settings.optimization),
    };
    let runs = crate::optim::stage::stage(
        &ctx,
        &geo,
        motion,
        results.dynamics.as_ref(),
        (&settings.optimization, &muscles),
        &whole,
    )?;
    results.timings_ms.retain(|k, _| !k.starts_with("optimization_"));
    for run in runs {
        let key = format!("optimization_{}", run.result.cost.key());
        timed(
            &mut results.timings_ms,
            &mut results.memory_peak_mb,
            &key,
            run.elapsed_ms,
        );
        results.optimization.push(run.result);
    }
    results.warnings.extend(sink.take());
    if !results.optimization.is_empty() {
        results
            .warnings
            .extend(unmeasured_stance_warnings(&results.prepared, motion, muscles.legs));
    }
    results.muscles = Some(geo);
    emg_agreement(results);
    Ok(())
}

/// A joint centre farther than this from the vendor's own is worth a warning (mm, mean over
/// the analysed frames): beyond what the model's constraints alone make of one method —
/// against pyCGM2's CGM2.4 centres the fitted hips differ by 18–21 mm, the knees by 8–10 and
/// the ankles by 25 (up to 75 mm at push-off, where the one-DOF knee cannot follow the
/// shank's markers) — so that a wrong measurement or protocol stands out.
const VENDOR_CENTRE_MM: f64 = 40.0;

/// A warning per marker jump (QA `jump`, filtered on each side) inside the analysed frames:
/// the kinematics step there, so their accelerations, and the joint moments and muscle
/// forces of the frames around it (± 20 ms, at least 3 frames), are not physical.
fn kinetics_at_jumps(qa: &[crate::signal::qa::Finding], motion: &Motion, rate_hz: f64) -> Vec<Warning> {
    let (Some(&first), Some(&last)) = (motion.times.first(), motion.times.last()) else {
        return Vec::new();
    };
    let half = (3.0 / rate_hz.max(1.0)).max(0.02);
    // Jumps at one instant (a cluster relabelled together) make one warning.
    let mut groups: Vec<(f64, Vec<&str>)> = Vec::new();
    for f in qa.iter().filter(|f| f.kind == crate::signal::qa::FindingKind::Jump) {
        if f.start_s < first || f.start_s > last {
            continue;
        }
        match groups
            .iter_mut()
            .find(|(t, _)| (t - f.start_s).abs() <= 0.5 / rate_hz.max(1.0))
        {
            Some(g) => g.1.push(&f.channel),
            None => groups.push((f.start_s, vec![&f.channel])),
        }
    }
    groups
        .into_iter()
        .map(|(t, markers)| {
            Warning::new(
                Stage::Dynamics,
                Code::KineticsAtJump,
                format!(
                    "kinetics not physical at {:.3}–{:.3} s: marker(s) {} jump at {t:.3} s (filtered on each side), the kinematics step there — joint moments, powers and muscle forces of those frames are meaningless",
                    (t - half).max(first),
                    (t + half).min(last),
                    markers.join(", ")
                ),
            )
        })
        .collect()
}

/// A warning per leg with muscles that is in stance off the plates during the analysed
/// frames: the solved muscle forces there balance joint moments without that foot's load.
fn unmeasured_stance_warnings(prepared: &Prepared, motion: &Motion, legs: crate::muscle::hill::Legs) -> Vec<Warning> {
    use crate::trial::Side;
    let sides: &[Side] = match legs {
        crate::muscle::hill::Legs::Right | crate::muscle::hill::Legs::Auto => &[Side::Right],
        crate::muscle::hill::Legs::Both => &[Side::Right, Side::Left],
        crate::muscle::hill::Legs::Left => &[Side::Left],
    };
    let tolerance_s = 1.0 / prepared.rate_hz.max(1.0);
    let mut out = Vec::new();
    for &side in sides {
        let k =
            signal::cycles::unmeasured_stance(&prepared.events, &prepared.contacts, side, &motion.times, tolerance_s);
        // Runs of consecutive frames; a run of one or two frames is a foot just striking off
        // the plates at the cycle's edge, with next to no load yet.
        let mut runs: Vec<(usize, usize)> = Vec::new();
        for &i in &k {
            match runs.last_mut() {
                Some(r) if r.1 + 1 == i => r.1 = i,
                _ => runs.push((i, i)),
            }
        }
        runs.retain(|(a, b)| b - a >= 2);
        if runs.is_empty() {
            continue;
        }
        let n: usize = runs.iter().map(|(a, b)| b - a + 1).sum();
        let pct = |i: usize| motion.cycle_pct[i].max(0.0);
        let spans: Vec<String> = runs
            .iter()
            .map(|&(a, b)| format!("{:.0}–{:.0} %", pct(a), pct(b)))
            .collect();
        out.push(Warning::new(
            Stage::Optimization,
            Code::UnmeasuredStance,
            format!(
                "{} leg in stance off the force plates at {n} of {} analysed frames ({} of the cycle): its joint moments and muscle forces there lack that foot's ground reaction",
                side.name(),
                motion.times.len(),
                spans.join(", ")
            ),
        ));
    }
    out
}

/// The muscles of one stride with kinetics (every cycle's `activations` table): its foot's
/// leg, scaled and solved with the run's settings and first cost, frame by frame or over the
/// whole cycle as `optimization.solve` says (without EMG tracking: the EMG envelopes are the
/// analysed cycle's). Columns are the muscle keys with their side (`soleus_r`, `soleus_l`).
fn stride_activations(
    cycle: &crate::signal::cycles::GaitCycle,
    (motion, dynamics, mask): (
        &Motion,
        &crate::dynamics::inverse::Dynamics,
        &crate::dynamics::consistency::KineticsMask,
    ),
    settings: &Settings,
) -> std::result::Result<(Vec<String>, Vec<Vec<f64>>), String> {
    use crate::muscle::hill::Legs;
    let Some(cost) = settings.optimization.cost.costs().first().copied() else {
        return Err("no muscles: optimization.cost = none".into());
    };
    let mut ms = settings.muscles;
    ms.legs = Legs::Auto.resolve(Some(cycle.foot));
    let geo =
        crate::muscle::stage::stage(&Context::silent(), motion, &ms, None).map_err(|e| format!("muscles: {e}"))?;
    let so = if settings.optimization.whole_cycle() {
        let s = crate::optim::SoSettings {
            emg_informed: false,
            emg_holdout: crate::settings::EmgHoldout::None,
            ..settings.optimization
        };
        // As the analysed stride's (`cycle::Ends::of_mask`), with the same fallbacks (their
        // warnings are not kept: a stride's table has none; the analysed stride's run warns).
        let whole = crate::optim::stage::WholeCycle {
            ends: crate::optim::cycle::Ends::of_mask(Some((cycle.end_s - cycle.start_s).max(0.0)), mask, &motion.times),
            tracked: Vec::new(),
        };
        crate::optim::stage::cycle_or_frames(
            &Context::silent(),
            &geo,
            motion,
            dynamics,
            cost,
            (&s, &ms),
            &whole,
            &mut Vec::new(),
        )
    } else {
        crate::optim::static_opt::solve(
            &geo,
            motion,
            dynamics,
            cost,
            &settings.optimization,
            &ms,
            &mut |_, _| true,
        )
    }
    .map_err(|e| format!("optimization: {e}"))?;
    Ok(activation_columns(&geo, &so))
}

/// The analysed stride's activations for its cycle table when the run's optimization solved
/// the problem [`stride_activations`] would solve again: the first cost, the stride's foot's
/// leg alone, no EMG tracking (which the strides do not do). None otherwise.
fn analysed_stride_activations(results: &Results, settings: &Settings) -> Option<(Vec<String>, Vec<Vec<f64>>)> {
    use crate::muscle::hill::Legs;
    let cost = settings.optimization.cost.costs().first().copied()?;
    let leg = Legs::Auto.resolve(Some(results.prepared.cycle.as_ref()?.foot));
    let (geo, motion) = (results.muscles.as_ref()?, results.motion.as_ref()?);
    let so = results.optimization.iter().find(|r| r.cost == cost)?;
    let same = results.settings.optimization == settings.optimization
        && results.settings.muscles == settings.muscles
        && !settings.optimization.emg_tracking()
        && so.muscle_settings.legs == leg
        && so.frames.len() == motion.times.len();
    same.then(|| activation_columns(geo, so))
}

/// Column names (`<muscle>_r`, `<muscle>_l`) and each muscle's activation per frame.
fn activation_columns(
    geo: &crate::muscle::MuscleGeometry,
    so: &crate::optim::static_opt::SoResult,
) -> (Vec<String>, Vec<Vec<f64>>) {
    let names = geo
        .set
        .muscles
        .iter()
        .map(|m| {
            if m.key.ends_with("_l") {
                m.key.clone()
            } else {
                format!("{}_r", m.key)
            }
        })
        .collect();
    let cols = (0..geo.set.muscles.len())
        .map(|i| so.frames.iter().map(|f| f.activations[i]).collect())
        .collect();
    (names, cols)
}

/// How much earlier the EMG is taken than `so`'s signal (the electromechanical delay, less
/// the activation dynamics' part for a whole-cycle excitation).
fn emg_delay_s(emg: &crate::emg::EmgSettings, so: &crate::optim::SoSettings, excitation: bool) -> f64 {
    emg.signal_delay_s(
        excitation,
        so.activation_time_constant_s,
        so.deactivation_time_constant_s,
    )
}

/// The EMG channels of `emg` that map to muscles of `geo`, for the EMG-informed solve: the
/// envelope led by the electromechanical delay an excitation is compared with.
fn tracked_emg(
    emg: Option<&crate::emg::EmgResults>,
    geo: &crate::muscle::MuscleGeometry,
    times: &[f64],
    so: &crate::optim::SoSettings,
) -> Vec<crate::optim::TrackedChannel> {
    let Some(emg) = emg else {
        return Vec::new();
    };
    let delay_s = emg_delay_s(&emg.settings, so, true);
    emg.channels
        .iter()
        .filter_map(|c| {
            let muscles: Vec<usize> = c
                .muscles
                .iter()
                .filter_map(|m| geo.set.muscles.iter().position(|k| k.key == *m))
                .collect();
            (!muscles.is_empty() && c.envelope.len() == geo.frames.len()).then(|| crate::optim::TrackedChannel {
                name: c.name.clone(),
                muscles,
                envelope: c.led_by(times, delay_s, &emg.settings).0,
            })
        })
        .collect()
}

/// Leave-one-channel-out scores of an EMG-informed result: a named held-out channel from the
/// main run, `all` from each channel's own run.
fn holdout_agreement(
    emg: &crate::emg::EmgResults,
    so: &crate::optim::SoResult,
    keys: &[String],
    times: &[f64],
    rate_hz: f64,
) -> Option<crate::emg::HoldoutAgreement> {
    use crate::settings::EmgHoldout;
    let cost = so.cost.key();
    let delay_s = emg_delay_s(&emg.settings, &so.settings, so.excitations.is_some());
    let rows: Vec<crate::emg::MuscleAgreement> = match so.settings.emg_holdout {
        EmgHoldout::None => return None,
        EmgHoldout::Channel { .. } => {
            let held = so.cycle.as_ref()?.held_out.clone();
            crate::emg::agree(emg, cost, keys, &so.emg_signal(), times, rate_hz, delay_s)
                .agreement
                .into_iter()
                .filter(|a| held.contains(&a.channel))
                .collect()
        }
        EmgHoldout::All => so
            .holdout
            .iter()
            .filter_map(|run| {
                crate::emg::agree(emg, cost, keys, &run.excitations, times, rate_hz, delay_s)
                    .agreement
                    .into_iter()
                    .find(|a| a.channel == run.channel)
            })
            .collect(),
    };
    Some(crate::emg::HoldoutAgreement::of(rows))
}

/// The EMG's agreement with each cost's activations, or a whole-cycle solve's excitations
/// (nothing without EMG).
fn emg_agreement(results: &mut Results) {
    let (Some(emg), Some(m), Some(geo)) = (results.emg.as_mut(), results.motion.as_ref(), results.muscles.as_ref())
    else {
        return;
    };
    if m.times.len() < 2 {
        return;
    }
    let keys: Vec<String> = geo.set.muscles.iter().map(|m| m.key.clone()).collect();
    emg.agreement = results
        .optimization
        .iter()
        .map(|so| {
            let rate_hz = 1.0 / (m.times[1] - m.times[0]).max(1e-9);
            let delay_s = emg_delay_s(&emg.settings, &so.settings, so.excitations.is_some());
            let mut a = crate::emg::agree(emg, so.cost.key(), &keys, &so.emg_signal(), &m.times, rate_hz, delay_s);
            // Leave-one-channel-out: each channel scored from the run that did not track it.
            a.holdout = holdout_agreement(emg, so, &keys, &m.times, rate_hz);
            if so.excitations.is_some() {
                a.signal = "excitation";
            }
            if so.settings.emg_tracking() {
                let held = so.cycle.as_ref().map(|c| c.held_out.clone()).unwrap_or_default();
                a.tracked = tracked_emg(Some(emg), geo, &m.times, &so.settings)
                    .into_iter()
                    .map(|c| c.name)
                    .filter(|c| !held.contains(c))
                    .collect();
            }
            a
        })
        .collect();
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The analysed stride's cycle table takes the run's own activations only where they are
    /// what a second solve of that stride gives: frame by frame and over the whole cycle.
    #[test]
    fn the_analysed_strides_activations_are_what_a_second_solve_gives() {
        let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/demo");
        let trial =
            crate::trial::load_trial(&crate::trial::TrialSource::resolve(&dir).unwrap(), &Default::default()).unwrap();
        for solve in [crate::settings::SolveMode::Frames, crate::settings::SolveMode::Cycle] {
            let mut s = Settings::default();
            s.signal.marker_cutoff_hz = None;
            s.signal.force_cutoff_hz = None;
            s.kinematics.knee = crate::kinematics::KneeModel::Hinge;
            s.optimization.cost = crate::optim::CostChoice::Sinmf;
            s.optimization.solve = solve;
            let r = run(&trial, &s, None, &Default::default()).unwrap();
            let (reused_names, reused) = analysed_stride_activations(&r, &s).expect("the run's own solve is reused");
            let analysed = r.prepared.cycle.as_ref().unwrap();
            let cycle = r
                .prepared
                .cycles
                .iter()
                .find(|c| c.foot == analysed.foot && (c.start_s - analysed.start_s).abs() < 1e-9)
                .unwrap();
            let (m, d) = (r.motion.as_ref().unwrap(), r.dynamics.as_ref().unwrap());
            let mask = crate::dynamics::consistency::mask_of(d, m, &r.prepared, &r.prepared.qa).0;
            let (names, fresh) = stride_activations(cycle, (m, d, &mask), &s).unwrap();
            assert_eq!(names, reused_names);
            let worst = fresh
                .iter()
                .flatten()
                .zip(reused.iter().flatten())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(
                worst < 1e-6,
                "{solve:?}: reused activations differ from a second solve by {worst}"
            );
            // Other settings than the run's (both legs, another cost): solved again.
            let mut both = s.clone();
            both.muscles.legs = crate::muscle::hill::Legs::Both;
            assert!(analysed_stride_activations(&r, &both).is_none());
            let mut ciams = s.clone();
            ciams.optimization.cost = crate::optim::CostChoice::Ciams;
            assert!(analysed_stride_activations(&r, &ciams).is_none());
        }
    }
}
