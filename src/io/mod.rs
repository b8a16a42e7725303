//! Data input and output: frame stacks (TIFF), tables (CSV) and results bundles
//! (a folder of `.npy` arrays with a JSON manifest; one `.h5` file behind the `hdf5` feature).

mod frame;
pub mod tiff;

pub use self::tiff::{
    read_frame, write_frame_tiff, write_multipage_tiff, FrameIter, FrameSource, FrameStack,
    TiffStackWriter,
};
pub use frame::Frame;
