//! The frame readers against an independent decoder, and the folder layouts.
//!
//! Every test file is made here: the `tiff` crate's encoder where it can write the case
//! (LZW, Deflate, PackBits strips, RGB), hand-assembled bytes where it cannot (palette,
//! tiles, big-endian, planar), the `image` crate's encoders for PNG, BMP and JPEG. The
//! expected grey levels in `readers/reference.rs` were decoded from the same bytes by Pillow
//! 13.0.0 and tifffile 2026.3.3 (Python 3, NumPy 2.4.6), not by this crate: run
//! `SHOCKDIC_READERS_DUMP=DIR cargo test --release --test readers dump_test_files` to write
//! the files, then `python3 tests/readers/reference.py DIR > tests/readers/reference.rs` and
//! `cargo fmt` to regenerate the table.
#![allow(clippy::unwrap_used)]

#[path = "readers/reference.rs"]
mod reference;

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use image::{ImageBuffer, Luma, Rgb};
use predicates::prelude::*;
use shockdic::io::{read_frame, FrameStack};
use tiff::encoder::{colortype, compression::DeflateLevel, Compression, TiffEncoder};

/// Width and height of the small test images.
const W: u32 = 16;
const H: u32 = 12;
/// Width of the tiled images: two 16 × 16 tiles across, both padded.
const TW: u32 = 20;

/// Lossless formats decode to the reference's integers exactly; a luminance is compared
/// with the reference's double-precision BT.601 sum, which our f32 result rounds to within
/// half an f32 ulp (2⁻²⁴ relative): 1e-7 relative plus 1e-3 absolute.
const LOSSLESS_ABS: f64 = 1e-3;
const LOSSLESS_REL: f64 = 1e-7;
/// JPEG: the `image` crate (zune-jpeg) and Pillow (libjpeg-turbo) use different IDCT and
/// chroma-upsampling arithmetic, so the same file may decode a grey level or two apart;
/// measured 0 on the grey and 1 on the colour file here, held to 2.
const JPEG_TOL: f64 = 2.0;

// ---------------------------------------------------------------------------------------
// Pixel patterns (the same formulas made the reference files).

fn idx8(x: u32, y: u32) -> u8 {
    ((x * 13 + y * 29 + x * y * 3) % 256) as u8
}
/// Palette indices with a flat block on the left, so PackBits has runs to encode.
fn idx_runs(x: u32, y: u32) -> u8 {
    if x < 5 {
        7
    } else {
        idx8(x, y)
    }
}
/// A grey colour map whose values are not multiples of 257: exercises the 16 → 8-bit rule.
fn grey_map() -> Vec<u16> {
    let g: Vec<u16> = (0..256u32)
        .map(|i| ((i * 7919 + 12345) % 65536) as u16)
        .collect();
    [g.clone(), g.clone(), g].concat()
}
fn colour_map() -> Vec<u16> {
    let ch = |a: u32, b: u32| -> Vec<u16> {
        (0..256u32).map(|i| ((i * a + b) % 65536) as u16).collect()
    };
    [ch(7919, 1), ch(104729, 7), ch(31337, 99)].concat()
}
fn grey8(x: u32, y: u32) -> u8 {
    ((x * 37 + y * 101 + x * y * 7) % 256) as u8
}
fn grey16(x: u32, y: u32) -> u16 {
    ((x * 4099 + y * 30011 + x * y * 97) % 65536) as u16
}
fn rgb8(x: u32, y: u32) -> [u8; 3] {
    [
        ((x * 40 + y * 3) % 256) as u8,
        ((y * 20 + x * 7) % 256) as u8,
        ((x * y * 11 + 50) % 256) as u8,
    ]
}
fn rgb16(x: u32, y: u32) -> [u16; 3] {
    [
        ((x * 4099 + y * 7) % 65536) as u16,
        ((y * 2011 + x * 71) % 65536) as u16,
        ((x * y * 1103 + 500) % 65536) as u16,
    ]
}
/// Smooth content for JPEG (sharp patterns would only measure the codec's ringing).
fn smooth_grey(x: u32, y: u32) -> u8 {
    let (x, y) = (f64::from(x), f64::from(y));
    (128.0 + 90.0 * (x / 3.0).sin() * (y / 4.0).cos()).round() as u8
}
fn smooth_rgb(x: u32, y: u32) -> [u8; 3] {
    let (x, y) = (f64::from(x), f64::from(y));
    [
        (128.0 + 90.0 * (x / 3.0).sin()).round() as u8,
        (128.0 + 90.0 * (y / 3.0).cos()).round() as u8,
        (128.0 + 60.0 * ((x + y) / 5.0).sin()).round() as u8,
    ]
}

fn plane<T>(w: u32, h: u32, f: impl Fn(u32, u32) -> T) -> Vec<T> {
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| f(x, y))
        .collect()
}

