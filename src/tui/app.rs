//! TUI state and behaviour, separate from drawing: the trial list with QA, per-trial
//! settings edited and validated, the view and selections, and the jobs (load, check,
//! analyse, export) that run in the background — progress and results arrive as events on
//! the one channel, results are cached per trial and settings, and a change of muscle or
//! optimization settings re-runs only the optimization on the cached upstream results.

pub use super::jobs::Qa;
use super::jobs::{Event, Job, JobKind, Jobs, Outcome};
use super::keys::{self, Action};
pub use super::subject::SubjectField;
use super::theme::Theme;
pub use super::view::View;
use crossterm::event::{KeyCode, KeyEvent};
use gaitlab::error::Result;
use gaitlab::pipeline::{Results, Settings};
use gaitlab::settings::catalog::{self, Rerun};
use gaitlab::settings::{Effective, Layer, Origin, Preset, layers};
use gaitlab::trial::Trial;
use gaitlab::trial::subject::Key;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::sync::{Arc, Mutex};
use std::thread::ThreadId;
use std::time::{Duration, Instant};

/// Which pane takes the arrow keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Focus {
    Trials,
    Settings,
    Plot,
}

/// A trial in the list.
#[derive(Debug, Clone)]
pub struct TrialEntry {
    /// What to open ("demo" or a path).
    pub arg: String,
    pub label: String,
    pub qa: Qa,
    pub trial: Option<Arc<Trial>>,
    /// Checksums of the files the loaded trial was read from: `r` re-reads a trial whose
    /// manifest (or static, EMG, protocol file) changed since.
    pub inputs: Vec<(PathBuf, Option<(u64, String)>)>,
    /// The TUI's edits: the top settings layer, over the manifest's.
    pub edits: Layer,
    /// The edits of the results last analysed, restored when a new analysis fails.
    pub applied: Option<Layer>,
    /// The settings in force (manifest, then edits) and where each value came from.
    pub effective: Effective,
    /// Subject values typed in the TUI (over the file's and the manifest's; source `tui`).
    pub given: Vec<(Key, f64)>,
    /// The subject as the last analysis used it (estimates included, each with its source).
    pub subject: Option<gaitlab::trial::Subject>,
    /// Why the last analysis failed (None: it did not, or none ran).
    pub failed: Option<String>,
}

impl TrialEntry {
    fn new(arg: String) -> TrialEntry {
        TrialEntry {
            label: if arg == "demo" {
                "demo (embedded)".to_string()
            } else {
                short_label(&arg)
            },
            arg,
            qa: Qa::Pending,
            trial: None,
            inputs: Vec::new(),
            edits: Layer::new(Origin::Tui, ""),
            applied: None,
            effective: Effective::defaults(),
            given: Vec::new(),
            subject: None,
            failed: None,
        }
    }
    /// Forget the loaded trial (it is read again, with the subject values, when next analysed).
    fn unload(&mut self) {
        self.trial = None;
        self.inputs.clear();
        self.applied = None;
    }
    /// The settings in force.
    pub fn settings(&self) -> &Settings {
        &self.effective.settings
    }
    /// The settings with `edits` on top, checked against the trial's rates when it is
    /// loaded; the entry is changed only when they are valid.
    pub fn try_edits(&mut self, edits: Layer) -> std::result::Result<(), String> {
        let effective = effective_of(self.trial.as_deref(), &edits).map_err(|e| e.to_string())?;
        self.edits = edits;
        self.effective = effective;
        Ok(())
    }
    /// Take a (re)loaded trial: its manifest's settings under the edits (the edits are
    /// dropped, with the reason, when they no longer fit the trial).
    fn take_trial(&mut self, trial: Arc<Trial>) -> Option<String> {
        self.inputs = checksums(&trial);
        self.trial = Some(trial);
        match effective_of(self.trial.as_deref(), &self.edits) {
            Ok(e) => {
                self.effective = e;
                None
            }
            Err(err) => {
                self.edits = Layer::new(Origin::Tui, "");
                self.effective =
                    effective_of(self.trial.as_deref(), &self.edits).unwrap_or_else(|_| Effective::defaults());
                Some(format!("edits dropped: {err}"))
            }
        }
    }
    /// Whether a file the loaded trial was read from changed since.
    pub fn inputs_changed(&self) -> bool {
        self.trial.is_some()
            && self
                .inputs
                .iter()
                .any(|(p, sum)| gaitlab::io::file_checksum(p).ok() != *sum)
    }
}

/// The effective settings of a trial (or of the defaults before it is loaded) with `edits`
/// on top, checked against the trial's marker, plate and EMG rates.
fn effective_of(trial: Option<&Trial>, edits: &Layer) -> Result<Effective> {
    match trial {
        Some(t) => {
            let e = gaitlab::pipeline::settings_for(t, std::slice::from_ref(edits))?;
            gaitlab::pipeline::validate_for(t, &e.settings)?;
            Ok(e)
        }
        None => gaitlab::settings::Layers::new(vec![edits.clone()]).resolve(),
    }
}

fn checksums(t: &Trial) -> Vec<(PathBuf, Option<(u64, String)>)> {
    t.input_files()
        .into_iter()
        .filter(|p| p.is_file())
        .map(|p| {
            let sum = gaitlab::io::file_checksum(&p).ok();
            (p, sum)
        })
        .collect()
}

/// A settings field of the settings pane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    /// The muscle-model preset (gait2392, thesis; "custom" when neither).
    Preset,
    /// The analysed window (`cycle.start_s`, `cycle.end_s`).
    Cycle,
    /// A catalogue setting, by its path.
    Setting(&'static str),
    /// A subject value (mass, height, marker diameter, leg lengths, widths).
    Subject(SubjectField),
}

/// Fields in display order: the catalogue's TUI settings, the preset after the cost and the
/// cycle after the muscle settings.
pub fn fields() -> Vec<Field> {
    let mut out = Vec::new();
    for it in catalog::ITEMS.iter().filter(|i| i.tui) {
        out.push(Field::Setting(it.path));
        match it.path {
            "muscles.passive" => out.push(Field::Cycle),
            "optimization.cost" => out.push(Field::Preset),
            _ => {}
        }
    }
    out.extend(SubjectField::ALL.iter().map(|f| Field::Subject(*f)));
    out
}

/// The position of a field in the pane.
#[cfg(test)]
pub fn field_index(f: Field) -> Option<usize> {
    fields().iter().position(|x| *x == f)
}

impl Field {
    /// Label in the settings pane: the setting's flag word.
    pub fn label(self) -> &'static str {
        match self {
            Field::Preset => "preset",
            Field::Cycle => "cycle",
            Field::Setting(p) => catalog::by_path(p).map_or(p, |i| i.flag),
            Field::Subject(f) => f.label(),
        }
    }
    /// Choices cycle with ← → / Enter; the others are typed.
    pub fn is_choice(self) -> bool {
        match self {
            Field::Preset => true,
            Field::Cycle | Field::Subject(_) => false,
            Field::Setting(p) => catalog::by_path(p).is_some_and(|i| {
                !i.choices.is_empty() || matches!(layers::default_text(p).as_deref(), Some("on" | "off"))
            }),
        }
    }
    /// What a change re-runs (a preset includes the knee, a kinematics setting).
    pub fn rerun(self) -> Rerun {
        match self {
            Field::Preset | Field::Cycle | Field::Subject(_) => Rerun::Everything,
            Field::Setting(p) => catalog::rerun(p),
        }
    }
}

