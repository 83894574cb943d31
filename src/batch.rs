//! `gaitlab batch`: a folder of trials (or a study) run side by side on all cores, or as a
//! Slurm job array, and merged into one summary.
//!
//! Every trial's results go to `<out>/<id>/` exactly as `gaitlab run` writes them; its
//! failure to `<out>/<id>/failed.json`. [`merge`] then reads only those folders (and
//! `<out>/tasks.tsv`, the list of trials), so a local batch and a merged Slurm array give
//! the same `summary.csv`, `cycles.csv`, `normalized/<table>_<side>.csv` and
//! `session.svg`.

use crate::context::Context;
use crate::cycles::{SideCurves, TableKind};
use crate::error::{Error, Result};
use crate::pipeline::Settings;
use crate::settings::Layer;
use crate::trial::Side;
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// One trial of a batch.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Task {
    /// Result folder name (unique in the batch).
    pub id: String,
    /// Manifest or .c3d.
    pub path: PathBuf,
}

/// The list of trials: one per manifest or capture found under `paths`
/// ([`crate::session::discover_trials`]), ids unique (the file stem, else parent_stem, else
/// with a number).
pub fn tasks(paths: &[PathBuf]) -> Vec<Task> {
    plan(paths).tasks
}

/// What a batch over `paths` runs and what it leaves out.
#[derive(Debug, Clone, Default)]
pub struct Plan {
    pub tasks: Vec<Task>,
    /// Static (calibration) captures found in folders: they calibrate the walks beside them
    /// and have no cycle of their own (a file named directly is always a task).
    pub statics: Vec<PathBuf>,
    /// Files passed over, with why: special files, names a task list cannot carry (a
    /// newline, tab or carriage return; not UTF-8) — rename them.
    pub skipped: Vec<(PathBuf, String)>,
}

/// The batch's trials under `paths` (see [`Plan`]).
pub fn plan(paths: &[PathBuf]) -> Plan {
    let (mut found, mut skipped) = crate::session::discover(paths);
    found.retain(|p| match task_name_problem(p) {
        Some(why) => {
            skipped.push((p.clone(), why));
            false
        }
        None => true,
    });
    let mut statics = Vec::new();
    found.retain(|p| {
        let given = paths.iter().any(|g| g == p);
        let is_static = !given
            && p.extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("c3d") || e.eq_ignore_ascii_case("trc"))
            && crate::session::is_static_capture(p);
        if is_static {
            statics.push(p.clone());
        }
        !is_static
    });
    Plan {
        tasks: name_tasks(found),
        statics,
        skipped,
    }
}

/// Why a path cannot be a task (tasks.tsv is one `id<TAB>path` line per task, read back by
/// the array's shell script and by `--merge`): None when it can.
fn task_name_problem(p: &Path) -> Option<String> {
    let Some(text) = p.to_str() else {
        return Some("its name is not UTF-8: the task list cannot carry it — rename it".into());
    };
    text.chars()
        .any(|c| c == '\n' || c == '\r' || c == '\t' || c == '\0')
        .then(|| "its name holds a newline, tab or carriage return: the task list cannot carry it — rename it".into())
}

/// Tasks with unique ids for `found`.
fn name_tasks(found: Vec<PathBuf>) -> Vec<Task> {
    let mut out: Vec<Task> = Vec::new();
    for p in found {
        let stem = crate::export::safe_stem(
            &p.file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_default(),
        );
        let parent = p
            .parent()
            .and_then(|d| d.file_name())
            .map(|s| crate::export::safe_stem(&s.to_string_lossy()))
            .unwrap_or_default();
        let mut id = stem.clone();
        if out.iter().any(|t| t.id == id) {
            id = format!("{parent}_{stem}");
        }
        let mut n = 2;
        while out.iter().any(|t| t.id == id) {
            id = format!("{parent}_{stem}_{n}");
            n += 1;
        }
        out.push(Task {
            id,
            path: std::fs::canonicalize(&p).unwrap_or(p),
        });
    }
    out
}

