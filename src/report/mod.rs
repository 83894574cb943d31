//! The session report (`gaitlab report DIR --out report.html`): one self-contained HTML file
//! — inline SVG figures and styles, no external reference, a print stylesheet for A4/Letter —
//! from a batch output: subject and session, trials and their QA, the spatiotemporal table,
//! the kinematic, kinetic and power panels against the normative band, the Gait Profile
//! Score and Movement Analysis Profile, EMG on/off bars, the muscle solutions, methods and
//! warnings. Two batch outputs give the comparison report, with statistical parametric
//! mapping over the cycle (`spm.csv` beside it).

pub mod html;

use crate::cycles::TableKind;
use crate::error::{Error, Result};
use crate::normative::Normative;
use crate::plot::SessionCurves;
use crate::trial::Side;
use html::{esc, table};
use serde_json::Value;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// What the report is made of.
pub struct ReportOptions<'a> {
    pub title: Option<String>,
    pub normative: Option<&'a Normative>,
    /// Whose curves: the independent segments (Plug-in Gait, what normative sets and labs
    /// use) or the multibody model.
    pub model: ReportModel,
}

/// The model a report draws and scores.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ReportModel {
    /// The independent segments when every trial with cycles has them, else the multibody
    /// model (said in the report).
    #[default]
    Auto,
    Multibody,
    Segments,
}

impl ReportModel {
    pub fn parse(s: &str) -> Result<ReportModel> {
        match s {
            "auto" => Ok(ReportModel::Auto),
            "multibody" => Ok(ReportModel::Multibody),
            "segments" => Ok(ReportModel::Segments),
            _ => Err(Error::Trial(format!(
                "--model '{s}': expected auto, multibody or segments"
            ))),
        }
    }
}

/// One batch output, read.
pub struct Session {
    pub dir: PathBuf,
    pub name: String,
    /// (trial id, its report.json) of the finished trials.
    pub reports: Vec<(String, Value)>,
    /// summary.csv: header and rows.
    pub summary: (Vec<String>, Vec<Vec<String>>),
    pub spatiotemporal: (Vec<String>, Vec<Vec<String>>),
    pub curves: SessionCurves,
    /// Whose curves these are, and why (for the report's text).
    pub model: (ReportModel, String),
}

/// A CSV's header and rows; empty when the file is missing or unreadable (its section then
/// says there is nothing).
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    crate::batch::read_csv_rows(path).unwrap_or_default()
}

/// The curves of the model asked for (Auto: the segments' when they cover every trial with
/// cycles), and the sentence that says which.
fn model_curves(dir: &Path, model: ReportModel) -> Result<(SessionCurves, (ReportModel, String))> {
    let [multibody, segments] = crate::batch::load_curves(dir)?;
    let covers = segments.covers(&multibody);
    let seg = |why: String| -> Result<(SessionCurves, (ReportModel, String))> {
        Ok((
            segments.clone().with_muscles_of(&multibody),
            (ReportModel::Segments, why),
        ))
    };
    match model {
        ReportModel::Segments => seg(format!(
            "Curves of the independent segments (Plug-in Gait), as asked: {} of {} trials with cycles have them.",
            segments.trials, multibody.trials
        )),
        ReportModel::Multibody => Ok((
            multibody,
            (ReportModel::Multibody, "Curves of the multibody model, as asked.".into()),
        )),
        ReportModel::Auto if covers => seg(
            "Curves of the independent segments (Plug-in Gait): every trial has them, and they are what the normative sets and other labs use (--model multibody gives the multibody model's)."
                .into(),
        ),
        ReportModel::Auto => {
            let why = format!(
                "Curves of the multibody model: {} of {} trials with cycles have Plug-in Gait segments (--model segments shows only those).",
                segments.trials, multibody.trials
            );
            Ok((multibody, (ReportModel::Multibody, why)))
        }
    }
}