// ---------------------------------------------------------------------------------------
// Hand-assembled TIFF.

const SHORT: u16 = 3;
const LONG: u16 = 4;

/// One page of a hand-assembled TIFF.
struct Page {
    width: u32,
    height: u32,
    /// Tags other than size and chunk layout: (tag, SHORT or LONG, values).
    tags: Vec<(u16, u16, Vec<u32>)>,
    /// Strips or tiles, already compressed, in file order.
    chunks: Vec<Vec<u8>>,
    /// `Some((tile width, tile length))` for a tiled page, else strips of `rows_per_strip`.
    tiles: Option<(u32, u32)>,
    rows_per_strip: u32,
}

/// Assemble a classic TIFF of `pages`, little- (`le`) or big-endian.
fn assemble(le: bool, pages: &[Page]) -> Vec<u8> {
    let mut out: Vec<u8> = if le {
        b"II*\0".to_vec()
    } else {
        b"MM\0*".to_vec()
    };
    out.extend([0; 4]);
    let put16 = |v: u16| if le { v.to_le_bytes() } else { v.to_be_bytes() };
    let put32 = |v: u32| if le { v.to_le_bytes() } else { v.to_be_bytes() };
    let mut link = 4usize; // where the offset of the next IFD goes
    for p in pages {
        let mut offsets = Vec::new();
        for c in &p.chunks {
            offsets.push(out.len() as u32);
            out.extend(c);
        }
        let counts: Vec<u32> = p.chunks.iter().map(|c| c.len() as u32).collect();
        let mut tags = p.tags.clone();
        tags.push((256, LONG, vec![p.width]));
        tags.push((257, LONG, vec![p.height]));
        match p.tiles {
            Some((tw, tl)) => {
                tags.push((322, LONG, vec![tw]));
                tags.push((323, LONG, vec![tl]));
                tags.push((324, LONG, offsets));
                tags.push((325, LONG, counts));
            }
            None => {
                tags.push((273, LONG, offsets));
                tags.push((278, LONG, vec![p.rows_per_strip]));
                tags.push((279, LONG, counts));
            }
        }
        tags.sort_by_key(|t| t.0);
        let bytes = |ty: u16, v: &[u32]| -> Vec<u8> {
            v.iter()
                .flat_map(|&x| {
                    if ty == SHORT {
                        put16(x as u16).to_vec()
                    } else {
                        put32(x).to_vec()
                    }
                })
                .collect()
        };
        // Out-of-line values first, then the IFD (word aligned).
        let mut value_at = Vec::new();
        for (_, ty, v) in &tags {
            let b = bytes(*ty, v);
            if b.len() > 4 {
                if out.len() % 2 == 1 {
                    out.push(0);
                }
                value_at.push(Some(out.len() as u32));
                out.extend(&b);
            } else {
                value_at.push(None);
            }
        }
        if out.len() % 2 == 1 {
            out.push(0);
        }
        let ifd = out.len() as u32;
        out[link..link + 4].copy_from_slice(&put32(ifd));
        out.extend(put16(tags.len() as u16));
        for ((tag, ty, v), at) in tags.iter().zip(&value_at) {
            out.extend(put16(*tag));
            out.extend(put16(*ty));
            out.extend(put32(v.len() as u32));
            let mut field = match at {
                Some(o) => put32(*o).to_vec(),
                None => bytes(*ty, v),
            };
            field.resize(4, 0);
            out.extend(field);
        }
        link = out.len();
        out.extend([0; 4]);
    }
    out
}

/// PackBits (TIFF 6.0, section 9), each row on its own as the specification asks.
fn packbits(data: &[u8], row: usize) -> Vec<u8> {
    let mut out = Vec::new();
    for r in data.chunks(row) {
        let mut i = 0;
        while i < r.len() {
            let mut run = 1;
            while i + run < r.len() && run < 128 && r[i + run] == r[i] {
                run += 1;
            }
            if run >= 2 {
                out.push((1 - run as i16) as i8 as u8);
                out.push(r[i]);
                i += run;
            } else {
                let start = i;
                while i < r.len() && i - start < 128 && !(i + 1 < r.len() && r[i + 1] == r[i]) {
                    i += 1;
                }
                out.push((i - start - 1) as u8);
                out.extend(&r[start..i]);
            }
        }
    }
    out
}

/// Cut a `w` × `h` image of `bps`-byte samples into 16 × 16 tiles (zero padded).
fn tiles(data: &[u8], w: u32, h: u32, bps: usize) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    for ty in 0..h.div_ceil(16) {
        for tx in 0..w.div_ceil(16) {
            let mut t = vec![0u8; 16 * 16 * bps];
            for y in 0..16 {
                for x in 0..16 {
                    let (gx, gy) = (tx * 16 + x, ty * 16 + y);
                    if gx < w && gy < h {
                        let s = ((gy * w + gx) as usize) * bps;
                        let d = ((y * 16 + x) as usize) * bps;
                        t[d..d + bps].copy_from_slice(&data[s..s + bps]);
                    }
                }
            }
            out.push(t);
        }
    }
    out
}