/// Current value of a field as shown.
pub fn field_value(e: &TrialEntry, f: Field) -> String {
    let s = e.settings();
    match f {
        Field::Preset => Preset::of(s).map_or("custom", |p| p.key()).to_string(),
        Field::Cycle => match (s.cycle.start_s, s.cycle.end_s) {
            (Some(a), Some(b)) => format!("{a}-{b} s"),
            _ => "auto".into(),
        },
        Field::Subject(f) => f.shown(&e.given, e.subject.as_ref().or(e.trial.as_deref().map(|t| &t.subject))),
        Field::Setting(p) => {
            let v = layers::current_text(s, p).unwrap_or_default();
            if p.ends_with("_hz") && v.parse::<f64>().is_ok() {
                format!("{v} Hz")
            } else {
                v
            }
        }
    }
}

/// Apply a typed value to a field, validated as every layer is (the entry is unchanged on
/// error, and the error names the setting and what it takes).
pub fn apply_text(e: &mut TrialEntry, f: Field, text: &str) -> std::result::Result<(), String> {
    let mut edits = e.edits.clone();
    match f {
        Field::Subject(sf) => {
            // Read with the trial: the loader takes them (source `tui`) and the run follows.
            let values = sf.parse(text)?;
            super::subject::set_given(&mut e.given, sf, values);
            e.unload();
            return Ok(());
        }
        Field::Cycle => edits.set_cycle(text, "").map_err(|e| e.to_string())?,
        Field::Preset => {
            let p = Preset::parse(text).map_err(|e| e.to_string())?;
            edits.set_preset(p, "");
        }
        Field::Setting(p) => {
            let t = text.trim();
            let t = if p.ends_with("_hz") {
                t.trim_end_matches("Hz").trim()
            } else {
                t
            };
            edits.set_text(p, t, "").map_err(|e| e.to_string())?;
        }
    }
    e.try_edits(edits)
}

/// Step a choice field to its next (or previous) choice.
pub fn step_choice(e: &mut TrialEntry, f: Field, forward: bool) -> std::result::Result<(), String> {
    let next = |all: &[&str], current: &str| -> String {
        let n = all.len().max(1);
        match all.iter().position(|c| *c == current) {
            Some(i) if forward => all[(i + 1) % n].to_string(),
            Some(i) => all[(i + n - 1) % n].to_string(),
            None => all.first().map_or(String::new(), |c| c.to_string()),
        }
    };
    let text = match f {
        Field::Preset => {
            let all: Vec<&str> = Preset::ALL.iter().map(|p| p.key()).collect();
            next(&all, &field_value(e, f))
        }
        Field::Cycle => return Err("cycle is typed: Enter, then start-end in seconds or auto".into()),
        Field::Subject(sf) => return Err(format!("{} is typed: Enter, then the value", sf.label())),
        Field::Setting(p) => {
            let current = layers::current_text(e.settings(), p).unwrap_or_default();
            match catalog::by_path(p) {
                Some(i) if !i.choices.is_empty() => next(i.choices, &current),
                _ => next(&["on", "off"], &current),
            }
        }
    };
    apply_text(e, f, &text)
}

/// A trial of a session run: index, what to open, the trial if loaded, its settings and edits.
type SessionTask = (usize, String, Option<Arc<Trial>>, Settings, Layer, Vec<(Key, f64)>);

/// Message severity of the status line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Ok,
    Warn,
    Error,
}

/// A cached analysis: the trial, the settings it ran with, the results.
struct Cached {
    trial: usize,
    settings: Settings,
    results: Arc<Results>,
}

/// Open a trial as the CLI does ([`gaitlab::session::open`]: protocol detection, static
/// pairing, subject files), with the subject values typed in the TUI.
fn load(arg: &str, given: &[(Key, f64)]) -> Result<Trial> {
    let src = gaitlab::trial::TrialSource::from_arg(arg)?;
    let mut typed = gaitlab::trial::Subject::unknown();
    for (k, v) in given {
        k.set(&mut typed, *v);
    }
    let opts = gaitlab::trial::manifest::LoadOptions {
        mass_kg: typed.mass_kg,
        height_m: typed.height_m,
        anthropometry: typed.anthropometry,
        given_by: gaitlab::trial::subject::SubjectSource::Tui,
        ..Default::default()
    };
    gaitlab::session::open(&src, &opts, None, false)
}

/// Load a trial and resolve its settings under the TUI's edits.
fn load_with(arg: &str, edits: &Layer, given: &[(Key, f64)]) -> Result<(Arc<Trial>, Settings)> {
    let t = load(arg, given)?;
    let s = effective_of(Some(&t), edits)?.settings;
    Ok((Arc::new(t), s))
}

/// The one-line QA of a trial (the trial list's mark and text).
fn qa_of(t: &Trial, s: &Settings) -> Qa {
    match gaitlab::check::check_in(&gaitlab::context::Context::silent(), t, s) {
        Ok(r) if r.static_capture => Qa::Static(format!(
            "a static (calibration) trial: the subject stands still (markers travel {:.0} mm) — it calibrates the walks paired with it; {} frames at {} Hz",
            r.travel_m * 1e3,
            r.frames,
            r.marker_rate_hz
        )),
        Ok(r) if !r.ok => Qa::Error(match &r.preflight {
            Some(p) if !p.kinematics.can => p.headline(),
            _ => format!("cannot be analysed: {}", r.errors.join("; ")),
        }),
        Ok(r) => {
            use gaitlab::signal::qa::{Severity, TrialStatus};
            // The word, then the worst finding as the reason.
            let worst =
                r.qa.iter()
                    .max_by_key(|f| f.severity)
                    .filter(|f| f.severity > Severity::Info);
            let reason = worst.map_or(String::new(), |f| {
                format!(": {} on {} — {}", f.kind.name(), f.channel, f.detail)
            });
            let gives = r.preflight.as_ref().map_or(String::new(), |p| {
                let assumed = if p.assumptions.is_empty() {
                    String::new()
                } else {
                    format!("\nassumed: {}", p.assumptions.join("; "))
                };
                format!("\ngives {}{assumed}", p.gives())
            });
            let text = format!(
                "{}{reason}{gives}\n{} frames at {} Hz, {} plate(s); {} QA finding(s), {} warning(s){}",
                r.qa_status.name(),
                r.frames,
                r.marker_rate_hz,
                r.plates.len(),
                r.qa.len(),
                r.warnings.len(),
                r.warnings.first().map(|w| format!(": {w}")).unwrap_or_default()
            );
            match r.qa_status {
                TrialStatus::Good => Qa::Ok(text),
                TrialStatus::Check | TrialStatus::Bad => Qa::Warn(text),
            }
        }
        Err(e) => Qa::Error(e.to_string()),
    }
}

