//! The plot model shared by the TUI charts and the SVG figures: a [`Figure`] is a grid of
//! [`Panel`]s, each with labelled axes (units included), series and vertical event lines
//! (toe off). Builders turn [`Results`] into the figures of every view, so the terminal
//! and the publication figures always show the same numbers.

use crate::pipeline::Results;

/// One line of a panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub label: String,
    /// (x, y) points; NaN y breaks the line.
    pub points: Vec<(f64, f64)>,
    /// Palette index (themes map it to colours).
    pub color: usize,
    pub dashed: bool,
}

/// A shaded band between two curves (mean ± SD, a normative range).
#[derive(Debug, Clone, PartialEq)]
pub struct Area {
    pub label: String,
    /// (x, lower, upper); NaN breaks the band.
    pub points: Vec<(f64, f64, f64)>,
    /// Palette index; `None` = the neutral grey of normative bands.
    pub color: Option<usize>,
}

/// One chart.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Vertical lines: (label, x).
    pub events: Vec<(String, f64)>,
    /// Fixed x range (else from the data).
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range (else from the data).
    pub y_range: Option<(f64, f64)>,
    /// Bands drawn under the series.
    pub areas: Vec<Area>,
}

impl Panel {
    fn new(title: impl Into<String>, x_label: &str, y_label: &str) -> Panel {
        Panel {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            events: Vec::new(),
            x_range: None,
            y_range: None,
            areas: Vec::new(),
        }
    }
    /// A panel with nothing to show (a gap in a grid).
    pub fn blank() -> Panel {
        Panel::new("", "", "")
    }
    /// Nothing to draw.
    pub fn is_blank(&self) -> bool {
        self.series.is_empty() && self.areas.is_empty() && self.title.is_empty()
    }
    /// Runs of finite points of a band.
    pub fn area_runs(a: &Area) -> Vec<Vec<(f64, f64, f64)>> {
        let mut out = Vec::new();
        let mut cur = Vec::new();
        for &(x, lo, hi) in &a.points {
            if x.is_finite() && lo.is_finite() && hi.is_finite() {
                cur.push((x, lo, hi));
            } else if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
        }
        if !cur.is_empty() {
            out.push(cur);
        }
        out
    }
    fn push(&mut self, label: impl Into<String>, points: Vec<(f64, f64)>, color: usize, dashed: bool) {
        self.series.push(Series {
            label: label.into(),
            points,
            color,
            dashed,
        });
    }
    /// x and y bounds over the series (and events), padded a little in y.
    pub fn bounds(&self) -> ((f64, f64), (f64, f64)) {
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        let mut take = |x: f64, y: f64| {
            if x.is_finite() && y.is_finite() {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        };
        for s in &self.series {
            for &(x, y) in &s.points {
                take(x, y);
            }
        }
        for a in &self.areas {
            for &(x, lo, hi) in &a.points {
                take(x, lo);
                take(x, hi);
            }
        }
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, -1.0, 1.0);
        }
        // A flat curve (the demo's hinge knee in ab/adduction, 1e-7°) gets a unit span about
        // its level: ticks finer than the labels can print would all read "0".
        if y1 - y0 < 1e-3 {
            let m = 0.5 * (y0 + y1);
            (y0, y1) = (m - 0.5, m + 0.5);
        } else {
            let pad = 0.05 * (y1 - y0);
            y0 -= pad;
            y1 += pad;
        }
        (self.x_range.unwrap_or((x0, x1)), self.y_range.unwrap_or((y0, y1)))
    }
    /// Runs of finite points of a series (lines break at NaN).
    pub fn runs(s: &Series) -> Vec<Vec<(f64, f64)>> {
        let mut out = Vec::new();
        let mut cur = Vec::new();
        for &(x, y) in &s.points {
            if x.is_finite() && y.is_finite() {
                cur.push((x, y));
            } else if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
        }
        if !cur.is_empty() {
            out.push(cur);
        }
        out
    }
}

/// A grid of panels.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File stem for exports.
    pub key: String,
    pub title: String,
    pub panels: Vec<Panel>,
    /// Columns of the grid.
    pub columns: usize,
    /// For a figure without panels: why, and what to do about it.
    pub note: Option<String>,
}

const STRIDE: &str = "% of stride";
const STANCE: &str = "% of stance";

/// Series colours (indices into the SVG palette and the theme's `series`): the clinical
/// convention, right green and left red; the vendor's curves in colours of their own.
pub const RIGHT_COLOR: usize = 3;
pub const LEFT_COLOR: usize = 4;
pub const VENDOR_RIGHT_COLOR: usize = 5;
pub const VENDOR_LEFT_COLOR: usize = 6;
/// The independent-segment (Plug-in Gait) model's curves.
pub const SEGMENTS_RIGHT_COLOR: usize = 2;
pub const SEGMENTS_LEFT_COLOR: usize = 1;

/// Which models' curves the joint charts show (the TUI's m, g and v keys).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModelsShown {
    pub multibody: bool,
    pub segments: bool,
    pub vendor: bool,
}

impl Default for ModelsShown {
    fn default() -> Self {
        ModelsShown {
            multibody: true,
            segments: true,
            vendor: true,
        }
    }
}

/// Keep only the shown models' curves (by their labels: ", vendor", ", segments", else the
/// multibody model's).
pub fn show_models(fig: &mut Figure, shown: ModelsShown) {
    for p in &mut fig.panels {
        p.series.retain(|s| {
            if s.label.ends_with(", vendor") {
                shown.vendor
            } else if s.label.ends_with(", segments") {
                shown.segments
            } else {
                shown.multibody
            }
        });
        if !shown.multibody {
            p.areas.clear();
        }
    }
}

/// Words of `text` in lines of at most `width` characters (a longer word on a line of its
/// own); the figure titles and the TUI's help wrap with it.
pub fn wrap_words(text: &str, width: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for word in text.split_whitespace() {
        match lines.last_mut() {
            Some(l) if l.chars().count() + 1 + word.chars().count() <= width => {
                l.push(' ');
                l.push_str(word);
            }
            _ => lines.push(word.to_string()),
        }
    }
    lines
}

/// A round tick step dividing `span` into about `intervals`: 1, 2 or 5 × 10^k.
pub fn nice_step(span: f64, intervals: usize) -> f64 {
    let raw = (span / intervals.max(1) as f64).abs();
    if !raw.is_finite() || raw == 0.0 {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw * 0.999)
        .unwrap_or(10.0 * mag)
}

/// Decimals a tick label needs for its step (0.25 → 2, 20 → 0), so that neighbouring
/// ticks never read alike.
pub fn tick_decimals(step: f64) -> usize {
    let mut d = 0;
    while d < 6 && ((step * 10f64.powi(d as i32)).round() - step * 10f64.powi(d as i32)).abs() > 1e-6 {
        d += 1;
    }
    d
}

/// A tick label with the decimals its step needs (no "-0").
pub fn tick_label(v: f64, step: f64) -> String {
    let s = format!("{v:.*}", tick_decimals(step));
    if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

/// Axis bounds widened outward to round ticks: (lo, hi, step) with lo and hi multiples of a
/// round step and (hi − lo) an even number of steps, so that the ends and the middle (the
/// three labels of a terminal chart) are all round.
pub fn round_axis(lo: f64, hi: f64) -> (f64, f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return (lo, hi, nice_step(hi - lo, 2));
    }
    let step = nice_step(hi - lo, 4);
    let lo2 = (lo / step).floor() * step;
    let mut n = ((hi - lo2) / step - 1e-9).ceil().max(1.0);
    if n as i64 % 2 == 1 {
        n += 1.0;
    }
    (lo2, lo2 + n * step, step)
}

fn stride_x(r: &Results) -> Vec<f64> {
    r.motion.as_ref().map(|m| m.cycle_pct.clone()).unwrap_or_default()
}

fn toe_off(r: &Results) -> Vec<(String, f64)> {
    r.prepared
        .cycle
        .as_ref()
        .and_then(|c| c.toe_off_pct)
        .map(|p| vec![("toe off".to_string(), p)])
        .unwrap_or_default()
}

fn stride_panel(r: &Results, title: impl Into<String>, y_label: &str) -> Panel {
    let mut p = Panel::new(title, if r.stance_only() { STANCE } else { STRIDE }, y_label);
    p.events = toe_off(r);
    p.x_range = Some((0.0, 100.0));
    p
}

