//! MATLAB export: a Level 5 MAT-file (uncompressed), written by the crate itself.
//!
//! Format: *MATLAB 7 MAT-File Format* (The MathWorks, 2019), chapter 1 "Level 5 MAT-File
//! Format": a 128-byte header (116 bytes of text, 8 bytes of subsystem offset, version
//! `0x0100`, endian indicator `IM` for little-endian), then one `miMATRIX` data element per
//! variable. Each element is a tag (type, byte count) and its data padded to 8 bytes; a
//! matrix holds the array flags (class), the dimensions (`miINT32`), the name (`miINT8`) and
//! the real part.
//!
//! # What a results bundle becomes
//!
//! [`MatBundleWriter`] implements [`ResultsWriter`]: every dataset is one variable of the
//! same name (characters other than `A–Z a–z 0–9 _` become `_`, a name not starting with a
//! letter gets an `x` in front), streamed to the file as it is written.
//!
//! | bundle dtype | MATLAB class | data type |
//! |---|---|---|
//! | `float64` | `double` (`mxDOUBLE_CLASS`) | `miDOUBLE` |
//! | `float32` | `single` (`mxSINGLE_CLASS`) | `miSINGLE` |
//! | `int32` | `int32` (`mxINT32_CLASS`) | `miINT32` |
//! | `uint8` | `uint8` (`mxUINT8_CLASS`) | `miUINT8` |
//!
//! **Shapes.** MATLAB stores arrays column-major. The dimensions are written in the bundle's
//! (NumPy's) order and the data in column-major order of those dimensions, so MATLAB's
//! `size(Vz)` is `[nt ny nx]`, the shape NumPy gives `Vz.npy`, and `Vz(k, i, j)` is
//! NumPy's `Vz[k-1, i-1, j-1]` (1-based in MATLAB). A 1-D dataset of n values becomes an
//! n×1 column; a scalar a 1×1.
//!
//! **Units and descriptions** are in one struct variable `shockdic` written by
//! [`finish`](ResultsWriter::finish):
//!
//! ```text
//! shockdic.format        'shockdic-results-bundle'        (char)
//! shockdic.version       1                                (double)
//! shockdic.units         struct: one char field per variable, e.g. shockdic.units.Vz = 'm/s'
//! shockdic.descriptions  struct: one char field per variable
//! shockdic.attributes    struct: the bundle attributes (double, or char for text;
//!                        flags as double 0/1)
//! ```
//! Strings are `char` arrays of 1×n UTF-16 code units (`miUINT16`). In MATLAB:
//! `S = load('fields.mat'); size(S.Vz), S.shockdic.units.Vz`; in Python
//! `scipy.io.loadmat('fields.mat')`. The file is written to a temporary name and renamed
//! into place by `finish`: a `fields.mat` is always complete. One variable may hold at most
//! 4 GiB (the format's 32-bit byte counts); larger arrays are refused with an error.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use ndarray::ArrayViewD;

use super::bundle::{AttrValue, BundleFormat, DataView, ResultsWriter};
use super::safe::PendingFile;
use crate::error::{Error, Result};

const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_UINT16: u32 = 4;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_SINGLE: u32 = 7;
const MI_DOUBLE: u32 = 9;
const MI_MATRIX: u32 = 14;

const MX_STRUCT: u32 = 2;
const MX_CHAR: u32 = 4;
const MX_DOUBLE: u32 = 6;
const MX_SINGLE: u32 = 7;
const MX_UINT8: u32 = 9;
const MX_INT32: u32 = 12;

/// The longest MATLAB variable or field name.
const MAX_NAME: usize = 63;

fn pad8(n: usize) -> usize {
    n.div_ceil(8) * 8
}

/// One data element: tag and data padded to 8 bytes.
fn element(out: &mut Vec<u8>, ty: u32, data: &[u8]) {
    out.extend_from_slice(&ty.to_le_bytes());
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
    out.resize(out.len() + pad8(data.len()) - data.len(), 0);
}

/// The sub-elements of a matrix before its data: array flags, dimensions, name.
fn matrix_head(class: u32, dims: &[usize], name: &str) -> Vec<u8> {
    let mut b = Vec::new();
    let mut flags = Vec::with_capacity(8);
    flags.extend_from_slice(&class.to_le_bytes());
    flags.extend_from_slice(&0u32.to_le_bytes());
    element(&mut b, MI_UINT32, &flags);
    let d: Vec<u8> = dims
        .iter()
        .flat_map(|&n| (n as i32).to_le_bytes())
        .collect();
    element(&mut b, MI_INT32, &d);
    element(&mut b, MI_INT8, name.as_bytes());
    b
}

