//! Line charts: series on linear or log axes, vertical markers, shaded intervals, legend
//! and notes.
//!
//! Layout, in order: the title; a row of marker and interval labels above the frame (each
//! joined to its line by a leader, so close markers such as t10 and t90 never overlap);
//! the frame with a light grid; tick labels and axis labels; the legend and notes boxes in
//! the corner that hides the fewest data, or outside on the right when every corner would
//! hide some.

use std::path::Path;

use plotters::style::{Color, RGBAColor};

use super::canvas::{
    check_size, max_width, new_buffer, text_width, write_png, Align, Canvas, Rect, VAlign,
};
use super::theme::{
    ensure_fonts, palette, rgb, BACKGROUND, BOX_EDGE, FAINT, FRAME, GRID, GRID_MINOR, LABEL,
    MARKER, PAD, SMALL, SPAN, SPAN_TEXT, TEXT, TICK, TICK_LEN, TICK_TEXT, TITLE,
};
use super::ticks::{self, Scale, Tick};
use crate::error::{Error, Result};

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SeriesKind {
    /// A solid line through the points.
    #[default]
    Line,
    /// A dashed line through the points.
    Dashed,
    /// Markers at the points, no line; successive `Points` series get different marker
    /// shapes (circle, square, triangle, diamond) as well as colours.
    Points,
    /// A histogram outline: `x` are the `n + 1` bin edges, `y` the `n` counts. The outline
    /// starts and ends on zero (on the bottom of a log axis).
    Step,
    /// A thin translucent line, for many traces at once (e.g. 100 point traces). A faint
    /// series without a colour is grey and does not use up a palette colour; it gets a
    /// legend entry only if labelled, one for all faint series sharing that label.
    Faint,
}

/// One data series of a [`LineChart`].
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// Legend text; empty for no legend entry.
    pub label: String,
    /// Abscissae, in the units of the x-axis label.
    pub x: Vec<f64>,
    /// Ordinates, in the units of the y-axis label; a NaN breaks a line.
    pub y: Vec<f64>,
    /// How it is drawn.
    pub kind: SeriesKind,
    /// Index into [`super::palette`]; `None` takes the next unused palette colour.
    pub colour: Option<usize>,
    /// Line width or marker radius in px; `None` for the theme's (3 px lines, 1 px faint
    /// lines, 2 px steps, 5 px markers).
    pub width: Option<u32>,
}

impl Series {
    /// A series of `kind` with the theme's colour and width.
    pub fn new(kind: SeriesKind, label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        Series {
            label: label.into(),
            x,
            y,
            kind,
            colour: None,
            width: None,
        }
    }
    /// This series with palette colour `index`.
    pub fn colour(mut self, index: usize) -> Self {
        self.colour = Some(index);
        self
    }
    /// This series with line width (or marker radius) `px`.
    pub fn width(mut self, px: u32) -> Self {
        self.width = Some(px);
        self
    }
}

/// One axis of a [`LineChart`].
#[derive(Debug, Clone, Default)]
pub struct Axis {
    /// Label with its unit, e.g. `"time (ns)"`.
    pub label: String,
    /// Logarithmic (base 10); every value on it must be positive.
    pub log: bool,
    /// Shown range (low, high); `None` takes the data (with markers and spans) plus a
    /// margin. A histogram's counts axis starts at zero.
    pub range: Option<(f64, f64)>,
}

impl Axis {
    /// A linear axis fitted to the data.
    pub fn linear(label: impl Into<String>) -> Self {
        Axis {
            label: label.into(),
            log: false,
            range: None,
        }
    }
    /// A log axis fitted to the data.
    pub fn log(label: impl Into<String>) -> Self {
        Axis {
            label: label.into(),
            log: true,
            range: None,
        }
    }
    /// This axis with a fixed range.
    pub fn range(mut self, low: f64, high: f64) -> Self {
        self.range = Some((low, high));
        self
    }
}

/// A short text beside a data point (e.g. the setting a point of a Pareto plot stands
/// for), placed around the point where it overlaps no other label, marker, legend or notes
/// box, with a leader line when it had to move away from its point.
#[derive(Debug, Clone, Default)]
pub struct PointLabel {
    /// Position on the x axis.
    pub x: f64,
    /// Position on the y axis.
    pub y: f64,
    /// The text.
    pub text: String,
}

/// A vertical line at `x` with a short label above the frame, e.g. `"arrival"`, `"t10"`.
#[derive(Debug, Clone, Default)]
pub struct Marker {
    /// Position on the x axis.
    pub x: f64,
    /// Short label.
    pub label: String,
}

/// A shaded x-interval with a label above the frame, e.g. the plateau window.
#[derive(Debug, Clone, Default)]
pub struct Span {
    /// Start on the x axis.
    pub from: f64,
    /// End on the x axis.
    pub to: f64,
    /// Short label.
    pub label: String,
}

/// Where a legend (or the notes box) goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LegendPos {
    /// The inside corner hiding the fewest data; outside on the right if every corner
    /// would hide some.
    #[default]
    Auto,
    /// Inside, top left.
    TopLeft,
    /// Inside, top right.
    TopRight,
    /// Inside, bottom left.
    BottomLeft,
    /// Inside, bottom right.
    BottomRight,
    /// Outside the frame, on the right.
    Outside,
    /// Not drawn.
    Hidden,
}

/// A line chart (also scatter plots with a fitted line, histograms, log–log power laws).
#[derive(Debug, Clone)]
pub struct LineChart {
    /// Title above the chart; may be empty.
    pub title: String,
    /// Horizontal axis.
    pub x: Axis,
    /// Vertical axis.
    pub y: Axis,
    /// Series, drawn in order within three layers: faint series at the bottom, then
    /// lines and steps, then points on top.
    pub series: Vec<Series>,
    /// Vertical marker lines.
    pub vlines: Vec<Marker>,
    /// Shaded x-intervals.
    pub spans: Vec<Span>,
    /// Lines of text in a box, e.g. a fitted equation `"Us = 2900 + 1.49 up (m/s)"`.
    pub notes: Vec<String>,
    /// Legend placement; a legend is drawn when there are two or more entries, or one
    /// entry and an explicit position.
    pub legend: LegendPos,
    /// Notes box placement (`Auto` avoids the legend and the data).
    pub notes_pos: LegendPos,
    /// Labels beside data points (drawn last).
    pub labels: Vec<PointLabel>,
    /// Image size in px (width, height); at least 320×240.
    pub size: (u32, u32),
}

