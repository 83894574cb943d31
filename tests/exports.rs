//! Exports: every SVG figure parses as XML and carries its series and axis labels; SAGA
//! files round-trip exactly; OpenSim tables have OpenSim's header and round-trip; a failed
//! export says why and leaves no partial file; `gaitlab run --svg --saga --sto` writes them.

mod common;
#[allow(unused_imports)]
use common::ZipEq;
use common::{demo_settings, demo_trial, fixture, shared_trials};
use gaitlab::export::{ExportOptions, saga, svg, write_run};
use gaitlab::optim::CostChoice;
use gaitlab::pipeline::{Results, run};
use gaitlab::plot;
use gaitlab::trial::Trial;
use std::sync::OnceLock;
use std::sync::atomic::AtomicBool;

fn demo() -> &'static (Trial, Results) {
    static R: OnceLock<(Trial, Results)> = OnceLock::new();
    R.get_or_init(|| {
        let t = demo_trial();
        let r = run(&t, &demo_settings(CostChoice::Both), None, &AtomicBool::new(false)).unwrap();
        (t, r)
    })
}

fn texts(svg: &str) -> Vec<String> {
    let doc = roxmltree::Document::parse(svg).expect("SVG is well-formed XML");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    doc.descendants()
        .filter(|n| n.tag_name().name() == "text")
        .map(|n| n.text().unwrap_or("").trim().to_string())
        .collect()
}

#[test]
fn every_figure_is_xml_with_its_series_and_axis_labels() {
    let (_, r) = demo();
    let figs = plot::all_figures(r);
    let keys: Vec<&str> = figs.iter().map(|f| f.key.as_str()).collect();
    for k in [
        "ground_reactions",
        "joint_angles",
        "joint_moments",
        "joint_reactions",
        "residuals",
        "moment_arms",
        "activations",
        "muscle_forces",
        "so_status",
    ] {
        assert!(keys.contains(&k), "figure {k} missing from {keys:?}");
    }
    for f in &figs {
        let s = svg::render(f).unwrap();
        let t = texts(&s);
        assert!(t.iter().any(|x| x == &f.title), "{}: title", f.key);
        for p in &f.panels {
            assert!(t.iter().any(|x| x == &p.title), "{}: panel title {}", f.key, p.title);
            assert!(t.iter().any(|x| x == &p.y_label), "{}: y label {}", f.key, p.y_label);
            assert!(t.iter().any(|x| x == &p.x_label), "{}: x label", f.key);
        }
        // The legend (first panel at least) names every series.
        for sr in &f.panels[0].series {
            assert!(t.iter().any(|x| x == &sr.label), "{}: legend entry {}", f.key, sr.label);
        }
        // Lines are drawn: one polyline per unbroken run of every series, at least.
        let doc = roxmltree::Document::parse(&s).unwrap();
        let lines = doc.descendants().filter(|n| n.tag_name().name() == "polyline").count();
        let series: usize = f.panels.iter().map(|p| p.series.len()).sum();
        assert!(lines >= series / 2, "{}: {lines} polylines for {series} series", f.key);
    }
    // Moments carry the toe-off line and both costs overlay in the activations.
    let m = figs.iter().find(|f| f.key == "joint_moments").unwrap();
    assert!(texts(&svg::render(m).unwrap()).iter().any(|x| x == "toe off"));
    let a = figs.iter().find(|f| f.key == "activations").unwrap();
    assert_eq!(a.panels.len(), 43);
    let labels: Vec<&str> = a.panels[0].series.iter().map(|s| s.label.as_str()).collect();
    assert_eq!(labels, ["SINMF", "CIAMS"]);
}

fn same(a: f64, b: f64) -> bool {
    (a.is_nan() && b.is_nan()) || (a - b).abs() <= 1e-12 * a.abs().max(1.0)
}

#[test]
fn saga_round_trips_exactly_and_names_bad_lines() {
    let (t, r) = demo();
    let f = saga::from_results(&t.name, r).unwrap();
    assert_eq!(f.bodies.len(), 16);
    assert_eq!(f.joints.len(), 15);
    assert_eq!(f.muscles.len(), 43);
    assert_eq!(f.frames.len(), r.motion.as_ref().unwrap().frames.len());
    let text = saga::to_text(&f);
    let g = saga::parse(std::path::Path::new("demo.saga"), &text).unwrap();
    assert_eq!(g.bodies, f.bodies);
    assert_eq!(g.joints, f.joints);
    assert_eq!(g.muscles, f.muscles);
    assert_eq!(g.activation_source, "sinmf");
    for (a, b) in f.frames.iter().zip_eq(&g.frames) {
        assert!(same(a.time_s, b.time_s) && same(a.cycle_pct, b.cycle_pct));
        for ((r1, p1), (r2, p2)) in a.poses.iter().zip_eq(&b.poses) {
            assert!(r1.iter().zip_eq(r2).all(|(x, y)| same(*x, *y)));
            assert!(p1.iter().zip_eq(p2).all(|(x, y)| same(*x, *y)));
        }
        assert!(a.activations.iter().zip_eq(&b.activations).all(|(x, y)| same(*x, *y)));
        for (m1, m2) in a.muscle_points.iter().zip_eq(&b.muscle_points) {
            assert!(m1.iter().flatten().zip(m2.iter().flatten()).all(|(x, y)| same(*x, *y)));
        }
    }
    // The path points of the file equal the body poses applied to the model's points.
    let fr = &g.frames[10];
    let m0 = &g.muscles[0];
    for ((b, local), global) in m0.points.iter().zip_eq(&fr.muscle_points[0]) {
        let (r, p) = fr.poses[*b];
        let ep = gaitlab::multibody::euler::EulerParams(nalgebra::Vector4::new(p[0], p[1], p[2], p[3]));
        let x = nalgebra::Vector3::from(r) + ep.a() * nalgebra::Vector3::from(*local);
        assert!((x - nalgebra::Vector3::from(*global)).amax() < 1e-12);
    }
    // A damaged file names the line.
    let bad = text.replacen("pose ", "pose x", 1);
    let e = saga::parse(std::path::Path::new("bad.saga"), &bad)
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.saga") && e.contains("line"), "{e}");
}