/// Read a batch output (tasks.tsv, summary.csv, each trial's report.json and cycles/).
pub fn read_session(dir: &Path, model: ReportModel) -> Result<Session> {
    if !dir.join("tasks.tsv").is_file() {
        return Err(Error::Trial(format!(
            "{}: not a batch output (no tasks.tsv); run `gaitlab batch … --out {}` first, or give the session folder",
            dir.display(),
            dir.display()
        )));
    }
    let (curves, model) = model_curves(dir, model)?;
    let mut reports = Vec::new();
    for t in crate::batch::tasks_of(dir)? {
        let p = dir.join(&t.id).join("report.json");
        if let Ok(text) = std::fs::read_to_string(&p)
            && let Ok(v) = serde_json::from_str::<Value>(&text)
        {
            reports.push((t.id.clone(), v));
        }
    }
    Ok(Session {
        name: dir
            .file_name()
            .map_or("session".into(), |n| n.to_string_lossy().to_string()),
        summary: read_csv(&dir.join("summary.csv")),
        spatiotemporal: read_csv(&dir.join("spatiotemporal_summary.csv")),
        curves,
        model,
        reports,
        dir: dir.to_path_buf(),
    })
}

fn col<'a>(h: &[String], row: &'a [String], name: &str) -> &'a str {
    h.iter()
        .position(|c| c == name)
        .and_then(|i| row.get(i))
        .map_or("", String::as_str)
}

fn num(v: &Value, digits: usize) -> String {
    v.as_f64().map_or("–".into(), |x| format!("{x:.digits$}"))
}

fn f(x: Option<f64>, digits: usize) -> String {
    x.map_or("–".into(), |x| format!("{x:.digits$}"))
}

/// The HTML page around the sections.
fn page(title: &str, body: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <meta name=\"generator\" content=\"gaitlab {}\">\n<title>{}</title>\n<style>{}</style>\n</head>\n<body>\n{body}</body>\n</html>\n",
        env!("CARGO_PKG_VERSION"),
        esc(title),
        html::STYLE
    )
}

/// A figure as inline SVG parts of at most two rows of panels: each fits a printed page whole.
fn figures(fig: &crate::plot::Figure) -> Result<String> {
    let per = 2 * fig.columns.max(1);
    let parts = fig.panels.len().div_ceil(per);
    let mut out = String::new();
    for (i, panels) in fig.panels.chunks(per).enumerate() {
        let part = crate::plot::Figure {
            key: format!("{}_{i}", fig.key),
            title: if parts > 1 {
                format!("{} ({}/{parts})", fig.title, i + 1)
            } else {
                fig.title.clone()
            },
            panels: panels.to_vec(),
            columns: fig.columns,
            note: None,
        };
        out.push_str(&figure(&part)?);
    }
    Ok(out)
}

fn figure(fig: &crate::plot::Figure) -> Result<String> {
    let svg = crate::export::svg::render_sized(fig, Some(180.0))?;
    Ok(html::inline_svg(&svg, &fig.title))
}

/// The report of one session, as HTML.
pub fn session_html(s: &Session, o: &ReportOptions) -> Result<String> {
    let title = o
        .title
        .clone()
        .unwrap_or_else(|| format!("Gait analysis report: {}", s.name));
    let mut b = String::new();
    let _ = write!(
        b,
        "<section class=\"first\" id=\"subject\">\n<h1>{}</h1>\n<p class=\"meta\">{} · gaitlab {} · from {}</p>\n",
        esc(&title),
        esc(&today()),
        env!("CARGO_PKG_VERSION"),
        esc(&s.dir.display().to_string())
    );
    b.push_str(&subject_section(s));
    b.push_str(&trials_section(s));
    b.push_str("</section>\n");
    b.push_str(&spatiotemporal_section(s, o.normative));
    for (table, name, columns) in [
        (TableKind::JointAngles, "Kinematics", 3),
        (TableKind::JointMoments, "Kinetics: joint moments", 3),
        (TableKind::JointPowers, "Kinetics: joint powers", 3),
        (
            TableKind::Activations,
            "Muscles: activations of every stride with kinetics",
            4,
        ),
    ] {
        // Muscles only when the results have them (a cost was solved).
        if table == TableKind::Activations && !s.curves.curves.keys().any(|(t, _)| *t == table) {
            continue;
        }
        let fig = crate::plot::session_table(
            &s.curves,
            o.normative,
            table,
            columns,
            &format!(
                "{name} ({}), mean ± SD per side on its own cycles; grey: normative",
                table.unit()
            ),
        );
        let _ = write!(
            b,
            "<section id=\"{}\">\n<h2>{name}</h2>\n<p>{}</p>\n",
            table.key(),
            esc(&s.model.1)
        );
        b.push_str(&figures(&fig)?);
        b.push_str("</section>\n");
    }
    b.push_str(&gps_section(s, o.normative)?);
    b.push_str(&emg_section(s));
    b.push_str(&muscles_section(s));
    b.push_str(&methods_section(s, o.normative));
    b.push_str(&warnings_section(s));
    b.push_str(&findings_section(s));
    Ok(page(&title, &b))
}

