//! SVG figures with plotters (SVG backend only: text is written as `<text>` elements, no
//! font files needed). A panel is 300 × 230 px at its natural size (79 × 61 mm at 96 dpi: a
//! journal's single column), every text at least 7 pt at the size the SVG states
//! (`data-width-mm`); `--figure-width-mm` reflows the panels for a printed width. Colours
//! from the Okabe–Ito colour-blind-safe palette.

use crate::error::{Error, Result};
use crate::plot::{Figure, Panel};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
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

/// A panel at its natural size: 300 px = 79 mm at 96 px per inch, a journal's single column.
const PANEL_W: u32 = 300;
const PANEL_H: u32 = 230;
/// Narrowest panel a figure width may reflow to.
const PANEL_MIN_W: u32 = 280;
/// No figure narrower than this (a single panel with its legend and title).
const MIN_W: u32 = 420;
/// Blank border round the canvas, so that no tick or label touches its edge.
const PAD: u32 = 8;
/// plotters writes a font of n px as 0.806·n px; the sizes below are chosen so that every
/// text is at least 7 pt (9.33 px) at the figure's stated size.
const FONT_SCALE: f64 = 0.806;
/// Title font size (px) and the width of one of its characters, generously estimated.
const TITLE_PX: u32 = 16;
const TITLE_CHAR_W: f64 = 0.6 * TITLE_PX as f64 * FONT_SCALE;
/// Panel caption, tick and axis label, legend sizes (px, as requested from plotters).
const CAPTION_PX: u32 = 13;
const LABEL_PX: u32 = 12;
const LEGEND_PX: u32 = 12;
const LEGEND_CHAR_W: i32 = 6;
/// Pixels per millimetre at 96 px per inch.
const PX_PER_MM: f64 = 96.0 / 25.4;
const FONT: &str = "sans-serif";
/// Most y tick labels a panel asks plotters for.
const Y_LABELS: usize = 5;

fn err(e: impl std::fmt::Display) -> Error {
    Error::Trial(format!("SVG drawing failed: {e}"))
}

/// Height of a legend strip (px).
const LEGEND_H: u32 = 18;

/// Every length of a figure scaled by `k`: a figure printed narrower than its layout needs
/// (a single column) is laid out at k > 1, so that its canvas stays 420 px or more and its
/// text 7 pt at the width it states.
#[derive(Debug, Clone, Copy)]
struct Metrics {
    k: f64,
}

impl Metrics {
    fn px(self, n: u32) -> u32 {
        (n as f64 * self.k).round() as u32
    }
    fn pi(self, n: i32) -> i32 {
        (n as f64 * self.k).round() as i32
    }
}

/// Render a figure to SVG text. Legends never cover data: a legend shared by every panel is
/// one strip under the title, a panel's own legend a strip under that panel.
pub fn render(fig: &Figure) -> Result<String> {
    render_sized(fig, None)
}

