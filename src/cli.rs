//! Command-line interface: `check`, `run`, `demo`, `bench`, `tui` (no command = TUI).

use crate::trial::TrialSource;
use crate::trial::manifest::LoadOptions;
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
    /// Write files for other tools: `opensim` (markers.trc, grf.mot, external_loads.xml).
    #[command(subcommand)]
    Export(ExportCommand),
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
    /// Analyse many trials: every manifest and capture under PATHs, in parallel (or as a
    /// Slurm job array with --slurm), one result folder per trial in --out, and at its top
    /// summary.csv, cycles.csv, spatiotemporal_summary.csv, normalized/ and session.svg.
    /// `--merge DIR` rebuilds those from finished results (e.g. after the Slurm array).
    Batch(BatchArgs),
    /// Open the terminal workstation on the trials under PATHs (default: the current
    /// folder) plus the embedded demo.
    Tui {
        /// Folders to search for trials (manifests, .c3d) or trial files.
        paths: Vec<PathBuf>,
        /// Where the export keys write (one sub-folder per trial).
        #[arg(long, default_value = "gaitlab-out")]
        out: PathBuf,
        /// Normative bands for the session view (see `gaitlab batch --normative`).
        #[arg(long)]
        normative: Option<PathBuf>,
        /// The normative file's group.
        #[arg(long = "normative-group")]
        normative_group: Option<String>,
    },
}

/// What `gaitlab export` writes.
#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// OpenSim's inputs: markers.trc (Y up, mm, every marker, gaps empty), grf.mot (per foot:
    /// ground_force_v*/p*, ground_torque_*, the left prefixed 1_), external_loads.xml
    /// (calcn_r, calcn_l, in ground) and README.txt saying what was filtered.
    Opensim {
        #[command(flatten)]
        trial: TrialArgs,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Markers and forces filtered at the cut-offs in force (default).
        #[arg(long, conflicts_with = "raw")]
        filtered: bool,
        /// Markers and forces as recorded: no filtering, no gap filling.
        #[arg(long)]
        raw: bool,
    },
    /// The capture as a C3D (Intel float) with gaitlab's results as Plug-in Gait outputs:
    /// the original points, analogs, plates and events, plus …Angles (deg), …Moment
    /// (N·mm/kg), …Power (W/kg), …Force (N/kg) and the joint centres.
    C3d {
        #[command(flatten)]
        trial: TrialArgs,
        /// The .c3d to write.
        #[arg(long)]
        out: PathBuf,
    },
}

/// `gaitlab batch` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct BatchArgs {
    /// Folders (searched three levels deep) or trial files (manifests, .c3d).
    #[arg(id = "trials", value_name = "PATH")]
    pub trials: Vec<PathBuf>,
    /// Output folder: one sub-folder per trial and the batch tables.
    #[arg(long, required_unless_present_any = ["merge", "slurm"])]
    pub out: Option<PathBuf>,
    /// Trials run at a time (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Re-run trials whose results are complete and up to date.
    #[arg(long)]
    pub force: bool,
    /// Only build the batch tables and session.svg from the finished results in DIR.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["out", "slurm"])]
    pub merge: Option<PathBuf>,
    /// Write a Slurm job array into DIR (script, task list, logs/) instead of running.
    #[arg(long, value_name = "DIR")]
    pub slurm: Option<PathBuf>,
    /// Slurm partition (default: the cluster's default).
    #[arg(long = "slurm-partition")]
    pub slurm_partition: Option<String>,
    /// Slurm time limit per trial.
    #[arg(long = "slurm-time", default_value = "00:30:00")]
    pub slurm_time: String,
    /// Slurm memory per trial.
    #[arg(long = "slurm-mem", default_value = "2G")]
    pub slurm_mem: String,
    /// Slurm CPUs per trial.
    #[arg(long = "slurm-cpus", default_value_t = 1)]
    pub slurm_cpus: usize,
    /// Normative bands for session.svg (CSV: variable, cycle fraction, mean, SD or
    /// mean−SD/mean+SD; docs/formats.md).
    #[arg(long)]
    pub normative: Option<PathBuf>,
    /// The normative file's group (e.g. a speed class "Free" or a centre).
    #[arg(long = "normative-group")]
    pub normative_group: Option<String>,
    /// Marker low-pass cut-off in Hz, or "none" (default: each trial's own).
    #[arg(long = "marker-cutoff", value_parser = parse_cutoff)]
    pub marker_cutoff_hz: Option<Cutoff>,
    /// Force low-pass cut-off in Hz, or "none" (default: each trial's own).
    #[arg(long = "force-cutoff", value_parser = parse_cutoff)]
    pub force_cutoff_hz: Option<Cutoff>,
    #[command(flatten)]
    pub muscles: MuscleArgs,
    /// Also write each trial's figures (figures/*.svg).
    #[arg(long)]
    pub svg: bool,
    /// Also write each trial's SAGA file.
    #[arg(long)]
    pub saga: bool,
    /// Also write each trial's OpenSim tables.
    #[arg(long)]
    pub sto: bool,
}

