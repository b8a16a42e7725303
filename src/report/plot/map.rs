//! Colour maps of fields: a grid of panels (e.g. raw and filtered Vz at four times, or
//! one x–t image of a simulated free surface) sharing one colour bar.
//!
//! Cells are painted straight into the pixel buffer, nearest cell per pixel, so a figure of
//! eight 400×250-cell panels takes milliseconds; plotters draws frames, ticks and text on
//! top. The common colour scale defaults to the 1st–99th percentile of all finite values so
//! that a few wild points do not wash the maps out.

use std::path::Path;

use plotters::style::Color;

use super::canvas::{
    check_size, max_width, new_buffer, text_width, write_png, Align, Canvas, Rect, VAlign,
};
use super::theme::{
    ensure_fonts, rgb, BACKGROUND, FRAME, LABEL, NAN_GREY, PAD, PANEL_TITLE, SMALL, TEXT, TICK,
    TICK_LEN, TICK_TEXT, TITLE,
};
use super::ticks::{self, Scale, Tick};
use crate::error::{Error, Result};

/// Colour scale of a map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Colormap {
    /// Perceptually uniform, colour-blind safe, dark blue (low) to yellow (high).
    #[default]
    Viridis,
    /// ColorBrewer RdBu, blue (negative) – white – red (positive), for signed quantities
    /// such as transverse velocity. Without an explicit range it is centred on zero.
    Diverging,
}

/// viridis at 10 evenly spaced points (matplotlib's table, as R's `viridis(10)`).
const VIRIDIS: [[u8; 3]; 10] = [
    [0x44, 0x01, 0x54],
    [0x48, 0x28, 0x78],
    [0x3E, 0x4A, 0x89],
    [0x31, 0x68, 0x8E],
    [0x26, 0x82, 0x8E],
    [0x1F, 0x9E, 0x89],
    [0x35, 0xB7, 0x79],
    [0x6D, 0xCD, 0x59],
    [0xB4, 0xDE, 0x2C],
    [0xFD, 0xE7, 0x25],
];

/// ColorBrewer RdBu (11 classes), reversed so that low values are blue.
const RDBU: [[u8; 3]; 11] = [
    [0x05, 0x30, 0x61],
    [0x21, 0x66, 0xAC],
    [0x43, 0x93, 0xC3],
    [0x92, 0xC5, 0xDE],
    [0xD1, 0xE5, 0xF0],
    [0xF7, 0xF7, 0xF7],
    [0xFD, 0xDB, 0xC7],
    [0xF4, 0xA5, 0x82],
    [0xD6, 0x60, 0x4D],
    [0xB2, 0x18, 0x2B],
    [0x67, 0x00, 0x1F],
];

impl Colormap {
    /// 256-entry lookup table, linear in sRGB between the stops.
    fn lut(self) -> Vec<[u8; 3]> {
        let stops: &[[u8; 3]] = match self {
            Colormap::Viridis => &VIRIDIS,
            Colormap::Diverging => &RDBU,
        };
        (0..256)
            .map(|i| {
                let t = i as f64 / 255.0 * (stops.len() - 1) as f64;
                let k = (t.floor() as usize).min(stops.len() - 2);
                let f = t - k as f64;
                let mut c = [0u8; 3];
                for (j, cj) in c.iter_mut().enumerate() {
                    let v = f64::from(stops[k][j]) * (1.0 - f) + f64::from(stops[k + 1][j]) * f;
                    *cj = v.round().clamp(0.0, 255.0) as u8;
                }
                c
            })
            .collect()
    }
}

/// One panel of a [`MapFigure`]: a field on a regular grid.
#[derive(Debug, Clone, Default)]
pub struct MapPanel {
    /// Title above the panel, e.g. `"t = 412 ns, raw"`; may be empty.
    pub title: String,
    /// `ny × nx` values, row-major; row 0 is drawn at the top. NaN = no data (light grey).
    pub values: Vec<f64>,
    /// Columns (at least 2).
    pub nx: usize,
    /// Rows (at least 2).
    pub ny: usize,
    /// x of the centres of column 0 and column `nx − 1` (column 0 is drawn at the left).
    pub x_range: (f64, f64),
    /// y of the centres of row 0 (drawn at the top) and row `ny − 1`; the first may be
    /// larger (y up, as a spatial map) or smaller (e.g. time running down).
    pub y_range: (f64, f64),
}