/// Everything the TUI shows.
pub struct App {
    pub trials: Vec<TrialEntry>,
    pub selected: usize,
    pub focus: Focus,
    pub view: View,
    pub page: usize,
    pub field: usize,
    /// Text being typed into a settings field.
    pub edit: Option<String>,
    pub marker: usize,
    pub muscle: usize,
    /// Selected QA finding (QA view).
    pub finding: usize,
    /// Selected EMG channel (EMG view).
    pub emg_channel: usize,
    /// Results on screen: (trial index, results).
    pub shown: Option<(usize, Arc<Results>)>,
    cache: Vec<Cached>,
    /// The running analysis (latest request wins: a new one cancels it).
    pub job: Option<Job>,
    /// The running check of the trial list.
    pub check_job: Option<Job>,
    /// The running export.
    pub export_job: Option<Job>,
    /// The running analysis of every included trial (session view).
    pub session_job: Option<Job>,
    /// Session view: which trials are included (parallel to `trials`).
    pub session_in: Vec<bool>,
    /// Session view: the cycles of each analysed trial (its latest analysis).
    pub session_cycles: Vec<Option<Arc<Vec<gaitlab::cycles::CycleRun>>>>,
    /// Session view: the variable shown (index into the clinical panel's variables).
    pub session_var: usize,
    /// Normative bands for the session view (`--normative`).
    pub normative: Option<Arc<gaitlab::normative::Normative>>,
    jobs: Jobs,
    tx: Sender<Event>,
    rx: Receiver<Event>,
    /// Jobs that have ended: kind and the thread they ran on (the UI thread never runs one).
    pub finished_jobs: Vec<(JobKind, ThreadId)>,
    pub message: (String, Level),
    pub help: bool,
    /// Help overlay: first line shown (↑ ↓ scroll it).
    pub help_scroll: usize,
    /// Help overlay: the text searched for (`/` starts a search; Enter keeps it, Esc clears).
    pub help_search: Option<String>,
    /// Help overlay: typing into the search.
    pub help_typing: bool,
    /// Zoom (z): the chart takes the whole width, the trial and settings panes hidden.
    pub zoom: bool,
    /// Which models' curves the joint charts show (m, g, v).
    pub models: gaitlab::plot::ModelsShown,
    /// The running session analysis: (analysed, failed, to do).
    pub session_tally: (usize, usize, usize),
    pub theme: Theme,
    pub out_dir: PathBuf,
    pub quit: bool,
    /// The signal that ended the TUI (it exits 128 + n).
    pub signal: Option<i32>,
    pub started: Instant,
    /// Time of the first drawn frame since start (ms).
    pub first_frame_ms: Option<f64>,
    /// Set by the drawing code: chart panels that fit on one page.
    pub panels_per_page: Arc<Mutex<usize>>,
    /// Test hook: the next analysis job panics (shows how a job's panic is reported).
    #[doc(hidden)]
    pub panic_in_next_job: bool,
}

/// Trials to list: the trials under each path, then "demo"
/// ([`gaitlab::session::discover`]), and what was passed over with why (FIFOs, devices,
/// names a batch cannot carry): the TUI says so on its status line instead of blocking.
pub fn discover_with_skipped(paths: &[PathBuf]) -> (Vec<String>, Vec<String>) {
    let (found, skipped) = gaitlab::session::discover(paths);
    let skipped = skipped
        .into_iter()
        .map(|(p, why)| format!("{} ({why})", p.display()))
        .collect();
    let mut out: Vec<String> = Vec::new();
    for p in found {
        let s = p.display().to_string();
        if !out.contains(&s) && out.len() < 199 {
            out.push(s);
        }
    }
    // The embedded demo last: a capture folder opens on its own captures.
    out.push("demo".to_string());
    (out, skipped)
}

impl App {
    /// Say on the status line which files discovery passed over.
    pub fn note_skipped(&mut self, skipped: &[String]) {
        if let Some(first) = skipped.first() {
            let more = if skipped.len() > 1 {
                format!(" and {} more", skipped.len() - 1)
            } else {
                String::new()
            };
            self.message = (format!("skipped {first}{more}"), Level::Warn);
        }
    }

    /// A new app over a list of trial arguments (see [`discover`]).
    pub fn new(trials: Vec<String>, theme: Theme, out_dir: PathBuf) -> App {
        let (tx, rx) = channel();
        let n_trials = trials.len();
        let entries = trials.into_iter().map(TrialEntry::new).collect();
        App {
            trials: entries,
            selected: 0,
            focus: Focus::Trials,
            view: View::Moments,
            page: 0,
            field: 0,
            edit: None,
            marker: 0,
            muscle: 0,
            finding: 0,
            emg_channel: 0,
            shown: None,
            cache: Vec::new(),
            job: None,
            check_job: None,
            export_job: None,
            session_job: None,
            session_in: vec![true; n_trials],
            session_cycles: vec![None; n_trials],
            session_var: 0,
            normative: None,
            jobs: Jobs::new(tx.clone()),
            tx,
            rx,
            finished_jobs: Vec::new(),
            message: (
                "Enter analyses the selected trial · ? lists every key".into(),
                Level::Info,
            ),
            help: false,
            help_scroll: 0,
            help_search: None,
            help_typing: false,
            zoom: false,
            models: Default::default(),
            session_tally: (0, 0, 0),
            theme,
            out_dir,
            quit: false,
            signal: None,
            started: Instant::now(),
            first_frame_ms: None,
            panels_per_page: Arc::new(Mutex::new(1)),
            panic_in_next_job: false,
        }
    }

    /// Where the input thread sends key events.
    pub fn sender(&self) -> Sender<Event> {
        self.tx.clone()
    }

    /// Whether any job runs (the UI then redraws on ticks).
    pub fn busy(&self) -> bool {
        self.job.is_some() || self.check_job.is_some() || self.export_job.is_some() || self.session_job.is_some()
    }

    /// Load and check every trial in a background job.
    pub fn start_checks(&mut self) {
        let args: Vec<(String, Vec<(Key, f64)>)> =
            self.trials.iter().map(|t| (t.arg.clone(), t.given.clone())).collect();
        let job = self.jobs.spawn(JobKind::Check, None, move |scope| {
            for (index, (arg, given)) in args.iter().enumerate() {
                if scope.ctx.cancelled() {
                    break;
                }
                let (qa, trial) = match load(arg, given) {
                    Ok(t) => match Settings::for_trial(&t) {
                        Ok(s) => (qa_of(&t, &s), Some(Arc::new(t))),
                        Err(e) => (Qa::Error(format!("cannot be analysed: {e}")), None),
                    },
                    Err(e) => (Qa::Error(format!("cannot be read: {e}")), None),
                };
                scope.partial(Outcome::Checked { index, qa, trial });
            }
            Outcome::Finished
        });
        self.check_job = Some(job);
    }

    /// The selected trial's entry.
    pub fn entry(&self) -> &TrialEntry {
        &self.trials[self.selected]
    }

    /// Results of the selected trial on screen, if any.
    pub fn results(&self) -> Option<&Arc<Results>> {
        self.shown.as_ref().filter(|s| s.0 == self.selected).map(|s| &s.1)
    }

    /// Handle every event that has arrived (non-blocking).
    pub fn poll(&mut self) {
        while let Ok(ev) = self.rx.try_recv() {
            self.handle(ev);
        }
    }

    /// The next event: waits for one, or at most `tick` while a job runs (then a tick, so
    /// the progress bar moves).
    pub fn wait_event(&self, tick: Duration) -> Option<Event> {
        if self.busy() {
            match self.rx.recv_timeout(tick) {
                Ok(ev) => Some(ev),
                Err(RecvTimeoutError::Timeout) => Some(Event::Tick),
                Err(RecvTimeoutError::Disconnected) => None,
            }
        } else {
            self.rx.recv().ok()
        }
    }

    fn job_mut(&mut self, id: u64) -> Option<&mut Job> {
        [
            &mut self.job,
            &mut self.check_job,
            &mut self.export_job,
            &mut self.session_job,
        ]
        .into_iter()
        .flatten()
        .find(|j| j.id == id)
    }