/// The settings a `run` or `batch` command line gives, over each trial's own.
fn overrides(
    marker: Option<Cutoff>,
    force: Option<Cutoff>,
    m: &MuscleArgs,
    export: crate::export::ExportOptions,
) -> crate::batch::Overrides {
    crate::batch::Overrides {
        marker_cutoff_hz: marker.map(|c| c.0),
        force_cutoff_hz: force.map(|c| c.0),
        cost: m.cost,
        reserves: m.reserves,
        f0_scale: m.f0_scale,
        passive: m.passive,
        paths: m.paths,
        curves: m.curves,
        calibration: m.calibration,
        ankle: m.ankle_dofs,
        sinmf_forces: m.sinmf_forces,
        strength: m.strength,
        tendon: m.tendon,
        knee: m.knee,
        legs: m.legs,
        export,
    }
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
    /// Optimal fibre and tendon lengths: bounded (modenese, then every muscle's fibres kept
    /// within 0.55–1.5 L0 over the walking range of motion; default), modenese (keep
    /// gait2392's fibre lengths over a range of motion, wherever they are) or standing (the
    /// thesis' Eq. 5.16 in the standing posture).
    #[arg(long, default_value = "bounded", value_parser = parse_calibration)]
    pub calibration: crate::muscle::hill::Calibration,
    /// Ankle DOFs the muscles balance: sagittal (default; the joint carries inversion and
    /// axial rotation, as in gait2392) or all (the thesis).
    #[arg(long = "ankle-dofs", default_value = "sagittal", value_parser = parse_ankle)]
    pub ankle_dofs: crate::optim::static_opt::AnkleDofs,
    /// What SINMF squares: activation (Σ a², as OpenSim; default), normalised (Σ (F/F0)²)
    /// or absolute (Σ F² in N, the thesis' Eq. 5.19, which saturates weak muscles with long
    /// moment arms).
    #[arg(long = "sinmf-forces", default_value = "activation", value_parser = parse_sinmf_forces)]
    pub sinmf_forces: crate::optim::static_opt::SinmfForces,
    /// F0 of the subject: volume (σ × muscle volume / L0, the volumes from mass and height by
    /// Handsfield 2014's MRI regressions; default), mass (the reference model's × (mass / its
    /// mass)^(2/3)) or none (the reference model's, as the thesis).
    #[arg(long, default_value = "volume", value_parser = parse_strength)]
    pub strength: crate::muscle::hill::Strength,
    /// Tendons in static optimization: rigid (the thesis, OpenSim's static optimization) or
    /// compliant (Thelen 2003 tendons, a fixed point over the cycle).
    #[arg(long, default_value = "rigid", value_parser = parse_tendon)]
    pub tendon: crate::muscle::hill::Tendon,
    /// Knee centre: sliding (gait2392's, default) or hinge (the thesis'); default the
    /// manifest's `[settings] knee`.
    #[arg(long, value_parser = parse_knee)]
    pub knee: Option<crate::kinematics::KneeModel>,
    /// Legs with muscles: auto (the analysed stride's 43: the left leg's when a left stride
    /// is analysed), right (43 muscles), both (86; left columns suffixed _l) or left (the
    /// left 43); default the manifest's `[settings] muscles`, else auto.
    #[arg(long = "muscles", value_parser = parse_legs)]
    pub legs: Option<crate::muscle::hill::Legs>,
}

fn parse_legs(s: &str) -> Result<crate::muscle::hill::Legs, String> {
    match s {
        "auto" => Ok(crate::muscle::hill::Legs::Auto),
        "right" => Ok(crate::muscle::hill::Legs::Right),
        "both" => Ok(crate::muscle::hill::Legs::Both),
        "left" => Ok(crate::muscle::hill::Legs::Left),
        o => Err(format!("'{o}': expected auto, right, both or left")),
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
        "bounded" => Ok(Calibration::Bounded),
        "modenese" => Ok(Calibration::Modenese),
        "standing" => Ok(Calibration::Standing),
        o => Err(format!("'{o}': expected bounded, modenese or standing")),
    }
}

fn parse_sinmf_forces(s: &str) -> Result<crate::optim::static_opt::SinmfForces, String> {
    use crate::optim::static_opt::SinmfForces;
    match s {
        "normalised" | "normalized" => Ok(SinmfForces::Normalised),
        "absolute" => Ok(SinmfForces::Absolute),
        "activation" => Ok(SinmfForces::Activation),
        o => Err(format!("'{o}': expected activation, normalised or absolute")),
    }
}

