//! Command-line interface: `check`, `run`, `demo`, `bench`, `tui` (no command = TUI).

use crate::signal::SignalSettings;
use crate::trial::manifest::LoadOptions;
use crate::trial::{TrialSource, load_trial};
use clap::{Parser, Subcommand};
use std::path::PathBuf;

/// gaitlab — inverse dynamic analysis of human gait.
#[derive(Debug, Parser)]
#[command(name = "gaitlab", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// Trial-opening options shared by commands.
#[derive(Debug, Clone, clap::Args)]
pub struct TrialArgs {
    /// A trial manifest (.toml), a folder holding trial.toml, a .c3d, or "demo".
    pub trial: String,
    /// Body mass (kg), overriding the manifest or file.
    #[arg(long = "mass")]
    pub mass_kg: Option<f64>,
    /// Height (m), overriding the manifest or file.
    #[arg(long = "height")]
    pub height_m: Option<f64>,
    /// Marker low-pass cut-off in Hz, or "none" (default 4, or the manifest's [settings]).
    #[arg(long = "marker-cutoff", value_parser = crate::signal::cutoff_serde::parse)]
    pub marker_cutoff_hz: Option<Option<f64>>,
    /// Force low-pass cut-off in Hz, or "none" (default 10, or the manifest's [settings]).
    #[arg(long = "force-cutoff", value_parser = crate::signal::cutoff_serde::parse)]
    pub force_cutoff_hz: Option<Option<f64>>,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Report what a trial holds and whether it can be analysed.
    Check {
        #[command(flatten)]
        trial: TrialArgs,
        /// Machine-readable JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// Resolve a trial argument ("demo" = the embedded demo trial).
pub fn resolve_trial(arg: &str) -> crate::error::Result<TrialSource> {
    TrialSource::resolve(&PathBuf::from(arg))
}

/// Signal settings: command line, else the manifest's [settings], else the defaults.
pub fn signal_settings(a: &TrialArgs, trial: &crate::trial::Trial) -> SignalSettings {
    let d = SignalSettings::default();
    SignalSettings {
        marker_cutoff_hz: a
            .marker_cutoff_hz
            .or(trial.settings.marker_cutoff_hz)
            .unwrap_or(d.marker_cutoff_hz),
        force_cutoff_hz: a
            .force_cutoff_hz
            .or(trial.settings.force_cutoff_hz)
            .unwrap_or(d.force_cutoff_hz),
        ..d
    }
}

fn load(a: &TrialArgs) -> crate::error::Result<crate::trial::Trial> {
    let src = resolve_trial(&a.trial)?;
    load_trial(
        &src,
        &LoadOptions {
            mass_kg: a.mass_kg,
            height_m: a.height_m,
            ..Default::default()
        },
    )
}

/// Run the CLI; returns the process exit code.
pub fn main() -> i32 {
    let cli = Cli::parse();
    match cli.command {
        Some(Command::Check { trial, json }) => {
            let result =
                load(&trial).and_then(|t| crate::check::check(&t, &signal_settings(&trial, &t)));
            match result {
                Ok(rep) => {
                    if json {
                        println!(
                            "{}",
                            serde_json::to_string_pretty(&rep).expect("report serialises")
                        );
                    } else {
                        print!("{}", rep.to_text());
                    }
                    if rep.ok { 0 } else { 1 }
                }
                Err(e) => {
                    if json {
                        println!(
                            "{}",
                            serde_json::json!({"ok": false, "errors": [e.to_string()]})
                        );
                    }
                    eprintln!("gaitlab: {e}");
                    2
                }
            }
        }
        None => {
            eprintln!(
                "gaitlab: no command (the TUI comes with a later issue); try `gaitlab check TRIAL`"
            );
            2
        }
    }
}
