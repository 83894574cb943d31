//! Drawing: view tabs, the trial list and settings pane, charts of the current view, the
//! status bar and the help overlay. Reads the [`App`]; never changes its logic state.

use super::app::{App, Focus, Level, Qa, View, field_value, fields};
use super::keys::BINDINGS;
use super::theme::Theme;
use gaitlab::plot::Panel;
use ratatui::Frame;
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::{Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{
    Axis, Block, Borders, Chart, Clear, Dataset, GraphType, List, ListItem, ListState, Paragraph, Wrap,
};

/// Draw the whole screen.
pub fn draw(f: &mut Frame, app: &App) {
    let th = &app.theme;
    let area = f.area();
    f.render_widget(Block::default().style(th.base()), area);
    let rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints([Constraint::Length(1), Constraint::Min(5), Constraint::Length(1)])
        .split(area);
    draw_tabs(f, app, rows[0]);
    if app.zoom {
        draw_plot(f, app, rows[1]);
        draw_status(f, app, rows[2]);
        if app.help {
            draw_help(f, app, area);
        }
        return;
    }
    let left_w = if area.width >= 120 { 34 } else { 26 };
    let cols = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([Constraint::Length(left_w), Constraint::Min(20)])
        .split(rows[1]);
    let left = Layout::default()
        .direction(Direction::Vertical)
        // The trial list as long as it needs up to two fifths of the height (at least 4
        // rows); the settings pane takes the rest and scrolls.
        .constraints([
            Constraint::Length((app.trials.len() as u16 + 2).clamp(4, (cols[0].height * 2 / 5).max(4))),
            Constraint::Min(4),
        ])
        .split(cols[0]);
    draw_trials(f, app, left[0]);
    draw_settings(f, app, left[1]);
    draw_plot(f, app, cols[1]);
    draw_status(f, app, rows[2]);
    if app.help {
        draw_help(f, app, area);
    }
}

fn border(th: &Theme, title: &str, focused: bool) -> Block<'static> {
    Block::default()
        .borders(Borders::ALL)
        .border_style(Style::default().fg(if focused { th.accent } else { th.muted }))
        .title(Span::styled(
            format!(" {title} "),
            Style::default()
                .fg(if focused { th.accent } else { th.foreground })
                .add_modifier(Modifier::BOLD),
        ))
}

/// The view tabs: full names when they all fit, else short ones; when even those do not fit,
/// a window of tabs that keeps the selected one in sight, with ‹ › saying more lie beyond.
fn draw_tabs(f: &mut Frame, app: &App, area: Rect) {
    let th = &app.theme;
    let name = |i: usize, short: bool| {
        let v = View::ALL[i];
        let n = if short { v.short_title() } else { v.title() };
        // Keys 1…9, 0 reach the first ten views; the others only [ ].
        if i < 10 {
            format!("{} {n}", (i + 1) % 10)
        } else {
            n.to_string()
        }
    };
    let width = area.width as usize;
    let total = |short: bool| {
        (0..View::ALL.len())
            .map(|i| name(i, short).chars().count() + 1)
            .sum::<usize>()
    };
    let short = total(false) > width;
    let names: Vec<String> = (0..View::ALL.len()).map(|i| name(i, short)).collect();
    let selected = app.view.index();
    // The widest window [start, end) round the selection that fits with its arrows.
    let fits = |a: usize, b: usize| {
        let arrows = usize::from(a > 0) * 2 + usize::from(b < names.len()) * 2;
        names[a..b].iter().map(|n| n.chars().count() + 1).sum::<usize>() + arrows <= width
    };
    let (mut start, mut end) = (selected, selected + 1);
    loop {
        let grew_right = end < names.len() && fits(start, end + 1);
        if grew_right {
            end += 1;
        }
        let grew_left = start > 0 && fits(start - 1, end);
        if grew_left {
            start -= 1;
        }
        if !grew_right && !grew_left {
            break;
        }
    }
    let mut spans = Vec::new();
    if start > 0 {
        spans.push(Span::styled("‹ ", Style::default().fg(th.accent)));
    }
    for (i, n) in names.iter().enumerate().take(end).skip(start) {
        let style = if i == selected {
            th.selected()
        } else {
            Style::default().fg(th.muted)
        };
        spans.push(Span::styled(n.clone(), style));
        if i + 1 < end {
            spans.push(Span::styled("│", Style::default().fg(th.muted)));
        }
    }
    if end < names.len() {
        spans.push(Span::styled(" ›", Style::default().fg(th.accent)));
    }
    f.render_widget(Paragraph::new(Line::from(spans)).style(th.base()), area);
}