/// `<out>/tasks.tsv`: `id<TAB>path` per line, in array order.
pub fn write_tasks(out: &Path, tasks: &[Task]) -> Result<PathBuf> {
    let mut text = String::new();
    for t in tasks {
        text.push_str(&format!("{}\t{}\n", t.id, t.path.display()));
    }
    let p = out.join("tasks.tsv");
    crate::io::atomic_write(&p, text.as_bytes())?;
    Ok(p)
}

/// Read `<out>/tasks.tsv` back.
pub(crate) fn read_tasks(out: &Path) -> Result<Vec<Task>> {
    let p = out.join("tasks.tsv");
    let text = std::fs::read_to_string(&p).map_err(|e| {
        Error::Trial(format!(
            "{}: {e} (a batch folder holds the task list `gaitlab batch` writes)",
            p.display()
        ))
    })?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            let (id, path) = l
                .split_once('\t')
                .ok_or_else(|| Error::Trial(format!("{} line {}: expected id<TAB>path", p.display(), i + 1)))?;
            Ok(Task {
                id: id.to_string(),
                path: PathBuf::from(path),
            })
        })
        .collect()
}

/// `<dir>/settings.toml`: the settings a batch gives over each trial's own (its flags and
/// settings file), which every array task and a re-run read back.
pub fn write_settings(dir: &Path, layer: &Layer) -> Result<PathBuf> {
    let p = dir.join("settings.toml");
    let text = format!(
        "# gaitlab batch: settings over each trial's own manifest (gaitlab settings TRIAL --settings this-file shows the result)\n{}",
        layer.to_toml()
    );
    crate::io::atomic_write(&p, text.as_bytes())?;
    Ok(p)
}

/// What happened to one trial in this run.
#[derive(Debug, Clone, PartialEq)]
pub enum TrialOutcome {
    /// Analysed and written.
    Ran,
    /// Its results were complete and up to date (same settings, inputs and version).
    UpToDate,
    /// Failed, with the one-line reason (also in failed.json).
    Failed(String),
}

impl TrialOutcome {
    /// "ran", "up to date", "failed".
    pub fn word(&self) -> &'static str {
        match self {
            TrialOutcome::Ran => "ran",
            TrialOutcome::UpToDate => "up to date",
            TrialOutcome::Failed(_) => "failed",
        }
    }
}

/// Whether `dir/report.json` holds results of this trial with these settings, inputs and
/// gaitlab version.
pub(crate) fn up_to_date(dir: &Path, trial: &crate::trial::Trial, settings: &Settings) -> bool {
    let Ok(text) = std::fs::read_to_string(dir.join("report.json")) else {
        return false;
    };
    let Ok(r) = serde_json::from_str::<Value>(&text) else {
        return false;
    };
    let Ok(s) = serde_json::to_value(settings) else {
        return false;
    };
    r["gaitlab_version"] == json!(env!("CARGO_PKG_VERSION"))
        && r["settings"] == s
        && r["inputs"] == crate::export::tables::inputs_json(trial)
}

/// Record a failed run in `dir`: failed.json with the reason, and no report.json left from
/// an earlier run (the merge must not take old results for new ones).
pub fn record_failure(dir: &Path, trial: &Path, reason: &str) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let _ = std::fs::remove_file(dir.join("report.json"));
    let v = json!({
        "trial": trial.display().to_string(),
        "error": reason,
        "gaitlab_version": env!("CARGO_PKG_VERSION"),
    });
    crate::io::atomic_write(&dir.join("failed.json"), v.to_string().as_bytes())
}

/// Run one trial into `dir` (as `gaitlab run` does), unless up to date and not `force`.
pub(crate) fn run_trial(ctx: &Context, path: &Path, dir: &Path, layer: &Layer, force: bool) -> TrialOutcome {
    let result = (|| -> Result<TrialOutcome> {
        let src = crate::trial::TrialSource::resolve(path)?;
        let trial = crate::session::open(&src, &Default::default(), None, true)?;
        let effective = crate::pipeline::settings_for(&trial, std::slice::from_ref(layer))?;
        let s = &effective.settings;
        if !force && up_to_date(dir, &trial, s) {
            return Ok(TrialOutcome::UpToDate);
        }
        let r = crate::pipeline::run_in(ctx, &trial, s)?;
        if r.motion.is_none() {
            // Nothing analysed (an analog-only recording; only the signal stage ran): a
            // failure with its reason, not a run.
            let why = r.warnings.first().map_or("no kinematics", |w| w.message.as_str());
            return Err(Error::Trial(format!("produced no analysis: {why}")));
        }
        crate::export::write_run(dir, &trial, &r, &effective)?;
        let _ = std::fs::remove_file(dir.join("failed.json"));
        Ok(TrialOutcome::Ran)
    })();
    match result {
        Ok(o) => o,
        Err(e) => {
            let reason = e.to_string().replace('\n', " ");
            let _ = record_failure(dir, path, &reason);
            TrialOutcome::Failed(reason)
        }
    }
}

