//! Data input and output: frame stacks (TIFF), tables (CSV) and results bundles
//! (a folder of `.npy` arrays with a JSON manifest; one `.h5` file behind the `hdf5` feature).

mod frame;

pub use frame::Frame;
pub mod table;

pub use table::{write_csv, Table};