impl Default for LineChart {
    fn default() -> Self {
        LineChart {
            title: String::new(),
            x: Axis::default(),
            y: Axis::default(),
            series: Vec::new(),
            vlines: Vec::new(),
            spans: Vec::new(),
            notes: Vec::new(),
            legend: LegendPos::Auto,
            notes_pos: LegendPos::Auto,
            labels: Vec::new(),
            size: (1000, 700),
        }
    }
}

/// A series resolved against the theme.
struct Styled<'a> {
    s: &'a Series,
    colour: [u8; 3],
    width: u32,
    shape: usize,
}

const MARKER_SHAPES: usize = 4;

fn validate(chart: &LineChart) -> Result<Vec<Styled<'_>>> {
    check_size("line chart", chart.size, (320, 240))?;
    if chart.series.is_empty() {
        return Err(Error::invalid(
            "line chart",
            "no series to draw; give at least one series",
        ));
    }
    for (axis, name) in [(&chart.x, "x"), (&chart.y, "y")] {
        if let Some((lo, hi)) = axis.range {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(Error::invalid(
                    format!("{name} axis range"),
                    format!("({lo}, {hi}); need finite low < high"),
                ));
            }
            if axis.log && lo <= 0.0 {
                return Err(Error::invalid(
                    format!("{name} axis range"),
                    format!("({lo}, {hi}) on a log axis; both ends must be positive"),
                ));
            }
        }
    }
    let mut next_colour = 0usize;
    let mut next_shape = 0usize;
    let mut out = Vec::with_capacity(chart.series.len());
    for (i, s) in chart.series.iter().enumerate() {
        let name = if s.label.is_empty() {
            format!("series {i}")
        } else {
            format!("series {i} ({:?})", s.label)
        };
        let expected_x = if s.kind == SeriesKind::Step {
            s.y.len() + 1
        } else {
            s.y.len()
        };
        if s.y.is_empty() {
            return Err(Error::invalid(name, "no points"));
        }
        if s.x.len() != expected_x {
            let what = if s.kind == SeriesKind::Step {
                "a step series needs one more bin edge (x) than counts (y)"
            } else {
                "x and y must have the same length"
            };
            return Err(Error::invalid(
                name,
                format!("{} x values and {} y values: {what}", s.x.len(), s.y.len()),
            ));
        }
        if !s.x.iter().chain(&s.y).any(|v| v.is_finite()) {
            return Err(Error::invalid(name, "no finite values"));
        }
        for (axis, vals, an) in [(&chart.x, &s.x, "x"), (&chart.y, &s.y, "y")] {
            if axis.log {
                if let Some(v) = vals.iter().find(|v| v.is_finite() && **v <= 0.0) {
                    return Err(Error::invalid(
                        name,
                        format!(
                            "{an} value {v} on a log axis; every value must be positive \
                             (use NaN to leave a point out)"
                        ),
                    ));
                }
            }
        }
        if s.kind == SeriesKind::Step && chart.y.log {
            return Err(Error::invalid(
                name,
                "a step (histogram) series starts from zero, which a log y axis cannot show",
            ));
        }
        let colour = match (s.colour, s.kind) {
            (Some(c), _) => palette(c),
            (None, SeriesKind::Faint) => FAINT,
            (None, _) => {
                next_colour += 1;
                palette(next_colour - 1)
            }
        };
        let shape = if s.kind == SeriesKind::Points {
            next_shape += 1;
            (next_shape - 1) % MARKER_SHAPES
        } else {
            0
        };
        let width = s.width.unwrap_or(match s.kind {
            SeriesKind::Line | SeriesKind::Dashed => 3,
            SeriesKind::Step => 2,
            SeriesKind::Faint => 1,
            SeriesKind::Points => 5,
        });
        out.push(Styled {
            s,
            colour,
            width,
            shape,
        });
    }
    for m in &chart.vlines {
        if !m.x.is_finite() || (chart.x.log && m.x <= 0.0) {
            return Err(Error::invalid(
                format!("marker {:?}", m.label),
                format!("x = {} is not a finite position on the x axis", m.x),
            ));
        }
    }
    for s in &chart.spans {
        if !(s.from.is_finite() && s.to.is_finite())
            || (chart.x.log && (s.from <= 0.0 || s.to <= 0.0))
        {
            return Err(Error::invalid(
                format!("span {:?}", s.label),
                format!("({}, {}) is not an interval on the x axis", s.from, s.to),
            ));
        }
    }
    Ok(out)
}

/// The shown ranges of both axes.
fn ranges(chart: &LineChart, styled: &[Styled]) -> Result<((f64, f64), (f64, f64))> {
    let xs = styled
        .iter()
        .flat_map(|s| s.s.x.iter().copied())
        .chain(chart.vlines.iter().map(|m| m.x))
        .chain(chart.spans.iter().flat_map(|s| [s.from, s.to]));
    let x = match chart.x.range {
        Some(r) => r,
        None => {
            let (lo, hi) = ticks::finite_range(xs, chart.x.log)
                .ok_or_else(|| Error::invalid("line chart", "no finite x values"))?;
            ticks::pad_range(lo, hi, chart.x.log, 0.02)
        }
    };
    let y = match chart.y.range {
        Some(r) => r,
        None => {
            let (lo, hi) = ticks::finite_range(
                styled.iter().flat_map(|s| s.s.y.iter().copied()),
                chart.y.log,
            )
            .ok_or_else(|| Error::invalid("line chart", "no finite y values"))?;
            let has_step = styled.iter().any(|s| s.s.kind == SeriesKind::Step);
            if has_step && lo >= 0.0 {
                // Counts: the axis starts at zero.
                let (_, h) = ticks::pad_range(0.0, hi, false, 0.05);
                (0.0, h)
            } else {
                ticks::pad_range(lo, hi, chart.y.log, 0.05)
            }
        }
    };
    Ok((x, y))
}

/// A label above the frame: text, where its leader starts on the frame, where the label
/// is centred.
struct TopLabel {
    text: String,
    value: f64,
    anchor_x: f64,
    centre_x: f64,
    row: usize,
    width: f64,
    colour: [u8; 3],
}

struct Layout {
    plot: Rect,
    xs: Scale,
    ys: Scale,
    xticks: Vec<Tick>,
    yticks: Vec<Tick>,
    top_labels: Vec<TopLabel>,
}

const LABEL_ROW: f64 = 19.0 * 1.15;
const LEADER: f64 = 12.0;
const TICK_GAP: f64 = 6.0;