/// The other side's own cycle to plot beside the analysed one: the complete cycle of the
/// other foot (with kinetics when `kinetic`) starting nearest the analysed cycle.
fn own_cycle(r: &Results, kinetic: bool) -> Option<&crate::cycles::CycleRun> {
    let primary = r.prepared.cycle.as_ref().filter(|c| !c.is_stance())?;
    let other = primary.foot.other();
    r.cycles
        .iter()
        .filter(|c| c.cycle.foot == other && c.error.is_none() && (!kinetic || c.cycle.kinetics))
        .min_by(|a, b| {
            (a.cycle.start_s - primary.start_s)
                .abs()
                .total_cmp(&(b.cycle.start_s - primary.start_s).abs())
        })
}

/// A panel of a two-sided figure: the analysed side per frame; the other side on its own
/// cycle when it has one (its toe off marked too), else on the analysed stride, labelled so.
struct Sides<'a> {
    own: Option<&'a crate::cycles::CycleRun>,
    analysed: crate::trial::Side,
}

impl<'a> Sides<'a> {
    fn of(r: &'a Results, kinetic: bool) -> Sides<'a> {
        Sides {
            own: own_cycle(r, kinetic),
            analysed: r.prepared.cycle.as_ref().map_or(crate::trial::Side::Right, |c| c.foot),
        }
    }
    /// Push `side`'s series: `per_frame` on the analysed stride, or the own cycle's column.
    fn push(
        &self,
        p: &mut Panel,
        kind: crate::cycles::TableKind,
        side: crate::trial::Side,
        column: &str,
        x: &[f64],
        per_frame: impl Iterator<Item = f64>,
    ) {
        let (color, dashed) = if side == crate::trial::Side::Right {
            (RIGHT_COLOR, false)
        } else {
            (LEFT_COLOR, true)
        };
        let name = side.name();
        if side == self.analysed {
            p.push(name, zip(x, per_frame), color, dashed);
            return;
        }
        match self.own.and_then(|c| c.table(kind)).and_then(|t| t.column(column)) {
            Some(curve) => {
                let pts = curve.iter().enumerate().map(|(k, &v)| (k as f64, v)).collect();
                p.push(format!("{name} (own cycle)"), pts, color, dashed);
            }
            None => p.push(
                format!("{name} (on the {} stride)", self.analysed.name()),
                zip(x, per_frame),
                color,
                dashed,
            ),
        }
    }
    /// Toe-off lines of both sides (the other's only with its own cycle).
    fn events(&self, p: &mut Panel) {
        let Some(c) = self.own else { return };
        for e in p.events.iter_mut() {
            if e.0 == "toe off" {
                e.0 = format!("toe off, {}", self.analysed.name());
            }
        }
        if let Some(pct) = c.cycle.toe_off_pct() {
            p.events.push((format!("toe off, {}", c.cycle.foot.name()), pct));
        }
    }
    /// Vendor series only for the analysed side, or both without an own cycle.
    fn vendor_joints(&self, joints: [usize; 2]) -> Vec<(usize, usize)> {
        let sides = [crate::trial::Side::Right, crate::trial::Side::Left];
        joints
            .into_iter()
            .enumerate()
            .filter(|(i, _)| self.own.is_none() || sides[*i] == self.analysed)
            .collect()
    }
}

fn zip(x: &[f64], y: impl Iterator<Item = f64>) -> Vec<(f64, f64)> {
    x.iter().copied().zip(y).collect()
}

/// Curves of a set of cycles for the session panel.
#[derive(Debug, Clone, Default)]
pub struct SessionCurves {
    /// Per table and side.
    pub curves: std::collections::BTreeMap<(crate::cycles::TableKind, crate::trial::Side), crate::cycles::SideCurves>,
    /// Mean toe off per side (% cycle) [right, left].
    pub toe_off_pct: [Option<f64>; 2],
    /// Trials and cycles that went into it (for the title).
    pub trials: usize,
}

impl SessionCurves {
    /// These (the independent segments') curves cover every trial that `multibody` has
    /// cycles of: then they are the ones scored and drawn (the one rule of the report,
    /// gps.csv and the TUI's session view).
    pub fn covers(&self, multibody: &SessionCurves) -> bool {
        self.trials > 0 && self.trials == multibody.trials
    }
    /// These (the segments') curves with the multibody model's muscle activations: the
    /// muscles are the multibody model's alone, whichever model's joint curves are shown.
    pub fn with_muscles_of(mut self, multibody: &SessionCurves) -> SessionCurves {
        for (key, c) in &multibody.curves {
            if key.0 == crate::cycles::TableKind::Activations {
                self.curves.insert(*key, c.clone());
            }
        }
        self
    }
    /// Every cycle's curve of one variable on one side (`knee_flexion`; gaitlab's sign).
    pub fn variable(&self, table: crate::cycles::TableKind, side: crate::trial::Side, variable: &str) -> Vec<&[f64]> {
        let Some(sc) = self.curves.get(&(table, side)) else {
            return Vec::new();
        };
        let Some(ci) = sc
            .columns
            .iter()
            .position(|n| crate::cycles::column_variable(n) == variable)
        else {
            return Vec::new();
        };
        sc.cycles.iter().map(|(_, _, vals)| vals[ci].as_slice()).collect()
    }
}

/// The mean ± SD band and the mean line of `curves` (× `sign`: the clinical convention) in a
/// panel; the most cycles at any point.
fn push_band(p: &mut Panel, curves: &[&[f64]], sign: f64, label: &str, color: usize, dashed: bool) -> usize {
    let (mean, sd, n) = crate::cycles::mean_sd(curves);
    p.areas.push(Area {
        label: format!("{label} ± SD"),
        points: (0..mean.len())
            .map(|k| {
                let (a, b) = (sign * (mean[k] - sd[k]), sign * (mean[k] + sd[k]));
                (k as f64, a.min(b), a.max(b))
            })
            .collect(),
        color: Some(color),
    });
    p.push(
        label,
        mean.iter().enumerate().map(|(k, m)| (k as f64, sign * m)).collect(),
        color,
        dashed,
    );
    n.iter().copied().max().unwrap_or(0)
}

/// The clinical panel: rows pelvis, hip, knee, ankle; columns the angles' three planes, the
/// moments' three planes and the power; per side the mean ± SD band over all cycles in its
/// colour with its toe-off line, and the normative band in grey when given. Values in the
/// clinical convention of data/session/clinical_panel.csv.
pub fn session(c: &SessionCurves, normative: Option<&crate::normative::Normative>, title: &str) -> Figure {
    use crate::cycles::TableKind;
    let vars = crate::normative::panel_variables().unwrap_or_default();
    let rows = ["pelvis", "hip", "knee", "ankle"];
    let mut panels = Vec::new();
    let mut counts = [0usize; 2];
    let cols: [(TableKind, &str); 7] = [
        (TableKind::JointAngles, "sagittal"),
        (TableKind::JointAngles, "frontal"),
        (TableKind::JointAngles, "transverse"),
        (TableKind::JointMoments, "sagittal"),
        (TableKind::JointMoments, "frontal"),
        (TableKind::JointMoments, "transverse"),
        (TableKind::JointPowers, "total"),
    ];
    for row in rows {
        for (table, plane) in cols {
            let Some(v) = vars
                .iter()
                .find(|v| v.table == table && v.row == row && v.plane == plane)
            else {
                panels.push(Panel::blank());
                continue;
            };
            let (p, n) = session_panel(c, normative, v);
            counts = [counts[0].max(n[0]), counts[1].max(n[1])];
            panels.push(p);
        }
    }
    // A fifth row of muscle activations, when some cycle has them (every stride with
    // kinetics): the panel's muscles in their file order.
    let muscles: Vec<&crate::normative::PanelVariable> = vars
        .iter()
        .filter(|v| v.table == TableKind::Activations)
        .take(7)
        .collect();
    if !muscles.is_empty() && c.curves.keys().any(|(t, _)| *t == TableKind::Activations) {
        for k in 0..7 {
            match muscles.get(k) {
                Some(v) => panels.push(session_panel(c, normative, v).0),
                None => panels.push(Panel::blank()),
            }
        }
    }
    let norm = normative.map_or(String::new(), |n| {
        format!(
            "; grey: normative {}{}",
            n.source
                .file_name()
                .map_or(String::new(), |f| f.to_string_lossy().to_string()),
            n.group.as_ref().map_or(String::new(), |g| format!(" ({g})"))
        )
    });
    Figure {
        key: "session".into(),
        title: format!(
            "{title}: mean ± SD of {} right and {} left cycles ({} trial{}){norm}",
            counts[0],
            counts[1],
            c.trials,
            if c.trials == 1 { "" } else { "s" }
        ),
        panels,
        columns: 7,
        note: None,
    }
}

/// One variable of the clinical panel over a set of cycles: per side the mean ± SD band in
/// its colour and the mean line, the toe-off lines, the normative band in grey; and the
/// number of cycles per side [right, left].
pub(crate) fn session_panel(
    c: &SessionCurves,
    normative: Option<&crate::normative::Normative>,
    v: &crate::normative::PanelVariable,
) -> (Panel, [usize; 2]) {
    use crate::trial::Side;
    let table = v.table;
    let mut counts = [0usize; 2];
    let mut p = Panel::new(
        v.title.clone(),
        STRIDE,
        &format!("{} ({})", short_unit(table), table.unit()),
    );
    p.x_range = Some((0.0, 100.0));
    if let Some(b) = normative.and_then(|n| n.band(table, &v.variable)) {
        p.areas.push(Area {
            label: "normative".into(),
            points: b
                .pct
                .iter()
                .zip(b.lower.iter().zip(&b.upper))
                .map(|(&x, (&l, &u))| (x, l, u))
                .collect(),
            color: None,
        });
    }
    for (si, side) in [Side::Right, Side::Left].into_iter().enumerate() {
        let curves = c.variable(table, side, &v.variable);
        if curves.is_empty() {
            continue;
        }
        let color = if side == Side::Right { RIGHT_COLOR } else { LEFT_COLOR };
        counts[si] = push_band(&mut p, &curves, v.sign[si], side.name(), color, side == Side::Left);
    }
    for (si, side) in ["R", "L"].iter().enumerate() {
        if let Some(t) = c.toe_off_pct[si] {
            p.events.push((format!("toe off {side}"), t));
        }
    }
    (p, counts)
}

/// One variable of the clinical panel (index into data/session/clinical_panel.csv, wrapped)
/// as a one-panel figure: the TUI's session chart.
pub fn session_variable(
    c: &SessionCurves,
    normative: Option<&crate::normative::Normative>,
    index: usize,
    title: &str,
) -> Figure {
    let vars = crate::normative::panel_variables().unwrap_or_default();
    let Some(v) = vars.get(index % vars.len().max(1)) else {
        return Figure {
            key: "session".into(),
            title: title.into(),
            panels: vec![],
            columns: 1,
            note: Some("the clinical panel table (data/session/clinical_panel.csv) is missing".into()),
        };
    };
    let (p, n) = session_panel(c, normative, v);
    let note = (n == [0, 0]).then(|| {
        format!(
            "{}: no analysed cycles among the included trials (r analyses them)",
            v.title
        )
    });
    Figure {
        key: format!("session_{}", v.variable),
        title: format!("{title} · {} right, {} left cycles", n[0], n[1]),
        panels: if note.is_some() { vec![] } else { vec![p] },
        columns: 1,
        note,
    }
}

/// Curves of the cycles of analysed trials, (label, cycle runs) each, for the session panel.
pub fn session_curves(trials: &[(&str, &[crate::cycles::CycleRun])]) -> SessionCurves {
    use crate::cycles::{TableKind, side_curves};
    use crate::trial::Side;
    let mut out = SessionCurves::default();
    let mut toe: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    for (label, runs) in trials {
        let mut any = false;
        for kind in TableKind::ALL {
            for side in [Side::Right, Side::Left] {
                let s = side_curves(label, runs, kind, side);
                any |= !s.cycles.is_empty();
                out.curves.entry((kind, side)).or_default().extend(s);
            }
        }
        for c in runs.iter().filter(|c| c.error.is_none()) {
            if let Some(t) = c.cycle.toe_off_pct() {
                toe[usize::from(c.cycle.foot == Side::Left)].push(t);
            }
        }
        out.trials += usize::from(any);
    }
    let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    out.toe_off_pct = [mean(&toe[0]), mean(&toe[1])];
    out
}

/// The independent segments' (Plug-in Gait) cycles of analysed trials, (label, cycles) each,
/// as session curves; the toe-off lines are those of `toe_off_pct`.
pub fn session_curves_segments(
    trials: &[(&str, &[crate::segments::SegmentCycle])],
    toe_off_pct: [Option<f64>; 2],
) -> SessionCurves {
    use crate::cycles::{SideCurves, TableKind};
    use crate::trial::Side;
    let mut out = SessionCurves {
        toe_off_pct,
        ..Default::default()
    };
    for (label, cycles) in trials {
        let mut any = false;
        for kind in TableKind::ALL {
            for side in [Side::Right, Side::Left] {
                for c in cycles.iter().filter(|c| c.foot == side) {
                    if let Some(t) = c.tables.iter().find(|t| t.kind == kind) {
                        any = true;
                        out.curves.entry((kind, side)).or_default().extend(SideCurves {
                            columns: t.columns.clone(),
                            cycles: vec![(label.to_string(), c.label.clone(), t.values.clone())],
                        });
                    }
                }
            }
        }
        out.trials += usize::from(any);
    }
    out
}

fn short_unit(t: crate::cycles::TableKind) -> &'static str {
    match t {
        crate::cycles::TableKind::JointAngles => "angle",
        crate::cycles::TableKind::JointMoments => "moment",
        crate::cycles::TableKind::JointPowers => "power",
        crate::cycles::TableKind::Activations => "activation",
    }
}

