//! The TUI with ratatui's TestBackend: every view renders the demo results at 80×24 and
//! 160×48 with its title, axis labels and legend; key handling for navigation and for
//! settings edits (valid values re-run what they affect, invalid ones are refused).

#[path = "../../tests/common/mod.rs"]
mod common;
#[allow(unused_imports)]
use common::ZipEq;

use crate::tui::app::{App, Field, Focus, Level, View, field_index};
use crate::tui::jobs::JobKind;
use crate::tui::theme::Theme;
use crate::tui::ui;
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use std::time::{Duration, Instant};

fn app_with_demo() -> App {
    let out = std::env::temp_dir().join(format!("gaitlab-tui-test-{}", std::process::id()));
    let mut app = App::new(vec!["demo".into()], Theme::load("dark").unwrap(), out);
    app.run_selected();
    wait(&mut app);
    assert!(app.results().is_some(), "demo analysed: {}", app.message.0);
    app
}

fn wait(app: &mut App) {
    let t = Instant::now();
    while (app.job.is_some() || app.export_job.is_some()) && t.elapsed() < Duration::from_secs(60) {
        app.poll();
        std::thread::sleep(Duration::from_millis(10));
    }
    app.poll();
}

/// The TUI on one trial, analysed (its output under a temporary folder named by `tag`).
fn analysed(trial: &std::path::Path, tag: &str) -> (App, std::path::PathBuf) {
    let out = std::env::temp_dir().join(format!("gaitlab-tui-{tag}-{}", std::process::id()));
    let mut app = App::new(
        vec![trial.display().to_string()],
        Theme::load("dark").unwrap(),
        out.clone(),
    );
    app.run_selected();
    wait(&mut app);
    (app, out)
}

/// The Eb015 four-marker cluster capture of the sample suite, when ../shared is there.
fn eb015() -> Option<std::path::PathBuf> {
    let Some(shared) = common::shared_trials() else {
        eprintln!("skipped: ../shared/trials is absent");
        return None;
    };
    Some(shared.join("c3d-sample-suite/sample_01/Eb015pi.c3d"))
}

fn key(app: &mut App, code: KeyCode) {
    app.key(KeyEvent::new(code, KeyModifiers::NONE));
}

fn screen(app: &App, w: u16, h: u16) -> String {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| ui::draw(f, app)).unwrap();
    let buf = t.backend().buffer().clone();
    let mut s = String::new();
    for y in 0..h {
        for x in 0..w {
            s.push_str(buf[(x, y)].symbol());
        }
        s.push('\n');
    }
    s
}

#[test]
fn every_view_renders_title_axes_and_legend_at_both_sizes() {
    let mut app = app_with_demo();
    for (w, h) in [(80u16, 24u16), (160, 48)] {
        for view in View::ALL {
            app.view = view;
            app.page = 0;
            let s = screen(&app, w, h);
            // Render once to learn the page size, then check what the page shows.
            let fig = ui::current_figure(&app).expect("a figure for every view");
            if view == View::Emg {
                // The demo has no EMG: the view says how to give it (the Rajagopal test below
                // shows a real one).
                assert!(fig.panels.is_empty() && s.contains("no EMG"), "{s}");
                continue;
            }
            if view == View::Warnings {
                assert!(fig.panels.is_empty() && s.contains("warning"), "{s}");
                continue;
            }
            assert!(!fig.panels.is_empty(), "{}: no panels", view.title());
            let p = &fig.panels[0];
            let cut = |t: &str, n: usize| t.chars().take(n).collect::<String>();
            assert!(
                s.contains(view.title()) || w < 110,
                "{w}×{h} {}: view title",
                view.title()
            );
            assert!(
                s.contains(&cut(&p.title, 16)),
                "{w}×{h} {}: panel title {:?}\n{s}",
                view.title(),
                p.title
            );
            assert!(
                s.contains(&cut(&p.x_label, 10)),
                "{w}×{h} {}: x label\n{s}",
                view.title()
            );
            assert!(
                s.contains(&cut(&p.y_label, 10)),
                "{w}×{h} {}: y label {:?}\n{s}",
                view.title(),
                p.y_label
            );
            let first = &p.series[0].label;
            assert!(
                s.contains(&cut(first, 8)),
                "{w}×{h} {}: legend entry {first:?}\n{s}",
                view.title()
            );
            assert!(s.contains("demo"), "status bar names the trial");
        }
    }
    // Help overlay lists every key.
    app.help = true;
    let s = screen(&app, 160, 48);
    for (k, _, _) in crate::tui::keys::BINDINGS {
        assert!(s.contains(k), "help lists {k}");
    }
}

#[test]
fn navigation_keys_move_focus_views_and_selections() {
    let mut app = app_with_demo();
    assert_eq!(app.focus, Focus::Trials);
    key(&mut app, KeyCode::Tab);
    assert_eq!(app.focus, Focus::Settings);
    key(&mut app, KeyCode::Tab);
    assert_eq!(app.focus, Focus::Plot);
    key(&mut app, KeyCode::BackTab);
    assert_eq!(app.focus, Focus::Settings);
    key(&mut app, KeyCode::Char('7'));
    assert_eq!(app.view.title(), "Activations");
    key(&mut app, KeyCode::Char(']'));
    assert_eq!(app.view.title(), "Forces");
    key(&mut app, KeyCode::Char('0'));
    assert_eq!(app.view.title(), "SO status");
    key(&mut app, KeyCode::Char('['));
    assert_eq!(app.view.title(), "Moment arms");
    // In a muscle view the plot pane's ↓ walks the muscle list.
    app.focus = Focus::Plot;
    key(&mut app, KeyCode::Down);
    key(&mut app, KeyCode::Down);
    assert_eq!(app.muscle, 2);
    key(&mut app, KeyCode::Up);
    assert_eq!(app.muscle, 1);
    // Markers view: → selects the next marker.
    key(&mut app, KeyCode::Char('1'));
    key(&mut app, KeyCode::Right);
    assert_eq!(app.marker, 1);
    // Help opens and closes; q quits.
    key(&mut app, KeyCode::Char('?'));
    assert!(app.help);
    key(&mut app, KeyCode::Esc);
    assert!(!app.help);
    key(&mut app, KeyCode::Char('q'));
    assert!(app.quit);
}

/// The settings pane's row of the setting at `path`.
fn fi(path: &'static str) -> usize {
    field_index(Field::Setting(path)).unwrap()
}

