//! Frames and frame stacks, whatever the image format.
//!
//! A *frame stack* is the image sequence of one camera: a folder of image files (one frame
//! each, in natural file-name order), one multi-page TIFF file (pages in file order), or a
//! camera's share of a folder holding both cameras' files ([`super::layout`]).
//! [`FrameStack::open`] reads only the headers — size, bit depth, colour type of every frame —
//! and checks that they agree; pixels are decoded one frame at a time, by
//! [`FrameStack::frame`] (random access) or [`FrameStack::iter`] (streaming), so a long stack
//! never sits decoded in memory.
//!
//! # Formats
//!
//! TIFF (`.tif`, `.tiff`: [`super::tiff`]), JPEG (`.jpg`, `.jpeg`), PNG (`.png`) and BMP
//! (`.bmp`: [`super::image`]); extensions in any case. A folder stack holds one kind: TIFF
//! and JPEG files mixed in one folder are an error naming one file of each. Every frame
//! becomes `f32` grey levels `0 … 2^b − 1` ([`Frame`]): grey samples as they are, palette
//! TIFFs through their colour map, colour by its luminance
//! `Y = 0.299 R + 0.587 G + 0.114 B` (ITU-R BT.601). A stack that converts colour says so
//! once, on stderr (`note: …`; [`set_notes`] turns these off, as `--quiet` does).
//!
//! # Errors
//!
//! Every error names the file (and the page, for a multi-page file): a missing path, a folder
//! with no image file, an undecodable file, what an unreadable file holds (floating-point or
//! signed samples, CMYK, …), a frame whose size differs from the first frame's
//! ([`Error::FrameSizeMismatch`]) or whose bit depth differs.
//!
//! # Folder order
//!
//! File names are compared in *natural* order: runs of digits compare as numbers, so
//! `img_2.tif` comes before `img_10.tif`; zero-padded names (`img_0002.tif`) sort the same way
//! in plain and natural order. Hidden files (name starting with `.`) and files with other
//! extensions are skipped.

use std::cmp::Ordering;
use std::collections::{BTreeSet, HashSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering as AtomicOrdering};
use std::sync::Mutex;

use super::tiff::{TiffFile, TiffPage};
use super::Frame;
use crate::error::{Error, Result};

/// What the readers accept, for the end of an error message.
pub(crate) const READS: &str =
    "shockdic reads 8/16-bit unsigned grey (or colour converted to luminance)";

/// How a frame's samples were turned into grey levels, when not taken as they are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub(crate) enum Conversion {
    Rgb,
    Rgba,
    ColourPalette,
    GreyExtra,
    EightBitColorMap { colour: bool },
}

impl Conversion {
    fn describe(self) -> &'static str {
        match self {
            Conversion::Rgb => {
                "RGB images converted to grey by their luminance (a pixel with R = G = B keeps its level)"
            }
            Conversion::Rgba => "RGBA colour converted to grey by its luminance (alpha ignored)",
            Conversion::ColourPalette => {
                "palette images with a colour map converted to grey by each entry's luminance"
            }
            Conversion::GreyExtra => "grey images with extra samples (alpha): the grey sample used",
            Conversion::EightBitColorMap { colour: false } => {
                "palette ColorMap with 8-bit values (TIFF specifies 16-bit): taken as 8-bit \
                 grey levels, as libtiff does"
            }
            Conversion::EightBitColorMap { colour: true } => {
                "palette ColorMap with 8-bit values (TIFF specifies 16-bit): taken as 8-bit, as \
                 libtiff does, colours converted to grey by their luminance"
            }
        }
    }

    fn is_colour(self) -> bool {
        !matches!(
            self,
            Conversion::GreyExtra | Conversion::EightBitColorMap { colour: false }
        )
    }
}

/// The header of one frame, whatever its format.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Header {
    pub(crate) width: usize,
    pub(crate) height: usize,
    /// True depth (from MaxSampleValue for grey TIFF, else the sample size).
    pub(crate) bit_depth: u8,
    pub(crate) conversion: Option<Conversion>,
}

static NOTES_ON: AtomicBool = AtomicBool::new(true);
static NOTES_SEEN: Mutex<Option<HashSet<String>>> = Mutex::new(None);

/// Print (`true`, the default) or suppress the readers' notes on stderr, such as the
/// conversion of colour images to grey. The binary turns them off with `--quiet`.
pub fn set_notes(on: bool) {
    NOTES_ON.store(on, AtomicOrdering::Relaxed);
}

