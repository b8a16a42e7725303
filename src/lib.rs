//! # shockdic
//!
//! Stereo digital image correlation (DIC) for plate-impact experiments: stereo camera
//! frame stacks in, full-field 3-D displacement and velocity of the rear free surface,
//! shock metrics and mesoscale statistics out.
//!
//! ## The pipeline
//!
//! ```text
//! io (frames, tables) ─► calibration ─► correlation ─► triangulation ─► kinematics
//!                                                                           │
//!            report ◄─ meso ◄─ metrics (+ metrics::fit) ◄─ filter ◄─────────┘
//! ```
//! [`pipeline`] is the one place that knows the order: it runs the stages for `shockdic
//! process` (frame stacks → fields, profile, report).
//! Beside it, and never imported by the measuring side: the 2-D shock solver and the
//! synthetic renderer that turns its free-surface motion into speckle images with known truth.
//! [`demo`] closes the loop: solver → synth → calibrate → process → report, each stage's
//! output compared with the truth; the only module that uses both sides.
//!
//! # Conventions
//!
//! - **Units**: SI everywhere in files and APIs — metres, seconds, m/s, pascals, kg/m³.
//!   Names of dimensioned quantities carry the unit (`thickness_m`, `rise_time_s`,
//!   `velocity_mps`, `stress_pa`). Only image-space stages work in pixels (`_px`).
//! - **Pixels**: pixel centres at integer coordinates, origin at the top-left pixel's centre,
//!   x to the right, y down (OpenCV's convention).
//! - **Camera frame**: as OpenCV — x right, y down, z along the optical axis into the scene.
//!   A pose `r_cam1_cam0`, `t_cam1_cam0` maps a point from cam0 to cam1:
//!   `X_cam1 = R · X_cam0 + T`.
//! - **Specimen frame**: z is the normal of the rear free surface pointing towards the
//!   cameras, so a compressive shock arriving at the free surface gives `Vz > 0`.
//! - **Time**: `t = 0` is flyer–target contact unless a file says otherwise.
//! - **Numerics**: `f64` for geometry, fitting and physics; `f32` only in image kernels.
//!   Every iterative solver reports convergence and returns [`Error::NotConverged`] when it
//!   does not converge.
#![warn(missing_docs)]
#![warn(clippy::unwrap_used)]

pub mod calibration;
pub mod correlation;
pub mod demo;
pub mod error;
pub mod filter;
pub mod guards;
pub mod io;
pub mod kinematics;
pub mod meso;
pub mod metrics;
pub mod pipeline;
pub mod report;
pub mod skipped;
pub mod solver;
pub mod sweep;
pub mod synthetic;
pub mod triangulation;

pub use error::{Error, Result};

/// Run `go` on a pool of `threads` workers (0: rayon's global pool, all cores): how every
/// stage honours its `threads` setting.
pub(crate) fn with_threads<T: Send>(threads: usize, go: impl FnOnce() -> T + Send) -> Result<T> {
    if threads == 0 {
        Ok(go())
    } else {
        Ok(rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| Error::invalid("threads", e.to_string()))?
            .install(go))
    }
}