/// Place labels of desired centres in rows above the frame without overlap: labels in a
/// row are packed into clusters, each cluster centred on the mean of its desired centres
/// (as in label-repel layouts), then kept inside `[lo, hi]`.
fn place_row(items: &mut [&mut TopLabel], lo: f64, hi: f64, gap: f64) {
    items.sort_by(|a, b| a.anchor_x.total_cmp(&b.anchor_x));
    // clusters: (first index, last index, left edge)
    let mut clusters: Vec<(usize, usize, f64)> = Vec::new();
    let width_of = |items: &[&mut TopLabel], a: usize, b: usize| -> f64 {
        items[a..=b].iter().map(|i| i.width).sum::<f64>() + gap * (b - a) as f64
    };
    let ideal_left = |items: &[&mut TopLabel], a: usize, b: usize| -> f64 {
        let mut off = 0.0;
        let mut sum = 0.0;
        for it in &items[a..=b] {
            sum += it.anchor_x - (off + it.width / 2.0);
            off += it.width + gap;
        }
        sum / (b - a + 1) as f64
    };
    for i in 0..items.len() {
        clusters.push((i, i, ideal_left(items, i, i)));
        while clusters.len() >= 2 {
            let n = clusters.len();
            let (a0, b0, l0) = clusters[n - 2];
            let (_, b1, l1) = clusters[n - 1];
            if l0 + width_of(items, a0, b0) + gap > l1 {
                clusters.pop();
                clusters.pop();
                clusters.push((a0, b1, ideal_left(items, a0, b1)));
            } else {
                break;
            }
        }
    }
    // Keep inside the bounds: push right from the left bound, then left from the right.
    let mut lefts: Vec<f64> = Vec::with_capacity(clusters.len());
    let mut min_left = lo;
    for &(a, b, l) in &clusters {
        let l = l.max(min_left);
        lefts.push(l);
        min_left = l + width_of(items, a, b) + gap;
    }
    let mut max_right = hi;
    for (k, &(a, b, _)) in clusters.iter().enumerate().rev() {
        let w = width_of(items, a, b);
        lefts[k] = lefts[k].min(max_right - w);
        max_right = lefts[k] - gap;
    }
    for (k, &(a, b, _)) in clusters.iter().enumerate() {
        let mut x = lefts[k];
        for it in items[a..=b].iter_mut() {
            it.centre_x = x + it.width / 2.0;
            x += it.width + gap;
        }
    }
}

fn layout(
    chart: &LineChart,
    x_range: (f64, f64),
    y_range: (f64, f64),
    outside_w: f64,
) -> Result<Layout> {
    let (w, h) = (f64::from(chart.size.0), f64::from(chart.size.1));
    let title_h = if chart.title.is_empty() {
        0.0
    } else {
        TITLE.size + 10.0
    };
    let ylabel_w = if chart.y.label.is_empty() {
        0.0
    } else {
        LABEL.size + 10.0
    };
    let xlabel_h = if chart.x.label.is_empty() {
        0.0
    } else {
        LABEL.size + 8.0
    };
    let bottom = TICK_LEN + TICK_GAP + TICK.size + 4.0 + xlabel_h + PAD;
    let mut labels: Vec<TopLabel> = Vec::new();
    // Only what is inside the shown x range gets a label; a span is labelled at the middle
    // of its visible part.
    let (x_lo, x_hi) = (x_range.0.min(x_range.1), x_range.0.max(x_range.1));
    let mid = |a: f64, b: f64| {
        if chart.x.log {
            10f64.powf(0.5 * (a.log10() + b.log10()))
        } else {
            0.5 * (a + b)
        }
    };
    for m in chart.vlines.iter().filter(|m| m.x >= x_lo && m.x <= x_hi) {
        labels.push(TopLabel {
            text: m.label.clone(),
            value: m.x,
            anchor_x: 0.0,
            centre_x: 0.0,
            row: 0,
            width: text_width(&m.label, SMALL)?,
            colour: MARKER,
        });
    }
    for s in &chart.spans {
        let (a, b) = (s.from.min(s.to).max(x_lo), s.from.max(s.to).min(x_hi));
        if a >= b {
            continue;
        }
        labels.push(TopLabel {
            text: s.label.clone(),
            value: mid(a, b),
            anchor_x: 0.0,
            centre_x: 0.0,
            row: 0,
            width: text_width(&s.label, SMALL)?,
            colour: SPAN_TEXT,
        });
    }
    labels.retain(|l| !l.text.is_empty());
    let mut rows = usize::from(!labels.is_empty());
    let mut right_extra = TICK.size;
    let mut ytick_w = 3.0 * TICK.size;
    let mut result = None;
    let label_gap = 10.0;
    for _ in 0..3 {
        let top = PAD
            + title_h
            + if rows > 0 {
                rows as f64 * LABEL_ROW + LEADER
            } else {
                TICK.size * 0.5
            };
        let left = PAD + ylabel_w + ytick_w + TICK_GAP + TICK_LEN;
        let right = w
            - PAD
            - right_extra
            - if outside_w > 0.0 {
                outside_w + 16.0
            } else {
                0.0
            };
        let plot = Rect {
            x0: left,
            y0: top,
            x1: right.max(left + 50.0),
            y1: (h - bottom).max(top + 50.0),
        };
        let xs = Scale {
            lo: x_range.0,
            hi: x_range.1,
            log: chart.x.log,
            p0: plot.x0,
            p1: plot.x1,
        };
        let ys = Scale {
            lo: y_range.0,
            hi: y_range.1,
            log: chart.y.log,
            p0: plot.y1,
            p1: plot.y0,
        };
        let xticks = ticks::for_scale(&xs, 1.2 * TICK.size, &|l| {
            max_width(l.iter().map(String::as_str), TICK)
        })?;
        let yticks = ticks::for_scale(&ys, 1.0 * TICK.size, &|_| Ok(TICK.size))?;
        ytick_w = max_width(yticks.iter().filter_map(|t| t.label.as_deref()), TICK)?;
        // The last x tick label may stick out to the right of the frame.
        right_extra = xticks
            .iter()
            .filter(|t| t.label.is_some())
            .map(|t| {
                let lw = text_width(t.label.as_deref().unwrap_or(""), TICK).unwrap_or(0.0);
                (xs.px(t.value) + lw / 2.0 - plot.x1).max(0.0)
            })
            .fold(0.0_f64, f64::max)
            .max(TICK.size * 0.5);
        // Top labels: rows of packed labels.
        for l in labels.iter_mut() {
            l.anchor_x = xs.px(l.value.clamp(xs.bounds().0, xs.bounds().1));
        }
        let avail = w - 2.0 * PAD;
        let total: f64 = labels.iter().map(|l| l.width + label_gap).sum();
        let new_rows = if labels.is_empty() {
            0
        } else {
            ((total / avail).ceil() as usize).max(1)
        };
        let mut by_row: Vec<Vec<&mut TopLabel>> = (0..new_rows).map(|_| Vec::new()).collect();
        let mut sorted: Vec<&mut TopLabel> = labels.iter_mut().collect();
        sorted.sort_by(|a, b| a.anchor_x.total_cmp(&b.anchor_x));
        for (i, l) in sorted.into_iter().enumerate() {
            l.row = i % new_rows.max(1);
            by_row[l.row].push(l);
        }
        for row in by_row.iter_mut() {
            place_row(row, PAD, w - PAD, label_gap);
        }
        rows = new_rows;
        result = Some(Layout {
            plot,
            xs,
            ys,
            xticks,
            yticks,
            top_labels: Vec::new(),
        });
    }
    let mut lay = result.ok_or_else(|| Error::invalid("line chart", "layout failed"))?;
    lay.top_labels = labels;
    Ok(lay)
}

