//! Kinematics: smooth displacement records in time and differentiate them to velocities.
//!
//! The study (section 2.4) fitted a smoothing spline to each displacement-vs-time record
//! and differentiated it to obtain velocities; [`spline`] does that with Reinsch's banded
//! O(n) algorithm and a smoothing parameter chosen by generalised cross-validation.

pub mod spline;
pub mod velocity;

pub use spline::{
    smooth, smooth_into, smooth_many_into, Smoothing, SplineConfig, SplineFit, SplineInfo,
    SplineWorkspace,
};
pub use velocity::{
    velocities, DisplacementSeries, PointVelocityStatus, Velocities, VelocityConfig,
    VelocitySmoothing,
};
