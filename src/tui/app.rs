//! TUI state and behaviour, separate from drawing: the trial list with QA, per-trial
//! settings edited and validated, the view and selections, and the background worker that
//! runs the pipeline (progress through a channel, cancellable, results cached per trial and
//! settings; a change of muscle or optimization settings re-runs only the optimization).

use super::keys::{self, Action};
use super::theme::Theme;
use crate::error::Result;
use crate::optim::CostChoice;
use crate::pipeline::{Progress, Results, Settings};
use crate::trial::{CycleRequest, Trial};
use crossterm::event::{KeyCode, KeyEvent};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// The plot views, in tab order.
pub const VIEWS: [&str; 10] = [
    "Markers",
    "GRF",
    "Angles",
    "Moments",
    "Reactions",
    "Residuals",
    "Activations",
    "Forces",
    "Moment arms",
    "SO status",
];

/// Views that list the muscles.
pub fn is_muscle_view(v: usize) -> bool {
    (6..=8).contains(&v)
}

/// Which pane takes the arrow keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Focus {
    Trials,
    Settings,
    Plot,
}

/// Quality status of a trial from `check`.
#[derive(Debug, Clone, PartialEq)]
pub enum Qa {
    Pending,
    Ok(String),
    Warn(String),
    Error(String),
}

/// A trial in the list.
#[derive(Debug, Clone)]
pub struct TrialEntry {
    /// What to open ("demo" or a path).
    pub arg: String,
    pub label: String,
    pub qa: Qa,
    pub trial: Option<Arc<Trial>>,
    /// The trial's settings (from its manifest, then edited).
    pub settings: Settings,
    pub cycle: CycleRequest,
}

/// A settings field of the settings pane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    MarkerCutoff,
    ForceCutoff,
    Cost,
    F0Scale,
    Reserves,
    Passive,
    Cycle,
}

/// Fields in display order.
pub const FIELDS: [Field; 7] = [
    Field::MarkerCutoff,
    Field::ForceCutoff,
    Field::Cost,
    Field::F0Scale,
    Field::Reserves,
    Field::Passive,
    Field::Cycle,
];

impl Field {
    /// Label in the settings pane.
    pub fn label(self) -> &'static str {
        match self {
            Field::MarkerCutoff => "marker cut-off",
            Field::ForceCutoff => "force cut-off",
            Field::Cost => "cost",
            Field::F0Scale => "F0 scale",
            Field::Reserves => "reserves",
            Field::Passive => "passive",
            Field::Cycle => "cycle",
        }
    }
    /// Choices cycle with ← → / Enter; the others are typed.
    pub fn is_choice(self) -> bool {
        matches!(self, Field::Cost | Field::Reserves | Field::Passive)
    }
    /// Whether a change needs everything re-run (else only the optimization).
    pub fn from_filtering(self) -> bool {
        matches!(self, Field::MarkerCutoff | Field::ForceCutoff | Field::Cycle)
    }
}

fn cutoff_text(c: Option<f64>) -> String {
    c.map(|v| format!("{v} Hz")).unwrap_or_else(|| "none".into())
}

/// Current value of a field as shown.
pub fn field_value(e: &TrialEntry, f: Field) -> String {
    let s = &e.settings;
    match f {
        Field::MarkerCutoff => cutoff_text(s.signal.marker_cutoff_hz),
        Field::ForceCutoff => cutoff_text(s.signal.force_cutoff_hz),
        Field::Cost => format!("{:?}", s.optimization.cost).to_lowercase(),
        Field::F0Scale => format!("{}", s.muscles.f0_scale),
        Field::Reserves => if s.optimization.reserves { "on" } else { "off" }.into(),
        Field::Passive => if s.muscles.passive { "on" } else { "off" }.into(),
        Field::Cycle => match (e.cycle.start_s, e.cycle.end_s) {
            (Some(a), Some(b)) => format!("{a}-{b} s"),
            _ => "auto".into(),
        },
    }
}

