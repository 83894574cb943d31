//! What every stage receives besides its inputs and settings: where to report progress and
//! whether the user has cancelled. One value, passed down the chain (no closures, no globals).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;

pub use crate::warning::Stage;
use crate::warning::Warning;
use std::sync::Mutex;

/// A progress report.
#[derive(Debug, Clone)]
pub struct Progress {
    pub stage: Stage,
    pub done: usize,
    pub total: usize,
    pub message: String,
}

/// Where progress goes.
#[derive(Clone, Copy)]
enum Sink<'a> {
    None,
    Channel(&'a Sender<Progress>),
    Callback(&'a (dyn Fn(Progress) + Sync)),
}

impl std::fmt::Debug for Sink<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Sink::None => "none",
            Sink::Channel(_) => "channel",
            Sink::Callback(_) => "callback",
        })
    }
}

/// Progress channel and cancel flag of one run, and the data it reads.
#[derive(Debug, Clone, Copy)]
pub struct Context<'a> {
    progress: Sink<'a>,
    cancel: &'a AtomicBool,
    /// The data tables (model, protocols, muscles), each parsed once per source.
    pub data: &'a crate::data::Data,
    /// Where the stages' warnings go (none: dropped, e.g. the runs of each cycle).
    warnings: Option<&'a Warnings>,
    /// Worker threads a stage may use for independent per-frame work (≥ 1).
    pub threads: usize,
}

static NEVER: AtomicBool = AtomicBool::new(false);

impl<'a> Context<'a> {
    /// A context reporting to `progress` (if any) and watching `cancel`; as many worker
    /// threads as the machine has cores.
    pub fn new(progress: Option<&'a Sender<Progress>>, cancel: &'a AtomicBool) -> Context<'a> {
        Context {
            progress: progress.map_or(Sink::None, Sink::Channel),
            cancel,
            data: crate::data::Data::process(),
            warnings: None,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        }
    }
    /// A context that hands every progress report to `report` (e.g. onto an event channel).
    pub fn with_callback(report: &'a (dyn Fn(Progress) + Sync), cancel: &'a AtomicBool) -> Context<'a> {
        Context {
            progress: Sink::Callback(report),
            ..Context::new(None, cancel)
        }
    }
    /// No progress, never cancelled (tests, benchmarks, batch code that does not report).
    pub fn silent() -> Context<'static> {
        Context::new(None, &NEVER)
    }
    /// The same context reading `data` (e.g. a user's tables) instead of the process's.
    pub fn with_data(mut self, data: &'a crate::data::Data) -> Context<'a> {
        self.data = data;
        self
    }
    /// The same context collecting the stages' warnings into `sink`.
    pub fn with_warnings(mut self, sink: &'a Warnings) -> Context<'a> {
        self.warnings = Some(sink);
        self
    }
    /// Report a warning (dropped when nobody collects them).
    pub fn warn(&self, w: Warning) {
        if let Some(sink) = self.warnings {
            sink.push(w);
        }
    }
    /// Report several warnings, in order.
    pub fn warn_all(&self, ws: impl IntoIterator<Item = Warning>) {
        for w in ws {
            self.warn(w);
        }
    }
    /// The same context limited to `threads` worker threads.
    pub fn with_threads(mut self, threads: usize) -> Context<'a> {
        self.threads = threads.max(1);
        self
    }
    /// The same cancel flag and data, no progress, no warnings, one thread: for work run
    /// side by side (cycles, trials of a batch) whose own reports would interleave.
    pub fn quiet(&self) -> Context<'a> {
        Context {
            progress: Sink::None,
            cancel: self.cancel,
            data: self.data,
            warnings: None,
            threads: 1,
        }
    }
    /// Whether the user asked to stop.
    pub fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
    /// Report progress (dropped when nobody listens).
    pub fn report(&self, stage: Stage, done: usize, total: usize, message: impl Into<String>) {
        let p = || Progress {
            stage,
            done,
            total,
            message: message.into(),
        };
        match self.progress {
            Sink::None => {}
            Sink::Channel(tx) => {
                let _ = tx.send(p());
            }
            Sink::Callback(f) => f(p()),
        }
    }
    /// Per-frame hook of a loop: report every `every` frames, and answer false once
    /// cancelled.
    pub fn tick(&self, stage: Stage, done: usize, total: usize, every: usize, message: &str) -> bool {
        if done.is_multiple_of(every.max(1)) {
            self.report(stage, done, total, message);
        }
        !self.cancelled()
    }
}

/// The warnings a run's stages report, in the order they were reported.
#[derive(Debug, Default)]
pub struct Warnings(Mutex<Vec<Warning>>);

impl Warnings {
    /// An empty collector.
    pub fn new() -> Warnings {
        Warnings::default()
    }
    fn push(&self, w: Warning) {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).push(w);
    }
    /// Everything collected so far (the collector is left empty).
    pub fn take(&self) -> Vec<Warning> {
        std::mem::take(&mut *self.0.lock().unwrap_or_else(|e| e.into_inner()))
    }
}
