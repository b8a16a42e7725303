//! Results bundles: named arrays with units, written through one API to one of two back ends.
//!
//! A stage that produces fields (displacements, velocities, status codes, …) writes them
//! through a [`ResultsWriter`]: each *dataset* is an n-dimensional array (`f64`, `f32`, `i32`
//! or `u8`) with a unit string and a one-line description; the bundle also carries scalar or
//! string *attributes* (experiment name, thickness, software version, …). Both back ends hold
//! the same dataset names, dtypes, shapes, units and attributes, and [`open_bundle`] reads
//! either one back.
//!
//! # Back end 1: a folder of `.npy` files (always available)
//!
//! ```text
//! results/                       the bundle path (created if missing)
//!   manifest.json                written by finish(); lists everything below
//!   displacement_z_m.npy         one NumPy .npy file per dataset, named <name>.npy
//!   status.npy
//! ```
//! Each array is a NumPy `.npy` file (format 1.0/2.0, little-endian, C order), readable with
//! `numpy.load`. `manifest.json` is:
//! ```json
//! {
//!   "format": "shockdic-results-bundle",
//!   "version": 1,
//!   "attributes": { "experiment": "shot 3", "thickness_m": 0.0032 },
//!   "datasets": [
//!     { "name": "displacement_z_m", "file": "displacement_z_m.npy", "dtype": "float64",
//!       "shape": [128, 40, 60], "unit": "m", "description": "out-of-plane displacement" }
//!   ]
//! }
//! ```
//! `dtype` is one of `float64`, `float32`, `int32`, `uint8` (NumPy's names); `shape` is the
//! array shape, row-major; datasets are listed in the order they were written. Attribute
//! values are JSON numbers, strings or booleans. Each array is written to a hidden temporary
//! file in the folder (`.NAME.npy.PID-N.tmp`); [`finish`](ResultsWriter::finish) removes an
//! earlier `manifest.json`, renames the arrays into place and writes the new manifest last
//! (atomically, through a temporary file): a folder without `manifest.json` is an unfinished
//! bundle. A writer dropped before `finish` (an error, an early return) removes its
//! temporaries and leaves an earlier bundle in the folder as it was. Files of an earlier
//! bundle in the same folder that the new manifest does not list are left alone but are not
//! part of the bundle.
//!
//! # Back end 2: one HDF5 file (cargo feature `hdf5`)
//!
//! ```text
//! results.h5
//!   /displacement_z_m            dataset, attributes: units = "m", description = "…"
//!   /status                      dataset, attributes: units = "",  description = "…"
//!   attributes of / :            the bundle attributes, plus shockdic_bundle_version = 1
//! ```
//! Datasets sit in the root group under the same names, with the same dtypes (IEEE
//! little-endian floats, little-endian integers) and shapes; `units` and `description` are
//! variable-length UTF-8 string attributes of each dataset (h5py gives them as `str`). It
//! needs the system HDF5 library (Debian: `libhdf5-dev`) and `--features hdf5`; without the
//! feature, asking for [`BundleFormat::H5`] is a clear [`Error::Invalid`]. The file is
//! written under a hidden temporary name in the destination folder and renamed onto the final
//! name by `finish`; a writer dropped before `finish`, or one whose HDF5 write failed, removes
//! the temporary, so a `.h5` under the final name is always complete.
//!
//! # Names and units
//!
//! Dataset and attribute names are 1 … 128 characters of `A–Z a–z 0–9 _ . -`, starting with a
//! letter, digit or `_`; unique (also ignoring case, so that the `.npy` files cannot collide
//! on a case-insensitive file system). Units are SI symbols as in the crate conventions:
//! `m`, `s`, `m/s`, `Pa`, `kg/m^3`, `1/s`, `px` for image-space quantities, `1` for a
//! dimensionless ratio (strain), and the empty string for values without a unit (indices,
//! status codes — say in the description what the codes mean). Float attributes must be
//! finite (JSON cannot hold NaN or ∞).

use std::collections::{BTreeMap, HashSet};
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use ndarray::{ArrayBase, ArrayD, ArrayViewD, Data, Dimension};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::io::safe::{fill_pending, PendingFile};

/// The `format` value of `manifest.json`.
pub const MANIFEST_FORMAT: &str = "shockdic-results-bundle";
/// The bundle layout version, in `manifest.json` and as the `.h5` root attribute
/// [`H5_VERSION_ATTR`].
pub const BUNDLE_VERSION: u32 = 1;
/// Name of the manifest file inside an `.npy` bundle folder.
pub const MANIFEST_FILE: &str = "manifest.json";
/// Root attribute of an `.h5` bundle holding [`BUNDLE_VERSION`] (a reserved attribute name).
pub const H5_VERSION_ATTR: &str = "shockdic_bundle_version";