fn today() -> String {
    // Days since the epoch to a civil date (Hinnant's algorithm): no clock crate needed.
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let z = secs.div_euclid(86_400) + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

fn subject_section(s: &Session) -> String {
    let mut rows = Vec::new();
    let mut assumed = Vec::new();
    for (id, r) in &s.reports {
        let src = |k: &str| r["subject_sources"][k].as_str().unwrap_or("").to_string();
        rows.push(vec![
            id.clone(),
            num(&r["subject"]["mass_kg"], 1),
            src("mass_kg"),
            num(&r["subject"]["height_m"], 3),
            src("height_m"),
            r["protocol"].as_str().unwrap_or("").to_string(),
        ]);
        for a in r["preflight"]["assumptions"].as_array().into_iter().flatten() {
            if let Some(a) = a.as_str() {
                assumed.push(format!("{id}: {a}"));
            }
        }
    }
    let mut out = String::from("<h2>Subject and session</h2>\n");
    out.push_str(&table(
        &[
            "trial",
            "mass (kg)",
            "mass from",
            "height (m)",
            "height from",
            "marker protocol",
        ],
        &rows,
    ));
    out.push_str("<h3>Assumed values (no source gave them)</h3>\n");
    if assumed.is_empty() {
        out.push_str("<p>None: every subject value came from a file or the user.</p>\n");
    } else {
        out.push_str("<ul class=\"findings\">\n");
        for a in &assumed {
            let _ = writeln!(out, "<li>{}</li>", esc(a));
        }
        out.push_str("</ul>\n");
    }
    out
}

fn trials_section(s: &Session) -> String {
    let (h, rows) = &s.summary;
    let mut out = String::from("<h2>Trials and quality</h2>\n");
    let t: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            [
                "trial",
                "status",
                "qa_status",
                "cycles_right",
                "cycles_left",
                "kinetic_cycles_right",
                "kinetic_cycles_left",
                "marker_rms_mm",
                "warnings",
                "reason",
            ]
            .iter()
            .map(|c| {
                let v = col(h, r, c);
                // The reason's first clause: the whole one is in summary.csv.
                if *c == "reason" && v.chars().count() > 140 {
                    let cut: String = v.chars().take(140).collect();
                    format!("{}…", cut.rsplit_once(' ').map_or(cut.as_str(), |(a, _)| a))
                } else {
                    v.to_string()
                }
            })
            .collect()
        })
        .collect();
    out.push_str(&table(
        &[
            "trial",
            "status",
            "QA",
            "cycles R",
            "cycles L",
            "kinetic R",
            "kinetic L",
            "marker RMS (mm)",
            "warnings",
            "why it failed",
        ],
        &t,
    ));
    let _ = writeln!(
        out,
        "<p>QA findings beyond information, per trial: the appendix at the end. Failed trials' full reasons: summary.csv.</p>"
    );
    out
}

/// The QA findings of every trial (the appendix).
fn findings_section(s: &Session) -> String {
    let mut out = String::from("<section id=\"findings\">\n<h2>Appendix: QA findings</h2>\n");
    for (id, r) in &s.reports {
        let qa: Vec<&Value> = r["qa"].as_array().map(|a| a.iter().collect()).unwrap_or_default();
        let notable: Vec<&&Value> = qa.iter().filter(|q| q["severity"].as_str() != Some("info")).collect();
        let _ = writeln!(
            out,
            "<h3>{}: QA {} — {} finding(s), {} beyond information</h3>",
            esc(id),
            esc(r["qa_status"].as_str().unwrap_or("?")),
            qa.len(),
            notable.len()
        );
        if notable.is_empty() {
            continue;
        }
        out.push_str("<ul class=\"findings\">\n");
        for q in notable.iter().take(25) {
            let _ = writeln!(
                out,
                "<li>{} {} {}: {} ({:.2}–{:.2} s; {})</li>",
                esc(q["severity"].as_str().unwrap_or("")),
                esc(q["kind"].as_str().unwrap_or("")),
                esc(q["channel"].as_str().unwrap_or("")),
                esc(q["detail"].as_str().unwrap_or("")),
                q["start_s"].as_f64().unwrap_or(f64::NAN),
                q["end_s"].as_f64().unwrap_or(f64::NAN),
                esc(q["action"].as_str().unwrap_or(""))
            );
        }
        if notable.len() > 25 {
            let _ = writeln!(out, "<li>… {} more in {}/report.json</li>", notable.len() - 25, esc(id));
        }
        out.push_str("</ul>\n");
    }
    out.push_str("</section>\n");
    out
}

