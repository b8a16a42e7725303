//! TIFF frames and frame stacks.
//!
//! A *frame stack* is the image sequence of one camera: either a folder of single-page TIFF
//! files (`.tif` / `.tiff`, any case, ordered by file name) or one multi-page TIFF file (pages
//! in file order). [`FrameStack::open`] reads only the headers — size, bit depth, colour type of
//! every frame — and checks that they agree; pixels are decoded one frame at a time, by
//! [`FrameStack::frame`] (random access) or [`FrameStack::iter`] (streaming), so a long stack
//! never sits decoded in memory.
//!
//! # Bit depth
//!
//! Grayscale frames with 8- or 16-bit unsigned samples are decoded to `f32` grey levels in the
//! sensor's own range, `0 … 2^b − 1`, and the depth `b` is recorded in [`Frame::bit_depth`].
//! High-speed cameras store 10- and 12-bit data in 16-bit samples; the true depth is then
//! written in the standard TIFF tag `MaxSampleValue` (281) as `2^b − 1` (TIFF 6.0, section 8,
//! "MaxSampleValue"). The reader honours that tag (depth = number of bits needed to hold it) and
//! falls back to `BitsPerSample` when it is absent; [`write_frame_tiff`] and
//! [`TiffStackWriter`] always write it. A pixel above `2^b − 1` is an error, not a silently
//! wrong grey level. Bit-packed samples (`BitsPerSample` = 10 or 12) are not decoded by the
//! `tiff` crate; such files give a clear error asking for 16-bit samples.
//!
//! # Errors
//!
//! Every error names the file (and the page, for a multi-page file): a missing path, a folder
//! with no TIFF file, an undecodable file, a colour or multi-channel image, signed or
//! floating-point samples, a frame whose size differs from the first frame's
//! ([`Error::FrameSizeMismatch`]) or whose bit depth differs.
//!
//! # Folder order
//!
//! File names are compared in *natural* order: runs of digits compare as numbers, so
//! `img_2.tif` comes before `img_10.tif`; zero-padded names (`img_0002.tif`) sort the same way
//! in plain and natural order. Hidden files (name starting with `.`) are skipped.

use std::cmp::Ordering;
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use tiff::decoder::{Decoder, DecodingResult};
use tiff::encoder::{colortype, TiffEncoder};
use tiff::tags::Tag;
use tiff::ColorType;

use super::Frame;
use crate::error::{Error, Result};

/// Read the first (or only) page of a TIFF file as one frame.
pub fn read_frame(path: impl AsRef<Path>) -> Result<Frame> {
    let path = path.as_ref();
    let mut decoder = open_decoder(path)?;
    let loc = Loc { path, page: None };
    let header = read_header(&mut decoder, loc)?;
    decode(&mut decoder, &header, loc)
}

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

/// Where the frames of a [`FrameStack`] come from.
#[derive(Debug, Clone, PartialEq)]
pub enum FrameSource {
    /// One single-page TIFF file per frame, in natural file-name order.
    Folder {
        /// The folder.
        dir: PathBuf,
        /// The frame files, in stack order.
        files: Vec<PathBuf>,
    },
    /// The pages of one multi-page TIFF file, in file order.
    MultiPage {
        /// The file.
        path: PathBuf,
        /// Number of pages.
        pages: usize,
    },
}

/// The image sequence of one camera, opened from a folder of TIFF files or one multi-page
/// TIFF. Holds headers only; frames are decoded on demand (see the [module docs](self)).
#[derive(Debug, Clone)]
pub struct FrameStack {
    source: FrameSource,
    width: usize,
    height: usize,
    bit_depth: u8,
}