fn palette_tags(map: &[u16], compression: u32) -> Vec<(u16, u16, Vec<u32>)> {
    vec![
        (258, SHORT, vec![8]),
        (259, SHORT, vec![compression]),
        (262, SHORT, vec![3]),
        (277, SHORT, vec![1]),
        (320, SHORT, map.iter().map(|&v| u32::from(v)).collect()),
    ]
}

// ---------------------------------------------------------------------------------------
// The test files.

/// Palette, grey map, little-endian, three strips of 4 rows, uncompressed.
fn palette_grey_le() -> Vec<u8> {
    let d = plane(W, H, idx8);
    let chunks = d.chunks((W * 4) as usize).map(<[u8]>::to_vec).collect();
    assemble(
        true,
        &[Page {
            width: W,
            height: H,
            tags: palette_tags(&grey_map(), 1),
            chunks,
            tiles: None,
            rows_per_strip: 4,
        }],
    )
}

/// Palette, colour map, big-endian, 16 × 16 tiles, PackBits.
fn palette_colour_be_tiles_packbits() -> Vec<u8> {
    let d = plane(TW, H, idx_runs);
    let chunks = tiles(&d, TW, H, 1)
        .iter()
        .map(|t| packbits(t, 16))
        .collect();
    assemble(
        false,
        &[Page {
            width: TW,
            height: H,
            tags: palette_tags(&colour_map(), 32773),
            chunks,
            tiles: Some((16, 16)),
            rows_per_strip: 0,
        }],
    )
}

/// Two palette pages (grey map), little-endian: the second page's indices are shifted.
fn palette_two_pages() -> Vec<u8> {
    let page = |shift: u32| Page {
        width: W,
        height: H,
        tags: palette_tags(&grey_map(), 1),
        chunks: vec![plane(W, H, |x, y| idx8(x, y).wrapping_add(shift as u8))],
        tiles: None,
        rows_per_strip: H,
    };
    assemble(true, &[page(0), page(100)])
}

/// 12-bit data in 16-bit samples, big-endian, 16 × 16 tiles, MaxSampleValue 4095.
fn grey12_be_tiles() -> Vec<u8> {
    let d: Vec<u8> = plane(TW, H, |x, y| grey16(x, y) % 4096)
        .iter()
        .flat_map(|v| v.to_be_bytes())
        .collect();
    assemble(
        false,
        &[Page {
            width: TW,
            height: H,
            tags: vec![
                (258, SHORT, vec![16]),
                (259, SHORT, vec![1]),
                (262, SHORT, vec![1]),
                (277, SHORT, vec![1]),
                (281, SHORT, vec![4095]),
            ],
            chunks: tiles(&d, TW, H, 2),
            tiles: Some((16, 16)),
            rows_per_strip: 0,
        }],
    )
}

/// RGB 16-bit, big-endian, planar (one strip per colour plane).
fn rgb16_planar_be() -> Vec<u8> {
    let px = plane(W, H, rgb16);
    let chunks = (0..3)
        .map(|c| px.iter().flat_map(|p| p[c].to_be_bytes()).collect())
        .collect();
    assemble(
        false,
        &[Page {
            width: W,
            height: H,
            tags: vec![
                (258, SHORT, vec![16, 16, 16]),
                (259, SHORT, vec![1]),
                (262, SHORT, vec![2]),
                (277, SHORT, vec![3]),
                (284, SHORT, vec![2]),
            ],
            chunks,
            tiles: None,
            rows_per_strip: H,
        }],
    )
}

fn encoded<C: colortype::ColorType>(data: &[C::Inner], w: u32, h: u32, c: Compression) -> Vec<u8>
where
    [C::Inner]: tiff::encoder::TiffValue,
{
    let mut buf = std::io::Cursor::new(Vec::new());
    TiffEncoder::new(&mut buf)
        .unwrap()
        .with_compression(c)
        .write_image::<C>(w, h, data)
        .unwrap();
    buf.into_inner()
}

fn image_bytes(img: &image::DynamicImage, format: image::ImageFormat) -> Vec<u8> {
    let mut buf = std::io::Cursor::new(Vec::new());
    match format {
        image::ImageFormat::Jpeg => {
            let enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut buf, 90);
            img.write_with_encoder(enc).unwrap();
        }
        f => img.write_to(&mut buf, f).unwrap(),
    }
    buf.into_inner()
}

