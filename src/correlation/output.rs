//! Writing a displacement field: CSV text, a NumPy `.npy` structured array, or (cargo
//! feature `hdf5`) an HDF5 file; [`Field::write`] picks the format from the file's extension.
//!
//! - **CSV** (`.csv`): the header `x,y,u,v,cc,status,sigma_u,sigma_v,du_dx,du_dy,dv_dx,dv_dy,
//!   iterations,x_px,y_px,u_px,v_px,sigma_u_px,sigma_v_px`, one row per point. Every number is
//!   written exactly as Rust's `Display` prints it (shortest digits that read back to the same
//!   `f64`, never an exponent, integers without `.0`, `NaN` for a failed point), but the digits
//!   come from the Ryū algorithm (Adams 2018, "Ryū: fast float-to-string conversion",
//!   PLDI, doi:10.1145/3192366.3192369) through the `ryu` crate, into one reused line buffer:
//!   the same bytes as `format!("{}")` for 3.2× fewer instructions (docs/DEVELOPMENT.md).
//! - **NPY** (`.npy`): NPY format 1.0, one structured array of shape `(ny, nx)` (row-major,
//!   x fastest: element `[j, i]` is `points[j * nx + i]`), little-endian, packed (no padding,
//!   93 bytes per point), fields in the CSV's first 13 columns' order (see [`NPY_FIELDS`]).
//!   The data start at a multiple of 64 bytes, as NumPy writes them.
//! - **HDF5** (`.h5`, `.hdf5`): a results bundle ([`crate::io::bundle`]) with one `(ny, nx)`
//!   dataset per column under the CSV's short names, with `units`, and the root attributes
//!   `nx`, `ny`, `subset_px`, `step_px`.

use std::io::Write;
use std::path::Path;

use super::{Field, FieldPoint};
use crate::{Error, Result};

/// The file formats of a field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum FieldFormat {
    /// Text, `.csv`.
    Csv,
    /// A NumPy structured array, `.npy`.
    Npy,
    /// One dataset per column, `.h5` / `.hdf5` (cargo feature `hdf5`).
    H5,
}

impl FieldFormat {
    /// The format a file name asks for (extension, any case). An unknown extension, or `.h5`
    /// in a build without the `hdf5` feature, is an [`Error::Format`] naming the file.
    pub fn from_path(path: &Path) -> Result<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("csv") => Ok(FieldFormat::Csv),
            Some("npy") => Ok(FieldFormat::Npy),
            Some("h5" | "hdf5") if cfg!(feature = "hdf5") => Ok(FieldFormat::H5),
            Some("h5" | "hdf5") => Err(h5_unavailable(path)),
            _ => Err(Error::format(
                path,
                "unknown field format; the output name must end in .csv, .npy or .h5",
            )),
        }
    }
}

/// The CSV header line.
const CSV_HEADER: &str = "x,y,u,v,cc,status,sigma_u,sigma_v,du_dx,du_dy,dv_dx,dv_dy,iterations,\
                          x_px,y_px,u_px,v_px,sigma_u_px,sigma_v_px\n";