impl FrameStack {
    /// Open a folder of TIFF files or one (multi-page) TIFF file, checking that every frame is
    /// grayscale and has the first frame's size and bit depth.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
        if meta.is_dir() {
            Self::open_folder(path)
        } else {
            Self::open_multipage(path)
        }
    }

    /// Open a folder of single-page TIFF files (`.tif`/`.tiff`), ordered by file name.
    /// Only the first page of each file is used.
    pub fn open_folder(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref();
        let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
        let mut files = Vec::new();
        let mut others = 0usize;
        for entry in entries {
            let entry = entry.map_err(|e| Error::io(dir, e))?;
            let path = entry.path();
            let name = entry.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') || !path.is_file() {
                continue;
            }
            let is_tiff = path
                .extension()
                .map(|e| {
                    let e = e.to_string_lossy().to_ascii_lowercase();
                    e == "tif" || e == "tiff"
                })
                .unwrap_or(false);
            if is_tiff {
                files.push(path);
            } else {
                others += 1;
            }
        }
        if files.is_empty() {
            return Err(Error::format(
                dir,
                format!(
                    "no .tif/.tiff file in this folder ({others} other file(s)); \
                     a frame stack is a folder of TIFF files or one multi-page TIFF"
                ),
            ));
        }
        files.sort_by(|a, b| natural_cmp(&file_name(a), &file_name(b)));

        let mut first: Option<(Header, PathBuf)> = None;
        for file in &files {
            let mut decoder = open_decoder(file)?;
            let loc = Loc {
                path: file,
                page: None,
            };
            let header = read_header(&mut decoder, loc)?;
            match &first {
                None => first = Some((header, file.clone())),
                Some((h0, p0)) => check_same(h0, p0, &header, loc)?,
            }
        }
        let (h0, _) = first.ok_or_else(|| Error::format(dir, "no frame"))?;
        Ok(FrameStack {
            source: FrameSource::Folder {
                dir: dir.to_path_buf(),
                files,
            },
            width: h0.width,
            height: h0.height,
            bit_depth: h0.bit_depth,
        })
    }

    /// Open one TIFF file; each page is a frame (a single-page file is a one-frame stack).
    pub fn open_multipage(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let mut decoder = open_decoder(path)?;
        let mut page = 0usize;
        let h0 = read_header(
            &mut decoder,
            Loc {
                path,
                page: Some(0),
            },
        )?;
        let p0 = page_path(path, 0);
        while decoder.more_images() {
            page += 1;
            let loc = Loc {
                path,
                page: Some(page),
            };
            decoder
                .next_image()
                .map_err(|e| loc.error(format!("cannot read page header: {e}")))?;
            let header = read_header(&mut decoder, loc)?;
            check_same(&h0, &p0, &header, loc)?;
        }
        Ok(FrameStack {
            source: FrameSource::MultiPage {
                path: path.to_path_buf(),
                pages: page + 1,
            },
            width: h0.width,
            height: h0.height,
            bit_depth: h0.bit_depth,
        })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        match &self.source {
            FrameSource::Folder { files, .. } => files.len(),
            FrameSource::MultiPage { pages, .. } => *pages,
        }
    }

    /// Whether the stack has no frame (never true for an opened stack).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Frame width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Frame height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Bit depth shared by all frames (8, 10, 12, 16, …; see the module docs).
    pub fn bit_depth(&self) -> u8 {
        self.bit_depth
    }

    /// Where the frames come from.
    pub fn source(&self) -> &FrameSource {
        &self.source
    }

    /// The files behind the stack: one per frame for a folder, the single file for a
    /// multi-page TIFF.
    pub fn paths(&self) -> &[PathBuf] {
        match &self.source {
            FrameSource::Folder { files, .. } => files,
            FrameSource::MultiPage { path, .. } => std::slice::from_ref(path),
        }
    }

    /// A human-readable name of frame `i`: its file, or `file [page i]`.
    pub fn label(&self, i: usize) -> String {
        match &self.source {
            FrameSource::Folder { files, .. } => files
                .get(i)
                .map(|f| f.display().to_string())
                .unwrap_or_else(|| format!("frame {i}")),
            FrameSource::MultiPage { path, .. } => page_label(path, i),
        }
    }

    /// Decode frame `i` (0-based).
    pub fn frame(&self, i: usize) -> Result<Frame> {
        if i >= self.len() {
            let at = match &self.source {
                FrameSource::Folder { dir, .. } => dir,
                FrameSource::MultiPage { path, .. } => path,
            };
            return Err(Error::format(
                at,
                format!(
                    "frame index {i} is past the end of this {}-frame stack",
                    self.len()
                ),
            ));
        }
        match &self.source {
            FrameSource::Folder { files, .. } => {
                let file = &files[i];
                let mut decoder = open_decoder(file)?;
                let loc = Loc {
                    path: file,
                    page: None,
                };
                self.decode_checked(&mut decoder, loc)
            }
            FrameSource::MultiPage { path, .. } => {
                let mut decoder = open_decoder(path)?;
                let loc = Loc {
                    path,
                    page: Some(i),
                };
                decoder
                    .seek_to_image(i)
                    .map_err(|e| loc.error(format!("cannot seek to page: {e}")))?;
                self.decode_checked(&mut decoder, loc)
            }
        }
    }

    /// Stream the frames in order, decoding one at a time.
    pub fn iter(&self) -> FrameIter<'_> {
        FrameIter {
            stack: self,
            next: 0,
            decoder: None,
        }
    }

    /// Header check (the file may have changed since `open`) then decode.
    fn decode_checked(&self, decoder: &mut Decoder<BufReader<File>>, loc: Loc) -> Result<Frame> {
        let header = read_header(decoder, loc)?;
        let expected = Header {
            width: self.width,
            height: self.height,
            bits_per_sample: header.bits_per_sample,
            bit_depth: self.bit_depth,
        };
        let first = match &self.source {
            FrameSource::Folder { files, .. } => files[0].clone(),
            FrameSource::MultiPage { path, .. } => page_path(path, 0),
        };
        check_same(&expected, &first, &header, loc)?;
        decode(decoder, &header, loc)
    }
}

