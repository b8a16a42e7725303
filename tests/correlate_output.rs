//! `shockdic correlate -o field.npy | field.csv`: the binary field against the CSV of the same
//! run (bit for bit), against a known shift, read by a minimal NPY parser written here
//! (independent of the writer); a bad extension exits 2 naming the file.
use std::path::Path;

use assert_cmd::Command;
use shockdic::io::{write_frame_tiff, Frame};
use shockdic::synthetic::speckle::{SpeckleConfig, SpecklePattern};

/// The pair: 60 × 50 px, the deformed frame moved by this, px.
const SHIFT: (f64, f64) = (0.4, -0.3);
/// Columns from here on are flat grey in the reference frame: subsets there have no
/// texture. (The deformed frame stays textured: a flat edge in both frames that does not move
/// with the shift would bias the points near it.)
const FLAT_FROM_X: usize = 38;
/// Subset half-width, px (`--subset 17`).
const HALF: f64 = 8.0;
/// 16-bit quantisation of the TIFFs adds < 1/√12 grey level of noise: for a 17 px subset the
/// random error stays well below this, px.
const SHIFT_TOL_PX: f64 = 0.02;

/// The record `numpy.load` reads: `print(repr(np.load('field.npy').dtype))` gave
/// `dtype([('x', '<f8'), ('y', '<f8'), ('u', '<f8'), ('v', '<f8'), ('cc', '<f8'),
/// ('status', 'u1'), ('sigma_u', '<f8'), ('sigma_v', '<f8'), ('du_dx', '<f8'),
/// ('du_dy', '<f8'), ('dv_dx', '<f8'), ('dv_dy', '<f8'), ('iterations', '<u4')])`,
/// itemsize 93 (numpy writes `'|u1'` for `'u1'` in a header).
const DESCR: [(&str, &str); 13] = [
    ("x", "<f8"),
    ("y", "<f8"),
    ("u", "<f8"),
    ("v", "<f8"),
    ("cc", "<f8"),
    ("status", "|u1"),
    ("sigma_u", "<f8"),
    ("sigma_v", "<f8"),
    ("du_dx", "<f8"),
    ("du_dy", "<f8"),
    ("dv_dx", "<f8"),
    ("dv_dy", "<f8"),
    ("iterations", "<u4"),
];

/// README's status code table.
const STATUS_CODES: [&str; 8] = [
    "converged",
    "low_texture",
    "diverged",
    "out_of_bounds",
    "low_correlation",
    "masked",
    "no_initial_guess",
    "off_epipolar",
];

fn render(dir: &Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let (w, h) = (60, 50);
    let cfg = SpeckleConfig {
        seed: 18,
        ..SpeckleConfig::default()
    };
    let pat = SpecklePattern::new(w, h, &cfg).expect("pattern");
    let flatten = |mut f: Frame| {
        for row in f.data.chunks_mut(w) {
            row[FLAT_FROM_X..].fill(40.0);
        }
        f
    };
    let r = dir.join("ref.tif");
    let d = dir.join("def.tif");
    write_frame_tiff(&r, &flatten(pat.render_translated(w, h, 0.0, 0.0))).expect("ref");
    write_frame_tiff(&d, &pat.render_translated(w, h, SHIFT.0, SHIFT.1)).expect("def");
    (r, d)
}

fn correlate(r: &Path, d: &Path, out: &Path) -> assert_cmd::assert::Assert {
    Command::cargo_bin("shockdic")
        .expect("binary")
        .args(["--quiet", "correlate"])
        .arg(r)
        .arg(d)
        .args(["--subset", "17", "--step", "3", "--noise-sigma", "1"])
        .args(["--threads", "1", "-o"])
        .arg(out)
        .assert()
}

/// A field value read from the `.npy`.
#[derive(Debug, Clone, Copy)]
enum Cell {
    F(f64),
    U(u64),
}

/// A minimal NPY 1.0 reader of structured little-endian arrays: magic, version, header
/// length, the header dict parsed as text, then the packed records.
struct Npy {
    descr: Vec<(String, String)>,
    shape: Vec<usize>,
    records: Vec<Vec<Cell>>,
}