/// Progress of a batch, reported after each trial.
#[derive(Debug, Clone)]
pub struct BatchProgress {
    pub done: usize,
    pub total: usize,
    pub failed: usize,
    pub id: String,
    pub outcome: TrialOutcome,
    pub seconds: f64,
    pub elapsed_s: f64,
}

impl BatchProgress {
    /// Estimated seconds left (from the mean time per trial so far).
    pub fn eta_s(&self) -> f64 {
        if self.done == 0 {
            return f64::NAN;
        }
        self.elapsed_s / self.done as f64 * (self.total - self.done) as f64
    }
}

/// Run every task with `jobs` trials at a time, each with `ctx.threads / jobs` threads for
/// its per-frame work (so one trial at a time still uses every core), calling `progress`
/// after each; one trial's failure never stops the others.
pub fn run_all(
    ctx: &Context,
    tasks: &[Task],
    out: &Path,
    layer: &Layer,
    jobs: usize,
    force: bool,
    progress: &(dyn Fn(&BatchProgress) + Sync),
) -> Vec<(TrialOutcome, f64)> {
    let jobs = jobs.clamp(1, tasks.len().max(1));
    // The context's thread budget shared among the trials running at once.
    let per_trial = ctx.quiet().with_threads((ctx.threads / jobs).max(1));
    let results: Mutex<Vec<Option<(TrialOutcome, f64)>>> = Mutex::new(vec![None; tasks.len()]);
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let failed = AtomicUsize::new(0);
    let start = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= tasks.len() || ctx.cancelled() {
                        break;
                    }
                    let t0 = Instant::now();
                    let t = &tasks[i];
                    // A panic in one trial is that trial's failure.
                    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        run_trial(&per_trial, &t.path, &out.join(&t.id), layer, force)
                    }))
                    .unwrap_or_else(|_| {
                        let reason = "the analysis panicked (a bug: please report it with this trial)".to_string();
                        let _ = record_failure(&out.join(&t.id), &t.path, &reason);
                        TrialOutcome::Failed(reason)
                    });
                    let secs = t0.elapsed().as_secs_f64();
                    if matches!(outcome, TrialOutcome::Failed(_)) {
                        failed.fetch_add(1, Ordering::Relaxed);
                    }
                    let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                    progress(&BatchProgress {
                        done: d,
                        total: tasks.len(),
                        failed: failed.load(Ordering::Relaxed),
                        id: t.id.clone(),
                        outcome: outcome.clone(),
                        seconds: secs,
                        elapsed_s: start.elapsed().as_secs_f64(),
                    });
                    if let Ok(mut r) = results.lock() {
                        r[i] = Some((outcome, secs));
                    }
                }
            });
        }
    });
    results
        .into_inner()
        .unwrap_or_default()
        .into_iter()
        .map(|r| r.unwrap_or((TrialOutcome::Failed("not run (cancelled)".into()), 0.0)))
        .collect()
}

/// Columns of summary.csv.
pub(crate) const SUMMARY_COLUMNS: [&str; 19] = [
    "trial",
    "status",
    "reason",
    "run",
    "qa_status",
    "assumed",
    "cycles_right",
    "cycles_left",
    "kinetic_cycles_right",
    "kinetic_cycles_left",
    "frames",
    "marker_rms_mm",
    "residual_force_max_n",
    "residual_moment_max_nm",
    "so_frames_with_reserves",
    "so_reserve_max_nm",
    "warnings",
    "seconds",
    "source",
];

/// What a merge found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MergeReport {
    pub ok: Vec<String>,
    /// (id, reason).
    pub failed: Vec<(String, String)>,
    /// Tasks with neither results nor a recorded failure.
    pub missing: Vec<String>,
    pub files: Vec<PathBuf>,
    /// Cycles merged per side [right, left].
    pub cycles: [usize; 2],
}