/// `text` cut to `width` characters in the middle (`c3d-vic…fullbody`), so that names that
/// share a prefix stay apart.
pub fn middle_ellipsis(text: &str, width: usize) -> String {
    let n = text.chars().count();
    if n <= width || width < 5 {
        return text.to_string();
    }
    let keep = width - 1;
    let head = keep.div_ceil(2);
    let tail = keep - head;
    let chars: Vec<char> = text.chars().collect();
    let mut s: String = chars[..head].iter().collect();
    s.push('…');
    s.extend(&chars[n - tail..]);
    s
}

fn draw_trials(f: &mut Frame, app: &App, area: Rect) {
    let th = &app.theme;
    let items: Vec<ListItem> = app
        .trials
        .iter()
        .map(|t| {
            // The mark and the QA word (good, check, bad); "bad" is red, not analysable too.
            let (mark, word, color) = match &t.qa {
                // An analysis that failed shows so, whatever the check said.
                _ if t.failed.is_some() => ("✗", "failed", th.error),
                Qa::Static(_) => ("◦", "static", th.muted),
                Qa::Pending => ("…", "", th.muted),
                Qa::Ok(_) => ("✓", "good  ", th.ok),
                Qa::Warn(s) if s.starts_with("bad") => ("✗", "bad   ", th.error),
                Qa::Warn(_) => ("!", "check ", th.warning),
                Qa::Error(_) => ("✗", "cannot", th.error),
            };
            let room = (area.width as usize).saturating_sub(4 + mark.chars().count() + word.chars().count());
            ListItem::new(Line::from(vec![
                Span::styled(format!("{mark} {word} "), Style::default().fg(color)),
                Span::raw(middle_ellipsis(&t.label, room)),
            ]))
        })
        .collect();
    let mut state = ListState::default().with_selected(Some(app.selected));
    // Where the selection is, and that more lie above or below when the list scrolls.
    let visible = area.height.saturating_sub(2) as usize;
    let title = if app.trials.len() > visible {
        format!("Trials {}/{} ↕", app.selected + 1, app.trials.len())
    } else {
        format!("Trials {}/{}", app.selected + 1, app.trials.len())
    };
    let list = List::new(items)
        .block(border(th, &title, app.focus == Focus::Trials))
        .highlight_style(th.selected());
    f.render_stateful_widget(list, area, &mut state);
}

fn draw_settings(f: &mut Frame, app: &App, area: Rect) {
    let th = &app.theme;
    let e = app.entry();
    let focused = app.focus == Focus::Settings;
    let width = fields().iter().map(|f| f.label().chars().count()).max().unwrap_or(0) + 1;
    // The pane scrolls to keep the selected field in sight (the subject fields come last).
    let visible = area.height.saturating_sub(2).max(1) as usize;
    let skip = app.field.saturating_sub(visible - 1);
    let lines: Vec<Line> = fields()
        .iter()
        .enumerate()
        .skip(skip)
        .map(|(i, fl)| {
            let sel = focused && i == app.field;
            let value = match (&app.edit, sel) {
                (Some(buf), true) => format!("{buf}▏"),
                _ => field_value(e, *fl),
            };
            let style = if sel { th.selected() } else { th.base() };
            let arrows = if sel && fl.is_choice() { "◂▸" } else { "" };
            // The value whole when the pane is narrow: the label gives way (cut in the
            // middle), down to 8 characters; the value is cut only below that.
            let inner = area.width.saturating_sub(2) as usize;
            let value_w = value.chars().count() + arrows.chars().count();
            let label_w = width.min(inner.saturating_sub(value_w + 1)).max(8.min(width));
            let label = middle_ellipsis(fl.label(), label_w.saturating_sub(1));
            let value = middle_ellipsis(&value, inner.saturating_sub(label_w + arrows.chars().count()));
            Line::from(vec![
                Span::styled(format!("{label:<label_w$}"), style),
                Span::styled(
                    format!("{value}{arrows}"),
                    if sel { style } else { Style::default().fg(th.accent) },
                ),
            ])
        })
        .collect();
    f.render_widget(
        Paragraph::new(lines)
            .block(border(th, "Settings", focused))
            .style(th.base()),
        area,
    );
}

