//! Drawing surface: an RGB buffer, plotters on top of it for vector shapes and text, and
//! the PNG writer.
//!
//! Text is placed by its box (ascender to descender line) and drawn by [`super::text`].

use std::cell::RefCell;
use std::fmt::Display;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use image::codecs::png::PngEncoder;
use image::{ExtendedColorType, ImageEncoder};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::RGBAColor;

use super::text::{self, TextCmd};
use super::theme::Font;
use crate::error::{Error, Result};

/// Horizontal alignment of a text box on its anchor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Align {
    Left,
    Centre,
    Right,
}

/// Vertical alignment of a text box on its anchor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum VAlign {
    Top,
    Middle,
    Bottom,
}

/// Width in pixels of `text` in `font` (its height is `font.size`).
pub(crate) fn text_width(text: &str, font: Font) -> Result<f64> {
    text::width(text, font)
}

/// Widest of several texts.
pub(crate) fn max_width<'s>(texts: impl IntoIterator<Item = &'s str>, font: Font) -> Result<f64> {
    let mut w: f64 = 0.0;
    for t in texts {
        w = w.max(text_width(t, font)?);
    }
    Ok(w)
}

/// An axis-aligned rectangle in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Rect {
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
}

impl Rect {
    pub fn new(x0: f64, y0: f64, w: f64, h: f64) -> Self {
        Rect {
            x0,
            y0,
            x1: x0 + w,
            y1: y0 + h,
        }
    }
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.x0 && x <= self.x1 && y >= self.y0 && y <= self.y1
    }
    pub fn intersects(&self, o: &Rect) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }
    pub fn grow(&self, d: f64) -> Rect {
        Rect {
            x0: self.x0 - d,
            y0: self.y0 - d,
            x1: self.x1 + d,
            y1: self.y1 + d,
        }
    }
}

/// A new RGB buffer of `size`, filled with `colour`.
pub(crate) fn new_buffer(size: (u32, u32), colour: [u8; 3]) -> Vec<u8> {
    let n = size.0 as usize * size.1 as usize;
    let mut buf = Vec::with_capacity(3 * n);
    for _ in 0..n {
        buf.extend_from_slice(&colour);
    }
    buf
}

/// Drawing on a borrowed RGB buffer: lines anti-aliased here, other shapes through
/// plotters (a bitmap backend wrapped around the buffer for each call, so both can be
/// interleaved in drawing order), text through [`super::text`]. Every error names the
/// figure's file.
pub(crate) struct Canvas<'a> {
    buf: RefCell<&'a mut [u8]>,
    size: (u32, u32),
    path: PathBuf,
}

fn px(v: f64) -> i32 {
    v.round() as i32
}

impl<'a> Canvas<'a> {
    pub fn new(buf: &'a mut [u8], size: (u32, u32), path: &Path) -> Result<Self> {
        if buf.len() != 3 * size.0 as usize * size.1 as usize {
            return Err(Error::format(
                path,
                "could not set up the drawing buffer: wrong buffer length",
            ));
        }
        Ok(Canvas {
            buf: RefCell::new(buf),
            size,
            path: path.to_path_buf(),
        })
    }

    fn err(&self, e: impl Display) -> Error {
        Error::format(&self.path, format!("could not draw the figure: {e}"))
    }

    /// Run plotters drawing calls on the buffer.
    fn with_area<F>(&self, f: F) -> Result<()>
    where
        F: FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> std::result::Result<(), String>,
    {
        let mut guard = self.buf.borrow_mut();
        let backend = BitMapBackend::with_buffer_and_format(&mut guard, self.size)
            .map_err(|e| self.err(e))?;
        let area = backend.into_drawing_area();
        f(&area).map_err(|e| self.err(e))?;
        area.present().map_err(|e| self.err(e))
    }

