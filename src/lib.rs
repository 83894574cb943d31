//! gaitlab — inverse dynamic analysis of human gait: a 16-segment Cartesian multibody
//! model driven by marker data, determinate inverse dynamics with Lagrange multipliers,
//! and static optimization of 43 Hill-type muscles of the right leg.
//!
//! Stages, in pipeline order: [`trial`] → [`signal`] → [`model`] / [`protocol`] →
//! [`multibody`] → [`dynamics`] → [`muscle`] → [`optim`] → [`export`]; [`pipeline`]
//! strings them together for the [`cli`] and the [`tui`].

// `!(x > 0.0)` is used on purpose to reject NaN along with non-positive values, and
// index loops read better than iterator chains in the matrix code.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]
// No panics on user input: unwrap/expect/panic outside tests are flagged (clippy runs with
// no warnings allowed); each remaining one is allowed where it stands, with its reason.
#![cfg_attr(not(test), warn(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

pub mod batch;
pub mod check;
pub mod context;
pub mod cutoff;
pub mod cycles;
pub mod data;
pub mod demo;
pub mod dynamics;
pub mod emg;
pub mod error;
pub mod export;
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
pub mod session;
pub mod settings;
pub mod signal;
pub mod trial;
pub mod vendor;
pub mod warning;