    /// React to one event.
    pub fn handle(&mut self, ev: Event) {
        match ev {
            Event::Key(k) => self.key(k),
            Event::Signal(n) => {
                self.signal = Some(n);
                self.quit = true;
            }
            Event::Tick => {}
            Event::Progress { id, progress } => {
                if let Some(j) = self.job_mut(id) {
                    j.last = Some(progress);
                }
            }
            Event::Partial { id, outcome } => {
                if self.check_job.as_ref().is_some_and(|j| j.id == id) {
                    self.apply(outcome, None);
                } else if self.session_job.as_ref().is_some_and(|j| j.id == id) {
                    self.apply_session(outcome);
                }
            }
            Event::Done {
                id,
                kind,
                thread,
                outcome,
            } => {
                self.finished_jobs.push((kind, thread));
                if self.session_job.as_ref().is_some_and(|j| j.id == id) {
                    let j = self.session_job.take();
                    let secs = j.map_or(0.0, |j| j.started.elapsed().as_secs_f64());
                    if let Outcome::Panicked(p) = outcome {
                        self.message = (format!("internal error in the session analysis: {p}"), Level::Error);
                    } else {
                        let (ok, failed, todo) = self.session_tally;
                        let level = if failed > 0 { Level::Warn } else { Level::Ok };
                        let failed = if failed > 0 {
                            format!(", {failed} failed")
                        } else {
                            String::new()
                        };
                        self.message = (
                            format!("session: {ok} of {todo} trials analysed{failed} ({secs:.1} s)"),
                            level,
                        );
                    }
                    return;
                }
                let job = [&mut self.job, &mut self.check_job, &mut self.export_job]
                    .into_iter()
                    .find_map(|slot| slot.take_if(|j| j.id == id));
                // A cancelled or superseded job's outcome is dropped.
                if let Some(j) = job {
                    self.apply(outcome, Some(j));
                }
            }
        }
    }

    fn apply(&mut self, outcome: Outcome, job: Option<Job>) {
        let secs = job.as_ref().map_or(0.0, |j| j.started.elapsed().as_secs_f64());
        match outcome {
            Outcome::Checked { index, qa, trial } => {
                if let Some(e) = self.trials.get_mut(index) {
                    e.qa = qa;
                    if e.trial.is_none()
                        && let Some(t) = trial
                        && let Some(why) = e.take_trial(t)
                    {
                        self.message = (format!("{}: {why}", e.label), Level::Warn);
                    }
                }
            }
            Outcome::Analysed {
                index,
                trial,
                settings,
                results,
            } => {
                self.adopt(index, trial);
                match results {
                    Ok(r) => {
                        let r = Arc::new(*r);
                        if let Some(e) = self.trials.get_mut(index) {
                            e.applied = Some(e.edits.clone());
                            e.failed = None;
                            e.subject = Some(r.subject.clone());
                        }
                        if let Some(c) = self.session_cycles.get_mut(index) {
                            *c = Some(Arc::new(r.cycles.clone()));
                        }
                        let warn = r.warnings.len();
                        self.cache.retain(|c| !(c.trial == index && c.settings == *settings));
                        self.cache.push(Cached {
                            trial: index,
                            settings: *settings,
                            results: r.clone(),
                        });
                        if self.cache.len() > 12 {
                            self.cache.remove(0);
                        }
                        self.shown = Some((index, r));
                        let what = match job.as_ref().map(|j| j.kind) {
                            Some(JobKind::Optimize) => "optimization re-run",
                            Some(JobKind::Rescore) => "EMG re-scored",
                            _ => "analysed",
                        };
                        let tail = if warn > 0 {
                            format!(" · {warn} warning(s) in report")
                        } else {
                            String::new()
                        };
                        let analog_only = self.shown.as_ref().is_some_and(|(_, r)| r.motion.is_none());
                        let first_warning = self
                            .shown
                            .as_ref()
                            .and_then(|(_, r)| r.warnings.first().map(|w| w.message.clone()));
                        self.message = match self.shown.as_ref().and_then(|(_, r)| r.emg.as_ref()) {
                            // Nothing analysed: say why, not "analysed in".
                            None if analog_only => (
                                format!(
                                    "nothing analysed: {}",
                                    first_warning.unwrap_or_else(|| "no kinematics".into())
                                ),
                                Level::Warn,
                            ),
                            Some(e) if analog_only => (
                                format!(
                                    "analog-only recording (no markers to analyse): its {} EMG channel(s) are in the EMG view",
                                    e.traces.len()
                                ),
                                Level::Info,
                            ),
                            _ => (
                                format!("{what} in {secs:.1} s{tail}"),
                                if warn > 0 { Level::Warn } else { Level::Ok },
                            ),
                        };
                    }
                    Err(err) => {
                        if let Some(e) = self.trials.get_mut(index) {
                            e.failed = Some(err.clone());
                        }
                        // The pane keeps showing the settings of the results in force.
                        let mut text = format!("analysis failed: {err}");
                        if let Some(e) = self.trials.get_mut(index)
                            && let Some(applied) = e.applied.clone()
                            && applied != e.edits
                            && e.try_edits(applied).is_ok()
                        {
                            text = format!("refused: {text} — the settings of the results shown are kept");
                        }
                        self.message = (text, Level::Error);
                    }
                }
            }
            Outcome::LoadFailed { index, error } => {
                if let Some(e) = self.trials.get_mut(index) {
                    e.qa = Qa::Error(format!("cannot be read: {error}"));
                    e.failed = Some(error.clone());
                }
                self.message = (format!("cannot be read: {error}"), Level::Error);
            }
            Outcome::SubjectWritten { index, result } => match result {
                Ok(manifest) => {
                    if let Some(e) = self.trials.get_mut(index) {
                        // The manifest holds them now: read from it from here on.
                        e.arg = manifest.display().to_string();
                        e.given.clear();
                        e.unload();
                    }
                    self.cache.retain(|c| c.trial != index);
                    self.message = (
                        format!(
                            "subject values written into {} (r re-reads and analyses)",
                            manifest.display()
                        ),
                        Level::Ok,
                    );
                }
                Err(e) => self.message = (format!("subject values not written: {e}"), Level::Error),
            },
            Outcome::Exported(r) => {
                self.message = match r {
                    Ok(m) => (m, Level::Ok),
                    Err(e) => (format!("export failed: {e}"), Level::Error),
                }
            }
            Outcome::Finished => {}
            Outcome::Panicked(p) => {
                let what = job.as_ref().map_or("a background job", |j| j.kind.name());
                let text = format!("internal error while {what}: {p} (the workstation goes on; please report it)");
                if let Some(i) = job.as_ref().and_then(|j| j.trial)
                    && let Some(e) = self.trials.get_mut(i)
                {
                    e.qa = Qa::Error(text.clone());
                }
                self.message = (text, Level::Error);
            }
        }
    }

