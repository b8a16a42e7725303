//! TIFF files: the writer of grayscale frames and stacks, and the TIFF side of the frame
//! readers ([`FrameStack`](super::FrameStack), [`read_frame`](super::read_frame)).
//!
//! # What is read
//!
//! Decoding (strips or tiles; no compression, LZW, Deflate or PackBits; either byte order;
//! BigTIFF) is the `tiff` crate's. On top of it:
//!
//! - **Grey** 8- and 16-bit unsigned samples are the grey levels `0 … 2^b − 1`. High-speed
//!   cameras store 10- and 12-bit data in 16-bit samples; the true depth is then written in the
//!   standard tag `MaxSampleValue` (281) as `2^b − 1` (TIFF 6.0, section 8). The reader
//!   honours that tag (depth = number of bits needed to hold it) and falls back to
//!   `BitsPerSample`; [`write_frame_tiff`] and [`TiffStackWriter`] always write it. A pixel
//!   above `2^b − 1` is an error, not a silently wrong grey level. Bit-packed samples
//!   (`BitsPerSample` = 10 or 12) are refused with a clear error asking for 16-bit samples.
//! - **Palette** (`PhotometricInterpretation` = RGBPalette, 8- or 16-bit indices): the
//!   `tiff` crate refuses these, so the reader presents such a page to it as BlackIsZero (the
//!   index samples decode like grey ones; the file is not changed, the two bytes of the tag
//!   value are replaced as they are read) and looks every index up in the `ColorMap` tag
//!   itself. The map's 16-bit values are scaled to the file's depth as Pillow does
//!   (`TiffImagePlugin`: `value // 256` for 8-bit indices; 16-bit indices keep the 16-bit
//!   values, as tifffile's raw map). A grey map (R = G = B for every entry) gives its grey
//!   levels exactly; a colour map gives each entry's luminance (below). A map whose entries
//!   are all below 256 is an 8-bit map written against the specification; it is taken as
//!   8-bit, as libtiff's `tif_getimage.c` (`checkcmap`) does, with a note.
//! - **RGB / RGBA** 8- or 16-bit (chunky or planar): the luminance
//!   `Y = 0.299 R + 0.587 G + 0.114 B` (ITU-R BT.601 luma weights; alpha ignored), not
//!   rounded; a pixel with R = G = B keeps that grey level exactly.
//! - **Grey with extra samples** (grey + alpha): the grey sample.
//!
//! Anything else (floating-point or signed samples, 32-bit integers, CMYK, YCbCr, Lab, …) is
//! an error naming the file and what it holds.

use std::collections::HashSet;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use tiff::decoder::{Decoder, DecodingResult};
use tiff::encoder::{colortype, TiffEncoder};
use tiff::tags::Tag;
use tiff::ColorType;

use super::image::luminance;
use super::stack::{page_path, Conversion, Header, Loc, READS};
use super::Frame;
use crate::error::{Error, Result};

// The readers' old home: `shockdic::io::tiff::FrameStack` and friends still resolve.
pub use super::stack::{read_frame, FrameIter, FrameSource, FrameStack};

/// Write one frame as a single-page grayscale TIFF (uncompressed).
///
/// The samples are 8-bit when `frame.bit_depth <= 8`, else 16-bit; `MaxSampleValue` is set to
/// `2^bit_depth − 1` so that a 10- or 12-bit frame reads back with its true depth. Grey levels
/// are rounded to the nearest integer and clamped to `0 … 2^bit_depth − 1`, as a sensor
/// saturates; a NaN or infinite level is an error.
pub fn write_frame_tiff(path: impl AsRef<Path>, frame: &Frame) -> Result<()> {
    let mut writer = TiffStackWriter::create(path)?;
    writer.push(frame)?;
    writer.finish()
}

