//! Command-line interface: `check`, `run`, `demo`, `bench`, `tui` (no command = TUI).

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
    /// TUI colour theme: dark, light or high-contrast.
    #[arg(long, global = true, default_value = "dark")]
    pub theme: String,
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
    /// Marker protocol (data/protocols/*.toml, or a path), overriding the manifest's
    /// [markers] protocol. A bare .c3d without one gets the protocol its markers match.
    #[arg(long)]
    pub protocol: Option<String>,
    /// Static (calibration) trial; for a bare .c3d, one named …static… or …cal… beside it
    /// is used when this is not given.
    #[arg(long = "static")]
    pub static_trial: Option<PathBuf>,
    /// Leg length, ASIS to medial malleolus (m), both sides.
    #[arg(long = "leg-length")]
    pub leg_length_m: Option<f64>,
    /// Knee width (m), both sides.
    #[arg(long = "knee-width")]
    pub knee_width_m: Option<f64>,
    /// Ankle width (m), both sides.
    #[arg(long = "ankle-width")]
    pub ankle_width_m: Option<f64>,
    /// Elbow width (m), both sides (Plug-in Gait full body).
    #[arg(long = "elbow-width")]
    pub elbow_width_m: Option<f64>,
    /// Marker diameter (m).
    #[arg(long = "marker-diameter")]
    pub marker_diameter_m: Option<f64>,
    /// Inter-ASIS distance (m).
    #[arg(long = "inter-asis")]
    pub inter_asis_m: Option<f64>,
    /// The static trial was taken with the feet flat on the floor (Plug-in Gait's "foot
    /// flat": the static foot axis is made level).
    #[arg(long = "flat-foot")]
    pub flat_foot: bool,
    /// Marker low-pass cut-off in Hz, or "none" (default 6; the thesis used 4; or the manifest's [settings]).
    #[arg(long = "marker-cutoff", value_parser = parse_cutoff)]
    pub marker_cutoff_hz: Option<Cutoff>,
    /// Force low-pass cut-off in Hz, or "none" (default 10, or the manifest's [settings]).
    #[arg(long = "force-cutoff", value_parser = parse_cutoff)]
    pub force_cutoff_hz: Option<Cutoff>,
}

/// A cut-off given on the command line: Hz, or `None` for "none". A named type because clap
/// reads a bare `Option<Option<f64>>` field as "flag with an optional value" and then
/// cannot hand the parsed value back (it panicked on `--marker-cutoff 6`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cutoff(pub Option<f64>);

fn parse_cutoff(s: &str) -> Result<Cutoff, String> {
    crate::cutoff::parse(s).map(Cutoff)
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
    /// Run the analysis and write the results.
    Run {
        #[command(flatten)]
        trial: TrialArgs,
        /// Output folder (created if needed).
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        muscles: MuscleArgs,
        /// Also write publication figures (figures/*.svg).
        #[arg(long)]
        svg: bool,
        /// Also write a SAGA animation file (<trial>.saga, docs/saga-format.md).
        #[arg(long)]
        saga: bool,
        /// Also write OpenSim tables (.mot/.sto) and model_points.trc.
        #[arg(long)]
        sto: bool,
    },
    /// Generate the synthetic demo trial (deterministic).
    Demo(DemoArgs),
    /// Write a manifest (<capture>.toml) for every dynamic .c3d of a session folder: the
    /// static trial paired, the subject's values from the file, the protocol chosen by the
    /// markers. Existing manifests are kept unless --force.
    Init {
        /// The session folder.
        dir: PathBuf,
        /// Replace existing manifests.
        #[arg(long)]
        force: bool,
    },
    /// Open the terminal workstation on the trials under PATHs (default: the current
    /// folder) plus the embedded demo.
    Tui {
        /// Folders to search for trials (manifests, .c3d) or trial files.
        paths: Vec<PathBuf>,
        /// Where the export keys write (one sub-folder per trial).
        #[arg(long, default_value = "gaitlab-out")]
        out: PathBuf,
    },
}