/// Body mass used for normalisation (kg).
fn mass(r: &Results) -> f64 {
    r.dynamics
        .as_ref()
        .map(|d| d.body_mass_kg)
        .or_else(|| r.motion.as_ref().map(|m| m.calibrated.model.mass()))
        .unwrap_or(1.0)
}

/// Ground reactions per foot over the stride (% body weight).
pub fn ground_reactions(r: &Results) -> Figure {
    let x = stride_x(r);
    let frames = r.motion.as_ref().map(|m| m.frames.clone()).unwrap_or_default();
    let bw = mass(r) * crate::dynamics::GRAVITY.norm();
    // The other foot on its own cycle (the one with its stance on a plate first).
    let sides = Sides::of(r, true);
    let own = sides.own.or_else(|| own_cycle(r, false));
    let all_times: Vec<f64> = (0..r.prepared.frames).map(|k| k as f64 / r.prepared.rate_hz).collect();
    let mut panels = Vec::new();
    for (axis, name) in ["anterior (X)", "vertical (Y)", "lateral, right + (Z)"]
        .iter()
        .enumerate()
    {
        let mut p = stride_panel(r, format!("ground reaction, {name}"), "force (% BW)");
        for (si, side) in [crate::trial::Side::Right, crate::trial::Side::Left]
            .into_iter()
            .enumerate()
        {
            let f = &r.prepared.feet[si];
            let (color, dashed) = (si, si == 1);
            match own.filter(|c| c.cycle.foot == side && side != sides.analysed) {
                Some(c) => {
                    let v: Vec<f64> = f.force.iter().map(|w| 100.0 * w[axis] / bw).collect();
                    let curve = crate::cycles::normalise(&all_times, &v, c.cycle.start_s, c.cycle.end_s);
                    let pts = curve.iter().enumerate().map(|(k, &y)| (k as f64, y)).collect();
                    p.push(format!("{} (own cycle)", side.name()), pts, color, dashed);
                }
                None => p.push(
                    side.name(),
                    zip(&x, frames.iter().map(|&k| 100.0 * f.force[k][axis] / bw)),
                    color,
                    dashed,
                ),
            }
        }
        if let Some(c) = own
            && c.cycle.foot != sides.analysed
        {
            Sides {
                own: Some(c),
                analysed: sides.analysed,
            }
            .events(&mut p);
        }
        panels.push(p);
    }
    Figure {
        key: "ground_reactions".into(),
        title: "Ground reactions".into(),
        panels,
        columns: 3,
        note: None,
    }
}