/// A grid of map panels with one shared colour bar.
#[derive(Debug, Clone)]
pub struct MapFigure {
    /// Title of the whole figure; may be empty.
    pub title: String,
    /// Panels, filled row by row.
    pub panels: Vec<MapPanel>,
    /// Panels per row (at least 1).
    pub columns: usize,
    /// x-axis label with unit, e.g. `"x (mm)"`.
    pub x_label: String,
    /// y-axis label with unit, e.g. `"y (mm)"` or `"time (ns)"`.
    pub y_label: String,
    /// Colour-bar label with unit, e.g. `"Vz (m/s)"`.
    pub colour_label: String,
    /// Common colour range (low, high); values outside take the end colours. `None`: the
    /// 1st–99th percentile of all finite values (symmetric about zero for
    /// [`Colormap::Diverging`]).
    pub range: Option<(f64, f64)>,
    /// Colour scale.
    pub colormap: Colormap,
    /// Size of each panel's map area in px (width, height); with `equal_aspect` the map is
    /// fitted inside it keeping the data's aspect ratio. The whole image is larger: titles,
    /// ticks, labels and the colour bar are added around.
    pub panel_size: (u32, u32),
    /// One data unit is as long across as down (spatial maps); `false` fills
    /// `panel_size` (x–t images).
    pub equal_aspect: bool,
}

impl Default for MapFigure {
    fn default() -> Self {
        MapFigure {
            title: String::new(),
            panels: Vec::new(),
            columns: 1,
            x_label: String::new(),
            y_label: String::new(),
            colour_label: String::new(),
            range: None,
            colormap: Colormap::Viridis,
            panel_size: (400, 300),
            equal_aspect: false,
        }
    }
}

fn validate(fig: &MapFigure) -> Result<()> {
    if fig.panels.is_empty() {
        return Err(Error::invalid("map figure", "no panels to draw"));
    }
    if fig.columns == 0 {
        return Err(Error::invalid("map figure", "columns must be at least 1"));
    }
    check_size("map panel", fig.panel_size, (40, 40))?;
    for (i, p) in fig.panels.iter().enumerate() {
        let name = if p.title.is_empty() {
            format!("map panel {i}")
        } else {
            format!("map panel {i} ({:?})", p.title)
        };
        if p.nx < 2 || p.ny < 2 {
            return Err(Error::invalid(
                name,
                format!("{}×{} cells; need at least 2×2", p.nx, p.ny),
            ));
        }
        if p.values.len() != p.nx * p.ny {
            return Err(Error::invalid(
                name,
                format!(
                    "{} values for {} columns × {} rows (expected {})",
                    p.values.len(),
                    p.nx,
                    p.ny,
                    p.nx * p.ny
                ),
            ));
        }
        for (r, axis) in [(p.x_range, "x_range"), (p.y_range, "y_range")] {
            if !(r.0.is_finite() && r.1.is_finite()) || r.0 == r.1 {
                return Err(Error::invalid(
                    name,
                    format!(
                        "{axis} ({}, {}) must be finite with distinct ends",
                        r.0, r.1
                    ),
                ));
            }
        }
    }
    if let Some((lo, hi)) = fig.range {
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(Error::invalid(
                "map colour range",
                format!("({lo}, {hi}); need finite low < high"),
            ));
        }
    }
    Ok(())
}

/// Linear-interpolated percentile `q` (0–1) of sorted values.
fn percentile(sorted: &[f64], q: f64) -> f64 {
    let t = q * (sorted.len() - 1) as f64;
    let k = t.floor() as usize;
    let f = t - k as f64;
    if k + 1 < sorted.len() {
        sorted[k] * (1.0 - f) + sorted[k + 1] * f
    } else {
        sorted[k]
    }
}

