//! Drawing surface: an RGB buffer, plotters on top of it for vector shapes and text, and
//! the PNG writer.
//!
//! Text is placed by its box (ascender to descender line) and drawn by [`super::text`]
//! after the shapes.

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

/// Plotters drawing on a borrowed RGB buffer; every error names the figure's file.
pub(crate) struct Canvas<'a> {
    area: DrawingArea<BitMapBackend<'a>, Shift>,
    path: PathBuf,
    texts: RefCell<Vec<TextCmd>>,
}

fn px(v: f64) -> i32 {
    v.round() as i32
}

impl<'a> Canvas<'a> {
    pub fn new(buf: &'a mut [u8], size: (u32, u32), path: &Path) -> Result<Self> {
        let backend = BitMapBackend::with_buffer_and_format(buf, size).map_err(|e| {
            Error::format(path, format!("could not set up the drawing buffer: {e}"))
        })?;
        Ok(Canvas {
            area: backend.into_drawing_area(),
            path: path.to_path_buf(),
            texts: RefCell::new(Vec::new()),
        })
    }

    fn err(&self, e: impl Display) -> Error {
        Error::format(&self.path, format!("could not draw the figure: {e}"))
    }

    /// A polyline of `width` px.
    pub fn polyline(&self, pts: &[(f64, f64)], colour: RGBAColor, width: u32) -> Result<()> {
        if pts.len() < 2 {
            return Ok(());
        }
        let p: Vec<(i32, i32)> = pts.iter().map(|&(x, y)| (px(x), px(y))).collect();
        let style = ShapeStyle {
            color: colour,
            filled: false,
            stroke_width: width.max(1),
        };
        self.area
            .draw(&PathElement::new(p, style))
            .map_err(|e| self.err(e))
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
        self.area
            .draw(&Rectangle::new(
                [(px(r.x0), px(r.y0)), (px(r.x1), px(r.y1))],
                colour.filled(),
            ))
            .map_err(|e| self.err(e))
    }

    /// The outline of a rectangle, 1 px.
    pub fn outline(&self, r: Rect, colour: RGBAColor) -> Result<()> {
        self.area
            .draw(&Rectangle::new(
                [(px(r.x0), px(r.y0)), (px(r.x1), px(r.y1))],
                ShapeStyle {
                    color: colour,
                    filled: false,
                    stroke_width: 1,
                },
            ))
            .map_err(|e| self.err(e))
    }

    /// A filled polygon.
    pub fn polygon(&self, pts: &[(f64, f64)], colour: RGBAColor) -> Result<()> {
        let p: Vec<(i32, i32)> = pts.iter().map(|&(x, y)| (px(x), px(y))).collect();
        self.area
            .draw(&Polygon::new(p, colour.filled()))
            .map_err(|e| self.err(e))
    }

    /// A filled circle of radius `r` px.
    pub fn disc(&self, x: f64, y: f64, r: f64, colour: RGBAColor) -> Result<()> {
        self.area
            .draw(&Circle::new((px(x), px(y)), px(r), colour.filled()))
            .map_err(|e| self.err(e))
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
        self.texts.borrow_mut().push(TextCmd {
            text: text.to_string(),
            x: left,
            y: top,
            font,
            colour: [colour.0, colour.1, colour.2],
            up: false,
        });
        Ok(())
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
        self.texts.borrow_mut().push(TextCmd {
            text: text.to_string(),
            x: left,
            y: centre_y + w / 2.0,
            font,
            colour: [colour.0, colour.1, colour.2],
            up: true,
        });
        Ok(())
    }

    /// Flush plotters' drawing into the buffer; returns the queued texts, to be drawn on
    /// top with [`text::render`] once the buffer is free.
    pub fn finish(self) -> Result<Vec<TextCmd>> {
        self.area.present().map_err(|e| self.err(e))?;
        Ok(self.texts.into_inner())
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