/// Which back end writes a results bundle; a configuration choice (`"npy"` or `"h5"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BundleFormat {
    /// A folder of `.npy` files plus `manifest.json` (always available).
    #[default]
    Npy,
    /// One `.h5` file (needs the cargo feature `hdf5`).
    H5,
    /// The `.npy` folder plus a MATLAB v5 MAT-file of the same datasets beside it
    /// (`fields/` and `fields.mat`); shockdic reads the folder back, MATLAB the file.
    Mat,
}

impl BundleFormat {
    /// Whether this build can write and read the format.
    pub fn is_available(self) -> bool {
        match self {
            BundleFormat::Npy | BundleFormat::Mat => true,
            BundleFormat::H5 => cfg!(feature = "hdf5"),
        }
    }

    /// A clear error when the format is not compiled in.
    pub fn ensure_available(self) -> Result<()> {
        if self.is_available() {
            Ok(())
        } else {
            Err(h5_unavailable())
        }
    }

    /// The format a path asks for: `.h5` / `.hdf5` / `.he5` → [`BundleFormat::H5`], anything
    /// else (a folder) → [`BundleFormat::Npy`].
    pub fn for_path(path: impl AsRef<Path>) -> Self {
        let ext = path
            .as_ref()
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            Some("h5" | "hdf5" | "he5") => BundleFormat::H5,
            _ => BundleFormat::Npy,
        }
    }
}

impl fmt::Display for BundleFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            BundleFormat::Npy => "npy",
            BundleFormat::H5 => "h5",
            BundleFormat::Mat => "mat",
        })
    }
}

impl FromStr for BundleFormat {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "npy" => Ok(BundleFormat::Npy),
            "h5" | "hdf5" => Ok(BundleFormat::H5),
            "mat" => Ok(BundleFormat::Mat),
            other => Err(Error::invalid(
                "results bundle format",
                format!("`{other}`; expected `npy`, `h5` or `mat`"),
            )),
        }
    }
}

fn h5_unavailable() -> Error {
    Error::invalid(
        "results bundle format",
        "`h5` needs shockdic built with `--features hdf5` (system HDF5 library, Debian: \
         libhdf5-dev); rebuild with the feature or use the `npy` format",
    )
}

/// Element type of a dataset; the names are NumPy's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Dtype {
    /// 64-bit float.
    Float64,
    /// 32-bit float.
    Float32,
    /// 32-bit signed integer.
    Int32,
    /// 8-bit unsigned integer (status codes).
    Uint8,
}

impl fmt::Display for Dtype {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Dtype::Float64 => "float64",
            Dtype::Float32 => "float32",
            Dtype::Int32 => "int32",
            Dtype::Uint8 => "uint8",
        })
    }
}