fn grey8_image(f: impl Fn(u32, u32) -> u8) -> image::DynamicImage {
    image::DynamicImage::ImageLuma8(ImageBuffer::<Luma<u8>, _>::from_fn(W, H, |x, y| {
        Luma([f(x, y)])
    }))
}
fn rgb8_image(f: impl Fn(u32, u32) -> [u8; 3]) -> image::DynamicImage {
    image::DynamicImage::ImageRgb8(ImageBuffer::<Rgb<u8>, _>::from_fn(W, H, |x, y| {
        Rgb(f(x, y))
    }))
}

/// Every test file by name.
fn test_files() -> Vec<(&'static str, Vec<u8>)> {
    use image::ImageFormat as F;
    vec![
        ("palette_grey_le.tif", palette_grey_le()),
        (
            "palette_colour_be_tiles_packbits.tif",
            palette_colour_be_tiles_packbits(),
        ),
        ("palette_two_pages.tif", palette_two_pages()),
        ("grey12_be_tiles.tif", grey12_be_tiles()),
        ("rgb16_planar_be.tif", rgb16_planar_be()),
        (
            "grey8_lzw.tif",
            encoded::<colortype::Gray8>(&plane(W, H, grey8), W, H, Compression::Lzw),
        ),
        (
            "grey16_deflate.tif",
            encoded::<colortype::Gray16>(
                &plane(W, H, grey16),
                W,
                H,
                Compression::Deflate(DeflateLevel::Balanced),
            ),
        ),
        (
            "grey8_packbits.tif",
            encoded::<colortype::Gray8>(&plane(W, H, idx_runs), W, H, Compression::Packbits),
        ),
        (
            "rgb8_lzw.tif",
            encoded::<colortype::RGB8>(&plane(W, H, rgb8).concat(), W, H, Compression::Lzw),
        ),
        ("grey8.png", image_bytes(&grey8_image(grey8), F::Png)),
        (
            "grey16.png",
            image_bytes(
                &image::DynamicImage::ImageLuma16(ImageBuffer::<Luma<u16>, _>::from_fn(
                    W,
                    H,
                    |x, y| Luma([grey16(x, y)]),
                )),
                F::Png,
            ),
        ),
        ("rgb8.png", image_bytes(&rgb8_image(rgb8), F::Png)),
        ("grey8.bmp", image_bytes(&grey8_image(grey8), F::Bmp)),
        ("rgb8.bmp", image_bytes(&rgb8_image(rgb8), F::Bmp)),
        ("grey8.jpg", image_bytes(&grey8_image(smooth_grey), F::Jpeg)),
        ("rgb8.jpg", image_bytes(&rgb8_image(smooth_rgb), F::Jpeg)),
    ]
}

fn write_test_files(dir: &Path) -> Vec<PathBuf> {
    test_files()
        .into_iter()
        .map(|(name, bytes)| {
            let p = dir.join(name);
            std::fs::write(&p, bytes).unwrap();
            p
        })
        .collect()
}

/// Write the test files for the reference decoder (`SHOCKDIC_READERS_DUMP=DIR`).
#[test]
fn dump_test_files() {
    if let Some(dir) = std::env::var_os("SHOCKDIC_READERS_DUMP") {
        std::fs::create_dir_all(&dir).unwrap();
        write_test_files(Path::new(&dir));
    }
}

fn tolerance(name: &str, level: f64) -> f64 {
    if name.ends_with(".jpg") {
        JPEG_TOL
    } else {
        LOSSLESS_ABS + LOSSLESS_REL * level.abs()
    }
}

#[test]
fn every_format_reads_to_the_independent_decoders_grey_levels() {
    let dir = tempfile::tempdir().unwrap();
    write_test_files(dir.path());
    assert_eq!(
        reference::FILES.len(),
        test_files().len() + 1,
        "one row per file, two pages"
    );
    for r in reference::FILES {
        let (file, page) = match r.name.split_once('#') {
            Some((f, k)) => (f, Some(k.parse::<usize>().unwrap())),
            None => (r.name, None),
        };
        let path = dir.path().join(file);
        let frame = match page {
            Some(k) => FrameStack::open(&path).unwrap().frame(k),
            None => read_frame(&path),
        }
        .unwrap_or_else(|e| panic!("{}: {e}", r.name));
        assert_eq!(
            (frame.width, frame.height),
            (r.width, r.height),
            "{}",
            r.name
        );
        assert_eq!(frame.bit_depth, r.bit_depth, "{}", r.name);
        let worst = frame
            .data
            .iter()
            .zip(r.levels)
            .map(|(&a, &b)| (f64::from(a) - b).abs() / tolerance(r.name, b))
            .fold(0.0f64, f64::max);
        eprintln!("{}: largest difference / tolerance {worst:.3}", r.name);
        assert!(
            worst <= 1.0,
            "{}: a difference from the reference exceeds the tolerance ({worst:.3} × it)",
            r.name
        );
    }
}

// ---------------------------------------------------------------------------------------
// Through the binary.