fn parse_strength(s: &str) -> Result<crate::muscle::hill::Strength, String> {
    use crate::muscle::hill::Strength;
    match s {
        "mass" => Ok(Strength::Mass),
        "none" => Ok(Strength::None),
        "volume" => Ok(Strength::Volume),
        o => Err(format!("'{o}': expected volume, mass or none")),
    }
}

fn parse_tendon(s: &str) -> Result<crate::muscle::hill::Tendon, String> {
    use crate::muscle::hill::Tendon;
    match s {
        "rigid" => Ok(Tendon::Rigid),
        "compliant" => Ok(Tendon::Compliant),
        o => Err(format!("'{o}': expected rigid or compliant")),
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
    crate::session::open(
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
        a.protocol.as_deref(),
        need_protocol,
    )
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
        }) => match run_command(
            &trial,
            &out,
            &muscles,
            crate::export::ExportOptions {
                svg,
                saga,
                sto,
                c3d: false,
            },
        ) {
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
        Some(Command::Export(ExportCommand::Opensim {
            trial,
            out,
            filtered: _,
            raw,
        })) => match export_opensim(&trial, &out, raw) {
            Ok(()) => 0,
            Err(e) => {
                eprintln!("gaitlab: {e}");
                2
            }
        },
        Some(Command::Export(ExportCommand::C3d { trial, out })) => match export_c3d(&trial, &out) {
            Ok(()) => 0,
            Err(e) => {
                eprintln!("gaitlab: {e}");
                2
            }
        },
        Some(Command::Batch(a)) => match batch_command(&a) {
            Ok(code) => code,
            Err(e) => {
                eprintln!("gaitlab: {e}");
                2
            }
        },
        Some(Command::Tui {
            paths,
            out,
            normative,
            normative_group,
        }) => {
            let paths = if paths.is_empty() {
                vec![PathBuf::from(".")]
            } else {
                paths
            };
            let normative = match normative.map(|p| crate::normative::load(&p, normative_group.as_deref())) {
                Some(Ok(n)) => Some(n),
                Some(Err(e)) => {
                    eprintln!("gaitlab: {e}");
                    return 2;
                }
                None => None,
            };
            crate::tui::run(paths, &cli.theme, out, normative)
        }
        None => crate::tui::run(vec![PathBuf::from(".")], &cli.theme, PathBuf::from("gaitlab-out"), None),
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
    let result = run_into(a, out, m, export);
    // A failed run leaves its reason beside the results it would have written (a batch
    // merge, e.g. of a Slurm array, reads it), when the folder can be written at all.
    if let Err(e) = &result
        && !matches!(e, crate::error::Error::Io { .. })
    {
        let _ = crate::batch::record_failure(out, std::path::Path::new(&a.trial), &e.to_string().replace('\n', " "));
    }
    result
}

fn run_into(
    a: &TrialArgs,
    out: &std::path::Path,
    m: &MuscleArgs,
    export: crate::export::ExportOptions,
) -> crate::error::Result<()> {
    let trial = load(a, true)?;
    let mut s = settings(a, &trial);
    overrides(None, None, m, export).apply(&mut s);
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
    let _ = std::fs::remove_file(out.join("failed.json"));
    for f in files {
        println!("wrote {}", f.display());
    }
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}

fn export_opensim(a: &TrialArgs, out: &std::path::Path, raw: bool) -> crate::error::Result<()> {
    // Nothing is read or written before the folder is known to be writable.
    crate::export::opensim::check_writable(out)?;
    let trial = load(a, false)?;
    let mut s = settings(a, &trial);
    if raw {
        s.signal.marker_cutoff_hz = None;
        s.signal.force_cutoff_hz = None;
    }
    let prepared = crate::pipeline::prepare_in(&crate::context::Context::silent(), &trial, &s)?;
    let w = crate::export::opensim::write_interchange(out, &trial, &prepared, raw)?;
    for f in &w.files {
        println!("wrote {}", f.display());
    }
    for n in &w.notes {
        eprintln!("gaitlab: {n}");
    }
    Ok(())
}

fn export_c3d(a: &TrialArgs, out: &std::path::Path) -> crate::error::Result<()> {
    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    crate::export::opensim::check_writable(dir)?;
    let trial = load(a, true)?;
    let mut s = settings(a, &trial);
    // The model outputs need the kinematics and dynamics, not the muscles.
    s.optimization.cost = crate::optim::CostChoice::None;
    let r = crate::pipeline::run_in(&crate::context::Context::silent(), &trial, &s)?;
    let w = crate::export::c3d::write(out, &trial, &r)?;
    println!("wrote {} ({} gaitlab outputs)", w.path.display(), w.outputs.len());
    for n in &w.notes {
        eprintln!("gaitlab: {n}");
    }
    Ok(())
}