    /// An anti-aliased polyline of `width` px: each pixel takes the coverage of the
    /// nearest segment (a round-capped stroke), so joints of translucent lines are not
    /// blended twice.
    pub fn polyline(&self, pts: &[(f64, f64)], colour: RGBAColor, width: u32) -> Result<()> {
        if pts.len() < 2 {
            return Ok(());
        }
        let r = 0.5 * f64::from(width.max(1));
        let (w, h) = (self.size.0 as i64, self.size.1 as i64);
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for &(x, y) in pts {
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
        }
        let ix0 = ((x0 - r - 1.0).floor() as i64).max(0);
        let iy0 = ((y0 - r - 1.0).floor() as i64).max(0);
        let ix1 = ((x1 + r + 1.0).ceil() as i64).min(w - 1);
        let iy1 = ((y1 + r + 1.0).ceil() as i64).min(h - 1);
        if ix1 < ix0 || iy1 < iy0 {
            return Ok(());
        }
        let bw = (ix1 - ix0 + 1) as usize;
        let mut cov = vec![0f32; bw * (iy1 - iy0 + 1) as usize];
        for seg in pts.windows(2) {
            let (a, b) = (seg[0], seg[1]);
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let len2 = dx * dx + dy * dy;
            let sx0 = ((a.0.min(b.0) - r - 1.0).floor() as i64).max(ix0);
            let sx1 = ((a.0.max(b.0) + r + 1.0).ceil() as i64).min(ix1);
            let sy0 = ((a.1.min(b.1) - r - 1.0).floor() as i64).max(iy0);
            let sy1 = ((a.1.max(b.1) + r + 1.0).ceil() as i64).min(iy1);
            for y in sy0..=sy1 {
                for x in sx0..=sx1 {
                    let (px, py) = (x as f64 - a.0, y as f64 - a.1);
                    let t = if len2 > 0.0 {
                        ((px * dx + py * dy) / len2).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    let d = ((px - t * dx).powi(2) + (py - t * dy).powi(2)).sqrt();
                    let c = (r + 0.5 - d).clamp(0.0, 1.0) as f32;
                    let k = (y - iy0) as usize * bw + (x - ix0) as usize;
                    if c > cov[k] {
                        cov[k] = c;
                    }
                }
            }
        }
        let (cr, cg, cb) = colour.rgb();
        let rgb = [f64::from(cr), f64::from(cg), f64::from(cb)];
        let alpha = colour.alpha();
        let mut buf = self.buf.borrow_mut();
        for (k, &c) in cov.iter().enumerate() {
            if c <= 0.0 {
                continue;
            }
            let (x, y) = (ix0 + (k % bw) as i64, iy0 + (k / bw) as i64);
            let i = 3 * (y * w + x) as usize;
            let a = f64::from(c) * alpha;
            for ch in 0..3 {
                let old = f64::from(buf[i + ch]);
                buf[i + ch] = (old + (rgb[ch] - old) * a).round() as u8;
            }
        }
        Ok(())
    }

    /// A dashed polyline: `dash` px drawn, `gap` px skipped, along the path.
    pub fn dashed(
        &self,
        pts: &[(f64, f64)],
        colour: RGBAColor,
        width: u32,
        dash: f64,
        gap: f64,
    ) -> Result<()> {
        let period = dash + gap;
        let mut phase = 0.0; // distance into the current period
        let mut piece: Vec<(f64, f64)> = Vec::new();
        for w in pts.windows(2) {
            let (a, b) = (w[0], w[1]);
            let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
            if len == 0.0 {
                continue;
            }
            let mut s = 0.0;
            while s < len {
                let on = phase < dash;
                let left = if on { dash - phase } else { period - phase };
                let step = left.min(len - s);
                let p0 = (a.0 + (b.0 - a.0) * s / len, a.1 + (b.1 - a.1) * s / len);
                let s1 = s + step;
                let p1 = (a.0 + (b.0 - a.0) * s1 / len, a.1 + (b.1 - a.1) * s1 / len);
                if on {
                    if piece.is_empty() {
                        piece.push(p0);
                    }
                    piece.push(p1);
                }
                phase += step;
                s = s1;
                if phase >= period - 1e-9 {
                    phase = 0.0;
                }
                if !on || phase >= dash - 1e-9 {
                    if piece.len() >= 2 {
                        self.polyline(&piece, colour, width)?;
                    }
                    piece.clear();
                }
            }
        }
        if piece.len() >= 2 {
            self.polyline(&piece, colour, width)?;
        }
        Ok(())
    }

    /// A filled rectangle.
    pub fn fill(&self, r: Rect, colour: RGBAColor) -> Result<()> {
        self.with_area(|a| {
            a.draw(&Rectangle::new(
                [(px(r.x0), px(r.y0)), (px(r.x1), px(r.y1))],
                colour.filled(),
            ))
            .map_err(|e| e.to_string())
        })
    }

    /// The outline of a rectangle, 1 px.
    pub fn outline(&self, r: Rect, colour: RGBAColor) -> Result<()> {
        self.with_area(|a| {
            a.draw(&Rectangle::new(
                [(px(r.x0), px(r.y0)), (px(r.x1), px(r.y1))],
                ShapeStyle {
                    color: colour,
                    filled: false,
                    stroke_width: 1,
                },
            ))
            .map_err(|e| e.to_string())
        })
    }

    /// A filled polygon.
    pub fn polygon(&self, pts: &[(f64, f64)], colour: RGBAColor) -> Result<()> {
        let p: Vec<(i32, i32)> = pts.iter().map(|&(x, y)| (px(x), px(y))).collect();
        self.with_area(|a| {
            a.draw(&Polygon::new(p, colour.filled()))
                .map_err(|e| e.to_string())
        })
    }

    /// An anti-aliased filled circle of radius `r` px.
    pub fn disc(&self, x: f64, y: f64, r: f64, colour: RGBAColor) -> Result<()> {
        let (w, h) = (i64::from(self.size.0), i64::from(self.size.1));
        let (cr, cg, cb) = colour.rgb();
        let rgb = [f64::from(cr), f64::from(cg), f64::from(cb)];
        let alpha = colour.alpha();
        let mut buf = self.buf.borrow_mut();
        let y0 = ((y - r - 1.0).floor() as i64).max(0);
        let y1 = ((y + r + 1.0).ceil() as i64).min(h - 1);
        let x0 = ((x - r - 1.0).floor() as i64).max(0);
        let x1 = ((x + r + 1.0).ceil() as i64).min(w - 1);
        for py in y0..=y1 {
            for px in x0..=x1 {
                let d = ((px as f64 - x).powi(2) + (py as f64 - y).powi(2)).sqrt();
                let a = (r + 0.5 - d).clamp(0.0, 1.0) * alpha;
                if a <= 0.0 {
                    continue;
                }
                let i = 3 * (py * w + px) as usize;
                for ch in 0..3 {
                    let old = f64::from(buf[i + ch]);
                    buf[i + ch] = (old + (rgb[ch] - old) * a).round() as u8;
                }
            }
        }
        Ok(())
    }

    /// Horizontal text whose box (width × `font.size`) is aligned on `(x, y)`.
    #[allow(clippy::too_many_arguments)]
    pub fn text(
        &self,
        text: &str,
        x: f64,
        y: f64,
        font: Font,
        align: Align,
        valign: VAlign,
        colour: RGBColor,
    ) -> Result<()> {
        if text.is_empty() {
            return Ok(());
        }
        let w = text_width(text, font)?;
        let left = match align {
            Align::Left => x,
            Align::Centre => x - w / 2.0,
            Align::Right => x - w,
        };
        let top = match valign {
            VAlign::Top => y,
            VAlign::Middle => y - font.size / 2.0,
            VAlign::Bottom => y - font.size,
        };
        let cmd = TextCmd {
            text: text.to_string(),
            x: left,
            y: top,
            font,
            colour: [colour.0, colour.1, colour.2],
            up: false,
        };
        text::render(&mut self.buf.borrow_mut(), self.size, &[cmd])
    }

    /// Text reading upwards (rotated a quarter turn anticlockwise), its box centred
    /// vertically on `centre_y` with its ascender side at `left`.
    pub fn text_up(
        &self,
        text: &str,
        left: f64,
        centre_y: f64,
        font: Font,
        colour: RGBColor,
    ) -> Result<()> {
        if text.is_empty() {
            return Ok(());
        }
        let w = text_width(text, font)?;
        let cmd = TextCmd {
            text: text.to_string(),
            x: left,
            y: centre_y + w / 2.0,
            font,
            colour: [colour.0, colour.1, colour.2],
            up: true,
        };
        text::render(&mut self.buf.borrow_mut(), self.size, &[cmd])
    }
}

/// Check a figure size: both sides at least `min` px and the buffer not absurdly large.
pub(crate) fn check_size(what: &str, size: (u32, u32), min: (u32, u32)) -> Result<()> {
    const MAX_SIDE: u32 = 20_000;
    if size.0 < min.0 || size.1 < min.1 || size.0 > MAX_SIDE || size.1 > MAX_SIDE {
        return Err(Error::invalid(
            what,
            format!(
                "size {}x{} px; each side must be between {}x{} and {MAX_SIDE} px",
                size.0, size.1, min.0, min.1
            ),
        ));
    }
    Ok(())
}

/// Write an RGB buffer as a PNG, through a temporary file in the same folder renamed into
/// place.
pub(crate) fn write_png(path: &Path, buf: &[u8], size: (u32, u32)) -> Result<()> {
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let name = path.file_name().ok_or_else(|| {
        Error::invalid(
            "figure path",
            format!("{} has no file name", path.display()),
        )
    })?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let tmp = dir.join(format!(
        ".{}.{}-{}.tmp",
        name.to_string_lossy(),
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let result = (|| {
        let file = File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        let mut out = BufWriter::new(file);
        PngEncoder::new(&mut out)
            .write_image(buf, size.0, size.1, ExtendedColorType::Rgb8)
            .map_err(|e| Error::format(path, format!("could not encode the PNG: {e}")))?;
        out.flush().map_err(|e| Error::io(&tmp, e))?;
        drop(out);
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