fn num(v: &Value, digits: usize) -> String {
    v.as_f64().map_or(String::new(), |x| format!("{x:.digits$}"))
}

/// One summary.csv row of a finished trial.
fn summary_row(id: &str, r: &Value, run: &str) -> Vec<String> {
    let counts = &r["cycle_counts"];
    let so = r["so"].as_object();
    let (mut reserves, mut reserve_max) = (0u64, None::<f64>);
    if let Some(so) = so {
        for v in so.values() {
            reserves += v["frames_with_reserves"].as_u64().unwrap_or(0);
            if let Some(m) = v["reserve_max_nm"].as_f64() {
                reserve_max = Some(reserve_max.map_or(m, |x: f64| x.max(m)));
            }
        }
    }
    let seconds: f64 = r["timings_ms"]
        .as_object()
        .map_or(0.0, |t| t.values().filter_map(Value::as_f64).sum::<f64>() / 1e3);
    vec![
        id.to_string(),
        "ok".into(),
        String::new(),
        run.to_string(),
        r["qa_status"].as_str().unwrap_or("").to_string(),
        assumed(r),
        counts["right"].to_string(),
        counts["left"].to_string(),
        counts["right_kinetics"].to_string(),
        counts["left_kinetics"].to_string(),
        r["frames"].as_u64().map_or(String::new(), |f| f.to_string()),
        r["rms_marker_error_m"]
            .as_f64()
            .map_or(String::new(), |x| format!("{:.2}", x * 1e3)),
        num(&r["residual_force_max_n"], 2),
        num(&r["residual_moment_max_nm"], 2),
        if so.is_some_and(|s| !s.is_empty()) {
            reserves.to_string()
        } else {
            String::new()
        },
        reserve_max.map_or(String::new(), |x| format!("{x:.3}")),
        r["warnings"].as_array().map_or(0, |w| w.len()).to_string(),
        format!("{seconds:.2}"),
        r["source"].as_str().unwrap_or("").to_string(),
    ]
}

/// The subject values a result rests on that no source gave: `key=value (source)`, `; `
/// between them (report.json `subject_sources` and `subject`).
fn assumed(r: &Value) -> String {
    // The preflight's own list, as `check` prints it.
    if let Some(list) = r["preflight"]["assumptions"].as_array() {
        return list.iter().filter_map(Value::as_str).collect::<Vec<_>>().join("; ");
    }
    let Some(sources) = r["subject_sources"].as_object() else {
        return String::new();
    };
    let subject = &r["subject"];
    let value = |key: &str| -> Option<f64> {
        let (base, side) = key.split_once('.').map_or((key, None), |(b, s)| (b, Some(s)));
        let v = match base {
            "mass_kg" | "height_m" => &subject[base],
            _ => &subject["anthropometry"][base],
        };
        match side {
            Some("right") => v[0].as_f64(),
            Some("left") => v[1].as_f64(),
            _ => v.as_f64(),
        }
    };
    sources
        .iter()
        .filter_map(|(k, src)| {
            let src = src.as_str()?;
            (src.starts_with("estimated:") || src == "default").then(|| match value(k) {
                Some(v) => format!("{k}={v:.4} ({src})"),
                None => format!("{k} ({src})"),
            })
        })
        .collect::<Vec<_>>()
        .join("; ")
}

pub(crate) fn read_csv_rows(path: &Path) -> Result<(Vec<String>, Vec<Vec<String>>)> {
    let mut r = csv::Reader::from_path(path).map_err(|e| Error::Trial(format!("{}: {e}", path.display())))?;
    let h = r
        .headers()
        .map_err(|e| Error::Trial(format!("{}: {e}", path.display())))?
        .iter()
        .map(str::to_string)
        .collect();
    let rows = r
        .records()
        .map(|x| {
            x.map(|x| x.iter().map(str::to_string).collect())
                .map_err(|e| Error::Trial(format!("{}: {e}", path.display())))
        })
        .collect::<Result<Vec<Vec<String>>>>()?;
    Ok((h, rows))
}

