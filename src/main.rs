//! The `gaitlab` binary: the command line and the TUI, thin shells over the library (see
//! `gaitlab --help`).

// As the library: `!(x > 0.0)` rejects NaN along with non-positive values; no panics on
// user input outside tests.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]
#![cfg_attr(not(test), warn(clippy::unwrap_used, clippy::expect_used, clippy::panic))]
#![forbid(unsafe_code)]

mod cli;
mod tui;

fn main() {
    std::process::exit(cli::main());
}