/// The vendor's own series (C3D model outputs) of a quantity, joint and plane, as lines
/// labelled "right, vendor" / "left, vendor".
fn push_vendor(p: &mut Panel, r: &Results, q: crate::vendor::Quantity, joints: &[(usize, usize)], plane: usize) {
    // The analysed frames' place in the cycle: either model's (the same frames).
    let Some(x) = r
        .motion
        .as_ref()
        .map(|m| &m.cycle_pct)
        .or(r.segments.as_ref().map(|s| &s.cycle_pct))
    else {
        return;
    };
    for &(side, ji) in joints {
        if let Some(s) = r
            .vendor
            .iter()
            .find(|s| s.quantity == q && s.joint == ji && s.plane == plane)
        {
            let label = if side == 0 { "right, vendor" } else { "left, vendor" };
            let color = if side == 0 {
                VENDOR_RIGHT_COLOR
            } else {
                VENDOR_LEFT_COLOR
            };
            p.push(label, zip(x, s.values.iter().copied()), color, true);
        }
    }
}

/// The independent-segment model's series of a quantity, joint and plane (gaitlab's
/// convention), labelled "right, segments" / "left, segments"; `per_kg` divides moments.
fn push_segments(p: &mut Panel, r: &Results, q: crate::vendor::Quantity, joints: [usize; 2], plane: usize) {
    let (Some(m), Some(seg)) = (&r.motion, &r.segments) else {
        return;
    };
    let t = &m.calibrated.model.tables;
    let rows = &seg.mapping;
    for (side, ji) in joints.into_iter().enumerate() {
        let Some(row) = rows.iter().find(|row| {
            row.kind == q
                && t.joint(&row.joint) == Some(ji)
                && (q == crate::vendor::Quantity::Power || row.plane == plane)
        }) else {
            continue;
        };
        let (name, color) = if side == 0 {
            ("right", SEGMENTS_RIGHT_COLOR)
        } else {
            ("left", SEGMENTS_LEFT_COLOR)
        };
        // The other side on its own cycle, as the multibody model's curve beside it.
        let foot = if side == 0 {
            crate::trial::Side::Right
        } else {
            crate::trial::Side::Left
        };
        let analysed = r.prepared.cycle.as_ref().map_or(crate::trial::Side::Right, |c| c.foot);
        if foot != analysed {
            let kind = match q {
                crate::vendor::Quantity::Angle => crate::cycles::TableKind::JointAngles,
                crate::vendor::Quantity::Moment => crate::cycles::TableKind::JointMoments,
                crate::vendor::Quantity::Power => crate::cycles::TableKind::JointPowers,
            };
            let own = own_cycle(r, q != crate::vendor::Quantity::Angle).map(|c| c.cycle.label());
            let column = crate::segments::column_name(t, row);
            let curve = seg
                .cycles
                .iter()
                .find(|c| Some(&c.label) == own.as_ref())
                .and_then(|c| c.tables.iter().find(|tb| tb.kind == kind))
                .and_then(|tb| column.as_deref().and_then(|n| tb.column(n)));
            if let Some(v) = curve {
                let pct: Vec<f64> = (0..v.len()).map(|k| k as f64).collect();
                p.push(
                    format!("{name} (own cycle), segments"),
                    zip(&pct, v.iter().copied()),
                    color,
                    false,
                );
                continue;
            }
        }
        let Some(o) = seg.output(&row.output) else { continue };
        let (c, f) = (row.component_index(), row.sign * row.scale);
        p.push(
            format!("{name}, segments"),
            zip(&seg.cycle_pct, o.iter().map(|v| f * v[c])),
            color,
            false,
        );
    }
}

/// A joint figure of the independent segments alone (`kinematics.model = "segments"`),
/// with the vendor's curves.
fn segments_only(r: &Results, q: crate::vendor::Quantity, key: &str, title: &str) -> Figure {
    use crate::vendor::Quantity;
    let Some(seg) = &r.segments else {
        let needs = if q == Quantity::Angle {
            Needs::Motion
        } else {
            Needs::Dynamics
        };
        return empty(r, needs, key, title);
    };
    if q != Quantity::Angle && seg.dynamics.is_none() {
        return empty(r, Needs::Dynamics, key, title);
    }
    let (planes, unit) = match q {
        Quantity::Angle => (3, "angle (deg)"),
        Quantity::Moment => (3, "moment (N·m/kg)"),
        Quantity::Power => (1, "power (W/kg)"),
    };
    let mut panels = Vec::new();
    for (name, ri, li) in leg(&seg.tables) {
        for plane in 0..planes {
            let what = match q {
                Quantity::Power => "power".to_string(),
                _ => crate::vendor::PLANES[plane].to_string(),
            };
            let mut p = stride_panel(r, format!("{name} {what}"), unit);
            push_segments(&mut p, r, q, [ri, li], plane);
            push_vendor(&mut p, r, q, &[(0, ri), (1, li)], plane);
            panels.push(p);
        }
    }
    Figure {
        key: key.into(),
        title: format!("{title} (independent segments, Plug-in Gait)"),
        panels,
        columns: 3,
        note: None,
    }
}

