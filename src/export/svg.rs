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
    let head_h = 28
        + if shared && drawn.first().is_some_and(|p| has_legend(p)) {
            LEGEND_H
        } else {
            0
        };
    let panel_h = PANEL_H + if shared { 0 } else { LEGEND_H };
    let (w, h) = (PANEL_W * cols as u32, panel_h * rows as u32 + head_h);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (head, body) = root.split_vertically(head_h);
        head.draw_text(
            &fig.title,
            &TextStyle::from((FONT, 13).into_font()).color(&BLACK),
            (8, 8),
        )
        .map_err(err)?;
        if shared && let Some(p) = drawn.first() {
            draw_legend(&head, p, 28)?;
        }
        let areas = body.split_evenly((rows, cols));
        for (area, panel) in areas.iter().zip(&fig.panels) {
            if shared || !has_legend(panel) {
                draw_panel(area, panel)?;
            } else {
                let (chart, strip) = area.split_vertically(area.dim_in_pixel().1.saturating_sub(LEGEND_H));
                draw_panel(&chart, panel)?;
                draw_legend(&strip, panel, 0)?;
            }
        }
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// One row of legend entries (a line in the series' style, then its label) at height `y`.
fn draw_legend<DB: DrawingBackend>(area: &DrawingArea<DB, plotters::coord::Shift>, p: &Panel, y: i32) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let font = TextStyle::from((FONT, 8).into_font()).color(&RGBColor(40, 40, 40));
    let mut x = 44i32;
    let mid = y + LEGEND_H as i32 / 2;
    for s in p.series.iter().filter(|s| !s.label.is_empty()) {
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
        area.draw_text(&s.label, &font, (x + 20, mid - 5)).map_err(err)?;
        x += 28 + 5 * s.label.chars().count() as i32;
    }
    // Grey bands: the normative range.
    if p.areas.iter().any(|a| a.color.is_none()) {
        area.draw(&Rectangle::new(
            [(x, mid - 4), (x + 16, mid + 4)],
            RGBColor(200, 200, 200).filled(),
        ))
        .map_err(err)?;
        let label = "normative mean ± 1 SD";
        area.draw_text(label, &font, (x + 20, mid - 5)).map_err(err)?;
        x += 28 + 5 * label.chars().count() as i32;
    }
    if p.areas.iter().any(|a| a.color.is_some()) {
        area.draw_text("shaded: ± 1 SD of the cycles", &font, (x, mid - 5))
            .map_err(err)?;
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
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, (FONT, 10))
        .margin(4)
        .x_label_area_size(26)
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
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| trim(*y))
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
                (*x, y1 - drop * (y1 - y0)),
                (FONT, 8).into_font().color(&RGBColor(90, 90, 90)),
            )])
            .map_err(err)?;
    }
    for s in &p.series {
        let color = PALETTE[s.color % PALETTE.len()];
        let style = color.stroke_width(if s.dashed { 1 } else { 2 });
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

/// Tick label without trailing zeros.
fn trim(y: f64) -> String {
    let s = format!("{y:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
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