fn bin() -> Command {
    Command::cargo_bin("shockdic").unwrap()
}

/// A smooth speckle pattern: 60 Gaussian dots of radius ≈ 2.5 px at pseudo-random places,
/// sampled at `(x − dx, y − dy)`: the deformed image is the reference moved by `(dx, dy)`.
fn speckle(x: f64, y: f64, dx: f64, dy: f64) -> f64 {
    let mut state = 12345u64;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 33) as f64 / f64::from(1u32 << 31)
    };
    let mut v = 60.0;
    for _ in 0..90 {
        let (cx, cy) = (next() * 72.0 - 4.0, next() * 72.0 - 4.0);
        let r2 = (x - dx - cx).powi(2) + (y - dy - cy).powi(2);
        v += 150.0 * (-r2 / (2.0 * 2.5 * 2.5)).exp();
    }
    v.min(250.0)
}

/// The known motion of the deformed image of every pair, px.
const SHIFT: (f64, f64) = (2.0, 1.0);
/// Side of the correlated images, px.
const SIDE: u32 = 64;

fn speckle_u8(dx: f64, dy: f64) -> Vec<u8> {
    plane(SIDE, SIDE, |x, y| {
        speckle(f64::from(x), f64::from(y), dx, dy).round() as u8
    })
}

/// An 8-bit palette TIFF with the grey map `i · 257` (every index its own grey level).
fn palette_speckle(dx: f64, dy: f64) -> Vec<u8> {
    let g: Vec<u16> = (0..256u16).map(|i| i * 257).collect();
    let map = [g.clone(), g.clone(), g].concat();
    assemble(
        true,
        &[Page {
            width: SIDE,
            height: SIDE,
            tags: palette_tags(&map, 1),
            chunks: vec![speckle_u8(dx, dy)],
            tiles: None,
            rows_per_strip: SIDE,
        }],
    )
}

/// `correlate` REF DEF: the mean (u, v) of the valid points, and stderr.
fn correlate(dir: &Path, reference: &Path, deformed: &Path) -> ((f64, f64), String) {
    let out = dir.join(format!("{}.csv", file_stem(reference)));
    let o = bin()
        .arg("correlate")
        .arg(reference)
        .arg(deformed)
        .args(["--subset", "21", "--step", "8", "--search", "6", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{}: {stderr}", reference.display());
    let text = std::fs::read_to_string(&out).unwrap();
    let (mut su, mut sv, mut n) = (0.0, 0.0, 0.0);
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (u, v): (f64, f64) = (f[2].parse().unwrap(), f[3].parse().unwrap());
        if u.is_finite() && v.is_finite() {
            su += u;
            sv += v;
            n += 1.0;
        }
    }
    assert!(n >= 9.0, "{}: {n} valid points", reference.display());
    ((su / n, sv / n), stderr)
}

fn file_stem(p: &Path) -> String {
    p.file_stem().unwrap().to_string_lossy().into_owned()
}

/// A pure translation of a smooth 8-bit speckle: IC-GN on 21 px subsets recovers it to
/// ≈ 0.01 px; JPEG's quantisation noise (quality 95) adds a few hundredths. 0.05 px would
/// still catch a wrong grey mapping (a palette read as indices moves no pixel but breaks
/// the match) or a wrong channel order.
const SHIFT_TOL_PX: f64 = 0.05;

#[test]
fn correlate_reads_palette_tiff_jpeg_png_and_bmp_pairs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (dx, dy) = SHIFT;
    let grey = |dx, dy| {
        image::DynamicImage::ImageLuma8(
            ImageBuffer::<Luma<u8>, _>::from_raw(SIDE, SIDE, speckle_u8(dx, dy)).unwrap(),
        )
    };
    // Colour with the speckle in every channel at different gains: the luminance is a
    // speckle again.
    let colour = |dx, dy| {
        let g = speckle_u8(dx, dy);
        image::DynamicImage::ImageRgb8(ImageBuffer::from_fn(SIDE, SIDE, |x, y| {
            let v = f64::from(g[(y * SIDE + x) as usize]);
            Rgb([v as u8, (0.8 * v) as u8, (0.5 * v + 40.0) as u8])
        }))
    };
    let jpeg = |img: image::DynamicImage| {
        let mut buf = std::io::Cursor::new(Vec::new());
        img.write_with_encoder(image::codecs::jpeg::JpegEncoder::new_with_quality(
            &mut buf, 95,
        ))
        .unwrap();
        buf.into_inner()
    };
    let pairs: Vec<(&str, Vec<u8>, Vec<u8>)> = vec![
        ("tif", palette_speckle(0.0, 0.0), palette_speckle(dx, dy)),
        (
            "jpg",
            jpeg(colour(0.0, 0.0).to_rgb8().into()),
            jpeg(colour(dx, dy).to_rgb8().into()),
        ),
        (
            "png",
            image_bytes(&grey(0.0, 0.0), image::ImageFormat::Png),
            image_bytes(&grey(dx, dy), image::ImageFormat::Png),
        ),
        (
            "bmp",
            image_bytes(&colour(0.0, 0.0), image::ImageFormat::Bmp),
            image_bytes(&colour(dx, dy), image::ImageFormat::Bmp),
        ),
    ];
    for (ext, r, f) in pairs {
        let (rp, fp) = (
            d.join(format!("ref_{ext}.{ext}")),
            d.join(format!("def_{ext}.{ext}")),
        );
        std::fs::write(&rp, r).unwrap();
        std::fs::write(&fp, f).unwrap();
        let ((u, v), stderr) = correlate(d, &rp, &fp);
        assert!(
            (u - dx).abs() < SHIFT_TOL_PX && (v - dy).abs() < SHIFT_TOL_PX,
            "{ext}: mean (u, v) = ({u}, {v}), expected ({dx}, {dy})"
        );
        // Colour files say how they became grey; grey ones (the palette's grey map) do not.
        let colour_file = ext == "jpg" || ext == "bmp";
        assert_eq!(stderr.contains("luminance"), colour_file, "{ext}: {stderr}");
    }
}