/// Write frames as the pages of one multi-page TIFF file (see [`TiffStackWriter`]).
pub fn write_multipage_tiff<'a>(
    path: impl AsRef<Path>,
    frames: impl IntoIterator<Item = &'a Frame>,
) -> Result<()> {
    let mut writer = TiffStackWriter::create(path)?;
    for frame in frames {
        writer.push(frame)?;
    }
    writer.finish()
}

/// Streaming writer of a multi-page grayscale TIFF: one page per [`push`](Self::push), so a
/// renderer can write a long stack without holding it in memory.
///
/// Pages are encoded as in [`write_frame_tiff`]. All pages must share the first page's size and
/// bit depth, as [`FrameStack`] requires when reading the file back.
pub struct TiffStackWriter {
    path: PathBuf,
    // Unbuffered: `TiffEncoder` cannot hand back its writer for a checked flush, and it
    // writes whole strips, so a buffer would gain little.
    encoder: TiffEncoder<File>,
    first: Option<(usize, usize, u8)>,
    pages: usize,
    scratch8: Vec<u8>,
    scratch16: Vec<u16>,
}

impl TiffStackWriter {
    /// Create (or truncate) the file.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|e| Error::io(&path, e))?;
        let encoder = TiffEncoder::new(file)
            .map_err(|e| Error::format(&path, format!("cannot start TIFF file: {e}")))?;
        Ok(TiffStackWriter {
            path,
            encoder,
            first: None,
            pages: 0,
            scratch8: Vec::new(),
            scratch16: Vec::new(),
        })
    }

    /// Append one frame as the next page.
    pub fn push(&mut self, frame: &Frame) -> Result<()> {
        let page = self.pages;
        let what = format!("frame {page} for {}", self.path.display());
        if frame.bit_depth == 0 || frame.bit_depth > 16 {
            return Err(Error::invalid(
                what,
                format!(
                    "bit depth {} (TIFF frames hold 1 … 16 bits)",
                    frame.bit_depth
                ),
            ));
        }
        if frame.width == 0 || frame.height == 0 || frame.data.len() != frame.width * frame.height {
            return Err(Error::invalid(
                what,
                format!(
                    "{}x{} px frame holds {} grey levels",
                    frame.width,
                    frame.height,
                    frame.data.len()
                ),
            ));
        }
        match self.first {
            None => self.first = Some((frame.width, frame.height, frame.bit_depth)),
            Some((w, h, b)) => {
                if (w, h) != (frame.width, frame.height) {
                    return Err(Error::FrameSizeMismatch {
                        path: page_path(&self.path, page),
                        expected_w: w,
                        expected_h: h,
                        got_w: frame.width,
                        got_h: frame.height,
                    });
                }
                if b != frame.bit_depth {
                    return Err(Error::invalid(
                        what,
                        format!(
                            "bit depth {} but the first page is {b}-bit",
                            frame.bit_depth
                        ),
                    ));
                }
            }
        }
        let max = frame.max_level();
        if let Some(i) = frame.data.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(
                what,
                format!(
                    "grey level at pixel ({}, {}) is {}",
                    i % frame.width,
                    i / frame.width,
                    frame.data[i]
                ),
            ));
        }
        let level = |v: f32| v.round().clamp(0.0, max);
        let (w, h) = (dim_u32(frame.width, &what)?, dim_u32(frame.height, &what)?);
        let max_sample = (1u32 << frame.bit_depth) - 1;
        let err = |e: tiff::TiffError| Error::format(&self.path, format!("page {page}: {e}"));
        if frame.bit_depth <= 8 {
            self.scratch8.clear();
            self.scratch8
                .extend(frame.data.iter().map(|&v| level(v) as u8));
            let mut image = self
                .encoder
                .new_image::<colortype::Gray8>(w, h)
                .map_err(err)?;
            image
                .encoder()
                .write_tag(Tag::MaxSampleValue, max_sample as u16)
                .map_err(err)?;
            image.write_data(&self.scratch8).map_err(err)?;
        } else {
            self.scratch16.clear();
            self.scratch16
                .extend(frame.data.iter().map(|&v| level(v) as u16));
            let mut image = self
                .encoder
                .new_image::<colortype::Gray16>(w, h)
                .map_err(err)?;
            image
                .encoder()
                .write_tag(Tag::MaxSampleValue, max_sample as u16)
                .map_err(err)?;
            image.write_data(&self.scratch16).map_err(err)?;
        }
        self.pages += 1;
        Ok(())
    }

    /// Pages written so far.
    pub fn pages(&self) -> usize {
        self.pages
    }

    /// Flush the file. A writer with no page is an error (a TIFF needs at least one image).
    pub fn finish(self) -> Result<()> {
        if self.pages == 0 {
            return Err(Error::format(
                &self.path,
                "no frame was written to the TIFF",
            ));
        }
        Ok(())
    }
}