/// Apply a typed value to a field, validating it (the entry is unchanged on error).
pub fn apply_text(e: &mut TrialEntry, f: Field, text: &str) -> std::result::Result<(), String> {
    let t = text.trim().trim_end_matches("Hz").trim_end_matches('s').trim();
    let mut s = e.settings.clone();
    let mut cycle = e.cycle;
    let number = |what: &str| -> std::result::Result<f64, String> {
        t.parse::<f64>()
            .map_err(|_| format!("{what}: '{}' is not a number", text.trim()))
    };
    match f {
        Field::MarkerCutoff | Field::ForceCutoff => {
            let v = if t.eq_ignore_ascii_case("none") {
                None
            } else {
                let v = number(f.label())?;
                if !(v > 0.0) {
                    return Err(format!("{}: must be > 0 Hz or none", f.label()));
                }
                Some(v)
            };
            if f == Field::MarkerCutoff {
                s.signal.marker_cutoff_hz = v;
            } else {
                s.signal.force_cutoff_hz = v;
            }
        }
        Field::F0Scale => s.muscles.f0_scale = number("F0 scale")?,
        Field::Cycle => {
            if t.eq_ignore_ascii_case("auto") || t.is_empty() {
                cycle = CycleRequest::default();
            } else {
                let parts: Vec<&str> = t.split(['-', ' ', ',']).filter(|p| !p.is_empty()).collect();
                let v: Vec<f64> = parts.iter().filter_map(|p| p.parse().ok()).collect();
                if parts.len() != 2 || v.len() != 2 || !(v[0] >= 0.0 && v[1] > v[0]) {
                    return Err(format!(
                        "cycle: '{}' — expected auto or start-end in seconds, e.g. 1.1-2.2",
                        text.trim()
                    ));
                }
                cycle = CycleRequest {
                    start_s: Some(v[0]),
                    end_s: Some(v[1]),
                };
            }
        }
        _ => return Err(format!("{} is a choice: use ← →", f.label())),
    }
    s.validate().map_err(|e| e.to_string())?;
    e.settings = s;
    e.cycle = cycle;
    Ok(())
}

/// Step a choice field.
pub fn step_choice(e: &mut TrialEntry, f: Field, forward: bool) {
    let s = &mut e.settings;
    match f {
        Field::Cost => {
            let all = [CostChoice::None, CostChoice::Sinmf, CostChoice::Ciams, CostChoice::Both];
            let i = all.iter().position(|c| *c == s.optimization.cost).unwrap_or(1);
            let j = if forward { (i + 1) % 4 } else { (i + 3) % 4 };
            s.optimization.cost = all[j];
        }
        Field::Reserves => s.optimization.reserves = !s.optimization.reserves,
        Field::Passive => s.muscles.passive = !s.muscles.passive,
        _ => {}
    }
}

/// Message severity of the status line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Ok,
    Warn,
    Error,
}

/// Messages from background threads.
pub enum Msg {
    Checked {
        index: usize,
        qa: Qa,
        trial: Option<Arc<Trial>>,
    },
    Done {
        job: u64,
        result: std::result::Result<Box<Results>, String>,
    },
}

/// A running analysis.
pub struct Job {
    pub id: u64,
    pub trial: usize,
    pub key: String,
    pub started: Instant,
    pub cancel: Arc<AtomicBool>,
    pub progress: Receiver<Progress>,
    pub last: Option<Progress>,
    /// Only the optimization is re-run.
    pub optimize_only: bool,
}

/// Everything the TUI shows.
pub struct App {
    pub trials: Vec<TrialEntry>,
    pub selected: usize,
    pub focus: Focus,
    pub view: usize,
    pub page: usize,
    pub field: usize,
    /// Text being typed into a settings field.
    pub edit: Option<String>,
    pub marker: usize,
    pub muscle: usize,
    /// Results on screen: (trial index, settings key, results).
    pub shown: Option<(usize, String, Arc<Results>)>,
    cache: Vec<(usize, String, Arc<Results>)>,
    pub job: Option<Job>,
    next_job: u64,
    tx: Sender<Msg>,
    rx: Receiver<Msg>,
    pub message: (String, Level),
    pub help: bool,
    pub theme: Theme,
    pub out_dir: PathBuf,
    pub quit: bool,
    pub started: Instant,
    /// Time of the first drawn frame since start (ms).
    pub first_frame_ms: Option<f64>,
    /// Set by the drawing code: chart panels that fit on one page.
    pub panels_per_page: Arc<Mutex<usize>>,
}

