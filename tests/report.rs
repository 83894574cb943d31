//! The session report end to end: `gaitlab batch` of two shared captures with the Schwartz 2008
//! workbook, `gaitlab report` of it and of the two captures compared. Checked: the HTML is
//! self-contained and its figures pass ../shared/tools/svg_check.py; headless Chromium opens
//! it without console errors, its first page is not blank and it prints to the expected
//! number of A4 pages; gps.csv agrees with the GVS/GPS computed here from the per-trial
//! cycle tables and the long normative CSV by the published definition; spm.csv and
//! spm_t.csv agree with the spm1d package (tests/scripts/spm_check.py). Each outside tool's
//! check skips, saying so, when the tool is absent.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn gaitlab(args: &[&str]) -> std::process::Output {
    let o = Command::new(env!("CARGO_BIN_EXE_gaitlab")).args(args).output().unwrap();
    assert!(
        o.status.success(),
        "gaitlab {args:?}: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn temp(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("gaitlab-report-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    std::fs::create_dir_all(&p).unwrap();
    p
}

use common::csv_rows;

/// The normative mean of the Free group at 0, 2 … 100 % from the long CSV.
fn normative_means(path: &Path) -> std::collections::HashMap<String, Vec<f64>> {
    let names = [
        ("Pelvic Ant/Posterior Tilt", "pelvis_tilt"),
        ("Pelvic Up/Down Obliquity", "pelvis_list"),
        ("Pelvic Int/External Rotation", "pelvis_rotation"),
        ("Hip Flex/Extension", "hip_flexion"),
        ("Hip Ad/Abduction", "hip_adduction"),
        ("Hip Int/External Rotation", "hip_internal_rotation"),
        ("Knee Flex/Extension", "knee_flexion"),
        ("Ankle Dorsi/Plantarflexion", "ankle_dorsiflexion"),
        ("Foot Int/External Progression", "foot_progression"),
    ];
    let (h, rows) = csv_rows(path);
    let c = |n: &str| h.iter().position(|x| x == n).unwrap();
    let mut out = std::collections::HashMap::new();
    for (name, var) in names {
        let v: Vec<f64> = rows
            .iter()
            .filter(|r| r[c("sheet")] == "Joint Rotations" && r[c("variable")] == name && r[c("speed")] == "Free")
            .map(|r| r[c("mean")].parse().unwrap())
            .collect();
        assert_eq!(v.len(), 51, "{name}");
        out.insert(var.to_string(), v);
    }
    out
}

