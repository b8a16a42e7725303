//! TIFF frames and frame stacks: round trips of every bit depth through our writer and,
//! independently, through the `image` crate and the raw `tiff` encoder; one test per error.

use std::fs::File;
use std::path::Path;

use image::{ImageBuffer, Luma, Rgb};
use shockdic::io::{
    read_frame, write_frame_tiff, write_multipage_tiff, Frame, FrameSource, FrameStack,
    TiffStackWriter,
};
use shockdic::Error;
use tiff::encoder::{colortype, TiffEncoder};
use tiff::tags::Tag;

/// A deterministic test pattern spanning the full range of `bit_depth`, distinct per `seed`.
fn pattern(width: usize, height: usize, bit_depth: u8, seed: u32) -> Frame {
    let max = (1u32 << bit_depth) - 1;
    let mut f = Frame::zeros(width, height, bit_depth);
    for y in 0..height {
        for x in 0..width {
            // Corner pixels at 0 and max, the rest a hash in range.
            let v = if (x, y) == (0, 0) {
                0
            } else if (x, y) == (width - 1, height - 1) {
                max
            } else {
                (x as u32 * 7919 + y as u32 * 104_729 + seed * 31) % (max + 1)
            };
            f.data[y * width + x] = v as f32;
        }
    }
    f
}

fn err_text(e: &Error) -> String {
    e.to_string()
}

#[test]
fn single_frame_round_trip_every_bit_depth() {
    let dir = tempfile::tempdir().unwrap();
    for depth in [8u8, 10, 12, 16] {
        let f = pattern(13, 7, depth, 1);
        let path = dir.path().join(format!("f{depth}.tif"));
        write_frame_tiff(&path, &f).unwrap();
        let back = read_frame(&path).unwrap();
        assert_eq!(back, f, "{depth}-bit frame must round-trip exactly");
    }
}

#[test]
fn our_files_read_independently_by_image_crate() {
    let dir = tempfile::tempdir().unwrap();
    for depth in [8u8, 10, 12, 16] {
        let f = pattern(11, 5, depth, 2);
        let path = dir.path().join(format!("f{depth}.tif"));
        write_frame_tiff(&path, &f).unwrap();
        let img = image::open(&path).unwrap();
        let levels: Vec<f32> = if depth == 8 {
            img.as_luma8()
                .expect("8-bit gray")
                .iter()
                .map(|&v| v as f32)
                .collect()
        } else {
            img.as_luma16()
                .expect("16-bit gray")
                .iter()
                .map(|&v| v as f32)
                .collect()
        };
        assert_eq!(levels, f.data, "{depth}-bit grey levels as seen by `image`");
        // The MaxSampleValue tag holds 2^b - 1 (read with the raw tiff decoder).
        let mut dec = tiff::decoder::Decoder::new(File::open(&path).unwrap()).unwrap();
        let max: u32 = dec.get_tag_u32(Tag::MaxSampleValue).unwrap();
        assert_eq!(max, (1u32 << depth) - 1);
    }
}

#[test]
fn image_crate_files_read_with_bits_per_sample_depth() {
    let dir = tempfile::tempdir().unwrap();
    // 8-bit, written by `image` (no MaxSampleValue tag).
    let img8 = ImageBuffer::<Luma<u8>, _>::from_fn(9, 4, |x, y| Luma([(x * 25 + y) as u8]));
    let p8 = dir.path().join("i8.tif");
    img8.save(&p8).unwrap();
    let f8 = read_frame(&p8).unwrap();
    assert_eq!((f8.width, f8.height, f8.bit_depth), (9, 4, 8));
    assert_eq!(f8.get(3, 2), (3 * 25 + 2) as f32);
    // 16-bit, written by `image`.
    let img16 =
        ImageBuffer::<Luma<u16>, _>::from_fn(6, 5, |x, y| Luma([(x * 10_000 + y * 7) as u16]));
    let p16 = dir.path().join("i16.tiff");
    img16.save(&p16).unwrap();
    let f16 = read_frame(&p16).unwrap();
    assert_eq!(f16.bit_depth, 16);
    assert_eq!(f16.get(5, 4), (5 * 10_000 + 4 * 7) as f32);
}