#[test]
fn settings_edits_are_validated_and_rerun_what_they_affect() {
    let mut app = app_with_demo();
    app.focus = Focus::Settings;
    // Invalid F0 scale: refused, value unchanged, nothing re-run.
    app.field = fi("muscles.f0_scale");
    key(&mut app, KeyCode::Enter);
    assert!(app.edit.is_some());
    key(&mut app, KeyCode::Backspace);
    for c in "abc".chars() {
        key(&mut app, KeyCode::Char(c));
    }
    key(&mut app, KeyCode::Enter);
    assert_eq!(app.message.1, Level::Error, "{}", app.message.0);
    assert!(
        app.message.0.contains("muscles.f0_scale") && app.message.0.contains("expected a number"),
        "{}",
        app.message.0
    );
    assert_eq!(app.entry().settings().muscles.f0_scale, 1.0);
    assert!(app.job.is_none());
    // Valid F0 scale: only the optimization re-runs.
    key(&mut app, KeyCode::Enter);
    key(&mut app, KeyCode::Backspace);
    key(&mut app, KeyCode::Char('2'));
    key(&mut app, KeyCode::Enter);
    assert_eq!(app.entry().settings().muscles.f0_scale, 2.0);
    assert!(
        app.job.as_ref().is_some_and(|j| j.kind == JobKind::Optimize),
        "optimization-only re-run"
    );
    wait(&mut app);
    assert_eq!(app.results().unwrap().settings.muscles.f0_scale, 2.0);
    // The cost is a choice: → steps sinmf → ciams and re-runs only the optimization.
    app.field = fi("optimization.cost");
    key(&mut app, KeyCode::Right);
    assert_eq!(format!("{:?}", app.entry().settings().optimization.cost), "Ciams");
    assert!(app.job.as_ref().is_some_and(|j| j.kind == JobKind::Optimize));
    wait(&mut app);
    assert_eq!(app.results().unwrap().optimization[0].cost.key(), "ciams");
    // A marker cut-off of 0 Hz is refused; 6 Hz re-runs from filtering.
    app.field = fi("signal.marker_cutoff_hz");
    key(&mut app, KeyCode::Enter);
    for _ in 0..8 {
        key(&mut app, KeyCode::Backspace);
    }
    key(&mut app, KeyCode::Char('0'));
    key(&mut app, KeyCode::Enter);
    assert_eq!(app.message.1, Level::Error);
    assert_eq!(app.entry().settings().signal.marker_cutoff_hz, None);
    key(&mut app, KeyCode::Enter);
    for _ in 0..8 {
        key(&mut app, KeyCode::Backspace);
    }
    key(&mut app, KeyCode::Char('6'));
    key(&mut app, KeyCode::Enter);
    assert_eq!(app.entry().settings().signal.marker_cutoff_hz, Some(6.0));
    assert!(
        app.job.as_ref().is_some_and(|j| j.kind == JobKind::Analyse),
        "full re-run from filtering"
    );
    wait(&mut app);
    assert_eq!(app.results().unwrap().settings.signal.marker_cutoff_hz, Some(6.0));
    // A malformed cycle is refused with the expected form in the message.
    app.field = field_index(Field::Cycle).unwrap();
    key(&mut app, KeyCode::Enter);
    for _ in 0..8 {
        key(&mut app, KeyCode::Backspace);
    }
    for c in "2-1".chars() {
        key(&mut app, KeyCode::Char(c));
    }
    key(&mut app, KeyCode::Enter);
    assert!(
        app.message.0.contains("cycle.end_s") && app.message.0.contains("after"),
        "{}",
        app.message.0
    );
    // Going back to the first settings hits the cache: no job.
    app.field = fi("signal.marker_cutoff_hz");
    key(&mut app, KeyCode::Enter);
    for _ in 0..8 {
        key(&mut app, KeyCode::Backspace);
    }
    for c in "none".chars() {
        key(&mut app, KeyCode::Char(c));
    }
    key(&mut app, KeyCode::Enter);
    assert!(app.job.is_none(), "cached results re-used");
    // Export of the current view names where it went.
    app.view = View::Moments;
    key(&mut app, KeyCode::Char('e'));
    wait(&mut app);
    assert_eq!(app.message.1, Level::Ok, "{}", app.message.0);
    assert!(app.message.0.contains("joint_moments.svg"), "{}", app.message.0);
    let _ = std::fs::remove_dir_all(&app.out_dir);
}

/// `solve` is a field of the settings pane: frames → cycle re-runs the muscles over the whole
/// cycle (excitations) and every stride's muscles with it; every stride with kinetics has
/// its activations.
#[test]
fn the_whole_cycle_solve_is_a_setting_and_every_stride_gets_its_muscles() {
    use gaitlab::cycles::TableKind;
    let mut app = app_with_demo();
    let strides = |app: &App| -> Vec<Vec<Vec<f64>>> {
        app.results()
            .unwrap()
            .cycles
            .iter()
            .filter(|c| c.cycle.kinetics && c.error.is_none())
            .map(|c| {
                c.table(TableKind::Activations)
                    .map(|t| t.values.clone())
                    .unwrap_or_default()
            })
            .collect()
    };
    let before = strides(&app);
    assert!(
        !before.is_empty() && before.iter().all(|t| t.len() == 43),
        "{}",
        before.len()
    );
    app.focus = Focus::Settings;
    app.field = fi("optimization.solve");
    assert!(pane_row(&screen(&app, 160, 48), "solve").contains("frames"));
    key(&mut app, KeyCode::Right);
    wait(&mut app);
    let so = &app.results().unwrap().optimization[0];
    assert!(so.cycle.is_some() && so.excitations.is_some(), "{}", app.message.0);
    assert!(pane_row(&screen(&app, 160, 48), "solve").contains("cycle"));
    // The SO status view says how the whole-cycle solve went.
    app.view = View::SoStatus;
    let s = screen(&app, 160, 48);
    assert!(s.contains("whole cycle, 1 pass, right leg wrapped"), "{s}");
    // The activations view draws the excitation beside the activation.
    app.view = View::Activations;
    let fig = ui::current_figure(&app).unwrap();
    assert!(
        fig.panels[0].series.iter().any(|s| s.label == "SINMF excitation"),
        "{:?}",
        fig.panels[0].series.iter().map(|s| &s.label).collect::<Vec<_>>()
    );
    app.view = View::Angles;
    let after = strides(&app);
    assert_eq!(after.len(), before.len());
    assert_ne!(after, before, "the strides were solved again over their whole cycles");
    key(&mut app, KeyCode::Left);
    wait(&mut app);
    assert!(app.results().unwrap().optimization[0].cycle.is_none());
    // The EMG-informed mode and its hold-out are fields too (the demo has no EMG: the solve
    // says it ran without, and a named channel it does not have is refused by name).
    app.field = fi("optimization.emg_informed");
    key(&mut app, KeyCode::Right);
    wait(&mut app);
    let r = app.results().unwrap();
    assert!(r.optimization[0].cycle.is_some(), "{}", app.message.0);
    assert!(
        r.warnings.iter().any(|w| w.message.contains("no EMG channel")),
        "{:?}",
        r.warnings
    );
    app.field = fi("optimization.emg_holdout");
    type_into(&mut app, "GMED");
    wait(&mut app);
    assert!(app.message.0.contains("GMED"), "{}", app.message.0);
}

#[test]
fn a_theme_with_true_colour_is_refused() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/themes/dark.toml"))
        .unwrap()
        .replace("accent = \"cyan\"", "accent = \"#00ffff\"");
    let e = Theme::parse("bad", &text).unwrap_err().to_string();
    assert!(e.contains("true colour"), "{e}");
}

#[test]
fn a_panic_inside_a_job_is_reported_and_the_ui_stays_usable() {
    let mut app = app_with_demo();
    // Test hook: the next analysis job panics.
    app.panic_in_next_job = true;
    crate::tui::app::apply_text(&mut app.trials[0], Field::Setting("muscles.f0_scale"), "1.5").unwrap();
    app.run_selected();
    wait(&mut app);
    assert!(app.job.is_none(), "the job is not shown as running forever");
    assert_eq!(app.message.1, Level::Error, "{}", app.message.0);
    assert!(app.message.0.contains("internal error"), "{}", app.message.0);
    assert!(
        matches!(&app.trials[0].qa, crate::tui::app::Qa::Error(e) if e.contains("test hook")),
        "the trial list shows the error: {:?}",
        app.trials[0].qa
    );
    // Still usable: keys work, the screen draws, and the next run succeeds.
    key(&mut app, KeyCode::Char('5'));
    assert_eq!(app.view, View::Reactions);
    let s = screen(&app, 100, 30);
    assert!(s.contains("internal error"), "status line shows it\n{s}");
    app.run_selected();
    wait(&mut app);
    assert!(
        app.results().is_some_and(|r| r.settings.muscles.f0_scale == 1.5),
        "{}",
        app.message.0
    );
}