fn dim_u32(n: usize, what: &str) -> Result<u32> {
    u32::try_from(n).map_err(|_| Error::invalid(what, format!("dimension {n} px is too large")))
}

/// A TIFF file opened for reading: the `tiff` crate's decoder over a reader that shows the
/// palette pages as grey (see the [module docs](self)).
pub(crate) struct TiffFile {
    decoder: Decoder<Patched<BufReader<File>>>,
    /// Offsets of the image file directories whose photometric interpretation is RGBPalette.
    palette_ifds: Vec<u64>,
}

/// How one page's samples become grey levels.
#[derive(Debug, Clone, PartialEq)]
enum Layout {
    /// One grey sample per pixel.
    Grey,
    /// Indices into the colour map; `lut[i]` is entry i's grey level.
    Palette(Vec<f32>),
    /// Several samples per pixel: luminance of the first three (`colour`), else the first.
    Channels {
        samples: usize,
        planar: bool,
        colour: bool,
    },
}

/// The header of one TIFF page and how to decode it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TiffPage {
    pub(crate) header: Header,
    layout: Layout,
}

impl TiffFile {
    /// Open `path`; `all_pages`: find the palette pages of the whole file (a stack), else of
    /// the first page only.
    pub(crate) fn open(path: &Path, all_pages: bool) -> Result<Self> {
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        let mut reader = BufReader::new(file);
        let max_pages = if all_pages { usize::MAX } else { 1 };
        let (palette_ifds, patches) = scan_palette_ifds(&mut reader, max_pages);
        reader
            .seek(SeekFrom::Start(0))
            .map_err(|e| Error::io(path, e))?;
        let patched = Patched {
            inner: reader,
            pos: 0,
            patches,
        };
        let decoder = Decoder::new(patched)
            .map_err(|e| Error::format(path, format!("not a readable TIFF file: {e}")))?;
        Ok(TiffFile {
            decoder,
            palette_ifds,
        })
    }

    pub(crate) fn more_images(&self) -> bool {
        self.decoder.more_images()
    }

    pub(crate) fn next_image(&mut self, loc: Loc) -> Result<()> {
        self.decoder
            .next_image()
            .map_err(|e| loc.error(format!("cannot read page header: {e}")))
    }

    pub(crate) fn seek_to_image(&mut self, i: usize, loc: Loc) -> Result<()> {
        self.decoder
            .seek_to_image(i)
            .map_err(|e| loc.error(format!("cannot seek to page: {e}")))
    }