/// Muscle and static-optimization options of `gaitlab run`.
#[derive(Debug, Clone, clap::Args)]
pub struct MuscleArgs {
    /// Static-optimization cost: none, sinmf (sum of squared forces), ciams (sum of cubed
    /// stresses) or both.
    #[arg(long, default_value = "sinmf")]
    pub cost: crate::optim::CostChoice,
    /// Reserve actuators at the right hip, knee and ankle (on/off).
    #[arg(long, default_value = "on", value_parser = parse_on_off, action = clap::ArgAction::Set)]
    pub reserves: bool,
    /// Factor on every maximum isometric force F0.
    #[arg(long = "f0-scale", default_value_t = 1.0)]
    pub f0_scale: f64,
    /// Passive muscle forces (on/off).
    #[arg(long, default_value = "on", value_parser = parse_on_off, action = clap::ArgAction::Set)]
    pub passive: bool,
    /// Muscle paths and parameters: gait2392 (Delp 1990, knee-dependent quadriceps
    /// insertions and conditional via points; default) or thesis (Table 5.1 as printed and
    /// corrected, to reproduce the thesis).
    #[arg(long, default_value = "gait2392", value_parser = parse_paths)]
    pub paths: crate::muscle::PathModel,
    /// Hill curves: thelen2003 (default), degroote2016 or kaplan (the thesis').
    #[arg(long, default_value = "thelen2003", value_parser = parse_curves)]
    pub curves: crate::muscle::hill::Curves,
    /// Optimal fibre and tendon lengths: modenese (keep gait2392's fibre lengths over a
    /// range of motion; default) or standing (the thesis' Eq. 5.16 in the standing posture).
    #[arg(long, default_value = "modenese", value_parser = parse_calibration)]
    pub calibration: crate::muscle::hill::Calibration,
    /// Ankle DOFs the muscles balance: sagittal (default; the joint carries inversion and
    /// axial rotation, as in gait2392) or all (the thesis).
    #[arg(long = "ankle-dofs", default_value = "sagittal", value_parser = parse_ankle)]
    pub ankle_dofs: crate::optim::static_opt::AnkleDofs,
    /// Knee centre: sliding (gait2392's, default) or hinge (the thesis'); default the
    /// manifest's `[settings] knee`.
    #[arg(long, value_parser = parse_knee)]
    pub knee: Option<crate::kinematics::KneeModel>,
    /// Legs with muscles: right (43 muscles) or both (86; left columns suffixed _l); default
    /// the manifest's `[settings] muscles`, else right.
    #[arg(long = "muscles", value_parser = parse_legs)]
    pub legs: Option<crate::muscle::hill::Legs>,
}

fn parse_legs(s: &str) -> Result<crate::muscle::hill::Legs, String> {
    match s {
        "right" => Ok(crate::muscle::hill::Legs::Right),
        "both" => Ok(crate::muscle::hill::Legs::Both),
        o => Err(format!("'{o}': expected right or both")),
    }
}

fn parse_knee(s: &str) -> Result<crate::kinematics::KneeModel, String> {
    match s {
        "sliding" => Ok(crate::kinematics::KneeModel::Sliding),
        "hinge" => Ok(crate::kinematics::KneeModel::Hinge),
        o => Err(format!("'{o}': expected sliding or hinge")),
    }
}

fn parse_calibration(s: &str) -> Result<crate::muscle::hill::Calibration, String> {
    use crate::muscle::hill::Calibration;
    match s {
        "modenese" => Ok(Calibration::Modenese),
        "standing" => Ok(Calibration::Standing),
        o => Err(format!("'{o}': expected modenese or standing")),
    }
}

fn parse_ankle(s: &str) -> Result<crate::optim::static_opt::AnkleDofs, String> {
    use crate::optim::static_opt::AnkleDofs;
    match s {
        "sagittal" => Ok(AnkleDofs::Sagittal),
        "all" => Ok(AnkleDofs::All),
        o => Err(format!("'{o}': expected sagittal or all")),
    }
}