/// Render a figure for a printed width (mm): the panels reflow into as many columns of at
/// least [`PANEL_MIN_W`] px as the width holds, so that the text stays 7 pt or larger when the
/// figure is printed that wide. None: the figure's own columns at their natural size.
pub fn render_sized(fig: &Figure, width_mm: Option<f64>) -> Result<String> {
    let n_panels = fig.panels.len().max(1);
    let (cols, panel_w, m) = match width_mm {
        Some(mm) => {
            let natural = mm * PX_PER_MM;
            let m = Metrics {
                k: (MIN_W as f64 / natural).max(1.0),
            };
            let avail = ((natural * m.k).round() as u32).saturating_sub(2 * m.px(PAD));
            let cols = ((avail / m.px(PANEL_MIN_W)) as usize).clamp(1, n_panels);
            (cols, avail / cols as u32, m)
        }
        None => {
            let cols = fig.columns.max(1).min(n_panels);
            (cols, PANEL_W.max(MIN_W.div_ceil(cols as u32)), Metrics { k: 1.0 })
        }
    };
    let pad = m.px(PAD);
    let legend_h = m.px(LEGEND_H);
    let rows = fig.panels.len().div_ceil(cols).max(1);
    // Small multiples with the same series share one legend.
    let labels = |p: &Panel| p.series.iter().map(|s| s.label.clone()).collect::<Vec<_>>();
    // Gaps in a grid (blank panels) do not count.
    let drawn: Vec<&Panel> = fig.panels.iter().filter(|p| !p.is_blank()).collect();
    let shared = drawn.len() > 1 && drawn.windows(2).all(|w| labels(w[0]) == labels(w[1]));
    let has_legend = |p: &Panel| p.series.iter().any(|s| !s.label.is_empty());
    let w = panel_w * cols as u32 + 2 * pad;
    // The title wrapped to the canvas; the legends wrapped to their strip.
    let title_lines = wrap(&fig.title, ((w - 2 * pad) as f64 / (TITLE_CHAR_W * m.k)) as usize);
    let title_h = m.px(10) + m.px(TITLE_PX + 4) * title_lines.len() as u32;
    let shared_rows = match drawn.first() {
        Some(p) if shared && has_legend(p) => legend_rows(p, w as i32 - 2 * pad as i32, m),
        _ => 0,
    };
    let head_h = title_h + legend_h * shared_rows as u32;
    let own_rows = if shared {
        0
    } else {
        drawn
            .iter()
            .map(|p| legend_rows(p, panel_w as i32, m))
            .max()
            .unwrap_or(0)
    };
    let panel_h = m.px(PANEL_H) + legend_h * own_rows as u32;
    let h = panel_h * rows as u32 + head_h + 2 * pad;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let inner = root.margin(pad, pad, pad, pad);
        let (head, body) = inner.split_vertically(head_h);
        let title_font = TextStyle::from((FONT, m.px(TITLE_PX)).into_font()).color(&BLACK);
        for (i, line) in title_lines.iter().enumerate() {
            head.draw_text(line, &title_font, (0, m.pi(4) + m.pi(TITLE_PX as i32 + 4) * i as i32))
                .map_err(err)?;
        }
        if shared && let Some(p) = drawn.first() {
            draw_legend(&head, p, title_h as i32, m)?;
        }
        let areas = body.split_evenly((rows, cols));
        let y_labels = column_y_labels(&fig.panels, cols);
        for ((area, panel), labels) in areas.iter().zip(&fig.panels).zip(&y_labels) {
            if shared || !has_legend(panel) {
                draw_panel(area, panel, labels, m)?;
            } else {
                let strip = legend_h * own_rows as u32;
                let (chart, legend) = area.split_vertically(area.dim_in_pixel().1.saturating_sub(strip));
                draw_panel(&chart, panel, labels, m)?;
                draw_legend(&legend, panel, 0, m)?;
            }
        }
        root.present().map_err(err)?;
    }
    // The size as printed, for a journal's column (96 px per inch).
    let mm = |px: u32| px as f64 / PX_PER_MM;
    Ok(svg.replacen(
        "<svg ",
        &format!(
            "<svg data-width-mm=\"{:.0}\" data-height-mm=\"{:.0}\" ",
            mm(w) / m.k,
            mm(h) / m.k
        ),
        1,
    ))
}

/// The labelled y ticks of a panel: plotters' own tick values for its five labels, less any in
/// the top 6 % of the panel (it would crowd the caption and read as the next panel's lowest
/// tick in a column of small multiples).
fn y_tick_labels(p: &Panel) -> Vec<(f64, String)> {
    use plotters::coord::ranged1d::Ranged;
    let (_, (y0, y1)) = p.bounds();
    let step = crate::plot::nice_step(y1 - y0, 10);
    plotters::coord::types::RangedCoordf64::from(y0..y1)
        .key_points(Y_LABELS)
        .into_iter()
        .filter(|y| *y <= y1 - 0.06 * (y1 - y0))
        .map(|y| (y, crate::plot::tick_label(y, step)))
        .collect()
}

/// Every panel's y labels, a column of small multiples read top to bottom: a panel's highest
/// label is dropped when it repeats the lowest label of the panel above it, where the two
/// would read as one axis with a tick twice.
fn column_y_labels(panels: &[Panel], cols: usize) -> Vec<Vec<(f64, String)>> {
    let mut labels: Vec<Vec<(f64, String)>> = panels
        .iter()
        .map(|p| if p.is_blank() { Vec::new() } else { y_tick_labels(p) })
        .collect();
    for i in cols..labels.len() {
        let lowest_above = labels[i - cols]
            .iter()
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, s)| s.clone());
        let highest = labels[i].iter().enumerate().max_by(|a, b| a.1.0.total_cmp(&b.1.0));
        if let (Some(above), Some((k, (_, here)))) = (lowest_above, highest)
            && *here == above
        {
            labels[i].remove(k);
        }
    }
    labels
}