fn settings_key(s: &Settings, c: &CycleRequest) -> String {
    serde_json::to_string(&(s, c)).unwrap_or_default()
}

/// The part of the key that the optimization does not touch.
fn upstream_key(s: &Settings, c: &CycleRequest) -> String {
    serde_json::to_string(&(&s.signal, &s.kinematics, &s.dynamics, c)).unwrap_or_default()
}

/// Default settings of a trial: the defaults overridden by its manifest's [settings].
pub fn trial_settings(t: &Trial) -> Settings {
    let mut s = Settings::default();
    if let Some(c) = t.settings.marker_cutoff_hz {
        s.signal.marker_cutoff_hz = c;
    }
    if let Some(c) = t.settings.force_cutoff_hz {
        s.signal.force_cutoff_hz = c;
    }
    s
}

fn load(arg: &str) -> Result<Trial> {
    let src = crate::trial::TrialSource::from_arg(arg)?;
    crate::trial::load_trial(&src, &Default::default())
}

/// Trials to list: "demo" first, then manifests (.toml with a [markers] table) and .c3d
/// files found under each path (folders searched three levels deep, hidden folders and
/// `target` skipped).
pub fn discover(paths: &[PathBuf]) -> Vec<String> {
    fn walk(dir: &Path, depth: usize, out: &mut Vec<PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else { return };
        let mut entries: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
        entries.sort();
        for p in entries {
            let name = p
                .file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default();
            if p.is_dir() {
                if depth > 0 && !name.starts_with('.') && name != "target" && name != "node_modules" {
                    walk(&p, depth - 1, out);
                }
            } else if is_trial_file(&p) {
                out.push(p);
            }
        }
    }
    let mut found = Vec::new();
    for p in paths {
        if p.is_dir() {
            walk(p, 3, &mut found);
        } else {
            found.push(p.clone());
        }
    }
    let mut out = vec!["demo".to_string()];
    for p in found {
        let s = p.display().to_string();
        if !out.contains(&s) && out.len() < 200 {
            out.push(s);
        }
    }
    out
}

fn is_trial_file(p: &Path) -> bool {
    match p.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()) {
        Some(e) if e == "c3d" => true,
        // A manifest names its marker file: [markers] file = "…" (protocols have no file).
        Some(e) if e == "toml" => std::fs::read_to_string(p)
            .ok()
            .and_then(|t| toml::from_str::<toml::Table>(&t).ok())
            .and_then(|t| t.get("markers").and_then(|m| m.get("file")).map(|_| ()))
            .is_some(),
        _ => false,
    }
}

impl App {
    /// A new app over a list of trial arguments (see [`discover`]).
    pub fn new(trials: Vec<String>, theme: Theme, out_dir: PathBuf) -> App {
        let (tx, rx) = channel();
        let entries = trials
            .into_iter()
            .map(|arg| TrialEntry {
                label: if arg == "demo" {
                    "demo (embedded)".to_string()
                } else {
                    short_label(&arg)
                },
                arg,
                qa: Qa::Pending,
                trial: None,
                settings: Settings::default(),
                cycle: CycleRequest::default(),
            })
            .collect();
        App {
            trials: entries,
            selected: 0,
            focus: Focus::Trials,
            view: 3,
            page: 0,
            field: 0,
            edit: None,
            marker: 0,
            muscle: 0,
            shown: None,
            cache: Vec::new(),
            job: None,
            next_job: 1,
            tx,
            rx,
            message: (
                "Enter analyses the selected trial · ? lists every key".into(),
                Level::Info,
            ),
            help: false,
            theme,
            out_dir,
            quit: false,
            started: Instant::now(),
            first_frame_ms: None,
            panels_per_page: Arc::new(Mutex::new(1)),
        }
    }