/// The session view: every trial of the list with its inclusion, QA status and cycles, and
/// the chosen variable's mean ± SD over the included trials' cycles.
fn draw_session(f: &mut Frame, app: &App, area: Rect) {
    let th = &app.theme;
    let block = border(th, app.view.title(), app.focus == Focus::Plot);
    let inner = block.inner(area);
    f.render_widget(block, area);
    let split = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([
            Constraint::Length(if inner.width >= 110 { 38 } else { 26 }),
            Constraint::Min(20),
        ])
        .split(inner);
    let items: Vec<ListItem> = app
        .trials
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let mark = if app.session_in[i] { "[x] " } else { "[ ] " };
            let (qa, color) = match &e.qa {
                Qa::Ok(_) => ("ok  ", th.ok),
                Qa::Warn(_) => ("warn", th.warning),
                Qa::Error(_) => ("err ", th.error),
                Qa::Static(_) => ("stat", th.muted),
                Qa::Pending => ("…   ", th.muted),
            };
            let cycles = match &app.session_cycles[i] {
                Some(runs) => {
                    let n = |s: gaitlab::trial::Side| {
                        runs.iter().filter(|c| c.cycle.foot == s && c.error.is_none()).count()
                    };
                    format!("R{} L{}", n(gaitlab::trial::Side::Right), n(gaitlab::trial::Side::Left))
                }
                None => "–".into(),
            };
            ListItem::new(Line::from(vec![
                Span::raw(mark),
                Span::styled(format!("{qa} "), Style::default().fg(color)),
                Span::styled(format!("{cycles:<6} "), Style::default().fg(th.muted)),
                Span::raw(e.label.clone()),
            ]))
        })
        .collect();
    side_list(f, th, items, app.selected, split[0]);
    let gps = app.session_gps();
    let parts = Layout::default()
        .direction(Direction::Vertical)
        .constraints([
            Constraint::Length(1),
            Constraint::Min(4),
            Constraint::Length(1),
            Constraint::Length(1),
        ])
        .split(split[1]);
    f.render_widget(
        Paragraph::new(Span::styled(gps_line(gps.as_ref()), Style::default().fg(th.foreground))),
        parts[2],
    );
    if app.session_shows_map() {
        draw_map(f, app, gps.as_ref(), parts[0], parts[1]);
        f.render_widget(
            Paragraph::new(Span::styled(
                "← →: variable · w: write the session report (HTML) · r: analyse the included",
                Style::default().fg(th.muted),
            )),
            parts[3],
        );
        return;
    }
    let fig = app.session_figure();
    f.render_widget(
        Paragraph::new(Span::styled(
            fig.title.clone(),
            Style::default().fg(th.foreground).add_modifier(Modifier::BOLD),
        )),
        parts[0],
    );
    match fig.panels.first() {
        Some(p) => draw_chart(f, th, p, parts[1]),
        None => f.render_widget(
            Paragraph::new(fig.note.clone().unwrap_or_default())
                .wrap(Wrap { trim: true })
                .style(Style::default().fg(th.warning)),
            parts[1],
        ),
    }
    let hint = match &app.normative {
        Some(n) => format!(
            "Space: include/leave out · r: analyse · ← →: variable, MAP · w: report · grey: {}",
            n.source
                .file_name()
                .map_or(String::new(), |f| f.to_string_lossy().to_string())
        ),
        None => {
            "Space: include/leave out · r: analyse · ← →: variable · w: report · --normative FILE adds a band and the GPS".into()
        }
    };
    f.render_widget(
        Paragraph::new(Span::styled(hint, Style::default().fg(th.muted))),
        parts[3],
    );
}

/// The session's GPS in one line.
fn gps_line(gps: Option<&Result<gaitlab::gps::Gps, String>>) -> String {
    let f = |x: Option<f64>| x.map_or("–".to_string(), |x| format!("{x:.1}°"));
    match gps {
        None => "GPS: needs a normative set (--normative FILE) and analysed cycles".into(),
        Some(Err(e)) => format!("GPS: {e}"),
        Some(Ok(g)) => {
            let side = |s: gaitlab::trial::Side| g.side(s).and_then(|x| x.cycles_mean.gps_deg);
            format!(
                "GPS  right {}  left {}  overall {}  (mean over cycles; ← → to the MAP)",
                f(side(gaitlab::trial::Side::Right)),
                f(side(gaitlab::trial::Side::Left)),
                f(g.overall_deg)
            )
        }
    }
}