/// The title in lines of the canvas' width (one empty line for an empty title).
fn wrap(text: &str, width: usize) -> Vec<String> {
    let lines = crate::plot::wrap_words(text, width.max(8));
    if lines.is_empty() { vec![String::new()] } else { lines }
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
fn entry_w(label: &str, sample: bool, m: Metrics) -> i32 {
    m.pi((if sample { 20 } else { 0 }) + LEGEND_CHAR_W * label.chars().count() as i32 + 10)
}

/// Legend entries laid out in rows of `width` px: (row, x) per entry.
fn legend_layout(p: &Panel, width: i32, m: Metrics) -> Vec<(usize, i32)> {
    let (mut row, mut x) = (0usize, 0i32);
    legend_entries(p)
        .iter()
        .map(|(label, series, band)| {
            let w = entry_w(label, series.is_some() || *band, m);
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
fn legend_rows(p: &Panel, width: i32, m: Metrics) -> usize {
    legend_layout(p, width, m).last().map_or(0, |(r, _)| r + 1)
}

/// The legend entries (a line in the series' style, then its label) in rows from height `y`,
/// wrapped to the area's width so that none falls outside the canvas.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    p: &Panel,
    y: i32,
    m: Metrics,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let font = TextStyle::from((FONT, m.px(LEGEND_PX)).into_font()).color(&RGBColor(40, 40, 40));
    let width = area.dim_in_pixel().0 as i32;
    let layout = legend_layout(p, width, m);
    let legend_h = m.pi(LEGEND_H as i32);
    for ((label, series, band), (row, x)) in legend_entries(p).iter().zip(layout) {
        let mid = y + legend_h * row as i32 + legend_h / 2;
        let mut text_x = x;
        if let Some(s) = series {
            let color = PALETTE[s.color % PALETTE.len()];
            let style = color.stroke_width(m.px(if s.dashed { 1 } else { 2 }));
            if s.dashed {
                for k in 0..3 {
                    let x0 = x + m.pi(6 * k);
                    area.draw(&PathElement::new(vec![(x0, mid), (x0 + m.pi(4), mid)], style))
                        .map_err(err)?;
                }
            } else {
                area.draw(&PathElement::new(vec![(x, mid), (x + m.pi(16), mid)], style))
                    .map_err(err)?;
            }
            text_x += m.pi(20);
        } else if *band {
            area.draw(&Rectangle::new(
                [(x, mid - m.pi(4)), (x + m.pi(16), mid + m.pi(4))],
                RGBColor(200, 200, 200).filled(),
            ))
            .map_err(err)?;
            text_x += m.pi(20);
        }
        area.draw_text(label, &font, (text_x, mid - m.pi(6))).map_err(err)?;
    }
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    p: &Panel,
    y_labels: &[(f64, String)],
    m: Metrics,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    if p.is_blank() {
        return Ok(());
    }
    let ((x0, x1), (y0, y1)) = p.bounds();
    // Tick labels with the decimals the finest tick step plotters may choose needs.
    let x_dec = crate::plot::nice_step(x1 - x0, 12);
    let caption = clip(
        &p.title,
        (area.dim_in_pixel().0 as f64 / (0.6 * m.px(CAPTION_PX) as f64 * FONT_SCALE)) as usize,
    );
    let mut chart = ChartBuilder::on(area)
        .caption(&caption, (FONT, m.px(CAPTION_PX)))
        .margin(m.px(4))
        .margin_right(m.px(16))
        .x_label_area_size(m.px(36))
        .y_label_area_size(m.px(54))
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .label_style((FONT, m.px(LABEL_PX)))
        .axis_desc_style((FONT, m.px(LABEL_PX)))
        .x_labels(6)
        .y_labels(Y_LABELS)
        .x_label_formatter(&|x| crate::plot::tick_label(*x, x_dec))
        // The labels `column_y_labels` kept; a tick without one stays a bare tick.
        .y_label_formatter(&|y| {
            let near = |(v, _): &&(f64, String)| (v - y).abs() <= 1e-9 * (y1 - y0).abs().max(1e-300);
            y_labels.iter().find(near).map(|(_, s)| s.clone()).unwrap_or_default()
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
        // Just beside its line, so that the line does not strike a letter: to its right, or
        // to its left in the right third of the panel (where it would leave the canvas).
        let left = *x > x0 + 0.66 * (x1 - x0);
        let font = (FONT, m.px(LABEL_PX)).into_font().color(&RGBColor(90, 90, 90));
        let (dx, font) = if left {
            (-0.012, font.pos(Pos::new(HPos::Right, VPos::Top)))
        } else {
            (0.012, font)
        };
        chart
            .draw_series([Text::new(
                label.clone(),
                (*x + dx * (x1 - x0), y1 - drop * (y1 - y0)),
                font,
            )])
            .map_err(err)?;
    }
    for s in &p.series {
        let color = PALETTE[s.color % PALETTE.len()];
        // Dense signals (raw EMG) in a thin line, so that their shape shows.
        let thin = s.dashed || s.points.len() > 2000;
        let style = color.stroke_width(m.px(if thin { 1 } else { 2 }));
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

/// Write every figure of a run into `dir` (created), atomically, as `<key>.svg`, for a
/// printed width when given (see [`render_sized`]).
pub fn write_figures(dir: &Path, figures: &[Figure], width_mm: Option<f64>) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut out = Vec::new();
    for f in figures {
        let p = dir.join(format!("{}.svg", f.key));
        crate::io::atomic_write(&p, render_sized(f, width_mm)?.as_bytes())?;
        out.push(p);
    }
    Ok(out)
}