/// Hip, knee, ankle: (name, right joint, left joint).
fn leg(t: &crate::model::ModelTables) -> [(&'static str, usize, usize); 3] {
    let n = &t.named;
    [
        ("hip", n.r_hip, n.l_hip),
        ("knee", n.r_knee, n.l_knee),
        ("ankle", n.r_ankle, n.l_ankle),
    ]
}

/// Joint angles of hip, knee and ankle, both sides (deg).
pub fn joint_angles(r: &Results) -> Figure {
    let Some(m) = &r.motion else {
        return segments_only(r, crate::vendor::Quantity::Angle, "joint_angles", "Joint angles");
    };
    let t = &m.calibrated.model.tables;
    let x = &m.cycle_pct;
    let sides = Sides::of(r, false);
    let mut panels = Vec::new();
    // The pelvis row first (its angles in the lab, on each side's own cycle).
    for dof in ["pelvis_tilt", "pelvis_list", "pelvis_rotation"] {
        let Some(c) = m.dof_names.iter().position(|d| d == dof) else {
            continue;
        };
        let mut p = stride_panel(r, dof.replace('_', " "), "angle (deg)");
        for side in [crate::trial::Side::Right, crate::trial::Side::Left] {
            let per_frame = m.coordinates.iter().map(|row| row[c]);
            sides.push(&mut p, crate::cycles::TableKind::JointAngles, side, dof, x, per_frame);
        }
        sides.events(&mut p);
        panels.push(p);
    }
    for (name, ri, li) in leg(t) {
        let j = &t.joints[ri];
        let (rk, lk) = (j.key.as_str(), t.joints[li].key.as_str());
        let words = [
            "",
            if name == "ankle" { "inversion" } else { "adduction" },
            "internal_rotation",
        ];
        let planes = if r.segments.is_some() { 3 } else { j.dof_names.len() };
        for plane in 0..planes {
            let dof = j.dof_names.get(plane).map_or(words[plane], String::as_str);
            let mut p = stride_panel(r, format!("{name} {}", dof.replace('_', " ")), "angle (deg)");
            for (key, side) in [(rk, crate::trial::Side::Right), (lk, crate::trial::Side::Left)] {
                let column = format!("{key}_{dof}");
                if let Some(c) = m.dof_names.iter().position(|d| *d == column) {
                    let per_frame = m.coordinates.iter().map(|row| row[c]);
                    sides.push(
                        &mut p,
                        crate::cycles::TableKind::JointAngles,
                        side,
                        &column,
                        x,
                        per_frame,
                    );
                }
            }
            sides.events(&mut p);
            push_segments(&mut p, r, crate::vendor::Quantity::Angle, [ri, li], plane);
            push_vendor(
                &mut p,
                r,
                crate::vendor::Quantity::Angle,
                &sides.vendor_joints([ri, li]),
                plane,
            );
            panels.push(p);
        }
    }
    Figure {
        key: "joint_angles".into(),
        title: "Pelvis and joint angles (+ flexion, adduction, internal rotation, dorsiflexion, inversion)".into(),
        panels,
        columns: 3,
        note: None,
    }
}

/// Joint moments per body mass, three planes, both sides, with the Newton–Euler right leg.
pub fn joint_moments(r: &Results) -> Figure {
    if r.motion.is_none() {
        return segments_only(r, crate::vendor::Quantity::Moment, "joint_moments", "Joint moments");
    }
    let (Some(m), Some(d)) = (&r.motion, &r.dynamics) else {
        return empty(r, Needs::Dynamics, "joint_moments", "Joint moments");
    };
    let t = &m.calibrated.model.tables;
    let kg = d.body_mass_kg;
    let x = &m.cycle_pct;
    // One sign convention per joint and plane (as the session figure labels them).
    let positive = |joint: &str, c: usize| match (joint, c) {
        ("ankle", 0) => "plantarflexor",
        (_, 0) => "extensor",
        ("ankle", 1) => "evertor",
        (_, 1) => "abductor",
        _ => "internal rotator",
    };
    let sides = Sides::of(r, true);
    let plane_keys = ["sagittal", "frontal", "transverse"];
    let mut panels = Vec::new();
    for (li, (name, ri, lj)) in leg(t).into_iter().enumerate() {
        for (c, plane) in ["sagittal", "frontal", "transverse"].iter().enumerate() {
            let mut p = stride_panel(
                r,
                format!("{name}, {plane} (+ {})", positive(name, c)),
                "moment (N·m/kg)",
            );
            for (ji, side) in [(ri, crate::trial::Side::Right), (lj, crate::trial::Side::Left)] {
                let column = format!("{}_{}", crate::cycles::joint_stem(&t.joints[ji].key), plane_keys[c]);
                let mask = &r.kinetics_mask;
                let per_frame = d
                    .frames
                    .iter()
                    .enumerate()
                    .map(|(n, f)| mask.value(n, ji, f.joints[ji].clinical[c] / kg));
                sides.push(
                    &mut p,
                    crate::cycles::TableKind::JointMoments,
                    side,
                    &column,
                    x,
                    per_frame,
                );
            }
            sides.events(&mut p);
            // Newton–Euler right leg (index: ankle 0, knee 1, hip 2).
            let ne = 2 - li;
            let rj = t.named.right_leg_distal_first()[ne];
            let pts = zip(
                x,
                d.newton_euler_clinical
                    .iter()
                    .enumerate()
                    .map(|(n, w)| r.kinetics_mask.value(n, rj, w[ne][c] / kg)),
            );
            p.push("right, Newton–Euler", pts, 0, true);
            push_segments(&mut p, r, crate::vendor::Quantity::Moment, [ri, lj], c);
            push_vendor(
                &mut p,
                r,
                crate::vendor::Quantity::Moment,
                &sides.vendor_joints([ri, lj]),
                c,
            );
            panels.push(p);
        }
    }
    Figure {
        key: "joint_moments".into(),
        title: if r.segments.is_some() {
            "Joint moments (multibody, right leg also by Newton–Euler; independent segments)"
        } else {
            "Joint moments (multibody; right leg also by Newton–Euler)"
        }
        .into(),
        panels,
        columns: 3,
        note: None,
    }
}

/// Joint powers of hip, knee and ankle, both sides (W/kg; + generation, − absorption).
pub fn joint_powers(r: &Results) -> Figure {
    if r.motion.is_none() {
        return segments_only(r, crate::vendor::Quantity::Power, "joint_powers", "Joint powers");
    }
    let (Some(m), Some(d)) = (&r.motion, &r.dynamics) else {
        return empty(r, Needs::Dynamics, "joint_powers", "Joint powers");
    };
    let t = &m.calibrated.model.tables;
    let (x, kg) = (&m.cycle_pct, d.body_mass_kg);
    let sides = Sides::of(r, true);
    let mut panels = Vec::new();
    for (name, ri, li) in leg(t) {
        let mut p = stride_panel(r, format!("{name} power"), "power (W/kg)");
        for (ji, side) in [(ri, crate::trial::Side::Right), (li, crate::trial::Side::Left)] {
            let column = format!("{}_power", crate::cycles::joint_stem(&t.joints[ji].key));
            let per_frame = d
                .frames
                .iter()
                .enumerate()
                .map(|(n, f)| r.kinetics_mask.value(n, ji, f.joints[ji].power_w / kg));
            sides.push(
                &mut p,
                crate::cycles::TableKind::JointPowers,
                side,
                &column,
                x,
                per_frame,
            );
        }
        sides.events(&mut p);
        push_segments(&mut p, r, crate::vendor::Quantity::Power, [ri, li], 0);
        push_vendor(
            &mut p,
            r,
            crate::vendor::Quantity::Power,
            &sides.vendor_joints([ri, li]),
            0,
        );
        panels.push(p);
    }
    Figure {
        key: "joint_powers".into(),
        title: "Joint powers (+ generation, − absorption)".into(),
        panels,
        columns: 3,
        note: None,
    }
}

/// Joint reaction forces of the right leg per body mass, global X, Y, Z.
pub fn joint_reactions(r: &Results) -> Figure {
    let (Some(m), Some(d)) = (&r.motion, &r.dynamics) else {
        return empty(r, Needs::Dynamics, "joint_reactions", "Joint reactions");
    };
    let t = &m.calibrated.model.tables;
    let x = &m.cycle_pct;
    let mut panels = Vec::new();
    for (name, ji, _) in leg(t) {
        let mut p = stride_panel(r, format!("right {name}, force on the distal segment"), "force (N/kg)");
        for (c, (label, color)) in [("X anterior", 0), ("Y up", 1), ("Z right", 2)].iter().enumerate() {
            p.push(
                *label,
                zip(x, d.frames.iter().map(|f| f.joints[ji].force[c] / d.body_mass_kg)),
                *color,
                false,
            );
        }
        panels.push(p);
    }
    Figure {
        key: "joint_reactions".into(),
        title: "Joint reaction forces, right leg".into(),
        panels,
        columns: 3,
        note: None,
    }
}

/// Residual force and moment on the base body.
pub fn residuals(r: &Results) -> Figure {
    let (Some(m), Some(d)) = (&r.motion, &r.dynamics) else {
        return empty(r, Needs::Dynamics, "residuals", "Base residuals");
    };
    let x = &m.cycle_pct;
    let mut f = stride_panel(r, "residual force on the pelvis", "force (N)");
    let mut mo = stride_panel(r, "residual moment about the pelvis CoM", "moment (N·m)");
    for (c, (label, color)) in [("X", 0), ("Y", 1), ("Z", 2)].iter().enumerate() {
        f.push(
            *label,
            zip(x, d.frames.iter().map(|fr| fr.residual_force[c])),
            *color,
            false,
        );
        mo.push(
            *label,
            zip(x, d.frames.iter().map(|fr| fr.residual_moment[c])),
            *color,
            false,
        );
    }
    Figure {
        key: "residuals".into(),
        title: "Base residuals (what the data leave unexplained)".into(),
        panels: vec![f, mo],
        columns: 2,
        note: None,
    }
}

/// One marker, raw vs filtered, over the whole trial (mm).
pub fn marker(r: &Results, index: usize) -> Figure {
    let Some(mk) = r.prepared.markers.get(index) else {
        return empty(r, Needs::Marker, "marker", "Marker");
    };
    let rate = r.prepared.rate_hz;
    let t: Vec<f64> = (0..mk.raw.len()).map(|k| k as f64 / rate).collect();
    let mut panels = Vec::new();
    for (c, axis) in ["X", "Y", "Z"].iter().enumerate() {
        let mut p = Panel::new(format!("{} {axis}", mk.name), "time (s)", "position (mm)");
        p.push("raw", zip(&t, mk.raw.iter().map(|v| 1000.0 * v[c])), 0, false);
        p.push("filtered", zip(&t, mk.filtered.iter().map(|v| 1000.0 * v[c])), 1, true);
        if let Some(cy) = &r.prepared.cycle {
            p.events = vec![("cycle start".into(), cy.start_s), ("cycle end".into(), cy.end_s)];
        }
        panels.push(p);
    }
    let g = &mk.gaps;
    Figure {
        key: format!("marker_{}", mk.name),
        title: format!(
            "{}: {} missing frame(s) in {} gap(s), longest {} frames",
            mk.name, g.missing_frames, g.count, g.longest_frames
        ),
        panels,
        columns: 3,
        note: None,
    }
}

/// The QA view: finding `index` with its marker's raw and filtered positions zoomed to the
/// finding (± 0.3 s), the finding's edges marked; a plate finding shows the ground reactions.
/// Every warning of a run, one per line (no chart: the TUI's warnings view wraps and
/// scrolls them).
pub fn warnings(r: &Results) -> Figure {
    let lines: Vec<String> = r
        .warnings
        .iter()
        .map(|w| format!("• [{}] {}", w.stage.name(), w.message))
        .collect();
    Figure {
        key: "warnings".into(),
        title: match lines.len() {
            0 => "No warnings".to_string(),
            n => format!("{n} warning(s) of this analysis"),
        },
        panels: Vec::new(),
        columns: 1,
        note: (!lines.is_empty()).then(|| lines.join("\n")),
    }
}

pub fn qa_finding(r: &Results, index: usize) -> Figure {
    let Some(q) = r.qa.get(index) else {
        return Figure {
            key: "qa".into(),
            title: "QA: no findings — the capture looks sound".into(),
            panels: Vec::new(),
            columns: 1,
            note: None,
        };
    };
    let title = format!("{}: {}; {}", q.channel, q.detail, q.action);
    let name = q.channel.split('/').next().unwrap_or("");
    let Some(mk) = r.prepared.markers.iter().find(|m| m.name == name) else {
        let mut f = ground_reactions(r);
        f.title = title;
        f.key = "qa".into();
        for p in f.panels.iter_mut() {
            p.events = vec![("finding".into(), q.start_s), ("end".into(), q.end_s)];
        }
        return f;
    };
    let rate = r.prepared.rate_hz;
    let (t0, t1) = (q.start_s - 0.3, q.end_s + 0.3);
    let keep = |k: usize| {
        let t = k as f64 / rate;
        (t >= t0 && t <= t1).then_some(t)
    };
    // Where the recording has samples in the finding (a spike, a jump, a swap): the recorded
    // path's departure from the repaired one, so that the fault shows at its own size (a
    // 13 mm spike on a 13 mm axis, not on the metre the marker walks). A gap: positions.
    let in_finding = |k: usize| {
        let t = k as f64 / rate;
        t >= q.start_s - 0.5 / rate && t <= q.end_s + 0.5 / rate
    };
    let recorded_in_finding = (0..mk.raw.len()).any(|k| in_finding(k) && mk.raw[k].iter().all(|v| v.is_finite()));
    let mut panels = Vec::new();
    for (c, axis) in ["X", "Y", "Z"].iter().enumerate() {
        let mut p = if recorded_in_finding {
            let mut p = Panel::new(format!("{} {axis}", mk.name), "time (s)", "recorded − repaired (mm)");
            let dev: Vec<(f64, f64)> = (0..mk.raw.len().min(mk.filtered.len()))
                .filter_map(|k| keep(k).map(|t| (t, 1000.0 * (mk.raw[k][c] - mk.filtered[k][c]))))
                .collect();
            p.push("recorded − repaired, filtered", dev, 0, false);
            p
        } else {
            let mut p = Panel::new(format!("{} {axis}", mk.name), "time (s)", "position (mm)");
            let raw: Vec<(f64, f64)> = (0..mk.raw.len())
                .filter_map(|k| keep(k).map(|t| (t, 1000.0 * mk.raw[k][c])))
                .collect();
            let fil: Vec<(f64, f64)> = (0..mk.filtered.len())
                .filter_map(|k| keep(k).map(|t| (t, 1000.0 * mk.filtered[k][c])))
                .collect();
            p.push("as recorded", raw, 0, false);
            p.push("repaired, filtered", fil, 1, true);
            p
        };
        p.events = vec![("finding".into(), q.start_s), ("end".into(), q.end_s)];
        panels.push(p);
    }
    Figure {
        key: format!("qa_{}", mk.name),
        title,
        panels,
        columns: 3,
        note: None,
    }
}

/// Muscle keys of a run.
pub fn muscle_keys(r: &Results) -> Vec<String> {
    r.muscles
        .as_ref()
        .map(|g| g.set.muscles.iter().map(|m| m.key.clone()).collect())
        .unwrap_or_default()
}

fn per_muscle(
    r: &Results,
    key: &str,
    title: &str,
    y_label: &str,
    selection: &[usize],
    value: &dyn Fn(&crate::optim::SoFrame, usize) -> f64,
) -> Figure {
    if r.optimization.is_empty() {
        return empty(r, Needs::Optimization, key, title);
    }
    let keys = muscle_keys(r);
    let x = stride_x(r);
    let mut panels = Vec::new();
    // Gaps where the muscle crosses a joint whose kinetics QA masks.
    let crossed = |mi: usize| -> &[usize] {
        r.muscles
            .as_ref()
            .and_then(|g| g.set.muscles.get(mi))
            .map_or(&[], |m| m.crossed_joints.as_slice())
    };
    for &mi in selection {
        let Some(name) = keys.get(mi) else { continue };
        let mut p = stride_panel(r, name.clone(), y_label);
        for (i, so) in r.optimization.iter().enumerate() {
            let masked = |n: usize, v: f64| {
                if r.kinetics_mask.any(n, crossed(mi)) {
                    f64::NAN
                } else {
                    v
                }
            };
            p.push(
                so.cost.key().to_uppercase(),
                zip(&x, so.frames.iter().enumerate().map(|(n, f)| masked(n, value(f, mi)))),
                i,
                i == 1,
            );
            // A whole-cycle solve: the excitation its activation lags (what EMG is scored on).
            if let (true, Some(e)) = (key == "activations", &so.excitations) {
                p.push(
                    format!("{} excitation", so.cost.key().to_uppercase()),
                    zip(&x, e.iter().enumerate().map(|(n, row)| masked(n, row[mi]))),
                    4 + i,
                    true,
                );
            }
        }
        if key == "activations" {
            p.y_range = Some((0.0, 1.05));
            // The EMG envelope of a channel standing for this muscle, normalised to its
            // peak over the cycle or to MVC (same 0–1 axis, labelled as such), dashed; below
            // the axis, on/off bars of the EMG and of each cost's activation.
            if let Some(e) = &r.emg {
                // The EMG as the scores compare it: led by the electromechanical delay.
                let delay_s = e.agreement.first().map_or(0.0, |a| a.delay_s);
                let times = r.motion.as_ref().map_or(&[][..], |m| &m.times[..]);
                let led: Vec<_> = e
                    .channels
                    .iter()
                    .filter(|c| c.muscles.contains(name))
                    .map(|c| (c, c.led_by(times, delay_s, &e.settings)))
                    .collect();
                let earlier = if delay_s > 0.0 {
                    format!(", t−{:.0} ms", delay_s * 1000.0)
                } else {
                    String::new()
                };
                for (c, (envelope, _)) in &led {
                    let by = if c.normalised_to == "mvc" { "MVC" } else { "peak" };
                    p.push(
                        format!("EMG {} (÷ {by}{earlier})", c.name),
                        zip(&x, envelope.iter().copied()),
                        3,
                        true,
                    );
                }
                let channels: Vec<_> = led.iter().map(|(c, (_, on))| (c, on)).collect();
                if let Some((c, on)) = channels.first() {
                    p.y_range = Some((-0.04 - 0.06 * r.optimization.len() as f64, 1.05));
                    let bar = |on: &[bool], y: f64| -> Vec<(f64, f64)> {
                        x.iter()
                            .zip(on)
                            .map(|(&xi, &o)| (xi, if o { y } else { f64::NAN }))
                            .collect()
                    };
                    p.push(format!("EMG {} on", c.name), bar(on, -0.03), 3, false);
                    let rate = r
                        .motion
                        .as_ref()
                        .filter(|m| m.times.len() > 1)
                        .map(|m| (m.times.len() - 1) as f64 / (m.times[m.times.len() - 1] - m.times[0]))
                        .unwrap_or(100.0);
                    let min_on = (e.settings.min_on_s * rate).round().max(1.0) as usize;
                    for (i, so) in r.optimization.iter().enumerate() {
                        let act =
                            crate::emg::normalise(&so.frames.iter().map(|f| f.activations[mi]).collect::<Vec<_>>());
                        let on = crate::emg::on_off(&act, e.settings.threshold, min_on);
                        p.push(
                            format!("{} on", so.cost.key().to_uppercase()),
                            bar(&on, -0.09 - 0.06 * i as f64),
                            i,
                            false,
                        );
                    }
                }
            }
        }
        panels.push(p);
    }
    Figure {
        key: key.into(),
        title: title.into(),
        panels,
        columns: if selection.len() > 4 { 6 } else { selection.len().max(1) },
        note: None,
    }
}

/// Activations of the selected muscles, every cost overlaid.
pub fn activations(r: &Results, selection: &[usize]) -> Figure {
    per_muscle(
        r,
        "activations",
        "Muscle activations",
        "activation",
        selection,
        &|f, m| f.activations[m],
    )
}

/// Fibre forces F_CE + F_PE of the selected muscles.
pub fn muscle_forces(r: &Results, selection: &[usize]) -> Figure {
    per_muscle(
        r,
        "muscle_forces",
        "Muscle forces (fibre, active + passive)",
        "force (N)",
        selection,
        &|f, m| f.fibre_force_n[m],
    )
}

/// Moment arms of the selected muscles about every right-leg DOF they cross (mm).
pub fn moment_arms(r: &Results, selection: &[usize]) -> Figure {
    let (Some(g), Some(_)) = (&r.muscles, &r.motion) else {
        return empty(r, Needs::Motion, "moment_arms", "Moment arms");
    };
    let x = stride_x(r);
    let mut panels = Vec::new();
    for &mi in selection {
        let Some(mu) = g.set.muscles.get(mi) else { continue };
        let mut p = stride_panel(r, mu.key.clone(), "moment arm (mm)");
        let mut color = 0;
        for (k, d) in g.dofs.iter().enumerate() {
            if g.crosses(mi, k) {
                let label = d.name.trim_start_matches("r_").replace('_', " ");
                p.push(
                    label,
                    zip(&x, g.frames.iter().map(|f| 1000.0 * f.moment_arms_m[(k, mi)])),
                    color,
                    false,
                );
                color += 1;
            }
        }
        panels.push(p);
    }
    Figure {
        key: "moment_arms".into(),
        title: "Moment arms (+ when shortening the muscle increases the clinical angle)".into(),
        panels,
        columns: if selection.len() > 4 { 6 } else { selection.len().max(1) },
        note: None,
    }
}

/// How a compliant-tendon iteration ended, for a status title: whether it settled, in how
/// many passes, and how far its tendon forces are from the fibre–tendon equilibrium.
fn tendon_summary(t: &crate::optim::static_opt::TendonIterations) -> String {
    let settled = if t.converged { "settled" } else { "not settled" };
    let off = t
        .largest_residual_f0
        .map(|r| format!(", ≤ {r:.2} F0 off equilibrium"))
        .unwrap_or_default();
    format!("tendons {settled} in {} passes{off}", t.passes)
}

/// How a whole-cycle solve went, for a status title: its passes (settled or not), the legs
/// wrapped periodically, and the frames decoupled at a marker jump.
fn cycle_summary(c: &crate::optim::CycleReport) -> String {
    let passes = match (c.passes, c.settled, c.failed_pass) {
        (n, _, Some(failed)) => format!("pass {n} {failed}, pass {} kept", n - 1),
        (1, _, None) => "1 pass".to_string(),
        (n, true, None) => format!("{n} passes, settled"),
        (n, false, None) => format!("{n} passes, not settled"),
    };
    let wrapped = match c.periodic_legs.as_slice() {
        [] => "ends free".to_string(),
        [leg] => format!("{leg} leg wrapped"),
        _ => "both legs wrapped".to_string(),
    };
    let decoupled = match c.decoupled_frames {
        0 => String::new(),
        n => format!(", {n} frames decoupled"),
    };
    format!("whole cycle, {passes}, {wrapped}{decoupled}")
}

/// Static-optimization status: reserve torques per DOF, one panel per cost.
pub fn so_status(r: &Results) -> Figure {
    let (Some(g), Some(_)) = (&r.muscles, &r.motion) else {
        return empty(r, Needs::Optimization, "so_status", "Optimization status");
    };
    let x = stride_x(r);
    let mut panels = Vec::new();
    // The whole-cycle solve and the compliant tendons' iterations, said once in the figure's
    // title (a panel's is short).
    let mut notes: Vec<(String, String)> = Vec::new();
    for so in &r.optimization {
        let n_res = so.count(crate::optim::SoStatus::SolvedWithReserves);
        let n_inf = so.count(crate::optim::SoStatus::Infeasible) + so.count(crate::optim::SoStatus::SolverFailure);
        let mut p = stride_panel(
            r,
            format!(
                "{}: {} solved, {n_res} with reserves, {n_inf} infeasible/failed",
                so.cost.key().to_uppercase(),
                so.count(crate::optim::SoStatus::Solved)
            ),
            "reserve torque (N·m)",
        );
        for (k, d) in g.dofs.iter().enumerate() {
            p.push(
                d.name.trim_start_matches("r_").replace('_', " "),
                zip(
                    &x,
                    so.frames.iter().map(|f| {
                        if f.activations[0].is_nan() {
                            f64::NAN
                        } else {
                            f.reserve_nm[k]
                        }
                    }),
                ),
                k,
                false,
            );
        }
        // A clean run: say so, on a fixed axis, instead of magnifying rounding noise.
        let largest = p
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|(_, y)| y.abs()))
            .filter(|y| y.is_finite())
            .fold(0.0, f64::max);
        // (The solver leaves reserves of a few hundredths of a N·m where none is needed:
        // the status says none was used.)
        if n_res == 0 && n_inf == 0 && largest < 0.5 {
            p.title = format!(
                "{}: {} frames solved, no reserves used",
                so.cost.key().to_uppercase(),
                so.count(crate::optim::SoStatus::Solved) + n_res
            );
            p.y_range = Some((-1.0, 1.0));
        }
        let said: Vec<String> = so
            .cycle
            .as_ref()
            .map(cycle_summary)
            .into_iter()
            .chain(so.tendon.as_ref().map(tendon_summary))
            .collect();
        if !said.is_empty() {
            notes.push((so.cost.key().to_uppercase(), said.join("; ")));
        }
        // Infeasible frames as events.
        let mut inf: Vec<(String, f64)> = so
            .frames
            .iter()
            .zip(&x)
            .filter(|(f, _)| f.status == crate::optim::SoStatus::Infeasible)
            .map(|(_, &p)| ("infeasible".to_string(), p))
            .collect();
        p.events.append(&mut inf);
        panels.push(p);
    }
    let mut title = "Static optimization: reserves and infeasible frames".to_string();
    match notes.as_slice() {
        [] => {}
        [(_, t)] => title.push_str(&format!("; {t}")),
        many => {
            let each: Vec<String> = many.iter().map(|(cost, t)| format!("{cost} {t}")).collect();
            title.push_str(&format!("; {}", each.join("; ")));
        }
    }
    Figure {
        key: "so_status".into(),
        title,
        panels,
        columns: 1,
        note: None,
    }
}