/// A borrowed n-dimensional array of one of the bundle's element types, as handed to
/// [`ResultsWriter::write_dataset`]. Build it with `(&array).into()` or [`DataView::of`]
/// from any ndarray array or view, or from a slice (1-D).
#[derive(Debug, Clone)]
pub enum DataView<'a> {
    /// `f64` values.
    F64(ArrayViewD<'a, f64>),
    /// `f32` values.
    F32(ArrayViewD<'a, f32>),
    /// `i32` values.
    I32(ArrayViewD<'a, i32>),
    /// `u8` values.
    U8(ArrayViewD<'a, u8>),
}

impl<'a> DataView<'a> {
    /// A view of any array or array view of a bundle element type.
    pub fn of<A, S, D>(array: &'a ArrayBase<S, D>) -> Self
    where
        A: BundleElement,
        S: Data<Elem = A>,
        D: Dimension,
    {
        A::wrap(array.view().into_dyn())
    }

    /// The element type.
    pub fn dtype(&self) -> Dtype {
        match self {
            DataView::F64(_) => Dtype::Float64,
            DataView::F32(_) => Dtype::Float32,
            DataView::I32(_) => Dtype::Int32,
            DataView::U8(_) => Dtype::Uint8,
        }
    }

    /// The shape.
    pub fn shape(&self) -> Vec<usize> {
        match self {
            DataView::F64(a) => a.shape().to_vec(),
            DataView::F32(a) => a.shape().to_vec(),
            DataView::I32(a) => a.shape().to_vec(),
            DataView::U8(a) => a.shape().to_vec(),
        }
    }
}

impl<'a, A, S, D> From<&'a ArrayBase<S, D>> for DataView<'a>
where
    A: BundleElement,
    S: Data<Elem = A>,
    D: Dimension,
{
    fn from(array: &'a ArrayBase<S, D>) -> Self {
        DataView::of(array)
    }
}

impl<'a, A: BundleElement> From<&'a [A]> for DataView<'a> {
    fn from(slice: &'a [A]) -> Self {
        A::wrap(ndarray::aview1(slice).into_dyn())
    }
}

/// Element types a bundle can hold: `f64`, `f32`, `i32`, `u8`.
pub trait BundleElement: Copy + 'static {
    /// Wrap a view in the matching [`DataView`] variant.
    fn wrap(view: ArrayViewD<'_, Self>) -> DataView<'_>;
}

impl BundleElement for f64 {
    fn wrap(view: ArrayViewD<'_, Self>) -> DataView<'_> {
        DataView::F64(view)
    }
}
impl BundleElement for f32 {
    fn wrap(view: ArrayViewD<'_, Self>) -> DataView<'_> {
        DataView::F32(view)
    }
}
impl BundleElement for i32 {
    fn wrap(view: ArrayViewD<'_, Self>) -> DataView<'_> {
        DataView::I32(view)
    }
}
impl BundleElement for u8 {
    fn wrap(view: ArrayViewD<'_, Self>) -> DataView<'_> {
        DataView::U8(view)
    }
}

/// An owned array read back from a bundle.
#[derive(Debug, Clone, PartialEq)]
pub enum ArrayData {
    /// `f64` values.
    F64(ArrayD<f64>),
    /// `f32` values.
    F32(ArrayD<f32>),
    /// `i32` values.
    I32(ArrayD<i32>),
    /// `u8` values.
    U8(ArrayD<u8>),
}

impl ArrayData {
    /// The element type.
    pub fn dtype(&self) -> Dtype {
        match self {
            ArrayData::F64(_) => Dtype::Float64,
            ArrayData::F32(_) => Dtype::Float32,
            ArrayData::I32(_) => Dtype::Int32,
            ArrayData::U8(_) => Dtype::Uint8,
        }
    }

    /// The shape.
    pub fn shape(&self) -> &[usize] {
        match self {
            ArrayData::F64(a) => a.shape(),
            ArrayData::F32(a) => a.shape(),
            ArrayData::I32(a) => a.shape(),
            ArrayData::U8(a) => a.shape(),
        }
    }

    /// The values as `f64` (exact for every element type).
    pub fn to_f64(&self) -> ArrayD<f64> {
        match self {
            ArrayData::F64(a) => a.clone(),
            ArrayData::F32(a) => a.mapv(f64::from),
            ArrayData::I32(a) => a.mapv(f64::from),
            ArrayData::U8(a) => a.mapv(f64::from),
        }
    }
}

/// A bundle attribute: a number, a string or a flag.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum AttrValue {
    /// A flag.
    Bool(bool),
    /// An integer.
    Int(i64),
    /// A finite float.
    Float(f64),
    /// A string.
    Text(String),
}

impl From<f64> for AttrValue {
    fn from(v: f64) -> Self {
        AttrValue::Float(v)
    }
}
impl From<i64> for AttrValue {
    fn from(v: i64) -> Self {
        AttrValue::Int(v)
    }
}
impl From<bool> for AttrValue {
    fn from(v: bool) -> Self {
        AttrValue::Bool(v)
    }
}
impl From<&str> for AttrValue {
    fn from(v: &str) -> Self {
        AttrValue::Text(v.to_string())
    }
}
impl From<String> for AttrValue {
    fn from(v: String) -> Self {
        AttrValue::Text(v)
    }
}

/// What a bundle records about one dataset (one `datasets` entry of `manifest.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetInfo {
    /// Dataset name.
    pub name: String,
    /// File name inside the bundle folder (`<name>.npy`); the dataset name again for `.h5`.
    pub file: String,
    /// Element type.
    pub dtype: Dtype,
    /// Shape, row-major.
    pub shape: Vec<usize>,
    /// Unit (see the module docs; empty for unitless codes).
    pub unit: String,
    /// One-line description.
    pub description: String,
}

#[derive(Debug, Serialize, Deserialize)]
struct Manifest {
    format: String,
    version: u32,
    attributes: BTreeMap<String, AttrValue>,
    datasets: Vec<DatasetInfo>,
}

/// Writes a results bundle: datasets with units and descriptions, attributes, then
/// [`finish`](Self::finish). Implemented by [`NpyBundleWriter`] and, with the feature
/// `hdf5`, `H5BundleWriter`; [`create_bundle`] picks one from a [`BundleFormat`].
pub trait ResultsWriter {
    /// Write one dataset now (arrays are not kept in memory). The name must be new.
    fn write_dataset(
        &mut self,
        name: &str,
        data: DataView<'_>,
        unit: &str,
        description: &str,
    ) -> Result<()>;

    /// Set (or replace) a bundle attribute.
    fn set_attribute(&mut self, name: &str, value: AttrValue) -> Result<()>;

    /// Complete the bundle: the back ends write to temporary files and move them into place
    /// here (the `.npy` back end writes `manifest.json` last). Writing after `finish` is an
    /// error; a writer dropped without `finish` removes its temporary files and leaves no
    /// (new) bundle.
    fn finish(&mut self) -> Result<()>;

    /// The bundle's path (folder or `.h5` file).
    fn path(&self) -> &Path;

    /// The back end.
    fn format(&self) -> BundleFormat;
}

/// Create a bundle writer of the chosen format at `path` (a folder for `Npy`, a file for `H5`).
pub fn create_bundle(
    path: impl AsRef<Path>,
    format: BundleFormat,
) -> Result<Box<dyn ResultsWriter>> {
    match format {
        BundleFormat::Npy => Ok(Box::new(NpyBundleWriter::create(path)?)),
        BundleFormat::Mat => {
            let path = path.as_ref();
            Ok(Box::new(NpyAndMatWriter {
                npy: NpyBundleWriter::create(path)?,
                mat: crate::io::mat::MatBundleWriter::create(path.with_extension("mat"))?,
            }))
        }
        #[cfg(feature = "hdf5")]
        BundleFormat::H5 => Ok(Box::new(H5BundleWriter::create(path)?)),
        #[cfg(not(feature = "hdf5"))]
        BundleFormat::H5 => Err(h5_unavailable()),
    }
}

/// Name rules shared by both back ends (see the module docs).
fn check_name(kind: &str, name: &str) -> Result<()> {
    let ok_char = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-');
    let first_ok = name
        .chars()
        .next()
        .is_some_and(|c| c.is_ascii_alphanumeric() || c == '_');
    if name.is_empty() || name.len() > 128 || !first_ok || !name.chars().all(ok_char) {
        return Err(Error::invalid(
            format!("{kind} name `{name}`"),
            "use 1 … 128 characters of A-Z a-z 0-9 _ . - starting with a letter, digit or _",
        ));
    }
    Ok(())
}

/// Bookkeeping shared by both writers: names seen, finished flag, attribute checks.
#[derive(Debug, Default)]
struct Ledger {
    names_lower: HashSet<String>,
    finished: bool,
}

impl Ledger {
    fn admit_dataset(&mut self, path: &Path, name: &str) -> Result<()> {
        self.check_open(path)?;
        check_name("dataset", name)?;
        if !self.names_lower.insert(name.to_ascii_lowercase()) {
            return Err(Error::format(
                path,
                format!("dataset `{name}` is written twice (names are compared ignoring case)"),
            ));
        }
        Ok(())
    }

    fn admit_attribute(&self, path: &Path, name: &str, value: &AttrValue) -> Result<()> {
        self.check_open(path)?;
        check_name("attribute", name)?;
        if name == H5_VERSION_ATTR {
            return Err(Error::invalid(
                format!("attribute name `{name}`"),
                "reserved for the bundle version",
            ));
        }
        if let AttrValue::Float(v) = value {
            if !v.is_finite() {
                return Err(Error::invalid(
                    format!("attribute `{name}`"),
                    format!("{v} is not finite; leave the attribute out instead"),
                ));
            }
        }
        Ok(())
    }

    fn check_open(&self, path: &Path) -> Result<()> {
        if self.finished {
            Err(Error::format(
                path,
                "bundle already finished; nothing more can be written",
            ))
        } else {
            Ok(())
        }
    }
}

/// The `.npy`-folder back end (see the module docs for the layout).
#[derive(Debug)]
pub struct NpyBundleWriter {
    dir: PathBuf,
    ledger: Ledger,
    datasets: Vec<DatasetInfo>,
    /// The arrays written so far, under temporary names until `finish`.
    pending: Vec<PendingFile>,
    attributes: BTreeMap<String, AttrValue>,
}

impl NpyBundleWriter {
    /// Create the folder (and parents) if missing; an existing file at `dir` is an error.
    pub fn create(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref().to_path_buf();
        if dir.exists() && !dir.is_dir() {
            return Err(Error::format(
                &dir,
                "exists and is not a folder; an npy results bundle is a folder",
            ));
        }
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        Ok(NpyBundleWriter {
            dir,
            ledger: Ledger::default(),
            datasets: Vec::new(),
            pending: Vec::new(),
            attributes: BTreeMap::new(),
        })
    }
}

/// Write one `.npy` file to a temporary beside `path`, renamed into place when the returned
/// guard is committed.
fn npy_write<A: ndarray_npy::WritableElement + Clone>(
    path: &Path,
    a: &ArrayViewD<'_, A>,
) -> Result<PendingFile> {
    use ndarray_npy::WriteNpyExt;
    let a = a.as_standard_layout();
    let pending = PendingFile::new(path);
    fill_pending(&pending, |w| {
        a.write_npy(w)
            .map_err(|e| std::io::Error::other(format!("cannot write .npy: {e}")))
    })?;
    Ok(pending)
}

impl ResultsWriter for NpyBundleWriter {
    fn write_dataset(
        &mut self,
        name: &str,
        data: DataView<'_>,
        unit: &str,
        description: &str,
    ) -> Result<()> {
        self.ledger.admit_dataset(&self.dir, name)?;
        let file = format!("{name}.npy");
        let path = self.dir.join(&file);
        let pending = match &data {
            DataView::F64(a) => npy_write(&path, a)?,
            DataView::F32(a) => npy_write(&path, a)?,
            DataView::I32(a) => npy_write(&path, a)?,
            DataView::U8(a) => npy_write(&path, a)?,
        };
        self.pending.push(pending);
        self.datasets.push(DatasetInfo {
            name: name.to_string(),
            file,
            dtype: data.dtype(),
            shape: data.shape(),
            unit: unit.to_string(),
            description: description.to_string(),
        });
        Ok(())
    }

    fn set_attribute(&mut self, name: &str, value: AttrValue) -> Result<()> {
        self.ledger.admit_attribute(&self.dir, name, &value)?;
        self.attributes.insert(name.to_string(), value);
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        self.ledger.check_open(&self.dir)?;
        let manifest = Manifest {
            format: MANIFEST_FORMAT.to_string(),
            version: BUNDLE_VERSION,
            attributes: self.attributes.clone(),
            datasets: self.datasets.clone(),
        };
        let text = serde_json::to_string_pretty(&manifest)
            .map_err(|e| Error::format(&self.dir, format!("cannot encode manifest: {e}")))?;
        let path = self.dir.join(MANIFEST_FILE);
        // The folder stops being the earlier bundle before any of its arrays is replaced.
        match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(Error::io(&path, e)),
            _ => {}
        }
        for pending in self.pending.drain(..) {
            pending.commit()?;
        }
        crate::io::safe::write_atomic(&path, text + "\n")?;
        self.ledger.finished = true;
        Ok(())
    }

    fn path(&self) -> &Path {
        &self.dir
    }

    fn format(&self) -> BundleFormat {
        BundleFormat::Npy
    }
}

/// [`BundleFormat::Mat`]: every call goes to the `.npy` folder and to the MAT-file beside it.
struct NpyAndMatWriter {
    npy: NpyBundleWriter,
    mat: crate::io::mat::MatBundleWriter,
}

impl ResultsWriter for NpyAndMatWriter {
    fn write_dataset(
        &mut self,
        name: &str,
        data: DataView<'_>,
        unit: &str,
        description: &str,
    ) -> Result<()> {
        self.npy
            .write_dataset(name, data.clone(), unit, description)?;
        self.mat.write_dataset(name, data, unit, description)
    }

    fn set_attribute(&mut self, name: &str, value: AttrValue) -> Result<()> {
        self.npy.set_attribute(name, value.clone())?;
        self.mat.set_attribute(name, value)
    }

    fn finish(&mut self) -> Result<()> {
        self.mat.finish()?;
        self.npy.finish()
    }

    fn path(&self) -> &Path {
        self.npy.path()
    }

    fn format(&self) -> BundleFormat {
        BundleFormat::Mat
    }
}

/// A results bundle opened for reading (either back end).
#[derive(Debug)]
pub struct Bundle {
    path: PathBuf,
    format: BundleFormat,
    datasets: Vec<DatasetInfo>,
    attributes: BTreeMap<String, AttrValue>,
    #[cfg(feature = "hdf5")]
    h5: Option<hdf5::File>,
}

/// Open a results bundle: a folder is read through its `manifest.json`, a file as `.h5`.
pub fn open_bundle(path: impl AsRef<Path>) -> Result<Bundle> {
    let path = path.as_ref();
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.is_dir() {
        open_npy(path)
    } else {
        #[cfg(feature = "hdf5")]
        {
            h5::open(path)
        }
        #[cfg(not(feature = "hdf5"))]
        {
            Err(h5_unavailable().in_file(path))
        }
    }
}

fn open_npy(dir: &Path) -> Result<Bundle> {
    let mpath = dir.join(MANIFEST_FILE);
    let text = std::fs::read_to_string(&mpath).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            Error::format(
                dir,
                format!("no {MANIFEST_FILE}: not a results bundle, or one never finished"),
            )
        } else {
            Error::io(&mpath, e)
        }
    })?;
    let m: Manifest = serde_json::from_str(&text)
        .map_err(|e| Error::format(&mpath, format!("invalid manifest: {e}")))?;
    if m.format != MANIFEST_FORMAT {
        return Err(Error::format(
            &mpath,
            format!("format is `{}`, expected `{MANIFEST_FORMAT}`", m.format),
        ));
    }
    if m.version > BUNDLE_VERSION {
        return Err(Error::format(
            &mpath,
            format!(
                "bundle version {} is newer than this shockdic reads ({BUNDLE_VERSION})",
                m.version
            ),
        ));
    }
    Ok(Bundle {
        path: dir.to_path_buf(),
        format: BundleFormat::Npy,
        datasets: m.datasets,
        attributes: m.attributes,
        #[cfg(feature = "hdf5")]
        h5: None,
    })
}

fn npy_read<A: ndarray_npy::ReadableElement>(path: &Path) -> Result<ArrayD<A>> {
    ndarray_npy::read_npy(path).map_err(|e| Error::format(path, format!("cannot read .npy: {e}")))
}

impl Bundle {
    /// The bundle's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Which back end wrote it.
    pub fn format(&self) -> BundleFormat {
        self.format
    }

    /// All datasets: in writing order for `.npy`, in name order for `.h5`.
    pub fn datasets(&self) -> &[DatasetInfo] {
        &self.datasets
    }

    /// The record of one dataset.
    pub fn info(&self, name: &str) -> Result<&DatasetInfo> {
        self.datasets
            .iter()
            .find(|d| d.name == name)
            .ok_or_else(|| {
                let names: Vec<&str> = self.datasets.iter().map(|d| d.name.as_str()).collect();
                Error::format(
                    &self.path,
                    format!("no dataset `{name}` (has: {})", names.join(", ")),
                )
            })
    }

    /// The unit of one dataset.
    pub fn unit(&self, name: &str) -> Result<&str> {
        Ok(&self.info(name)?.unit)
    }

    /// The bundle attributes.
    pub fn attributes(&self) -> &BTreeMap<String, AttrValue> {
        &self.attributes
    }

    /// One attribute, if present.
    pub fn attribute(&self, name: &str) -> Option<&AttrValue> {
        self.attributes.get(name)
    }

    /// Read one dataset, checking its dtype and shape against the record.
    pub fn read(&self, name: &str) -> Result<ArrayData> {
        let info = self.info(name)?;
        let data = match self.format {
            BundleFormat::Npy | BundleFormat::Mat => {
                let p = self.path.join(&info.file);
                match info.dtype {
                    Dtype::Float64 => ArrayData::F64(npy_read(&p)?),
                    Dtype::Float32 => ArrayData::F32(npy_read(&p)?),
                    Dtype::Int32 => ArrayData::I32(npy_read(&p)?),
                    Dtype::Uint8 => ArrayData::U8(npy_read(&p)?),
                }
            }
            BundleFormat::H5 => self.read_h5(info)?,
        };
        if data.shape() != info.shape.as_slice() {
            return Err(Error::format(
                &self.path,
                format!(
                    "dataset `{name}` has shape {:?} but the bundle records {:?}",
                    data.shape(),
                    info.shape
                ),
            ));
        }
        Ok(data)
    }

    /// Read one dataset as `f64` (exact for every stored element type).
    pub fn read_f64(&self, name: &str) -> Result<ArrayD<f64>> {
        Ok(self.read(name)?.to_f64())
    }

    #[cfg(feature = "hdf5")]
    fn read_h5(&self, info: &DatasetInfo) -> Result<ArrayData> {
        match &self.h5 {
            Some(file) => h5::read(file, &self.path, info),
            None => Err(Error::format(&self.path, "HDF5 file is not open")),
        }
    }

    #[cfg(not(feature = "hdf5"))]
    fn read_h5(&self, _info: &DatasetInfo) -> Result<ArrayData> {
        Err(h5_unavailable().in_file(&self.path))
    }
}

#[cfg(feature = "hdf5")]
pub use h5::H5BundleWriter;

#[cfg(feature = "hdf5")]
mod h5 {
    //! The HDF5 back end (hdf5-metno over the system libhdf5).

    use std::collections::BTreeMap;
    use std::path::{Path, PathBuf};
    use std::str::FromStr;

    use hdf5::types::{FloatSize, IntSize, TypeDescriptor, VarLenUnicode};
    use ndarray::ArrayViewD;

    use super::{
        ArrayData, AttrValue, Bundle, BundleFormat, DataView, DatasetInfo, Dtype, Ledger,
        ResultsWriter, BUNDLE_VERSION, H5_VERSION_ATTR,
    };
    use crate::error::{Error, Result};
    use crate::io::safe::PendingFile;

    fn h5err<'a>(path: &'a Path, what: &str) -> impl Fn(hdf5::Error) -> Error + 'a {
        let what = what.to_string();
        move |e| Error::format(path, format!("HDF5: {what}: {e}"))
    }

    fn text(path: &Path, s: &str) -> Result<VarLenUnicode> {
        VarLenUnicode::from_str(s)
            .map_err(|e| Error::format(path, format!("string `{s}` cannot be stored: {e}")))
    }

    /// A new scalar attribute `name` of `loc` (the caller removes an earlier one).
    fn scalar_attr<T: hdf5::H5Type>(
        loc: &hdf5::Location,
        path: &Path,
        name: &str,
        value: &T,
    ) -> Result<()> {
        let err = h5err(path, name);
        loc.new_attr::<T>()
            .shape(())
            .create(name)
            .map_err(&err)?
            .write_scalar(value)
            .map_err(&err)
    }

    fn str_attr(loc: &hdf5::Location, path: &Path, name: &str, value: &str) -> Result<()> {
        let v = text(path, value)?;
        let err = h5err(path, name);
        if loc.attr(name).is_ok() {
            loc.delete_attr(name).map_err(&err)?;
        }
        scalar_attr(loc, path, name, &v)
    }

    /// The `.h5` back end (see the module docs for the layout). The file is written under a
    /// temporary name beside `path` and renamed onto `path` by `finish`.
    pub struct H5BundleWriter {
        path: PathBuf,
        /// The open temporary file and its guard (declared in this order so that the file is
        /// closed before the guard removes it); `None` after `finish` or a failed write.
        open: Option<(hdf5::File, PendingFile)>,
        /// A write failed and the temporary was removed.
        failed: bool,
        ledger: Ledger,
    }

    impl std::fmt::Debug for H5BundleWriter {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.debug_struct("H5BundleWriter")
                .field("path", &self.path)
                .finish()
        }
    }

    impl H5BundleWriter {
        /// Start the `.h5` file: a temporary beside `path`; an earlier file at `path` stays
        /// until `finish` replaces it.
        pub fn create(path: impl AsRef<Path>) -> Result<Self> {
            let path = path.as_ref().to_path_buf();
            let pending = PendingFile::new(&path);
            let file =
                hdf5::File::create(pending.tmp()).map_err(h5err(&path, "cannot create file"))?;
            scalar_attr(&file, &path, H5_VERSION_ATTR, &i64::from(BUNDLE_VERSION))?;
            Ok(H5BundleWriter {
                path,
                open: Some((file, pending)),
                failed: false,
                ledger: Ledger::default(),
            })
        }

        fn file(&self) -> Result<&hdf5::File> {
            match &self.open {
                Some((file, _)) => Ok(file),
                None if self.failed => Err(Error::format(
                    &self.path,
                    "an earlier write failed and the unfinished file was removed; nothing \
                     more can be written",
                )),
                None => Err(Error::format(&self.path, "bundle already finished")),
            }
        }

        /// Run one write into the open file; when it fails, close and remove the temporary
        /// file (its content is no longer known to be a whole bundle).
        fn guarded<T>(&mut self, write: impl FnOnce(&hdf5::File, &Path) -> Result<T>) -> Result<T> {
            let result = write(self.file()?, &self.path);
            if result.is_err() {
                self.open = None;
                self.failed = true;
            }
            result
        }
    }

    fn write_ds<T: hdf5::H5Type + Clone>(
        file: &hdf5::File,
        path: &Path,
        name: &str,
        a: &ArrayViewD<'_, T>,
    ) -> Result<hdf5::Dataset> {
        let a = a.as_standard_layout();
        file.new_dataset_builder()
            .with_data(&a.view())
            .create(name)
            .map_err(h5err(path, &format!("dataset `{name}`")))
    }

    impl ResultsWriter for H5BundleWriter {
        fn write_dataset(
            &mut self,
            name: &str,
            data: DataView<'_>,
            unit: &str,
            description: &str,
        ) -> Result<()> {
            self.ledger.admit_dataset(&self.path, name)?;
            self.guarded(|file, path| {
                let ds = match &data {
                    DataView::F64(a) => write_ds(file, path, name, a)?,
                    DataView::F32(a) => write_ds(file, path, name, a)?,
                    DataView::I32(a) => write_ds(file, path, name, a)?,
                    DataView::U8(a) => write_ds(file, path, name, a)?,
                };
                str_attr(&ds, path, "units", unit)?;
                str_attr(&ds, path, "description", description)
            })
        }

        fn set_attribute(&mut self, name: &str, value: AttrValue) -> Result<()> {
            self.ledger.admit_attribute(&self.path, name, &value)?;
            self.guarded(|file, path| {
                let err = h5err(path, name);
                if file.attr(name).is_ok() {
                    file.delete_attr(name).map_err(&err)?;
                }
                match value {
                    AttrValue::Text(s) => str_attr(file, path, name, &s),
                    AttrValue::Float(v) => scalar_attr(file, path, name, &v),
                    AttrValue::Int(v) => scalar_attr(file, path, name, &v),
                    AttrValue::Bool(v) => scalar_attr(file, path, name, &v),
                }
            })
        }

        fn finish(&mut self) -> Result<()> {
            self.ledger.check_open(&self.path)?;
            self.file()?;
            // Taken out: whatever happens below, the writer is done and a failure drops the
            // guard, which removes the temporary file.
            let Some((file, pending)) = self.open.take() else {
                return Err(Error::format(&self.path, "bundle already finished"));
            };
            let result = (|| {
                file.flush().map_err(h5err(&self.path, "flush"))?;
                file.close().map_err(h5err(&self.path, "close"))?;
                pending.commit()
            })();
            match result {
                Ok(()) => self.ledger.finished = true,
                Err(_) => self.failed = true,
            }
            result
        }

        fn path(&self) -> &Path {
            &self.path
        }

        fn format(&self) -> BundleFormat {
            BundleFormat::H5
        }
    }

    fn dtype_of(desc: &TypeDescriptor) -> Option<Dtype> {
        match desc {
            TypeDescriptor::Float(FloatSize::U8) => Some(Dtype::Float64),
            TypeDescriptor::Float(FloatSize::U4) => Some(Dtype::Float32),
            TypeDescriptor::Integer(IntSize::U4) => Some(Dtype::Int32),
            TypeDescriptor::Unsigned(IntSize::U1) => Some(Dtype::Uint8),
            _ => None,
        }
    }

    fn read_str_attr(loc: &hdf5::Location, path: &Path, name: &str) -> Result<Option<String>> {
        let Ok(attr) = loc.attr(name) else {
            return Ok(None);
        };
        let err = h5err(path, name);
        let desc = attr.dtype().map_err(&err)?.to_descriptor().map_err(&err)?;
        match desc {
            TypeDescriptor::VarLenUnicode => Ok(Some(
                attr.read_scalar::<VarLenUnicode>()
                    .map_err(&err)?
                    .to_string(),
            )),
            TypeDescriptor::VarLenAscii => Ok(Some(
                attr.read_scalar::<hdf5::types::VarLenAscii>()
                    .map_err(&err)?
                    .to_string(),
            )),
            other => Err(Error::format(
                path,
                format!("attribute `{name}` is {other:?}, expected a string"),
            )),
        }
    }

    pub(super) fn open(path: &Path) -> Result<Bundle> {
        let file = hdf5::File::open(path)
            .map_err(|e| Error::format(path, format!("not a readable HDF5 results bundle: {e}")))?;
        let err = h5err(path, "read");
        let mut datasets = Vec::new();
        for ds in file.datasets().map_err(&err)? {
            let full = ds.name();
            let name = full.trim_start_matches('/').to_string();
            let desc = ds.dtype().map_err(&err)?.to_descriptor().map_err(&err)?;
            let dtype = dtype_of(&desc).ok_or_else(|| {
                Error::format(
                    path,
                    format!("dataset `{name}` has element type {desc:?}; a bundle holds float64, float32, int32 or uint8"),
                )
            })?;
            let unit = read_str_attr(&ds, path, "units")?.ok_or_else(|| {
                Error::format(path, format!("dataset `{name}` has no `units` attribute"))
            })?;
            let description = read_str_attr(&ds, path, "description")?.unwrap_or_default();
            datasets.push(DatasetInfo {
                file: name.clone(),
                name,
                dtype,
                shape: ds.shape(),
                unit,
                description,
            });
        }
        let mut attributes = BTreeMap::new();
        for name in file.attr_names().map_err(&err)? {
            if name == H5_VERSION_ATTR {
                continue;
            }
            let attr = file.attr(&name).map_err(&err)?;
            let desc = attr.dtype().map_err(&err)?.to_descriptor().map_err(&err)?;
            let value = match desc {
                TypeDescriptor::Float(_) => {
                    AttrValue::Float(attr.read_scalar::<f64>().map_err(&err)?)
                }
                TypeDescriptor::Integer(_) | TypeDescriptor::Unsigned(_) => {
                    AttrValue::Int(attr.read_scalar::<i64>().map_err(&err)?)
                }
                TypeDescriptor::Boolean => {
                    AttrValue::Bool(attr.read_scalar::<bool>().map_err(&err)?)
                }
                TypeDescriptor::VarLenUnicode | TypeDescriptor::VarLenAscii => {
                    AttrValue::Text(read_str_attr(&file, path, &name)?.unwrap_or_default())
                }
                other => {
                    return Err(Error::format(
                        path,
                        format!("root attribute `{name}` has unsupported type {other:?}"),
                    ))
                }
            };
            attributes.insert(name, value);
        }
        Ok(Bundle {
            path: path.to_path_buf(),
            format: BundleFormat::H5,
            datasets,
            attributes,
            h5: Some(file),
        })
    }

    pub(super) fn read(file: &hdf5::File, path: &Path, info: &DatasetInfo) -> Result<ArrayData> {
        let err = h5err(path, &info.name);
        let ds = file.dataset(&info.name).map_err(&err)?;
        Ok(match info.dtype {
            Dtype::Float64 => ArrayData::F64(ds.read_dyn::<f64>().map_err(&err)?),
            Dtype::Float32 => ArrayData::F32(ds.read_dyn::<f32>().map_err(&err)?),
            Dtype::Int32 => ArrayData::I32(ds.read_dyn::<i32>().map_err(&err)?),
            Dtype::Uint8 => ArrayData::U8(ds.read_dyn::<u8>().map_err(&err)?),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_parsing_and_paths() {
        assert_eq!("npy".parse::<BundleFormat>().unwrap(), BundleFormat::Npy);
        assert_eq!("H5".parse::<BundleFormat>().unwrap(), BundleFormat::H5);
        assert!("csv".parse::<BundleFormat>().is_err());
        assert_eq!(BundleFormat::for_path("out/run.h5"), BundleFormat::H5);
        assert_eq!(BundleFormat::for_path("out/run"), BundleFormat::Npy);
        let f: BundleFormat = serde_json::from_str("\"h5\"").unwrap();
        assert_eq!(f, BundleFormat::H5);
        assert_eq!(BundleFormat::H5.is_available(), cfg!(feature = "hdf5"));
    }

    #[test]
    fn names_are_checked() {
        assert!(check_name("dataset", "velocity_z_mps").is_ok());
        assert!(check_name("dataset", "a.b-c").is_ok());
        for bad in ["", "a/b", "-x", "with space", "ü"] {
            assert!(check_name("dataset", bad).is_err(), "{bad:?}");
        }
    }
}
