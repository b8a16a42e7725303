//! JPEG, PNG and BMP frames, decoded by the `image` crate, and the colour-to-grey rule shared
//! with the TIFF reader.
//!
//! Grey images (8- or 16-bit, with or without alpha) give their grey levels; colour images
//! (RGB, RGBA, and palette PNG/BMP, which the `image` crate expands to RGB) give the
//! luminance [`luminance`]. The bit depth is the file's sample size (8, or 16 for a 16-bit
//! PNG). Floating-point images are refused.

use std::path::Path;

use image::{DynamicImage, ImageDecoder, ImageReader};

use super::stack::{Conversion, Header, READS};
use super::Frame;
use crate::error::{Error, Result};

/// Grey level of a colour pixel: the luma `Y = 0.299 R + 0.587 G + 0.114 B` with the
/// ITU-R BT.601 weights (Recommendation ITU-R BT.601-7, section 2.5.1; also Pillow's
/// `convert("L")` and OpenCV's `COLOR_RGB2GRAY`), in the samples' own range and not rounded.
/// A pixel with R = G = B keeps that grey level exactly.
pub fn luminance(r: f32, g: f32, b: f32) -> f32 {
    if r == g && g == b {
        return r;
    }
    (0.299 * f64::from(r) + 0.587 * f64::from(g) + 0.114 * f64::from(b)) as f32
}

fn reader(path: &Path) -> Result<ImageReader<std::io::BufReader<std::fs::File>>> {
    let r = ImageReader::open(path)
        .map_err(|e| Error::io(path, e))?
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?;
    match r.format() {
        Some(image::ImageFormat::Jpeg | image::ImageFormat::Png | image::ImageFormat::Bmp) => Ok(r),
        Some(other) => Err(Error::format(
            path,
            format!("a {other:?} file; shockdic reads TIFF, JPEG, PNG and BMP images"),
        )),
        None => Err(Error::format(
            path,
            "not a readable image file (neither TIFF, JPEG, PNG nor BMP content)",
        )),
    }
}

/// Size, depth and colour of a JPEG/PNG/BMP file, from its header only.
pub(crate) fn header(path: &Path) -> Result<Header> {
    let decoder = reader(path)?
        .into_decoder()
        .map_err(|e| Error::format(path, format!("cannot read the image header: {e}")))?;
    let (w, h) = decoder.dimensions();
    let (bit_depth, conversion) = kind(decoder.color_type()).map_err(|m| Error::format(path, m))?;
    Ok(Header {
        width: w as usize,
        height: h as usize,
        bit_depth,
        conversion,
    })
}

fn kind(c: image::ColorType) -> std::result::Result<(u8, Option<Conversion>), String> {
    use image::ColorType as C;
    Ok(match c {
        C::L8 => (8, None),
        C::La8 => (8, Some(Conversion::GreyExtra)),
        C::Rgb8 => (8, Some(Conversion::Rgb)),
        C::Rgba8 => (8, Some(Conversion::Rgba)),
        C::L16 => (16, None),
        C::La16 => (16, Some(Conversion::GreyExtra)),
        C::Rgb16 => (16, Some(Conversion::Rgb)),
        C::Rgba16 => (16, Some(Conversion::Rgba)),
        C::Rgb32F | C::Rgba32F => return Err(format!("32-bit float samples; {READS}")),
        other => return Err(format!("{other:?} samples; {READS}")),
    })
}

/// Decode a JPEG/PNG/BMP file to grey levels.
pub(crate) fn decode(path: &Path) -> Result<(Frame, Header)> {
    let header = header(path)?;
    let image = reader(path)?
        .decode()
        .map_err(|e| Error::format(path, format!("cannot decode pixels: {e}")))?;
    let (w, h) = (image.width() as usize, image.height() as usize);
    let data: Vec<f32> = match &image {
        DynamicImage::ImageLuma8(b) => b.as_raw().iter().map(|&v| f32::from(v)).collect(),
        DynamicImage::ImageLumaA8(b) => b
            .as_raw()
            .chunks_exact(2)
            .map(|p| f32::from(p[0]))
            .collect(),
        DynamicImage::ImageRgb8(b) => rgb(b.as_raw(), 3),
        DynamicImage::ImageRgba8(b) => rgb(b.as_raw(), 4),
        DynamicImage::ImageLuma16(b) => b.as_raw().iter().map(|&v| f32::from(v)).collect(),
        DynamicImage::ImageLumaA16(b) => b
            .as_raw()
            .chunks_exact(2)
            .map(|p| f32::from(p[0]))
            .collect(),
        DynamicImage::ImageRgb16(b) => rgb(b.as_raw(), 3),
        DynamicImage::ImageRgba16(b) => rgb(b.as_raw(), 4),
        _ => {
            return Err(Error::format(
                path,
                format!("{:?} samples; {READS}", image.color()),
            ))
        }
    };
    if (w, h) != (header.width, header.height) || data.len() != w * h {
        return Err(Error::format(
            path,
            format!(
                "decoded {w}x{h} px ({} levels) but the header says {}x{} px",
                data.len(),
                header.width,
                header.height
            ),
        ));
    }
    let frame = Frame {
        width: w,
        height: h,
        bit_depth: header.bit_depth,
        data,
    };
    Ok((frame, header))
}

fn rgb<T: Copy + Into<f32>>(v: &[T], step: usize) -> Vec<f32> {
    v.chunks_exact(step)
        .map(|p| luminance(p[0].into(), p[1].into(), p[2].into()))
        .collect()
}