fn spatiotemporal_section(s: &Session, normative: Option<&Normative>) -> String {
    let (h, rows) = &s.spatiotemporal;
    let mut params: Vec<String> = Vec::new();
    for r in rows {
        let p = col(h, r, "parameter").to_string();
        if !params.contains(&p) {
            params.push(p);
        }
    }
    let cell = |p: &str, foot: &str| -> String {
        rows.iter()
            .find(|r| col(h, r, "parameter") == p && col(h, r, "foot") == foot)
            .map_or("–".into(), |r| {
                let (m, sd, n) = (col(h, r, "mean"), col(h, r, "sd"), col(h, r, "n"));
                match (m.parse::<f64>(), sd.parse::<f64>()) {
                    (Ok(m), Ok(sd)) => format!("{m:.3} ± {sd:.3} (n={n})"),
                    (Ok(m), _) => format!("{m:.3} (n={n})"),
                    _ => "–".into(),
                }
            })
    };
    let norm = |p: &str| {
        normative
            .and_then(|n| n.parameter(p))
            .map_or(String::new(), |x| format!("{:.3} ± {:.3}", x.mean, x.sd))
    };
    let t: Vec<Vec<String>> = params
        .iter()
        .map(|p| vec![p.clone(), cell(p, "right"), cell(p, "left"), norm(p)])
        .collect();
    let said = match normative {
        Some(n) if !n.parameters.is_empty() => {
            "Normative: the set's cycle-event or temporal-spatial values of the same group."
        }
        Some(_) => "The normative set read gives curves, not these parameters.",
        None => "No normative set given.",
    };
    format!(
        "<section id=\"spatiotemporal\">\n<h2>Spatiotemporal parameters</h2>\n<p>Mean ± SD over the cycles of every trial, per side. {said}</p>\n{}</section>\n",
        table(&["parameter", "right", "left", "normative"], &t)
    )
}