    /// Read the current page's header.
    pub(crate) fn page(&mut self, loc: Loc) -> Result<TiffPage> {
        let fail = |m: String| loc.error(m);
        let dec = &mut self.decoder;
        let (w, h) = dec
            .dimensions()
            .map_err(|e| fail(format!("cannot read image size: {e}")))?;
        let bits_tag = dec
            .find_tag_unsigned_vec::<u16>(Tag::BitsPerSample)
            .map_err(|e| fail(format!("cannot read BitsPerSample: {e}")))?
            .unwrap_or_else(|| vec![1]);
        let bits = bits_tag.iter().copied().max().unwrap_or(1);
        let format = dec
            .find_tag_unsigned_vec::<u16>(Tag::SampleFormat)
            .map_err(|e| fail(format!("cannot read SampleFormat: {e}")))?
            .unwrap_or_else(|| vec![1]);
        if let Some(&f) = format.iter().find(|&&f| f != 1) {
            let what = match f {
                2 => "signed integer",
                3 => "float",
                _ => "undefined-format",
            };
            return Err(fail(format!("{bits}-bit {what} samples; {READS}")));
        }
        let photometric = dec
            .find_tag_unsigned::<u16>(Tag::PhotometricInterpretation)
            .ok()
            .flatten();
        let samples = dec
            .find_tag_unsigned::<u16>(Tag::SamplesPerPixel)
            .ok()
            .flatten()
            .unwrap_or(1);
        let planar = dec
            .find_tag_unsigned::<u16>(Tag::PlanarConfiguration)
            .ok()
            .flatten()
            == Some(2);
        let ifd = dec.ifd_pointer().map(|p| p.0);
        let palette = ifd.is_some_and(|p| self.palette_ifds.contains(&p));
        let color = dec.colortype().map_err(|e| {
            fail(format!(
                "{} image with {samples} × {bits}-bit samples ({e}); {READS}",
                photometric_name(photometric)
            ))
        })?;
        let header = |bit_depth: u8, conversion: Option<Conversion>| Header {
            width: w as usize,
            height: h as usize,
            bit_depth,
            conversion,
        };
        let channels = |colour| Layout::Channels {
            samples: usize::from(samples),
            planar,
            colour,
        };
        let page = match color {
            ColorType::Gray(b @ (8 | 16)) if palette => {
                let map = dec
                    .find_tag_unsigned_vec::<u16>(Tag::ColorMap)
                    .map_err(|e| fail(format!("cannot read ColorMap: {e}")))?
                    .ok_or_else(|| fail("palette image without a ColorMap tag".to_string()))?;
                let (lut, conversion) = palette_lut(&map, b).map_err(fail)?;
                TiffPage {
                    header: header(b, conversion),
                    layout: Layout::Palette(lut),
                }
            }
            ColorType::Gray(b) if palette => {
                return Err(fail(format!(
                    "{b}-bit palette indices; shockdic reads palette images with 8- or 16-bit \
                     indices (or {READS})"
                )))
            }
            ColorType::Gray(b @ (8 | 16)) => TiffPage {
                header: header(max_sample_depth(dec, b).map_err(fail)?, None),
                layout: Layout::Grey,
            },
            ColorType::Gray(b) => {
                return Err(fail(format!(
                    "{b}-bit packed grayscale samples are not supported; store {b}-bit frames \
                     in 16-bit samples with MaxSampleValue = {} (as write_frame_tiff does)",
                    if b < 32 { (1u64 << b) - 1 } else { u64::MAX }
                )))
            }
            ColorType::RGB(b @ (8 | 16)) => TiffPage {
                header: header(b, Some(Conversion::Rgb)),
                layout: channels(true),
            },
            ColorType::RGBA(b @ (8 | 16)) => TiffPage {
                header: header(b, Some(Conversion::Rgba)),
                layout: channels(true),
            },
            ColorType::Multiband {
                bit_depth: b @ (8 | 16),
                num_samples,
            } if num_samples >= 2 && photometric == Some(1) => TiffPage {
                header: header(b, Some(Conversion::GreyExtra)),
                layout: channels(false),
            },
            other => {
                return Err(fail(format!(
                    "{} image ({other:?}); {READS}",
                    photometric_name(photometric)
                )))
            }
        };
        Ok(page)
    }