fn read_npy(bytes: &[u8]) -> Npy {
    assert_eq!(&bytes[..6], b"\x93NUMPY", "magic");
    assert_eq!((bytes[6], bytes[7]), (1, 0), "version 1.0");
    let hlen = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
    let data_at = 10 + hlen;
    assert_eq!(data_at % 64, 0, "data aligned to 64 bytes");
    let header = std::str::from_utf8(&bytes[10..data_at]).expect("ascii header");
    assert!(header.ends_with('\n'), "header ends in a newline");
    let dict = header.trim_end();
    assert!(dict.starts_with('{') && dict.ends_with('}'), "{dict}");
    assert!(dict.contains("'fortran_order': False"), "{dict}");
    // 'descr': [('x', '<f8'), ...]
    let d0 = dict.find("'descr': [").expect("descr") + "'descr': [".len();
    let d1 = d0 + dict[d0..].find(']').expect("descr end");
    let descr: Vec<(String, String)> = dict[d0..d1]
        .split("),")
        .map(|t| {
            let q: Vec<&str> = t.split('\'').collect();
            (q[1].to_string(), q[3].to_string())
        })
        .collect();
    // 'shape': (ny, nx)
    let s0 = dict.find("'shape': (").expect("shape") + "'shape': (".len();
    let s1 = s0 + dict[s0..].find(')').expect("shape end");
    let shape: Vec<usize> = dict[s0..s1]
        .split(',')
        .map(str::trim)
        .filter(|t| !t.is_empty())
        .map(|t| t.parse().expect("shape number"))
        .collect();
    let size = |ty: &str| match ty {
        "<f8" => 8,
        "|u1" => 1,
        "<u4" => 4,
        other => panic!("unexpected type {other}"),
    };
    let rec_len: usize = descr.iter().map(|(_, t)| size(t)).sum();
    let n: usize = shape.iter().product();
    let data = &bytes[data_at..];
    assert_eq!(data.len(), n * rec_len, "data length");
    let records = data
        .chunks(rec_len)
        .map(|rec| {
            let mut at = 0;
            descr
                .iter()
                .map(|(_, ty)| {
                    let b = &rec[at..at + size(ty)];
                    at += b.len();
                    match ty.as_str() {
                        "<f8" => Cell::F(f64::from_le_bytes(b.try_into().expect("8 bytes"))),
                        "|u1" => Cell::U(u64::from(b[0])),
                        _ => Cell::U(u64::from(u32::from_le_bytes(
                            b.try_into().expect("4 bytes"),
                        ))),
                    }
                })
                .collect()
        })
        .collect();
    Npy {
        descr,
        shape,
        records,
    }
}