/// The Movement Analysis Profile as text bars: per variable the right and left GVS.
fn draw_map(f: &mut Frame, app: &App, gps: Option<&Result<gaitlab::gps::Gps, String>>, title: Rect, area: Rect) {
    let th = &app.theme;
    f.render_widget(
        Paragraph::new(Span::styled(
            "Movement Analysis Profile: GVS per variable (deg), mean over cycles",
            Style::default().fg(th.foreground).add_modifier(Modifier::BOLD),
        )),
        title,
    );
    let Some(Ok(g)) = gps else {
        f.render_widget(
            Paragraph::new(gps_line(gps))
                .wrap(Wrap { trim: true })
                .style(Style::default().fg(th.warning)),
            area,
        );
        return;
    };
    let mut rows: Vec<(String, [Option<f64>; 2])> = g
        .variables
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let x = |s: gaitlab::trial::Side| g.side(s).and_then(|x| x.cycles_mean.gvs_deg[i]);
            (
                v.label.clone(),
                [x(gaitlab::trial::Side::Right), x(gaitlab::trial::Side::Left)],
            )
        })
        .collect();
    let gps_of = |s: gaitlab::trial::Side| g.side(s).and_then(|x| x.cycles_mean.gps_deg);
    rows.push((
        "GPS".into(),
        [gps_of(gaitlab::trial::Side::Right), gps_of(gaitlab::trial::Side::Left)],
    ));
    let max = rows
        .iter()
        .flat_map(|(_, v)| v.iter().flatten())
        .fold(1.0f64, |a, &b| a.max(b));
    let label_w = 19usize;
    let bar_w = (area.width as usize).saturating_sub(label_w + 12).max(4);
    let mut lines = Vec::new();
    for (label, vals) in &rows {
        for (k, (side, color)) in [
            ("R", th.series[gaitlab::plot::RIGHT_COLOR % th.series.len()]),
            ("L", th.series[gaitlab::plot::LEFT_COLOR % th.series.len()]),
        ]
        .into_iter()
        .enumerate()
        {
            let name = if k == 0 { label.as_str() } else { "" };
            let (bar, value) = match vals[k] {
                Some(v) => (
                    "█".repeat(((v / max) * bar_w as f64).round().max(1.0) as usize),
                    format!(" {v:.1}"),
                ),
                None => (String::new(), " –".into()),
            };
            lines.push(Line::from(vec![
                Span::raw(format!("{name:<label_w$}{side} ")),
                Span::styled(bar, Style::default().fg(color)),
                Span::raw(value),
            ]));
        }
    }
    f.render_widget(Paragraph::new(lines), area);
}

fn draw_plot(f: &mut Frame, app: &App, area: Rect) {
    let th = &app.theme;
    if app.view.is_session() {
        return draw_session(f, app, area);
    }
    let focused = app.focus == Focus::Plot;
    let title = app.view.title();
    let Some(r) = app.results() else {
        return draw_no_results(f, app, area, title, focused);
    };
    let block = border(th, title, focused);
    let inner = block.inner(area);
    f.render_widget(block, area);
    let chart_area = draw_side_lists(f, app, r, inner);
    // Grid of charts that fits: at least 40 × 11 cells each.
    let cols = (chart_area.width / 48).max(1) as usize;
    let rows = (chart_area.height / 12).max(1) as usize;
    let per_page = cols * rows;
    if let Ok(mut p) = app.panels_per_page.lock() {
        *p = per_page;
    }
    let Some(fig) = app.figure(per_page) else { return };
    if fig.panels.is_empty() {
        let mut text = vec![Line::from(Span::styled(
            fig.title.clone(),
            Style::default().fg(th.foreground).add_modifier(Modifier::BOLD),
        ))];
        if let Some(n) = &fig.note {
            text.push(Line::from(""));
            for line in n.lines() {
                text.push(Line::from(Span::styled(
                    line.to_string(),
                    Style::default().fg(th.warning),
                )));
            }
        }
        // The warnings view scrolls with ↑ ↓ (PgDn PgUp) in the plot pane.
        let scroll = if app.view == View::Warnings { app.page as u16 } else { 0 };
        f.render_widget(
            Paragraph::new(text)
                .wrap(Wrap { trim: true })
                .scroll((scroll, 0))
                .style(th.base()),
            chart_area,
        );
        return;
    }
    draw_chart_grid(f, app, &fig, chart_area, cols, per_page);
}