/// Liang–Barsky clipping of segment a→b to `r`.
fn clip(a: (f64, f64), b: (f64, f64), r: &Rect) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let mut t0: f64 = 0.0;
    let mut t1: f64 = 1.0;
    for (p, q) in [
        (-dx, a.0 - r.x0),
        (dx, r.x1 - a.0),
        (-dy, a.1 - r.y0),
        (dy, r.y1 - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
            if t0 > t1 {
                return None;
            }
        }
    }
    Some((
        (a.0 + t0 * dx, a.1 + t0 * dy),
        (a.0 + t1 * dx, a.1 + t1 * dy),
    ))
}

/// The pixel polylines of a line-like series, broken at NaNs and clipped to the frame.
fn runs(st: &Styled, lay: &Layout) -> Vec<Vec<(f64, f64)>> {
    let s = st.s;
    let pts: Vec<(f64, f64)> = if s.kind == SeriesKind::Step {
        let base = if lay.ys.bounds().0 > 0.0 {
            lay.ys.bounds().0
        } else {
            0.0
        };
        let mut p = Vec::with_capacity(2 * s.y.len() + 2);
        p.push((s.x[0], base));
        for (i, &c) in s.y.iter().enumerate() {
            p.push((s.x[i], c));
            p.push((s.x[i + 1], c));
        }
        p.push((s.x[s.y.len()], base));
        p
    } else {
        s.x.iter().copied().zip(s.y.iter().copied()).collect()
    };
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let mut prev: Option<(f64, f64)> = None;
    for (x, y) in pts {
        let p = (lay.xs.px(x), lay.ys.px(y));
        if !(p.0.is_finite() && p.1.is_finite()) {
            prev = None;
            if cur.len() >= 2 {
                out.push(std::mem::take(&mut cur));
            }
            cur.clear();
            continue;
        }
        if let Some(q) = prev {
            match clip(q, p, &lay.plot) {
                Some((c0, c1)) => {
                    let joined = cur
                        .last()
                        .is_some_and(|l| (l.0 - c0.0).abs() < 1e-6 && (l.1 - c0.1).abs() < 1e-6);
                    if !joined {
                        if cur.len() >= 2 {
                            out.push(std::mem::take(&mut cur));
                        }
                        cur.clear();
                        cur.push(c0);
                    }
                    cur.push(c1);
                }
                None => {
                    if cur.len() >= 2 {
                        out.push(std::mem::take(&mut cur));
                    }
                    cur.clear();
                }
            }
        }
        prev = Some(p);
    }
    if cur.len() >= 2 {
        out.push(cur);
    }
    out
}

fn points(st: &Styled, lay: &Layout) -> Vec<(f64, f64)> {
    st.s.x
        .iter()
        .zip(&st.s.y)
        .map(|(&x, &y)| (lay.xs.px(x), lay.ys.px(y)))
        .filter(|p| p.0.is_finite() && p.1.is_finite() && lay.plot.contains(p.0, p.1))
        .collect()
}

fn rgba(c: [u8; 3], alpha: f64) -> RGBAColor {
    rgb(c).mix(alpha)
}

fn draw_marker(cv: &Canvas, shape: usize, x: f64, y: f64, r: f64, c: [u8; 3]) -> Result<()> {
    let col = rgba(c, 0.9);
    match shape {
        0 => cv.disc(x, y, r, col),
        1 => {
            let a = r * 0.9;
            cv.fill(Rect::new(x - a, y - a, 2.0 * a, 2.0 * a), col)
        }
        2 => {
            let a = r * 1.25;
            cv.polygon(
                &[
                    (x, y - a),
                    (x + a * 0.95, y + a * 0.6),
                    (x - a * 0.95, y + a * 0.6),
                ],
                col,
            )
        }
        _ => {
            let a = r * 1.3;
            cv.polygon(&[(x, y - a), (x + a, y), (x, y + a), (x - a, y)], col)
        }
    }
}

/// Sample points of what is drawn, with weights, for choosing where boxes go.
fn samples(styled: &[Styled], lay: &Layout, chart: &LineChart) -> Vec<(f64, f64, f64)> {
    let mut out = Vec::new();
    for st in styled {
        if st.s.kind == SeriesKind::Points {
            for p in points(st, lay) {
                out.push((p.0, p.1, 1.0));
            }
            continue;
        }
        let wgt = if st.s.kind == SeriesKind::Faint {
            0.1
        } else {
            1.0
        };
        for run in runs(st, lay) {
            for seg in run.windows(2) {
                let (a, b) = (seg[0], seg[1]);
                let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
                let n = (len / 3.0).ceil().max(1.0) as usize;
                for k in 0..=n {
                    let t = k as f64 / n as f64;
                    out.push((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1), wgt));
                }
            }
        }
    }
    for m in &chart.vlines {
        let x = lay.xs.px(m.x);
        let mut y = lay.plot.y0;
        while y <= lay.plot.y1 {
            out.push((x, y, 0.3));
            y += 3.0;
        }
    }
    out
}

struct LegendEntry {
    label: String,
    kind: SeriesKind,
    colour: [u8; 3],
    width: u32,
    shape: usize,
}

