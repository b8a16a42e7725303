//! Synthetic test data with known truth: images rendered from analytic patterns.
//!
//! Used by tests, benchmarks and demos only; the measuring stages never import it.

pub mod speckle;
