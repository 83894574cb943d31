//! SVG figures with plotters (SVG backend only: text is written as `<text>` elements, no
//! font files needed). Panels are sized for a journal column: 260 × 190 px each (≈ 6.9 ×
//! 5 cm at 96 dpi), colours from the Okabe–Ito colour-blind-safe palette.

use crate::error::{Error, Result};
use crate::plot::{Figure, Panel};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Okabe–Ito palette (black first).
pub(crate) const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 0, 0),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 158, 115),
    RGBColor(213, 94, 0),
    RGBColor(0, 114, 178),
    RGBColor(204, 121, 167),
    RGBColor(240, 228, 66),
];

const PANEL_W: u32 = 260;
const PANEL_H: u32 = 190;
/// No figure narrower than this (a single panel with its legend and title).
const MIN_W: u32 = 420;
/// Blank border round the canvas, so that no tick or label touches its edge.
const PAD: u32 = 8;
/// Title font size (px) and the width of one of its characters, generously estimated.
const TITLE_PX: u32 = 13;
const TITLE_CHAR_W: f64 = 0.6 * TITLE_PX as f64;
/// Legend font size (px) and its character width.
const LEGEND_PX: u32 = 8;
const LEGEND_CHAR_W: i32 = 5;
const FONT: &str = "sans-serif";

fn err(e: impl std::fmt::Display) -> Error {
    Error::Trial(format!("SVG drawing failed: {e}"))
}

/// Height of a legend strip (px).
const LEGEND_H: u32 = 14;

/// Render a figure to SVG text. Legends never cover data: a legend shared by every panel is
/// one strip under the title, a panel's own legend a strip under that panel.
pub fn render(fig: &Figure) -> Result<String> {
    let cols = fig.columns.max(1).min(fig.panels.len().max(1));
    let rows = fig.panels.len().div_ceil(cols).max(1);
    // Small multiples with the same series share one legend.
    let labels = |p: &Panel| p.series.iter().map(|s| s.label.clone()).collect::<Vec<_>>();
    // Gaps in a grid (blank panels) do not count.
    let drawn: Vec<&Panel> = fig.panels.iter().filter(|p| !p.is_blank()).collect();
    let shared = drawn.len() > 1 && drawn.windows(2).all(|w| labels(w[0]) == labels(w[1]));
    let has_legend = |p: &Panel| p.series.iter().any(|s| !s.label.is_empty());
    let panel_w = PANEL_W.max(MIN_W.div_ceil(cols as u32));
    let w = panel_w * cols as u32 + 2 * PAD;
    // The title wrapped to the canvas; the legends wrapped to their strip.
    let title_lines = wrap(&fig.title, ((w - 2 * PAD) as f64 / TITLE_CHAR_W) as usize);
    let title_h = 10 + (TITLE_PX + 4) * title_lines.len() as u32;
    let shared_rows = match drawn.first() {
        Some(p) if shared && has_legend(p) => legend_rows(p, w as i32 - 2 * PAD as i32),
        _ => 0,
    };
    let head_h = title_h + LEGEND_H * shared_rows as u32;
    let own_rows = if shared {
        0
    } else {
        drawn.iter().map(|p| legend_rows(p, panel_w as i32)).max().unwrap_or(0)
    };
    let panel_h = PANEL_H + LEGEND_H * own_rows as u32;
    let h = panel_h * rows as u32 + head_h + 2 * PAD;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let inner = root.margin(PAD, PAD, PAD, PAD);
        let (head, body) = inner.split_vertically(head_h);
        let title_font = TextStyle::from((FONT, TITLE_PX).into_font()).color(&BLACK);
        for (i, line) in title_lines.iter().enumerate() {
            head.draw_text(line, &title_font, (0, 4 + (TITLE_PX as i32 + 4) * i as i32))
                .map_err(err)?;
        }
        if shared && let Some(p) = drawn.first() {
            draw_legend(&head, p, title_h as i32)?;
        }
        let areas = body.split_evenly((rows, cols));
        for (area, panel) in areas.iter().zip(&fig.panels) {
            if shared || !has_legend(panel) {
                draw_panel(area, panel)?;
            } else {
                let strip = LEGEND_H * own_rows as u32;
                let (chart, legend) = area.split_vertically(area.dim_in_pixel().1.saturating_sub(strip));
                draw_panel(&chart, panel)?;
                draw_legend(&legend, panel, 0)?;
            }
        }
        root.present().map_err(err)?;
    }
    // The size as printed, for a journal's column (96 px per inch).
    let mm = |px: u32| px as f64 * 25.4 / 96.0;
    Ok(svg.replacen(
        "<svg ",
        &format!("<svg data-width-mm=\"{:.0}\" data-height-mm=\"{:.0}\" ", mm(w), mm(h)),
        1,
    ))
}