fn colour_range(fig: &MapFigure) -> Result<(f64, f64)> {
    if let Some(r) = fig.range {
        return Ok(r);
    }
    let mut v: Vec<f64> = fig
        .panels
        .iter()
        .flat_map(|p| p.values.iter().copied())
        .filter(|v| v.is_finite())
        .collect();
    if v.is_empty() {
        return Err(Error::invalid(
            "map figure",
            "every value is NaN; there is nothing to colour",
        ));
    }
    v.sort_unstable_by(f64::total_cmp);
    let (lo, hi) = (percentile(&v, 0.01), percentile(&v, 0.99));
    let (lo, hi) = if fig.colormap == Colormap::Diverging {
        let a = lo.abs().max(hi.abs());
        (-a, a)
    } else {
        (lo, hi)
    };
    Ok(if hi > lo {
        (lo, hi)
    } else {
        ticks::pad_range(lo, hi, false, 0.0)
    })
}

/// The data extent of a panel: values at the left, right, top and bottom edges of the
/// outer cells.
fn edges(p: &MapPanel) -> (f64, f64, f64, f64) {
    let dx = (p.x_range.1 - p.x_range.0) / (p.nx - 1) as f64;
    let dy = (p.y_range.1 - p.y_range.0) / (p.ny - 1) as f64;
    (
        p.x_range.0 - dx / 2.0,
        p.x_range.1 + dx / 2.0,
        p.y_range.0 - dy / 2.0,
        p.y_range.1 + dy / 2.0,
    )
}

struct PanelBox {
    img: Rect,
    xs: Scale,
    ys: Scale,
    show_x: bool,
    show_y: bool,
}

const COL_GAP: f64 = 26.0;
const ROW_GAP: f64 = 14.0;
const BAR_W: f64 = 22.0;
const BAR_GAP: f64 = 30.0;
const TICK_GAP: f64 = 6.0;