    /// Check every trial on a background thread (loads them too).
    pub fn start_checks(&self) {
        let args: Vec<String> = self.trials.iter().map(|t| t.arg.clone()).collect();
        let tx = self.tx.clone();
        std::thread::spawn(move || {
            for (index, arg) in args.iter().enumerate() {
                let (qa, trial) = match load(arg) {
                    Ok(t) => {
                        let s = trial_settings(&t);
                        let qa = match crate::check::check(&t, &s.signal) {
                            Ok(r) if !r.ok => Qa::Error(r.errors.join("; ")),
                            Ok(r) if !r.warnings.is_empty() => Qa::Warn(format!(
                                "{} frames at {} Hz; {} warning(s): {}",
                                r.frames,
                                r.marker_rate_hz,
                                r.warnings.len(),
                                r.warnings[0]
                            )),
                            Ok(r) => Qa::Ok(format!(
                                "{} frames at {} Hz, {} plate(s)",
                                r.frames,
                                r.marker_rate_hz,
                                r.plates.len()
                            )),
                            Err(e) => Qa::Error(e.to_string()),
                        };
                        (qa, Some(Arc::new(t)))
                    }
                    Err(e) => (Qa::Error(e.to_string()), None),
                };
                if tx.send(Msg::Checked { index, qa, trial }).is_err() {
                    return;
                }
            }
        });
    }

    /// The selected trial's entry.
    pub fn entry(&self) -> &TrialEntry {
        &self.trials[self.selected]
    }

    /// Results of the selected trial on screen, if any.
    pub fn results(&self) -> Option<&Arc<Results>> {
        self.shown.as_ref().filter(|s| s.0 == self.selected).map(|s| &s.2)
    }

    /// Drain messages from the workers (non-blocking).
    pub fn poll(&mut self) {
        while let Ok(m) = self.rx.try_recv() {
            match m {
                Msg::Checked { index, qa, trial } => {
                    if let Some(e) = self.trials.get_mut(index) {
                        if e.trial.is_none() {
                            if let Some(t) = &trial {
                                e.settings = trial_settings(t);
                                e.cycle = t.cycle;
                            }
                            e.trial = trial;
                        }
                        e.qa = qa;
                    }
                }
                Msg::Done { job, result } => {
                    let Some(j) = self.job.take_if(|j| j.id == job) else {
                        continue;
                    };
                    let secs = j.started.elapsed().as_secs_f64();
                    match result {
                        Ok(r) => {
                            let r = Arc::new(*r);
                            let warn = r.warnings.len();
                            self.cache.retain(|c| !(c.0 == j.trial && c.1 == j.key));
                            self.cache.push((j.trial, j.key.clone(), r.clone()));
                            if self.cache.len() > 12 {
                                self.cache.remove(0);
                            }
                            self.shown = Some((j.trial, j.key, r));
                            let what = if j.optimize_only {
                                "optimization re-run"
                            } else {
                                "analysed"
                            };
                            self.message = (
                                format!(
                                    "{what} in {secs:.1} s{}",
                                    if warn > 0 {
                                        format!(" · {warn} warning(s) in report")
                                    } else {
                                        String::new()
                                    }
                                ),
                                if warn > 0 { Level::Warn } else { Level::Ok },
                            );
                        }
                        Err(e) => self.message = (e, Level::Error),
                    }
                }
            }
        }
        if let Some(j) = &mut self.job {
            while let Ok(p) = j.progress.try_recv() {
                j.last = Some(p);
            }
        }
    }

    /// Load trial `index` now if the background check has not yet (its manifest sets the
    /// default settings, so a run must not start before).
    pub fn ensure_loaded(&mut self, index: usize) -> bool {
        let e = &mut self.trials[index];
        if e.trial.is_some() {
            return true;
        }
        match load(&e.arg) {
            Ok(t) => {
                e.settings = trial_settings(&t);
                e.cycle = t.cycle;
                e.trial = Some(Arc::new(t));
                true
            }
            Err(err) => {
                e.qa = Qa::Error(err.to_string());
                self.message = (err.to_string(), Level::Error);
                false
            }
        }
    }