/// The clinical sign of a variable per side, from data/session/clinical_panel.csv.
fn sign(var: &str, side: &str) -> f64 {
    let (h, rows) = csv_rows(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/session/clinical_panel.csv"));
    let r = rows.iter().find(|r| r[0] == "joint_angles" && r[1] == var).unwrap();
    let k = h.iter().position(|x| *x == format!("sign_{side}")).unwrap();
    r[k].parse().unwrap()
}

/// GVS per (trial, side, cycle, variable) by Baker et al. 2009, from the cycle tables.
fn check_gps(batch: &Path, normative_csv: &Path) -> usize {
    let norm = normative_means(normative_csv);
    let (gh, grows) = csv_rows(&batch.join("gps.csv"));
    let mut checked = 0;
    for trial in std::fs::read_dir(batch)
        .unwrap()
        .flatten()
        .filter(|e| e.path().join("cycles").is_dir())
    {
        for side in ["right", "left"] {
            // The cycle tables of the model gps.csv says it scored.
            let m = gh.iter().position(|c| c == "model").unwrap();
            let suffix = if grows[0][m] == "segments" { "_segments" } else { "" };
            let p = trial
                .path()
                .join("cycles")
                .join(format!("joint_angles{suffix}_{side}.csv"));
            if !p.is_file() {
                continue;
            }
            let (h, rows) = csv_rows(&p);
            let letter = &side[..1];
            let mut cycles: Vec<String> = rows.iter().map(|r| r[1].clone()).collect();
            cycles.dedup();
            for cycle in cycles {
                let mut sq = Vec::new();
                for (var, n) in &norm {
                    let col = h
                        .iter()
                        .position(|c| *c == format!("{letter}_{var}") || c == var)
                        .unwrap_or_else(|| panic!("{var} in {}", p.display()));
                    let s = sign(var, side);
                    let d: Vec<f64> = rows
                        .iter()
                        .filter(|r| r[1] == cycle)
                        .filter(|r| r[2].parse::<usize>().unwrap() % 2 == 0)
                        .map(|r| s * r[col].parse::<f64>().unwrap() - n[r[2].parse::<usize>().unwrap() / 2])
                        .collect();
                    assert_eq!(d.len(), 51);
                    let gvs = (d.iter().map(|x| x * x).sum::<f64>() / 51.0).sqrt();
                    let row = grows
                        .iter()
                        .find(|r| r[0] == trial.file_name().to_string_lossy() && r[1] == side && r[2] == cycle)
                        .unwrap_or_else(|| panic!("gps.csv has no row for {cycle}"));
                    let k = gh.iter().position(|c| *c == format!("{var}_gvs_deg")).unwrap();
                    let ours: f64 = row[k].parse().unwrap();
                    assert!((ours - gvs).abs() < 1e-3, "{cycle} {var}: {ours} vs {gvs}");
                    sq.push(gvs * gvs);
                    checked += 1;
                }
                let gps = (sq.iter().sum::<f64>() / sq.len() as f64).sqrt();
                let row = grows
                    .iter()
                    .find(|r| r[0] == trial.file_name().to_string_lossy() && r[1] == side && r[2] == cycle)
                    .unwrap();
                let k = gh.iter().position(|c| c == "gps_deg").unwrap();
                assert!((row[k].parse::<f64>().unwrap() - gps).abs() < 1e-3, "{cycle} GPS");
            }
        }
    }
    checked
}

/// Every inline SVG of the page through the shared figure check.
fn check_figures(html: &str, dir: &Path) {
    let tool = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/tools/svg_check.py");
    let mut files = Vec::new();
    let mut rest = html;
    while let Some(i) = rest.find("<svg ") {
        let end = rest[i..].find("</svg>").unwrap() + i + 6;
        let f = dir.join(format!("figure-{}.svg", files.len()));
        std::fs::write(&f, &rest[i..end]).unwrap();
        files.push(f);
        rest = &rest[end..];
    }
    assert!(files.len() >= 7, "{} figures", files.len());
    if !tool.is_file() {
        eprintln!("skipped: {} absent; figures not checked", tool.display());
        return;
    }
    let o = Command::new("python3").arg(&tool).args(&files).output();
    match o {
        Ok(o) => assert!(o.status.success(), "svg_check: {}", String::from_utf8_lossy(&o.stdout)),
        Err(e) => eprintln!("skipped: python3 not runnable ({e}); figures not checked"),
    }
}

/// Headless Chromium: console errors, a screenshot, the printed page count.
fn check_in_chromium(html: &Path, dir: &Path, sections: usize) {
    let Some(chromium) = ["chromium", "chromium-browser", "google-chrome"].into_iter().find(|c| {
        Command::new(c)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    }) else {
        eprintln!("skipped: no headless Chromium (Debian's `chromium`); the page was not opened");
        return;
    };
    let url = format!("file://{}", html.canonicalize().unwrap().display());
    let base = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--no-first-run",
    ];
    let shot = dir.join("first.png");
    let o = Command::new(chromium)
        .args(base)
        .args(["--enable-logging=stderr", "--v=0", "--window-size=1100,1400"])
        .arg(format!("--screenshot={}", shot.display()))
        .arg(&url)
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&o.stderr);
    let console: Vec<&str> = log.lines().filter(|l| l.contains("CONSOLE")).collect();
    assert!(console.is_empty(), "console messages: {console:?}");
    let png = std::fs::read(&shot).unwrap_or_else(|_| panic!("no screenshot: {log}"));
    // A blank 1100×1400 page compresses to a few kB; tables, text and rules do not.
    assert!(png.len() > 40_000, "screenshot of {} bytes: blank?", png.len());
    let pdf = dir.join("report.pdf");
    let o = Command::new(chromium)
        .args(base)
        .args(["--no-pdf-header-footer", "--run-all-compositor-stages-before-draw"])
        .arg(format!("--print-to-pdf={}", pdf.display()))
        .arg(&url)
        .output()
        .unwrap();
    let bytes = std::fs::read(&pdf).unwrap_or_else(|_| panic!("no PDF: {}", String::from_utf8_lossy(&o.stderr)));
    let text = String::from_utf8_lossy(&bytes);
    let pages = text
        .match_indices("/Type /Page")
        .filter(|(i, _)| !text[i + 11..].starts_with('s'))
        .count();
    // Every section starts a page; the long ones (QA findings, settings) run onto more,
    // each figure stays whole on one.
    assert!(
        pages >= sections && pages <= 3 * sections,
        "{pages} pages for {sections} sections"
    );
    eprintln!("report: {pages} A4 pages, screenshot {} kB", png.len() / 1024);
}

