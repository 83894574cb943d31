//! The terminal workstation (ratatui + crossterm): a thin shell over [`gaitlab::pipeline`].
//! [`app`] holds state and behaviour, [`jobs`] runs the slow work in the background and
//! carries every event on one channel, [`view`] names the chart views, [`ui`] draws,
//! [`keys`] binds keys, [`theme`] loads colours. The terminal is restored on quit, on error
//! and on a panic of the UI thread; a panic inside a job is caught and shown as an error.

pub mod app;
pub mod jobs;
pub mod keys;
pub mod subject;
#[cfg(test)]
mod tests;
pub mod theme;
pub mod ui;
pub mod view;

use crossterm::event::{self, KeyEventKind};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// How often the screen is redrawn while a job runs.
const TICK: Duration = Duration::from_millis(100);

/// Open the TUI on trials found under `paths` and the embedded demo: listed last, when the
/// user pointed at captures; first and analysed at once with `demo_first` (`gaitlab` alone).
/// Returns the exit code.
pub fn run(
    paths: Vec<PathBuf>,
    theme: &str,
    out_dir: PathBuf,
    normative: Option<gaitlab::normative::Normative>,
    demo_first: bool,
) -> i32 {
    if !std::io::stdout().is_terminal() || !std::io::stdin().is_terminal() {
        eprintln!(
            "gaitlab: the TUI needs a terminal (stdin and stdout are not a TTY). For a batch run use e.g. `gaitlab run demo --out results`; `gaitlab --help` lists the commands."
        );
        return 2;
    }
    let theme = match theme::Theme::load(theme) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("gaitlab: {e}");
            return 2;
        }
    };
    let t0 = Instant::now();
    let (mut trials, skipped) = app::discover_with_skipped(&paths);
    if demo_first && let Some(demo) = trials.pop() {
        trials.insert(0, demo);
    }
    let mut app = app::App::new(trials, theme, out_dir);
    app.note_skipped(&skipped);
    app.normative = normative.map(std::sync::Arc::new);
    app.started = t0;
    app.start_checks();
    let mut terminal = ratatui::init();
    // ratatui's hook restores the terminal on any panic; a job's panic is caught and shown,
    // so only the UI thread's panics may restore it (and print the message).
    let restore_and_report = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !jobs::on_job_thread() {
            restore_and_report(info);
        }
    }));
    spawn_input(app.sender());
    spawn_signals(app.sender());
    let result = event_loop(&mut terminal, &mut app);
    ratatui::restore();
    if let (Some(ms), Some(_)) = (app.first_frame_ms, std::env::var_os("GAITLAB_TIMING")) {
        eprintln!("gaitlab: first frame drawn {ms:.0} ms after start");
    }
    if let Some(n) = app.signal {
        eprintln!("gaitlab: {} received: the terminal was restored", signal_name(n));
        // The shell's convention for a process ended by a signal.
        return 128 + n;
    }
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("gaitlab: terminal error: {e}");
            1
        }
    }
}

/// Keys from the terminal onto the event channel (a thread of its own: reading blocks).
fn spawn_input(tx: std::sync::mpsc::Sender<jobs::Event>) {
    std::thread::spawn(move || {
        loop {
            match event::read() {
                Ok(event::Event::Key(k)) if k.kind == KeyEventKind::Press => {
                    if tx.send(jobs::Event::Key(k)).is_err() {
                        return;
                    }
                }
                // A resize (or anything else) only needs a redraw.
                Ok(_) => {
                    if tx.send(jobs::Event::Tick).is_err() {
                        return;
                    }
                }
                Err(_) => return,
            }
        }
    });
}

/// Signals that end the TUI: each becomes an event, so the loop quits and the terminal is
/// restored. Should the loop not answer (a draw blocked on a dead terminal), the terminal is
/// restored from here and the process ends after [`SIGNAL_GRACE`].
fn spawn_signals(tx: std::sync::mpsc::Sender<jobs::Event>) {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGQUIT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGTERM, SIGHUP, SIGINT, SIGQUIT]) else {
        return;
    };
    std::thread::spawn(move || {
        if let Some(n) = signals.forever().next() {
            let _ = tx.send(jobs::Event::Signal(n));
            std::thread::sleep(SIGNAL_GRACE);
            ratatui::restore();
            std::process::exit(128 + n);
        }
    });
}

/// How long the event loop has to quit on a signal before the signal thread ends the process.
const SIGNAL_GRACE: Duration = Duration::from_secs(3);

fn signal_name(n: i32) -> &'static str {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGQUIT, SIGTERM};
    match n {
        SIGTERM => "SIGTERM",
        SIGHUP => "SIGHUP",
        SIGINT => "SIGINT",
        SIGQUIT => "SIGQUIT",
        _ => "a signal",
    }
}

/// Draw, then wait for the next event (keys, job progress and results, ticks while busy).
fn event_loop(terminal: &mut ratatui::DefaultTerminal, app: &mut app::App) -> std::io::Result<()> {
    // The demo, selected first, is analysed straight away (the first screen shows results);
    // a capture, nothing runs until the user picks one (the first may be a static trial).
    if app.trials.len() == 1 || app.entry().arg == "demo" {
        app.run_selected();
    }
    loop {
        terminal.draw(|f| ui::draw(f, app))?;
        if app.first_frame_ms.is_none() {
            app.first_frame_ms = Some(app.started.elapsed().as_secs_f64() * 1e3);
        }
        let Some(ev) = app.wait_event(TICK) else {
            return Ok(());
        };
        app.handle(ev);
        // Handle what else has arrived before drawing again.
        app.poll();
        if app.quit {
            return Ok(());
        }
    }
}