    /// Start (or re-use) the analysis of the selected trial with its settings.
    pub fn run_selected(&mut self) {
        let index = self.selected;
        if !self.ensure_loaded(index) {
            return;
        }
        let e = &self.trials[index];
        let key = settings_key(&e.settings, &e.cycle);
        if let Some(c) = self.cache.iter().find(|c| c.0 == index && c.1 == key) {
            self.shown = Some((index, key, c.2.clone()));
            self.message = (format!("{}: cached results for these settings", e.label), Level::Info);
            return;
        }
        let up = upstream_key(&e.settings, &e.cycle);
        let base = self
            .cache
            .iter()
            .rev()
            .find(|c| c.0 == index && upstream_key(&c.2.settings, &cycle_of(&c.1)) == up)
            .map(|c| c.2.clone());
        let settings = e.settings.clone();
        let cycle = e.cycle;
        let loaded = e.trial.clone().expect("loaded above");
        let label = e.label.clone();
        self.cancel();
        let cancel = Arc::new(AtomicBool::new(false));
        let (ptx, prx) = channel();
        let id = self.next_job;
        self.next_job += 1;
        let tx = self.tx.clone();
        let optimize_only = base.is_some();
        let c2 = cancel.clone();
        std::thread::spawn(move || {
            let result = (|| -> Result<Results> {
                if let Some(base) = base {
                    let mut r = (*base).clone();
                    crate::pipeline::optimize(&mut r, &settings, Some(&ptx), &c2)?;
                    return Ok(r);
                }
                let mut t = (*loaded).clone();
                t.cycle = cycle;
                crate::pipeline::run(&t, &settings, Some(&ptx), &c2)
            })();
            let _ = tx.send(Msg::Done {
                job: id,
                result: result.map(Box::new).map_err(|e| e.to_string()),
            });
        });
        self.message = (
            if optimize_only {
                "optimization only…".to_string()
            } else {
                format!("analysing {label}…")
            },
            Level::Info,
        );
        self.job = Some(Job {
            id,
            trial: index,
            key,
            started: Instant::now(),
            cancel,
            progress: prx,
            last: None,
            optimize_only,
        });
    }