/// What a view needs that this run lacks, and what to do about it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Needs {
    Marker,
    Motion,
    Dynamics,
    Optimization,
}

fn empty(r: &Results, needs: Needs, key: &str, title: &str) -> Figure {
    let note = if needs == Needs::Marker {
        "the trial has no markers".to_string()
    } else if r.protocol.is_none() {
        "no marker protocol: add `protocol = \"…\"` under [markers] in the manifest or pass --protocol (lbl44, opensim-gait2354, rajagopal2016, or your own in data/protocols)".to_string()
    } else if r.motion.is_none() {
        "the kinematics did not run: see the warnings (`gaitlab check`)".to_string()
    } else if needs >= Needs::Dynamics && r.dynamics.is_none() {
        match &r.preflight.kinetics.why_not {
            Some(why) if why.starts_with("no force data") => {
                "no force data: inverse dynamics needs ground reactions ([forces] file = … in the manifest)".to_string()
            }
            Some(why) => format!("no kinetics: {why}"),
            None => "the inverse dynamics did not run: see the warnings".to_string(),
        }
    } else if needs == Needs::Optimization && r.optimization.is_empty() {
        "static optimization not run: choose a cost (sinmf, ciams, both) in the settings pane or with --cost"
            .to_string()
    } else {
        "nothing to show for this run".to_string()
    };
    Figure {
        key: key.into(),
        title: format!("{title}: not available for this run"),
        panels: Vec::new(),
        columns: 1,
        note: Some(note),
    }
}