#[test]
fn max_sample_value_from_another_writer_sets_depth() {
    // A 16-bit container with MaxSampleValue = 4095, written with the raw tiff encoder as a
    // 12-bit camera's software would.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cam12.tif");
    let data: Vec<u16> = (0..20u16).map(|i| i * 200).collect();
    {
        let mut enc = TiffEncoder::new(File::create(&path).unwrap()).unwrap();
        let mut im = enc.new_image::<colortype::Gray16>(5, 4).unwrap();
        im.encoder()
            .write_tag(Tag::MaxSampleValue, 4095u16)
            .unwrap();
        im.write_data(&data).unwrap();
    }
    let f = read_frame(&path).unwrap();
    assert_eq!(f.bit_depth, 12);
    assert_eq!(f.max_level(), 4095.0);
    assert_eq!(f.data, data.iter().map(|&v| v as f32).collect::<Vec<_>>());
}

#[test]
fn level_above_max_sample_value_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.tif");
    {
        let mut enc = TiffEncoder::new(File::create(&path).unwrap()).unwrap();
        let mut im = enc.new_image::<colortype::Gray16>(2, 1).unwrap();
        im.encoder()
            .write_tag(Tag::MaxSampleValue, 1023u16)
            .unwrap();
        im.write_data(&[5u16, 2000]).unwrap();
    }
    let e = read_frame(&path).unwrap_err();
    let msg = err_text(&e);
    assert!(msg.contains("bad.tif") && msg.contains("2000"), "{msg}");
}

fn write_folder(dir: &Path, frames: &[Frame], name: impl Fn(usize) -> String) {
    for (i, f) in frames.iter().enumerate() {
        write_frame_tiff(dir.join(name(i)), f).unwrap();
    }
}

#[test]
fn folder_stack_round_trip_natural_order_and_random_access() {
    for depth in [8u8, 10, 12, 16] {
        let dir = tempfile::tempdir().unwrap();
        let frames: Vec<Frame> = (0..12).map(|i| pattern(8, 6, depth, i)).collect();
        // Unpadded numbers: natural order must put 2 before 10.
        write_folder(dir.path(), &frames, |i| format!("cam0_{i}.tif"));
        std::fs::write(dir.path().join("notes.txt"), "not a frame").unwrap();
        let stack = FrameStack::open(dir.path()).unwrap();
        assert_eq!(stack.len(), 12);
        assert_eq!(
            (stack.width(), stack.height(), stack.bit_depth()),
            (8, 6, depth)
        );
        assert_eq!(stack.paths().len(), 12);
        assert!(stack.paths()[10].ends_with("cam0_10.tif"));
        assert!(matches!(stack.source(), FrameSource::Folder { .. }));
        let streamed: Vec<Frame> = stack.iter().map(|r| r.unwrap()).collect();
        assert_eq!(
            streamed, frames,
            "{depth}-bit folder stack streams in order"
        );
        assert_eq!(stack.frame(7).unwrap(), frames[7]);
        assert!(stack.frame(12).is_err());
    }
}

#[test]
fn folder_stack_of_image_crate_files() {
    let dir = tempfile::tempdir().unwrap();
    let mut truth = Vec::new();
    for i in 0..4u16 {
        let img = ImageBuffer::<Luma<u16>, _>::from_fn(5, 3, |x, y| {
            Luma([i * 1000 + (x as u16) * 10 + y as u16])
        });
        img.save(dir.path().join(format!("f{i:03}.TIFF"))).unwrap();
        truth.push(img);
    }
    let stack = FrameStack::open(dir.path()).unwrap();
    assert_eq!(stack.len(), 4);
    for (f, img) in stack.iter().zip(&truth) {
        let f = f.unwrap();
        let levels: Vec<f32> = img.iter().map(|&v| v as f32).collect();
        assert_eq!(f.data, levels);
    }
}

