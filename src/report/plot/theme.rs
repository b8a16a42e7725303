//! The shared look: fonts, sizes and colours.

use plotters::style::RGBColor;

pub(crate) use super::text::ensure_fonts;

/// Okabe–Ito colour-blind-safe qualitative palette, ordered so that the first colours
/// differ most; yellow (hard to see on white) comes last.
const OKABE_ITO: [[u8; 3]; 8] = [
    [0x00, 0x72, 0xB2], // blue
    [0xD5, 0x5E, 0x00], // vermillion
    [0x00, 0x9E, 0x73], // bluish green
    [0xCC, 0x79, 0xA7], // reddish purple
    [0xE6, 0x9F, 0x00], // orange
    [0x56, 0xB4, 0xE9], // sky blue
    [0x00, 0x00, 0x00], // black
    [0xF0, 0xE4, 0x42], // yellow
];

/// Colour `index` of the series palette (Okabe–Ito, cycling after 8 colours), as RGB.
///
/// A series' `colour` indexes this palette, so text or tables that refer to a series can
/// use the same colour.
pub fn palette(index: usize) -> [u8; 3] {
    OKABE_ITO[index % OKABE_ITO.len()]
}

pub(crate) fn rgb(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

pub(crate) const BACKGROUND: [u8; 3] = [0xFF, 0xFF, 0xFF];
pub(crate) const TEXT: RGBColor = RGBColor(0x1A, 0x1A, 0x1A);
pub(crate) const TICK_TEXT: RGBColor = RGBColor(0x33, 0x33, 0x33);
pub(crate) const FRAME: RGBColor = RGBColor(0x40, 0x40, 0x40);
pub(crate) const GRID: RGBColor = RGBColor(0xE2, 0xE2, 0xE2);
pub(crate) const GRID_MINOR: RGBColor = RGBColor(0xF0, 0xF0, 0xF0);
pub(crate) const MARKER: [u8; 3] = [0x44, 0x44, 0x44];
pub(crate) const SPAN: [u8; 3] = [0x80, 0x80, 0x80];
pub(crate) const SPAN_TEXT: [u8; 3] = [0x58, 0x58, 0x58];
/// Default colour of faint traces: neutral, so a bold series drawn over them stands out.
pub(crate) const FAINT: [u8; 3] = [0x60, 0x60, 0x60];
pub(crate) const BOX_EDGE: RGBColor = RGBColor(0xB0, 0xB0, 0xB0);
/// Cells without data in maps.
pub(crate) const NAN_GREY: [u8; 3] = [0xC8, 0xC8, 0xC8];

/// A font: plotters' size is the pixel height from descender to ascender; DejaVu Sans has
/// an em of `size / 1.164`, so size 19 is a 16.3 px font.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Font {
    pub size: f64,
    pub bold: bool,
}

pub(crate) const TICK: Font = Font {
    size: 19.0,
    bold: false,
};
pub(crate) const LABEL: Font = Font {
    size: 22.0,
    bold: false,
};
pub(crate) const TITLE: Font = Font {
    size: 25.0,
    bold: true,
};
pub(crate) const PANEL_TITLE: Font = Font {
    size: 21.0,
    bold: false,
};
pub(crate) const SMALL: Font = Font {
    size: 19.0,
    bold: false,
};

/// Outer padding of a figure (px).
pub(crate) const PAD: f64 = 14.0;
/// Length of the tick marks (px).
pub(crate) const TICK_LEN: f64 = 6.0;