fn legend_entries(styled: &[Styled]) -> Vec<LegendEntry> {
    let mut out: Vec<LegendEntry> = Vec::new();
    for st in styled {
        if st.s.label.is_empty() {
            continue;
        }
        if out
            .iter()
            .any(|e| e.label == st.s.label && e.kind == st.s.kind && e.colour == st.colour)
        {
            continue;
        }
        out.push(LegendEntry {
            label: st.s.label.clone(),
            kind: st.s.kind,
            colour: st.colour,
            width: st.width,
            shape: st.shape,
        });
    }
    out
}

const BOX_PAD: f64 = 10.0;
const ROW: f64 = SMALL.size * 1.3;
const SAMPLE_W: f64 = 40.0;

fn legend_size(entries: &[LegendEntry]) -> Result<(f64, f64)> {
    let tw = max_width(entries.iter().map(|e| e.label.as_str()), SMALL)?;
    Ok((
        2.0 * BOX_PAD + SAMPLE_W + 10.0 + tw,
        2.0 * BOX_PAD + ROW * entries.len() as f64 - (ROW - SMALL.size),
    ))
}

fn notes_size(notes: &[String]) -> Result<(f64, f64)> {
    let tw = max_width(notes.iter().map(String::as_str), SMALL)?;
    Ok((
        2.0 * BOX_PAD + tw,
        2.0 * BOX_PAD + ROW * notes.len() as f64 - (ROW - SMALL.size),
    ))
}

/// Where a box goes: inside at a rectangle, or outside.
enum Placed {
    Inside(Rect),
    Outside,
}

const INSET: f64 = 10.0;

fn corner(pos: LegendPos, plot: &Rect, size: (f64, f64)) -> Rect {
    let (w, h) = size;
    let (x_left, x_right) = (plot.x0 + INSET, plot.x1 - INSET - w);
    let (y_top, y_bottom) = (plot.y0 + INSET, plot.y1 - INSET - h);
    match pos {
        LegendPos::TopLeft => Rect::new(x_left, y_top, w, h),
        LegendPos::BottomLeft => Rect::new(x_left, y_bottom, w, h),
        LegendPos::BottomRight => Rect::new(x_right, y_bottom, w, h),
        _ => Rect::new(x_right, y_top, w, h),
    }
}

fn place(
    pos: LegendPos,
    size: (f64, f64),
    plot: &Rect,
    samples: &[(f64, f64, f64)],
    taken: &[Rect],
    allow_outside: bool,
) -> Placed {
    match pos {
        LegendPos::Outside | LegendPos::Hidden => Placed::Outside,
        LegendPos::Auto => {
            let mut best: Option<(f64, Rect)> = None;
            for c in [
                LegendPos::TopRight,
                LegendPos::TopLeft,
                LegendPos::BottomRight,
                LegendPos::BottomLeft,
            ] {
                let r = corner(c, plot, size);
                if r.x0 < plot.x0 || r.y0 < plot.y0 {
                    continue; // does not fit inside
                }
                let g = r.grow(5.0);
                let mut score: f64 = samples
                    .iter()
                    .filter(|s| g.contains(s.0, s.1))
                    .map(|s| s.2)
                    .sum();
                if taken.iter().any(|t| t.grow(6.0).intersects(&r)) {
                    score += 1e9;
                }
                if best.as_ref().is_none_or(|b| score < b.0) {
                    best = Some((score, r));
                }
            }
            match best {
                Some((score, r)) if score < 1.0 || !allow_outside => Placed::Inside(r),
                _ => Placed::Outside,
            }
        }
        c => Placed::Inside(corner(c, plot, size)),
    }
}

/// Draw a line chart into a PNG of `chart.size` at `path`.
///
/// Errors: an empty chart, series of mismatched lengths or without finite values,
/// non-positive values on a log axis, a bad range or size, or a file that cannot be
/// written.
pub fn line_chart(path: &Path, chart: &LineChart) -> Result<()> {
    ensure_fonts()?;
    let styled = validate(chart)?;
    let (xr, yr) = ranges(chart, &styled)?;
    let entries = legend_entries(&styled);
    let show_legend = match chart.legend {
        LegendPos::Hidden => false,
        LegendPos::Auto => entries.len() >= 2,
        _ => !entries.is_empty(),
    };
    let show_notes = !chart.notes.is_empty() && chart.notes_pos != LegendPos::Hidden;
    let lsize = if show_legend {
        legend_size(&entries)?
    } else {
        (0.0, 0.0)
    };
    let nsize = if show_notes {
        notes_size(&chart.notes)?
    } else {
        (0.0, 0.0)
    };

    // First pass without an outside column; boxes that would hide data move outside.
    let mut lay = layout(chart, xr, yr, 0.0)?;
    let place_both = |lay: &Layout, allow_outside: bool| {
        let smp = samples(&styled, lay, chart);
        let mut taken = Vec::new();
        let legend_at =
            show_legend.then(|| place(chart.legend, lsize, &lay.plot, &smp, &taken, allow_outside));
        if let Some(Placed::Inside(r)) = &legend_at {
            taken.push(*r);
        }
        let notes_at = show_notes.then(|| {
            place(
                chart.notes_pos,
                nsize,
                &lay.plot,
                &smp,
                &taken,
                allow_outside,
            )
        });
        (legend_at, notes_at)
    };
    let (mut legend_at, mut notes_at) = place_both(&lay, true);
    let mut outside_w: f64 = 0.0;
    if let Some(Placed::Outside) = legend_at {
        outside_w = outside_w.max(lsize.0);
    }
    if let Some(Placed::Outside) = notes_at {
        outside_w = outside_w.max(nsize.0);
    }
    if outside_w > 0.0 {
        // Second pass with the outside column; boxes that were inside stay inside, in the
        // corner that now hides the least.
        lay = layout(chart, xr, yr, outside_w)?;
        let (l2, n2) = place_both(&lay, false);
        if let Some(Placed::Inside(_)) = legend_at {
            legend_at = l2;
        }
        if let Some(Placed::Inside(_)) = notes_at {
            notes_at = n2;
        }
    }

    let size = chart.size;
    let mut buf = new_buffer(size, BACKGROUND);
    {
        let cv = Canvas::new(&mut buf, size, path)?;
        draw_chart(&cv, chart, &styled, &lay)?;
        let mut taken: Vec<Rect> = Vec::new();
        let mut out_y = lay.plot.y0;
        let out_x = lay.plot.x1 + 16.0;
        if let Some(p) = legend_at {
            let r = match p {
                Placed::Inside(r) => r,
                Placed::Outside => {
                    let r = Rect::new(out_x, out_y, lsize.0, lsize.1);
                    out_y += lsize.1 + 12.0;
                    r
                }
            };
            draw_legend(&cv, r, &entries)?;
            taken.push(r);
        }
        if let Some(p) = notes_at {
            let r = match p {
                Placed::Inside(r) => r,
                Placed::Outside => Rect::new(out_x, out_y, nsize.0, nsize.1),
            };
            draw_notes(&cv, r, &chart.notes)?;
            taken.push(r);
        }
        draw_point_labels(&cv, chart, &styled, &lay, taken)?;
    }
    write_png(path, &buf, size)
}

