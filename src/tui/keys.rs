//! Every key binding, in one table: the event loop maps keys to [`Action`]s through it and
//! the help overlay lists it.

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

/// What a key asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    Quit,
    Help,
    FocusNext,
    FocusPrev,
    Up,
    Down,
    Left,
    Right,
    Enter,
    Escape,
    NextTab,
    PrevTab,
    Tab(usize),
    NextPage,
    PrevPage,
    Run,
    Cancel,
    ExportView,
    ExportAll,
    Theme,
    Side,
    /// Session view: include / leave out the selected trial.
    Toggle,
    /// Write the subject values typed in the TUI into the trial's manifest.
    WriteSubject,
    /// Hide / show the trial and settings panes (the chart takes the whole width).
    Zoom,
    /// Keep the protocol generated for the selected capture beside it.
    KeepProtocol,
    /// Show / hide one model's curves in the joint charts.
    ShowModel(Model),
}

/// The models a joint chart overlays.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Model {
    /// The thesis' multibody model.
    Multibody,
    /// Plug-in Gait's independent segments.
    Segments,
    /// The vendor's own outputs stored in the capture.
    Vendor,
}

/// (keys shown in the help, description, action).
pub const BINDINGS: &[(&str, &str, Action)] = &[
    ("q, Ctrl-C", "quit (cancels a running analysis)", Action::Quit),
    (
        "?",
        "show / hide this help (↑ ↓ PgUp PgDn scroll it, / searches it)",
        Action::Help,
    ),
    ("z", "zoom: hide / show the trial and settings panes", Action::Zoom),
    (
        "Tab, Shift-Tab",
        "focus the next / previous pane (trials, settings, plot)",
        Action::FocusNext,
    ),
    (
        "↑ ↓ or k j",
        "move in the focused pane (trial, setting, marker or muscle)",
        Action::Up,
    ),
    (
        "← → or h l",
        "settings: change a choice; plot: previous / next marker or muscle; trials: previous / next view",
        Action::Left,
    ),
    (
        "Enter",
        "trials: analyse; settings: edit or toggle; edit: commit",
        Action::Enter,
    ),
    ("Esc", "close help, abandon an edit", Action::Escape),
    ("1 … 9, 0", "show view 1 … 10", Action::Tab(0)),
    ("] [", "next / previous view", Action::NextTab),
    ("PgDn PgUp", "next / previous page of charts", Action::NextPage),
    ("r", "run (or re-run) the selected trial", Action::Run),
    ("c", "cancel the running analysis", Action::Cancel),
    ("e", "export the current view as SVG", Action::ExportView),
    (
        "E",
        "export everything: CSV, SVG figures, SAGA, OpenSim tables and inputs, C3D with the results",
        Action::ExportAll,
    ),
    (
        "w",
        "write the subject values typed in the settings pane into the trial's manifest (a bare capture gets <capture>.toml); in the session view: write the session report (HTML, with GPS/MAP) into <out>/session/",
        Action::WriteSubject,
    ),
    (
        "P",
        "keep the protocol generated for this capture (no shipped one fitted) beside it, as <capture>.protocol.toml",
        Action::KeepProtocol,
    ),
    (
        "m",
        "joint charts: show / hide the multibody model (the thesis')",
        Action::ShowModel(Model::Multibody),
    ),
    (
        "g",
        "joint charts: show / hide the independent segments (Plug-in Gait)",
        Action::ShowModel(Model::Segments),
    ),
    (
        "v",
        "joint charts: show / hide the vendor's own outputs",
        Action::ShowModel(Model::Vendor),
    ),
    ("t", "next colour theme", Action::Theme),
    (
        "s",
        "muscle views: the same muscle of the other leg (both legs)",
        Action::Side,
    ),
    (
        "Space",
        "session view: include / leave out the selected trial; r analyses every included trial; ← → in the plot: the variable",
        Action::Toggle,
    ),
];

/// The help's headings, in order.
pub const GROUPS: [&str; 5] = [
    "Everywhere",
    "Panes (trials, settings, plot)",
    "Views and charts",
    "Analysis and export",
    "Session view",
];

/// The heading a binding is listed under in the help: what it acts on (one of [`GROUPS`]).
pub fn group(a: Action) -> &'static str {
    match a {
        Action::Quit | Action::Help | Action::Zoom | Action::Theme | Action::Escape => "Everywhere",
        Action::FocusNext
        | Action::FocusPrev
        | Action::Up
        | Action::Down
        | Action::Left
        | Action::Right
        | Action::Enter => "Panes (trials, settings, plot)",
        Action::Tab(_)
        | Action::NextTab
        | Action::PrevTab
        | Action::NextPage
        | Action::PrevPage
        | Action::Side
        | Action::ShowModel(_) => "Views and charts",
        Action::Run
        | Action::Cancel
        | Action::ExportView
        | Action::ExportAll
        | Action::WriteSubject
        | Action::KeepProtocol => "Analysis and export",
        Action::Toggle => "Session view",
    }
}

/// Map a key press to an action (None: not bound; text edits take keys before this).
pub fn action(k: &KeyEvent) -> Option<Action> {
    if k.modifiers.contains(KeyModifiers::CONTROL) && k.code == KeyCode::Char('c') {
        return Some(Action::Quit);
    }
    Some(match k.code {
        KeyCode::Char('q') => Action::Quit,
        KeyCode::Char('?') => Action::Help,
        KeyCode::Tab => Action::FocusNext,
        KeyCode::BackTab => Action::FocusPrev,
        KeyCode::Up | KeyCode::Char('k') => Action::Up,
        KeyCode::Down | KeyCode::Char('j') => Action::Down,
        KeyCode::Left | KeyCode::Char('h') => Action::Left,
        KeyCode::Right | KeyCode::Char('l') => Action::Right,
        KeyCode::Enter => Action::Enter,
        KeyCode::Esc => Action::Escape,
        KeyCode::Char(']') => Action::NextTab,
        KeyCode::Char('[') => Action::PrevTab,
        KeyCode::Char(d @ '0'..='9') => Action::Tab(if d == '0' { 9 } else { d as usize - '1' as usize }),
        KeyCode::PageDown => Action::NextPage,
        KeyCode::PageUp => Action::PrevPage,
        KeyCode::Char('r') => Action::Run,
        KeyCode::Char('c') => Action::Cancel,
        KeyCode::Char('e') => Action::ExportView,
        KeyCode::Char('E') => Action::ExportAll,
        KeyCode::Char('t') => Action::Theme,
        KeyCode::Char('w') => Action::WriteSubject,
        KeyCode::Char('s') => Action::Side,
        KeyCode::Char(' ') => Action::Toggle,
        KeyCode::Char('z') => Action::Zoom,
        KeyCode::Char('P') => Action::KeepProtocol,
        KeyCode::Char('m') => Action::ShowModel(Model::Multibody),
        KeyCode::Char('g') => Action::ShowModel(Model::Segments),
        KeyCode::Char('v') => Action::ShowModel(Model::Vendor),
        _ => return None,
    })
}
