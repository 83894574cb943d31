//! The terminal workstation (ratatui + crossterm): a thin shell over [`crate::pipeline`].
//! [`app`] holds state and behaviour, [`ui`] draws it, [`keys`] binds keys, [`theme`] loads
//! colours. The terminal is restored on quit, on error and on panic (ratatui's hook).

pub mod app;
pub mod keys;
pub mod theme;
pub mod ui;

use crossterm::event::{self, Event, KeyEventKind};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Open the TUI on trials found under `paths` (plus the embedded demo). Returns the exit code.
pub fn run(paths: Vec<PathBuf>, theme: &str, out_dir: PathBuf) -> i32 {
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
    let mut app = app::App::new(app::discover(&paths), theme, out_dir);
    app.started = t0;
    app.start_checks();
    let mut terminal = ratatui::init();
    let result = event_loop(&mut terminal, &mut app);
    ratatui::restore();
    if let (Some(ms), Some(_)) = (app.first_frame_ms, std::env::var_os("GAITLAB_TIMING")) {
        eprintln!("gaitlab: first frame drawn {ms:.0} ms after start");
    }
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("gaitlab: terminal error: {e}");
            1
        }
    }
}

fn event_loop(terminal: &mut ratatui::DefaultTerminal, app: &mut app::App) -> std::io::Result<()> {
    // Analyse the demo straight away: the first screen shows results.
    app.run_selected();
    loop {
        app.poll();
        terminal.draw(|f| ui::draw(f, app))?;
        if app.first_frame_ms.is_none() {
            app.first_frame_ms = Some(app.started.elapsed().as_secs_f64() * 1e3);
        }
        if event::poll(Duration::from_millis(50))?
            && let Event::Key(k) = event::read()?
            && k.kind == KeyEventKind::Press
        {
            app.key(k);
        }
        if app.quit {
            return Ok(());
        }
    }
}