/// Place and draw `chart.labels`: for each, the first of a ring of positions around its
/// point (right, left, above, below, the diagonals; farther rings next) that stays inside
/// the frame and clear of the markers, the boxes in `taken` and the labels already placed;
/// where none is clear, the position with the least overlap.
fn draw_point_labels(
    cv: &Canvas,
    chart: &LineChart,
    styled: &[Styled],
    lay: &Layout,
    mut taken: Vec<Rect>,
) -> Result<()> {
    if chart.labels.is_empty() {
        return Ok(());
    }
    let r_marker = 7.0;
    let markers: Vec<Rect> = styled
        .iter()
        .filter(|s| s.s.kind == SeriesKind::Points)
        .flat_map(|s| points(s, lay))
        .map(|(x, y)| Rect::new(x - r_marker, y - r_marker, 2.0 * r_marker, 2.0 * r_marker))
        .collect();
    let inner = lay.plot.grow(-3.0);
    let h = SMALL.size;
    for l in &chart.labels {
        let (px, py) = (lay.xs.px(l.x), lay.ys.px(l.y));
        if !(px.is_finite() && py.is_finite()) || l.text.is_empty() {
            continue;
        }
        let w = text_width(&l.text, SMALL)?;
        let mut best: Option<(usize, Rect, f64)> = None;
        // Right, left, above, below, the diagonals, then the directions between them.
        let dirs: Vec<(f64, f64)> = [0, 8, 12, 4, 14, 2, 10, 6, 15, 1, 9, 7, 13, 3, 11, 5]
            .iter()
            .map(|&k| {
                let a = f64::from(k) * std::f64::consts::PI / 8.0;
                (a.cos(), -a.sin())
            })
            .collect();
        'rings: for d in [9.0, 20.0, 34.0, 52.0, 75.0, 100.0, 130.0, 165.0] {
            for &(dx, dy) in &dirs {
                let cx: f64 = px + dx * (d + w / 2.0);
                let cy: f64 = py + dy * (d + h / 2.0);
                let r = Rect::new(cx - w / 2.0, cy - h / 2.0, w, h);
                if r.x0 < inner.x0 || r.x1 > inner.x1 || r.y0 < inner.y0 || r.y1 > inner.y1 {
                    continue;
                }
                let g = r.grow(2.0);
                let hits = markers.iter().filter(|m| m.intersects(&g)).count()
                    + taken.iter().filter(|t| t.intersects(&g)).count();
                if best.as_ref().is_none_or(|b| hits < b.0) {
                    best = Some((hits, r, d));
                }
                if hits == 0 {
                    break 'rings;
                }
            }
        }
        let Some((_, r, d)) = best else { continue };
        if d > 10.0 {
            // Leader from the marker's edge to the nearest point of the label's box.
            let (qx, qy) = (px.clamp(r.x0, r.x1), py.clamp(r.y0, r.y1));
            let len = ((qx - px).powi(2) + (qy - py).powi(2)).sqrt();
            if len > r_marker {
                let (sx, sy) = (
                    px + (qx - px) * r_marker / len,
                    py + (qy - py) * r_marker / len,
                );
                cv.polyline(&[(sx, sy), (qx, qy)], rgba(MARKER, 0.6), 1)?;
            }
        }
        cv.text(&l.text, r.x0, r.y0, SMALL, Align::Left, VAlign::Top, TEXT)?;
        taken.push(r);
    }
    Ok(())
}