/// Words of `text` in lines of at most `width` characters.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for word in text.split_whitespace() {
        match lines.last_mut() {
            Some(l) if l.chars().count() + 1 + word.chars().count() <= width.max(8) => {
                l.push(' ');
                l.push_str(word);
            }
            _ => lines.push(word.to_string()),
        }
    }
    if lines.is_empty() {
        lines.push(String::new());
    }
    lines
}

/// A legend's entries: (label, style) with the normative band and the shading note.
fn legend_entries(p: &Panel) -> Vec<(String, Option<&crate::plot::Series>, bool)> {
    let mut out: Vec<(String, Option<&crate::plot::Series>, bool)> = p
        .series
        .iter()
        .filter(|s| !s.label.is_empty())
        .map(|s| (s.label.clone(), Some(s), false))
        .collect();
    if p.areas.iter().any(|a| a.color.is_none()) {
        out.push(("normative mean ± 1 SD".into(), None, true));
    }
    if p.areas.iter().any(|a| a.color.is_some()) {
        out.push(("shaded: ± 1 SD of the cycles".into(), None, false));
    }
    out
}

/// Width (px) of one legend entry: its sample, its label, a gap.
fn entry_w(label: &str, sample: bool) -> i32 {
    (if sample { 20 } else { 0 }) + LEGEND_CHAR_W * label.chars().count() as i32 + 10
}

/// Legend entries laid out in rows of `width` px: (row, x) per entry.
fn legend_layout(p: &Panel, width: i32) -> Vec<(usize, i32)> {
    let (mut row, mut x) = (0usize, 0i32);
    legend_entries(p)
        .iter()
        .map(|(label, series, band)| {
            let w = entry_w(label, series.is_some() || *band);
            if x > 0 && x + w > width {
                row += 1;
                x = 0;
            }
            let at = (row, x);
            x += w;
            at
        })
        .collect()
}

/// Rows a panel's legend takes in `width` px (0 without one).
fn legend_rows(p: &Panel, width: i32) -> usize {
    legend_layout(p, width).last().map_or(0, |(r, _)| r + 1)
}