fn gps_section(s: &Session, normative: Option<&Normative>) -> Result<String> {
    let mut out = String::from("<section id=\"gps\">\n<h2>Gait Profile Score and Movement Analysis Profile</h2>\n");
    let Some(n) = normative else {
        out.push_str(
            "<p>Not computed: the GPS needs a normative set (<code>--normative FILE</code>).</p>\n</section>\n",
        );
        return Ok(out);
    };
    let g = crate::gps::compute(&s.curves.curves, n)?;
    let _ = writeln!(
        out,
        "<p>Baker et al. 2009: each variable's GVS is the RMS difference from the normative mean over 51 points (0, 2 … 100 % of the cycle); a side's GPS is the RMS of its nine GVS; the overall GPS the RMS of fifteen (the left pelvis once, both legs). Bars: the mean over cycles. Normative: {}{}.</p>",
        esc(&n
            .source
            .file_name()
            .map_or(String::new(), |f| f.to_string_lossy().to_string())),
        esc(&n.group.as_ref().map_or(String::new(), |g| format!(" ({g})")))
    );
    let _ = writeln!(out, "<p>{}</p>", esc(&s.model.1));
    let side = |sd: Side| g.side(sd);
    let mut rows: Vec<(String, [Option<f64>; 2])> = g
        .variables
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let val = |sd: Side| side(sd).and_then(|x| x.cycles_mean.gvs_deg[i]);
            (v.label.clone(), [val(Side::Right), val(Side::Left)])
        })
        .collect();
    rows.push((
        "GPS".into(),
        [
            side(Side::Right).and_then(|x| x.cycles_mean.gps_deg),
            side(Side::Left).and_then(|x| x.cycles_mean.gps_deg),
        ],
    ));
    let svg = html::map_chart(&rows, "Movement Analysis Profile: GVS per variable and GPS (deg)");
    out.push_str(&html::inline_svg(&svg, "Movement Analysis Profile"));
    let cell = |sd: Side, i: Option<usize>| -> String {
        side(sd).map_or("–".into(), |x| {
            let (m, s, c) = match i {
                Some(i) => (
                    x.cycles_mean.gvs_deg[i],
                    x.cycles_sd.gvs_deg[i],
                    x.mean_curve.gvs_deg[i],
                ),
                None => (x.cycles_mean.gps_deg, x.cycles_sd.gps_deg, x.mean_curve.gps_deg),
            };
            format!("{} ± {} (mean curve {})", f(m, 2), f(s, 2), f(c, 2))
        })
    };
    let mut t: Vec<Vec<String>> = g
        .variables
        .iter()
        .enumerate()
        .map(|(i, v)| vec![v.label.clone(), cell(Side::Right, Some(i)), cell(Side::Left, Some(i))])
        .collect();
    t.push(vec!["GPS".into(), cell(Side::Right, None), cell(Side::Left, None)]);
    t.push(vec!["GPS overall".into(), f(g.overall_deg, 2), String::new()]);
    out.push_str(&table(&["variable", "right (deg)", "left (deg)"], &t));
    let mut per = Vec::new();
    for sd in &g.sides {
        // A cycle far from its side's others (beyond the median + 3 × 1.4826 MAD) is named:
        // a mislabelled event, a jump, a turn.
        let mut v: Vec<f64> = sd.cycles.iter().filter_map(|c| c.scores.gps_deg).collect();
        v.sort_by(f64::total_cmp);
        let median = |v: &[f64]| if v.is_empty() { f64::NAN } else { v[v.len() / 2] };
        let m = median(&v);
        let mut dev: Vec<f64> = v.iter().map(|x| (x - m).abs()).collect();
        dev.sort_by(f64::total_cmp);
        let limit = m + 3.0 * 1.4826 * median(&dev).max(0.5);
        for c in &sd.cycles {
            let far = c.scores.gps_deg.is_some_and(|x| v.len() >= 4 && x > limit);
            per.push(vec![
                c.trial.clone(),
                sd.side.name().to_string(),
                c.cycle.clone(),
                f(c.scores.gps_deg, 2),
                c.scores.count().to_string(),
                if far {
                    format!("far from the side's other cycles (> {limit:.1}°): check the trial")
                } else {
                    String::new()
                },
            ]);
        }
    }
    out.push_str("<h3>GPS per cycle</h3>\n");
    out.push_str(&table(
        &["trial", "side", "cycle", "GPS (deg)", "variables", "note"],
        &per,
    ));
    for m in &g.missing {
        let _ = writeln!(out, "<p>Missing: {}</p>", esc(m));
    }
    out.push_str("</section>\n");
    Ok(out)
}

/// The on spans (% of the analysed cycle) of each channel of emg_envelopes.csv.
fn emg_spans(dir: &Path, threshold: f64) -> Vec<(String, Vec<(f64, f64)>)> {
    let (h, rows) = read_csv(&dir.join("emg_envelopes.csv"));
    let Some(pc) = h.iter().position(|c| c == "cycle_pct") else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for (c, name) in h.iter().enumerate().skip(2) {
        let mut spans = Vec::new();
        let mut on: Option<f64> = None;
        let mut last = 0.0;
        for r in &rows {
            let (Ok(x), Ok(v)) = (r[pc].parse::<f64>(), r.get(c).map_or("", String::as_str).parse::<f64>()) else {
                continue;
            };
            if !(0.0..=100.0).contains(&x) {
                continue;
            }
            match (on, v >= threshold) {
                (None, true) => on = Some(x),
                (Some(a), false) => {
                    spans.push((a, x));
                    on = None;
                }
                _ => {}
            }
            last = x;
        }
        if let Some(a) = on {
            spans.push((a, last));
        }
        out.push((name.clone(), spans));
    }
    out
}

fn emg_section(s: &Session) -> String {
    let mut out = String::from("<section id=\"emg\">\n<h2>EMG</h2>\n");
    let mut any = false;
    for (id, r) in &s.reports {
        if r["emg"]["channels"].as_array().is_none_or(|c| c.is_empty()) {
            continue;
        }
        let threshold = r["emg"]["settings"]["threshold"].as_f64().unwrap_or(0.25);
        let spans = emg_spans(&s.dir.join(id), threshold);
        if spans.is_empty() {
            continue;
        }
        any = true;
        let title = format!(
            "{id}: EMG on (envelope ≥ {threshold} of its normalisation) over the analysed {} cycle",
            r["cycle"]["foot"].as_str().unwrap_or("")
        );
        out.push_str(&html::inline_svg(&html::emg_chart(&spans, &title), &title));
    }
    if !any {
        out.push_str("<p>No trial of this session has EMG mapped to muscles.</p>\n");
    }
    out.push_str("</section>\n");
    out
}