fn draw_chart(cv: &Canvas, chart: &LineChart, styled: &[Styled], lay: &Layout) -> Result<()> {
    let p = lay.plot;
    // Shaded intervals below everything.
    for s in &chart.spans {
        let (a, b) = (lay.xs.px(s.from), lay.xs.px(s.to));
        let (a, b) = (a.min(b).max(p.x0), a.max(b).min(p.x1));
        if b > a {
            cv.fill(
                Rect {
                    x0: a,
                    y0: p.y0,
                    x1: b,
                    y1: p.y1,
                },
                rgba(SPAN, 0.16),
            )?;
        }
    }
    // Grid; minor lines of a log axis only where they stay apart (two decades or less).
    let minor_grid = |s: &Scale| s.log && (s.bounds().1 / s.bounds().0).log10() <= 2.0;
    for t in &lay.xticks {
        if t.major || minor_grid(&lay.xs) {
            let x = lay.xs.px(t.value).round();
            let c = if t.major { GRID } else { GRID_MINOR };
            cv.polyline(&[(x, p.y0), (x, p.y1)], c.to_rgba(), 1)?;
        }
    }
    for t in &lay.yticks {
        if t.major || minor_grid(&lay.ys) {
            let y = lay.ys.px(t.value).round();
            let c = if t.major { GRID } else { GRID_MINOR };
            cv.polyline(&[(p.x0, y), (p.x1, y)], c.to_rgba(), 1)?;
        }
    }
    // Series: faint ones first.
    let n_faint_runs: usize = styled
        .iter()
        .filter(|s| s.s.kind == SeriesKind::Faint)
        .map(|s| runs(s, lay).len())
        .sum();
    let faint_alpha = (15.0 / n_faint_runs.max(1) as f64).clamp(0.14, 0.5);
    // Faint bundles at the bottom, then lines, then markers on top.
    let pass_of = |k: SeriesKind| match k {
        SeriesKind::Faint => 0,
        SeriesKind::Points => 2,
        _ => 1,
    };
    for pass in 0..3 {
        for st in styled {
            if pass_of(st.s.kind) != pass {
                continue;
            }
            match st.s.kind {
                SeriesKind::Points => {
                    for (x, y) in points(st, lay) {
                        draw_marker(cv, st.shape, x, y, f64::from(st.width), st.colour)?;
                    }
                }
                SeriesKind::Dashed => {
                    for r in runs(st, lay) {
                        cv.dashed(&r, rgba(st.colour, 1.0), st.width, 12.0, 7.0)?;
                    }
                }
                SeriesKind::Faint => {
                    for r in runs(st, lay) {
                        cv.polyline(&r, rgba(st.colour, faint_alpha), st.width)?;
                    }
                }
                SeriesKind::Line | SeriesKind::Step => {
                    for r in runs(st, lay) {
                        cv.polyline(&r, rgba(st.colour, 1.0), st.width)?;
                    }
                }
            }
        }
    }
    // Markers.
    for m in &chart.vlines {
        let x = lay.xs.px(m.x);
        if x >= p.x0 && x <= p.x1 {
            cv.dashed(&[(x, p.y0), (x, p.y1)], rgba(MARKER, 0.85), 1, 6.0, 4.0)?;
        }
    }
    // Frame, ticks, labels.
    cv.outline(p, FRAME.to_rgba())?;
    for t in &lay.xticks {
        let x = lay.xs.px(t.value).round();
        let len = if t.major { TICK_LEN } else { TICK_LEN * 0.6 };
        cv.polyline(&[(x, p.y1), (x, p.y1 + len)], FRAME.to_rgba(), 1)?;
        if let Some(l) = &t.label {
            cv.text(
                l,
                x,
                p.y1 + TICK_LEN + TICK_GAP,
                TICK,
                Align::Centre,
                VAlign::Top,
                TICK_TEXT,
            )?;
        }
    }
    for t in &lay.yticks {
        let y = lay.ys.px(t.value).round();
        let len = if t.major { TICK_LEN } else { TICK_LEN * 0.6 };
        cv.polyline(&[(p.x0 - len, y), (p.x0, y)], FRAME.to_rgba(), 1)?;
        if let Some(l) = &t.label {
            cv.text(
                l,
                p.x0 - TICK_LEN - TICK_GAP,
                y,
                TICK,
                Align::Right,
                VAlign::Middle,
                TICK_TEXT,
            )?;
        }
    }
    let centre_x = 0.5 * (p.x0 + p.x1);
    cv.text(
        &chart.x.label,
        centre_x,
        p.y1 + TICK_LEN + TICK_GAP + TICK.size + 8.0,
        LABEL,
        Align::Centre,
        VAlign::Top,
        TEXT,
    )?;
    cv.text_up(&chart.y.label, PAD, 0.5 * (p.y0 + p.y1), LABEL, TEXT)?;
    // Labels above the frame, with leaders from their lines.
    for l in &lay.top_labels {
        let bottom = p.y0 - LEADER - l.row as f64 * LABEL_ROW;
        let c = rgba(l.colour, 0.9);
        if (l.centre_x - l.anchor_x).abs() < 2.0 && l.row == 0 {
            cv.polyline(&[(l.anchor_x, p.y0), (l.anchor_x, bottom + 2.0)], c, 1)?;
        } else {
            cv.polyline(
                &[
                    (l.anchor_x, p.y0),
                    (l.anchor_x, p.y0 - 4.0),
                    (l.centre_x, bottom + 2.0),
                ],
                c,
                1,
            )?;
        }
        cv.text(
            &l.text,
            l.centre_x,
            bottom,
            SMALL,
            Align::Centre,
            VAlign::Bottom,
            rgb(l.colour),
        )?;
    }
    let title_centre = if chart.title.is_empty() {
        centre_x
    } else {
        let tw = text_width(&chart.title, TITLE)?;
        let w = f64::from(chart.size.0);
        centre_x.clamp(PAD + tw / 2.0, (w - PAD - tw / 2.0).max(PAD + tw / 2.0))
    };
    cv.text(
        &chart.title,
        title_centre,
        PAD,
        TITLE,
        Align::Centre,
        VAlign::Top,
        TEXT,
    )
}

fn box_bg(cv: &Canvas, r: Rect) -> Result<()> {
    cv.fill(r, rgba(BACKGROUND, 0.92))?;
    cv.outline(r, BOX_EDGE.to_rgba())
}

fn draw_legend(cv: &Canvas, r: Rect, entries: &[LegendEntry]) -> Result<()> {
    box_bg(cv, r)?;
    for (i, e) in entries.iter().enumerate() {
        let cy = r.y0 + BOX_PAD + ROW * i as f64 + SMALL.size / 2.0;
        let (x0, x1) = (r.x0 + BOX_PAD, r.x0 + BOX_PAD + SAMPLE_W);
        match e.kind {
            SeriesKind::Points => draw_marker(
                cv,
                e.shape,
                0.5 * (x0 + x1),
                cy,
                f64::from(e.width),
                e.colour,
            )?,
            SeriesKind::Dashed => cv.dashed(
                &[(x0, cy), (x1, cy)],
                rgba(e.colour, 1.0),
                e.width,
                12.0,
                7.0,
            )?,
            SeriesKind::Faint => {
                cv.polyline(&[(x0, cy), (x1, cy)], rgba(e.colour, 0.7), e.width)?
            }
            _ => cv.polyline(&[(x0, cy), (x1, cy)], rgba(e.colour, 1.0), e.width)?,
        }
        cv.text(
            &e.label,
            x1 + 10.0,
            cy,
            SMALL,
            Align::Left,
            VAlign::Middle,
            TEXT,
        )?;
    }
    Ok(())
}