#[test]
fn multipage_round_trip_every_bit_depth() {
    let dir = tempfile::tempdir().unwrap();
    for depth in [8u8, 10, 12, 16] {
        let frames: Vec<Frame> = (0..5).map(|i| pattern(7, 9, depth, i)).collect();
        let path = dir.path().join(format!("stack{depth}.tif"));
        write_multipage_tiff(&path, &frames).unwrap();
        let stack = FrameStack::open(&path).unwrap();
        assert_eq!(stack.len(), 5);
        assert_eq!(stack.bit_depth(), depth);
        assert_eq!(
            stack.source(),
            &FrameSource::MultiPage {
                path: path.clone(),
                pages: 5
            }
        );
        let streamed: Vec<Frame> = stack.iter().map(|r| r.unwrap()).collect();
        assert_eq!(
            streamed, frames,
            "{depth}-bit multi-page stack streams in order"
        );
        for i in [4, 0, 2] {
            assert_eq!(stack.frame(i).unwrap(), frames[i], "random access page {i}");
        }
        // The first page as `image` sees it (image reads page 1 only).
        let img = image::open(&path).unwrap();
        let first: Vec<f32> = if depth == 8 {
            img.as_luma8().unwrap().iter().map(|&v| v as f32).collect()
        } else {
            img.as_luma16().unwrap().iter().map(|&v| v as f32).collect()
        };
        assert_eq!(first, frames[0].data);
    }
}

#[test]
fn multipage_written_by_raw_tiff_encoder() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("raw.tif");
    let pages: Vec<Vec<u8>> = (0..3u8)
        .map(|p| (0..12u8).map(|i| i * 20 + p).collect())
        .collect();
    {
        let mut enc = TiffEncoder::new(File::create(&path).unwrap()).unwrap();
        for p in &pages {
            enc.write_image::<colortype::Gray8>(4, 3, p).unwrap();
        }
    }
    let stack = FrameStack::open(&path).unwrap();
    assert_eq!((stack.len(), stack.bit_depth()), (3, 8));
    for (f, p) in stack.iter().zip(&pages) {
        assert_eq!(
            f.unwrap().data,
            p.iter().map(|&v| v as f32).collect::<Vec<_>>()
        );
    }
}

#[test]
fn streaming_decodes_lazily() {
    // The iterator decodes a frame only when asked: a file removed after the first step is
    // reported at its own step, not before.
    let dir = tempfile::tempdir().unwrap();
    let frames: Vec<Frame> = (0..3).map(|i| pattern(4, 4, 8, i)).collect();
    write_folder(dir.path(), &frames, |i| format!("f{i}.tif"));
    let stack = FrameStack::open(dir.path()).unwrap();
    let mut it = stack.iter();
    assert_eq!(it.len(), 3);
    assert_eq!(it.next().unwrap().unwrap(), frames[0]);
    std::fs::remove_file(dir.path().join("f2.tif")).unwrap();
    assert_eq!(it.next().unwrap().unwrap(), frames[1]);
    let e = it.next().unwrap().unwrap_err();
    assert!(err_text(&e).contains("f2.tif"), "{e}");
    assert!(it.next().is_none());
}

#[test]
fn streaming_writer_matches_batch_writer() {
    let dir = tempfile::tempdir().unwrap();
    let frames: Vec<Frame> = (0..4).map(|i| pattern(6, 6, 12, i)).collect();
    let a = dir.path().join("a.tif");
    let mut w = TiffStackWriter::create(&a).unwrap();
    for f in &frames {
        w.push(f).unwrap();
    }
    assert_eq!(w.pages(), 4);
    w.finish().unwrap();
    let b = dir.path().join("b.tif");
    write_multipage_tiff(&b, &frames).unwrap();
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

#[test]
fn writer_rounds_and_saturates() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sat.tif");
    let f = Frame {
        width: 4,
        height: 1,
        bit_depth: 10,
        data: vec![-3.0, 2.4, 2.6, 5000.0],
    };
    write_frame_tiff(&path, &f).unwrap();
    assert_eq!(read_frame(&path).unwrap().data, vec![0.0, 2.0, 3.0, 1023.0]);
    let nan = Frame {
        data: vec![0.0, f32::NAN, 0.0, 0.0],
        ..f
    };
    assert!(write_frame_tiff(dir.path().join("nan.tif"), &nan).is_err());
}