/// A whole `miMATRIX` element from its body.
fn matrix(body: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(body.len() + 8);
    out.extend_from_slice(&MI_MATRIX.to_le_bytes());
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(body);
    out
}

/// MATLAB's dimensions of an array of `shape` (at least two).
fn mat_dims(shape: &[usize]) -> Vec<usize> {
    match shape.len() {
        0 => vec![1, 1],
        1 => vec![shape[0], 1],
        _ => shape.to_vec(),
    }
}

/// Column-major bytes of a numeric view: iterating the axes-reversed view in its logical
/// order visits the first axis fastest.
fn column_major<A: Copy, const N: usize>(
    a: &ArrayViewD<'_, A>,
    bytes: impl Fn(A) -> [u8; N],
) -> Vec<u8> {
    let rev = a.clone().reversed_axes();
    let mut out = Vec::with_capacity(a.len() * N);
    for &v in rev.iter() {
        out.extend_from_slice(&bytes(v));
    }
    out
}

fn numeric(name: &str, data: &DataView<'_>) -> Vec<u8> {
    let (class, ty, bytes) = match data {
        DataView::F64(a) => (MX_DOUBLE, MI_DOUBLE, column_major(a, f64::to_le_bytes)),
        DataView::F32(a) => (MX_SINGLE, MI_SINGLE, column_major(a, f32::to_le_bytes)),
        DataView::I32(a) => (MX_INT32, MI_INT32, column_major(a, i32::to_le_bytes)),
        DataView::U8(a) => (MX_UINT8, MI_UINT8, column_major(a, u8::to_le_bytes)),
    };
    let mut body = matrix_head(class, &mat_dims(&data.shape()), name);
    element(&mut body, ty, &bytes);
    matrix(&body)
}

fn char_array(name: &str, text: &str) -> Vec<u8> {
    let units: Vec<u16> = text.encode_utf16().collect();
    let mut body = matrix_head(MX_CHAR, &[1, units.len()], name);
    let bytes: Vec<u8> = units.iter().flat_map(|u| u.to_le_bytes()).collect();
    element(&mut body, MI_UINT16, &bytes);
    matrix(&body)
}

fn scalar(name: &str, v: f64) -> Vec<u8> {
    let mut body = matrix_head(MX_DOUBLE, &[1, 1], name);
    element(&mut body, MI_DOUBLE, &v.to_le_bytes());
    matrix(&body)
}

/// A 1×1 struct whose fields are already-encoded matrices (each written with an empty name).
fn structure(name: &str, fields: &[(String, Vec<u8>)]) -> Vec<u8> {
    let mut body = matrix_head(MX_STRUCT, &[1, 1], name);
    let len = fields.iter().map(|(n, _)| n.len()).max().unwrap_or(0) + 1;
    element(&mut body, MI_INT32, &(len as i32).to_le_bytes());
    let mut names = vec![0u8; len * fields.len()];
    for (i, (n, _)) in fields.iter().enumerate() {
        names[i * len..i * len + n.len()].copy_from_slice(n.as_bytes());
    }
    element(&mut body, MI_INT8, &names);
    for (_, m) in fields {
        body.extend_from_slice(m);
    }
    matrix(&body)
}

/// A MATLAB-valid name for a dataset or attribute name.
pub fn matlab_name(name: &str) -> String {
    let mut s: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if !s.starts_with(|c: char| c.is_ascii_alphabetic()) {
        s.insert(0, 'x');
    }
    s.truncate(MAX_NAME);
    s
}

/// The MAT-file back end (see the module docs for the layout).
#[derive(Debug)]
pub struct MatBundleWriter {
    path: PathBuf,
    /// The open temporary file and its guard (the file is closed before the guard removes
    /// it); `None` after `finish`.
    file: Option<(BufWriter<File>, PendingFile)>,
    names: Vec<String>,
    units: Vec<(String, String)>,
    descriptions: Vec<(String, String)>,
    attributes: BTreeMap<String, AttrValue>,
}