#[test]
fn load_check_analysis_and_export_run_as_jobs_off_the_ui_thread() {
    let out = std::env::temp_dir().join(format!("gaitlab-tui-jobs-{}", std::process::id()));
    let mut app = App::new(vec!["demo".into()], Theme::load("dark").unwrap(), out.clone());
    let ui_thread = std::thread::current().id();
    app.start_checks();
    // Nothing is loaded on the UI thread: the key returns at once with a job started.
    key(&mut app, KeyCode::Enter);
    assert!(app.trials[0].trial.is_none() || app.job.is_some() || app.results().is_some());
    assert!(app.job.is_some(), "analysis started as a job");
    wait(&mut app);
    let t = Instant::now();
    while app.check_job.is_some() && t.elapsed() < Duration::from_secs(60) {
        app.poll();
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(app.results().is_some(), "{}", app.message.0);
    key(&mut app, KeyCode::Char('E'));
    assert!(app.export_job.is_some(), "export started as a job");
    assert_eq!(app.message.0, "exporting…");
    wait(&mut app);
    assert!(app.message.0.starts_with("exported"), "{}", app.message.0);
    // E writes the OpenSim inputs and the C3D with the results too.
    let dir = out.join("demo");
    for f in ["grf.mot", "external_loads.xml", "markers.trc", "demo.c3d"] {
        assert!(dir.join(f).is_file(), "{f} exported");
    }
    let kinds: Vec<JobKind> = app.finished_jobs.iter().map(|(k, _)| *k).collect();
    for k in [JobKind::Check, JobKind::Analyse, JobKind::Export] {
        assert!(kinds.contains(&k), "{k:?} ran as a job: {kinds:?}");
    }
    assert!(
        app.finished_jobs.iter().all(|(_, th)| *th != ui_thread),
        "no job ran on the UI thread"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_legend_sits_below_the_chart_at_70x20() {
    let mut app = app_with_demo();
    app.view = View::Moments;
    let s = screen(&app, 70, 20);
    let rows: Vec<&str> = s.lines().collect();
    let legend = rows.iter().position(|r| r.contains("── right")).expect("legend shown");
    let axis = rows
        .iter()
        .position(|r| r.contains(" 50 ") && r.contains("100"))
        .expect("x-axis labels shown (round: 0, 50, 100)");
    assert!(legend > axis, "legend on its own line below the x axis\n{s}");
    // No legend text inside the plotting rows (between the title and the axis).
    let title = rows
        .iter()
        .position(|r| r.contains("hip, sagittal"))
        .expect("panel title");
    for r in &rows[title + 1..axis] {
        // The chart pane only (the settings pane beside it may say "right").
        let r = r.split_once("││").map_or(*r, |(_, chart)| chart);
        assert!(
            !r.contains("right") && !r.contains("left ") && !r.contains("Newton"),
            "legend over the data\n{s}"
        );
    }
}

#[test]
fn empty_views_say_why_and_the_axis_says_stance_when_only_a_stance_is_analysed() {
    let mut t = common::demo_trial();
    t.protocol = None;
    let settings = common::demo_settings(gaitlab::optim::CostChoice::Sinmf);
    // No protocol: refused with the preflight's reason, which names the protocol that fits.
    let e = match gaitlab::pipeline::run(&t, &settings, None, &Default::default()) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("a trial without protocol is refused"),
    };
    assert!(
        e.contains("cannot be analysed") && e.contains("--protocol lbl44"),
        "{e}"
    );
    // Kinematics without kinetics: the moments view says why it is empty.
    let mut r = common::demo_without_optimization();
    r.dynamics = None;
    r.preflight.kinetics = gaitlab::pipeline::Reach {
        can: false,
        why_not: Some("subject mass unknown and no plate gives it".into()),
    };
    let f = gaitlab::plot::joint_moments(&r);
    assert!(f.panels.is_empty());
    assert!(
        f.note
            .as_deref()
            .is_some_and(|n| n.contains("no kinetics: subject mass unknown")),
        "{:?}",
        f.note
    );
    let full = common::demo_without_optimization();
    let f = gaitlab::plot::activations(&full, &[0]);
    assert!(
        f.note.as_deref().is_some_and(|n| n.contains("choose a cost")),
        "{:?}",
        f.note
    );
    assert_eq!(gaitlab::plot::joint_angles(&full).panels[0].x_label, "% of stride");
    let mut stance = full.clone();
    if let Some(c) = stance.prepared.cycle.as_mut() {
        c.kind = gaitlab::signal::events::CycleKind::Stance;
    }
    assert_eq!(gaitlab::plot::joint_angles(&stance).panels[0].x_label, "% of stance");
}

/// With EMG (the Rajagopal trial's ANC): the activations view overlays the envelope of the
/// muscle's channel and draws the on/off bars of the EMG and of the activation; the EMG view
/// lists the channels and shows raw, band-passed and envelope of the selected one; the EMG
/// settings are in the settings pane and an edit re-computes the agreement.
/// The model's signal through the envelope's low-pass (default) or as solved: the agreement
/// is re-computed and its scores as solved become the main ones.
fn the_model_filter_rescores_the_agreement(app: &mut App) {
    let a = &app.results().unwrap().emg.as_ref().unwrap().agreement[0];
    assert_eq!(a.signal_lowpass_hz, Some(6.0));
    let as_solved = a.unfiltered.expect("scores as solved").mean_r;
    app.field = fi("emg.model_filter");
    key(app, KeyCode::Right);
    wait(app);
    let a = &app.results().unwrap().emg.as_ref().unwrap().agreement[0];
    assert!(
        a.signal_lowpass_hz.is_none() && a.unfiltered.is_none(),
        "{}",
        app.message.0
    );
    assert_eq!(a.mean_r, as_solved);
    assert!(pane_row(&screen(app, 160, 48), "emg-model-filter").contains("none"));
    key(app, KeyCode::Left);
    wait(app);
    assert!(
        app.results().unwrap().emg.as_ref().unwrap().agreement[0]
            .signal_lowpass_hz
            .is_some()
    );
}

/// The electromechanical delay is a settings field: at 0 the EMG is compared at the same
/// instant and the scores are those the default run kept as `without_delay`; a delay
/// outside 0–0.2 s is refused by name and nothing re-runs.
fn the_electromechanical_delay_rescores_the_agreement(app: &mut App) {
    let a = &app.results().unwrap().emg.as_ref().unwrap().agreement[0];
    assert_eq!(a.delay_s, 0.05, "frame by frame: the whole delay");
    let same_instant = a.without_delay.expect("scores at the same instant");
    app.field = fi("emg.electromechanical_delay_s");
    type_into(app, "0.5");
    assert_eq!(app.message.1, Level::Error, "{}", app.message.0);
    assert!(
        app.message.0.contains("emg.electromechanical_delay_s"),
        "{}",
        app.message.0
    );
    assert!(app.job.is_none(), "nothing re-run for a refused value");
    type_into(app, "0");
    // Nothing the solutions depend on changed: they are re-scored, not re-solved.
    assert!(app.job.as_ref().is_some_and(|j| j.kind == JobKind::Rescore));
    let solved = app.results().unwrap().optimization[0].frames[40].activations.clone();
    wait(app);
    assert!(app.message.0.contains("EMG re-scored"), "{}", app.message.0);
    assert_eq!(app.results().unwrap().optimization[0].frames[40].activations, solved);
    let a = &app.results().unwrap().emg.as_ref().unwrap().agreement[0];
    assert!(a.delay_s == 0.0 && a.without_delay.is_none(), "{}", app.message.0);
    assert_eq!(
        (a.mean_r, a.mean_on_off),
        (same_instant.mean_r, same_instant.mean_on_off)
    );
    assert!(pane_row(&screen(app, 160, 48), "emg-electromechanical-delay-s").contains('0'));
    type_into(app, "0.05");
    wait(app);
    assert_eq!(app.results().unwrap().emg.as_ref().unwrap().agreement[0].delay_s, 0.05);
}

/// With compliant tendons the SO status view says how their iteration ended: settled or
/// not, in how many passes, and how far the tendon forces are from equilibrium.
fn the_so_status_says_how_the_tendons_settled(app: &mut App) {
    let view = app.view;
    app.view = View::SoStatus;
    let s = screen(app, 160, 48);
    assert!(
        s.contains("tendons settled in") || s.contains("tendons not settled in"),
        "{s}"
    );
    assert!(s.contains("F0 off equilibrium"), "{s}");
    app.view = view;
}

#[test]
fn the_emg_overlay_bars_and_view_render() {
    if common::shared_trials().is_none() {
        return;
    }
    let out = std::env::temp_dir().join(format!("gaitlab-tui-emg-{}", std::process::id()));
    let m = common::fixture("opensim-rajagopal-walk.toml");
    let mut app = App::new(vec![m.to_string_lossy().into()], Theme::load("dark").unwrap(), out);
    app.run_selected();
    wait(&mut app);
    let r = app.results().expect("analysed");
    let soleus = gaitlab::plot::muscle_keys(r)
        .iter()
        .position(|k| k == "soleus")
        .unwrap();
    app.view = View::Activations;
    app.muscle = soleus;
    let s = screen(&app, 160, 48);
    assert!(s.contains("EMG SOL (÷ peak, t−50 ms)"), "{s}");
    assert!(
        s.contains("EMG SOL on") && s.contains("SINMF on"),
        "on/off bars in the legend\n{s}"
    );
    let fig = ui::current_figure(&app).unwrap();
    let bar = fig.panels[0].series.iter().find(|x| x.label == "EMG SOL on").unwrap();
    assert!(bar.points.iter().any(|p| p.1.is_finite()) && bar.points.iter().any(|p| p.1.is_nan()));
    app.view = View::Emg;
    let s = screen(&app, 160, 48);
    for text in [
        "SOL",
        "GMED",
        "raw",
        "band-passed 20–450 Hz",
        "envelope",
        "time (s)",
        "mV",
    ] {
        assert!(s.contains(text), "EMG view shows {text}\n{s}");
    }
    app.focus = Focus::Plot;
    key(&mut app, KeyCode::Down);
    let fig = ui::current_figure(&app).unwrap();
    assert!(fig.panels[0].title.starts_with("GAS"), "{}", fig.panels[0].title);
    assert!(
        fig.panels[0].series[0].points.len() <= 3000,
        "raw decimated for the terminal: {} points",
        fig.panels[0].series[0].points.len()
    );
    // The EMG threshold is a setting; changing it re-computes the agreement.
    let before = app.results().unwrap().emg.as_ref().unwrap().agreement[0].mean_on_off;
    app.focus = Focus::Settings;
    app.field = fi("emg.threshold");
    key(&mut app, KeyCode::Enter);
    for _ in 0..12 {
        key(&mut app, KeyCode::Backspace);
    }
    for c in "0.5".chars() {
        key(&mut app, KeyCode::Char(c));
    }
    key(&mut app, KeyCode::Enter);
    wait(&mut app);
    let e = app.results().unwrap().emg.as_ref().unwrap();
    assert_eq!(e.settings.threshold, 0.5, "{}", app.message.0);
    assert_ne!(e.agreement[0].mean_on_off, before);
    let s = screen(&app, 160, 48);
    assert!(s.contains("emg-threshold") && s.contains("0.5"), "{s}");
    the_model_filter_rescores_the_agreement(&mut app);
    the_electromechanical_delay_rescores_the_agreement(&mut app);
    // What SINMF squares and the tendons re-run the optimization with the new choice.
    app.field = fi("optimization.sinmf_forces");
    key(&mut app, KeyCode::Right);
    wait(&mut app);
    let so = &app.results().unwrap().optimization[0];
    assert_eq!(
        so.settings.sinmf_forces,
        gaitlab::optim::static_opt::SinmfForces::Activation
    );
    key(&mut app, KeyCode::Left);
    wait(&mut app);
    app.field = fi("muscles.tendon");
    key(&mut app, KeyCode::Right);
    wait(&mut app);
    let so = &app.results().unwrap().optimization[0];
    assert_eq!(
        so.settings.sinmf_forces,
        gaitlab::optim::static_opt::SinmfForces::Volume
    );
    assert!(so.tendon.is_some_and(|t| t.passes >= 2), "{}", app.message.0);
    let s = screen(&app, 160, 48);
    assert!(s.contains("tendon") && s.contains("compliant"), "{s}");
    the_so_status_says_how_the_tendons_settled(&mut app);
    key(&mut app, KeyCode::Right);
    wait(&mut app);
    assert!(app.results().unwrap().optimization[0].tendon.is_none());
    // Strength: volumes → mass^(2/3) re-scales F0 (the set's factor changes) and back.
    app.field = fi("muscles.strength");
    let volume_factor = app.results().unwrap().muscles.as_ref().unwrap().set.strength_factor;
    key(&mut app, KeyCode::Right);
    wait(&mut app);
    let r = app.results().unwrap();
    assert_eq!(r.settings.muscles.strength, gaitlab::muscle::hill::Strength::Mass);
    assert_ne!(r.muscles.as_ref().unwrap().set.strength_factor, volume_factor);
    assert!(pane_row(&screen(&app, 160, 48), "strength").contains("mass"));
    key(&mut app, KeyCode::Left);
    wait(&mut app);
    assert_eq!(
        app.results().unwrap().settings.muscles.strength,
        gaitlab::muscle::hill::Strength::Volume
    );
    // Both legs: the legs setting re-runs the muscles, `s` switches the activation view to
    // the same muscle of the other leg.
    // auto (the analysed stride's leg, the right here) → right → both.
    app.field = fi("muscles.legs");
    let s = screen(&app, 160, 48);
    assert!(pane_row(&s, "legs").contains("auto"), "{s}");
    key(&mut app, KeyCode::Right);
    wait(&mut app);
    assert_eq!(gaitlab::plot::muscle_keys(app.results().unwrap()).len(), 43);
    key(&mut app, KeyCode::Right);
    wait(&mut app);
    assert_eq!(
        gaitlab::plot::muscle_keys(app.results().unwrap()).len(),
        86,
        "{}",
        app.message.0
    );
    app.focus = Focus::Plot;
    app.view = View::Activations;
    app.muscle = soleus;
    key(&mut app, KeyCode::Char('s'));
    let fig = ui::current_figure(&app).unwrap();
    assert_eq!(fig.panels[0].title, "soleus_l");
    key(&mut app, KeyCode::Char('s'));
    assert_eq!(ui::current_figure(&app).unwrap().panels[0].title, "soleus");
}

/// The session view: the trial list with inclusion marks, QA and cycles; r analyses every
/// included trial in one background job; the mean ± SD follows the included trials; ← →
/// chooses the variable; a normative file adds its grey band.
#[test]
fn the_session_view_pools_the_included_trials() {
    let mut trials = vec!["demo".to_string()];
    let shared = common::shared_trials();
    if shared.is_some() {
        for m in ["opensim-subject01.toml", "opensim-rajagopal-walk.toml"] {
            trials.push(common::fixture(m).display().to_string());
        }
    }
    let n = trials.len();
    let out = std::env::temp_dir().join(format!("gaitlab-tui-session-{}", std::process::id()));
    let mut app = App::new(trials, Theme::load("dark").unwrap(), out);
    app.view = View::Session;
    key(&mut app, KeyCode::Char('r'));
    assert!(app.session_job.is_some(), "{}", app.message.0);
    let t = Instant::now();
    while app.session_job.is_some() && t.elapsed() < Duration::from_secs(120) {
        app.poll();
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(app.session_cycles.iter().all(|c| c.is_some()), "{}", app.message.0);
    assert!(
        app.message.0.contains(&format!("{n} of {n} trials analysed")),
        "the tally of this run: {}",
        app.message.0
    );
    // A trial the session analysed is not analysed again when picked.
    app.selected = n - 1;
    app.run_selected();
    assert!(
        app.job.is_none() && app.message.0.contains("cached"),
        "{}",
        app.message.0
    );
    app.selected = 0;
    let right = |app: &App| {
        app.session_cycles
            .iter()
            .zip_eq(&app.session_in)
            .filter(|(_, i)| **i)
            .map(|(c, _)| {
                c.as_ref()
                    .unwrap()
                    .iter()
                    .filter(|c| c.cycle.foot == gaitlab::trial::Side::Right)
                    .count()
            })
            .sum::<usize>()
    };
    let all = right(&app);
    let fig = app.session_figure();
    assert!(
        fig.title.contains(&format!("{n} of {n} included trials with cycles")),
        "{}",
        fig.title
    );
    assert!(fig.title.contains(&format!("{all} right")), "{} vs {all}", fig.title);
    let s = screen(&app, 160, 48);
    assert!(
        s.contains("[x]") && s.contains("Session") && s.contains("pelvic tilt"),
        "{s}"
    );
    // Leave the selected trial (the demo) out: fewer cycles in the mean.
    key(&mut app, KeyCode::Char(' '));
    assert!(!app.session_in[0]);
    let fig = app.session_figure();
    let fewer = right(&app);
    assert!(fig.title.contains(&format!("{fewer} right")), "{}", fig.title);
    assert!(screen(&app, 160, 48).contains("[ ]"));
    key(&mut app, KeyCode::Char(' '));
    // The next variable, from the plot pane.
    app.focus = Focus::Plot;
    let before = app.session_figure().panels.first().map(|p| p.title.clone());
    key(&mut app, KeyCode::Right);
    let after = app.session_figure().panels.first().map(|p| p.title.clone());
    assert_ne!(before, after);
    // With normative bands: the grey band of the knee flexion.
    let Some(shared) = shared else { return };
    let norm = gaitlab::normative::load(&shared.join("../reference/normative/schwartz2008_curves.csv"), None).unwrap();
    app.normative = Some(std::sync::Arc::new(norm));
    let vars = gaitlab::normative::panel_variables().unwrap();
    app.session_var = vars.iter().position(|v| v.variable == "knee_flexion").unwrap();
    let fig = app.session_figure();
    let p = &fig.panels[0];
    assert_eq!(p.title, "knee flexion");
    assert!(p.areas.iter().any(|a| a.color.is_none()), "a normative band");
    // Left knee flexion peaks in swing on the left's own cycles.
    let left = p.series.iter().find(|s| s.label == "left").unwrap();
    let (x, _) = left
        .points
        .iter()
        .copied()
        .fold((0.0, f64::MIN), |b, (x, y)| if y > b.1 { (x, y) } else { b });
    assert!((60.0..=80.0).contains(&x), "left knee peak at {x} %");
    // The GPS line, and past the last variable the Movement Analysis Profile.
    let s = screen(&app, 160, 48);
    assert!(s.contains("GPS  right") && s.contains("overall"), "{s}");
    app.session_var = vars.len() - 1;
    key(&mut app, KeyCode::Right);
    assert!(app.session_shows_map());
    let s = screen(&app, 160, 48);
    assert!(
        s.contains("Movement Analysis Profile") && s.contains("Knee Flexion") && s.contains("█"),
        "{s}"
    );
    let g = app.session_gps().unwrap().unwrap();
    let gps_r = g
        .side(gaitlab::trial::Side::Right)
        .unwrap()
        .cycles_mean
        .gps_deg
        .unwrap();
    assert!(
        s.contains(&format!("{gps_r:.1}")),
        "the right GPS {gps_r:.1} on screen\n{s}"
    );
    // w writes the session report: the batch tables, gps.csv and report.html.
    key(&mut app, KeyCode::Char('w'));
    wait(&mut app);
    assert!(app.message.0.contains("wrote the session report"), "{}", app.message.0);
    let dir = app.out_dir.join("session");
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.contains("Movement Analysis Profile") && html.contains("<svg"));
    assert!(dir.join("gps.csv").is_file() && dir.join("summary.csv").is_file());
    let _ = std::fs::remove_dir_all(&app.out_dir);
}

/// Type `text` into the selected settings field (replacing what is there) and commit it.
fn type_into(app: &mut App, text: &str) {
    key(app, KeyCode::Enter);
    for _ in 0..24 {
        key(app, KeyCode::Backspace);
    }
    for c in text.chars() {
        key(app, KeyCode::Char(c));
    }
    key(app, KeyCode::Enter);
}

/// The settings pane's row of `label` on screen.
fn pane_row(s: &str, label: &str) -> String {
    s.lines()
        .find_map(|l| l.split('│').find(|cell| cell.starts_with(label)).map(str::to_string))
        .unwrap_or_else(|| panic!("no row {label} on screen\n{s}"))
}

#[test]
fn a_cut_off_above_nyquist_is_rejected_and_the_pane_keeps_the_value_in_force() {
    let mut app = app_with_demo();
    app.focus = Focus::Settings;
    app.field = fi("signal.marker_cutoff_hz");
    // The demo's markers are at 100 Hz (its TRC header): 80 Hz is above their Nyquist.
    type_into(&mut app, "80");
    assert_eq!(app.message.1, Level::Error, "{}", app.message.0);
    let m = &app.message.0;
    assert!(
        m.contains("signal.marker_cutoff_hz") && m.contains("0–50 Hz") && m.contains("100 Hz"),
        "{m}"
    );
    assert!(app.job.is_none(), "nothing re-run for a refused value");
    let s = screen(&app, 160, 48);
    // The demo manifest says "none": still in force, and what the results were made with.
    assert!(pane_row(&s, "marker-cutoff-hz").contains("none"), "{s}");
    assert_eq!(app.entry().settings().signal.marker_cutoff_hz, None);
    assert_eq!(app.results().unwrap().settings.signal.marker_cutoff_hz, None);
    // A valid one is taken and shown.
    type_into(&mut app, "12");
    wait(&mut app);
    assert!(pane_row(&screen(&app, 160, 48), "marker-cutoff-hz").contains("12 Hz"));
    assert_eq!(app.results().unwrap().settings.signal.marker_cutoff_hz, Some(12.0));
}

#[test]
fn r_rereads_a_manifest_edited_while_the_tui_is_open() {
    let dir = std::env::temp_dir().join(format!("gaitlab-tui-reread-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    gaitlab::demo::write(&dir, &Default::default()).unwrap();
    let manifest = dir.join("trial.toml");
    let out = dir.join("out");
    let mut app = App::new(vec![manifest.display().to_string()], Theme::load("dark").unwrap(), out);
    app.run_selected();
    wait(&mut app);
    assert_eq!(
        app.results().unwrap().settings.signal.marker_cutoff_hz,
        None,
        "{}",
        app.message.0
    );
    // Without a change, r re-uses what is there.
    key(&mut app, KeyCode::Char('r'));
    assert!(app.job.is_none(), "cached: {}", app.message.0);
    // The manifest is edited beside the running TUI: a cut-off of 8 Hz.
    let text = std::fs::read_to_string(&manifest).unwrap();
    let edited = text.replace("marker_cutoff_hz = \"none\"", "marker_cutoff_hz = 8");
    assert_ne!(text, edited, "the demo manifest sets the marker cut-off");
    std::fs::write(&manifest, edited).unwrap();
    key(&mut app, KeyCode::Char('r'));
    assert!(app.message.0.contains("changed"), "{}", app.message.0);
    wait(&mut app);
    let r = app.results().unwrap();
    assert_eq!(r.settings.signal.marker_cutoff_hz, Some(8.0), "{}", app.message.0);
    assert_eq!(
        app.entry().effective.source("signal.marker_cutoff_hz").to_string(),
        "manifest trial.toml [settings] marker_cutoff_hz"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
/// What a researcher reads on each view of the demo at 160×48, written out here (not taken
/// from the figure the code builds): the view's name, a panel, its axes.
#[test]
fn each_view_shows_what_it_is_about() {
    let mut app = app_with_demo();
    let expected: [(View, &[&str]); 11] = [
        (View::Markers, &["Markers", "RF_Meta1", "time (s)", "position (mm)"]),
        (
            View::Grf,
            &["GRF", "ground reaction, anterior", "% of stride", "force (% BW)"],
        ),
        (View::Angles, &["Angles", "hip flexion", "angle (deg)"]),
        (View::Moments, &["Moments", "hip, sagittal", "moment (N·m/kg)"]),
        (View::Reactions, &["Reactions", "right hip", "force (N/kg)"]),
        (
            View::Residuals,
            &["Residuals", "residual force on the pelvis", "force (N)"],
        ),
        (
            View::Activations,
            &["Activations", "glut_med_ant", "activation", "SINMF"],
        ),
        (View::Forces, &["Forces", "glut_med_ant", "force (N)"]),
        (View::MomentArms, &["Moment arms", "moment arm (mm)"]),
        (View::SoStatus, &["SO status", "reserve torque"]),
        (View::Powers, &["Powers", "hip power", "power (W/kg)"]),
    ];
    for (view, words) in expected {
        app.view = view;
        let s = screen(&app, 160, 48);
        for w in words {
            assert!(s.contains(w), "{view:?} shows {w:?}\n{s}");
        }
    }
}

fn wait_checks(app: &mut App) {
    let t = Instant::now();
    while app.check_job.is_some() && t.elapsed() < Duration::from_secs(120) {
        app.poll();
        std::thread::sleep(Duration::from_millis(10));
    }
    app.poll();
}

/// A folder of bare C3Ds as they come off the capture system (a Plug-in Gait walk and its
/// static, nothing else), plus one cut short: the TUI detects the protocol, pairs the
/// static by what it holds, lists the static as static and the broken file as unreadable,
/// analyses the walk to its moments on Enter with the marker diameter it fitted, takes a
/// mass typed in the subject fields (source `tui`) and writes it into a new manifest on `w`.
#[test]
fn a_folder_of_bare_c3ds_reaches_its_moments_and_takes_subject_values() {
    let Some(shared) = common::shared_trials() else {
        eprintln!("skipped: ../shared/trials is absent");
        return;
    };
    let dir = std::env::temp_dir().join(format!("gaitlab-tui-bare-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for f in ["PiG_Motion-FlatFoot-Full.c3d", "PiG_Calibration-FlatFoot-Full.c3d"] {
        std::fs::copy(shared.join("c3d-vicon-pig-fullbody").join(f), dir.join(f)).unwrap();
    }
    let bytes = std::fs::read(shared.join("c3d-opensim-walking2/walking2.c3d")).unwrap();
    std::fs::write(dir.join("broken.c3d"), &bytes[..3000]).unwrap();
    let trials = crate::tui::app::discover_with_skipped(std::slice::from_ref(&dir)).0;
    assert_eq!(trials.len(), 4, "the three files and the demo: {trials:?}");
    assert_eq!(
        trials.last().map(String::as_str),
        Some("demo"),
        "the demo listed last: {trials:?}"
    );
    let mut app = App::new(trials, Theme::load("dark").unwrap(), dir.join("out"));
    app.start_checks();
    wait_checks(&mut app);
    let find = |app: &App, name: &str| app.trials.iter().position(|t| t.arg.ends_with(name)).unwrap();
    let (walk, cal, broken) = (
        find(&app, "PiG_Motion-FlatFoot-Full.c3d"),
        find(&app, "PiG_Calibration-FlatFoot-Full.c3d"),
        find(&app, "broken.c3d"),
    );
    use crate::tui::app::Qa;
    assert!(matches!(&app.trials[cal].qa, Qa::Static(_)), "{:?}", app.trials[cal].qa);
    assert!(
        matches!(&app.trials[broken].qa, Qa::Error(e) if e.starts_with("cannot be read")),
        "{:?}",
        app.trials[broken].qa
    );
    // The walk: its protocol detected, the static paired, the fitted diameter said.
    match &app.trials[walk].qa {
        Qa::Warn(s) => assert!(
            s.starts_with("check") && s.contains("marker_diameter_m") && s.contains("kinetics"),
            "{s}"
        ),
        other => panic!("walk: {other:?}"),
    }
    let t = app.trials[walk].trial.clone().expect("loaded by the check");
    assert_eq!(t.protocol.as_deref(), Some("pig-fullbody"));
    assert!(t.static_markers.is_some(), "static paired");
    app.selected = cal;
    assert!(screen(&app, 100, 30).contains("◦ static"));
    app.selected = broken;
    let s = screen(&app, 100, 30);
    assert!(s.contains("✗ cannot") && s.contains("cannot be read"), "{s}");
    // Enter on the walk: moments.
    app.selected = walk;
    key(&mut app, KeyCode::Enter);
    wait(&mut app);
    let r = app
        .results()
        .cloned()
        .unwrap_or_else(|| panic!("analysed: {}", app.message.0));
    assert!(r.dynamics.is_some(), "kinetics");
    assert_eq!(
        r.subject
            .sources
            .get("marker_diameter_m")
            .map(|s| s.to_string())
            .as_deref(),
        Some("estimated:vendor_joint_centres")
    );
    app.view = View::Moments;
    let s = screen(&app, 160, 48);
    assert!(
        s.contains("Joint moments") && s.contains("hip, sagittal") && s.contains("N·m/kg"),
        "{s}"
    );
    // The subject fields: the diameter shown with its source, a mass typed in.
    let diameter = crate::tui::app::fields()
        .iter()
        .position(|f| *f == Field::Subject(crate::tui::app::SubjectField::MarkerDiameter))
        .unwrap();
    app.focus = Focus::Settings;
    app.field = diameter;
    let s = screen(&app, 160, 48);
    assert!(pane_row(&s, "marker-diameter").contains("16.0 mm (est.)"), "{s}");
    app.field = diameter - 2;
    type_into(&mut app, "700");
    assert_eq!(app.message.1, Level::Error, "700 kg is refused: {}", app.message.0);
    assert!(app.message.0.contains("mass_kg"), "{}", app.message.0);
    type_into(&mut app, "50.5");
    wait(&mut app);
    let r = app.results().cloned().unwrap();
    assert_eq!(r.subject.mass_kg, Some(50.5), "{}", app.message.0);
    assert_eq!(
        r.subject.sources.get("mass_kg").map(|s| s.to_string()).as_deref(),
        Some("tui")
    );
    assert!(pane_row(&screen(&app, 160, 48), "mass").contains("50.5 kg (tui)"));
    // w: into <capture>.toml, which the trial is read from from now on.
    key(&mut app, KeyCode::Char('w'));
    wait(&mut app);
    let manifest = dir.join("PiG_Motion-FlatFoot-Full.toml");
    assert_eq!(app.message.1, Level::Ok, "{}", app.message.0);
    let text = std::fs::read_to_string(&manifest).unwrap();
    let table: toml::Table = toml::from_str(&text).unwrap();
    assert_eq!(table["subject"]["mass_kg"].as_float(), Some(50.5), "{text}");
    assert_eq!(app.trials[walk].arg, manifest.display().to_string());
    // The broken file: Enter says it failed, in the list, the detail and the status bar.
    app.selected = broken;
    app.focus = Focus::Trials;
    key(&mut app, KeyCode::Enter);
    wait(&mut app);
    assert_eq!(app.message.1, Level::Error);
    let s = screen(&app, 160, 48);
    assert!(s.contains("✗ failed") && s.contains("The analysis failed"), "{s}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A FIFO and a symlink loop in the folder the TUI opens: listed once, the FIFO passed over
/// and said on the status line (opening it would block the discovery and blank the screen).
#[cfg(unix)]
#[test]
fn a_fifo_and_a_loop_in_the_folder_are_said_not_opened() {
    let dir = std::env::temp_dir().join(format!("gaitlab-tui-fifo-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    gaitlab::demo::write(&dir.join("walk"), &Default::default()).unwrap();
    assert!(
        std::process::Command::new("mkfifo")
            .arg(dir.join("pipe.toml"))
            .status()
            .unwrap()
            .success()
    );
    std::os::unix::fs::symlink(".", dir.join("loop")).unwrap();
    let t = std::time::Instant::now();
    let (trials, skipped) = crate::tui::app::discover_with_skipped(std::slice::from_ref(&dir));
    assert!(t.elapsed() < std::time::Duration::from_secs(20));
    assert_eq!(trials.len(), 2, "the demo and the walk, once: {trials:?}");
    assert!(
        skipped.iter().any(|s| s.contains("pipe.toml") && s.contains("regular")),
        "{skipped:?}"
    );
    let mut app = App::new(trials, Theme::load("dark").unwrap(), dir.join("out"));
    app.note_skipped(&skipped);
    assert!(
        app.message.0.contains("skipped") && app.message.0.contains("pipe.toml"),
        "{:?}",
        app.message
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_analog_only_recording_shows_its_emg_and_says_there_is_nothing_to_analyse() {
    let Some(shared) = common::shared_trials() else {
        eprintln!("skipped: ../shared/trials is absent");
        return;
    };
    let file = shared.join("c3d-sample-suite/sample_00/Cometa Systems/EMG Data Cometa.c3d");
    if !file.exists() {
        eprintln!("skipped: {} is absent", file.display());
        return;
    }
    let out = std::env::temp_dir().join(format!("gaitlab-tui-analog-{}", std::process::id()));
    let mut app = App::new(vec![file.display().to_string()], Theme::load("dark").unwrap(), out);
    app.run_selected();
    wait(&mut app);
    let r = app
        .results()
        .unwrap_or_else(|| panic!("an EMG-only view of the recording: {}", app.message.0));
    assert!(r.motion.is_none(), "nothing analysed");
    let emg = r.emg.as_ref().expect("EMG");
    // Six EMG channels (µV) of the 24; the accelerometers (g) are not EMG.
    assert_eq!(
        emg.traces.len(),
        6,
        "{:?}",
        emg.traces.iter().map(|t| &t.name).collect::<Vec<_>>()
    );
    assert!(app.message.0.contains("no markers to analyse"), "{}", app.message.0);
    app.view = View::Emg;
    let s = screen(&app, 120, 40);
    assert!(s.contains("R.ADDUCTORS"), "{s}");
}

/// A capture no shipped protocol fits (subject01 renamed `Right_…`/`Left_…`): the TUI, like
/// the CLI, analyses it on a protocol generated from the static beside it, and says so.
#[test]
fn the_tui_analyses_a_capture_on_a_generated_protocol() {
    let dir = std::env::temp_dir().join(format!("gaitlab-tui-renamed-{}", std::process::id()));
    let Some(walk) = common::renamed_subject01(&dir) else {
        eprintln!("skipped: ../shared/trials is absent");
        return;
    };
    let out = dir.join("out");
    let mut app = App::new(vec![walk.display().to_string()], Theme::load("dark").unwrap(), out);
    app.run_selected();
    wait(&mut app);
    let r = app.results().unwrap_or_else(|| panic!("analysed: {}", app.message.0));
    assert_eq!(r.protocol.as_ref().map(|p| p.file.name.as_str()), Some("generated"));
    assert!(r.dynamics.is_some(), "kinetics");
    let t = app.entry().trial.clone().expect("the trial");
    assert!(
        t.warnings
            .iter()
            .any(|w| w.contains("generated from the static trial's marker names")),
        "{:#?}",
        t.warnings
    );
    // P keeps it beside the capture, a protocol that loads; a second P does not overwrite.
    key(&mut app, KeyCode::Char('P'));
    let kept = walk.with_file_name(format!("{}.protocol.toml", walk.file_stem().unwrap().to_string_lossy()));
    assert!(kept.is_file(), "{}: {}", kept.display(), app.message.0);
    assert!(app.message.0.contains("wrote"), "{}", app.message.0);
    let tables = gaitlab::model::ModelTables::process().unwrap();
    gaitlab::protocol::Protocol::load(kept.to_str().unwrap(), &tables).unwrap();
    key(&mut app, KeyCode::Char('P'));
    assert!(app.message.0.contains("not overwritten"), "{}", app.message.0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The four-marker cluster capture of the sample suite (no anatomical markers, no static):
/// the TUI, like the CLI, detects the cluster-functional protocol, finds the joint centres
/// from the walk and reaches the kinetics; its warnings say how each centre was found.
#[test]
fn the_tui_analyses_a_cluster_capture_on_functional_joint_centres() {
    let Some(walk) = eb015() else { return };
    let (app, out) = analysed(&walk, "eb015");
    let r = app.results().unwrap_or_else(|| panic!("analysed: {}", app.message.0));
    assert_eq!(
        r.protocol.as_ref().map(|p| p.file.name.as_str()),
        Some("cluster-functional")
    );
    assert!(r.dynamics.is_some(), "kinetics");
    assert!(
        r.warnings
            .iter()
            .any(|w| w.message.contains("R_HJC: centre of rotation (SCoRE)")),
        "{:#?}",
        r.warnings
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// Issue 29: at 80×24 and 70×20 every view's tab is reachable and named (the bar scrolls with
/// the selection), the status line says where the help is, and z gives the chart the width.
#[test]
fn every_tab_is_reachable_and_named_on_a_small_terminal() {
    let mut app = app_with_demo();
    for (w, h) in [(80u16, 24u16), (70, 20)] {
        for v in View::ALL {
            app.view = v;
            let s = screen(&app, w, h);
            let bar = s.lines().next().unwrap();
            assert!(
                bar.contains(v.title()) || bar.contains(v.short_title()),
                "{w}×{h}: tab of {v:?} not on the bar: '{bar}'"
            );
            let status = s.lines().last().unwrap();
            assert!(status.contains("? help"), "{w}×{h}: status line '{status}'");
        }
        // The first and last views: the bar says more lie beyond.
        app.view = View::ALL[0];
        let first = screen(&app, w, h);
        app.view = *View::ALL.last().unwrap();
        let last = screen(&app, w, h);
        assert!(
            first.lines().next().unwrap().contains('›') || !last.lines().next().unwrap().contains('‹'),
            "{w}×{h}: scroll marks\n{first}\n{last}"
        );
    }
    app.view = View::Angles;
    let s = screen(&app, 80, 24);
    assert!(s.contains("Trials"));
    // Setting values whole in the narrow pane (the labels give way).
    for v in ["thelen2003", "gait2392", "volume"] {
        assert!(s.contains(v), "80×24: setting value '{v}' cut\n{s}");
    }
    // Two of them: the strength and what SINMF squares.
    assert!(s.matches("volume").count() >= 2, "80×24: sinmf-forces value cut\n{s}");
    key(&mut app, KeyCode::Char('z'));
    let zoomed = screen(&app, 80, 24);
    assert!(
        !zoomed.contains("Trials") && !zoomed.contains("Settings"),
        "zoom hides the panes\n{zoomed}"
    );
    key(&mut app, KeyCode::Char('z'));
    assert!(screen(&app, 80, 24).contains("Trials"));
}

/// The help overlay scrolls: at 70×20 its last key is reachable, and no line is cut.
#[test]
fn the_help_scrolls_to_its_last_key_at_70x20() {
    let mut app = app_with_demo();
    key(&mut app, KeyCode::Char('?'));
    assert!(app.help);
    let last = super::keys::BINDINGS.last().unwrap().0;
    let mut seen = false;
    for _ in 0..super::keys::BINDINGS.len() {
        let s = screen(&app, 70, 20);
        if s.lines().any(|l| l.contains(&format!("│{last} "))) {
            seen = true;
            break;
        }
        key(&mut app, KeyCode::Down);
    }
    assert!(seen, "the last key '{last}' was never shown");
    key(&mut app, KeyCode::Esc);
    assert!(!app.help);
}

/// Names that share a prefix stay apart when cut; the status line never keeps another
/// trial's message after the selection moves.
#[test]
fn trial_names_are_cut_in_the_middle_and_the_status_follows_the_selection() {
    use super::ui::middle_ellipsis;
    let (a, b) = ("c3d-vicon-pig-fullbody", "c3d-vicon-pig-fullbody-lower");
    assert_ne!(middle_ellipsis(a, 14), middle_ellipsis(b, 14));
    assert_eq!(middle_ellipsis(a, 14).chars().count(), 14);
    assert_eq!(middle_ellipsis("short", 14), "short");
    let out = std::env::temp_dir().join(format!("gaitlab-tui-status-{}", std::process::id()));
    let mut app = App::new(vec!["demo".into(), "demo".into()], Theme::load("dark").unwrap(), out);
    app.run_selected();
    wait(&mut app);
    assert!(app.message.0.contains("analysed in"), "{}", app.message.0);
    app.focus = super::app::Focus::Trials;
    key(&mut app, KeyCode::Down);
    assert_eq!(app.selected, 1);
    assert!(!app.message.0.contains("analysed in"), "{}", app.message.0);
    assert!(app.message.0.starts_with(&app.entry().label), "{}", app.message.0);
}

/// The whole cycle's cost variable and cone form are settings-pane fields as they are flags,
/// and a whole-cycle pass that clarabel fails (walking2, excitation cost: pass 2) keeps the
/// last solved pass: the SO status view and the warnings view say so, as the CLI does.
#[test]
fn the_tui_keeps_the_last_solved_pass_and_says_so() {
    let Some(shared) = common::shared_trials() else {
        eprintln!("skipped: ../shared/trials is absent");
        return;
    };
    let (mut app, out) = analysed(&shared.join("c3d-opensim-walking2/walking2.c3d"), "failed-pass");
    assert!(app.results().is_some(), "{}", app.message.0);
    app.focus = Focus::Settings;
    app.field = fi("optimization.cubic_cone");
    assert!(pane_row(&screen(&app, 160, 48), "cubic-cone").contains("power"));
    app.field = fi("optimization.cost_variable");
    assert!(pane_row(&screen(&app, 160, 48), "cost-variable").contains("activation"));
    key(&mut app, KeyCode::Right);
    wait(&mut app);
    app.field = fi("optimization.solve");
    key(&mut app, KeyCode::Right);
    wait(&mut app);
    let r = app.results().unwrap();
    let so = &r.optimization[0];
    assert_eq!(so.settings.cost_variable, gaitlab::settings::CostVariable::Excitation);
    let c = so
        .cycle
        .as_ref()
        .expect("solved over the whole cycle, not frame by frame");
    let Some(failed) = c.failed_pass else {
        eprintln!("this clarabel solved every pass of walking2: nothing to show");
        return;
    };
    let said = format!("pass {} {failed}", c.passes);
    app.view = View::SoStatus;
    let s = screen(&app, 160, 48);
    assert!(s.contains(&said) && s.contains("kept"), "{s}");
    app.view = View::Warnings;
    let s = screen(&app, 160, 48);
    assert!(s.contains("that last solved pass is"), "{s}");
    let _ = std::fs::remove_dir_all(&out);
}

/// The warnings view lists every warning of the analysis, whole (wrapped), and scrolls.
#[test]
fn the_warnings_view_shows_every_warning_wrapped() {
    let Some(walk) = eb015() else { return };
    let (mut app, out) = analysed(&walk, "warn");
    let n = app.results().unwrap().warnings.len();
    assert!(n > 5, "{n}");
    app.view = View::Warnings;
    let s = screen(&app, 100, 30);
    assert!(s.contains(&format!("{n} warning(s) of this analysis")), "{s}");
    assert!(s.contains("R_HJC: centre of rotation"), "{s}");
    app.focus = super::app::Focus::Plot;
    for _ in 0..5 {
        key(&mut app, KeyCode::Down);
    }
    let scrolled = screen(&app, 100, 30);
    assert_ne!(s, scrolled, "the view scrolls");
    let _ = std::fs::remove_dir_all(&out);
}

/// The help is grouped by what the keys act on and searchable: `/` then text lists the
/// matching keys only.
#[test]
fn the_help_is_grouped_and_searchable() {
    let mut app = app_with_demo();
    key(&mut app, KeyCode::Char('?'));
    let s = screen(&app, 100, 40);
    for g in super::keys::GROUPS {
        assert!(s.contains(g), "heading {g}\n{s}");
    }
    key(&mut app, KeyCode::Char('/'));
    for c in "export".chars() {
        key(&mut app, KeyCode::Char(c));
    }
    key(&mut app, KeyCode::Enter);
    let s = screen(&app, 100, 40);
    assert!(s.contains("export the current view as SVG"), "{s}");
    assert!(!s.contains("next colour theme"), "only the matches\n{s}");
    assert!(app.help, "Enter keeps the help open");
    key(&mut app, KeyCode::Esc);
    assert!(!app.help);
}

/// The joint charts overlay the two models and the vendor, and m / g / v hide each.
#[test]
fn the_joint_charts_overlay_both_models_and_the_vendor_and_keys_toggle_each() {
    let Some(shared) = common::shared_trials() else {
        eprintln!("skipped: ../shared/trials is absent");
        return;
    };
    let (mut app, out) = analysed(
        &shared.join("c3d-vicon-pig-fullbody/PiG_Motion-FlatFoot-Full.c3d"),
        "models",
    );
    assert!(app.results().is_some_and(|r| r.segments.is_some()), "{:?}", app.message);
    app.view = View::Angles;
    let labels = |app: &App| -> Vec<String> {
        let fig = app.figure(usize::MAX).unwrap();
        fig.panels
            .iter()
            .flat_map(|p| p.series.iter().map(|s| s.label.clone()))
            .collect()
    };
    let fig = app.figure(usize::MAX).unwrap();
    assert!(
        fig.panels.iter().any(|p| p.title.starts_with("knee adduction")),
        "the knee's frontal angle, from the segments"
    );
    let all = labels(&app);
    for want in ["right", "right, segments", "right, vendor"] {
        assert!(all.iter().any(|l| l == want), "{want}: {all:?}");
    }
    // The left leg on its own cycle, as the multibody model's beside it.
    assert!(all.iter().any(|l| l == "left (own cycle), segments"), "{all:?}");
    key(&mut app, KeyCode::Char('g'));
    assert!(!labels(&app).iter().any(|l| l.ends_with(", segments")));
    assert!(app.message.0.contains("independent segments") && app.message.0.contains("hidden"));
    key(&mut app, KeyCode::Char('v'));
    key(&mut app, KeyCode::Char('m'));
    assert!(labels(&app).is_empty(), "all three hidden");
    key(&mut app, KeyCode::Char('g'));
    app.view = View::Moments;
    let l = labels(&app);
    assert!(!l.is_empty() && l.iter().all(|x| x.ends_with(", segments")), "{l:?}");
    // The chart draws the segments' legend.
    assert!(screen(&app, 160, 48).contains("segments"));
    let _ = std::fs::remove_dir_all(&out);
}