fn muscles_section(s: &Session) -> String {
    let mut rows = Vec::new();
    for (id, r) in &s.reports {
        let Some(so) = r["so"].as_object() else { continue };
        for (cost, v) in so {
            rows.push(vec![
                id.clone(),
                cost.clone(),
                v["frames"].to_string(),
                v["frames_with_reserves"].to_string(),
                num(&v["reserve_max_nm"], 3),
                v["status_counts"].to_string(),
            ]);
        }
    }
    let body = if rows.is_empty() {
        "<p>No muscle solution in these results (static optimisation off, or no kinetics).</p>\n".to_string()
    } else {
        table(
            &[
                "trial",
                "cost",
                "frames",
                "frames with reserves",
                "largest reserve (N·m)",
                "solver status",
            ],
            &rows,
        )
    };
    format!("<section id=\"muscles\">\n<h2>Muscle activations</h2>\n{body}</section>\n")
}

fn methods_section(s: &Session, normative: Option<&Normative>) -> String {
    let mut out = String::from("<section id=\"methods\">\n<h2>Methods</h2>\n");
    if let Some((id, r)) = s.reports.first() {
        let _ = writeln!(
            out,
            "<p>gaitlab {}: {} (16-segment multibody model, Euler parameters, determinate inverse dynamics checked by Newton–Euler; Plug-in Gait segments where the markers allow). Settings of {} (the others' differences are in their report.json):</p>",
            esc(r["gaitlab_version"].as_str().unwrap_or("")),
            esc(r["gives"].as_str().unwrap_or("")),
            esc(id)
        );
        let mut rows = Vec::new();
        flatten("", &r["settings"], &mut rows);
        out.push_str(&table(&["setting", "value"], &rows));
    }
    let _ = writeln!(out, "<p>{}</p>", esc(&s.model.1));
    match normative {
        Some(n) => {
            let _ = writeln!(
                out,
                "<p>Normative: {}{}.</p>",
                esc(&n.source.display().to_string()),
                esc(&n.group.as_ref().map_or(String::new(), |g| format!(", group {g}")))
            );
            if !n.notes.is_empty() {
                out.push_str("<ul class=\"findings\">\n");
                for note in &n.notes {
                    let _ = writeln!(out, "<li>{}</li>", esc(note));
                }
                out.push_str("</ul>\n");
            }
        }
        None => out.push_str("<p>No normative set given.</p>\n"),
    }
    out.push_str("</section>\n");
    out
}

fn flatten(prefix: &str, v: &Value, out: &mut Vec<Vec<String>>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, x, out);
            }
        }
        Value::String(s) => out.push(vec![prefix.to_string(), s.clone()]),
        other => out.push(vec![prefix.to_string(), other.to_string()]),
    }
}

fn warnings_section(s: &Session) -> String {
    let mut out = String::from("<section id=\"warnings\">\n<h2>Warnings</h2>\n");
    for (id, r) in &s.reports {
        let w: Vec<&str> = r["warnings"]
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_str).collect())
            .unwrap_or_default();
        let _ = writeln!(out, "<h3>{} ({})</h3>", esc(id), w.len());
        if w.is_empty() {
            continue;
        }
        out.push_str("<ul class=\"findings\">\n");
        for x in w {
            let _ = writeln!(out, "<li>{}</li>", esc(x));
        }
        out.push_str("</ul>\n");
    }
    out.push_str("</section>\n");
    out
}

/// Write the report of one session atomically; returns the path written.
pub fn write_session(dir: &Path, out: &Path, o: &ReportOptions) -> Result<PathBuf> {
    let s = read_session(dir, o.model)?;
    let html = session_html(&s, o)?;
    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    crate::io::atomic_write(out, html.as_bytes())?;
    Ok(out.to_path_buf())
}

/// The per-variable SPM of two sessions: (side, table, variable, test).
pub type SpmRows = Vec<(Side, TableKind, String, crate::spm::TTest2)>;

/// Two-sample SPM of every clinical-panel variable and side with at least two cycles in each
/// session (cycles with a gap in the variable are left out).
pub fn spm_of(a: &Session, b: &Session, alpha: f64) -> SpmRows {
    let vars = crate::normative::panel_variables().unwrap_or_default();
    let mut out = Vec::new();
    for side in [Side::Right, Side::Left] {
        for v in &vars {
            let sign = v.sign[side.index()];
            let curves = |s: &Session| -> Vec<Vec<f64>> {
                s.curves
                    .variable(v.table, side, &v.variable)
                    .into_iter()
                    .map(|c| c.iter().map(|x| sign * x).collect::<Vec<f64>>())
                    .filter(|c| c.iter().all(|x| x.is_finite()))
                    .collect()
            };
            if let Some(t) = crate::spm::ttest2(&curves(a), &curves(b), alpha) {
                out.push((side, v.table, v.variable.clone(), t));
            }
        }
    }
    out
}

