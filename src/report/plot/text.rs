//! Text rendering with ab_glyph and the embedded DejaVu Sans.
//!
//! Text is laid out and rasterised here rather than by plotters: with its ab_glyph font
//! backend, plotters 0.3.7 drops each glyph's left side bearing (uneven letter spacing) and
//! puts the baseline half a font size below the anchor.

use std::sync::OnceLock;

use ab_glyph::{point, Font as _, FontRef, PxScale, ScaleFont};

use super::theme::Font;
use crate::error::{Error, Result};

struct Faces {
    regular: FontRef<'static>,
    bold: FontRef<'static>,
}

fn faces() -> Result<&'static Faces> {
    static FACES: OnceLock<Option<Faces>> = OnceLock::new();
    FACES
        .get_or_init(|| {
            Some(Faces {
                regular: FontRef::try_from_slice(dejavu::sans::regular()).ok()?,
                bold: FontRef::try_from_slice(dejavu::sans::bold()).ok()?,
            })
        })
        .as_ref()
        .ok_or_else(|| Error::invalid("font", "the embedded DejaVu Sans font could not be read"))
}

fn face(font: Font) -> Result<&'static FontRef<'static>> {
    let f = faces()?;
    Ok(if font.bold { &f.bold } else { &f.regular })
}

/// Check that the fonts load.
pub(crate) fn ensure_fonts() -> Result<()> {
    faces().map(|_| ())
}

/// Glyph positions along the baseline (origin at the start) and the advance width.
fn layout(text: &str, font: Font) -> Result<(Vec<ab_glyph::Glyph>, f64)> {
    let f = face(font)?;
    let scale = PxScale::from(font.size as f32);
    let sf = f.as_scaled(scale);
    let mut x = 0f32;
    let mut prev = None;
    let mut glyphs = Vec::with_capacity(text.len());
    for c in text.chars() {
        let id = sf.glyph_id(c);
        if let Some(p) = prev {
            x += sf.kern(p, id);
        }
        glyphs.push(id.with_scale_and_position(scale, point(x, 0.0)));
        x += sf.h_advance(id);
        prev = Some(id);
    }
    Ok((glyphs, f64::from(x)))
}

/// Advance width of `text` in px.
pub(crate) fn width(text: &str, font: Font) -> Result<f64> {
    Ok(layout(text, font)?.1)
}

/// Distance from the top of the text box to the baseline, px (the box is `font.size`
/// high: ascender to descender).
pub(crate) fn ascent(font: Font) -> Result<f64> {
    let f = face(font)?;
    Ok(f64::from(
        f.as_scaled(PxScale::from(font.size as f32)).ascent(),
    ))
}

/// A queued text: its box's top-left corner (for upright text) or, for text reading
/// upwards, the box's left edge and the bottom where the text starts.
#[derive(Debug, Clone)]
pub(crate) struct TextCmd {
    pub text: String,
    pub x: f64,
    pub y: f64,
    pub font: Font,
    pub colour: [u8; 3],
    pub up: bool,
}

/// Draw queued texts into an RGB buffer of `size`.
pub(crate) fn render(buf: &mut [u8], size: (u32, u32), cmds: &[TextCmd]) -> Result<()> {
    let (w, h) = (size.0 as i64, size.1 as i64);
    for cmd in cmds {
        let f = face(cmd.font)?;
        let asc = ascent(cmd.font)?;
        let (glyphs, _) = layout(&cmd.text, cmd.font)?;
        for g in glyphs {
            let Some(outline) = f.outline_glyph(g) else {
                continue;
            };
            let b = outline.px_bounds();
            let (bx, by) = (f64::from(b.min.x), f64::from(b.min.y));
            outline.draw(|gx, gy, cov| {
                // (u, v): along the text and down from the baseline.
                let u = bx + f64::from(gx);
                let v = by + f64::from(gy);
                let (px, py) = if cmd.up {
                    (cmd.x + asc + v, cmd.y - u - 1.0)
                } else {
                    (cmd.x + u, cmd.y + asc + v)
                };
                let (px, py) = (px.round() as i64, py.round() as i64);
                if px < 0 || py < 0 || px >= w || py >= h {
                    return;
                }
                let a = f64::from(cov.clamp(0.0, 1.0));
                let i = 3 * (py * w + px) as usize;
                for k in 0..3 {
                    let old = f64::from(buf[i + k]);
                    buf[i + k] = (old + (f64::from(cmd.colour[k]) - old) * a).round() as u8;
                }
            });
        }
    }
    Ok(())
}