    /// Decode the current page, whose header is `page`.
    pub(crate) fn decode(&mut self, page: &TiffPage, loc: Loc) -> Result<Frame> {
        let fail = |m: String| loc.error(m);
        let h = &page.header;
        let n = h.width * h.height;
        let mut buf = DecodingResult::U8(Vec::new());
        self.decoder
            .read_image_to_buffer(&mut buf)
            .map_err(|e| fail(format!("cannot decode pixels: {e}")))?;
        let max = (1u32 << h.bit_depth) - 1;
        let data = match (&page.layout, &buf) {
            (Layout::Grey, DecodingResult::U8(v)) => to_levels(v, n, max, &fail)?,
            (Layout::Grey, DecodingResult::U16(v)) => to_levels(v, n, max, &fail)?,
            (Layout::Palette(lut), DecodingResult::U8(v)) => lookup(v, n, lut, &fail)?,
            (Layout::Palette(lut), DecodingResult::U16(v)) => lookup(v, n, lut, &fail)?,
            (
                &Layout::Channels {
                    samples,
                    planar,
                    colour,
                },
                DecodingResult::U8(v),
            ) => to_grey(v, n, samples, planar, colour, &fail)?,
            (
                &Layout::Channels {
                    samples,
                    planar,
                    colour,
                },
                DecodingResult::U16(v),
            ) => to_grey(v, n, samples, planar, colour, &fail)?,
            _ => {
                return Err(fail(format!(
                    "decoded samples are not unsigned 8- or 16-bit integers; {READS}"
                )))
            }
        };
        Ok(Frame {
            width: h.width,
            height: h.height,
            bit_depth: h.bit_depth,
            data,
        })
    }
}

fn photometric_name(p: Option<u16>) -> String {
    match p {
        Some(0) => "WhiteIsZero grey".into(),
        Some(1) => "BlackIsZero grey".into(),
        Some(2) => "RGB".into(),
        Some(3) => "palette (RGBPalette)".into(),
        Some(4) => "transparency-mask".into(),
        Some(5) => "CMYK (separated)".into(),
        Some(6) => "YCbCr".into(),
        Some(8..=10) => "CIE/ICC/ITU Lab".into(),
        Some(v) => format!("photometric interpretation {v}"),
        None => "an image without PhotometricInterpretation".into(),
    }
}

/// The true depth of grey samples from `MaxSampleValue`, else `bits`.
fn max_sample_depth(
    dec: &mut Decoder<Patched<BufReader<File>>>,
    bits: u8,
) -> std::result::Result<u8, String> {
    let max_sample = dec
        .find_tag_unsigned_vec::<u32>(Tag::MaxSampleValue)
        .map_err(|e| format!("cannot read MaxSampleValue: {e}"))?
        .and_then(|v| v.into_iter().max());
    match max_sample {
        None => Ok(bits),
        Some(0) => Err("MaxSampleValue is 0".to_string()),
        Some(m) => {
            let depth = (32 - m.leading_zeros()) as u8;
            if depth > bits {
                return Err(format!(
                    "MaxSampleValue {m} does not fit in {bits}-bit samples"
                ));
            }
            Ok(depth)
        }
    }
}

/// The grey level of every palette index, from the `ColorMap` tag (all red values, then all
/// green, then all blue; 16-bit each) of a `bits`-bit palette image.
fn palette_lut(
    map: &[u16],
    bits: u8,
) -> std::result::Result<(Vec<f32>, Option<Conversion>), String> {
    let n = 1usize << bits;
    if map.len() != 3 * n {
        return Err(format!(
            "ColorMap has {} values, but {bits}-bit indices need 3 × {n}",
            map.len()
        ));
    }
    let (r, rest) = map.split_at(n);
    let (g, b) = rest.split_at(n);
    let grey = (0..n).all(|i| r[i] == g[i] && g[i] == b[i]);
    // Pillow: `b // 256` for an 8-bit image; libtiff takes a map with no entry ≥ 256 as an
    // 8-bit map (written against the specification) and keeps it.
    let eight_bit_map = bits == 8 && map.iter().all(|&v| v < 256) && map.iter().any(|&v| v > 0);
    let scale = |v: u16| -> f32 {
        if bits == 8 && !eight_bit_map {
            f32::from(v >> 8)
        } else {
            f32::from(v)
        }
    };
    let lut = (0..n)
        .map(|i| luminance(scale(r[i]), scale(g[i]), scale(b[i])))
        .collect();
    let conversion = match (eight_bit_map, grey) {
        (true, grey) => Some(Conversion::EightBitColorMap { colour: !grey }),
        (false, true) => None,
        (false, false) => Some(Conversion::ColourPalette),
    };
    Ok((lut, conversion))
}