/// spm.csv (one row per cluster, and a row per test without one) and spm_t.csv (the t curves).
pub fn write_spm(dir: &Path, rows: &SpmRows, model: ReportModel) -> Result<Vec<PathBuf>> {
    let model = match model {
        ReportModel::Segments => "segments",
        _ => "multibody",
    };
    let mut clusters = Vec::new();
    let mut curves = Vec::new();
    for (side, table, var, t) in rows {
        let base = |c: Option<&crate::spm::Cluster>| {
            let g = |x: Option<f64>| x.map_or(String::new(), |x| format!("{x:.9}"));
            vec![
                table.key().to_string(),
                var.clone(),
                side.name().to_string(),
                t.n[0].to_string(),
                t.n[1].to_string(),
                format!("{}", t.df),
                format!("{:.9}", t.fwhm),
                format!("{:.9}", t.threshold),
                c.map_or(String::new(), |c| c.sign.to_string()),
                g(c.map(|c| c.start)),
                g(c.map(|c| c.end)),
                g(c.map(|c| c.extent_resels)),
                g(c.map(|c| c.height)),
                g(c.map(|c| c.p)),
                model.to_string(),
            ]
        };
        if t.clusters.is_empty() {
            clusters.push(base(None));
        }
        for c in &t.clusters {
            clusters.push(base(Some(c)));
        }
        for (k, x) in t.t.iter().enumerate() {
            curves.push(vec![
                table.key().to_string(),
                var.clone(),
                side.name().to_string(),
                k.to_string(),
                format!("{x:.12}"),
            ]);
        }
    }
    let p = dir.join("spm.csv");
    crate::export::cycles::write_string_csv(
        &p,
        &[
            "table",
            "variable",
            "side",
            "n_a",
            "n_b",
            "df",
            "fwhm_nodes",
            "threshold_t",
            "cluster_sign",
            "start_pct",
            "end_pct",
            "extent_resels",
            "height_t",
            "p",
            "model",
        ],
        clusters.into_iter(),
    )?;
    let q = dir.join("spm_t.csv");
    crate::export::cycles::write_string_csv(&q, &["table", "variable", "side", "cycle_pct", "t"], curves.into_iter())?;
    Ok(vec![p, q])
}

/// A p value as read: "p < 0.001" below that.
pub fn p_text(p: f64) -> String {
    if p < 0.001 {
        "p < 0.001".into()
    } else {
        format!("p = {p:.3}")
    }
}

/// The GVS and GPS of two sessions side by side, and their change (B − A).
fn gps_change(a: &Session, b: &Session, n: &Normative) -> Result<String> {
    let (ga, gb) = (
        crate::gps::compute(&a.curves.curves, n)?,
        crate::gps::compute(&b.curves.curves, n)?,
    );
    let mut t = Vec::new();
    for (i, v) in ga.variables.iter().enumerate() {
        for side in [Side::Right, Side::Left] {
            let get = |g: &crate::gps::Gps| g.side(side).and_then(|s| s.cycles_mean.gvs_deg[i]);
            let (x, y) = (get(&ga), get(&gb));
            t.push(vec![
                v.label.clone(),
                side.name().into(),
                f(x, 2),
                f(y, 2),
                f(x.zip(y).map(|(x, y)| y - x), 2),
            ]);
        }
    }
    for side in [Side::Right, Side::Left] {
        let get = |g: &crate::gps::Gps| g.side(side).and_then(|s| s.cycles_mean.gps_deg);
        let (x, y) = (get(&ga), get(&gb));
        t.push(vec![
            "GPS".into(),
            side.name().into(),
            f(x, 2),
            f(y, 2),
            f(x.zip(y).map(|(x, y)| y - x), 2),
        ]);
    }
    t.push(vec![
        "GPS overall".into(),
        String::new(),
        f(ga.overall_deg, 2),
        f(gb.overall_deg, 2),
        f(ga.overall_deg.zip(gb.overall_deg).map(|(x, y)| y - x), 2),
    ]);
    let mut out = String::from("<h2>GPS and GVS change</h2>\n");
    out.push_str(&table(&["variable", "side", "A (deg)", "B (deg)", "B − A (deg)"], &t));
    Ok(out)
}