impl<'a> IntoIterator for &'a FrameStack {
    type Item = Result<Frame>;
    type IntoIter = FrameIter<'a>;
    fn into_iter(self) -> FrameIter<'a> {
        self.iter()
    }
}

/// Streaming iterator over the frames of a [`FrameStack`]; yields one decoded frame (or the
/// error of that frame) per step. A multi-page file is kept open between steps.
pub struct FrameIter<'a> {
    stack: &'a FrameStack,
    next: usize,
    decoder: Option<Decoder<BufReader<File>>>,
}

impl Iterator for FrameIter<'_> {
    type Item = Result<Frame>;

    fn next(&mut self) -> Option<Result<Frame>> {
        let i = self.next;
        if i >= self.stack.len() {
            return None;
        }
        self.next += 1;
        match &self.stack.source {
            FrameSource::Folder { .. } => Some(self.stack.frame(i)),
            FrameSource::MultiPage { path, .. } => Some(self.next_page(path, i)),
        }
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = self.stack.len().saturating_sub(self.next);
        (n, Some(n))
    }
}

impl ExactSizeIterator for FrameIter<'_> {}

impl FrameIter<'_> {
    fn next_page(&mut self, path: &Path, i: usize) -> Result<Frame> {
        let loc = Loc {
            path,
            page: Some(i),
        };
        let mut decoder = match self.decoder.take() {
            Some(mut d) => {
                d.next_image()
                    .map_err(|e| loc.error(format!("cannot read page header: {e}")))?;
                d
            }
            None => {
                let mut d = open_decoder(path)?;
                if i > 0 {
                    d.seek_to_image(i)
                        .map_err(|e| loc.error(format!("cannot seek to page: {e}")))?;
                }
                d
            }
        };
        let frame = self.stack.decode_checked(&mut decoder, loc)?;
        self.decoder = Some(decoder);
        Ok(frame)
    }
}

/// What the header of one frame says.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Header {
    width: usize,
    height: usize,
    /// Container size: 8 or 16.
    bits_per_sample: u8,
    /// True depth (from MaxSampleValue, else `bits_per_sample`).
    bit_depth: u8,
}

fn open_decoder(path: &Path) -> Result<Decoder<BufReader<File>>> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    Decoder::new(BufReader::new(file))
        .map_err(|e| Error::format(path, format!("not a readable TIFF file: {e}")))
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn page_label(path: &Path, page: usize) -> String {
    format!("{} [page {page}]", path.display())
}

/// A path naming one page, for errors that carry a `PathBuf`.
fn page_path(path: &Path, page: usize) -> PathBuf {
    PathBuf::from(page_label(path, page))
}

/// Where a frame lives: its file and, inside a multi-page file, its page.
#[derive(Debug, Clone, Copy)]
struct Loc<'a> {
    path: &'a Path,
    page: Option<usize>,
}

impl Loc<'_> {
    /// An error about this frame, naming the file (and page).
    fn error(&self, message: String) -> Error {
        match self.page {
            None => Error::format(self.path, message),
            Some(p) => Error::format(self.path, format!("page {p}: {message}")),
        }
    }

    /// A path naming this frame, for errors that carry a `PathBuf`.
    fn frame_path(&self) -> PathBuf {
        match self.page {
            None => self.path.to_path_buf(),
            Some(p) => page_path(self.path, p),
        }
    }
}

fn read_header(decoder: &mut Decoder<BufReader<File>>, loc: Loc) -> Result<Header> {
    let fail = |m: String| loc.error(m);
    let (w, h) = decoder
        .dimensions()
        .map_err(|e| fail(format!("cannot read image size: {e}")))?;
    let color = decoder
        .colortype()
        .map_err(|e| fail(format!("unsupported image type: {e}")))?;
    let bits = match color {
        ColorType::Gray(8) => 8u8,
        ColorType::Gray(16) => 16u8,
        ColorType::Gray(b) => {
            return Err(fail(format!(
                "{b}-bit packed grayscale samples are not supported; store {b}-bit frames in \
                 16-bit samples with MaxSampleValue = {} (as write_frame_tiff does)",
                if b < 32 { (1u64 << b) - 1 } else { u64::MAX }
            )))
        }
        other => {
            return Err(fail(format!(
                "colour or multi-channel image ({other:?}); frames must be single-channel \
                 grayscale, convert the images to grayscale first"
            )))
        }
    };
    let format = decoder
        .find_tag_unsigned_vec::<u16>(Tag::SampleFormat)
        .map_err(|e| fail(format!("cannot read SampleFormat: {e}")))?;
    if let Some(f) = format {
        if f.iter().any(|&v| v != 1) {
            return Err(fail(format!(
                "samples are signed or floating point (SampleFormat {f:?}); frames must hold \
                 unsigned integer grey levels"
            )));
        }
    }
    let max_sample = decoder
        .find_tag_unsigned_vec::<u32>(Tag::MaxSampleValue)
        .map_err(|e| fail(format!("cannot read MaxSampleValue: {e}")))?
        .and_then(|v| v.into_iter().max());
    let bit_depth = match max_sample {
        None => bits,
        Some(0) => return Err(fail("MaxSampleValue is 0".to_string())),
        Some(m) => {
            let depth = (32 - m.leading_zeros()) as u8;
            if depth > bits {
                return Err(fail(format!(
                    "MaxSampleValue {m} does not fit in {bits}-bit samples"
                )));
            }
            depth
        }
    };
    Ok(Header {
        width: w as usize,
        height: h as usize,
        bits_per_sample: bits,
        bit_depth,
    })
}