fn draw_notes(cv: &Canvas, r: Rect, notes: &[String]) -> Result<()> {
    box_bg(cv, r)?;
    for (i, n) in notes.iter().enumerate() {
        let y = r.y0 + BOX_PAD + ROW * i as f64;
        cv.text(n, r.x0 + BOX_PAD, y, SMALL, Align::Left, VAlign::Top, TEXT)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn erf_chart() -> LineChart {
        let t: Vec<f64> = (0..500).map(|i| i as f64 * 4.0).collect();
        let v: Vec<f64> = t
            .iter()
            .map(|&ti| 225.0 * (1.0 + libm::erf((ti - 600.0) / 30.0)))
            .collect();
        LineChart {
            title: "profile".into(),
            x: Axis::linear("time (ns)"),
            y: Axis::linear("Vz (m/s)"),
            series: vec![
                Series::new(SeriesKind::Line, "measured", t.clone(), v.clone()),
                Series::new(SeriesKind::Dashed, "fit", t, v),
            ],
            vlines: vec![
                Marker {
                    x: 580.0,
                    label: "arrival".into(),
                },
                Marker {
                    x: 590.0,
                    label: "t10".into(),
                },
            ],
            spans: vec![Span {
                from: 800.0,
                to: 1200.0,
                label: "plateau".into(),
            }],
            notes: vec!["Us = 2900 + 1.49 up (m/s)".into()],
            ..LineChart::default()
        }
    }

    pub(crate) fn distinct_colours(img: &image::RgbImage) -> usize {
        let mut seen = std::collections::HashSet::new();
        for p in img.pixels() {
            seen.insert(p.0);
        }
        seen.len()
    }

    #[test]
    fn line_chart_writes_a_png_of_the_stated_size() -> Result<()> {
        let dir = tempfile::tempdir().map_err(|e| Error::io("tempdir", e))?;
        let path = dir.path().join("profile.png");
        line_chart(&path, &erf_chart())?;
        let img = image::open(&path)
            .map_err(|e| Error::format(&path, e.to_string()))?
            .to_rgb8();
        assert_eq!(img.dimensions(), (1000, 700));
        assert!(distinct_colours(&img) > 20, "blank figure");
        // The first palette colour (the measured line) is drawn.
        assert!(img.pixels().any(|p| p.0 == palette(0)));
        Ok(())
    }

    #[test]
    fn log_log_points_steps_and_faint_series_draw() -> Result<()> {
        let dir = tempfile::tempdir().map_err(|e| Error::io("tempdir", e))?;
        let x: Vec<f64> = (1..20).map(f64::from).collect();
        let y: Vec<f64> = x.iter().map(|v| 1e5 * v.powi(4)).collect();
        let chart = LineChart {
            x: Axis::log("stress (GPa)"),
            y: Axis::log("strain rate (1/s)"),
            series: vec![
                Series::new(SeriesKind::Points, "data", x.clone(), y.clone()),
                Series::new(SeriesKind::Line, "fit", x.clone(), y.clone()),
                Series::new(SeriesKind::Faint, "", x, y),
            ],
            notes: vec!["rate = 1e5 σ⁴".into()],
            size: (640, 480),
            ..LineChart::default()
        };
        let path = dir.path().join("loglog.png");
        line_chart(&path, &chart)?;
        let img = image::open(&path)
            .map_err(|e| Error::format(&path, e.to_string()))?
            .to_rgb8();
        assert_eq!(img.dimensions(), (640, 480));
        assert!(distinct_colours(&img) > 20);

        let edges: Vec<f64> = (0..=10).map(f64::from).collect();
        let counts: Vec<f64> = (0..10).map(|i| f64::from(i * (10 - i))).collect();
        let hist = LineChart {
            x: Axis::linear("Vz (m/s)"),
            y: Axis::linear("count"),
            series: vec![Series::new(SeriesKind::Step, "t1", edges, counts)],
            ..LineChart::default()
        };
        line_chart(&dir.path().join("hist.png"), &hist)
    }

    fn expect_invalid(chart: &LineChart, needle: &str) {
        let dir = match tempfile::tempdir() {
            Ok(d) => d,
            Err(e) => panic!("tempdir: {e}"),
        };
        let path = dir.path().join("bad.png");
        match line_chart(&path, chart) {
            Ok(()) => panic!("expected an error containing {needle:?}"),
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.contains(needle), "{msg:?} lacks {needle:?}");
            }
        }
        assert!(!path.exists());
    }

    #[test]
    fn bad_input_is_a_clear_error() {
        let mut c = erf_chart();
        c.series.clear();
        expect_invalid(&c, "no series");

        let mut c = erf_chart();
        c.series[0].y.pop();
        expect_invalid(&c, "same length");

        let mut c = erf_chart();
        c.series = vec![Series::new(
            SeriesKind::Step,
            "h",
            vec![0.0, 1.0],
            vec![1.0, 2.0],
        )];
        expect_invalid(&c, "bin edge");

        let mut c = erf_chart();
        c.series[0].y = vec![f64::NAN; c.series[0].x.len()];
        c.series[0].x = vec![f64::NAN; c.series[0].y.len()];
        expect_invalid(&c, "no finite values");

        let mut c = erf_chart();
        c.size = (0, 700);
        expect_invalid(&c, "size");

        let mut c = erf_chart();
        c.y.log = true;
        expect_invalid(&c, "log axis");

        let mut c = erf_chart();
        c.x.range = Some((5.0, 5.0));
        expect_invalid(&c, "range");

        let mut c = erf_chart();
        c.series[0] = Series::new(SeriesKind::Line, "empty", vec![], vec![]);
        expect_invalid(&c, "no points");
    }

    #[test]
    fn legend_moves_outside_when_every_corner_has_data() -> Result<()> {
        let x: Vec<f64> = (0..=400).map(|i| f64::from(i) / 400.0).collect();
        let series = (0..12)
            .map(|k| {
                let y = x.iter().map(|&t| (t * 40.0 + f64::from(k)).sin()).collect();
                Series::new(SeriesKind::Line, format!("mode {k}"), x.clone(), y)
            })
            .collect();
        let chart = LineChart {
            x: Axis::linear("x (mm)"),
            y: Axis::linear("u (µm)"),
            series,
            notes: vec!["dense".into()],
            ..LineChart::default()
        };
        let styled = validate(&chart)?;
        let (xr, yr) = ranges(&chart, &styled)?;
        let lay = layout(&chart, xr, yr, 0.0)?;
        let smp = samples(&styled, &lay, &chart);
        let size = legend_size(&legend_entries(&styled))?;
        assert!(matches!(
            place(LegendPos::Auto, size, &lay.plot, &smp, &[], true),
            Placed::Outside
        ));
        let dir = tempfile::tempdir().map_err(|e| Error::io("tempdir", e))?;
        line_chart(&dir.path().join("dense.png"), &chart)
    }

    #[test]
    fn close_marker_labels_do_not_overlap() -> Result<()> {
        let mut c = erf_chart();
        c.vlines = ["arrival", "t10", "t50", "t90"]
            .iter()
            .enumerate()
            .map(|(i, l)| Marker {
                x: 590.0 + i as f64,
                label: (*l).into(),
            })
            .collect();
        let styled = validate(&c)?;
        let (xr, yr) = ranges(&c, &styled)?;
        let lay = layout(&c, xr, yr, 0.0)?;
        let labels = &lay.top_labels;
        for (i, a) in labels.iter().enumerate() {
            for b in &labels[i + 1..] {
                let apart = (a.centre_x - b.centre_x).abs() >= 0.5 * (a.width + b.width);
                assert!(a.row != b.row || apart, "{} and {} overlap", a.text, b.text);
            }
        }
        Ok(())
    }
}