/// The plot pane of a trial without results: why, and what to do.
fn draw_no_results(f: &mut Frame, app: &App, area: Rect, title: &str, focused: bool) {
    let th = &app.theme;
    let text = match (&app.job, &app.entry().qa) {
        (Some(j), _) if j.trial == Some(app.selected) => {
            "analysing… the results appear here when the run finishes".to_string()
        }
        _ if app.entry().failed.is_some() => format!(
            "The analysis failed: {}\n\nChange what it names (settings or subject values in the settings pane) and press r.",
            app.entry().failed.as_deref().unwrap_or_default()
        ),
        (_, Qa::Static(s)) => format!("This is {s}. Open a walk of the same subject."),
        (_, Qa::Error(e)) => format!("This trial {e}"),
        (_, Qa::Warn(s)) | (_, Qa::Ok(s)) => format!("{s}\n\nEnter (in Trials) or r analyses the trial."),
        _ => "Checking the trial…".to_string(),
    };
    f.render_widget(
        Paragraph::new(text)
            .wrap(Wrap { trim: true })
            .block(border(th, title, focused))
            .style(th.base()),
        area,
    );
}

/// The view's list beside the charts (muscles, QA findings, EMG channels); the area left
/// for the charts.
fn draw_side_lists(f: &mut Frame, app: &App, r: &gaitlab::pipeline::Results, inner: Rect) -> Rect {
    let th = &app.theme;
    let mut chart_area = inner;
    if app.view.lists_muscles() {
        let keys = gaitlab::plot::muscle_keys(r);
        let split = Layout::default()
            .direction(Direction::Horizontal)
            .constraints([
                Constraint::Length(if inner.width >= 100 { 15 } else { 13 }),
                Constraint::Min(10),
            ])
            .split(inner);
        // Cut in the middle, so that the side (_r / _l) and the head (_ant, _post) stay.
        let room = split[0].width.saturating_sub(2) as usize;
        let items: Vec<ListItem> = keys.iter().map(|k| ListItem::new(middle_ellipsis(k, room))).collect();
        side_list(f, th, items, app.muscle, split[0]);
        chart_area = split[1];
    }
    if app.view.lists_findings() {
        let split = Layout::default()
            .direction(Direction::Horizontal)
            .constraints([Constraint::Percentage(45), Constraint::Min(20)])
            .split(inner);
        let items: Vec<ListItem> = if r.qa.is_empty() {
            vec![ListItem::new("no findings: the capture looks sound")]
        } else {
            r.qa.iter()
                .map(|q| {
                    let color = match q.severity {
                        gaitlab::signal::qa::Severity::Error => th.error,
                        gaitlab::signal::qa::Severity::Warn => th.warning,
                        gaitlab::signal::qa::Severity::Info => th.muted,
                    };
                    ListItem::new(Line::from(vec![
                        Span::styled(format!("{:<14} ", q.kind.name()), Style::default().fg(color)),
                        Span::raw(format!("{} {:.2}–{:.2} s", q.channel, q.start_s, q.end_s)),
                    ]))
                })
                .collect()
        };
        side_list(f, th, items, app.finding.min(r.qa.len().saturating_sub(1)), split[0]);
        chart_area = split[1];
        // The selected finding's whole text, wrapped above its chart.
        if let Some(q) = r.qa.get(app.finding.min(r.qa.len().saturating_sub(1))) {
            let text = format!("{} · {}: {}; {}", q.severity.name(), q.channel, q.detail, q.action);
            // As many rows as the wrapped text needs, up to half the pane.
            let rows = gaitlab::plot::wrap_words(&text, chart_area.width.max(1) as usize).len() as u16;
            let parts = Layout::default()
                .direction(Direction::Vertical)
                .constraints([
                    Constraint::Length(rows.clamp(1, (chart_area.height / 2).max(1))),
                    Constraint::Min(6),
                ])
                .split(chart_area);
            f.render_widget(
                Paragraph::new(text)
                    .wrap(Wrap { trim: true })
                    .style(Style::default().fg(th.foreground)),
                parts[0],
            );
            chart_area = parts[1];
        }
    }
    if app.view.lists_emg()
        && let Some(e) = r.emg.as_ref().filter(|e| !e.traces.is_empty())
    {
        let split = Layout::default()
            .direction(Direction::Horizontal)
            .constraints([
                Constraint::Length(if inner.width >= 100 { 26 } else { 14 }),
                Constraint::Min(20),
            ])
            .split(inner);
        let items: Vec<ListItem> = e
            .traces
            .iter()
            .map(|t| {
                let side = match t.side {
                    Some(gaitlab::trial::Side::Left) => "L ",
                    Some(gaitlab::trial::Side::Right) => "R ",
                    None => "  ",
                };
                ListItem::new(Line::from(vec![
                    Span::raw(format!("{:<6}", t.name)),
                    Span::styled(format!("{side}{}", t.label), Style::default().fg(th.muted)),
                ]))
            })
            .collect();
        side_list(f, th, items, app.emg_channel.min(e.traces.len() - 1), split[0]);
        chart_area = split[1];
    }
    chart_area
}