/// The note for a stack (or file) whose frames were converted, if any.
fn note_text(what: &str, conversions: &BTreeSet<Conversion>) -> Option<String> {
    if conversions.is_empty() {
        return None;
    }
    let list: Vec<&str> = conversions.iter().map(|c| c.describe()).collect();
    let formula = if conversions.iter().any(|c| c.is_colour()) {
        " (Y = 0.299 R + 0.587 G + 0.114 B, ITU-R BT.601)"
    } else {
        ""
    };
    Some(format!("{what}: {}{formula}", list.join("; ")))
}

/// Print a note once per process (the same stack opened again says nothing).
fn emit(note: &str) {
    if !NOTES_ON.load(AtomicOrdering::Relaxed) {
        return;
    }
    let mut seen = NOTES_SEEN.lock().unwrap_or_else(|e| e.into_inner());
    if seen
        .get_or_insert_with(HashSet::new)
        .insert(note.to_string())
    {
        eprintln!("note: {note}");
    }
}

/// The image kinds a folder stack may hold, by file extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Tiff,
    Jpeg,
    Png,
    Bmp,
}

impl Kind {
    /// The kind of an image file by its extension (any case), or `None`.
    pub(crate) fn of(path: &Path) -> Option<Kind> {
        let e = path.extension()?.to_string_lossy().to_ascii_lowercase();
        Some(match e.as_str() {
            "tif" | "tiff" => Kind::Tiff,
            "jpg" | "jpeg" => Kind::Jpeg,
            "png" => Kind::Png,
            "bmp" => Kind::Bmp,
            _ => return None,
        })
    }

    /// The kind of a file given by name: its extension, else TIFF when it starts like one.
    fn of_file(path: &Path) -> Kind {
        Kind::of(path).unwrap_or_else(|| {
            let mut magic = [0u8; 4];
            let tiff = std::fs::File::open(path)
                .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut magic))
                .is_ok()
                && matches!(&magic, b"II*\0" | b"MM\0*" | b"II+\0" | b"MM\0+");
            if tiff {
                Kind::Tiff
            } else {
                Kind::Jpeg // any non-TIFF content goes to the `image` crate, which sniffs it
            }
        })
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            Kind::Tiff => "TIFF",
            Kind::Jpeg => "JPEG",
            Kind::Png => "PNG",
            Kind::Bmp => "BMP",
        }
    }
}

/// [`image_files`], refusing a folder without any: the error counts the other files and
/// ends with `layout`, what the folder should hold.
pub(crate) fn some_image_files(
    dir: &Path,
    layout: impl FnOnce() -> String,
) -> Result<Vec<PathBuf>> {
    let (files, others) = image_files(dir)?;
    if files.is_empty() {
        return Err(Error::format(
            dir,
            format!(
                "no image file (.tif/.tiff, .jpg/.jpeg, .png, .bmp) in this folder ({others} \
                 other file(s)); {}",
                layout()
            ),
        ));
    }
    Ok(files)
}

/// The image files of a folder (known extensions, not hidden), in natural order, and the
/// number of other files.
pub(crate) fn image_files(dir: &Path) -> Result<(Vec<PathBuf>, usize)> {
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
        if Kind::of(&path).is_some() {
            files.push(path);
        } else {
            others += 1;
        }
    }
    files.sort_by(|a, b| natural_cmp(&file_name(a), &file_name(b)));
    Ok((files, others))
}

/// Refuse a list of files that mixes image kinds, naming one file of each.
pub(crate) fn check_one_kind(dir: &Path, files: &[PathBuf]) -> Result<()> {
    let Some(first) = files.first() else {
        return Ok(());
    };
    let k0 = Kind::of(first);
    if let Some(other) = files.iter().find(|f| Kind::of(f) != k0) {
        let name = |k: Option<Kind>| k.map_or("unknown", Kind::name);
        return Err(Error::format(
            dir,
            format!(
                "mixes {} files ({}) and {} files ({}); one camera's frames must be of one \
                 kind: convert them, or move the others out",
                name(k0),
                file_name(first),
                name(Kind::of(other)),
                file_name(other)
            ),
        ));
    }
    Ok(())
}

/// Read the first (or only) page of an image file (TIFF, JPEG, PNG or BMP) as one frame.
pub fn read_frame(path: impl AsRef<Path>) -> Result<Frame> {
    let path = path.as_ref();
    let (frame, header) = read_file(path)?;
    if let Some(c) = header.conversion {
        if let Some(n) = note_text(&path.display().to_string(), &BTreeSet::from([c])) {
            emit(&n);
        }
    }
    Ok(frame)
}

/// Header of the first page of an image file.
fn file_header(path: &Path) -> Result<Header> {
    match Kind::of_file(path) {
        Kind::Tiff => {
            let mut t = TiffFile::open(path, false)?;
            Ok(t.page(Loc { path, page: None })?.header)
        }
        _ => super::image::header(path),
    }
}

