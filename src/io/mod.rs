//! Data input and output: frame stacks (TIFF), tables (CSV) and results bundles
//! (a folder of `.npy` arrays with a JSON manifest; one `.h5` file behind the `hdf5` feature).

pub mod bundle;
mod frame;
pub mod tiff;

pub use self::tiff::{
    read_frame, write_frame_tiff, write_multipage_tiff, FrameIter, FrameSource, FrameStack,
    TiffStackWriter,
};
#[cfg(feature = "hdf5")]
pub use bundle::H5BundleWriter;
pub use bundle::{
    create_bundle, open_bundle, ArrayData, AttrValue, Bundle, BundleFormat, DataView, DatasetInfo,
    Dtype, NpyBundleWriter, ResultsWriter,
};
pub use frame::Frame;