// ---- errors, each naming the file ----

#[test]
fn error_mixed_sizes_in_folder() {
    let dir = tempfile::tempdir().unwrap();
    write_frame_tiff(dir.path().join("a.tif"), &pattern(8, 6, 8, 0)).unwrap();
    write_frame_tiff(dir.path().join("b.tif"), &pattern(8, 5, 8, 0)).unwrap();
    let e = FrameStack::open(dir.path()).unwrap_err();
    match &e {
        Error::FrameSizeMismatch {
            path,
            expected_w,
            expected_h,
            got_w,
            got_h,
        } => {
            assert!(path.ends_with("b.tif"));
            assert_eq!((*expected_w, *expected_h, *got_w, *got_h), (8, 6, 8, 5));
        }
        other => panic!("expected FrameSizeMismatch, got {other}"),
    }
}

#[test]
fn error_mixed_sizes_in_multipage() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.tif");
    {
        let mut enc = TiffEncoder::new(File::create(&path).unwrap()).unwrap();
        enc.write_image::<colortype::Gray8>(4, 3, &[0u8; 12])
            .unwrap();
        enc.write_image::<colortype::Gray8>(4, 3, &[0u8; 12])
            .unwrap();
        enc.write_image::<colortype::Gray8>(3, 3, &[0u8; 9])
            .unwrap();
    }
    let e = FrameStack::open(&path).unwrap_err();
    assert!(matches!(e, Error::FrameSizeMismatch { .. }), "{e}");
    let msg = err_text(&e);
    assert!(msg.contains("m.tif") && msg.contains("page 2"), "{msg}");
    // Our writer refuses to make such a file.
    let mut w = TiffStackWriter::create(dir.path().join("w.tif")).unwrap();
    w.push(&pattern(4, 3, 8, 0)).unwrap();
    assert!(matches!(
        w.push(&pattern(3, 3, 8, 0)),
        Err(Error::FrameSizeMismatch { .. })
    ));
}

#[test]
fn error_mixed_bit_depths() {
    let dir = tempfile::tempdir().unwrap();
    write_frame_tiff(dir.path().join("a.tif"), &pattern(4, 4, 12, 0)).unwrap();
    write_frame_tiff(dir.path().join("b.tif"), &pattern(4, 4, 16, 0)).unwrap();
    let msg = err_text(&FrameStack::open(dir.path()).unwrap_err());
    assert!(
        msg.contains("b.tif") && msg.contains("16-bit") && msg.contains("12-bit"),
        "{msg}"
    );
    let path = dir.path().join("m.tif");
    {
        let mut enc = TiffEncoder::new(File::create(&path).unwrap()).unwrap();
        enc.write_image::<colortype::Gray8>(2, 2, &[0u8; 4])
            .unwrap();
        enc.write_image::<colortype::Gray16>(2, 2, &[0u16; 4])
            .unwrap();
    }
    let msg = err_text(&FrameStack::open(&path).unwrap_err());
    assert!(msg.contains("m.tif") && msg.contains("page 1"), "{msg}");
}

#[test]
fn colour_image_reads_as_luminance_and_cmyk_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    // Pure red of level x: Y = 0.299 x (ITU-R BT.601), by hand.
    let img = ImageBuffer::<Rgb<u8>, _>::from_fn(4, 4, |x, _| Rgb([x as u8 * 50, 0, 0]));
    let path = dir.path().join("colour.tif");
    img.save(&path).unwrap();
    let f = read_frame(&path).unwrap();
    assert_eq!(f.bit_depth, 8);
    for (i, v) in f.data.iter().enumerate() {
        let want = 0.299 * 50.0 * (i % 4) as f32;
        assert!((v - want).abs() < 1e-4, "pixel {i}: {v} vs {want}");
    }
    let stack = FrameStack::open(dir.path()).unwrap();
    assert!(stack.note().unwrap().contains("luminance"));
    let cmyk = dir.path().join("cmyk.tif");
    {
        let mut enc = TiffEncoder::new(File::create(&cmyk).unwrap()).unwrap();
        enc.write_image::<colortype::CMYK8>(2, 2, &[0u8; 16])
            .unwrap();
    }
    let msg = err_text(&read_frame(&cmyk).unwrap_err());
    assert!(msg.contains("cmyk.tif") && msg.contains("CMYK"), "{msg}");
}