/// The comparison report of two sessions, and its spm.csv and spm_t.csv beside it.
pub fn write_comparison(a_dir: &Path, b_dir: &Path, out: &Path, o: &ReportOptions) -> Result<Vec<PathBuf>> {
    let (a, b) = (read_session(a_dir, o.model)?, read_session(b_dir, o.model)?);
    if a.model.0 != b.model.0 {
        return Err(Error::Trial(format!(
            "{} has curves of {:?}, {} of {:?}: give --model multibody (or segments) to compare the same model",
            a.dir.display(),
            a.model.0,
            b.dir.display(),
            b.model.0
        )));
    }
    let alpha = 0.05;
    let spm = spm_of(&a, &b, alpha);
    let title = o
        .title
        .clone()
        .unwrap_or_else(|| format!("Gait comparison: {} vs {}", a.name, b.name));
    let mut body = String::new();
    let _ = write!(
        body,
        "<section class=\"first\" id=\"comparison\">\n<h1>{}</h1>\n<p class=\"meta\">{} · gaitlab {} · A = {} ({} trials), B = {} ({} trials)</p>\n",
        esc(&title),
        esc(&today()),
        env!("CARGO_PKG_VERSION"),
        esc(&a.dir.display().to_string()),
        a.reports.len(),
        esc(&b.dir.display().to_string()),
        b.reports.len()
    );
    let _ = writeln!(body, "<p>{}</p>", esc(&a.model.1));
    let _ = writeln!(
        body,
        "<p>Statistical parametric mapping (two-sample t over the cycle, equal variances, two-tailed α = {alpha}; random-field-theory threshold from the residuals' smoothness; clusters and their p values as spm1d computes them). Cycles with a gap in a variable are left out of its test.</p>"
    );
    let mut rows = Vec::new();
    for (side, table, var, t) in &spm {
        let clusters = if t.clusters.is_empty() {
            "none".to_string()
        } else {
            t.clusters
                .iter()
                .map(|c| {
                    format!(
                        "{:.0}–{:.0} % ({} B, {})",
                        c.start,
                        c.end,
                        if c.sign > 0 { "A >" } else { "A <" },
                        p_text(c.p)
                    )
                })
                .collect::<Vec<_>>()
                .join("; ")
        };
        rows.push(vec![
            table.key().to_string(),
            var.clone(),
            side.name().to_string(),
            format!("{} / {}", t.n[0], t.n[1]),
            format!("{:.3}", t.threshold),
            clusters,
        ]);
    }
    body.push_str(&table(
        &["table", "variable", "side", "cycles A / B", "critical t", "clusters"],
        &rows,
    ));
    if let Some(n) = o.normative {
        body.push_str(&gps_change(&a, &b, n)?);
    }
    body.push_str("</section>\n");
    let sets = [(a.name.as_str(), &a.curves), (b.name.as_str(), &b.curves)];
    for side in [Side::Right, Side::Left] {
        for table_kind in [TableKind::JointAngles, TableKind::JointMoments, TableKind::JointPowers] {
            let spans = |var: &str| -> Vec<(f64, f64, f64)> {
                spm.iter()
                    .filter(|(s, t, v, _)| *s == side && *t == table_kind && v == var)
                    .flat_map(|(_, _, _, t)| t.clusters.iter().map(|c| (c.start, c.end, c.p)))
                    .collect()
            };
            let fig = crate::plot::compare_table(
                sets,
                side,
                table_kind,
                &spans,
                &format!(
                    "{} side, {} ({}): {} (solid) and {} (dashed), mean ± SD; lines: SPM clusters",
                    side.name(),
                    table_kind.key().replace('_', " "),
                    table_kind.unit(),
                    a.name,
                    b.name
                ),
            );
            let _ = write!(
                body,
                "<section>\n<h2>{} side: {}</h2>\n{}</section>\n",
                esc(side.name()),
                esc(&table_kind.key().replace('_', " ")),
                figures(&fig)?
            );
        }
    }
    let html = page(&title, &body);
    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut written = write_spm(dir, &spm, a.model.0)?;
    crate::io::atomic_write(out, html.as_bytes())?;
    written.insert(0, out.to_path_buf());
    Ok(written)
}