/// Draw a map figure into a PNG at `path`; returns the image size (width, height) in px,
/// which follows from `panel_size`, the grid and the labels.
///
/// Errors: no panels, `columns == 0`, a panel whose values do not match `nx × ny`, fewer
/// than 2×2 cells, a degenerate range, only NaN values, or a file that cannot be written.
pub fn map_figure(path: &Path, fig: &MapFigure) -> Result<(u32, u32)> {
    ensure_fonts()?;
    validate(fig)?;
    let (c_lo, c_hi) = colour_range(fig)?;
    let n = fig.panels.len();
    let cols = fig.columns.min(n);
    let rows = n.div_ceil(cols);
    let (pw, ph) = (f64::from(fig.panel_size.0), f64::from(fig.panel_size.1));

    // Map area of each panel.
    let sizes: Vec<(f64, f64)> = fig
        .panels
        .iter()
        .map(|p| {
            if fig.equal_aspect {
                let (l, r, t, b) = edges(p);
                let (ex, ey) = ((r - l).abs(), (b - t).abs());
                let s = (pw / ex).min(ph / ey);
                ((ex * s).round().max(2.0), (ey * s).round().max(2.0))
            } else {
                (pw, ph)
            }
        })
        .collect();
    let cell_w = sizes.iter().map(|s| s.0).fold(0.0, f64::max);
    let cell_h = sizes.iter().map(|s| s.1).fold(0.0, f64::max);
    let first = &fig.panels[0];
    let shared = fig
        .panels
        .iter()
        .all(|p| p.x_range == first.x_range && p.y_range == first.y_range);
    let show_y = |i: usize| !shared || i % cols == 0;
    let show_x = |i: usize| !shared || i + cols >= n;

    // Tick labels, measured on provisional scales of the right lengths.
    let scales = |p: &MapPanel, img: Rect| {
        let (l, r, t, b) = edges(p);
        (
            Scale {
                lo: l,
                hi: r,
                log: false,
                p0: img.x0,
                p1: img.x1,
            },
            Scale {
                lo: t,
                hi: b,
                log: false,
                p0: img.y0,
                p1: img.y1,
            },
        )
    };
    let x_extent = |l: &[String]| max_width(l.iter().map(String::as_str), TICK);
    let y_extent = |_: &[String]| Ok(TICK.size);
    let mut ytw: f64 = 0.0;
    for (p, s) in fig.panels.iter().zip(&sizes) {
        let (_, ys) = scales(p, Rect::new(0.0, 0.0, s.0, s.1));
        let t = ticks::for_scale(&ys, TICK.size, &y_extent)?;
        ytw = ytw.max(max_width(
            t.iter().filter_map(|t| t.label.as_deref()),
            TICK,
        )?);
    }
    let ylabel_w = if fig.y_label.is_empty() {
        0.0
    } else {
        LABEL.size + 10.0
    };
    let deco_l = ylabel_w + ytw + TICK_GAP + TICK_LEN;
    let deco_b = TICK_LEN
        + TICK_GAP
        + TICK.size
        + if fig.x_label.is_empty() {
            0.0
        } else {
            6.0 + LABEL.size
        };
    let title_h = if fig.panels.iter().any(|p| !p.title.is_empty()) {
        PANEL_TITLE.size + 8.0
    } else {
        0.0
    };
    let fig_title_h = if fig.title.is_empty() {
        0.0
    } else {
        TITLE.size + 12.0
    };
    let col_left = |c: usize| if c == 0 || !shared { deco_l } else { 0.0 };
    let row_bottom = |r: usize| {
        if (r * cols..((r + 1) * cols).min(n)).any(show_x) {
            deco_b
        } else {
            0.0
        }
    };

    // Colour bar column.
    let any_nan = fig
        .panels
        .iter()
        .any(|p| p.values.iter().any(|v| v.is_nan()));
    let bar_len_guess = rows as f64 * cell_h;
    let cbar_scale = Scale {
        lo: c_lo,
        hi: c_hi,
        log: false,
        p0: bar_len_guess,
        p1: 0.0,
    };
    let cticks = ticks::for_scale(&cbar_scale, TICK.size, &y_extent)?;
    let ctw = max_width(cticks.iter().filter_map(|t| t.label.as_deref()), TICK)?;
    let clabel_w = if fig.colour_label.is_empty() {
        0.0
    } else {
        10.0 + LABEL.size
    };
    let nodata_w = if any_nan {
        BAR_W + 8.0 + text_width("no data", SMALL)?
    } else {
        0.0
    };
    let cbar_w = BAR_GAP + (BAR_W + TICK_LEN + TICK_GAP + ctw + clabel_w).max(nodata_w) + PAD;

    // Columns far enough apart that the end labels of neighbouring x axes do not touch.
    let mut overhang: f64 = 0.0;
    for p in &fig.panels {
        let (xs, _) = scales(p, Rect::new(0.0, 0.0, cell_w, cell_h));
        for t in ticks::for_scale(&xs, 1.2 * TICK.size, &x_extent)? {
            if let Some(l) = &t.label {
                let half = text_width(l, TICK)? / 2.0;
                let x = xs.px(t.value);
                overhang = overhang.max(half - x).max(x + half - cell_w);
            }
        }
    }
    let col_gap = COL_GAP.max(2.0 * overhang + 30.0);
    let mut x = PAD;
    let mut col_x = Vec::with_capacity(cols);
    for c in 0..cols {
        x += col_left(c);
        col_x.push(x);
        x += cell_w + if c + 1 < cols { col_gap } else { 0.0 };
    }
    let grid_right = x;
    let mut y = PAD + fig_title_h;
    let mut row_y = Vec::with_capacity(rows);
    for r in 0..rows {
        y += title_h;
        row_y.push(y);
        y += cell_h + row_bottom(r) + if r + 1 < rows { ROW_GAP } else { 0.0 };
    }
    let width = (grid_right + TICK.size + cbar_w).ceil();
    let height = (y + PAD).ceil();
    let size = (width as u32, height as u32);
    check_size("map figure", size, (40, 40))?;

    let boxes: Vec<PanelBox> = fig
        .panels
        .iter()
        .zip(&sizes)
        .enumerate()
        .map(|(i, (p, s))| {
            let (c, r) = (i % cols, i / cols);
            let img = Rect::new(
                (col_x[c] + (cell_w - s.0) / 2.0).round(),
                (row_y[r] + (cell_h - s.1) / 2.0).round(),
                s.0,
                s.1,
            );
            let (xs, ys) = scales(p, img);
            PanelBox {
                img,
                xs,
                ys,
                show_x: show_x(i),
                show_y: show_y(i),
            }
        })
        .collect();

    // Cells and colour bar, straight into the buffer.
    let lut = fig.colormap.lut();
    let colour_of = |v: f64| -> [u8; 3] {
        if v.is_nan() {
            return NAN_GREY;
        }
        let t = ((v - c_lo) / (c_hi - c_lo)).clamp(0.0, 1.0);
        lut[(t * 255.0).round() as usize]
    };
    let mut buf = new_buffer(size, BACKGROUND);
    let stride = size.0 as usize * 3;
    for (p, b) in fig.panels.iter().zip(&boxes) {
        let (x0, y0) = (b.img.x0 as usize, b.img.y0 as usize);
        let (iw, ih) = (
            (b.img.x1 - b.img.x0) as usize,
            (b.img.y1 - b.img.y0) as usize,
        );
        let col_of: Vec<usize> = (0..iw)
            .map(|px| (((px as f64 + 0.5) / iw as f64 * p.nx as f64) as usize).min(p.nx - 1))
            .collect();
        for py in 0..ih {
            let row = (((py as f64 + 0.5) / ih as f64 * p.ny as f64) as usize).min(p.ny - 1);
            let vals = &p.values[row * p.nx..(row + 1) * p.nx];
            let start = (y0 + py) * stride + x0 * 3;
            let line = &mut buf[start..start + iw * 3];
            for (px, out) in line.chunks_exact_mut(3).enumerate() {
                out.copy_from_slice(&colour_of(vals[col_of[px]]));
            }
        }
    }
    let bar = Rect {
        x0: (grid_right + TICK.size + BAR_GAP).round(),
        y0: row_y[0],
        x1: (grid_right + TICK.size + BAR_GAP + BAR_W).round(),
        y1: row_y[rows - 1] + cell_h,
    };
    for py in bar.y0 as usize..bar.y1 as usize {
        let t = 1.0 - (py as f64 + 0.5 - bar.y0) / (bar.y1 - bar.y0);
        let c = lut[(t.clamp(0.0, 1.0) * 255.0).round() as usize];
        let start = py * stride + bar.x0 as usize * 3;
        for out in buf[start..start + (bar.x1 - bar.x0) as usize * 3].chunks_exact_mut(3) {
            out.copy_from_slice(&c);
        }
    }

    {
        let cv = Canvas::new(&mut buf, size, path)?;
        for (p, b) in fig.panels.iter().zip(&boxes) {
            draw_panel_axes(&cv, fig, p, b)?;
        }
        // Colour bar.
        let cs = Scale {
            lo: c_lo,
            hi: c_hi,
            log: false,
            p0: bar.y1,
            p1: bar.y0,
        };
        let cticks = ticks::for_scale(&cs, TICK.size, &y_extent)?;
        cv.outline(bar, FRAME.to_rgba())?;
        for t in &cticks {
            let yy = cs.px(t.value).round();
            cv.polyline(&[(bar.x1, yy), (bar.x1 + TICK_LEN, yy)], FRAME.to_rgba(), 1)?;
            if let Some(l) = &t.label {
                cv.text(
                    l,
                    bar.x1 + TICK_LEN + TICK_GAP,
                    yy,
                    TICK,
                    Align::Left,
                    VAlign::Middle,
                    TICK_TEXT,
                )?;
            }
        }
        let ctw_now = max_width(cticks.iter().filter_map(|t| t.label.as_deref()), TICK)?;
        cv.text_up(
            &fig.colour_label,
            bar.x1 + TICK_LEN + TICK_GAP + ctw_now + 10.0,
            0.5 * (bar.y0 + bar.y1),
            LABEL,
            TEXT,
        )?;
        if any_nan {
            let sw = Rect::new(bar.x0, bar.y1 + 12.0, BAR_W, 16.0);
            cv.fill(sw, rgb(NAN_GREY).to_rgba())?;
            cv.outline(sw, FRAME.to_rgba())?;
            cv.text(
                "no data",
                sw.x1 + 8.0,
                sw.y0 + 8.0,
                SMALL,
                Align::Left,
                VAlign::Middle,
                TICK_TEXT,
            )?;
        }
        if !fig.title.is_empty() {
            let centre = 0.5 * (PAD + grid_right);
            let tw = text_width(&fig.title, TITLE)?;
            let centre = centre.max(PAD + tw / 2.0);
            cv.text(
                &fig.title,
                centre,
                PAD,
                TITLE,
                Align::Centre,
                VAlign::Top,
                TEXT,
            )?;
        }
    }
    write_png(path, &buf, size)?;
    Ok(size)
}