/// Decode the first page of an image file.
fn read_file(path: &Path) -> Result<(Frame, Header)> {
    match Kind::of_file(path) {
        Kind::Tiff => {
            let mut t = TiffFile::open(path, false)?;
            let loc = Loc { path, page: None };
            let page = t.page(loc)?;
            Ok((t.decode(&page, loc)?, page.header))
        }
        _ => super::image::decode(path),
    }
}

/// Where the frames of a [`FrameStack`] come from.
#[derive(Debug, Clone, PartialEq)]
pub enum FrameSource {
    /// One image file per frame, in natural file-name order (a single JPEG/PNG/BMP file
    /// given as a stack is a one-file `Folder` too).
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

/// The image sequence of one camera, opened from a folder of image files or one multi-page
/// TIFF. Holds headers only; frames are decoded on demand (see the [module docs](self)).
#[derive(Debug, Clone)]
pub struct FrameStack {
    source: FrameSource,
    width: usize,
    height: usize,
    bit_depth: u8,
    note: Option<String>,
    /// The camera suffix of the file stems, in a one-folder layout ([`super::layout`]).
    suffix: Option<String>,
}

impl FrameStack {
    /// Open a folder of image files or one (multi-page) TIFF file, checking that every frame
    /// has the first frame's size and bit depth. A single JPEG/PNG/BMP file is a one-frame
    /// stack.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
        if meta.is_dir() {
            Self::open_folder(path)
        } else {
            Self::open_multipage(path)
        }
    }

    /// Open a folder of image files (`.tif`/`.tiff`, `.jpg`/`.jpeg`, `.png` or `.bmp`, any
    /// case, all of one kind), ordered by natural file-name order. Only the first page of
    /// each TIFF file is used.
    pub fn open_folder(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref();
        let files = some_image_files(dir, || {
            "a frame stack is a folder of image files or one multi-page TIFF".to_string()
        })?;
        check_one_kind(dir, &files)?;
        Self::from_files(dir, files, None)
    }

    /// A stack of the given files (in this order), checking every header.
    pub(crate) fn from_files(
        dir: &Path,
        files: Vec<PathBuf>,
        suffix: Option<String>,
    ) -> Result<Self> {
        let mut first: Option<(Header, PathBuf)> = None;
        let mut conversions = BTreeSet::new();
        for file in &files {
            let header = file_header(file)?;
            conversions.extend(header.conversion);
            match &first {
                None => first = Some((header, file.clone())),
                Some((h0, p0)) => check_same(
                    h0,
                    p0,
                    &header,
                    Loc {
                        path: file,
                        page: None,
                    },
                )?,
            }
        }
        let (h0, _) = first.ok_or_else(|| Error::format(dir, "no frame"))?;
        let what = match &suffix {
            Some(s) => format!("{} (*{s}.*, {} files)", dir.display(), files.len()),
            None if files.len() == 1 => files[0].display().to_string(),
            None => format!("{} ({} files)", dir.display(), files.len()),
        };
        let note = note_text(&what, &conversions);
        if let Some(n) = &note {
            emit(n);
        }
        Ok(FrameStack {
            source: FrameSource::Folder {
                dir: dir.to_path_buf(),
                files,
            },
            width: h0.width,
            height: h0.height,
            bit_depth: h0.bit_depth,
            note,
            suffix,
        })
    }

