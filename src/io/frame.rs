//! One grayscale image in memory.

/// One grayscale camera frame, decoded to `f32` grey levels in the sensor's own
/// range (0 … 2^bit_depth − 1; an 8-bit image holds 0 … 255, a 10-bit one 0 … 1023).
///
/// Pixel `(x, y)` is `data[y * width + x]`; pixel centres are at integer
/// coordinates, origin top-left, x right, y down.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Bits per sample of the source (8, 10, 12 or 16).
    pub bit_depth: u8,
    /// Row-major grey levels, `width * height` of them.
    pub data: Vec<f32>,
}

impl Frame {
    /// A frame filled with zeros.
    pub fn zeros(width: usize, height: usize, bit_depth: u8) -> Self {
        Frame {
            width,
            height,
            bit_depth,
            data: vec![0.0; width * height],
        }
    }

    /// Grey level at integer pixel `(x, y)`.
    #[inline]
    pub fn get(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// The largest grey level the bit depth can hold.
    pub fn max_level(&self) -> f32 {
        ((1u32 << self.bit_depth) - 1) as f32
    }
}