    /// Start (or re-use) the analysis of the selected trial with its settings: cached
    /// results are shown at once; results with the same upstream settings are re-optimized;
    /// otherwise the whole chain runs (loading the trial first if needed).
    pub fn run_selected(&mut self) {
        let index = self.selected;
        let e = &self.trials[index];
        if let Some(c) = self
            .cache
            .iter()
            .find(|c| c.trial == index && c.settings == *e.settings())
        {
            self.shown = Some((index, c.results.clone()));
            self.message = (format!("{}: cached results for these settings", e.label), Level::Info);
            return;
        }
        let up = e.settings().upstream();
        let base = self
            .cache
            .iter()
            .rev()
            .find(|c| c.trial == index && c.settings.upstream() == up)
            .map(|c| c.results.clone());
        let settings = e.settings().clone();
        let edits = e.edits.clone();
        let loaded = e.trial.clone();
        let arg = e.arg.clone();
        let given = e.given.clone();
        let label = e.label.clone();
        let panic = std::mem::take(&mut self.panic_in_next_job);
        self.cancel();
        let kind = match &base {
            // An EMG edit alone, not tracked by the solution: the solutions are re-scored.
            Some(b)
                if loaded.is_some()
                    && b.settings.muscles == settings.muscles
                    && b.settings.optimization == settings.optimization
                    && b.settings.emg != settings.emg
                    && !settings.optimization.emg_tracking() =>
            {
                JobKind::Rescore
            }
            Some(_) if loaded.is_some() => JobKind::Optimize,
            _ => JobKind::Analyse,
        };
        let job = self.jobs.spawn(kind, Some(index), move |scope| {
            #[allow(clippy::panic)] // the test hook exists to show how a job's panic is reported
            if panic {
                panic!("test hook: a panic inside the analysis job");
            }
            let (trial, settings) = match loaded {
                Some(t) => (t, settings),
                None => match load_with(&arg, &edits, &given) {
                    Ok(loaded) => loaded,
                    Err(e) => {
                        return Outcome::LoadFailed {
                            index,
                            error: e.to_string(),
                        };
                    }
                },
            };
            let results = match base {
                Some(base) => {
                    let mut r = (*base).clone();
                    gaitlab::pipeline::reoptimize_in(&scope.ctx, &trial, &mut r, &settings).map(|()| r)
                }
                // An analog-only recording: its EMG for the EMG view, no analysis.
                None if trial.markers.markers.is_empty() => {
                    gaitlab::pipeline::analog_only_in(&scope.ctx, &trial, &settings)
                }
                None => gaitlab::pipeline::run_in(&scope.ctx, &trial, &settings),
            };
            Outcome::Analysed {
                index,
                trial,
                settings: Box::new(settings),
                results: results.map(Box::new).map_err(|e| e.to_string()),
            }
        });
        self.message = (
            if matches!(kind, JobKind::Optimize | JobKind::Rescore) {
                format!("{}…", kind.name())
            } else {
                format!("analysing {label}…")
            },
            Level::Info,
        );
        self.job = Some(job);
    }

    /// `r`: the selected trial again — re-read first when its manifest (or a file it names)
    /// changed since it was loaded.
    pub fn rerun_selected(&mut self) {
        let index = self.selected;
        if self.trials[index].inputs_changed() {
            let e = &mut self.trials[index];
            e.trial = None;
            e.inputs.clear();
            e.applied = None;
            self.cache.retain(|c| c.trial != index);
            if let Some(c) = self.session_cycles.get_mut(index) {
                *c = None;
            }
            if self.shown.as_ref().is_some_and(|s| s.0 == index) {
                self.shown = None;
            }
            self.run_selected();
            self.message = (
                format!(
                    "{}: its files changed since it was loaded — re-read and analysing…",
                    self.trials[index].label
                ),
                Level::Info,
            );
            return;
        }
        self.run_selected();
    }

    /// A trial loaded by a job becomes the entry's.
    fn adopt(&mut self, index: usize, trial: Arc<Trial>) {
        if let Some(e) = self.trials.get_mut(index)
            && e.trial.is_none()
        {
            e.take_trial(trial);
        }
    }

    /// A trial of the session job analysed: keep its cycles (and its results in the cache)
    /// without changing what the trial views show.
    fn apply_session(&mut self, outcome: Outcome) {
        match outcome {
            Outcome::Analysed {
                index,
                trial,
                settings,
                results,
            } => {
                self.adopt(index, trial);
                match results {
                    Ok(r) => {
                        self.session_tally.0 += 1;
                        if let Some(c) = self.session_cycles.get_mut(index) {
                            *c = Some(Arc::new(r.cycles.clone()));
                        }
                        // Kept like a single analysis: selecting the trial shows these
                        // results, it does not analyse it again.
                        if let Some(e) = self.trials.get_mut(index) {
                            e.applied = Some(e.edits.clone());
                            e.failed = None;
                            e.subject = Some(r.subject.clone());
                        }
                        self.cache.retain(|c| !(c.trial == index && c.settings == *settings));
                        self.cache.push(Cached {
                            trial: index,
                            settings: *settings,
                            results: Arc::new(*r),
                        });
                        if self.cache.len() > 12 {
                            self.cache.remove(0);
                        }
                    }
                    Err(e) => {
                        self.session_tally.1 += 1;
                        if let Some(t) = self.trials.get_mut(index) {
                            t.qa = Qa::Error(e);
                        }
                    }
                }
            }
            Outcome::LoadFailed { index, error } => {
                self.session_tally.1 += 1;
                if let Some(e) = self.trials.get_mut(index) {
                    e.qa = Qa::Error(error);
                }
            }
            _ => {}
        }
    }

    /// Session view: analyse every included trial not analysed yet, one after the other in
    /// one background job (each trial with its own settings).
    pub fn run_session(&mut self) {
        let todo: Vec<SessionTask> = self
            .trials
            .iter()
            .enumerate()
            .filter(|(i, _)| self.session_in[*i] && self.session_cycles[*i].is_none())
            .filter(|(_, e)| !matches!(e.qa, Qa::Error(_) | Qa::Static(_)))
            .map(|(i, e)| {
                (
                    i,
                    e.arg.clone(),
                    e.trial.clone(),
                    e.settings().clone(),
                    e.edits.clone(),
                    e.given.clone(),
                )
            })
            .collect();
        if todo.is_empty() {
            self.message = ("session: every included trial is analysed".into(), Level::Info);
            return;
        }
        if let Some(j) = self.session_job.take() {
            j.cancel();
        }
        let n = todo.len();
        let job = self.jobs.spawn(JobKind::Session, None, move |scope| {
            for (k, (index, arg, loaded, settings, edits, given)) in todo.into_iter().enumerate() {
                if scope.ctx.cancelled() {
                    break;
                }
                scope.ctx.report(
                    gaitlab::context::Stage::Signal,
                    k,
                    n,
                    format!("session: trial {} of {n}", k + 1),
                );
                let (trial, settings) = match loaded {
                    Some(t) => (t, settings),
                    None => match load_with(&arg, &edits, &given) {
                        Ok(loaded) => loaded,
                        Err(e) => {
                            scope.partial(Outcome::LoadFailed {
                                index,
                                error: e.to_string(),
                            });
                            continue;
                        }
                    },
                };
                let results =
                    gaitlab::pipeline::run_in(&scope.ctx.quiet().with_threads(scope.ctx.threads), &trial, &settings);
                scope.partial(Outcome::Analysed {
                    index,
                    trial,
                    settings: Box::new(settings),
                    results: results.map(Box::new).map_err(|e| e.to_string()),
                });
            }
            Outcome::Finished
        });
        self.message = (format!("session: analysing {n} trials…"), Level::Info);
        self.session_tally = (0, 0, n);
        self.session_job = Some(job);
    }

    /// The session view shows the Movement Analysis Profile (after the panel's variables).
    pub fn session_shows_map(&self) -> bool {
        gaitlab::normative::panel_variables().is_ok_and(|v| self.session_var == v.len())
    }

