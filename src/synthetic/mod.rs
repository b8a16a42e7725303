//! Synthetic images with known truth, for tests, benches and the demo. The measuring side
//! (calibration, correlation, triangulation, …) never imports this module.

pub mod dots;
