//! gaitlab — inverse dynamic analysis of human gait: a 16-segment Cartesian multibody
//! model driven by marker data, determinate inverse dynamics with Lagrange multipliers,
//! and static optimization of 43 Hill-type muscles per leg.
//!
//! # The API
//!
//! The names re-exported here are the library's entry points; the modules below hold the
//! stages themselves (in pipeline order: [`trial`] → [`signal`] → [`protocol`] →
//! [`kinematics`] → [`dynamics`] → [`muscle`] → [`optim`] → [`export`]), public so that a
//! researcher can call one stage on its own, as the tests do. Helpers used only inside the
//! crate are `pub(crate)`. The command line and the TUI are the binary's own modules, thin
//! shells over this API.
//!
//! ```no_run
//! use gaitlab::{Context, Settings, load_trial, run_in, settings_for, TrialSource};
//! let trial = load_trial(&TrialSource::from_arg("demo")?, &Default::default())?;
//! let effective = settings_for(&trial, &[])?; // defaults, then the manifest's [settings]
//! let results = run_in(&Context::silent(), &trial, &effective.settings)?;
//! gaitlab::export::write_run("out".as_ref(), &trial, &results, &effective)?;
//! # Ok::<(), gaitlab::Error>(())
//! ```

// `!(x > 0.0)` is used on purpose to reject NaN along with non-positive values, and
// index loops read better than iterator chains in the matrix code.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]
// No panics on user input: unwrap/expect/panic outside tests are flagged (clippy runs with
// no warnings allowed); each remaining one is allowed where it stands, with its reason.
#![cfg_attr(not(test), warn(clippy::unwrap_used, clippy::expect_used, clippy::panic))]
#![forbid(unsafe_code)]

pub mod batch;
pub mod check;
pub mod context;
pub(crate) mod cutoff;
pub mod cycles;
pub mod data;
pub mod demo;
pub mod dynamics;
pub mod emg;
pub mod error;
pub mod export;
pub mod gps;
pub mod io;
pub mod kinematics;
pub mod math;
pub mod model;
pub mod multibody;
pub mod muscle;
pub mod normative;
pub mod optim;
pub mod pipeline;
pub mod plot;
pub mod protocol;
pub mod report;
pub mod segments;
pub mod session;
pub mod settings;
pub mod signal;
pub mod spm;
pub mod trial;
pub mod vendor;
pub mod warning;

/// Running an analysis: the context (progress, cancellation, data, warnings), the stage
/// chain and what it returns.
pub use context::{Context, Progress, Stage, Warnings};
pub use error::{Error, Result};
pub use pipeline::{Results, optimize_in, prepare_in, run, run_in, settings_for, validate_for};
/// The settings of a run and where each value came from.
pub use settings::{Effective, Layer, Layers, Origin, Preset, Settings};
/// Opening trials: manifests, folders, bare C3D files, the demo.
pub use trial::{Trial, TrialSource, load_trial};
/// What `gaitlab check` reports, and writing every output of a run.
pub use {check::check_in, export::write_run};