/// The EMG of one channel (index into `emg.traces`): raw, band-passed and envelope over
/// the record (decimated: min/max per bin), the analysed cycle marked, the on bars below
/// the envelope.
pub fn emg(r: &Results, channel: usize) -> Figure {
    let Some(e) = r.emg.as_ref().filter(|e| !e.traces.is_empty()) else {
        let mut f = empty(r, Needs::Motion, "emg", "EMG");
        if r.motion.is_some() {
            f.note =
                Some("no EMG: name it in the manifest ([emg] file = …, docs/formats.md), or see the warnings".into());
        }
        return f;
    };
    let t = &e.traces[channel.min(e.traces.len() - 1)];
    let side = match t.side {
        Some(crate::trial::Side::Left) => " (left)",
        Some(crate::trial::Side::Right) => " (right)",
        None => "",
    };
    let mut events = Vec::new();
    if let Some(m) = &r.motion
        && let (Some(a), Some(b)) = (m.times.first(), m.times.last())
    {
        events = vec![("cycle".to_string(), *a), ("cycle end".to_string(), *b)];
    }
    let s = &e.settings;
    let mv = |v: &[f64]| zip(&t.time_s, v.iter().map(|x| 1000.0 * x));
    // Surface EMG is under ~5 mV at the skin: larger values are the amplifier's output as
    // the recorder stored it (an ANC stores A/D counts: counts · range / 2^(bits − 1)); the
    // gain is not in the file, so it is not applied, and the axis says so.
    let peak_mv = t
        .raw_v
        .iter()
        .map(|x| 1000.0 * x.abs())
        .filter(|x| x.is_finite())
        .fold(0.0, f64::max);
    let (unit, scale_note) = if peak_mv > 20.0 {
        (
            "mV (amplifier output)",
            " — in mV as the recorder stored them: the amplifier's output, its gain not in the file and not applied",
        )
    } else {
        ("mV", "")
    };
    let mut panels = Vec::new();
    for (title, v, color) in [
        (format!("{} {}{side}: raw", t.name, t.label), &t.raw_v, 0),
        (
            format!("band-passed {}–{} Hz", s.highpass_hz, s.lowpass_hz),
            &t.band_v,
            1,
        ),
        (
            format!("envelope (rectified, {} Hz low-pass)", s.envelope_hz),
            &t.envelope_v,
            3,
        ),
    ] {
        let mut p = Panel::new(title, "time (s)", unit);
        p.push(t.name.clone(), mv(v), color, false);
        p.events = events.clone();
        panels.push(p);
    }
    // On bars under the envelope, at the analysed frames.
    if let (Some(c), Some(m), Some(p)) = (
        e.channels.iter().find(|c| c.name == t.name),
        &r.motion,
        panels.last_mut(),
    ) {
        let peak = t.envelope_v.iter().copied().fold(0.0, f64::max) * 1000.0;
        p.push(
            "on",
            m.times
                .iter()
                .zip(&c.on)
                .map(|(&x, &o)| (x, if o { -0.05 * peak } else { f64::NAN }))
                .collect(),
            2,
            false,
        );
    }
    Figure {
        key: format!("emg_{}", t.name),
        title: format!("EMG {} (one of {} channels){scale_note}", t.name, e.traces.len()),
        panels,
        columns: 1,
        note: None,
    }
}