/// A page of the figure's panels in a grid of `cols` columns, under its title.
fn draw_chart_grid(
    f: &mut Frame,
    app: &App,
    fig: &gaitlab::plot::Figure,
    chart_area: Rect,
    cols: usize,
    per_page: usize,
) {
    let th = &app.theme;
    let pages = fig.panels.len().div_ceil(per_page);
    let page = if app.view.lists_muscles() {
        0
    } else {
        app.page.min(pages - 1)
    };
    let shown: Vec<&Panel> = fig.panels.iter().skip(page * per_page).take(per_page).collect();
    let header = Layout::default()
        .direction(Direction::Vertical)
        .constraints([Constraint::Length(1), Constraint::Min(4)])
        .split(chart_area);
    let pg = if pages > 1 && !app.view.lists_muscles() {
        format!("  [page {}/{pages}, PgDn/PgUp]", page + 1)
    } else {
        String::new()
    };
    f.render_widget(
        Paragraph::new(Line::from(vec![
            Span::styled(
                fig.title.clone(),
                Style::default().fg(th.foreground).add_modifier(Modifier::BOLD),
            ),
            Span::styled(pg, Style::default().fg(th.muted)),
        ])),
        header[0],
    );
    let used_rows = shown.len().div_ceil(cols);
    let row_areas = Layout::default()
        .direction(Direction::Vertical)
        .constraints(vec![Constraint::Ratio(1, used_rows as u32); used_rows])
        .split(header[1]);
    for (ri, ra) in row_areas.iter().enumerate() {
        let in_row: Vec<&&Panel> = shown.iter().skip(ri * cols).take(cols).collect();
        let cells = Layout::default()
            .direction(Direction::Horizontal)
            .constraints(vec![Constraint::Ratio(1, cols as u32); cols])
            .split(*ra);
        for (p, cell) in in_row.iter().zip(cells.iter()) {
            draw_chart(f, th, p, *cell);
        }
    }
}

/// One chart: title, axes with units, series (lines break at NaN), events, and the legend
/// on a line of its own below the plot, so that it never covers data (left out when the
/// chart is too small to have a line to spare).
pub fn draw_chart(f: &mut Frame, th: &Theme, p: &Panel, area: Rect) {
    // The legend below the chart: two lines when one cannot hold it and the chart has room.
    let legend_w = legend_width(p);
    let legend_rows = if legend_w > area.width as usize && area.height >= 14 {
        2
    } else {
        1
    };
    let (plot_area, legend_area) = if area.height >= 8 && !p.series.is_empty() {
        let parts = Layout::default()
            .direction(Direction::Vertical)
            .constraints([Constraint::Min(6), Constraint::Length(legend_rows)])
            .split(area);
        (parts[0], Some(parts[1]))
    } else {
        (area, None)
    };
    if let Some(la) = legend_area {
        f.render_widget(legend(th, p).wrap(Wrap { trim: false }), la);
    }
    let area = plot_area;
    let ((x0, x1), (y0, y1)) = p.bounds();
    // Round ends and middle on both axes (a fixed range, such as 0–100 % of the stride, kept).
    let (y0, y1, y_step) = gaitlab::plot::round_axis(y0, y1);
    let (x0, x1, x_step) = match p.x_range {
        Some(_) => (x0, x1, gaitlab::plot::nice_step(x1 - x0, 2)),
        None => gaitlab::plot::round_axis(x0, x1),
    };
    let tick = |v: f64, step: f64| Span::raw(gaitlab::plot::tick_label(v, step));
    type Runs = Vec<(usize, Vec<Vec<(f64, f64)>>)>;
    let runs: Runs = p.series.iter().enumerate().map(|(i, s)| (i, Panel::runs(s))).collect();
    let events: Vec<(String, Vec<(f64, f64)>)> = p
        .events
        .iter()
        .filter(|(_, x)| *x >= x0 && *x <= x1)
        .map(|(l, x)| (l.clone(), vec![(*x, y0), (*x, y1)]))
        .collect();
    // Bands as their dotted edges (a terminal cannot shade): normative in the muted colour.
    let edges: Vec<(ratatui::style::Color, Vec<(f64, f64)>)> = p
        .areas
        .iter()
        .flat_map(|a| {
            let c = a.color.map_or(th.muted, |c| th.series(c));
            Panel::area_runs(a).into_iter().flat_map(move |run| {
                [
                    (c, run.iter().map(|&(x, lo, _)| (x, lo)).collect::<Vec<_>>()),
                    (c, run.iter().map(|&(x, _, hi)| (x, hi)).collect::<Vec<_>>()),
                ]
            })
        })
        .collect();
    let mut datasets = Vec::new();
    for (c, pts) in &edges {
        datasets.push(
            Dataset::default()
                .marker(Marker::Dot)
                .graph_type(GraphType::Scatter)
                .style(Style::default().fg(*c))
                .data(pts),
        );
    }
    for (_, pts) in &events {
        datasets.push(
            Dataset::default()
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(th.event))
                .data(pts),
        );
    }
    for (i, rs) in &runs {
        let s = &p.series[*i];
        for run in rs {
            let d = Dataset::default()
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(th.series(s.color)))
                .data(run);
            datasets.push(d);
        }
    }
    let xl = vec![tick(x0, x_step), tick((x0 + x1) / 2.0, x_step), tick(x1, x_step)];
    let yl = vec![tick(y0, y_step), tick((y0 + y1) / 2.0, y_step), tick(y1, y_step)];
    let chart = Chart::new(datasets)
        .block(
            Block::default()
                .title(Span::styled(p.title.clone(), Style::default().fg(th.accent)))
                .borders(Borders::TOP)
                .border_style(Style::default().fg(th.muted)),
        )
        .style(th.base())
        .x_axis(
            Axis::default()
                .title(Span::styled(p.x_label.clone(), Style::default().fg(th.muted)))
                .bounds([x0, x1])
                .labels(xl)
                .style(Style::default().fg(th.muted)),
        )
        .y_axis(
            Axis::default()
                .title(Span::styled(p.y_label.clone(), Style::default().fg(th.muted)))
                .bounds([y0, y1])
                .labels(yl)
                .style(Style::default().fg(th.muted)),
        )
        .legend_position(None);
    f.render_widget(chart, area);
}