fn batch_command(a: &BatchArgs) -> crate::error::Result<i32> {
    use crate::batch;
    use std::io::IsTerminal;
    let normative = match &a.normative {
        Some(p) => {
            let n = crate::normative::load(p, a.normative_group.as_deref())?;
            for note in &n.notes {
                eprintln!("gaitlab: {note}");
            }
            Some(n)
        }
        None => None,
    };
    let report = |rep: &batch::MergeReport, out: &std::path::Path| {
        println!(
            "{}: {} trials analysed, {} failed, {} missing; {} right and {} left cycles",
            out.display(),
            rep.ok.len(),
            rep.failed.len(),
            rep.missing.len(),
            rep.cycles[0],
            rep.cycles[1]
        );
        for (id, why) in &rep.failed {
            println!("  failed  {id}: {why}");
        }
        for id in &rep.missing {
            println!("  missing {id}: no result and no recorded failure (see logs/)");
        }
        for f in &rep.files {
            println!("wrote {}", f.display());
        }
        if rep.failed.is_empty() && rep.missing.is_empty() {
            0
        } else {
            1
        }
    };
    if let Some(dir) = &a.merge {
        let rep = batch::merge(dir, normative.as_ref(), &Default::default())?;
        return Ok(report(&rep, dir));
    }
    if a.trials.is_empty() {
        return Err(crate::error::Error::Trial(
            "give the folders or trial files to analyse (or --merge DIR)".into(),
        ));
    }
    let export = crate::export::ExportOptions {
        svg: a.svg,
        saga: a.saga,
        sto: a.sto,
        c3d: false,
    };
    let o = overrides(a.marker_cutoff_hz, a.force_cutoff_hz, &a.muscles, export);
    let tasks = batch::tasks(&a.trials);
    if tasks.is_empty() {
        return Err(crate::error::Error::Trial(format!(
            "no trials (manifests or .c3d) under {}",
            a.trials
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    if let Some(dir) = &a.slurm {
        let s = batch::SlurmOptions {
            partition: a.slurm_partition.clone(),
            time: a.slurm_time.clone(),
            mem: a.slurm_mem.clone(),
            cpus: a.slurm_cpus.max(1),
            max_running: None,
        };
        let script = batch::write_slurm(dir, &tasks, &o, &s)?;
        println!(
            "wrote {} ({} array tasks) and its tasks.tsv",
            script.display(),
            tasks.len()
        );
        println!("submit:  sbatch {}", script.display());
        println!("then:    gaitlab batch --merge {}", dir.display());
        return Ok(0);
    }
    let Some(out) = &a.out else {
        return Err(crate::error::Error::Trial("--out DIR is needed".into()));
    };
    std::fs::create_dir_all(out).map_err(|e| crate::error::Error::io(out, e))?;
    batch::write_tasks(out, &tasks)?;
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let tty = std::io::stderr().is_terminal();
    let progress = move |p: &batch::BatchProgress| {
        let eta = p.eta_s();
        let eta = if eta.is_finite() {
            format!("{}:{:02}", (eta / 60.0) as u64, (eta % 60.0) as u64)
        } else {
            "–".into()
        };
        let what = match &p.outcome {
            batch::TrialOutcome::Failed(r) => format!("failed: {r}"),
            o => o.word().to_string(),
        };
        if tty {
            let width = 30;
            let filled = width * p.done / p.total.max(1);
            eprint!(
                "\r\x1b[2K[{}{}] {}/{} trials, {} failed, ETA {eta}  {} {}",
                "#".repeat(filled),
                "-".repeat(width - filled),
                p.done,
                p.total,
                p.failed,
                p.id,
                what.chars().take(60).collect::<String>()
            );
            if p.done == p.total {
                eprintln!();
            }
        } else {
            eprintln!(
                "gaitlab: [{}/{}] {} {what} ({:.1} s; ETA {eta})",
                p.done, p.total, p.id, p.seconds
            );
        }
    };
    let ctx = crate::context::Context::silent();
    let outcomes = batch::run_all(&ctx, &tasks, out, &o, jobs, a.force, &progress);
    let runs = tasks
        .iter()
        .zip(&outcomes)
        .map(|(t, (o, _))| (t.id.clone(), o.word().to_string()))
        .collect();
    let rep = batch::merge(out, normative.as_ref(), &runs)?;
    Ok(report(&rep, out))
}