#[test]
fn unreadable_formats_exit_2_naming_the_file_and_what_it_holds() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let float = d.join("f_0003.tif");
    std::fs::write(
        &float,
        encoded::<colortype::Gray32Float>(&vec![0.5f32; (W * H) as usize], W, H, Compression::Lzw),
    )
    .unwrap();
    let good = d.join("good.png");
    std::fs::write(
        &good,
        image_bytes(&grey8_image(grey8), image::ImageFormat::Png),
    )
    .unwrap();
    bin()
        .arg("correlate")
        .arg(&good)
        .arg(&float)
        .arg("-o")
        .arg(d.join("o.csv"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("f_0003.tif"))
        .stderr(predicate::str::contains("32-bit float samples"))
        .stderr(predicate::str::contains("8/16-bit unsigned grey"));
    // Not an image at all, whatever its extension.
    let junk = d.join("junk.jpg");
    std::fs::write(&junk, b"not a picture").unwrap();
    bin()
        .arg("correlate")
        .arg(&good)
        .arg(&junk)
        .arg("-o")
        .arg(d.join("o.csv"))
        .assert()
        .code(2)
        .stderr(predicate::str::contains("junk.jpg"));
}

/// Views of one camera in two formats, and the one-folder layout's slips, refused before
/// any calibration work: exit 2, the file named.
#[test]
fn folder_layout_slips_exit_2_naming_the_file() {
    let target = Path::new(env!("CARGO_MANIFEST_DIR")).join("calib/targets/grid-9x9-2mm.toml");
    let png = image_bytes(&grey8_image(grey8), image::ImageFormat::Png);
    let tif = encoded::<colortype::Gray8>(&plane(W, H, grey8), W, H, Compression::Lzw);
    let calibrate = |dir: &Path, extra: &[&str]| {
        bin()
            .args(["--quiet", "calibrate"])
            .arg(dir)
            .arg("--target")
            .arg(&target)
            .arg("-o")
            .arg(dir.join("calib.json"))
            .args(extra)
            .assert()
            .code(2)
    };
    // Mixed kinds in cam0/.
    let t = tempfile::tempdir().unwrap();
    for c in ["cam0", "cam1"] {
        std::fs::create_dir_all(t.path().join(c)).unwrap();
        std::fs::write(t.path().join(c).join("v_01.png"), &png).unwrap();
    }
    std::fs::write(t.path().join("cam0/v_02.tif"), &tif).unwrap();
    calibrate(t.path(), &[])
        .stderr(predicate::str::contains("cam0"))
        .stderr(predicate::str::contains("PNG files (v_01.png)"))
        .stderr(predicate::str::contains("TIFF files (v_02.tif)"));
    // One folder: a frame without its partner.
    let t = tempfile::tempdir().unwrap();
    for n in [
        "Cal-0001_0.png",
        "Cal-0001_1.png",
        "Cal-0002_0.png",
        "Cal-0002_1.png",
        "Cal-0003_0.png",
    ] {
        std::fs::write(t.path().join(n), &png).unwrap();
    }
    calibrate(t.path(), &[])
        .stderr(predicate::str::contains("Cal-0003_0.png"))
        .stderr(predicate::str::contains("no partner for camera 1"));
    // With the suffixes given, a file with neither.
    std::fs::write(t.path().join("Cal-0003_1.png"), &png).unwrap();
    std::fs::write(t.path().join("overview.png"), &png).unwrap();
    calibrate(t.path(), &["--cam-suffix", "_0,_1"])
        .stderr(predicate::str::contains("overview.png"))
        .stderr(predicate::str::contains("neither camera suffix"));
    // Not detectable (three suffixes) and no cam0/: says what to do.
    calibrate(t.path(), &[])
        .stderr(predicate::str::contains("no cam0/ folder"))
        .stderr(predicate::str::contains("--cam-suffix"));
    // A malformed --cam-suffix.
    calibrate(t.path(), &["--cam-suffix", "_0"]).stderr(predicate::str::contains("--cam-suffix"));
}