/// The `.npy` record: field names and NumPy type strings, in file order (`<f8` little-endian
/// float64, `|u1` uint8, `<u4` little-endian uint32). Units: px for `x, y, u, v, sigma_u,
/// sigma_v`; `cc` and the gradients are dimensionless; `status` is
/// [`PointStatus::code`](super::PointStatus::code).
pub const NPY_FIELDS: [(&str, &str); 13] = [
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

/// Bytes per `.npy` record: 11 `f64`, one `u8`, one `u32`.
const NPY_RECORD_BYTES: usize = 11 * 8 + 1 + 4;

impl Field {
    /// Write the field in the format its file name asks for ([`FieldFormat::from_path`]).
    pub fn write(&self, path: &Path) -> Result<()> {
        match FieldFormat::from_path(path)? {
            FieldFormat::Csv => self.write_csv(path),
            FieldFormat::Npy => self.write_npy(path),
            FieldFormat::H5 => self.write_h5(path),
        }
    }

    /// Write the field as CSV: `x,y,u,v,cc,status,sigma_u,sigma_v,du_dx,du_dy,dv_dx,dv_dy,iterations`
    /// (x, y, u, v, sigma in px; failed points have NaN u, v), then the same pixel columns
    /// under unit-suffixed names `x_px,y_px,u_px,v_px,sigma_u_px,sigma_v_px` (the short
    /// names are kept for existing scripts). Numbers as `Display` prints them (module docs).
    pub fn write_csv(&self, path: &Path) -> Result<()> {
        crate::io::write_atomic_with(path, |w| {
            w.write_all(CSV_HEADER.as_bytes())?;
            let mut cells = Cells::default();
            for p in &self.points {
                cells.row(p);
                w.write_all(&cells.line)?;
            }
            Ok(())
        })
    }

    /// Write the field as one NumPy structured array of shape `(ny, nx)` (module docs).
    pub fn write_npy(&self, path: &Path) -> Result<()> {
        self.check_grid(path)?;
        let header = npy_header(self.ny, self.nx);
        crate::io::write_atomic_with(path, |w| {
            w.write_all(&header)?;
            let mut rec = [0u8; NPY_RECORD_BYTES];
            for p in &self.points {
                npy_record(p, &mut rec);
                w.write_all(&rec)?;
            }
            Ok(())
        })
    }

    /// The point count must match the grid (the binary formats store `(ny, nx)`).
    fn check_grid(&self, path: &Path) -> Result<()> {
        if self.nx.checked_mul(self.ny) != Some(self.points.len()) {
            return Err(Error::format(
                path,
                format!(
                    "cannot write a field of {} points as a {} × {} grid",
                    self.points.len(),
                    self.ny,
                    self.nx
                ),
            ));
        }
        Ok(())
    }

    /// One HDF5 dataset per column (module docs).
    #[cfg(feature = "hdf5")]
    fn write_h5(&self, path: &Path) -> Result<()> {
        use crate::io::bundle::{create_bundle, AttrValue, BundleFormat, DataView};
        self.check_grid(path)?;
        let (ny, nx) = (self.ny, self.nx);
        let grid_f64 = |f: fn(&FieldPoint) -> f64| {
            ndarray::Array2::from_shape_fn((ny, nx), |(j, i)| f(&self.points[j * nx + i]))
        };
        let mut w = create_bundle(path, BundleFormat::H5)?;
        let floats: [FloatColumn; 11] = [
            ("x", |p| p.x, "px", "subset centre in the reference frame"),
            ("y", |p| p.y, "px", "subset centre in the reference frame"),
            ("u", |p| p.u, "px", "displacement (NaN unless converged)"),
            ("v", |p| p.v, "px", "displacement (NaN unless converged)"),
            ("cc", |p| p.cc, "1", "ZNCC of the match"),
            (
                "sigma_u",
                |p| p.sigma_u_px,
                "px",
                "standard uncertainty of u",
            ),
            (
                "sigma_v",
                |p| p.sigma_v_px,
                "px",
                "standard uncertainty of v",
            ),
            ("du_dx", |p| p.du_dx, "1", "displacement gradient"),
            ("du_dy", |p| p.du_dy, "1", "displacement gradient"),
            ("dv_dx", |p| p.dv_dx, "1", "displacement gradient"),
            ("dv_dy", |p| p.dv_dy, "1", "displacement gradient"),
        ];
        for (name, f, unit, desc) in &floats[..5] {
            w.write_dataset(name, DataView::of(&grid_f64(*f)), unit, desc)?;
        }
        let status = ndarray::Array2::from_shape_fn((ny, nx), |(j, i)| {
            self.points[j * nx + i].status.code()
        });
        w.write_dataset(
            "status",
            DataView::of(&status),
            "",
            "0 converged, 1 low_texture, 2 diverged, 3 out_of_bounds, 4 low_correlation, \
             5 masked, 6 no_initial_guess, 7 off_epipolar",
        )?;
        for (name, f, unit, desc) in &floats[5..] {
            w.write_dataset(name, DataView::of(&grid_f64(*f)), unit, desc)?;
        }
        let iterations = ndarray::Array2::from_shape_fn((ny, nx), |(j, i)| {
            i32::try_from(self.points[j * nx + i].iterations).unwrap_or(i32::MAX)
        });
        w.write_dataset(
            "iterations",
            DataView::of(&iterations),
            "",
            "IC-GN iterations",
        )?;
        let int = |v: usize| AttrValue::Int(i64::try_from(v).unwrap_or(i64::MAX));
        w.set_attribute("nx", int(nx))?;
        w.set_attribute("ny", int(ny))?;
        w.set_attribute("subset_px", int(self.subset_px))?;
        w.set_attribute("step_px", int(self.step_px))?;
        w.finish()
    }

    #[cfg(not(feature = "hdf5"))]
    fn write_h5(&self, path: &Path) -> Result<()> {
        Err(h5_unavailable(path))
    }
}

/// `.h5` asked of a build without the `hdf5` feature.
fn h5_unavailable(path: &Path) -> Error {
    Error::format(
        path,
        "this shockdic was built without the hdf5 feature; rebuild with `--features hdf5` \
         (system HDF5 library, Debian: libhdf5-dev) or write .npy",
    )
}

/// A float column of the `.h5` file: name, value, unit, description.
#[cfg(feature = "hdf5")]
type FloatColumn = (
    &'static str,
    fn(&FieldPoint) -> f64,
    &'static str,
    &'static str,
);

/// The NPY 1.0 header of a `(rows, cols)` array of [`NPY_FIELDS`] records: magic, version,
/// header length, the dict padded with spaces and ended by `\n` so that the data start at a
/// multiple of 64 bytes.
fn npy_header(rows: usize, cols: usize) -> Vec<u8> {
    let descr: Vec<String> = NPY_FIELDS
        .iter()
        .map(|(name, ty)| format!("('{name}', '{ty}')"))
        .collect();
    let mut dict = format!(
        "{{'descr': [{}], 'fortran_order': False, 'shape': ({rows}, {cols}), }}",
        descr.join(", ")
    );
    // magic (6) + version (2) + length (2) + dict + '\n'
    let unpadded = 10 + dict.len() + 1;
    dict.extend(std::iter::repeat_n(
        ' ',
        unpadded.next_multiple_of(64) - unpadded,
    ));
    dict.push('\n');
    let mut out = Vec::with_capacity(10 + dict.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    // The dict is a few hundred bytes: far below format 1.0's 65535 limit.
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out
}

/// One point as an `.npy` record (field order of [`NPY_FIELDS`]).
fn npy_record(p: &FieldPoint, rec: &mut [u8; NPY_RECORD_BYTES]) {
    let mut at = 0;
    let mut put = |bytes: &[u8]| {
        rec[at..at + bytes.len()].copy_from_slice(bytes);
        at += bytes.len();
    };
    for v in [p.x, p.y, p.u, p.v, p.cc] {
        put(&v.to_le_bytes());
    }
    put(&[p.status.code()]);
    for v in [
        p.sigma_u_px,
        p.sigma_v_px,
        p.du_dx,
        p.du_dy,
        p.dv_dx,
        p.dv_dy,
    ] {
        put(&v.to_le_bytes());
    }
    put(&p.iterations.to_le_bytes());
}

/// Formats CSV rows into one reused line buffer.
#[derive(Default)]
struct Cells {
    line: Vec<u8>,
    ryu: ryu::Buffer,
    itoa: itoa::Buffer,
}

impl Cells {
    /// Replace the line with point `p`'s row (ending in `\n`).
    fn row(&mut self, p: &FieldPoint) {
        self.line.clear();
        // The six pixel columns repeated under unit-suffixed names are copied, not formatted
        // twice: remember where each cell is.
        let x = self.cell(p.x);
        let y = self.cell(p.y);
        let u = self.cell(p.u);
        let v = self.cell(p.v);
        self.cell(p.cc);
        self.line.extend_from_slice(p.status.as_str().as_bytes());
        self.line.push(b',');
        let su = self.cell(p.sigma_u_px);
        let sv = self.cell(p.sigma_v_px);
        for g in [p.du_dx, p.du_dy, p.dv_dx, p.dv_dy] {
            self.cell(g);
        }
        self.line
            .extend_from_slice(self.itoa.format(p.iterations).as_bytes());
        for span in [x, y, u, v, su, sv] {
            self.line.push(b',');
            self.line.extend_from_within(span);
        }
        self.line.push(b'\n');
    }

    /// Append `v` and a comma; the span of `v`'s text.
    fn cell(&mut self, v: f64) -> std::ops::Range<usize> {
        let start = self.line.len();
        self.push_f64(v);
        let end = self.line.len();
        self.line.push(b',');
        start..end
    }

    /// Append `v` exactly as `format!("{v}")` prints it.
    fn push_f64(&mut self, v: f64) {
        push_display_f64(&mut self.line, &mut self.ryu, &mut self.itoa, v);
    }
}

/// Append `v` as Rust's `Display` for `f64` prints it: the shortest digits that round-trip,
/// in positional notation (no exponent), without a fraction for an integer, `NaN`, `inf`,
/// `-inf`, `-0` for −0.
///
/// Ryū and Rust's Grisu/Dragon find the same shortest digits except for a value exactly
/// halfway between two shortest strings (Ryū takes the even one, `Display` the upper).
/// That needs an exact decimal expansion of at most 18 significant digits (one more than the
/// at most 17 of a shortest string): a short binary mantissa (0.5, 2^23 + 2^-10) or a large
/// integer. Those values, which computed quantities practically never are, go to `Display`
/// itself; integers below 9·10^15 (pixel coordinates) are exact as `i64`.
fn push_display_f64(out: &mut Vec<u8>, ryu: &mut ryu::Buffer, itoa: &mut itoa::Buffer, v: f64) {
    if !v.is_finite() {
        out.extend_from_slice(match (v.is_nan(), v > 0.0) {
            (true, _) => b"NaN",
            (false, true) => b"inf",
            (false, false) => b"-inf",
        });
        return;
    }
    let bits = v.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let fraction = bits & ((1 << 52) - 1);
    let (m, q) = if biased == 0 {
        (fraction, -1074)
    } else {
        (fraction | (1 << 52), biased - 1075)
    };
    if m == 0 {
        out.extend_from_slice(if v.is_sign_negative() { b"-0" } else { b"0" });
        return;
    }
    // |v| = m · 2^q exactly, m odd.
    let t = m.trailing_zeros();
    let (m, q) = (m >> t, q + t as i32);
    if q >= 0 {
        if v.abs() < 9.0e15 {
            out.extend_from_slice(itoa.format(v as i64).as_bytes());
        } else {
            // Writing into a Vec cannot fail.
            let _ = write!(out, "{v}");
        }
        return;
    }
    // m · 2^-k = m · 5^k / 10^k: the significant digits are those of m · 5^k.
    let k = q.unsigned_abs();
    if k <= 26 && u128::from(m) * 5u128.pow(k) < 10u128.pow(18) {
        let _ = write!(out, "{v}");
        return;
    }
    let s = ryu.format_finite(v).as_bytes();
    // Ryū writes 1e-5 > |v| (and 10^16 ≤ |v|, integers, not here) as `-d.ddde-7` or `de-7`;
    // the exponent is in the last five bytes.
    let tail = s.len().saturating_sub(5);
    let Some(e) = s[tail..].iter().position(|&b| b == b'e').map(|i| tail + i) else {
        out.extend_from_slice(s);
        return;
    };
    // One digit before the point.
    let (mantissa, exponent) = (&s[..e], &s[e + 1..]);
    let (negative, mantissa) = match mantissa.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, mantissa),
    };
    let mut digits = [0u8; 24];
    let mut n = 0;
    for &b in mantissa.iter().filter(|b| b.is_ascii_digit()) {
        digits[n] = b;
        n += 1;
    }
    let (exp_negative, exp_digits) = match exponent.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, exponent),
    };
    let magnitude = exp_digits
        .iter()
        .fold(0i32, |a, &b| a * 10 + i32::from(b - b'0'));
    // Digits before the decimal point (≤ 0: zeros after it before the digits).
    let point = 1 + if exp_negative { -magnitude } else { magnitude };
    if negative {
        out.push(b'-');
    }
    let digits = &digits[..n];
    if point <= 0 {
        out.extend_from_slice(b"0.");
        out.extend(std::iter::repeat_n(b'0', point.unsigned_abs() as usize));
        out.extend_from_slice(digits);
    } else if point as usize >= n {
        out.extend_from_slice(digits);
        out.extend(std::iter::repeat_n(b'0', point as usize - n));
    } else {
        let (int, frac) = digits.split_at(point as usize);
        out.extend_from_slice(int);
        out.push(b'.');
        out.extend_from_slice(frac);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn display(v: f64) -> String {
        let mut out = Vec::new();
        push_display_f64(
            &mut out,
            &mut ryu::Buffer::new(),
            &mut itoa::Buffer::new(),
            v,
        );
        String::from_utf8(out).expect("ascii")
    }

    #[test]
    fn floats_print_as_display_prints_them() {
        let edge = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            10.0,
            0.1,
            0.3,
            1e-5,
            1.5e-5,
            -1.25e-7,
            9.999e-5,
            1e-4,
            123456.789,
            1e15,
            9.0e15,
            1e16,
            1.2345e16,
            1e17,
            1e21,
            1e22,
            -3.4e38,
            1.7976931348623157e308,
            5e-324,
            2.2250738585072014e-308,
            f64::NAN,
            -f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.30000000000000004,
            4503599627370497.0,
            9007199254740993.0,
            // Halfway between two shortest strings.
            958_084_520_896_787.0 + 0.25,
            1_535_273_383_543_064.0 + 0.25,
            8_388_608.0 + 2f64.powi(-10),
        ];
        for v in edge {
            assert_eq!(display(v), format!("{v}"), "{v:e}");
        }
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(18);
        for _ in 0..100_000 {
            // Any bit pattern, and values of every decade a field holds.
            let bits = f64::from_bits(rng.random::<u64>());
            let scaled = rng.random::<f64>() * 10f64.powi(rng.random_range(-12..18));
            // A short mantissa: ties between shortest strings are possible.
            let bits_used = rng.random_range(1..54);
            let shift = rng.random_range(0..40);
            let short = rng.random_range(1u64..1 << bits_used) as f64 * 2f64.powi(-shift);
            for v in [bits, scaled, -scaled, scaled.round(), short] {
                assert_eq!(display(v), format!("{v}"), "{v:e}");
            }
        }
    }

    #[test]
    fn npy_header_is_64_byte_aligned_and_newline_terminated() {
        for (r, c) in [(0, 0), (1, 1), (50, 60), (123_456, 7_890)] {
            let h = npy_header(r, c);
            assert_eq!(h.len() % 64, 0);
            assert_eq!(h.last(), Some(&b'\n'));
            assert_eq!(usize::from(u16::from_le_bytes([h[8], h[9]])), h.len() - 10);
        }
    }
}
