//! Data input and output: frame stacks (TIFF, JPEG, PNG, BMP), tables (CSV) and results
//! bundles (a folder of `.npy` arrays with a JSON manifest; one `.h5` file behind the `hdf5`
//! feature).
//!
//! # Frame stacks ([`stack`], [`tiff`], [`image`], [`layout`])
//!
//! A camera's image sequence is a folder of image files (TIFF, JPEG, PNG or BMP, one kind per
//! folder, in natural file-name order: `img_2.tif` before `img_10.tif`) or one multi-page
//! TIFF (pages in file order). [`FrameStack::open`] takes either, checks every header (same
//! size, same bit depth) and decodes nothing; [`FrameStack::frame`] decodes one frame,
//! [`FrameStack::iter`] streams them one at a time. [`read_frame`] reads a single file.
//!
//! Frames are decoded to `f32` grey levels `0 … 2^b − 1` ([`Frame`]): 8- or 16-bit grey as
//! it is, palette TIFFs through their colour map, colour by its BT.601 luminance (with a
//! note on stderr, [`set_notes`]); the true depth `b` of 10-, 12- (or 14-) bit data in 16-bit
//! samples comes from the TIFF tag `MaxSampleValue` (281) `= 2^b − 1`, falling back to
//! `BitsPerSample`. [`write_frame_tiff`], [`write_multipage_tiff`] and the streaming
//! [`TiffStackWriter`] write 8-bit grey samples for `bit_depth ≤ 8`, else 16-bit, always with
//! `MaxSampleValue`.
//!
//! Both cameras' stacks come from [`camera_stacks`]: `DIR/cam0/` + `DIR/cam1/`, or one folder
//! whose file names end in a camera suffix (`Cal-0001_0.tif`, `Cal-0001_1.tif`; given or
//! detected, see [`layout`]).
//!
//! # Results bundles ([`bundle`])
//!
//! One writer API, [`ResultsWriter`], with two back ends that hold the same dataset names,
//! dtypes, shapes, units and attributes: [`NpyBundleWriter`] (a folder of NumPy `.npy` files
//! plus `manifest.json`; always built) and `H5BundleWriter` (one `.h5` file whose datasets
//! carry `units` and `description` attributes; cargo feature `hdf5`, system libhdf5).
//! [`create_bundle`] picks one from a [`BundleFormat`] (`npy` / `h5` in configuration);
//! [`open_bundle`] reads either back. The file layouts, the `manifest.json` schema and the
//! units convention are in the [`bundle`] module docs.
//!
//! # Tables ([`table`])
//!
//! CSV files with a header line; columns are found by name (see [`Table`]).
//!
//! # Exports ([`mat`], [`export`])
//!
//! A MATLAB v5 MAT-file of a bundle's datasets ([`mat::MatBundleWriter`], `--format mat`)
//! and one CSV per frame ([`export::csv_per_frame`], `shockdic export --csv-per-frame`).
//!
//! # Safe writes ([`safe`])
//!
//! Result files are written to a temporary file in the same folder and renamed into place
//! ([`write_atomic`]); an output that is the same file as an input is refused
//! ([`refuse_overwrite`]).
//!
//! # Units
//!
//! Grey levels are in the sensor's own counts; everything in a results bundle carries a unit
//! string (SI symbols: `m`, `s`, `m/s`, `Pa`, `px` for image-space quantities, `1` for a
//! dimensionless ratio, empty for indices and status codes).
//!
//! # Errors
//!
//! Every failure names the file (and page) and says what is wrong: missing path, no image in
//! a folder, undecodable file, what an unreadable file holds, mixed sizes ([`Error::FrameSizeMismatch`](crate::Error::FrameSizeMismatch)),
//! mixed bit depths, bad dataset names, an unfinished bundle, `h5` asked for without the feature.

pub mod bundle;
pub mod export;
mod frame;
pub mod image;
pub mod layout;
pub mod mat;
pub mod safe;
pub mod stack;
pub mod table;
pub mod tiff;

pub use self::layout::{camera_stack, camera_stacks};
pub use self::stack::{read_frame, set_notes, FrameIter, FrameSource, FrameStack};
pub use self::tiff::{write_frame_tiff, write_multipage_tiff, TiffStackWriter};
#[cfg(feature = "hdf5")]
pub use bundle::H5BundleWriter;
pub use bundle::{
    create_bundle, open_bundle, ArrayData, AttrValue, Bundle, BundleFormat, DataView, DatasetInfo,
    Dtype, NpyBundleWriter, ResultsWriter,
};
pub use frame::Frame;
pub use safe::{refuse_overwrite, write_atomic, write_atomic_with};
pub use table::{write_csv, Table};