fn parse_curves(s: &str) -> Result<crate::muscle::hill::Curves, String> {
    use crate::muscle::hill::Curves;
    match s {
        "kaplan" => Ok(Curves::Kaplan),
        "thelen2003" => Ok(Curves::Thelen2003),
        "degroote2016" => Ok(Curves::Degroote2016),
        o => Err(format!("'{o}': expected kaplan, thelen2003 or degroote2016")),
    }
}

fn parse_paths(s: &str) -> Result<crate::muscle::PathModel, String> {
    match s {
        "gait2392" => Ok(crate::muscle::PathModel::Gait2392),
        "thesis" => Ok(crate::muscle::PathModel::Thesis),
        o => Err(format!("'{o}': expected gait2392 or thesis")),
    }
}

fn parse_on_off(s: &str) -> Result<bool, String> {
    match s {
        "on" | "true" | "yes" => Ok(true),
        "off" | "false" | "no" => Ok(false),
        o => Err(format!("'{o}': expected on or off")),
    }
}

/// `gaitlab demo` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct DemoArgs {
    /// Folder to write the trial into.
    #[arg(long)]
    pub out: PathBuf,
    /// Gaussian marker noise (mm, per coordinate).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Random seed for the noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// Load the trial with the command line's overrides. A bare .c3d without `--protocol`
/// gets the shipped protocol whose markers it has; when none matches, `run` stops with the
/// best candidates and what each lacks, `check` reports the same as a warning.
fn load(a: &TrialArgs, need_protocol: bool) -> crate::error::Result<crate::trial::Trial> {
    let src = TrialSource::from_arg(&a.trial)?;
    let both = |v: Option<f64>| [v, v];
    let mut t = load_trial(
        &src,
        &LoadOptions {
            mass_kg: a.mass_kg,
            height_m: a.height_m,
            static_path: a.static_trial.clone(),
            anthropometry: crate::trial::Anthropometry {
                leg_length_m: both(a.leg_length_m),
                knee_width_m: both(a.knee_width_m),
                ankle_width_m: both(a.ankle_width_m),
                elbow_width_m: both(a.elbow_width_m),
                asis_trochanter_m: [None, None],
                inter_asis_m: a.inter_asis_m,
                marker_diameter_m: a.marker_diameter_m,
                flat_foot: a.flat_foot.then_some(true),
                vendor_foot_offsets_rad: [None, None],
            },
            ..Default::default()
        },
    )?;
    if let Some(p) = &a.protocol {
        t.protocol = Some(p.clone());
    } else if t.protocol.is_none() && matches!(src, TrialSource::C3d(_)) {
        let tables = crate::model::ModelTables::load()?;
        match crate::protocol::measurement::detect_protocol(&t, &tables) {
            Ok(m) => {
                t.warnings.push(format!(
                    "marker protocol {} chosen by the markers ({} of {} present); --protocol overrides",
                    m.protocol, m.present, m.total
                ));
                t.protocol = Some(m.protocol);
            }
            Err(e) if need_protocol => return Err(e),
            Err(e) => t.warnings.push(e.to_string()),
        }
    }
    Ok(t)
}