fn lookup<T: Copy + Into<u32>>(
    samples: &[T],
    n: usize,
    lut: &[f32],
    fail: &impl Fn(String) -> Error,
) -> Result<Vec<f32>> {
    if samples.len() < n {
        return Err(fail(format!(
            "decoded {} samples for {n} pixels",
            samples.len()
        )));
    }
    samples[..n]
        .iter()
        .map(|&s| {
            let i: u32 = s.into();
            lut.get(i as usize)
                .copied()
                .ok_or_else(|| fail(format!("palette index {i} is past the ColorMap")))
        })
        .collect()
}

fn to_levels<T: Copy + Into<u32>>(
    samples: &[T],
    n: usize,
    max: u32,
    fail: &impl Fn(String) -> Error,
) -> Result<Vec<f32>> {
    if samples.len() < n {
        return Err(fail(format!(
            "decoded {} samples for {n} pixels",
            samples.len()
        )));
    }
    let mut out = Vec::with_capacity(n);
    for (i, &s) in samples[..n].iter().enumerate() {
        let v: u32 = s.into();
        if v > max {
            return Err(fail(format!(
                "grey level {v} at pixel index {i} exceeds MaxSampleValue {max}"
            )));
        }
        out.push(v as f32);
    }
    Ok(out)
}

/// Grey levels of multi-sample pixels: the luminance of samples 0–2 (`colour`) or sample 0.
fn to_grey<T: Copy + Into<f32>>(
    v: &[T],
    n: usize,
    samples: usize,
    planar: bool,
    colour: bool,
    fail: &impl Fn(String) -> Error,
) -> Result<Vec<f32>> {
    if v.len() < n * samples {
        return Err(fail(format!(
            "decoded {} samples for {n} pixels of {samples} samples{}",
            v.len(),
            if planar { " (planar)" } else { "" }
        )));
    }
    let at = |i: usize, c: usize| -> f32 {
        if planar {
            v[c * n + i].into()
        } else {
            v[i * samples + c].into()
        }
    };
    Ok((0..n)
        .map(|i| {
            if colour {
                luminance(at(i, 0), at(i, 1), at(i, 2))
            } else {
                at(i, 0)
            }
        })
        .collect())
}

/// A reader that replaces single bytes at given offsets as they are read: it shows the
/// `tiff` crate a palette page's PhotometricInterpretation as BlackIsZero.
struct Patched<R> {
    inner: R,
    pos: u64,
    /// `(offset, byte)`, sorted by offset.
    patches: Vec<(u64, u8)>,
}

impl<R: Read> Read for Patched<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        let end = self.pos + n as u64;
        let first = self.patches.partition_point(|p| p.0 < self.pos);
        for &(off, byte) in self.patches[first..].iter().take_while(|p| p.0 < end) {
            buf[(off - self.pos) as usize] = byte;
        }
        self.pos = end;
        Ok(n)
    }
}

impl<R: Seek> Seek for Patched<R> {
    fn seek(&mut self, from: SeekFrom) -> std::io::Result<u64> {
        self.pos = self.inner.seek(from)?;
        Ok(self.pos)
    }
}