#[test]
fn the_session_report_and_the_comparison_with_spm() {
    let Some(shared) = common::shared_trials() else { return };
    let normative_dir = shared.join("../reference/normative");
    let workbook = normative_dir.join("Formatted- Schwartz2008.xlsx");
    if !workbook.is_file() {
        eprintln!("skipped: {} absent", workbook.display());
        return;
    }
    let dir = temp("session");
    let (a, b) = (dir.join("a"), dir.join("b"));
    let wb = workbook.to_str().unwrap();
    for (out, trial) in [(&a, "c3d-vicon-pig-fullbody"), (&b, "c3d-vicon-cgm24-walking")] {
        let t = shared.join(trial);
        gaitlab(&[
            "batch",
            t.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--normative",
            wb,
            "--cost",
            "none",
        ]);
    }
    // gps.csv against the definition, from the cycle tables.
    let n = check_gps(&a, &normative_dir.join("schwartz2008_curves.csv"));
    assert!(n >= 9 * 4, "{n} GVS checked");
    // A Plug-in Gait capture is scored on its independent segments, as normative sets are.
    let (gh, grows) = csv_rows(&a.join("gps.csv"));
    let m = gh.iter().position(|c| c == "model").unwrap();
    assert!(grows.iter().all(|r| r[m] == "segments"), "gps.csv model column");
    // The session report of A.
    let html_path = dir.join("report.html");
    gaitlab(&[
        "report",
        a.to_str().unwrap(),
        "--out",
        html_path.to_str().unwrap(),
        "--normative",
        wb,
        "--group",
        "Free",
        "--title",
        "Report <test> & co",
    ]);
    let html = std::fs::read_to_string(&html_path).unwrap();
    for id in [
        "subject",
        "spatiotemporal",
        "joint_angles",
        "joint_moments",
        "joint_powers",
        "gps",
        "emg",
        "methods",
        "warnings",
    ] {
        assert!(html.contains(&format!("id=\"{id}\"")), "section {id}");
    }
    assert!(html.contains("Report &lt;test&gt; &amp; co"), "the title is escaped");
    assert!(html.contains("Movement Analysis Profile") && html.contains("GPS overall"));
    assert!(html.contains("<table>") && html.contains("@media print"));
    // Self-contained: no script, stylesheet link, image or font fetched from anywhere.
    for bad in [
        "<script",
        "<link",
        "<img",
        "url(",
        "src=\"http",
        "href=\"http",
        "@import",
    ] {
        assert!(!html.contains(bad), "the report refers outside itself: {bad}");
    }
    check_figures(&html, &dir);
    let sections = html.matches("<section").count();
    check_in_chromium(&html_path, &dir, sections);
    // The comparison: spm.csv and spm_t.csv beside it, against spm1d.
    let cmp = dir.join("compare").join("compare.html");
    gaitlab(&[
        "report",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--out",
        cmp.to_str().unwrap(),
        "--normative",
        wb,
    ]);
    let chtml = std::fs::read_to_string(&cmp).unwrap();
    assert!(
        chtml.contains("independent segments (Plug-in Gait)"),
        "the model is said"
    );
    assert!(chtml.contains("GPS and GVS change") && chtml.contains("critical t"));
    let (h, rows) = csv_rows(&dir.join("compare").join("spm.csv"));
    let p = h.iter().position(|c| c == "p").unwrap();
    let clusters: Vec<&Vec<String>> = rows.iter().filter(|r| !r[p].is_empty()).collect();
    assert!(!clusters.is_empty(), "two subjects differ somewhere over the cycle");
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/scripts/spm_check.py");
    let panel = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/session/clinical_panel.csv");
    match Command::new("python3")
        .arg(&script)
        .args([&a, &b, &dir.join("compare"), &panel])
        .output()
    {
        Ok(o) if o.status.code() == Some(2) => {
            eprintln!(
                "skipped: spm1d could not be imported ({})",
                String::from_utf8_lossy(&o.stdout).trim()
            )
        }
        Ok(o) => {
            let out = String::from_utf8_lossy(&o.stdout);
            assert!(o.status.success(), "spm1d disagrees: {out}");
            eprintln!("spm1d: {}", out.lines().last().unwrap_or(""));
        }
        Err(e) => eprintln!("skipped: python3 not runnable ({e})"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_folder_that_is_no_batch_output_is_batched_first_and_bad_input_is_named() {
    let Some(shared) = common::shared_trials() else { return };
    let dir = temp("folder");
    let out = dir.join("r.html");
    let t = shared.join("opensim-subject01");
    let o = gaitlab(&["report", t.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(dir.join("r.batch").join("summary.csv").is_file());
    assert!(String::from_utf8_lossy(&o.stdout).contains("wrote"));
    let html = std::fs::read_to_string(&out).unwrap();
    assert!(
        html.contains("needs a normative set"),
        "no GPS without norms, and said so"
    );
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(["report", empty.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("neither a batch output") || e.contains("no trial"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