/// Run the CLI; returns the process exit code.
pub fn main() -> i32 {
    let cli = Cli::parse();
    match cli.command {
        Some(Command::Check { trial, json }) => {
            let result = load(&trial, false)
                .and_then(|t| crate::check::check_in(&crate::context::Context::silent(), &t, &settings(&trial, &t)));
            match result {
                Ok(rep) => {
                    if json {
                        match serde_json::to_string_pretty(&rep) {
                            Ok(text) => println!("{text}"),
                            Err(e) => eprintln!("gaitlab: the report cannot be written as JSON: {e}"),
                        }
                    } else {
                        print!("{}", rep.to_text());
                    }
                    if rep.ok { 0 } else { 1 }
                }
                Err(e) => {
                    if json {
                        println!("{}", serde_json::json!({"ok": false, "errors": [e.to_string()]}));
                    }
                    eprintln!("gaitlab: {e}");
                    2
                }
            }
        }
        Some(Command::Run {
            trial,
            out,
            muscles,
            svg,
            saga,
            sto,
        }) => match run_command(&trial, &out, &muscles, crate::export::ExportOptions { svg, saga, sto }) {
            Ok(()) => 0,
            Err(e) => {
                eprintln!("gaitlab: {e}");
                2
            }
        },
        Some(Command::Demo(a)) => {
            if !(a.noise >= 0.0) {
                eprintln!("gaitlab: --noise must be ≥ 0 mm");
                return 2;
            }
            match crate::demo::write(
                &a.out,
                &crate::demo::DemoOptions {
                    noise_mm: a.noise,
                    seed: a.seed,
                },
            ) {
                Ok(files) => {
                    for f in files {
                        println!("wrote {}", f.display());
                    }
                    0
                }
                Err(e) => {
                    eprintln!("gaitlab: {e}");
                    2
                }
            }
        }
        Some(Command::Init { dir, force }) => match crate::session::init(&dir, force) {
            Ok(entries) => {
                for e in entries {
                    match e.manifest {
                        Some(m) => println!("wrote {}: {}", m.display(), e.note),
                        None => println!("{}: {}", e.capture.display(), e.note),
                    }
                }
                0
            }
            Err(e) => {
                eprintln!("gaitlab: {e}");
                2
            }
        },
        Some(Command::Tui { paths, out }) => {
            let paths = if paths.is_empty() {
                vec![PathBuf::from(".")]
            } else {
                paths
            };
            crate::tui::run(paths, &cli.theme, out)
        }
        None => crate::tui::run(vec![PathBuf::from(".")], &cli.theme, PathBuf::from("gaitlab-out")),
    }
}

/// Pipeline settings: the command line, else the trial manifest's [settings], else the defaults.
pub fn settings(a: &TrialArgs, trial: &crate::trial::Trial) -> crate::pipeline::Settings {
    let mut s = crate::pipeline::Settings::for_trial(trial);
    if let Some(Cutoff(c)) = a.marker_cutoff_hz {
        s.signal.marker_cutoff_hz = c;
    }
    if let Some(Cutoff(c)) = a.force_cutoff_hz {
        s.signal.force_cutoff_hz = c;
    }
    s
}

fn run_command(
    a: &TrialArgs,
    out: &std::path::Path,
    m: &MuscleArgs,
    export: crate::export::ExportOptions,
) -> crate::error::Result<()> {
    let trial = load(a, true)?;
    let mut s = settings(a, &trial);
    s.optimization.cost = m.cost;
    s.optimization.reserves = m.reserves;
    s.muscles.f0_scale = m.f0_scale;
    s.muscles.passive = m.passive;
    s.muscles.paths = m.paths;
    s.muscles.curves = m.curves;
    s.muscles.calibration = m.calibration;
    s.optimization.ankle = m.ankle_dofs;
    if let Some(k) = m.knee {
        s.kinematics.knee = k;
    }
    if let Some(l) = m.legs {
        s.muscles.legs = l;
    }
    s.validate()?;
    std::fs::create_dir_all(out).map_err(|e| crate::error::Error::io(out, e))?;
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let (tx, rx) = std::sync::mpsc::channel();
    let printer = std::thread::spawn(move || {
        let mut last = None;
        for p in rx {
            let p: crate::pipeline::Progress = p;
            if last != Some(p.stage) {
                eprintln!("gaitlab: {} …", p.stage.name());
                last = Some(p.stage);
            }
        }
    });
    let result = crate::pipeline::run(&trial, &s, Some(&tx), &cancel);
    drop(tx);
    let _ = printer.join();
    let r = result?;
    let files = crate::export::write_run(out, &trial, &r, export)?;
    for f in files {
        println!("wrote {}", f.display());
    }
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}