/// Walk the chain of image file directories (classic TIFF or BigTIFF, up to `max_pages`)
/// and return the offsets of those whose PhotometricInterpretation (tag 262, one SHORT) is
/// RGBPalette (3), with the byte patches that make it BlackIsZero (1). A malformed chain just
/// ends the walk: the `tiff` crate then reports the problem.
fn scan_palette_ifds<R: Read + Seek>(r: &mut R, max_pages: usize) -> (Vec<u64>, Vec<(u64, u8)>) {
    let mut ifds = Vec::new();
    let mut patches = Vec::new();
    let _ = scan_chain(r, max_pages, &mut ifds, &mut patches);
    patches.sort_unstable();
    (ifds, patches)
}

fn scan_chain<R: Read + Seek>(
    r: &mut R,
    max_pages: usize,
    ifds: &mut Vec<u64>,
    patches: &mut Vec<(u64, u8)>,
) -> std::io::Result<()> {
    let mut head = [0u8; 16];
    r.seek(SeekFrom::Start(0))?;
    r.read_exact(&mut head[..8])?;
    let le = match &head[..2] {
        b"II" => true,
        b"MM" => false,
        _ => return Ok(()),
    };
    let u16_of = |b: &[u8]| {
        let a = [b[0], b[1]];
        if le {
            u16::from_le_bytes(a)
        } else {
            u16::from_be_bytes(a)
        }
    };
    let u32_of = |b: &[u8]| {
        let a = [b[0], b[1], b[2], b[3]];
        if le {
            u32::from_le_bytes(a)
        } else {
            u32::from_be_bytes(a)
        }
    };
    let u64_of = |b: &[u8]| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&b[..8]);
        if le {
            u64::from_le_bytes(a)
        } else {
            u64::from_be_bytes(a)
        }
    };
    let big = match u16_of(&head[2..4]) {
        42 => false,
        43 => true,
        _ => return Ok(()),
    };
    let mut next = if big {
        r.read_exact(&mut head[8..16])?;
        u64_of(&head[8..16])
    } else {
        u64::from(u32_of(&head[4..8]))
    };
    // Entry: tag, type, count, value (classic 2+2+4+4 bytes, BigTIFF 2+2+8+8).
    let (entry_len, value_at) = if big { (20usize, 12usize) } else { (12, 8) };
    let (one_lo, one_hi) = if le { (1u8, 0u8) } else { (0u8, 1u8) };
    let mut seen = HashSet::new();
    while next != 0 && seen.len() < max_pages && seen.insert(next) {
        r.seek(SeekFrom::Start(next))?;
        let count = if big {
            let mut b = [0u8; 8];
            r.read_exact(&mut b)?;
            u64_of(&b)
        } else {
            let mut b = [0u8; 2];
            r.read_exact(&mut b)?;
            u64::from(u16_of(&b))
        };
        if count > 1 << 16 {
            return Ok(());
        }
        let table = next + if big { 8 } else { 2 };
        let mut entries = vec![0u8; count as usize * entry_len];
        r.read_exact(&mut entries)?;
        for (k, e) in entries.chunks_exact(entry_len).enumerate() {
            let one_value = if big {
                u64_of(&e[4..12]) == 1
            } else {
                u32_of(&e[4..8]) == 1
            };
            if u16_of(&e[0..2]) == 262
                && u16_of(&e[2..4]) == 3
                && one_value
                && u16_of(&e[value_at..value_at + 2]) == 3
            {
                let at = table + (k * entry_len + value_at) as u64;
                ifds.push(next);
                patches.push((at, one_lo));
                patches.push((at + 1, one_hi));
            }
        }
        let mut b = [0u8; 8];
        next = if big {
            r.read_exact(&mut b)?;
            u64_of(&b)
        } else {
            r.read_exact(&mut b[..4])?;
            u64::from(u32_of(&b[..4]))
        };
    }
    Ok(())
}
