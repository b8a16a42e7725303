//! Chart primitives shared by every figure family: one theme (fonts, colours, axis labels
//! with units), line charts and maps, drawn with plotters into PNG files.