/// fx from 8 views of the study-like rig: σ(fx)/fx ≈ 5e-4 (tests/calibrate_cli.rs); 0.5 %.
const FX_REL: f64 = 5e-3;

#[test]
fn calibrate_reads_a_one_folder_layout_with_camera_suffixes() {
    use shockdic::calibration::{CalibrationFile, Target};
    use shockdic::synthetic::dots::{self, DotsRenderConfig};
    let target = Path::new(env!("CARGO_MANIFEST_DIR")).join("calib/targets/grid-9x9-2mm.toml");
    let rig = dots::study_like_rig(3);
    let t = Target::load(&target).unwrap();
    let poses = dots::random_poses(&t, &rig.cameras, 8, &rig.sampling).unwrap();
    let views = dots::render_views(&rig.cameras, &poses, &t, &DotsRenderConfig::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    // Vic-3D naming, PNG files, numbered from 1 without padding so that natural order
    // matters (Cal-10 after Cal-9), and a file of another kind that is ignored.
    for (i, v) in views.iter().enumerate() {
        for (c, f) in v.frames.iter().enumerate() {
            let img =
                ImageBuffer::<Luma<u8>, _>::from_fn(f.width as u32, f.height as u32, |x, y| {
                    Luma([f.get(x as usize, y as usize).round().clamp(0.0, 255.0) as u8])
                });
            img.save(dir.path().join(format!("Cal-{}_{c}.png", i + 3)))
                .unwrap();
        }
    }
    std::fs::write(dir.path().join("notes.txt"), "lab notes").unwrap();
    let out = dir.path().join("calib.json");
    bin()
        .args(["--quiet", "calibrate"])
        .arg(dir.path())
        .arg("--target")
        .arg(&target)
        .arg("-o")
        .arg(&out)
        .args(["--free-dist", "k1"])
        .assert()
        .success();
    let c = CalibrationFile::load(&out).unwrap();
    for k in 0..2 {
        let rel = c.cameras[k].fx / rig.cameras[k].0.fx - 1.0;
        assert!(rel.abs() < FX_REL, "cam{k} fx rel err {rel}");
    }
    let baseline = rig.cameras[1].1.translation.norm();
    assert!((c.stereo.unwrap().baseline_m() / baseline - 1.0).abs() < FX_REL);
    // Views in natural order of their frame names, cam0's file named.
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let files: Vec<&str> = v["views"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["file"].as_str().unwrap())
        .collect();
    assert_eq!(files[..3], ["Cal-3_0.png", "Cal-4_0.png", "Cal-5_0.png"]);
    assert_eq!(files.last(), Some(&"Cal-10_0.png"));
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// Move `frames/cam{c}/frame_KKKK.tif` to `frames/NAME` for `name(k, c)`.
fn flatten_frames(exp: &Path, name: impl Fn(usize, usize) -> String) {
    let frames = exp.join("frames");
    for c in 0..2 {
        let cam = frames.join(format!("cam{c}"));
        let mut files: Vec<PathBuf> = std::fs::read_dir(&cam)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        files.sort();
        for (k, f) in files.iter().enumerate() {
            std::fs::rename(f, frames.join(name(k, c))).unwrap();
        }
        std::fs::remove_dir(&cam).unwrap();
    }
}

/// The rendered `img-reference` experiment in `dir/exp`, and its true calibration.
fn rendered_experiment(dir: &Path) -> (PathBuf, PathBuf) {
    let exp = dir.join("exp");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("synthetic/extreme/img-reference.toml");
    bin()
        .args(["--quiet", "synth"])
        .arg(&scene)
        .arg("-o")
        .arg(&exp)
        .assert()
        .success();
    let calib = exp.join("truth/calib.json");
    (exp, calib)
}

/// `shockdic process` of `exp` at a coarse step into `dir/out`, with `extra` arguments.
fn process_into(
    exp: &Path,
    calib: &Path,
    dir: &Path,
    out: &str,
    extra: &[&str],
) -> assert_cmd::assert::Assert {
    bin()
        .args(["--quiet", "process"])
        .arg(exp)
        .arg("--calib")
        .arg(calib)
        .args(["--step", "4", "--stereo-search", "24", "-o"])
        .arg(dir.join(out))
        .args(extra)
        .assert()
}

#[test]
fn process_reads_a_one_folder_layout_with_camera_suffixes() {
    let dir = tempfile::tempdir().unwrap();
    let (exp, calib) = rendered_experiment(dir.path());
    let process = |out: &str, extra: &[&str]| process_into(&exp, &calib, dir.path(), out, extra);
    // The frames as they are: the reference run.
    process("folders", &["--macro-only"]).success();
    // Detected: every stem ends in _0 or _1, and the trailing `_0` is not taken for the
    // frame number (shot3-0007_1 is frame 7).
    flatten_frames(&exp, |k, c| format!("shot3-{k:04}_{c}.tif"));
    process("detected", &["--macro-only"]).success();
    let a = json(&dir.path().join("folders/report.json"));
    let b = json(&dir.path().join("detected/report.json"));
    assert_eq!(a["hugoniot_ufs_mps"], b["hugoniot_ufs_mps"]);
    assert!(a["hugoniot_ufs_mps"].as_f64().unwrap().is_finite());
    // Suffixes without a separator are not detected: given on the command line, or in
    // experiment.toml.
    let frames = exp.join("frames");
    for e in std::fs::read_dir(&frames).unwrap() {
        let p = e.unwrap().path();
        let n = p.file_name().unwrap().to_string_lossy().into_owned();
        let (k, c) = (&n[6..10], &n[11..12]);
        let side = if c == "0" { "L" } else { "R" };
        std::fs::rename(&p, frames.join(format!("f{k}{side}.tif"))).unwrap();
    }
    process("none", &["--macro-only"])
        .code(2)
        .stderr(predicate::str::contains("no cam0/ folder"))
        .stderr(predicate::str::contains("--cam-suffix"));
    process("given", &["--macro-only", "--cam-suffix", "L,R"]).success();
    let c = json(&dir.path().join("given/report.json"));
    assert_eq!(a["hugoniot_ufs_mps"], c["hugoniot_ufs_mps"]);
    let toml = exp.join("experiment.toml");
    let text = std::fs::read_to_string(&toml).unwrap();
    std::fs::write(&toml, format!("{text}\ncam_suffix = [\"L\", \"R\"]\n")).unwrap();
    process("toml", &["--macro-only"]).success();
    // A missing partner frame is named.
    std::fs::remove_file(frames.join("f0004R.tif")).unwrap();
    process("missing", &["--macro-only"])
        .code(2)
        .stderr(predicate::str::contains("f0004L.tif"))
        .stderr(predicate::str::contains("no partner for camera 1"));
}

/// Re-save every frame of `exp/frames/cam{c}/` with `save(image, path_without_extension)`,
/// removing the TIFF.
fn convert_frames(exp: &Path, save: impl Fn(&image::DynamicImage, &Path)) {
    for c in 0..2 {
        let cam = exp.join(format!("frames/cam{c}"));
        for e in std::fs::read_dir(&cam).unwrap() {
            let p = e.unwrap().path();
            let img = image::open(&p).unwrap();
            save(&img, &p.with_extension(""));
            std::fs::remove_file(&p).unwrap();
        }
    }
}

#[test]
fn process_reads_png_and_jpeg_frames() {
    let dir = tempfile::tempdir().unwrap();
    let (exp, calib) = rendered_experiment(dir.path());
    let ufs = |out: &str| {
        process_into(&exp, &calib, dir.path(), out, &["--macro-only"]).success();
        json(&dir.path().join(out).join("report.json"))["hugoniot_ufs_mps"]
            .as_f64()
            .unwrap()
    };
    let tiff = ufs("tiff");
    assert!(tiff.is_finite());
    // 16-bit grey PNG is lossless but has no tag for a 10-bit depth: the levels are scaled
    // to the full 16-bit range (× 64), as a camera program exporting 16-bit PNG does. ZNCC
    // does not see a scale, so the plateau is the same to rounding.
    convert_frames(&exp, |img, p| {
        let mut g = img.to_luma16();
        g.pixels_mut().for_each(|v| v.0[0] *= 64);
        g.save(p.with_extension("png")).unwrap();
    });
    let png = ufs("png");
    assert!((png / tiff - 1.0).abs() < 1e-6, "{png} against {tiff}");
    // JPEG at quality 95 holds 8-bit levels with blocking errors of about one level, small
    // against the frames' 1 % noise: the plateau moves by far less than 1 %.
    convert_frames(&exp, |img, p| {
        let file = std::fs::File::create(p.with_extension("jpg")).unwrap();
        let enc = image::codecs::jpeg::JpegEncoder::new_with_quality(file, 95);
        img.to_luma8().write_with_encoder(enc).unwrap();
    });
    let jpeg = ufs("jpeg");
    println!("plateau: TIFF {tiff} m/s, PNG {png} m/s, JPEG {jpeg} m/s");
    assert!((jpeg / tiff - 1.0).abs() < 0.01, "{jpeg} against {tiff}");
}