    /// The included, analysed trials' curves: their independent segments' (Plug-in Gait,
    /// what normative sets score) when every one has them, as the report does; else the
    /// multibody model's. The second value names the model.
    pub fn session_curves_of(&self) -> (gaitlab::plot::SessionCurves, &'static str) {
        let included: Vec<usize> = (0..self.trials.len())
            .filter(|&i| self.session_in[i] && self.session_cycles[i].is_some())
            .collect();
        let trials: Vec<(&str, &[gaitlab::cycles::CycleRun])> = included
            .iter()
            .filter_map(|&i| {
                self.session_cycles[i]
                    .as_ref()
                    .map(|c| (self.trials[i].label.as_str(), c.as_slice()))
            })
            .collect();
        let multibody = gaitlab::plot::session_curves(&trials);
        let segments: Vec<(&str, &[gaitlab::segments::SegmentCycle])> = included
            .iter()
            .filter_map(|&i| {
                let r = &self.cache.iter().rev().find(|c| c.trial == i)?.results;
                let s = r.segments.as_ref().filter(|s| !s.cycles.is_empty())?;
                Some((self.trials[i].label.as_str(), s.cycles.as_slice()))
            })
            .collect();
        if !segments.is_empty() && segments.len() == included.len() {
            let s = gaitlab::plot::session_curves_segments(&segments, multibody.toe_off_pct);
            if s.covers(&multibody) {
                return (s.with_muscles_of(&multibody), "Plug-in Gait segments");
            }
        }
        (multibody, "multibody model")
    }

    fn session_curves(&self) -> gaitlab::plot::SessionCurves {
        self.session_curves_of().0
    }

    /// The Gait Profile Score of the included, analysed trials (with a normative set).
    pub fn session_gps(&self) -> Option<Result<gaitlab::gps::Gps, String>> {
        let n = self.normative.as_deref()?;
        let curves = self.session_curves();
        if curves.trials == 0 {
            return None;
        }
        Some(gaitlab::gps::compute(&curves.curves, n).map_err(|e| e.to_string()))
    }

    /// Session view `w`: every included, analysed trial's results written as a batch output
    /// (`<out>/session/<trial>/`, summary tables, gps.csv) and the session report
    /// `<out>/session/report.html`, in the background.
    fn write_report(&mut self) {
        let mut items = Vec::new();
        for (i, e) in self.trials.iter().enumerate() {
            if !self.session_in[i] || self.session_cycles[i].is_none() {
                continue;
            }
            let (Some(trial), Some(c)) = (e.trial.clone(), self.cache.iter().rev().find(|c| c.trial == i)) else {
                continue;
            };
            items.push((e.arg.clone(), trial, c.results.clone(), e.effective.clone()));
        }
        if items.is_empty() {
            self.message = (
                "no analysed trial in the session: r analyses the included trials, then w writes the report".into(),
                Level::Warn,
            );
            return;
        }
        let dir = self.out_dir.join("session");
        let normative = self.normative.clone();
        let job = self.jobs.spawn(JobKind::Export, None, move |_| {
            let written = (|| -> gaitlab::error::Result<String> {
                let mut tasks = Vec::new();
                let mut runs = std::collections::BTreeMap::new();
                for (arg, trial, r, effective) in &items {
                    let mut id = gaitlab::export::safe_stem(&trial.name);
                    while tasks.iter().any(|t: &gaitlab::batch::Task| t.id == id) {
                        id.push('_');
                    }
                    gaitlab::export::write_run(&dir.join(&id), trial, r, effective)?;
                    runs.insert(id.clone(), "ran".to_string());
                    tasks.push(gaitlab::batch::Task {
                        id,
                        path: PathBuf::from(arg),
                    });
                }
                gaitlab::batch::write_tasks(&dir, &tasks)?;
                gaitlab::batch::merge(&dir, normative.as_deref(), &runs)?;
                let out = dir.join("report.html");
                gaitlab::report::write_session(
                    &dir,
                    &out,
                    &gaitlab::report::ReportOptions {
                        title: None,
                        normative: normative.as_deref(),
                        model: Default::default(),
                    },
                )?;
                Ok(format!(
                    "wrote the session report {} ({} trials)",
                    out.display(),
                    tasks.len()
                ))
            })();
            Outcome::Exported(written.map_err(|e| e.to_string()))
        });
        self.message = ("writing the session report…".into(), Level::Info);
        self.export_job = Some(job);
    }

    /// The session view's figure: the chosen variable over every cycle of the included,
    /// analysed trials.
    pub fn session_figure(&self) -> gaitlab::plot::Figure {
        let included = self.session_in.iter().filter(|b| **b).count();
        let (curves, model) = self.session_curves_of();
        let title = format!("{} of {included} included trials with cycles ({model})", curves.trials);
        gaitlab::plot::session_variable(&curves, self.normative.as_deref(), self.session_var, &title)
    }

    /// Cancel the running analysis.
    pub fn cancel(&mut self) {
        if let Some(j) = self.job.take() {
            j.cancel();
            self.message = ("analysis cancelled".into(), Level::Warn);
        }
        if let Some(j) = self.session_job.take() {
            j.cancel();
            let (ok, _, todo) = self.session_tally;
            self.message = (
                format!("session analysis cancelled ({ok} of {todo} trials analysed)"),
                Level::Warn,
            );
        }
    }