/// The legend of a panel as one line: a coloured mark and the label of each series (dashed
/// series with a dashed mark), then the event lines.
/// Characters the legend line takes.
fn legend_width(p: &Panel) -> usize {
    let series: usize = p.series.iter().map(|s| 3 + s.label.chars().count() + 2).sum();
    let mut seen = std::collections::BTreeSet::new();
    let events: usize = p
        .events
        .iter()
        .filter(|(l, _)| seen.insert(l.clone()))
        .map(|(l, _)| 2 + l.chars().count() + 2)
        .sum();
    series + events
}

fn legend(th: &Theme, p: &Panel) -> Paragraph<'static> {
    let mut spans = Vec::new();
    for s in &p.series {
        let mark = if s.dashed { "╌╌ " } else { "── " };
        spans.push(Span::styled(mark, Style::default().fg(th.series(s.color))));
        spans.push(Span::styled(
            format!("{}  ", s.label),
            Style::default().fg(th.foreground),
        ));
    }
    let mut seen = std::collections::BTreeSet::new();
    for (label, _) in &p.events {
        if seen.insert(label.clone()) {
            spans.push(Span::styled("│ ", Style::default().fg(th.event)));
            spans.push(Span::styled(format!("{label}  "), Style::default().fg(th.muted)));
        }
    }
    Paragraph::new(Line::from(spans)).style(th.base())
}

fn draw_status(f: &mut Frame, app: &App, area: Rect) {
    let th = &app.theme;
    let mut spans = vec![Span::styled(
        format!(" {} ", app.entry().label),
        Style::default().fg(th.selection_fg).bg(th.accent),
    )];
    if let Some(j) = app.job.as_ref().or(app.export_job.as_ref()).or(app.check_job.as_ref()) {
        let (stage, done, total) = j
            .last
            .as_ref()
            .map(|p| (p.stage.name(), p.done, p.total.max(1)))
            .unwrap_or((j.kind.name(), 0, 1));
        let w = 10usize;
        let filled = (w * done / total).min(w);
        spans.push(Span::raw(format!(" {stage} ")));
        spans.push(Span::styled("█".repeat(filled), Style::default().fg(th.accent)));
        spans.push(Span::styled("░".repeat(w - filled), Style::default().fg(th.muted)));
        spans.push(Span::raw(format!(
            " {done}/{total} · {:.1} s · c cancels ",
            j.started.elapsed().as_secs_f64()
        )));
    }
    let color = match app.message.1 {
        Level::Info => th.foreground,
        Level::Ok => th.ok,
        Level::Warn => th.warning,
        Level::Error => th.error,
    };
    // The help hint always shows, at the right; the message takes what is left.
    let hint = " ? help  z zoom ";
    let used: usize = spans.iter().map(|s| s.content.chars().count()).sum();
    let room = (area.width as usize).saturating_sub(used + hint.chars().count() + 1);
    let message = middle_ellipsis(&app.message.0, room);
    let pad = room.saturating_sub(message.chars().count());
    spans.push(Span::styled(
        format!(" {message}{}", " ".repeat(pad)),
        Style::default().fg(color),
    ));
    spans.push(Span::styled(hint, Style::default().fg(th.muted)));
    f.render_widget(Paragraph::new(Line::from(spans)).style(th.base()), area);
}

