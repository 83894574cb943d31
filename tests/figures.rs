//! Figures a journal accepts as they are (issue 29), over every SVG `run --svg` and `batch`
//! write: no text outside the canvas (its extent estimated as ../shared/tools/svg_check.py
//! does), canvas at least 400 px wide with its printed size stated, no TUI key hints, and the
//! tick labels of every panel's axes distinct and in order. The demo always; shared captures
//! (EMG, a cluster set, a session) when ../shared is there, skipped saying so otherwise.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn gaitlab(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_gaitlab")).args(args).output().unwrap()
}

struct Text {
    x: f64,
    y: f64,
    size: f64,
    anchor: String,
    rotated: bool,
    s: String,
}

fn texts(doc: &roxmltree::Document) -> Vec<Text> {
    doc.descendants()
        .filter(|n| n.tag_name().name() == "text")
        .filter_map(|n| {
            let s: String = n
                .descendants()
                .filter(|d| d.is_text())
                .filter_map(|d| d.text())
                .collect::<String>()
                .trim()
                .to_string();
            (!s.is_empty()).then(|| Text {
                x: n.attribute("x").and_then(|v| v.parse().ok()).unwrap_or(0.0),
                y: n.attribute("y").and_then(|v| v.parse().ok()).unwrap_or(0.0),
                size: n.attribute("font-size").and_then(|v| v.parse().ok()).unwrap_or(10.0),
                anchor: n.attribute("text-anchor").unwrap_or("start").to_string(),
                rotated: n.attribute("transform").is_some_and(|t| t.contains("rotate")),
                s,
            })
        })
        .collect()
}

fn number(s: &str) -> Option<f64> {
    s.replace('−', "-").parse().ok()
}

/// Tick labels of one axis: runs of numbers along a line (same x for y ticks, same y for x
/// ticks); a new panel starts where the gap to the previous label is wider than 1.4 × the
/// line's tick spacing (the panel gutter) or the values start again, as a reader sees it.
/// Within a run, neighbouring labels must differ ("0, 0, 1, 2, 2" is what this catches).
fn axis_runs(labels: &mut [(f64, f64, String)], descending: bool) -> Vec<Vec<String>> {
    labels.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut runs: Vec<Vec<String>> = Vec::new();
    let mut i = 0;
    while i < labels.len() {
        let line = labels[i].0;
        let mut j = i;
        while j < labels.len() && (labels[j].0 - line).abs() < 0.5 {
            j += 1;
        }
        let row = &labels[i..j];
        let spacing = row
            .windows(2)
            .map(|w| w[1].1 - w[0].1)
            .filter(|d| *d > 1.0)
            .fold(f64::INFINITY, f64::min);
        let mut run = vec![row[0].2.clone()];
        for w in row.windows(2) {
            // A new axis: past a gutter, or where the values start again (the next panel's
            // top tick above this one's bottom, the next panel's 0 after this one's 100).
            let (a, b) = (number(&w[0].2).unwrap_or(0.0), number(&w[1].2).unwrap_or(0.0));
            let restarts = if descending { b > a } else { b < a };
            if w[1].1 - w[0].1 > 1.4 * spacing || restarts {
                runs.push(std::mem::take(&mut run));
            }
            run.push(w[1].2.clone());
        }
        runs.push(run);
        i = j;
    }
    runs
}

/// svg_check.py's rule, stricter than `axis_runs`: along one line (a column of y labels, a row
/// of x labels), whatever panel they belong to, no label next to one that reads the same —
/// a panel's lowest y tick over the next panel's highest reads as one axis with a tick twice.
fn neighbours_alike(labels: &[(f64, f64, String)]) -> Option<String> {
    let mut lines: std::collections::BTreeMap<i64, Vec<(f64, &str)>> = Default::default();
    for (line, along, s) in labels {
        lines.entry(line.round() as i64).or_default().push((*along, s));
    }
    lines.into_values().find_map(|mut v| {
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        v.windows(2).find(|w| w[0].1 == w[1].1).map(|w| w[0].1.to_string())
    })
}