    /// What the status line says of the selected trial when the selection moves (never an
    /// earlier trial's message).
    pub fn selection_message(&self) -> (String, Level) {
        let e = self.entry();
        if let Some(err) = &e.failed {
            return (format!("{}: analysis failed: {err}", e.label), Level::Error);
        }
        if let Some(r) = self.cache.iter().rev().find(|c| c.trial == self.selected) {
            let n = r.results.warnings.len();
            return if n > 0 {
                (format!("{}: analysed · {n} warning(s) in report", e.label), Level::Warn)
            } else {
                (format!("{}: analysed", e.label), Level::Ok)
            };
        }
        match &e.qa {
            Qa::Pending => (format!("{}: checking…", e.label), Level::Info),
            Qa::Ok(s) => (format!("{}: {s} · Enter analyses", e.label), Level::Info),
            Qa::Warn(s) => (format!("{}: {s} · Enter analyses", e.label), Level::Warn),
            Qa::Static(s) => (format!("{}: {s}", e.label), Level::Info),
            Qa::Error(s) => (format!("{}: {s}", e.label), Level::Error),
        }
    }
    /// Handle one key press.
    pub fn key(&mut self, k: KeyEvent) {
        if let Some(buf) = &mut self.edit {
            match k.code {
                KeyCode::Enter => {
                    let text = buf.clone();
                    self.edit = None;
                    self.commit_text(&text);
                }
                KeyCode::Esc => {
                    self.edit = None;
                    self.message = ("edit abandoned".into(), Level::Info);
                }
                KeyCode::Backspace => {
                    buf.pop();
                }
                KeyCode::Char(c) if buf.len() < 24 => buf.push(c),
                _ => {}
            }
            return;
        }
        if self.help && self.help_typing {
            let search = self.help_search.get_or_insert_with(String::new);
            match k.code {
                KeyCode::Enter => self.help_typing = false,
                KeyCode::Esc => {
                    self.help_typing = false;
                    self.help_search = None;
                }
                KeyCode::Backspace => {
                    search.pop();
                }
                KeyCode::Char(c) if search.len() < 24 => search.push(c),
                _ => {}
            }
            self.help_scroll = 0;
            return;
        }
        if self.help && k.code == KeyCode::Char('/') {
            self.help_typing = true;
            self.help_search = Some(String::new());
            return;
        }
        let Some(a) = keys::action(&k) else { return };
        if self.help {
            match a {
                Action::Help | Action::Escape | Action::Quit => {
                    self.help = false;
                    if a == Action::Quit {
                        self.quit = true;
                    }
                }
                Action::Down => self.help_scroll = (self.help_scroll + 1).min(keys::BINDINGS.len().saturating_sub(1)),
                Action::Up => self.help_scroll = self.help_scroll.saturating_sub(1),
                Action::NextPage => {
                    self.help_scroll = (self.help_scroll + 10).min(keys::BINDINGS.len().saturating_sub(1))
                }
                Action::PrevPage => self.help_scroll = self.help_scroll.saturating_sub(10),
                _ => {}
            }
            return;
        }
        let fields = fields();
        let n_fields = fields.len();
        match a {
            Action::Quit => {
                self.cancel();
                self.quit = true;
            }
            Action::Help => {
                self.help = true;
                self.help_scroll = 0;
                self.help_search = None;
            }
            Action::Zoom => self.zoom = !self.zoom,
            Action::ShowModel(which) => self.toggle_model(which),
            Action::Escape => {}
            Action::FocusNext | Action::FocusPrev => {
                let order = [Focus::Trials, Focus::Settings, Focus::Plot];
                let i = order.iter().position(|f| *f == self.focus).unwrap_or(0);
                self.focus = order[if a == Action::FocusNext {
                    (i + 1) % 3
                } else {
                    (i + 2) % 3
                }];
            }
            Action::Up | Action::Down => {
                let d = if a == Action::Down { 1isize } else { -1 };
                match self.focus {
                    Focus::Trials => {
                        let before = self.selected;
                        self.selected = step(self.selected, d, self.trials.len());
                        if self.selected != before {
                            self.message = self.selection_message();
                        }
                    }
                    Focus::Settings => self.field = step(self.field, d, n_fields),
                    Focus::Plot => self.move_selection(d),
                }
            }
            Action::Left | Action::Right => {
                let fwd = a == Action::Right;
                match self.focus {
                    Focus::Settings if fields[self.field].is_choice() => {
                        let f = fields[self.field];
                        let r = step_choice(&mut self.trials[self.selected], f, fwd);
                        self.after_change(f, r);
                    }
                    Focus::Plot => self.move_selection(if fwd { 1 } else { -1 }),
                    _ => self.view = self.view.step(if fwd { 1 } else { -1 }),
                }
            }
            Action::Enter => self.enter(),
            Action::NextTab => self.set_view(self.view.step(1)),
            Action::PrevTab => self.set_view(self.view.step(-1)),
            Action::Tab(i) => self.set_view(View::ALL[i.min(View::ALL.len() - 1)]),
            Action::NextPage => self.page += 1,
            Action::PrevPage => self.page = self.page.saturating_sub(1),
            Action::Run if self.view.is_session() => self.run_session(),
            Action::Run => self.rerun_selected(),
            Action::Toggle => self.toggle(),
            Action::Cancel => self.cancel(),
            Action::WriteSubject if self.view.is_session() => self.write_report(),
            Action::WriteSubject => self.write_subject(),
            Action::KeepProtocol => self.keep_protocol(),
            Action::ExportView => self.export(false),
            Action::ExportAll => self.export(true),
            Action::Side => self.other_side(),
            Action::Theme => {
                let names = Theme::names();
                let i = names.iter().position(|n| *n == self.theme.name).unwrap_or(0);
                if let Ok(t) = Theme::load(names[(i + 1) % names.len()]) {
                    self.message = (format!("theme {}", t.name), Level::Info);
                    self.theme = t;
                }
            }
        }
    }

    /// Enter: analyse (trials), edit or step a field (settings).
    fn enter(&mut self) {
        let fields = fields();
        match self.focus {
            Focus::Trials => self.run_selected(),
            Focus::Settings => {
                let f = fields[self.field];
                if f.is_choice() {
                    let r = step_choice(&mut self.trials[self.selected], f, true);
                    self.after_change(f, r);
                } else if let Field::Subject(sf) = f {
                    self.edit = Some(sf.edit_text(&self.entry().given));
                    self.message = (
                        format!(
                            "{}: type the value{} — empty clears it; Enter applies, w writes the typed values into the manifest",
                            sf.label(),
                            if sf.keys().len() == 2 {
                                " (both legs, or right then left)"
                            } else {
                                ""
                            }
                        ),
                        Level::Info,
                    );
                } else {
                    let v = field_value(self.entry(), f);
                    self.edit = Some(v.trim_end_matches(" Hz").trim_end_matches(" s").to_string());
                }
            }
            Focus::Plot => {}
        }
    }

    /// Space: include / leave out the selected trial in the session view.
    fn toggle(&mut self) {
        if self.view.is_session() {
            let i = self.selected;
            self.session_in[i] = !self.session_in[i];
            let label = &self.trials[i].label;
            self.message = (
                format!(
                    "{label} {} the session mean",
                    if self.session_in[i] {
                        "included in"
                    } else {
                        "left out of"
                    }
                ),
                Level::Info,
            );
        } else {
            self.message = (
                "Space includes / leaves out a trial in the Session view".into(),
                Level::Info,
            );
        }
    }

    /// `s`: the same muscle of the other leg.
    fn other_side(&mut self) {
        // Right muscle k ↔ its left twin k_l (muscle lists with both legs).
        let keys = self
            .results()
            .map(|r| gaitlab::plot::muscle_keys(r))
            .unwrap_or_default();
        if let Some(key) = keys.get(self.muscle) {
            let twin = match key.strip_suffix("_l") {
                Some(right) => right.to_string(),
                None => format!("{key}_l"),
            };
            match keys.iter().position(|k| *k == twin) {
                Some(i) => {
                    self.muscle = i;
                    self.message = (twin, Level::Info);
                }
                None => {
                    self.message = (
                        "one leg's muscles only: set --muscles both (or [settings] muscles = \"both\")".into(),
                        Level::Info,
                    )
                }
            }
        }
    }

    fn set_view(&mut self, v: View) {
        self.view = v;
        self.page = 0;
    }

    fn move_selection(&mut self, d: isize) {
        if self.view.is_session() {
            // The clinical panel's variables, then the Movement Analysis Profile.
            let n = gaitlab::normative::panel_variables()
                .map(|v| v.len() + 1)
                .unwrap_or(1)
                .max(1);
            self.session_var = step(self.session_var, d, n);
        } else if self.view.lists_markers() {
            let n = self.results().map(|r| r.prepared.markers.len()).unwrap_or(1).max(1);
            self.marker = step(self.marker, d, n);
        } else if self.view.lists_findings() {
            let n = self.results().map(|r| r.qa.len()).unwrap_or(1).max(1);
            self.finding = step(self.finding, d, n);
        } else if self.view.lists_emg() {
            let n = self
                .results()
                .and_then(|r| r.emg.as_ref())
                .map(|e| e.traces.len())
                .unwrap_or(1)
                .max(1);
            self.emg_channel = step(self.emg_channel, d, n);
        } else if self.view.lists_muscles() {
            let n = self
                .results()
                .map(|r| gaitlab::plot::muscle_keys(r).len())
                .unwrap_or(1)
                .max(1);
            self.muscle = step(self.muscle, d, n);
        } else if d > 0 {
            self.page += 1;
        } else {
            self.page = self.page.saturating_sub(1);
        }
    }