#[test]
fn error_empty_folder_and_folder_without_images() {
    let dir = tempfile::tempdir().unwrap();
    let msg = err_text(&FrameStack::open(dir.path()).unwrap_err());
    assert!(msg.contains("no image file"), "{msg}");
    std::fs::write(dir.path().join("notes.txt"), b"x").unwrap();
    let msg = err_text(&FrameStack::open(dir.path()).unwrap_err());
    assert!(
        msg.contains("no image file") && msg.contains("1 other"),
        "{msg}"
    );
    std::fs::write(dir.path().join("a.png"), b"x").unwrap();
    let msg = err_text(&FrameStack::open(dir.path()).unwrap_err());
    assert!(msg.contains("a.png"), "{msg}");
}

#[test]
fn error_undecodable_file() {
    let dir = tempfile::tempdir().unwrap();
    write_frame_tiff(dir.path().join("a.tif"), &pattern(4, 4, 8, 0)).unwrap();
    std::fs::write(dir.path().join("b.tif"), b"this is not a TIFF").unwrap();
    let msg = err_text(&FrameStack::open(dir.path()).unwrap_err());
    assert!(
        msg.contains("b.tif") && msg.contains("not a readable TIFF"),
        "{msg}"
    );
    // A truncated file: valid header, pixels cut off.
    let good = dir.path().join("a.tif");
    let bytes = std::fs::read(&good).unwrap();
    let cut = dir.path().join("cut.tif");
    // Our writer puts pixel data before the directory: keep the header, zero the rest.
    let mut broken = bytes.clone();
    for b in broken.iter_mut().skip(8) {
        *b = 0xFF;
    }
    std::fs::write(&cut, &broken).unwrap();
    let msg = err_text(&read_frame(&cut).unwrap_err());
    assert!(msg.contains("cut.tif"), "{msg}");
}

#[test]
fn error_missing_path() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nowhere");
    let e = FrameStack::open(&missing).unwrap_err();
    assert!(matches!(e, Error::Io { .. }), "{e}");
    assert!(err_text(&e).contains("nowhere"));
    assert!(read_frame(dir.path().join("gone.tif"))
        .unwrap_err()
        .to_string()
        .contains("gone.tif"));
}

/// A 12-bit packed grayscale color type for the raw encoder, to make a BitsPerSample = 12 file.
struct Gray12Packed;
impl colortype::ColorType for Gray12Packed {
    type Inner = u8;
    const TIFF_VALUE: tiff::tags::PhotometricInterpretation =
        tiff::tags::PhotometricInterpretation::BlackIsZero;
    const BITS_PER_SAMPLE: &'static [u16] = &[12];
    const SAMPLE_FORMAT: &'static [tiff::tags::SampleFormat] = &[tiff::tags::SampleFormat::Uint];
    fn horizontal_predict(row: &[u8], result: &mut Vec<u8>) {
        result.extend_from_slice(row);
    }
}

#[test]
fn error_packed_12_bit_samples() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("packed12.tif");
    {
        // 2x2 pixels of 12 bits: 3 bytes per row.
        let mut enc = TiffEncoder::new(File::create(&path).unwrap()).unwrap();
        let im = enc.new_image::<Gray12Packed>(2, 2).unwrap();
        im.write_data(&[0u8; 6]).unwrap_or(());
    }
    match read_frame(&path) {
        Ok(f) => panic!("12-bit packed file decoded unexpectedly: {f:?}"),
        Err(e) => {
            let msg = err_text(&e);
            assert!(
                msg.contains("packed12.tif") && msg.contains("12-bit"),
                "{msg}"
            );
        }
    }
}