fn check_same(first: &Header, first_path: &Path, this: &Header, loc: Loc) -> Result<()> {
    if (first.width, first.height) != (this.width, this.height) {
        return Err(Error::FrameSizeMismatch {
            path: loc.frame_path(),
            expected_w: first.width,
            expected_h: first.height,
            got_w: this.width,
            got_h: this.height,
        });
    }
    if first.bit_depth != this.bit_depth {
        return Err(loc.error(format!(
            "frame is {}-bit but the stack's first frame ({}) is {}-bit; all frames of a \
             stack must share one bit depth",
            this.bit_depth,
            first_path.display(),
            first.bit_depth,
        )));
    }
    Ok(())
}

fn decode(decoder: &mut Decoder<BufReader<File>>, header: &Header, loc: Loc) -> Result<Frame> {
    let fail = |m: String| loc.error(m);
    let n = header.width * header.height;
    let max = (1u32 << header.bit_depth) - 1;
    let image = decoder
        .read_image()
        .map_err(|e| fail(format!("cannot decode pixels: {e}")))?;
    let data: Vec<f32> = match image {
        DecodingResult::U8(v) => to_levels(&v, n, max, u32::from, &fail)?,
        DecodingResult::U16(v) => to_levels(&v, n, max, u32::from, &fail)?,
        _ => {
            return Err(fail(
                "decoded samples are not unsigned 8- or 16-bit integers".to_string(),
            ))
        }
    };
    Ok(Frame {
        width: header.width,
        height: header.height,
        bit_depth: header.bit_depth,
        data,
    })
}

fn to_levels<T: Copy>(
    samples: &[T],
    n: usize,
    max: u32,
    to_u32: impl Fn(T) -> u32,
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
        let v = to_u32(s);
        if v > max {
            return Err(fail(format!(
                "grey level {v} at pixel index {i} exceeds MaxSampleValue {max}"
            )));
        }
        out.push(v as f32);
    }
    Ok(out)
}

/// Natural order of file names: digit runs compare by value, other characters as text.
fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (mut a, mut b) = (a.as_bytes(), b.as_bytes());
    loop {
        match (a.first(), b.first()) {
            (None, None) => return Ordering::Equal,
            (None, Some(_)) => return Ordering::Less,
            (Some(_), None) => return Ordering::Greater,
            (Some(x), Some(y)) if x.is_ascii_digit() && y.is_ascii_digit() => {
                let da = a.iter().take_while(|c| c.is_ascii_digit()).count();
                let db = b.iter().take_while(|c| c.is_ascii_digit()).count();
                let (na, ra) = a.split_at(da);
                let (nb, rb) = b.split_at(db);
                let strip = |s: &[u8]| -> usize { s.iter().take_while(|&&c| c == b'0').count() };
                let (ta, tb) = (&na[strip(na)..], &nb[strip(nb)..]);
                let ord = ta
                    .len()
                    .cmp(&tb.len())
                    .then_with(|| ta.cmp(tb))
                    .then_with(|| na.len().cmp(&nb.len()));
                if ord != Ordering::Equal {
                    return ord;
                }
                a = ra;
                b = rb;
            }
            (Some(x), Some(y)) => {
                if x != y {
                    return x.cmp(y);
                }
                a = &a[1..];
                b = &b[1..];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order_compares_numbers_by_value() {
        let mut names = vec![
            "img_10.tif",
            "img_2.tif",
            "img_1.tif",
            "img_0003.tif",
            "a.tif",
        ];
        names.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(
            names,
            vec![
                "a.tif",
                "img_1.tif",
                "img_2.tif",
                "img_0003.tif",
                "img_10.tif"
            ]
        );
        assert_eq!(natural_cmp("f007.tif", "f007.tif"), Ordering::Equal);
        assert_eq!(natural_cmp("f07.tif", "f007.tif"), Ordering::Less);
    }
}