    /// Cancel the running analysis.
    pub fn cancel(&mut self) {
        if let Some(j) = self.job.take() {
            j.cancel.store(true, Ordering::Relaxed);
            self.message = ("analysis cancelled".into(), Level::Warn);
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
        let Some(a) = keys::action(&k) else { return };
        if self.help {
            if matches!(a, Action::Help | Action::Escape | Action::Quit) {
                self.help = false;
                if a == Action::Quit {
                    self.quit = true;
                }
            }
            return;
        }
        let n_fields = FIELDS.len();
        match a {
            Action::Quit => {
                self.cancel();
                self.quit = true;
            }
            Action::Help => self.help = true,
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
                    Focus::Trials => self.selected = step(self.selected, d, self.trials.len()),
                    Focus::Settings => self.field = step(self.field, d, n_fields),
                    Focus::Plot => self.move_selection(d),
                }
            }
            Action::Left | Action::Right => {
                let fwd = a == Action::Right;
                match self.focus {
                    Focus::Settings if FIELDS[self.field].is_choice() => {
                        step_choice(&mut self.trials[self.selected], FIELDS[self.field], fwd);
                        self.after_change(FIELDS[self.field]);
                    }
                    Focus::Plot => self.move_selection(if fwd { 1 } else { -1 }),
                    _ => self.view = step(self.view, if fwd { 1 } else { -1 }, VIEWS.len()),
                }
            }
            Action::Enter => match self.focus {
                Focus::Trials => self.run_selected(),
                Focus::Settings => {
                    let f = FIELDS[self.field];
                    if f.is_choice() {
                        step_choice(&mut self.trials[self.selected], f, true);
                        self.after_change(f);
                    } else {
                        let v = field_value(self.entry(), f);
                        self.edit = Some(v.trim_end_matches(" Hz").trim_end_matches(" s").to_string());
                    }
                }
                Focus::Plot => {}
            },
            Action::NextTab => self.set_view((self.view + 1) % VIEWS.len()),
            Action::PrevTab => self.set_view((self.view + VIEWS.len() - 1) % VIEWS.len()),
            Action::Tab(i) => self.set_view(i.min(VIEWS.len() - 1)),
            Action::NextPage => self.page += 1,
            Action::PrevPage => self.page = self.page.saturating_sub(1),
            Action::Run => self.run_selected(),
            Action::Cancel => self.cancel(),
            Action::ExportView => self.export(false),
            Action::ExportAll => self.export(true),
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

    fn set_view(&mut self, v: usize) {
        self.view = v;
        self.page = 0;
    }

    fn move_selection(&mut self, d: isize) {
        if self.view == 0 {
            let n = self.results().map(|r| r.prepared.markers.len()).unwrap_or(1).max(1);
            self.marker = step(self.marker, d, n);
        } else if is_muscle_view(self.view) {
            let n = self
                .results()
                .map(|r| crate::plot::muscle_keys(r).len())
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
        let f = FIELDS[self.field];
        match apply_text(&mut self.trials[self.selected], f, text) {
            Ok(()) => self.after_change(f),
            Err(e) => self.message = (format!("refused: {e}"), Level::Error),
        }
    }

    fn after_change(&mut self, f: Field) {
        let v = field_value(self.entry(), f);
        self.message = (format!("{} = {v}", f.label()), Level::Info);
        // Re-run what the change affects, if this trial has been analysed.
        let analysed = self.shown.as_ref().is_some_and(|s| s.0 == self.selected)
            || self.job.as_ref().is_some_and(|j| j.trial == self.selected);
        if analysed {
            // run_selected re-uses the cached upstream results when only muscle or
            // optimization settings changed (`Field::from_filtering` is false).
            self.run_selected();
        }
    }

    /// The figure of the current view.
    pub fn figure(&self, per_page: usize) -> Option<crate::plot::Figure> {
        let r = self.results()?;
        let n = crate::plot::muscle_keys(r).len();
        let end = self.muscle.saturating_add(per_page.max(1)).min(n);
        let sel: Vec<usize> = (self.muscle.min(end)..end).collect();
        Some(match self.view {
            0 => crate::plot::marker(r, self.marker),
            1 => crate::plot::ground_reactions(r),
            2 => crate::plot::joint_angles(r),
            3 => crate::plot::joint_moments(r),
            4 => crate::plot::joint_reactions(r),
            5 => crate::plot::residuals(r),
            6 => crate::plot::activations(r, &sel),
            7 => crate::plot::muscle_forces(r, &sel),
            8 => crate::plot::moment_arms(r, &sel),
            _ => crate::plot::so_status(r),
        })
    }

    fn export(&mut self, all: bool) {
        let Some(r) = self.results().cloned() else {
            self.message = (
                "nothing to export yet: analyse the trial first (Enter)".into(),
                Level::Warn,
            );
            return;
        };
        let e = self.entry();
        let Some(trial) = e.trial.clone() else {
            self.message = ("the trial is not loaded".into(), Level::Error);
            return;
        };
        let dir = self.out_dir.join(crate::export::safe_stem(&trial.name));
        let result = if all {
            crate::export::write_run(
                &dir,
                &trial,
                &r,
                crate::export::ExportOptions {
                    svg: true,
                    saga: true,
                    sto: true,
                },
            )
            .map(|f| format!("exported {} files to {}", f.len(), dir.display()))
        } else {
            let per = *self.panels_per_page.lock().expect("lock");
            match self.figure(if is_muscle_view(self.view) { per } else { usize::MAX }) {
                Some(mut fig) => {
                    if self.view == 0 || is_muscle_view(self.view) {
                        // Name the selection in the file.
                        if let Some(p) = fig.panels.first() {
                            fig.key = format!("{}_{}", fig.key, crate::export::safe_stem(&p.title));
                        }
                    }
                    crate::export::svg::write_figures(&dir.join("figures"), &[fig])
                        .map(|f| format!("wrote {}", f[0].display()))
                }
                None => Ok("no figure for this view".into()),
            }
        };
        self.message = match result {
            Ok(m) => (m, Level::Ok),
            Err(e) => (format!("export failed: {e}"), Level::Error),
        };
    }
}

fn cycle_of(key: &str) -> CycleRequest {
    serde_json::from_str::<(serde_json::Value, CycleRequest)>(key)
        .map(|v| v.1)
        .unwrap_or_default()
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
