//! Command-line interface: `check`, `run`, `settings`, `export`, `demo`, `init`, `batch`,
//! `tui` (no command = TUI). A thin shell over the library: every analysis setting is a
//! row of `gaitlab::settings::catalog` turned into an optional flag here, with no default
//! restated — what a flag does not give, the trial's manifest or the default does.

use clap::{Arg, ArgAction, ArgMatches, Parser, Subcommand};
use gaitlab::settings::{Layer, Origin, catalog, layers};
use gaitlab::trial::TrialSource;
use gaitlab::trial::manifest::LoadOptions;
use std::path::{Path, PathBuf};

/// gaitlab — inverse dynamic analysis of human gait.
#[derive(Debug, Parser)]
#[command(name = "gaitlab", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    /// TUI colour theme (with no command: the TUI): dark, light or high-contrast.
    #[arg(long, default_value = "dark")]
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
    /// The subject to analyse in a capture of several (its name in SUBJECTS:NAMES; the
    /// markers' `NAME:` prefix).
    #[arg(long)]
    pub subject: Option<String>,
    /// The static trial was taken with the feet flat on the floor (Plug-in Gait's "foot
    /// flat": the static foot axis is made level).
    #[arg(long = "flat-foot")]
    pub flat_foot: bool,
}

/// The analysis settings of a command line: every catalogue flag (each optional), a
/// preset, `--set PATH=VALUE` for any other setting, `--settings FILE` and `--cycle`.
/// Applied over each trial's own manifest settings.
#[derive(Debug, Clone, Default)]
pub struct SettingsArgs {
    /// (catalogue row, value as typed, the flag as typed).
    pub values: Vec<(&'static catalog::Item, String, String)>,
    pub preset: Option<String>,
    pub set: Vec<String>,
    pub file: Option<PathBuf>,
    pub cycle: Option<String>,
}

/// Old flag spellings that still work, with the flag that replaces them.
const DEPRECATED_FLAGS: &[(&str, &str)] = &[("muscles", "legs")];

impl clap::FromArgMatches for SettingsArgs {
    fn from_arg_matches(m: &ArgMatches) -> Result<Self, clap::Error> {
        let mut s = SettingsArgs::default();
        s.update_from_arg_matches(m)?;
        Ok(s)
    }
    fn update_from_arg_matches(&mut self, m: &ArgMatches) -> Result<(), clap::Error> {
        for it in catalog::ITEMS {
            if it.switch {
                if m.get_flag(it.flag) {
                    self.values.push((it, "on".into(), format!("--{}", it.flag)));
                }
            } else if let Some(v) = m.get_one::<String>(it.flag) {
                self.values.push((it, v.clone(), format!("--{}", it.flag)));
            }
        }
        for (old, new) in DEPRECATED_FLAGS {
            if let (Some(v), Some(it)) = (m.get_one::<String>(old), catalog::ITEMS.iter().find(|i| i.flag == *new)) {
                self.values.push((it, v.clone(), format!("--{old}")));
            }
        }
        self.preset = m.get_one::<String>("preset").cloned();
        self.set = m
            .get_many::<String>("set")
            .map(|v| v.cloned().collect())
            .unwrap_or_default();
        self.file = m.get_one::<PathBuf>("settings").cloned();
        self.cycle = m.get_one::<String>("cycle").cloned();
        Ok(())
    }
}

impl clap::Args for SettingsArgs {
    fn augment_args(mut cmd: clap::Command) -> clap::Command {
        for it in catalog::ITEMS {
            let mut a = Arg::new(it.flag).long(it.flag).help_heading("Settings");
            let default = layers::default_text(it.path).unwrap_or_default();
            if it.switch {
                a = a.action(ArgAction::SetTrue).help(it.help);
            } else {
                a = a
                    .action(ArgAction::Set)
                    .value_name(if it.choices.is_empty() { "VALUE" } else { "CHOICE" })
                    .help(format!("{} [default: {default}; {}]", it.help, it.path));
                if !it.choices.is_empty() {
                    a = a.value_parser(clap::builder::PossibleValuesParser::new(it.choices.iter().copied()));
                }
                for alias in it.aliases {
                    if !DEPRECATED_FLAGS.iter().any(|(old, _)| old == alias) {
                        a = a.visible_alias(*alias);
                    }
                }
            }
            cmd = cmd.arg(a);
        }
        for (old, new) in DEPRECATED_FLAGS {
            cmd = cmd.arg(
                Arg::new(*old)
                    .long(*old)
                    .hide(true)
                    .action(ArgAction::Set)
                    .conflicts_with(*new),
            );
        }
        cmd.arg(
            Arg::new("preset")
                .long("preset")
                .value_name("PRESET")
                .value_parser(["gait2392", "thesis", "mocoinverse"])
                .help_heading("Settings")
                .help("The muscle model's values at once: gait2392 (the defaults), thesis (the thesis' model) or mocoinverse (OpenSim Moco's MocoInverse walking example: De Groote curves 1.5 times wider, no passive forces); flags given beside it win"),
        )
        .arg(
            Arg::new("set")
                .long("set")
                .value_name("PATH=VALUE")
                .action(ArgAction::Append)
                .help_heading("Settings")
                .help("Any setting by its path, e.g. --set signal.qa.spike_min_m=0.02 (`gaitlab settings TRIAL` lists them)"),
        )
        .arg(
            Arg::new("settings")
                .long("settings")
                .value_name("FILE")
                .value_parser(clap::value_parser!(PathBuf))
                .help_heading("Settings")
                .help("A settings file (TOML, as `gaitlab settings` prints), applied before the flags"),
        )
        .arg(
            Arg::new("cycle")
                .long("cycle")
                .value_name("START-END|auto")
                .help_heading("Settings")
                .help("The analysed window in seconds (e.g. 1.1-2.2), or auto (the best stride)"),
        )
    }
    fn augment_args_for_update(cmd: clap::Command) -> clap::Command {
        Self::augment_args(cmd)
    }
}

impl SettingsArgs {
    /// The layers these arguments make: the settings file's, then the flags'.
    pub fn layers(&self) -> gaitlab::error::Result<Vec<Layer>> {
        let mut out = Vec::new();
        if let Some(p) = &self.file {
            let text = gaitlab::io::read_text_limited(p, gaitlab::io::MAX_TEXT_BYTES)?;
            let table: toml::Table = text
                .parse()
                .map_err(|e: toml::de::Error| gaitlab::error::Error::format(p, "", e.message().to_string()))?;
            out.push(Layer::from_table(Origin::File, p.display().to_string(), "", &table)?);
        }
        let mut flags = Layer::new(Origin::Flag, "");
        if let Some(p) = &self.preset {
            flags.set_preset(gaitlab::settings::Preset::parse(p)?, format!("--preset {p}"));
        }
        for (it, v, flag) in &self.values {
            flags.set_text(it.path, v, flag.clone())?;
            if let Some((old, new)) = DEPRECATED_FLAGS.iter().find(|(old, _)| flag == &format!("--{old}")) {
                flags.notes.push(format!(
                    "flag --{old} is now --{new}: it still works, but write --{new}"
                ));
            }
        }
        if let Some(c) = &self.cycle {
            flags.set_cycle(c, "--cycle")?;
        }
        for kv in &self.set {
            let (path, value) = kv.split_once('=').ok_or_else(|| {
                gaitlab::error::Error::setting("--set", format!("'{kv}': expected PATH=VALUE, e.g. signal.pad_s=0.5"))
            })?;
            flags.set_text(path.trim(), value, format!("--set {}", path.trim()))?;
        }
        out.push(flags);
        Ok(out)
    }
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Report what a trial holds and whether it can be analysed.
    Check {
        #[command(flatten)]
        trial: TrialArgs,
        #[command(flatten)]
        settings: SettingsArgs,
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
        settings: SettingsArgs,
    },
    /// Print the effective settings of a trial as TOML, each value with a comment saying
    /// where it came from (default, manifest, settings file, flag): what `run` would use.
    Settings {
        #[command(flatten)]
        trial: TrialArgs,
        #[command(flatten)]
        settings: SettingsArgs,
        /// JSON instead of TOML: each value {"value", "source"}.
        #[arg(long)]
        json: bool,
    },
    /// Write files for other tools: `opensim` (markers.trc, grf.mot, external_loads.xml).
    #[command(subcommand)]
    Export(ExportCommand),
    /// Generate the synthetic demo trial (deterministic).
    Demo(DemoArgs),
    /// Marker protocols: `new` writes one from a static trial's marker names.
    #[command(subcommand)]
    Protocol(ProtocolCommand),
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
    /// The session report: one self-contained HTML file (inline figures and styles, a print
    /// stylesheet for A4/Letter) from a batch output — or a session folder, batched first
    /// into OUT's stem + ".batch". Two folders give the comparison report, with statistical
    /// parametric mapping over the cycle and spm.csv beside it.
    Report {
        /// A batch output or session folder; a second one compares the two (A then B).
        #[arg(required = true, num_args = 1..=2)]
        dirs: Vec<PathBuf>,
        /// The HTML file to write.
        #[arg(long)]
        out: PathBuf,
        /// Normative bands (CSV, or the .xlsx/.xls workbook as published; docs/formats.md).
        #[arg(long)]
        normative: Option<PathBuf>,
        /// The normative file's group (a speed class "Free", a centre).
        #[arg(long = "group", alias = "normative-group")]
        group: Option<String>,
        /// The report's title.
        #[arg(long)]
        title: Option<String>,
        /// Whose curves: auto (the independent Plug-in Gait segments when every trial has
        /// them, else the multibody model), multibody or segments.
        #[arg(long, default_value = "auto")]
        model: String,
    },
    /// Open the terminal workstation on the trials under PATHs (default: the current
    /// folder) plus the embedded demo.
    Tui {
        /// Folders to search for trials (manifests, .c3d) or trial files.
        paths: Vec<PathBuf>,
        /// Colour theme: dark, light or high-contrast.
        #[arg(long)]
        theme: Option<String>,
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

/// `gaitlab protocol …`.
#[derive(Debug, Subcommand)]
pub enum ProtocolCommand {
    /// Write a commented protocol from a static trial: anatomical landmarks recognised by
    /// name (RASI, R_ASIS, R.ASIS, asis_r, R.Knee.Lat …), cluster markers by name or by
    /// moving rigidly with a segment in the walk, recipes chosen from what is there (Harrington
    /// or Davis hips, epicondyle/malleolus midpoints carried by clusters, chord function), and
    /// what could not be placed said.
    New {
        /// The static (calibration) trial.
        static_trial: PathBuf,
        /// A walking trial of the session: which markers it keeps, which move together.
        #[arg(long)]
        walk: Option<PathBuf>,
        /// The protocol file to write (NAME.toml; its stem is the protocol's name).
        #[arg(long)]
        out: PathBuf,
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
        #[command(flatten)]
        settings: SettingsArgs,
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
        #[command(flatten)]
        settings: SettingsArgs,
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
    #[command(flatten)]
    pub settings: SettingsArgs,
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
    /// Recording length in seconds (default 1.35: one stride and a bit); longer ones walk
    /// on with the same gait (600 = a 10-minute, 60 000-frame recording).
    #[arg(long)]
    pub duration: Option<f64>,
}

/// Load the trial with the command line's overrides. A bare .c3d without `--protocol`
/// gets the shipped protocol whose markers it has; when none matches, `run` stops with the
/// best candidates and what each lacks, `check` reports the same as a warning.
fn load(a: &TrialArgs, need_protocol: bool) -> gaitlab::error::Result<gaitlab::trial::Trial> {
    let src = TrialSource::from_arg(&a.trial)?;
    let both = |v: Option<f64>| [v, v];
    gaitlab::session::open(
        &src,
        &LoadOptions {
            mass_kg: a.mass_kg,
            height_m: a.height_m,
            static_path: a.static_trial.clone(),
            anthropometry: gaitlab::trial::Anthropometry {
                leg_length_m: both(a.leg_length_m),
                knee_width_m: both(a.knee_width_m),
                ankle_width_m: both(a.ankle_width_m),
                elbow_width_m: both(a.elbow_width_m),
                asis_trochanter_m: [None, None],
                inter_asis_m: a.inter_asis_m,
                marker_diameter_m: a.marker_diameter_m,
                flat_foot: a.flat_foot.then_some(true),
                ..Default::default()
            },
            subject_name: a.subject.clone(),
            ..Default::default()
        },
        a.protocol.as_deref(),
        need_protocol,
    )
}

/// Print an error the way every command does; the exit status of a failure.
fn fail(e: &gaitlab::error::Error) -> i32 {
    eprintln!("gaitlab: {e}");
    2
}

/// Run the CLI; returns the process exit code.
pub fn main() -> i32 {
    let cli = Cli::parse();
    match cli.command {
        Some(Command::Check { trial, settings, json }) => check_command(&trial, &settings, json),
        Some(Command::Run { trial, out, settings }) => match run_command(&trial, &out, &settings) {
            Ok(()) => 0,
            Err(e) => fail(&e),
        },
        Some(Command::Settings { trial, settings, json }) => {
            match load(&trial, false).and_then(|t| effective(&settings, &t)) {
                Ok(e) if json => match serde_json::to_string_pretty(&e.to_json()) {
                    Ok(text) => {
                        println!("{text}");
                        0
                    }
                    Err(err) => fail(&gaitlab::error::Error::Trial(format!("settings as JSON: {err}"))),
                },
                Ok(e) => {
                    print!("{}", e.to_commented_toml());
                    0
                }
                Err(e) => fail(&e),
            }
        }
        Some(Command::Demo(a)) => {
            if !(a.noise >= 0.0) {
                eprintln!("gaitlab: --noise must be ≥ 0 mm");
                return 2;
            }
            match gaitlab::demo::write(
                &a.out,
                &gaitlab::demo::DemoOptions {
                    noise_mm: a.noise,
                    seed: a.seed,
                    duration_s: a.duration,
                },
            ) {
                Ok(files) => {
                    for f in files {
                        println!("wrote {}", f.display());
                    }
                    0
                }
                Err(e) => fail(&e),
            }
        }
        Some(Command::Protocol(ProtocolCommand::New {
            static_trial,
            walk,
            out,
        })) => protocol_new(&static_trial, walk.as_deref(), &out),
        Some(Command::Init { dir, force }) => match gaitlab::session::init(&dir, force) {
            Ok(entries) => {
                for e in entries {
                    match e.manifest {
                        Some(m) => println!("wrote {}: {}", m.display(), e.note),
                        None => println!("{}: {}", e.capture.display(), e.note),
                    }
                }
                0
            }
            Err(e) => fail(&e),
        },
        Some(Command::Export(ExportCommand::Opensim {
            trial,
            settings,
            out,
            filtered: _,
            raw,
        })) => match export_opensim(&trial, &settings, &out, raw) {
            Ok(()) => 0,
            Err(e) => fail(&e),
        },
        Some(Command::Export(ExportCommand::C3d { trial, settings, out })) => {
            match export_c3d(&trial, &settings, &out) {
                Ok(()) => 0,
                Err(e) => fail(&e),
            }
        }
        Some(Command::Batch(a)) => match batch_command(&a) {
            Ok(code) => code,
            Err(e) => fail(&e),
        },
        Some(Command::Report {
            dirs,
            out,
            normative,
            group,
            title,
            model,
        }) => match report_command(&dirs, &out, normative.as_deref(), group.as_deref(), title, &model) {
            Ok(code) => code,
            Err(e) => fail(&e),
        },
        Some(Command::Tui {
            paths,
            theme,
            out,
            normative,
            normative_group,
        }) => {
            // Pointed at captures: they come first. Bare `gaitlab tui`: the demo first.
            let demo_first = paths.is_empty();
            let paths = if paths.is_empty() {
                vec![PathBuf::from(".")]
            } else {
                paths
            };
            let normative = match normative.map(|p| gaitlab::normative::load(&p, normative_group.as_deref())) {
                Some(Ok(n)) => Some(n),
                Some(Err(e)) => return fail(&e),
                None => None,
            };
            crate::tui::run(
                paths,
                theme.as_deref().unwrap_or(&cli.theme),
                out,
                normative,
                demo_first,
            )
        }
        // `gaitlab` alone (`cargo run --release`): the embedded demo first, analysed at once.
        None => crate::tui::run(
            vec![PathBuf::from(".")],
            &cli.theme,
            PathBuf::from("gaitlab-out"),
            None,
            true,
        ),
    }
}

fn check_command(trial: &TrialArgs, settings: &SettingsArgs, json: bool) -> i32 {
    let result = load(trial, false).and_then(|t| {
        let e = effective(settings, &t)?;
        let mut rep = gaitlab::check::check_in(&gaitlab::context::Context::silent(), &t, &e.settings)?;
        rep.settings_notes = e.notes.clone();
        rep.settings_notes.dedup();
        Ok(rep)
    });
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
            fail(&e)
        }
    }
}

/// The effective settings of `trial` under these arguments: its manifest's, then the
/// settings file's, then the flags'.
pub fn effective(
    a: &SettingsArgs,
    trial: &gaitlab::trial::Trial,
) -> gaitlab::error::Result<gaitlab::settings::Effective> {
    gaitlab::pipeline::settings_for(trial, &a.layers()?)
}

fn run_command(a: &TrialArgs, out: &std::path::Path, s: &SettingsArgs) -> gaitlab::error::Result<()> {
    let result = run_into(a, out, s);
    // A failed run leaves its reason beside the results it would have written (a batch
    // merge, e.g. of a Slurm array, reads it), when the folder can be written at all: an
    // I/O failure (a full disk, a name too long) is a failure like any other.
    if let Err(e) = &result {
        let _ = gaitlab::batch::record_failure(out, std::path::Path::new(&a.trial), &e.to_string().replace('\n', " "));
    }
    result
}

fn run_into(a: &TrialArgs, out: &std::path::Path, sa: &SettingsArgs) -> gaitlab::error::Result<()> {
    let trial = load(a, true)?;
    let e = effective(sa, &trial)?;
    for n in &e.notes {
        eprintln!("gaitlab: note: {n}");
    }
    std::fs::create_dir_all(out).map_err(|err| gaitlab::error::Error::io(out, err))?;
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let (tx, rx) = std::sync::mpsc::channel();
    let printer = std::thread::spawn(move || {
        let mut last = None;
        for p in rx {
            let p: gaitlab::pipeline::Progress = p;
            if last != Some(p.stage) {
                eprintln!("gaitlab: {} …", p.stage.name());
                last = Some(p.stage);
            }
        }
    });
    let result = gaitlab::pipeline::run(&trial, &e.settings, Some(&tx), &cancel);
    drop(tx);
    let _ = printer.join();
    let r = result?;
    eprintln!("gaitlab: {}: {}", trial.name, r.preflight.headline());
    eprintln!("gaitlab: gives {}", r.preflight.gives());
    let files = gaitlab::export::write_run(out, &trial, &r, &e)?;
    let _ = std::fs::remove_file(out.join("failed.json"));
    for f in files {
        println!("wrote {}", f.display());
    }
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}

fn export_opensim(a: &TrialArgs, sa: &SettingsArgs, out: &std::path::Path, raw: bool) -> gaitlab::error::Result<()> {
    // Nothing is read or written before the folder is known to be writable.
    gaitlab::export::opensim::check_writable(out)?;
    let trial = load(a, false)?;
    let mut s = effective(sa, &trial)?.settings;
    if raw {
        s.signal.marker_cutoff_hz = None;
        s.signal.force_cutoff_hz = None;
    }
    let prepared = gaitlab::pipeline::prepare_in(&gaitlab::context::Context::silent(), &trial, &s)?;
    let w = gaitlab::export::opensim::write_interchange(out, &trial, &prepared, raw)?;
    for f in &w.files {
        println!("wrote {}", f.display());
    }
    for n in &w.notes {
        eprintln!("gaitlab: {n}");
    }
    Ok(())
}

fn export_c3d(a: &TrialArgs, sa: &SettingsArgs, out: &std::path::Path) -> gaitlab::error::Result<()> {
    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    gaitlab::export::opensim::check_writable(dir)?;
    let trial = load(a, true)?;
    if let Some(name) = out.file_name() {
        gaitlab::export::refuse_inputs(dir, &[std::path::PathBuf::from(name)], &trial)?;
    }
    let mut s = effective(sa, &trial)?.settings;
    // The model outputs need the kinematics and dynamics, not the muscles.
    s.optimization.cost = gaitlab::settings::CostChoice::None;
    let r = gaitlab::pipeline::run_in(&gaitlab::context::Context::silent(), &trial, &s)?;
    let w = gaitlab::export::c3d::write(out, &trial, &r)?;
    println!("wrote {} ({} gaitlab outputs)", w.path.display(), w.outputs.len());
    for n in &w.notes {
        eprintln!("gaitlab: {n}");
    }
    Ok(())
}

fn batch_command(a: &BatchArgs) -> gaitlab::error::Result<i32> {
    use gaitlab::batch;
    use std::io::IsTerminal;
    let normative = match &a.normative {
        Some(p) => {
            let n = gaitlab::normative::load(p, a.normative_group.as_deref())?;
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
        return Err(gaitlab::error::Error::Trial(
            "give the folders or trial files to analyse (or --merge DIR)".into(),
        ));
    }
    // One layer over every trial's own settings: the settings file's, then the flags'.
    let mut layer = Layer::new(Origin::Flag, "");
    for l in a.settings.layers()? {
        if let Some((p, detail)) = l.preset {
            layer.set_preset(p, detail);
        }
        layer.notes.extend(l.notes);
        for e in l.entries {
            layer.set(&e.path, e.value, e.detail);
        }
    }
    let tasks = batch_tasks(&a.trials)?;
    if let Some(dir) = &a.slurm {
        let s = batch::SlurmOptions {
            partition: a.slurm_partition.clone(),
            time: a.slurm_time.clone(),
            mem: a.slurm_mem.clone(),
            cpus: a.slurm_cpus.max(1),
            max_running: None,
        };
        let script = batch::write_slurm(dir, &tasks, &layer, &s)?;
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
        return Err(gaitlab::error::Error::Trial("--out DIR is needed".into()));
    };
    std::fs::create_dir_all(out).map_err(|e| gaitlab::error::Error::io(out, e))?;
    batch::write_tasks(out, &tasks)?;
    batch::write_settings(out, &layer)?;
    for n in &layer.notes {
        eprintln!("gaitlab: note: {n}");
    }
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
    let ctx = gaitlab::context::Context::silent();
    let outcomes = batch::run_all(&ctx, &tasks, out, &layer, jobs, a.force, &progress);
    let runs = tasks
        .iter()
        .zip(&outcomes)
        .map(|(t, (o, _))| (t.id.clone(), o.word().to_string()))
        .collect();
    let rep = batch::merge(out, normative.as_ref(), &runs)?;
    Ok(report(&rep, out))
}

fn report_command(
    dirs: &[PathBuf],
    out: &Path,
    normative: Option<&Path>,
    group: Option<&str>,
    title: Option<String>,
    model: &str,
) -> gaitlab::error::Result<i32> {
    let model = gaitlab::report::ReportModel::parse(model)?;
    let normative = match normative {
        Some(p) => {
            let n = gaitlab::normative::load(p, group)?;
            for note in &n.notes {
                eprintln!("gaitlab: {note}");
            }
            Some(n)
        }
        None => None,
    };
    let mut batched = Vec::new();
    for (i, d) in dirs.iter().enumerate() {
        batched.push(batch_output_of(d, out, i, normative.as_ref())?);
    }
    let o = gaitlab::report::ReportOptions {
        title,
        normative: normative.as_ref(),
        model,
    };
    let start = std::time::Instant::now();
    let written = match batched.as_slice() {
        [a] => vec![gaitlab::report::write_session(a, out, &o)?],
        [a, b] => gaitlab::report::write_comparison(a, b, out, &o)?,
        _ => unreachable!("clap takes one or two folders"),
    };
    for w in &written {
        println!("wrote {}", w.display());
    }
    eprintln!("gaitlab: report written in {:.2} s", start.elapsed().as_secs_f64());
    Ok(0)
}

/// A batch output as it is, or a session folder batched into `<out stem>[.N].batch` beside
/// the report (kept: the report's tables and every trial's results).
fn batch_output_of(
    dir: &Path,
    out: &Path,
    index: usize,
    normative: Option<&gaitlab::normative::Normative>,
) -> gaitlab::error::Result<PathBuf> {
    use gaitlab::batch;
    if dir.join("tasks.tsv").is_file() {
        return Ok(dir.to_path_buf());
    }
    let stem = out
        .file_stem()
        .map_or("report".into(), |s| s.to_string_lossy().to_string());
    let name = if index == 0 {
        format!("{stem}.batch")
    } else {
        format!("{stem}.{}.batch", index + 1)
    };
    let target = out.parent().unwrap_or(Path::new(".")).join(name);
    let tasks = batch_tasks(&[dir.to_path_buf()])?;
    if tasks.is_empty() {
        return Err(gaitlab::error::Error::Trial(format!(
            "{}: neither a batch output (tasks.tsv) nor a folder with trials",
            dir.display()
        )));
    }
    eprintln!(
        "gaitlab: {} is not a batch output: analysing its {} trial(s) into {}",
        dir.display(),
        tasks.len(),
        target.display()
    );
    std::fs::create_dir_all(&target).map_err(|e| gaitlab::error::Error::io(&target, e))?;
    let layer = Layer::new(Origin::Flag, "");
    batch::write_tasks(&target, &tasks)?;
    batch::write_settings(&target, &layer)?;
    let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let ctx = gaitlab::context::Context::silent();
    let outcomes = batch::run_all(
        &ctx,
        &tasks,
        &target,
        &layer,
        jobs,
        false,
        &|p: &batch::BatchProgress| {
            eprintln!("gaitlab: [{}/{}] {} {}", p.done, p.total, p.id, p.outcome.word());
        },
    );
    let runs = tasks
        .iter()
        .zip(&outcomes)
        .map(|(t, (o, _))| (t.id.clone(), o.word().to_string()))
        .collect();
    batch::merge(&target, normative, &runs)?;
    Ok(target)
}

/// The batch's trials under `paths`, the statics found in folders named and left out.
fn batch_tasks(paths: &[std::path::PathBuf]) -> gaitlab::error::Result<Vec<gaitlab::batch::Task>> {
    let plan = gaitlab::batch::plan(paths);
    for p in &plan.statics {
        println!(
            "  static  {}: a static (calibration) trial — not analysed on its own, paired with the walks beside it",
            p.display()
        );
    }
    for (p, why) in &plan.skipped {
        println!("  skipped {}: {why}", p.display().to_string().escape_debug());
    }
    if plan.tasks.is_empty() {
        return Err(gaitlab::error::Error::Trial(format!(
            "no trials (manifests, .c3d or .trc) under {}",
            paths
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    Ok(plan.tasks)
}

/// `gaitlab protocol new`.
fn protocol_new(static_trial: &Path, walk: Option<&Path>, out: &Path) -> i32 {
    let name = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "generated".into());
    let tables = match gaitlab::model::ModelTables::process() {
        Ok(t) => t,
        Err(e) => return fail(&e),
    };
    match gaitlab::protocol::generate::from_files(static_trial, walk, &name, &tables)
        .and_then(|g| gaitlab::protocol::generate::write(out, &g).map(|()| g))
    {
        Ok(g) => {
            for p in &g.placed {
                println!("placed {p}");
            }
            for p in &g.not_placed {
                println!("not placed: {p}");
            }
            println!("wrote {}", out.display());
            0
        }
        Err(e) => fail(&e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gaitlab::settings::layers::{current_text, default_text};

    /// A value for `it` other than its default, as a user types it.
    fn other_value(it: &catalog::Item) -> String {
        let d = default_text(it.path).unwrap_or_default();
        if let Some(c) = it.choices.iter().find(|c| **c != d) {
            return c.to_string();
        }
        match d.as_str() {
            "on" => "off".into(),
            "off" => "on".into(),
            // An optional width without a default: a journal's double column.
            "" if it.path == "export.figure_width_mm" => "174".into(),
            _ => {
                let x: f64 = d.parse().unwrap_or(1.0);
                // Inside every range the settings check: a small change.
                format!("{}", x * 0.9 + 0.01)
            }
        }
    }

    fn settings_of(args: &[String]) -> gaitlab::settings::Effective {
        let mut all = vec!["gaitlab".to_string(), "settings".into(), "demo".into()];
        all.extend(args.iter().cloned());
        let cli = Cli::try_parse_from(&all).unwrap_or_else(|e| panic!("{all:?}: {e}"));
        let Some(Command::Settings { settings, .. }) = cli.command else {
            panic!("not the settings command")
        };
        gaitlab::settings::Layers::new(settings.layers().unwrap())
            .resolve()
            .unwrap()
    }

    #[test]
    fn every_flag_reaches_its_setting() {
        for it in catalog::ITEMS {
            let v = other_value(it);
            let args: Vec<String> = if it.switch {
                vec![format!("--{}", it.flag)]
            } else {
                vec![format!("--{}", it.flag), v.clone()]
            };
            let e = settings_of(&args);
            let got = current_text(&e.settings, it.path).unwrap();
            let want = if it.switch { "on".to_string() } else { v.clone() };
            assert_eq!(got, want, "--{} {v} sets {}", it.flag, it.path);
            assert_eq!(e.source(it.path).to_string(), format!("flag --{}", it.flag));
            assert_ne!(got, default_text(it.path).unwrap_or_default(), "{} changed", it.path);
            for alias in it.aliases {
                let mut a = args.clone();
                a[0] = format!("--{alias}");
                assert_eq!(
                    current_text(&settings_of(&a).settings, it.path).unwrap(),
                    want,
                    "--{alias}"
                );
            }
        }
        // --preset, --set, --cycle.
        let e = settings_of(&[
            "--preset".into(),
            "thesis".into(),
            "--curves".into(),
            "degroote2016".into(),
        ]);
        assert_eq!(e.settings.kinematics.knee, gaitlab::settings::KneeModel::Hinge);
        assert_eq!(e.settings.muscles.curves, gaitlab::settings::Curves::Degroote2016);
        let e = settings_of(&["--set".into(), "signal.qa.spike_min_m=0.02".into()]);
        assert_eq!(e.settings.signal.qa.spike_min_m, 0.02);
        let e = settings_of(&["--cycle".into(), "1.1-2.2".into()]);
        assert_eq!(
            (e.settings.cycle.start_s, e.settings.cycle.end_s),
            (Some(1.1), Some(2.2))
        );
    }
}