fn draw_panel_axes(cv: &Canvas, fig: &MapFigure, p: &MapPanel, b: &PanelBox) -> Result<()> {
    let img = b.img;
    cv.outline(
        Rect {
            x0: img.x0 - 1.0,
            y0: img.y0 - 1.0,
            x1: img.x1,
            y1: img.y1,
        },
        FRAME.to_rgba(),
    )?;
    let inside = |v: f64, a: f64, c: f64| v >= a.min(c) - 0.5 && v <= a.max(c) + 0.5;
    if b.show_x {
        let xt: Vec<Tick> = ticks::for_scale(&b.xs, 1.2 * TICK.size, &|l| {
            max_width(l.iter().map(String::as_str), TICK)
        })?;
        for t in &xt {
            let x = b.xs.px(t.value).round();
            if !inside(x, img.x0, img.x1) {
                continue;
            }
            cv.polyline(&[(x, img.y1), (x, img.y1 + TICK_LEN)], FRAME.to_rgba(), 1)?;
            if let Some(l) = &t.label {
                cv.text(
                    l,
                    x,
                    img.y1 + TICK_LEN + TICK_GAP,
                    TICK,
                    Align::Centre,
                    VAlign::Top,
                    TICK_TEXT,
                )?;
            }
        }
        cv.text(
            &fig.x_label,
            0.5 * (img.x0 + img.x1),
            img.y1 + TICK_LEN + TICK_GAP + TICK.size + 6.0,
            LABEL,
            Align::Centre,
            VAlign::Top,
            TEXT,
        )?;
    }
    if b.show_y {
        let yt: Vec<Tick> = ticks::for_scale(&b.ys, TICK.size, &|_| Ok(TICK.size))?;
        let mut widest: f64 = 0.0;
        for t in &yt {
            let y = b.ys.px(t.value).round();
            if !inside(y, img.y0, img.y1) {
                continue;
            }
            cv.polyline(&[(img.x0 - TICK_LEN, y), (img.x0, y)], FRAME.to_rgba(), 1)?;
            if let Some(l) = &t.label {
                widest = widest.max(text_width(l, TICK)?);
                cv.text(
                    l,
                    img.x0 - TICK_LEN - TICK_GAP,
                    y,
                    TICK,
                    Align::Right,
                    VAlign::Middle,
                    TICK_TEXT,
                )?;
            }
        }
        cv.text_up(
            &fig.y_label,
            img.x0 - TICK_LEN - TICK_GAP - widest - 10.0 - LABEL.size,
            0.5 * (img.y0 + img.y1),
            LABEL,
            TEXT,
        )?;
    }
    cv.text(
        &p.title,
        0.5 * (img.x0 + img.x1),
        img.y0 - 6.0,
        PANEL_TITLE,
        Align::Centre,
        VAlign::Bottom,
        TEXT,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn panel(nx: usize, ny: usize, hole: bool) -> MapPanel {
        let mut values = Vec::with_capacity(nx * ny);
        for r in 0..ny {
            for c in 0..nx {
                let v = ((c as f64 * 0.3).sin() + (r as f64 * 0.2).cos()) * 100.0 + 300.0;
                values.push(if hole && r < ny / 3 && c < nx / 3 {
                    f64::NAN
                } else {
                    v
                });
            }
        }
        MapPanel {
            title: "t = 500 ns".into(),
            values,
            nx,
            ny,
            x_range: (-5.0, 5.0),
            y_range: (3.0, -3.0),
        }
    }

    fn figure(panels: Vec<MapPanel>) -> MapFigure {
        MapFigure {
            title: "maps".into(),
            panels,
            columns: 2,
            x_label: "x (mm)".into(),
            y_label: "y (mm)".into(),
            colour_label: "Vz (m/s)".into(),
            panel_size: (300, 200),
            equal_aspect: true,
            ..MapFigure::default()
        }
    }

    fn open(path: &Path) -> Result<image::RgbImage> {
        Ok(image::open(path)
            .map_err(|e| Error::format(path, e.to_string()))?
            .to_rgb8())
    }

    #[test]
    fn map_figure_writes_panels_colour_bar_and_nan_grey() -> Result<()> {
        let dir = tempfile::tempdir().map_err(|e| Error::io("tempdir", e))?;
        let path = dir.path().join("maps.png");
        let fig = figure(vec![
            panel(120, 80, true),
            panel(120, 80, false),
            panel(120, 80, false),
        ]);
        let size = map_figure(&path, &fig)?;
        let img = open(&path)?;
        assert_eq!(img.dimensions(), size);
        let mut seen = std::collections::HashSet::new();
        for p in img.pixels() {
            seen.insert(p.0);
        }
        assert!(seen.len() > 50, "blank figure");
        assert!(seen.contains(&NAN_GREY), "no-data grey missing");
        // Viridis' dark end is present (the colour bar at least).
        assert!(seen.contains(&VIRIDIS[0]));
        Ok(())
    }

    #[test]
    fn diverging_xt_map_without_equal_aspect() -> Result<()> {
        let dir = tempfile::tempdir().map_err(|e| Error::io("tempdir", e))?;
        let path = dir.path().join("xt.png");
        let mut p = panel(200, 150, false);
        p.y_range = (0.0, 1500.0);
        for v in p.values.iter_mut() {
            *v -= 300.0;
        }
        let fig = MapFigure {
            columns: 1,
            colormap: Colormap::Diverging,
            equal_aspect: false,
            panel_size: (500, 300),
            ..figure(vec![p])
        };
        let size = map_figure(&path, &fig)?;
        let img = open(&path)?;
        assert_eq!(img.dimensions(), size);
        assert!(size.0 > 500 && size.1 > 300);
        assert!(img.pixels().any(|p| p.0 == RDBU[0]));
        Ok(())
    }

    fn expect_invalid(fig: &MapFigure, needle: &str) {
        let dir = match tempfile::tempdir() {
            Ok(d) => d,
            Err(e) => panic!("tempdir: {e}"),
        };
        match map_figure(&dir.path().join("bad.png"), fig) {
            Ok(_) => panic!("expected an error containing {needle:?}"),
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.contains(needle), "{msg:?} lacks {needle:?}");
            }
        }
    }

    #[test]
    fn bad_maps_are_clear_errors() {
        expect_invalid(&figure(vec![]), "no panels");
        let mut p = panel(10, 10, false);
        p.values.pop();
        expect_invalid(&figure(vec![p]), "expected 100");
        let mut p = panel(10, 10, false);
        p.values.iter_mut().for_each(|v| *v = f64::NAN);
        expect_invalid(&figure(vec![p]), "NaN");
        let mut f = figure(vec![panel(10, 10, false)]);
        f.panel_size = (0, 0);
        expect_invalid(&f, "size");
        let mut f = figure(vec![panel(10, 10, false)]);
        f.columns = 0;
        expect_invalid(&f, "columns");
        let mut p = panel(10, 10, false);
        p.x_range = (1.0, 1.0);
        expect_invalid(&figure(vec![p]), "x_range");
        expect_invalid(&figure(vec![panel(1, 10, false)]), "2×2");
    }
}
