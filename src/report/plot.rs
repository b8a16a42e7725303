//! Chart primitives shared by every figure family: one theme (fonts, colours, axis labels
//! with units), line charts and maps, drawn with plotters into PNG files.
//!
//! Two primitives cover the figures of a report:
//!
//! - [`line_chart`]: x–y series ([`SeriesKind::Line`], dashed, points, histogram steps,
//!   faint bundles of traces) on linear or log axes, with vertical markers, shaded
//!   x-intervals, a legend and a box of notes (a fitted equation). A scatter plot with its
//!   fit is a [`LineChart`] with a `Points` series, a `Line` series and a note.
//! - [`map_figure`]: a grid of colour-mapped panels (velocity maps, x–t images) sharing one
//!   colour bar.
//!
//! # Theme
//! White background, light grid, DejaVu Sans (embedded, so figures look the same on every
//! machine), tick labels of 16 px or more, the Okabe–Ito colour-blind-safe palette for
//! series ([`palette`]), viridis for maps and ColorBrewer's RdBu for signed quantities.
//! Ticks are 1–2–5 multiples of a power of ten; log axes carry decades (`10⁵`).
//!
//! # Conventions
//! Values are plotted in the units of the axis labels given by the caller (convert SI to
//! ns or µs before plotting, and say so in the label: `"time (ns)"`). A NaN in a line
//! series breaks the line there; NaN points are not drawn. Images are written as RGB PNG
//! through a temporary file in the target's folder, renamed into place, so a reader never
//! sees half a file.
//!
//! ## References
//! - Okabe, M. & Ito, K. (2008), *Color Universal Design*, <https://jfly.uni-koeln.de/color/>.
//! - van der Walt, S. & Smith, N. (2015), *mpl colormaps* (viridis).
//! - Brewer, C. A., *ColorBrewer 2.0* (RdBu, colour-blind safe), <https://colorbrewer2.org>.

mod canvas;
mod line;
mod map;
mod text;
mod theme;
mod ticks;

pub use line::{
    line_chart, Axis, LegendPos, LineChart, Marker, PointLabel, Series, SeriesKind, Span,
};
pub use map::{map_figure, Colormap, MapFigure, MapPanel};
pub use theme::palette;

// Drawing primitives for other stages' diagnostic images (calibrate --debug-images).
pub(crate) use canvas::{write_png, Align, Canvas, VAlign};
pub(crate) use theme::Font;