fn check(path: &Path, problems: &mut Vec<String>) {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let root = doc.root_element();
    let px = |a: &str| {
        root.attribute(a)
            .and_then(|v| v.trim_end_matches("px").parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    let (w, h) = (px("width"), px("height"));
    let name = path.file_name().unwrap().to_string_lossy().to_string();
    if w < 400.0 {
        problems.push(format!("{name}: canvas {w} px wide"));
    }
    let stated_mm = root.attribute("data-width-mm").and_then(|v| v.parse::<f64>().ok());
    if stated_mm.is_none() {
        problems.push(format!("{name}: no printed size"));
    }
    let scale = stated_mm.map_or(1.0, |mm| w / (mm * 96.0 / 25.4));
    let (mut y_ticks, mut x_ticks) = (Vec::new(), Vec::new());
    for t in texts(&doc) {
        let width = if t.rotated {
            0.0
        } else {
            0.55 * t.size * t.s.chars().count() as f64
        };
        let x0 = match t.anchor.as_str() {
            "end" => t.x - width,
            "middle" => t.x - width / 2.0,
            _ => t.x,
        };
        if x0 < -0.5 || x0 + width > w + 0.5 || t.y < -0.5 || t.y + t.size > h + 0.5 {
            problems.push(format!("{name}: '{}' outside the {w}×{h} canvas", t.s));
        }
        // 7 pt at the stated size (96 px per inch: 9.33 px, times the canvas' px per stated px).
        if t.size < 9.3 * scale {
            problems.push(format!("{name}: '{}' in {:.1} px type (under 7 pt)", t.s, t.size));
        }
        if ["↑", "↓", "←", "→", "selects", "press ", "(Enter", "Esc"]
            .iter()
            .any(|k| t.s.contains(k))
        {
            problems.push(format!("{name}: TUI hint in '{}'", t.s));
        }
        if number(&t.s).is_some() {
            if t.anchor == "end" {
                y_ticks.push((t.x, t.y, t.s));
            } else {
                x_ticks.push((t.y, t.x, t.s));
            }
        }
    }
    for (labels, axis) in [(&y_ticks, "y"), (&x_ticks, "x")] {
        if let Some(dup) = neighbours_alike(labels) {
            problems.push(format!("{name}: {axis} tick '{dup}' twice in a row along one line"));
        }
    }
    for (labels, axis) in [(&mut y_ticks, "y"), (&mut x_ticks, "x")] {
        for run in axis_runs(labels, axis == "y") {
            let values: Vec<f64> = run.iter().filter_map(|s| number(s)).collect();
            let ordered = values
                .windows(2)
                .all(|v| if axis == "y" { v[0] > v[1] } else { v[0] < v[1] });
            if !ordered {
                problems.push(format!("{name}: {axis} ticks repeat: {run:?}"));
            }
        }
    }
}

fn svgs(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(svgs(&p));
        } else if p.extension().is_some_and(|x| x == "svg") {
            out.push(p);
        }
    }
    out
}

#[test]
fn every_figure_run_and_batch_write_passes_the_figure_checks() {
    let out = std::env::temp_dir().join(format!("gaitlab-figures-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut runs: Vec<(String, PathBuf)> = vec![("demo".into(), out.join("demo"))];
    match common::shared_trials() {
        Some(shared) => {
            for (name, rel) in [
                ("pig", "c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d"),
                ("eb015", "c3d-sample-suite/sample_01/Eb015pi.c3d"),
                ("rajagopal", "opensim-rajagopal-walk"),
            ] {
                runs.push((shared.join(rel).display().to_string(), out.join(name)));
            }
        }
        None => eprintln!("shared captures skipped: ../shared/trials is absent (demo only)"),
    }
    for (trial, dir) in &runs {
        let arg = if trial.ends_with("opensim-rajagopal-walk") {
            common::fixture("opensim-rajagopal-walk.toml").display().to_string()
        } else {
            trial.clone()
        };
        let o = gaitlab(&["run", &arg, "--svg", "--out", dir.to_str().unwrap()]);
        assert!(o.status.success(), "{trial}: {}", String::from_utf8_lossy(&o.stderr));
    }
    if let Some(shared) = common::shared_trials() {
        let batch = out.join("batch");
        let o = gaitlab(&[
            "batch",
            shared.join("c3d-vicon-pig-fullbody").to_str().unwrap(),
            "--out",
            batch.to_str().unwrap(),
            "--cost",
            "none",
        ]);
        assert!(o.status.success(), "batch: {}", String::from_utf8_lossy(&o.stderr));
        runs.push(("batch".into(), batch));
    }
    // For a journal's double and single column: the panels reflow, the canvas is that wide.
    for mm in ["174", "85"] {
        let dir = out.join(format!("demo-{mm}mm"));
        let o = gaitlab(&[
            "run",
            "demo",
            "--svg",
            "--figure-width-mm",
            mm,
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        for p in svgs(&dir) {
            let text = std::fs::read_to_string(&p).unwrap();
            let doc = roxmltree::Document::parse(&text).unwrap();
            let w: f64 = doc.root_element().attribute("data-width-mm").unwrap().parse().unwrap();
            let want: f64 = mm.parse().unwrap();
            assert!((w - want).abs() <= 1.0, "{}: {w} mm wide, asked {want}", p.display());
        }
        runs.push((format!("demo at {mm} mm"), dir));
    }
    let bad = out.join("x");
    let o = gaitlab(&[
        "run",
        "demo",
        "--svg",
        "--figure-width-mm",
        "20",
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("figure_width_mm"));
    let mut problems = Vec::new();
    let mut n = 0;
    for (_, dir) in &runs {
        for p in svgs(dir) {
            n += 1;
            check(&p, &mut problems);
        }
    }
    eprintln!("{n} figures checked");
    assert!(n >= 10, "only {n} figures written");
    assert!(
        problems.is_empty(),
        "{} problem(s):\n{}",
        problems.len(),
        problems.join("\n")
    );
    let _ = std::fs::remove_dir_all(&out);
}