/// Build the batch tables and figure from the finished result folders of `out`:
/// `summary.csv` (one row per task: ok / failed with its reason / missing), `cycles.csv`
/// (one row per cycle with its spatiotemporal parameters), `normalized/<table>_<side>.csv`
/// (mean and SD over every cycle of every trial), `spatiotemporal_summary.csv` and
/// `session.svg` (with the normative band when given), and `gps.csv` (the Gait Profile Score,
/// with a normative set). `runs` adds this run's outcome per
/// task to summary.csv's `run` column.
pub fn merge(
    out: &Path,
    normative: Option<&crate::normative::Normative>,
    runs: &BTreeMap<String, String>,
) -> Result<MergeReport> {
    let tasks = read_tasks(out)?;
    let mut rep = MergeReport::default();
    let mut g = Gathered::default();
    for t in &tasks {
        let dir = out.join(&t.id);
        let run = runs.get(&t.id).cloned().unwrap_or_default();
        let report = std::fs::read_to_string(dir.join("report.json"))
            .ok()
            .and_then(|s| serde_json::from_str::<Value>(&s).ok());
        let Some(r) = report else {
            g.summary.push(absent_row(t, &dir, run, &mut rep));
            continue;
        };
        rep.ok.push(t.id.clone());
        g.summary.push(summary_row(&t.id, &r, &run));
        g.add_cycle_rows(&t.id, &dir);
        g.add_curves(&dir)?;
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let p = out.join("summary.csv");
    crate::export::cycles::write_string_csv(&p, &SUMMARY_COLUMNS, g.summary.iter().cloned())?;
    rep.files.push(p);
    let p = out.join("cycles.csv");
    let header = g.cycle_header.clone().unwrap_or_else(|| {
        let mut h = vec!["trial".to_string(), "foot".into(), "cycle".into()];
        h.extend(crate::export::cycles::CYCLE_COLUMNS.iter().map(|s| s.to_string()));
        h
    });
    let hr: Vec<&str> = header.iter().map(String::as_str).collect();
    crate::export::cycles::write_string_csv(&p, &hr, g.cycle_rows.iter().cloned())?;
    rep.files.push(p);
    rep.files
        .push(write_spatiotemporal_summary(out, &header, &g.cycle_rows)?);
    write_curves(out, normative, g, &mut rep)?;
    Ok(rep)
}

/// The cycles of a batch output's finished trials as session curves, with the mean toe off
/// per side: the multibody model's (`cycles/<table>_<side>.csv`) and the independent
/// segments' (`cycles/<table>_segments_<side>.csv`), read in one pass: what a report draws.
pub fn load_curves(out: &Path) -> Result<[crate::plot::SessionCurves; 2]> {
    let mut g = Gathered::default();
    for t in read_tasks(out)? {
        let dir = out.join(&t.id);
        if dir.join("report.json").is_file() {
            g.add_cycle_rows(&t.id, &dir);
            g.add_curves(&dir)?;
        }
    }
    Ok(g.session_curves())
}

/// The tasks of a batch output (tasks.tsv).
pub fn tasks_of(out: &Path) -> Result<Vec<Task>> {
    read_tasks(out)
}

/// What [`merge`] gathers from the trials' folders.
#[derive(Default)]
struct Gathered {
    summary: Vec<Vec<String>>,
    cycle_rows: Vec<Vec<String>>,
    cycle_header: Option<Vec<String>>,
    curves: BTreeMap<(TableKind, Side), SideCurves>,
    /// The independent segments' cycles.
    segment_curves: BTreeMap<(TableKind, Side), SideCurves>,
    toe_offs: [Vec<f64>; 2],
    trials_with_cycles: usize,
    trials_with_segment_cycles: usize,
}

/// The summary row of a trial without results: failed (with its reason) or missing.
fn absent_row(t: &Task, dir: &Path, run: String, rep: &mut MergeReport) -> Vec<String> {
    let (status, reason) = match std::fs::read_to_string(dir.join("failed.json"))
        .ok()
        .and_then(|s| serde_json::from_str::<Value>(&s).ok())
    {
        Some(f) => {
            let reason = f["error"].as_str().unwrap_or("failed").to_string();
            rep.failed.push((t.id.clone(), reason.clone()));
            ("failed", reason)
        }
        None => {
            rep.missing.push(t.id.clone());
            (
                "missing",
                "no result: the task did not finish (see its log)".to_string(),
            )
        }
    };
    let mut row = vec![String::new(); SUMMARY_COLUMNS.len()];
    row[0] = t.id.clone();
    row[1] = status.into();
    row[2] = reason;
    row[3] = run;
    row[SUMMARY_COLUMNS.len() - 1] = t.path.display().to_string();
    row
}

impl Gathered {
    /// A trial's cycles.csv ⋈ spatiotemporal.csv on (foot, cycle).
    fn add_cycle_rows(&mut self, id: &str, dir: &Path) {
        if let (Ok((ch, crows)), Ok((sh, srows))) = (
            read_csv_rows(&dir.join("cycles.csv")),
            read_csv_rows(&dir.join("spatiotemporal.csv")),
        ) {
            let extra: Vec<String> = sh.iter().skip(2).filter(|c| !ch.contains(c)).cloned().collect();
            let mut header = vec!["trial".to_string()];
            header.extend(ch.iter().cloned());
            header.extend(extra.iter().cloned());
            if self.cycle_header.is_none() {
                self.cycle_header = Some(header);
            }
            let toe = ch.iter().position(|c| c == "toe_off_pct");
            let ok = ch.iter().position(|c| c == "error");
            for row in crows {
                let st = srows
                    .iter()
                    .find(|s| s.first() == row.first() && s.get(1) == row.get(1));
                let side = if row.first().map(String::as_str) == Some("left") {
                    1
                } else {
                    0
                };
                if let (Some(i), Some(e)) = (toe, ok)
                    && row[e].is_empty()
                    && let Ok(v) = row[i].parse::<f64>()
                {
                    self.toe_offs[side].push(v);
                }
                let mut full = vec![id.to_string()];
                full.extend(row.iter().cloned());
                for c in &extra {
                    let k = sh.iter().position(|h| h == c).unwrap_or(0);
                    full.push(st.and_then(|s| s.get(k)).cloned().unwrap_or_default());
                }
                self.cycle_rows.push(full);
            }
        }
    }
    /// A trial's per-cycle curves of every table and side, of the multibody model and of the
    /// independent segments.
    fn add_curves(&mut self, dir: &Path) -> Result<()> {
        let mut any = [false; 2];
        for (m, model) in ["", "_segments"].iter().enumerate() {
            for kind in TableKind::ALL {
                for side in [Side::Right, Side::Left] {
                    let p = dir
                        .join("cycles")
                        .join(format!("{}{model}_{}.csv", kind.key(), side.name()));
                    if !p.is_file() {
                        continue;
                    }
                    let s = crate::export::cycles::read_side_curves(&p)?;
                    any[m] |= !s.cycles.is_empty();
                    let map = if m == 0 {
                        &mut self.curves
                    } else {
                        &mut self.segment_curves
                    };
                    map.entry((kind, side)).or_default().extend(s);
                }
            }
        }
        self.trials_with_cycles += usize::from(any[0]);
        self.trials_with_segment_cycles += usize::from(any[1]);
        Ok(())
    }
    /// The multibody model's and the independent segments' session curves, with the mean
    /// toe off per side.
    fn session_curves(self) -> [crate::plot::SessionCurves; 2] {
        let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        let toe_off_pct = [mean(&self.toe_offs[0]), mean(&self.toe_offs[1])];
        [
            crate::plot::SessionCurves {
                curves: self.curves,
                toe_off_pct,
                trials: self.trials_with_cycles,
            },
            crate::plot::SessionCurves {
                curves: self.segment_curves,
                toe_off_pct,
                trials: self.trials_with_segment_cycles,
            },
        ]
    }
}

/// spatiotemporal_summary.csv: each parameter's mean ± SD per side over the cycles.
fn write_spatiotemporal_summary(out: &Path, header: &[String], cycle_rows: &[Vec<String>]) -> Result<PathBuf> {
    let p = out.join("spatiotemporal_summary.csv");
    let params = crate::signal::spatiotemporal::Spatiotemporal::COLUMNS;
    let mut rows = Vec::new();
    for side in ["right", "left"] {
        for name in params.iter().skip(2) {
            let Some(k) = header.iter().position(|h| h == name) else {
                continue;
            };
            let v: Vec<f64> = cycle_rows
                .iter()
                .filter(|r| r.get(1).map(String::as_str) == Some(side) && r.get(k).is_some())
                .filter(|r| header.iter().position(|h| h == "error").is_none_or(|e| r[e].is_empty()))
                .filter_map(|r| r[k].parse::<f64>().ok())
                .filter(|x| x.is_finite())
                .collect();
            let n = v.len();
            let mean = if n > 0 {
                v.iter().sum::<f64>() / n as f64
            } else {
                f64::NAN
            };
            let sd = if n > 1 {
                (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
            } else {
                f64::NAN
            };
            let f = |x: f64| {
                if x.is_finite() {
                    format!("{x:.4}")
                } else {
                    String::new()
                }
            };
            rows.push(vec![name.to_string(), side.into(), f(mean), f(sd), n.to_string()]);
        }
    }
    crate::export::cycles::write_string_csv(&p, &["parameter", "foot", "mean", "sd", "n"], rows.into_iter())?;

    Ok(p)
}

/// normalized/<table>_<side>.csv over every cycle of every trial, and session.svg.
fn write_curves(
    out: &Path,
    normative: Option<&crate::normative::Normative>,
    g: Gathered,
    rep: &mut MergeReport,
) -> Result<()> {
    let [session, segments] = g.session_curves();
    let curves = &session.curves;
    let ndir = out.join("normalized");
    std::fs::create_dir_all(&ndir).map_err(|e| Error::io(&ndir, e))?;
    for ((kind, side), s) in curves {
        if s.cycles.is_empty() {
            continue;
        }
        let p = ndir.join(format!("{}_{}.csv", kind.key(), side.name()));
        crate::export::cycles::write_normalized(&p, s)?;
        rep.files.push(p);
    }
    rep.cycles = [Side::Right, Side::Left].map(|side| {
        curves
            .get(&(TableKind::JointAngles, side))
            .map_or(0, |s| s.cycles.len())
    });
    if let Some(n) = normative {
        // The independent segments' curves when every trial has them (what normative sets
        // and other labs score), as the report does.
        let (c, model) = if segments.covers(&session) {
            (&segments.curves, "segments")
        } else {
            (curves, "multibody")
        };
        let g = crate::gps::compute(c, n)?;
        let p = out.join("gps.csv");
        crate::gps::write_csv(&p, &g, model)?;
        rep.files.push(p);
    }
    let title = out
        .file_name()
        .map_or("batch".to_string(), |n| n.to_string_lossy().to_string());
    let fig = crate::plot::session(&session, normative, &title);
    let p = out.join("session.svg");
    crate::io::atomic_write(&p, crate::export::svg::render(&fig)?.as_bytes())?;
    rep.files.push(p);
    Ok(())
}

/// Resources of the Slurm job array (each task one trial).
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmOptions {
    /// `--partition`; None = the cluster's default.
    pub partition: Option<String>,
    /// `--time` per task. Default 00:30:00.
    pub time: String,
    /// `--mem` per task. Default 2G.
    pub mem: String,
    /// `--cpus-per-task`. Default 1.
    pub cpus: usize,
    /// At most this many tasks at once (`--array=…%N`); None = no limit.
    pub max_running: Option<usize>,
}

impl Default for SlurmOptions {
    fn default() -> SlurmOptions {
        SlurmOptions {
            partition: None,
            time: "00:30:00".into(),
            mem: "2G".into(),
            cpus: 1,
            max_running: None,
        }
    }
}

fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Every value written into the array script, checked: `#SBATCH` lines are not shell-quoted
/// (sbatch reads them itself), so a value may hold only what its option takes, and no value
/// may hold a line break (which would start a shell line of its own).
fn check_slurm_values(dir: &Path, s: &SlurmOptions) -> Result<()> {
    let refuse = |what: &str, v: &str, takes: &str| {
        Err(Error::setting(
            what,
            format!("{:?}: expected {takes}; not written into the Slurm script", v),
        ))
    };
    let only =
        |v: &str, extra: &str| !v.is_empty() && v.chars().all(|c| c.is_ascii_alphanumeric() || extra.contains(c));
    if let Some(p) = &s.partition
        && !only(p, "_-.,")
    {
        return refuse("--slurm-partition", p, "partition names (letters, digits, _ - . ,)");
    }
    if !only(&s.time, ":-") {
        return refuse("--slurm-time", &s.time, "a time limit such as 00:30:00 or 1-12:00:00");
    }
    if !only(&s.mem, "") {
        return refuse("--slurm-mem", &s.mem, "a memory size such as 2G or 500M");
    }
    let d = dir.to_string_lossy();
    if dir.to_str().is_none() || d.chars().any(|c| c.is_control()) {
        return refuse(
            "--slurm",
            &d,
            "a folder name without line breaks or control characters, in UTF-8",
        );
    }
    Ok(())
}

/// Write `<dir>/tasks.tsv` and `<dir>/gaitlab-array.sh`: one array task per trial, each
/// running `gaitlab run` (this executable) with the same settings into `<dir>/<id>`, logs
/// in `<dir>/logs/%A_%a.{out,err}`. Returns the script's path; submit it with `sbatch`.
pub fn write_slurm(dir: &Path, tasks: &[Task], layer: &Layer, s: &SlurmOptions) -> Result<PathBuf> {
    if tasks.is_empty() {
        return Err(Error::Trial("no trials found: nothing to submit".into()));
    }
    check_slurm_values(dir, s)?;
    std::fs::create_dir_all(dir.join("logs")).map_err(|e| Error::io(dir, e))?;
    let dir = std::fs::canonicalize(dir).map_err(|e| Error::io(dir, e))?;
    write_tasks(&dir, tasks)?;
    let settings = write_settings(&dir, layer)?;
    let exe = std::env::current_exe().map_err(|e| Error::Trial(format!("cannot find the gaitlab executable: {e}")))?;
    let d = dir.display().to_string();
    let mut sh = String::new();
    sh.push_str("#!/bin/bash\n");
    sh.push_str("# gaitlab batch as a Slurm job array: one task per line of tasks.tsv.\n");
    sh.push_str("#SBATCH --job-name=gaitlab\n");
    let limit = s.max_running.map_or(String::new(), |n| format!("%{n}"));
    sh.push_str(&format!("#SBATCH --array=0-{}{limit}\n", tasks.len() - 1));
    sh.push_str(&format!("#SBATCH --output={d}/logs/%A_%a.out\n"));
    sh.push_str(&format!("#SBATCH --error={d}/logs/%A_%a.err\n"));
    sh.push_str(&format!("#SBATCH --time={}\n", s.time));
    sh.push_str(&format!("#SBATCH --mem={}\n", s.mem));
    sh.push_str(&format!("#SBATCH --cpus-per-task={}\n", s.cpus));
    if let Some(p) = &s.partition {
        sh.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    sh.push_str("set -u\n");
    sh.push_str(&format!("DIR={}\n", shell_quote(&d)));
    sh.push_str("line=$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" \"$DIR/tasks.tsv\")\n");
    sh.push_str("id=${line%%$'\\t'*}\ntrial=${line#*$'\\t'}\n");
    sh.push_str("[ -n \"$id\" ] || { echo \"no task $SLURM_ARRAY_TASK_ID in $DIR/tasks.tsv\" >&2; exit 2; }\n");
    sh.push_str(&format!(
        "exec {} run \"$trial\" --out \"$DIR/$id\" --settings {}\n",
        shell_quote(&exe.display().to_string()),
        shell_quote(&settings.display().to_string())
    ));
    let p = dir.join("gaitlab-array.sh");
    crate::io::atomic_write(&p, sh.as_bytes())?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755));
    }
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn task_lists_round_trip_and_ids_are_unique() {
        let dir = std::env::temp_dir().join(format!("gaitlab-batch-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let tasks = vec![
            Task {
                id: "walk1".into(),
                path: PathBuf::from("/data/a/walk1.c3d"),
            },
            Task {
                id: "b_walk1".into(),
                path: PathBuf::from("/data/b/walk1.c3d"),
            },
        ];
        write_tasks(&dir, &tasks).unwrap();
        assert_eq!(read_tasks(&dir).unwrap(), tasks);
        std::fs::remove_dir_all(&dir).ok();
    }
}