/// The key list, scrolled by `app.help_scroll`; the title says how to scroll and close.
fn draw_help(f: &mut Frame, app: &App, area: Rect) {
    let th = &app.theme;
    let w = area.width.saturating_sub(2).min(100);
    let h = (BINDINGS.len() as u16 * 2 + 2)
        .min(area.height.saturating_sub(2))
        .max(3);
    let r = Rect {
        x: area.x + (area.width - w) / 2,
        y: area.y + (area.height - h) / 2,
        width: w,
        height: h,
    };
    let key_w = 15usize;
    let text_w = (w as usize).saturating_sub(key_w + 2).max(10);
    // The bindings that match the search, under their group's heading; each description
    // wrapped under its own column, so that nothing is cut.
    let needle = app.help_search.as_deref().unwrap_or("").to_lowercase();
    let mut shown: Vec<&(&str, &str, super::keys::Action)> = BINDINGS
        .iter()
        .filter(|(k, d, _)| {
            needle.is_empty() || k.to_lowercase().contains(&needle) || d.to_lowercase().contains(&needle)
        })
        .collect();
    shown.sort_by_key(|(_, _, a)| super::keys::GROUPS.iter().position(|g| *g == super::keys::group(*a)));
    let mut lines: Vec<Line> = Vec::new();
    let mut heading = "";
    for (k, d, a) in shown.iter().skip(app.help_scroll) {
        let g = super::keys::group(*a);
        if g != heading {
            heading = g;
            lines.push(Line::from(Span::styled(
                g.to_string(),
                Style::default()
                    .fg(th.foreground)
                    .add_modifier(Modifier::BOLD | Modifier::UNDERLINED),
            )));
        }
        let mut first = true;
        for chunk in gaitlab::plot::wrap_words(d, text_w) {
            let key = if first {
                format!("{k:<key_w$}")
            } else {
                " ".repeat(key_w)
            };
            first = false;
            lines.push(Line::from(vec![
                Span::styled(key, Style::default().fg(th.accent).add_modifier(Modifier::BOLD)),
                Span::raw(chunk),
            ]));
        }
    }
    let title = match (&app.help_search, app.help_typing) {
        (Some(s), true) => format!("Keys matching /{s}▏ · Enter keeps · Esc clears"),
        (Some(s), false) => format!("Keys matching /{s} ({}) · Esc or ? closes", shown.len()),
        _ => format!(
            "Keys {}/{} · ↑↓ scroll · / search · Esc or ? closes",
            app.help_scroll + 1,
            BINDINGS.len()
        ),
    };
    if shown.is_empty() {
        lines.push(Line::from(format!("no key matches '{needle}'")));
    }
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(lines).block(border(th, &title, true)).style(th.base()),
        r,
    );
}

/// The figure a view would export (for tests and the export key).
#[cfg(test)]
pub fn current_figure(app: &App) -> Option<gaitlab::plot::Figure> {
    let per = app.panels_per_page.lock().map(|p| *p).unwrap_or(1);
    app.figure(per)
}

/// The selection list beside a view's charts (muscles, QA findings).
fn side_list(f: &mut Frame, th: &crate::tui::theme::Theme, items: Vec<ListItem>, selected: usize, area: Rect) {
    let mut state = ListState::default().with_selected(Some(selected));
    f.render_stateful_widget(
        List::new(items)
            .block(
                Block::default()
                    .borders(Borders::RIGHT)
                    .border_style(Style::default().fg(th.muted)),
            )
            .highlight_style(th.selected()),
        area,
        &mut state,
    );
}