/// The legend entries (a line in the series' style, then its label) in rows from height `y`,
/// wrapped to the area's width so that none falls outside the canvas.
fn draw_legend<DB: DrawingBackend>(area: &DrawingArea<DB, plotters::coord::Shift>, p: &Panel, y: i32) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let font = TextStyle::from((FONT, LEGEND_PX).into_font()).color(&RGBColor(40, 40, 40));
    let width = area.dim_in_pixel().0 as i32;
    let layout = legend_layout(p, width);
    for ((label, series, band), (row, x)) in legend_entries(p).iter().zip(layout) {
        let mid = y + LEGEND_H as i32 * row as i32 + LEGEND_H as i32 / 2;
        let mut text_x = x;
        if let Some(s) = series {
            let color = PALETTE[s.color % PALETTE.len()];
            let style = color.stroke_width(if s.dashed { 1 } else { 2 });
            if s.dashed {
                for k in 0..3 {
                    area.draw(&PathElement::new(vec![(x + 6 * k, mid), (x + 6 * k + 4, mid)], style))
                        .map_err(err)?;
                }
            } else {
                area.draw(&PathElement::new(vec![(x, mid), (x + 16, mid)], style))
                    .map_err(err)?;
            }
            text_x += 20;
        } else if *band {
            area.draw(&Rectangle::new(
                [(x, mid - 4), (x + 16, mid + 4)],
                RGBColor(200, 200, 200).filled(),
            ))
            .map_err(err)?;
            text_x += 20;
        }
        area.draw_text(label, &font, (text_x, mid - 5)).map_err(err)?;
    }
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, plotters::coord::Shift>, p: &Panel) -> Result<()>
where
    DB::ErrorType: 'static,
{
    if p.is_blank() {
        return Ok(());
    }
    let ((x0, x1), (y0, y1)) = p.bounds();
    // Tick labels with the decimals the finest tick step plotters may choose needs.
    let (x_dec, y_dec) = (crate::plot::nice_step(x1 - x0, 12), crate::plot::nice_step(y1 - y0, 10));
    let caption = clip(&p.title, (area.dim_in_pixel().0 as f64 / (0.6 * 10.0)) as usize);
    let mut chart = ChartBuilder::on(area)
        .caption(&caption, (FONT, 10))
        .margin(4)
        .margin_right(14)
        .x_label_area_size(28)
        .y_label_area_size(40)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .label_style((FONT, 9))
        .axis_desc_style((FONT, 9))
        .x_labels(6)
        .y_labels(5)
        .x_label_formatter(&|x| crate::plot::tick_label(*x, x_dec))
        // No label on a tick in the top 6 % of the panel: it would crowd the caption (and
        // read as the next panel's lowest tick in a column of small multiples).
        .y_label_formatter(&|y| {
            if *y > y1 - 0.06 * (y1 - y0) {
                String::new()
            } else {
                crate::plot::tick_label(*y, y_dec)
            }
        })
        .light_line_style(WHITE)
        .bold_line_style(RGBColor(225, 225, 225))
        .draw()
        .map_err(err)?;
    // Bands under everything: normative grey first, then the sides' own.
    for a in &p.areas {
        let fill = match a.color {
            None => RGBColor(200, 200, 200).mix(0.6),
            Some(c) => PALETTE[c % PALETTE.len()].mix(0.18),
        };
        for run in Panel::area_runs(a) {
            let mut poly: Vec<(f64, f64)> = run.iter().map(|&(x, lo, _)| (x, lo)).collect();
            poly.extend(run.iter().rev().map(|&(x, _, hi)| (x, hi)));
            chart.draw_series([Polygon::new(poly, fill.filled())]).map_err(err)?;
        }
    }
    // Zero line and events first, series over them.
    if y0 < 0.0 && y1 > 0.0 {
        chart
            .draw_series(LineSeries::new(
                [(x0, 0.0), (x1, 0.0)],
                RGBColor(150, 150, 150).stroke_width(1),
            ))
            .map_err(err)?;
    }
    for (i, (label, x)) in p.events.iter().enumerate() {
        // Labels of nearby lines one under the other.
        let drop = 0.02 + 0.07 * (i % 3) as f64;
        chart
            .draw_series(DashedLineSeries::new(
                [(*x, y0), (*x, y1)],
                3,
                3,
                RGBColor(120, 120, 120).stroke_width(1),
            ))
            .map_err(err)?;
        chart
            .draw_series([Text::new(
                label.clone(),
                // Just right of its line, so that the line does not strike the first letter.
                (*x + 0.012 * (x1 - x0), y1 - drop * (y1 - y0)),
                (FONT, 8).into_font().color(&RGBColor(90, 90, 90)),
            )])
            .map_err(err)?;
    }
    for s in &p.series {
        let color = PALETTE[s.color % PALETTE.len()];
        // Dense signals (raw EMG) in a thin line, so that their shape shows.
        let thin = s.dashed || s.points.len() > 2000;
        let style = color.stroke_width(if thin { 1 } else { 2 });
        for run in Panel::runs(s) {
            if s.dashed {
                chart
                    .draw_series(DashedLineSeries::new(run, 4, 3, style))
                    .map_err(err)?;
            } else {
                chart.draw_series(LineSeries::new(run, style)).map_err(err)?;
            }
        }
    }
    Ok(())
}

/// A panel title cut to `width` characters with an ellipsis (the figure title says the rest).
fn clip(title: &str, width: usize) -> String {
    if title.chars().count() <= width {
        return title.to_string();
    }
    let mut s: String = title.chars().take(width.saturating_sub(1)).collect();
    s.push('…');
    s
}

/// Write every figure of a run into `dir` (created), atomically, as `<key>.svg`.
pub fn write_figures(dir: &Path, figures: &[Figure]) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut out = Vec::new();
    for f in figures {
        let p = dir.join(format!("{}.svg", f.key));
        crate::io::atomic_write(&p, render(f)?.as_bytes())?;
        out.push(p);
    }
    Ok(out)
}
