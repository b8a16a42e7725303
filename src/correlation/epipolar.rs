//! Epipolar consistency of stereo matches (cam0 reference → cam1 reference).
//!
//! A point seen at `x₀` in cam0 and `x₁` in cam1 satisfies `x̂₁ᵀ E x̂₀ = 0` with the essential
//! matrix `E = [T]ₓ R` of the pose `X_cam1 = R·X_cam0 + T` and `x̂` the undistorted normalised
//! homogeneous coordinates (Hartley & Zisserman 2004, *Multiple View Geometry*, 2nd ed., §9.6,
//! eq. 9.12). The distance of `x̂₁` from its epipolar line `l = E x̂₀`, scaled by cam1's focal
//! length, is the match's epipolar error in pixels; a correlation match that lands off the line
//! by more than a few tenths of a pixel is a false match (or the calibration is wrong).

use nalgebra::{Matrix3, Vector2, Vector3};

use super::{Field, PointStatus};
use crate::calibration::{Camera, Pose};
use crate::{Error, Result};

/// Summary of an epipolar check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpipolarReport {
    /// Valid points checked.
    pub checked: usize,
    /// Points newly flagged [`PointStatus::OffEpipolar`].
    pub flagged: usize,
    /// RMS epipolar distance of the points that pass, px.
    pub rms_px: f64,
}

/// Epipolar distance, px in cam1, of the match `p0` (cam0 pixel) → `p1` (cam1 pixel).
pub fn epipolar_distance_px(
    cam0: &Camera,
    cam1: &Camera,
    pose: &Pose,
    p0: Vector2<f64>,
    p1: Vector2<f64>,
) -> Result<f64> {
    let e = essential(pose);
    distance(&e, cam0, cam1, p0, p1)
}

fn essential(pose: &Pose) -> Matrix3<f64> {
    let t = pose.translation;
    let tx = Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0);
    tx * pose.rotation.matrix()
}

fn distance(
    e: &Matrix3<f64>,
    cam0: &Camera,
    cam1: &Camera,
    p0: Vector2<f64>,
    p1: Vector2<f64>,
) -> Result<f64> {
    let n0 = cam0.pixel_to_undistorted(p0)?;
    let n1 = cam1.pixel_to_undistorted(p1)?;
    let l = e * Vector3::new(n0.x, n0.y, 1.0);
    let norm = l.x.hypot(l.y);
    if norm <= 0.0 {
        return Err(Error::invalid(
            "stereo pose",
            "zero baseline: no epipolar geometry",
        ));
    }
    let d = (l.x * n1.x + l.y * n1.y + l.z).abs() / norm;
    Ok(d * 0.5 * (cam1.fx + cam1.fy))
}

/// Check every valid point of a cam0 → cam1 field against the epipolar geometry of the
/// calibration, flagging those farther than `max_distance_px` from their epipolar line as
/// [`PointStatus::OffEpipolar`] (their u, v become NaN).
pub fn epipolar_check(
    field: &mut Field,
    cam0: &Camera,
    cam1: &Camera,
    pose: &Pose,
    max_distance_px: f64,
) -> Result<EpipolarReport> {
    if !(max_distance_px.is_finite() && max_distance_px > 0.0) {
        return Err(Error::invalid(
            "max_distance_px",
            "must be a positive number of px",
        ));
    }
    let e = essential(pose);
    let mut rep = EpipolarReport {
        checked: 0,
        flagged: 0,
        rms_px: f64::NAN,
    };
    let mut sum2 = 0.0;
    let mut kept = 0usize;
    for p in field.points.iter_mut().filter(|p| p.status.is_valid()) {
        rep.checked += 1;
        let d = distance(
            &e,
            cam0,
            cam1,
            Vector2::new(p.x, p.y),
            Vector2::new(p.x + p.u, p.y + p.v),
        )?;
        if d > max_distance_px {
            rep.flagged += 1;
            p.status = PointStatus::OffEpipolar;
            p.u = f64::NAN;
            p.v = f64::NAN;
        } else {
            sum2 += d * d;
            kept += 1;
        }
    }
    if kept > 0 {
        rep.rms_px = (sum2 / kept as f64).sqrt();
    }
    Ok(rep)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::correlation::{FieldPoint, Warp};

    #[test]
    fn consistent_matches_pass_and_a_false_one_is_flagged() {
        let cam0 = Camera::pinhole(2000.0, 2000.0, 400, 250);
        let cam1 = Camera::pinhole(2000.0, 2000.0, 400, 250);
        // cam1 rotated 10° about y, 50 mm baseline, looking at a plane 0.5 m away.
        let pose = Pose::from_rvec(
            Vector3::new(0.0, -10f64.to_radians(), 0.0),
            Vector3::new(-0.05, 0.001, 0.004),
        );
        let mut points = Vec::new();
        for (x, y) in [(100.0, 80.0), (200.0, 120.0), (300.0, 60.0), (250.0, 200.0)] {
            let n = cam0.pixel_to_undistorted(Vector2::new(x, y)).expect("ray");
            let z = 0.5 + 0.0002 * x;
            let xc0 = Vector3::new(n.x * z, n.y * z, z);
            let q = cam1.project(&pose.apply(&xc0)).expect("in front");
            let w = Warp::translation(q.x - x, q.y - y);
            points.push(FieldPoint {
                x,
                y,
                u: w.p[0],
                v: w.p[3],
                du_dx: 0.0,
                du_dy: 0.0,
                dv_dx: 0.0,
                dv_dy: 0.0,
                cc: 0.99,
                iterations: 2,
                status: PointStatus::Converged,
                sigma_u_px: 0.01,
                sigma_v_px: 0.01,
            });
        }
        // A false match: 1.5 px off in v.
        points[2].v += 1.5;
        let mut field = Field {
            nx: 4,
            ny: 1,
            subset_px: 21,
            step_px: 1,
            points,
        };
        let rep = epipolar_check(&mut field, &cam0, &cam1, &pose, 0.3).expect("check");
        assert_eq!((rep.checked, rep.flagged), (4, 1));
        assert_eq!(field.points[2].status, PointStatus::OffEpipolar);
        assert!(field.points[2].u.is_nan());
        // Exact projections: distances at rounding level.
        assert!(rep.rms_px < 1e-6, "rms {}", rep.rms_px);
    }
}