#[test]
fn npy_field_equals_the_csv_bit_for_bit_and_holds_the_shift() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (r, d) = render(dir.path());
    let (csv_path, npy_path) = (dir.path().join("field.csv"), dir.path().join("field.npy"));
    correlate(&r, &d, &csv_path).success();
    correlate(&r, &d, &npy_path).success();

    let npy = read_npy(&std::fs::read(&npy_path).expect("npy"));
    let descr: Vec<(&str, &str)> = npy
        .descr
        .iter()
        .map(|(a, b)| (a.as_str(), b.as_str()))
        .collect();
    assert_eq!(descr, DESCR);
    let [ny, nx] = npy.shape[..] else {
        panic!("shape {:?}", npy.shape)
    };
    assert!(nx >= 5 && ny >= 4, "{nx} × {ny}");

    let text = std::fs::read_to_string(&csv_path).expect("csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), nx * ny, "one CSV row per record");

    let col = |name: &str| header.iter().position(|c| *c == name).expect(name);
    let (mut valid, mut flat) = (0, 0);
    for (k, (row, rec)) in rows.iter().zip(&npy.records).enumerate() {
        for ((name, _), cell) in DESCR.iter().zip(rec) {
            let text = row[col(name)];
            match (*name, *cell) {
                ("status", Cell::U(code)) => {
                    assert_eq!(STATUS_CODES[code as usize], text, "row {k}")
                }
                (_, Cell::U(n)) => assert_eq!(text.parse::<u64>().expect("integer"), n),
                (_, Cell::F(v)) => {
                    let parsed: f64 = text.parse().expect("float");
                    // Bit for bit (any NaN is NaN), and the text `Display` would print.
                    assert!(
                        parsed.to_bits() == v.to_bits() || (parsed.is_nan() && v.is_nan()),
                        "row {k} {name}: csv {text} npy {v:e}"
                    );
                    assert_eq!(text, format!("{v}"), "row {k} {name}");
                }
            }
        }
        let f = |i: usize| match rec[i] {
            Cell::F(v) => v,
            Cell::U(_) => unreachable!(),
        };
        // Row-major, x fastest: record [j][i] is the centre (x0 + 3 i, y0 + 3 j).
        let (x0, y0) = match npy.records[0][..2] {
            [Cell::F(a), Cell::F(b)] => (a, b),
            _ => unreachable!(),
        };
        let (i, j) = (k % nx, k / nx);
        assert_eq!((f(0), f(1)), (x0 + 3.0 * i as f64, y0 + 3.0 * j as f64));
        let code = match rec[5] {
            Cell::U(c) => c,
            Cell::F(_) => unreachable!(),
        };
        let textured = f(0) + HALF < FLAT_FROM_X as f64;
        if code == 0 && textured {
            valid += 1;
            assert!(
                (f(2) - SHIFT.0).abs() < SHIFT_TOL_PX && (f(3) - SHIFT.1).abs() < SHIFT_TOL_PX,
                "({}, {}): u {} v {}",
                f(0),
                f(1),
                f(2),
                f(3)
            );
        } else {
            assert!(
                f(2).is_nan() && f(3).is_nan(),
                "a failed point has NaN u, v"
            );
        }
        if f(0) - 8.0 >= FLAT_FROM_X as f64 {
            // The whole subset is flat.
            assert_eq!(STATUS_CODES[code as usize], "low_texture");
            flat += 1;
        }
    }
    assert!(valid >= nx * ny / 3, "{valid} valid of {}", nx * ny);
    assert!(flat >= ny, "{flat} flat points");

    if cfg!(feature = "hdf5") {
        // The same run as `.h5`: one (ny, nx) dataset per field, the grid as attributes.
        use shockdic::io::{open_bundle, AttrValue};
        let h5_path = dir.path().join("field.h5");
        correlate(&r, &d, &h5_path).success();
        let b = open_bundle(&h5_path).expect("h5");
        for (c, (name, _)) in DESCR.iter().enumerate() {
            let a = b.read_f64(name).expect(name);
            assert_eq!(a.shape(), &[ny, nx], "{name}");
            for (k, (h, rec)) in a.iter().zip(&npy.records).enumerate() {
                let n = match rec[c] {
                    Cell::F(v) => v,
                    Cell::U(u) => u as f64,
                };
                assert!(
                    h.to_bits() == n.to_bits() || (h.is_nan() && n.is_nan()),
                    "{name} [{k}]: h5 {h} npy {n}"
                );
            }
        }
        for (key, value) in [("nx", nx), ("ny", ny), ("subset_px", 17), ("step_px", 3)] {
            assert_eq!(
                b.attribute(key),
                Some(&AttrValue::Int(value as i64)),
                "{key}"
            );
        }
        assert_eq!(b.unit("u").expect("unit"), "px");
    }
}

#[test]
fn bad_field_extensions_exit_2_naming_the_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (r, d) = render(dir.path());
    let out = dir.path().join("field.txt");
    let a = correlate(&r, &d, &out).code(2);
    let err = String::from_utf8_lossy(&a.get_output().stderr).into_owned();
    assert!(err.contains("field.txt"), "{err}");
    assert!(err.contains(".csv, .npy or .h5"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists());
    let h5 = dir.path().join("field.h5");
    if cfg!(feature = "hdf5") {
        correlate(&r, &d, &h5).success();
        assert!(h5.exists());
    } else {
        let a = correlate(&r, &d, &h5).code(2);
        let err = String::from_utf8_lossy(&a.get_output().stderr).into_owned();
        assert!(err.contains("field.h5"), "{err}");
        assert!(err.contains("built without the hdf5 feature"), "{err}");
    }
}