/// Every publication figure of a run (the SVG export set).
/// The muscles by the most distal joint each crosses: ankle (the triceps surae, the
/// dorsiflexors, the evertors), knee (the hamstrings, rectus femoris, the vasti), hip (the
/// rest); indices into [`muscle_keys`]. Empty groups are left out.
pub fn muscle_groups(r: &Results) -> Vec<(&'static str, Vec<usize>)> {
    let (Some(g), Some(m)) = (&r.muscles, &r.motion) else {
        return Vec::new();
    };
    let joints = &m.calibrated.model.tables.joints;
    let mut groups: Vec<(&'static str, Vec<usize>)> = vec![("hip", vec![]), ("knee", vec![]), ("ankle", vec![])];
    for (mi, mu) in g.set.muscles.iter().enumerate() {
        let crosses = |what: &str| {
            mu.crossed_joints
                .iter()
                .any(|&j| joints.get(j).is_some_and(|jt| jt.key.ends_with(what)))
        };
        let group = if crosses("_ankle") {
            2
        } else if crosses("_knee") {
            1
        } else {
            0
        };
        groups[group].1.push(mi);
    }
    groups.retain(|(_, v)| !v.is_empty());
    groups
}

pub fn all_figures(r: &Results) -> Vec<Figure> {
    let all: Vec<usize> = (0..muscle_keys(r).len()).collect();
    let mut v = vec![ground_reactions(r), joint_angles(r)];
    if r.dynamics.is_some() {
        v.extend([joint_moments(r), joint_powers(r), joint_reactions(r), residuals(r)]);
    } else if r.segments.as_ref().is_some_and(|s| s.dynamics.is_some()) {
        v.extend([joint_moments(r), joint_powers(r)]);
    }
    if r.muscles.is_some() {
        v.push(moment_arms(r, &all));
    }
    if !r.optimization.is_empty() {
        v.extend([activations(r, &all), muscle_forces(r, &all), so_status(r)]);
        // The same by group, each a size a journal page holds.
        for (group, selection) in muscle_groups(r) {
            let mut a = activations(r, &selection);
            a.key = format!("activations_{group}");
            a.title = format!("Muscle activations: {group} muscles");
            // Two columns: 163 mm at the natural size, a journal's double column.
            a.columns = 2;
            let mut f = muscle_forces(r, &selection);
            f.columns = 2;
            f.key = format!("muscle_forces_{group}");
            f.title = format!("Muscle forces (fibre, active + passive): {group} muscles");
            v.extend([a, f]);
        }
    }
    if let Some(e) = &r.emg {
        v.extend((0..e.traces.len()).map(|k| emg(r, k)));
    }
    v.retain(|f| !f.panels.is_empty());
    v
}

/// The clinical panel's variables of one table as a figure of `columns` columns (mean ± SD
/// per side on its own cycles, toe-off lines, the normative band): the report's kinematic,
/// kinetic and power figures.
pub fn session_table(
    c: &SessionCurves,
    normative: Option<&crate::normative::Normative>,
    table: crate::cycles::TableKind,
    columns: usize,
    title: &str,
) -> Figure {
    let vars = crate::normative::panel_variables().unwrap_or_default();
    let panels: Vec<Panel> = vars
        .iter()
        .filter(|v| v.table == table)
        .map(|v| session_panel(c, normative, v).0)
        .collect();
    Figure {
        key: format!("session_{}", table.key()),
        title: title.into(),
        panels,
        columns,
        note: None,
    }
}

/// Per variable, the spans where SPM found two sets to differ: (start %, end %, p).
pub type SpmSpans<'a> = dyn Fn(&str) -> Vec<(f64, f64, f64)> + 'a;

/// Two sets of cycles compared on one side: per variable of `table`, each set's mean ± SD
/// band and mean line, and the spans where SPM found the sets to differ (`spans`, per
/// variable: (start %, end %, p)) as event lines.
pub fn compare_table(
    sets: [(&str, &SessionCurves); 2],
    side: crate::trial::Side,
    table: crate::cycles::TableKind,
    spans: &SpmSpans,
    title: &str,
) -> Figure {
    let vars = crate::normative::panel_variables().unwrap_or_default();
    let mut panels = Vec::new();
    for v in vars.iter().filter(|v| v.table == table) {
        let mut p = Panel::new(
            v.title.clone(),
            STRIDE,
            &format!("{} ({})", short_unit(table), table.unit()),
        );
        p.x_range = Some((0.0, 100.0));
        for (i, (label, c)) in sets.iter().enumerate() {
            let curves = c.variable(table, side, &v.variable);
            if curves.is_empty() {
                continue;
            }
            let color = if i == 0 { RIGHT_COLOR } else { LEFT_COLOR };
            push_band(&mut p, &curves, v.sign[side.index()], label, color, i == 1);
        }
        for (a, b, pv) in spans(&v.variable) {
            let label = if pv < 0.001 {
                "SPM p<0.001".to_string()
            } else {
                format!("SPM p={pv:.3}")
            };
            p.events.push((label, a));
            p.events.push((String::new(), b));
        }
        panels.push(p);
    }
    Figure {
        key: format!("compare_{}_{}", table.key(), side.name()),
        title: title.into(),
        panels,
        columns: 3,
        note: None,
    }
}