    /// Open one TIFF file; each page is a frame (a single-page file is a one-frame stack).
    /// A JPEG/PNG/BMP file is a one-frame stack.
    pub fn open_multipage(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        if Kind::of_file(path) != Kind::Tiff {
            let dir = path.parent().unwrap_or(Path::new("."));
            return Self::from_files(dir, vec![path.to_path_buf()], None);
        }
        let mut file = TiffFile::open(path, true)?;
        let mut page = 0usize;
        let h0 = file
            .page(Loc {
                path,
                page: Some(0),
            })?
            .header;
        let mut conversions = BTreeSet::new();
        conversions.extend(h0.conversion);
        let p0 = page_path(path, 0);
        while file.more_images() {
            page += 1;
            let loc = Loc {
                path,
                page: Some(page),
            };
            file.next_image(loc)?;
            let header = file.page(loc)?.header;
            conversions.extend(header.conversion);
            check_same(&h0, &p0, &header, loc)?;
        }
        let note = note_text(
            &format!("{} ({} pages)", path.display(), page + 1),
            &conversions,
        );
        if let Some(n) = &note {
            emit(n);
        }
        Ok(FrameStack {
            source: FrameSource::MultiPage {
                path: path.to_path_buf(),
                pages: page + 1,
            },
            width: h0.width,
            height: h0.height,
            bit_depth: h0.bit_depth,
            note,
            suffix: None,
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

    /// The note printed when the stack was opened (how colour frames became grey), if any.
    pub fn note(&self) -> Option<&str> {
        self.note.as_deref()
    }

    /// The files behind the stack: one per frame for a folder, the single file for a
    /// multi-page TIFF.
    pub fn paths(&self) -> &[PathBuf] {
        match &self.source {
            FrameSource::Folder { files, .. } => files,
            FrameSource::MultiPage { path, .. } => std::slice::from_ref(path),
        }
    }

    /// The stack as a path for messages: the folder (with the camera suffix as a pattern,
    /// `frames/*_0.*`, in a one-folder layout) or the multi-page file.
    pub fn location(&self) -> PathBuf {
        match (&self.source, &self.suffix) {
            (FrameSource::Folder { dir, .. }, Some(s)) => dir.join(format!("*{s}.*")),
            (FrameSource::Folder { dir, files }, None) if files.len() == 1 => {
                files.first().cloned().unwrap_or_else(|| dir.clone())
            }
            (FrameSource::Folder { dir, .. }, None) => dir.clone(),
            (FrameSource::MultiPage { path, .. }, _) => path.clone(),
        }
    }

    /// The file stem of frame `i` without the camera suffix (`shot3-0007` for
    /// `shot3-0007_1.tif` in a `_0,_1` layout); `None` for a multi-page file's page.
    pub fn frame_stem(&self, i: usize) -> Option<String> {
        let FrameSource::Folder { files, .. } = &self.source else {
            return None;
        };
        let stem = files.get(i)?.file_stem()?.to_string_lossy().into_owned();
        Some(match &self.suffix {
            Some(s) => stem.strip_suffix(s.as_str()).unwrap_or(&stem).to_string(),
            None => stem,
        })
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
                let (frame, header) = read_file(file)?;
                self.check(
                    &header,
                    Loc {
                        path: file,
                        page: None,
                    },
                )?;
                Ok(frame)
            }
            FrameSource::MultiPage { path, .. } => {
                let mut file = TiffFile::open(path, true)?;
                let loc = Loc {
                    path,
                    page: Some(i),
                };
                file.seek_to_image(i, loc)?;
                self.decode_page(&mut file, loc)
            }
        }
    }

    /// Stream the frames in order, decoding one at a time.
    pub fn iter(&self) -> FrameIter<'_> {
        FrameIter {
            stack: self,
            next: 0,
            file: None,
        }
    }

    /// Header check against the stack (the file may have changed since `open`).
    fn check(&self, header: &Header, loc: Loc) -> Result<()> {
        let expected = Header {
            width: self.width,
            height: self.height,
            bit_depth: self.bit_depth,
            conversion: header.conversion,
        };
        let first = match &self.source {
            FrameSource::Folder { files, .. } => files[0].clone(),
            FrameSource::MultiPage { path, .. } => page_path(path, 0),
        };
        check_same(&expected, &first, header, loc)
    }

    fn decode_page(&self, file: &mut TiffFile, loc: Loc) -> Result<Frame> {
        let page: TiffPage = file.page(loc)?;
        self.check(&page.header, loc)?;
        file.decode(&page, loc)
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
    file: Option<TiffFile>,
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
        let mut file = match self.file.take() {
            Some(mut f) => {
                f.next_image(loc)?;
                f
            }
            None => {
                let mut f = TiffFile::open(path, true)?;
                if i > 0 {
                    f.seek_to_image(i, loc)?;
                }
                f
            }
        };
        let frame = self.stack.decode_page(&mut file, loc)?;
        self.file = Some(file);
        Ok(frame)
    }
}

pub(crate) fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn page_label(path: &Path, page: usize) -> String {
    format!("{} [page {page}]", path.display())
}

/// A path naming one page, for errors that carry a `PathBuf`.
pub(crate) fn page_path(path: &Path, page: usize) -> PathBuf {
    PathBuf::from(page_label(path, page))
}

/// Where a frame lives: its file and, inside a multi-page file, its page.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Loc<'a> {
    pub(crate) path: &'a Path,
    pub(crate) page: Option<usize>,
}

impl Loc<'_> {
    /// An error about this frame, naming the file (and page).
    pub(crate) fn error(&self, message: String) -> Error {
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

/// Natural order of file names: digit runs compare by value, other characters as text.
pub(crate) fn natural_cmp(a: &str, b: &str) -> Ordering {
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