impl MatBundleWriter {
    /// Start `path` (e.g. `OUT/fields.mat`); the parent folder is created if missing.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let pending = PendingFile::new(&path);
        let tmp = pending.tmp();
        let file = File::create(tmp).map_err(|e| Error::io(tmp, e))?;
        let mut w = BufWriter::new(file);
        let mut header = format!(
            "MATLAB 5.0 MAT-file, Platform: {}, Created by: shockdic {}",
            std::env::consts::OS,
            env!("CARGO_PKG_VERSION")
        )
        .into_bytes();
        header.resize(116, b' ');
        header.extend_from_slice(&[0u8; 8]);
        header.extend_from_slice(&0x0100u16.to_le_bytes());
        header.extend_from_slice(b"IM");
        w.write_all(&header).map_err(|e| Error::io(tmp, e))?;
        Ok(MatBundleWriter {
            path,
            file: Some((w, pending)),
            names: Vec::new(),
            units: Vec::new(),
            descriptions: Vec::new(),
            attributes: BTreeMap::new(),
        })
    }

    fn write(&mut self, bytes: &[u8]) -> Result<()> {
        let (w, pending) = self.file.as_mut().ok_or_else(|| {
            Error::format(
                &self.path,
                "MAT-file already finished; nothing more can be written",
            )
        })?;
        w.write_all(bytes).map_err(|e| Error::io(pending.tmp(), e))
    }
}

impl ResultsWriter for MatBundleWriter {
    fn write_dataset(
        &mut self,
        name: &str,
        data: DataView<'_>,
        unit: &str,
        description: &str,
    ) -> Result<()> {
        let mname = matlab_name(name);
        if self.names.iter().any(|n| n.eq_ignore_ascii_case(&mname)) {
            return Err(Error::format(
                &self.path,
                format!("dataset `{name}` is MATLAB variable `{mname}`, which is written twice"),
            ));
        }
        let elem = match data {
            DataView::F64(_) => 8,
            DataView::F32(_) | DataView::I32(_) => 4,
            DataView::U8(_) => 1,
        };
        let n: usize = data.shape().iter().product();
        if n.saturating_mul(elem) > u32::MAX as usize - 1024 {
            return Err(Error::format(
                &self.path,
                format!(
                    "dataset `{name}` ({n} values) is larger than a MAT v5 variable can hold \
                     (4 GiB); use --format npy or h5"
                ),
            ));
        }
        let bytes = numeric(&mname, &data);
        self.write(&bytes)?;
        self.names.push(mname.clone());
        self.units.push((mname.clone(), unit.to_owned()));
        self.descriptions.push((mname, description.to_owned()));
        Ok(())
    }

    fn set_attribute(&mut self, name: &str, value: AttrValue) -> Result<()> {
        if self.file.is_none() {
            return Err(Error::format(
                &self.path,
                "MAT-file already finished; nothing more can be written",
            ));
        }
        self.attributes.insert(name.to_owned(), value);
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        let text = |v: &[(String, String)]| -> Vec<(String, Vec<u8>)> {
            v.iter()
                .map(|(n, s)| (n.clone(), char_array("", s)))
                .collect()
        };
        let attrs: Vec<(String, Vec<u8>)> = self
            .attributes
            .iter()
            .map(|(n, v)| {
                let m = match v {
                    AttrValue::Bool(b) => scalar("", f64::from(u8::from(*b))),
                    AttrValue::Int(i) => scalar("", *i as f64),
                    AttrValue::Float(f) => scalar("", *f),
                    AttrValue::Text(s) => char_array("", s),
                };
                (matlab_name(n), m)
            })
            .collect();
        let meta = structure(
            "shockdic",
            &[
                (
                    "format".to_owned(),
                    char_array("", super::bundle::MANIFEST_FORMAT),
                ),
                (
                    "version".to_owned(),
                    scalar("", f64::from(super::bundle::BUNDLE_VERSION)),
                ),
                ("units".to_owned(), structure("", &text(&self.units))),
                (
                    "descriptions".to_owned(),
                    structure("", &text(&self.descriptions)),
                ),
                ("attributes".to_owned(), structure("", &attrs)),
            ],
        );
        self.write(&meta)?;
        let (mut w, pending) = self
            .file
            .take()
            .ok_or_else(|| Error::format(&self.path, "MAT-file already finished"))?;
        w.flush().map_err(|e| Error::io(pending.tmp(), e))?;
        drop(w);
        pending.commit()
    }

    fn path(&self) -> &Path {
        &self.path
    }

    fn format(&self) -> BundleFormat {
        BundleFormat::Mat
    }
}
