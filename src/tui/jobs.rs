//! Background jobs of the TUI and the one event channel the UI thread listens to.
//!
//! Everything slow — loading a trial, checking it, analysing it, exporting — runs as a job
//! on its own thread; the UI thread only handles [`Event`]s and draws. A job reports
//! progress and its outcome as events on the same channel as the keys and ticks. A panic
//! inside a job is caught and arrives as [`Outcome::Panicked`], so the UI stays usable.

use crossterm::event::KeyEvent;
use gaitlab::context::{Context, Progress};
use gaitlab::pipeline::{Results, Settings};
use gaitlab::trial::Trial;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::thread::ThreadId;

/// What a job does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JobKind {
    /// Load and check every trial of the list.
    Check,
    /// Load one trial (and analyse it).
    Analyse,
    /// Re-run only the muscle and optimization stages.
    Optimize,
    /// Re-read the EMG and score the solutions in hand against it (an EMG edit without the
    /// EMG-informed mode).
    Rescore,
    /// Write files.
    Export,
    /// Analyse every included trial of the session view.
    Session,
}

impl JobKind {
    /// Words for the status line.
    pub fn name(self) -> &'static str {
        match self {
            JobKind::Check => "checking",
            JobKind::Analyse => "analysing",
            JobKind::Optimize => "optimization only",
            JobKind::Rescore => "EMG only",
            JobKind::Export => "exporting",
            JobKind::Session => "analysing the session",
        }
    }
}

/// Quality status of a trial from `check`.
#[derive(Debug, Clone, PartialEq)]
pub enum Qa {
    Pending,
    Ok(String),
    Warn(String),
    Error(String),
    /// A static (calibration) trial: paired with its walks, not analysed on its own.
    Static(String),
}

/// What a job hands back.
#[derive(Debug)]
pub enum Outcome {
    /// One trial of a check job (a check job sends one per trial, then `Finished`).
    Checked {
        index: usize,
        qa: Qa,
        trial: Option<Arc<Trial>>,
    },
    /// An analysis (or optimization-only re-run): the trial as loaded, the settings used.
    Analysed {
        index: usize,
        trial: Arc<Trial>,
        settings: Box<Settings>,
        results: Result<Box<Results>, String>,
    },
    /// Trial `index` could not be loaded.
    LoadFailed { index: usize, error: String },
    /// Subject values written into trial `index`'s manifest (its path), or why not.
    SubjectWritten {
        index: usize,
        result: Result<std::path::PathBuf, String>,
    },
    /// An export: what was written, or why not.
    Exported(Result<String, String>),
    /// The job ended without a result of its own (a check job that has sent them all).
    Finished,
    /// The job panicked: its message.
    Panicked(String),
}

/// Everything the UI thread reacts to, on one channel.
#[derive(Debug)]
pub enum Event {
    Key(KeyEvent),
    /// A termination signal (SIGTERM, SIGHUP, SIGINT, SIGQUIT): quit, restoring the terminal.
    Signal(i32),
    /// Redraw while a job runs (elapsed time, progress bar).
    Tick,
    /// Progress of job `id`.
    Progress {
        id: u64,
        progress: Progress,
    },
    /// A partial outcome of job `id` (it goes on).
    Partial {
        id: u64,
        outcome: Outcome,
    },
    /// Job `id` ended on thread `thread`.
    Done {
        id: u64,
        kind: JobKind,
        thread: ThreadId,
        outcome: Outcome,
    },
}

/// A running job as the UI sees it.
#[derive(Debug)]
pub struct Job {
    pub id: u64,
    pub kind: JobKind,
    /// The trial it works on (None for a check of every trial).
    pub trial: Option<usize>,
    pub started: std::time::Instant,
    pub cancel: Arc<AtomicBool>,
    pub last: Option<Progress>,
}

impl Job {
    /// Ask the job to stop (it checks between frames); its outcome is then ignored.
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }
}

/// What a job's work may use: the pipeline context and a way to send partial outcomes.
pub struct JobScope<'a> {
    pub ctx: Context<'a>,
    partial: &'a dyn Fn(Outcome),
}

impl JobScope<'_> {
    /// Send an outcome before the job ends.
    pub fn partial(&self, o: Outcome) {
        (self.partial)(o)
    }
}

/// Starts jobs that report on the event channel.
#[derive(Debug)]
pub struct Jobs {
    tx: Sender<Event>,
    next: u64,
}

impl Jobs {
    /// Jobs reporting on `tx`.
    pub fn new(tx: Sender<Event>) -> Jobs {
        Jobs { tx, next: 1 }
    }

    /// Run `work` on a new thread; its progress, partial outcomes and final outcome (or
    /// its panic) arrive as events.
    pub fn spawn(
        &mut self,
        kind: JobKind,
        trial: Option<usize>,
        work: impl FnOnce(&JobScope) -> Outcome + Send + 'static,
    ) -> Job {
        let id = self.next;
        self.next += 1;
        let cancel = Arc::new(AtomicBool::new(false));
        let (tx, flag) = (self.tx.clone(), cancel.clone());
        let spawned = std::thread::Builder::new()
            .name(format!("{JOB_THREAD_PREFIX}{id}"))
            .spawn(move || {
                let progress = |p: Progress| {
                    let _ = tx.send(Event::Progress { id, progress: p });
                };
                let partial = |o: Outcome| {
                    let _ = tx.send(Event::Partial { id, outcome: o });
                };
                let scope = JobScope {
                    ctx: Context::with_callback(&progress, &flag),
                    partial: &partial,
                };
                let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(&scope)))
                    .unwrap_or_else(|p| Outcome::Panicked(panic_message(p.as_ref())));
                let _ = tx.send(Event::Done {
                    id,
                    kind,
                    thread: std::thread::current().id(),
                    outcome,
                });
            });
        if let Err(e) = spawned {
            let _ = self.tx.send(Event::Done {
                id,
                kind,
                thread: std::thread::current().id(),
                outcome: Outcome::Panicked(format!("the job could not start: {e}")),
            });
        }
        Job {
            id,
            kind,
            trial,
            started: std::time::Instant::now(),
            cancel,
            last: None,
        }
    }
}

/// Job threads are named with this prefix (the TUI's panic hook leaves the terminal alone
/// for them: their panics are caught and shown).
pub const JOB_THREAD_PREFIX: &str = "gaitlab-job-";

/// Whether the current thread is a job thread.
pub fn on_job_thread() -> bool {
    std::thread::current()
        .name()
        .is_some_and(|n| n.starts_with(JOB_THREAD_PREFIX))
}

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".into()
    }
}