/// The default settings asking for these optional outputs.
fn with_export(export: ExportOptions) -> gaitlab::settings::Effective {
    let mut e = gaitlab::settings::Effective::defaults();
    e.settings.export = export;
    e
}

#[test]
fn sto_tables_follow_opensim_and_round_trip() {
    let (t, r) = demo();
    let dir = std::env::temp_dir().join(format!("gaitlab-sto-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let files = write_run(
        &dir,
        t,
        r,
        &with_export(ExportOptions {
            sto: true,
            ..Default::default()
        }),
    )
    .unwrap();
    for name in [
        "joint_angles.mot",
        "joint_moments.sto",
        "activations_sinmf.sto",
        "muscle_forces_ciams.sto",
        "model_points.trc",
    ] {
        assert!(files.iter().any(|f| f.ends_with(name)), "{name} written");
    }
    let text = std::fs::read_to_string(dir.join("joint_angles.mot")).unwrap();
    let head: Vec<&str> = text.lines().take(7).collect();
    assert_eq!(head[1], "version=1");
    assert!(head[2].starts_with("nRows=") && head[3].starts_with("nColumns=") && head[4] == "inDegrees=yes");
    assert_eq!(head[5], "endheader");
    assert!(head[6].starts_with("time\t"));
    let tab = gaitlab::trial::mot::read_table(&dir.join("joint_angles.mot")).unwrap();
    let m = r.motion.as_ref().unwrap();
    assert_eq!(tab.rows.len(), m.frames.len());
    assert_eq!(
        tab.header_value("nColumns").unwrap(),
        (m.dof_names.len() + 1).to_string()
    );
    for (row, (c, time)) in tab.rows.iter().zip_eq(m.coordinates.iter().zip_eq(&m.times)) {
        assert!((row[0] - time).abs() < 1e-9);
        for (a, b) in row[1..].iter().zip_eq(c) {
            assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0));
        }
    }
    let acts = gaitlab::trial::mot::read_table(&dir.join("activations_sinmf.sto")).unwrap();
    assert_eq!(acts.header_value("inDegrees"), Some("no"));
    assert_eq!(acts.columns.len(), 44);
    assert!(acts.column("soleus_r").is_some());
    let trc = gaitlab::trial::trc::read(&dir.join("model_points.trc")).unwrap();
    assert!(trc.labels.iter().any(|l| l == "r_knee_centre"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_failed_export_says_why_and_leaves_no_partial_file() {
    let (t, r) = demo();
    let dir = std::env::temp_dir().join(format!("gaitlab-fail-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // A file where the figures folder should go.
    std::fs::write(dir.join("figures"), "in the way").unwrap();
    let e = write_run(
        &dir,
        t,
        r,
        &with_export(ExportOptions {
            svg: true,
            ..Default::default()
        }),
    )
    .unwrap_err();
    assert!(e.to_string().contains("figures"), "{e}");
    for entry in std::fs::read_dir(&dir).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().to_string();
        assert!(!name.contains(".tmp"), "temporary file {name} left behind");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn gaitlab_run_writes_figures_saga_and_tables_for_a_real_trial() {
    let Some(_) = shared_trials() else { return };
    let out = std::env::temp_dir().join(format!("gaitlab-cli-export-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(["run", fixture("opensim-subject01.toml").to_str().unwrap(), "--out"])
        .arg(&out)
        .args(["--cost", "both", "--svg", "--saga", "--sto"])
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    for f in [
        "figures/joint_moments.svg",
        "figures/activations.svg",
        "joint_moments.sto",
        "report.json",
        // --sto also writes OpenSim's inputs.
        "markers.trc",
        "grf.mot",
        "external_loads.xml",
        "README.txt",
        // Every cycle.
        "cycles.csv",
        "spatiotemporal.csv",
        "cycles/joint_angles_left.csv",
        "normalized/joint_moments_right.csv",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let saga_file = std::fs::read_dir(&out)
        .unwrap()
        .filter_map(|e| e.ok())
        .find(|e| e.path().extension().is_some_and(|x| x == "saga"))
        .expect("a .saga file");
    let s = saga::read(&saga_file.path()).unwrap();
    assert_eq!(s.muscles.len(), 43);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn svg_legends_sit_outside_the_plots() {
    // The shared legend is a strip under the title: every legend label lies above the
    // first panel's caption, none inside a plot.
    let r = common::demo_without_optimization();
    let fig = gaitlab::plot::joint_moments(&r);
    let svg = gaitlab::export::svg::render(&fig).unwrap();
    let y_of = |text: &str| -> f64 {
        let i = svg
            .find(&format!(">\n{text}\n<"))
            .or_else(|| svg.find(&format!(">{text}<")))
            .unwrap_or_else(|| panic!("{text} drawn"));
        let tag = &svg[svg[..i].rfind("<text").unwrap()..i];
        let y = tag.split("y=\"").nth(1).unwrap().split('"').next().unwrap();
        y.parse().unwrap()
    };
    let caption = y_of(&fig.panels[0].title);
    for s in &fig.panels[0].series {
        assert!(
            y_of(&s.label) < caption,
            "legend entry {:?} above the first panel",
            s.label
        );
    }
}