    fn commit_text(&mut self, text: &str) {
        let Some(&f) = fields().get(self.field) else { return };
        let r = apply_text(&mut self.trials[self.selected], f, text);
        self.after_change(f, r);
    }

    /// After an edit: say what is now in force (or why the edit was refused, the value in
    /// force kept), then re-run what the change affects if the trial has been analysed.
    fn after_change(&mut self, f: Field, result: std::result::Result<(), String>) {
        if let Err(e) = result {
            let kept = field_value(self.entry(), f);
            self.message = (format!("refused: {e} — {} stays {kept}", f.label()), Level::Error);
            return;
        }
        let v = field_value(self.entry(), f);
        self.message = (format!("{} = {v}", f.label()), Level::Info);
        let analysed = self.shown.as_ref().is_some_and(|s| s.0 == self.selected)
            || self.job.as_ref().is_some_and(|j| j.trial == Some(self.selected));
        if matches!(f, Field::Subject(_)) {
            // The trial is read again with the value: nothing cached for it holds.
            let i = self.selected;
            self.cache.retain(|c| c.trial != i);
            if let Some(c) = self.session_cycles.get_mut(i) {
                *c = None;
            }
        }
        if analysed && f.rerun() != Rerun::Export {
            // run_selected re-uses the cached upstream results when only muscle,
            // optimization or EMG settings changed.
            self.run_selected();
        }
    }

    /// Show or hide one model's curves in the angle, moment and power charts.
    fn toggle_model(&mut self, which: crate::tui::keys::Model) {
        use crate::tui::keys::Model;
        let m = &mut self.models;
        let (flag, name) = match which {
            Model::Multibody => (&mut m.multibody, "multibody model (the thesis')"),
            Model::Segments => (&mut m.segments, "independent segments (Plug-in Gait)"),
            Model::Vendor => (&mut m.vendor, "vendor's own outputs"),
        };
        *flag = !*flag;
        let shown = if *flag { "shown" } else { "hidden" };
        let has = self.results().is_some_and(|r| match which {
            Model::Multibody => r.motion.is_some(),
            Model::Segments => r.segments.is_some(),
            Model::Vendor => !r.vendor.is_empty(),
        });
        let note = if has { "" } else { " (this trial has none)" };
        self.message = (format!("{name}: {shown}{note}"), Level::Info);
    }

    /// The figure of the current view.
    pub fn figure(&self, per_page: usize) -> Option<gaitlab::plot::Figure> {
        if self.view.is_session() {
            return Some(self.session_figure());
        }
        let r = self.results()?;
        let n = gaitlab::plot::muscle_keys(r).len();
        let end = self.muscle.saturating_add(per_page.max(1)).min(n);
        let sel: Vec<usize> = (self.muscle.min(end)..end).collect();
        let selected = if self.view.lists_findings() {
            self.finding
        } else if self.view.lists_emg() {
            self.emg_channel
        } else {
            self.marker
        };
        let mut fig = self.view.figure(r, selected, &sel);
        gaitlab::plot::show_models(&mut fig, self.models);
        Some(fig)
    }

    /// Export the current view (SVG) or everything, in a background job.
    /// `w`: the subject values typed for the selected trial into its manifest (a bare
    /// capture gets `<capture>.toml`, as `gaitlab init` writes it), in the background.
    /// Keep the generated protocol of the selected capture beside it (`P`).
    fn keep_protocol(&mut self) {
        let e = self.entry();
        let Some(protocol) = e.trial.as_ref().and_then(|t| t.protocol.clone()) else {
            self.message = ("the trial is not loaded, or has no protocol".into(), Level::Warn);
            return;
        };
        self.message = match gaitlab::session::keep_generated_protocol(Path::new(&e.arg), &protocol) {
            Ok(p) => (
                format!(
                    "wrote {}: edit it, then name it with --protocol or [markers] protocol",
                    p.display()
                ),
                Level::Ok,
            ),
            Err(err) => (err.to_string(), Level::Warn),
        };
    }

    fn write_subject(&mut self) {
        let e = self.entry();
        if e.given.is_empty() {
            self.message = (
                "no subject values typed for this trial: nothing to write (Tab to the settings pane, then mass, height, …)".into(),
                Level::Info,
            );
            return;
        }
        if e.arg == "demo" {
            self.message = ("the embedded demo has no manifest to write into".into(), Level::Warn);
            return;
        }
        let (path, given, index) = (PathBuf::from(&e.arg), e.given.clone(), self.selected);
        let job = self
            .jobs
            .spawn(JobKind::Export, Some(index), move |_| Outcome::SubjectWritten {
                index,
                result: gaitlab::session::write_subject(&path, &given).map_err(|e| e.to_string()),
            });
        self.message = ("writing the subject values…".into(), Level::Info);
        self.export_job = Some(job);
    }

    fn export(&mut self, all: bool) {
        let Some(r) = self.results().cloned() else {
            self.message = (
                "nothing to export yet: analyse the trial first (Enter)".into(),
                Level::Warn,
            );
            return;
        };
        let Some(trial) = self.entry().trial.clone() else {
            self.message = ("the trial is not loaded".into(), Level::Error);
            return;
        };
        let mut effective = self.entry().effective.clone();
        effective.settings.export = gaitlab::settings::ExportOptions {
            svg: true,
            saga: true,
            sto: true,
            c3d: true,
            ..effective.settings.export
        };
        let dir = self.out_dir.join(gaitlab::export::safe_stem(&trial.name));
        // The figure is built here (it is what the screen shows); the files are written by the job.
        let figure = if all {
            None
        } else {
            let per = self.panels_per_page.lock().map(|p| *p).unwrap_or(1);
            match self.figure(if self.view.lists_muscles() { per } else { usize::MAX }) {
                Some(mut fig) if !fig.panels.is_empty() => {
                    if self.view.lists_markers() || self.view.lists_muscles() || self.view.lists_emg() {
                        // Name the selection in the file.
                        if let Some(p) = fig.panels.first() {
                            fig.key = format!("{}_{}", fig.key, gaitlab::export::safe_stem(&p.title));
                        }
                    }
                    Some(fig)
                }
                _ => {
                    self.message = ("no figure for this view".into(), Level::Warn);
                    return;
                }
            }
        };
        let job = self.jobs.spawn(JobKind::Export, Some(self.selected), move |_| {
            let written = match figure {
                None => gaitlab::export::write_run(&dir, &trial, &r, &effective)
                    .map(|f| format!("exported {} files to {}", f.len(), dir.display())),
                Some(fig) => gaitlab::export::svg::write_figures(
                    &dir.join("figures"),
                    &[fig],
                    effective.settings.export.figure_width_mm,
                )
                .map(|f| f.first().map(|p| format!("wrote {}", p.display())).unwrap_or_default()),
            };
            Outcome::Exported(written.map_err(|e| e.to_string()))
        });
        self.message = ("exporting…".into(), Level::Info);
        self.export_job = Some(job);
    }
}

fn step(i: usize, d: isize, n: usize) -> usize {
    if n == 0 {
        return 0;
    }
    ((i as isize + d).rem_euclid(n as isize)) as usize
}

fn short_label(arg: &str) -> String {
    let p = Path::new(arg);
    let name = p
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| arg.into());
    match (name.as_str(), p.parent().and_then(|d| d.file_name())) {
        ("trial.toml", Some(d)) => d.to_string_lossy().to_string(),
        _ => name,
    }
}
