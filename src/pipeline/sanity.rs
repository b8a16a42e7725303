//! Calibration sanity checks of `process`: does the calibration fit the frames?
//!
//! A wrong calibration (swapped camera folders, a mirrored camera, another rig's
//! calibration) often triangulates into a plausible-looking surface with a tiny
//! reprojection error, because a stereo rig rotated about its vertical axis has nearly
//! horizontal epipolar lines whatever its angle. So the reconstruction is held to what is
//! known independently of the calibration:
//!
//! - **`stereo match`**: most reference points that cam0 sees must be matched in cam1's
//!   reference frame and triangulate within the reprojection limit. A mirrored or rotated
//!   camera image (or frames from another view) matches almost nowhere.
//! - **`flatness`**: the reference points' RMS distance from their best-fit plane against
//!   the reference's own triangulation noise (the propagated σ_z, median over points).
//! - **`view angles`**: the fitted plane must face both cameras: the angle between its
//!   normal and the line from its origin to each camera centre below 60°.
//! - **`stereo angle`**: where `experiment.toml` states the rig's `stereo_angle_deg`, the
//!   calibration's angle between the optical axes must agree within 2°.
//! - **`scale`**: where `experiment.toml` states `scale_m_per_px`, the reconstructed
//!   spacing of neighbouring grid points per pixel (geometric mean of the row and column
//!   directions) must agree within 10 %.
//! - **`camera order`** (after tracking, from the macroscale profile): in plate impact the
//!   free surface moves towards the cameras (W > 0). A window whose mean W goes clearly
//!   negative (beyond 5 σ_W, and more than twice its largest positive excursion) is what
//!   swapped camera folders give: the disparities change sign, and so does W.
//!
//! Each failed check is an error naming the check and the calibration file (exit code 2);
//! `--no-guards` accepts the calibration as it is (a curved specimen, a rig really set up
//! at another angle).

use std::path::Path;

use nalgebra::Vector3;
use serde::Serialize;

use crate::triangulation::Triangulator;
use crate::{Error, Result};

use super::{median, status, ExperimentInfo, Tracked};

/// Minimum fraction of cam0's valid reference points matched and triangulated in cam1.
/// Measured: 100 % on the bundled scenes; a left–right mirrored cam1 matches almost none.
pub const MIN_MATCHED_FRACTION: f64 = 0.5;
/// Plane RMS allowed, in units of the reference's median σ_z. A flat rendered specimen
/// gives 0.8 (the plane fit absorbs some of the noise); 3 leaves room for a real specimen's
/// flatness at the DIC noise level.
pub const FLATNESS_FACTOR: f64 = 3.0;
/// Largest angle between the plane normal and the line of sight of either camera, degrees:
/// stereo DIC at more oblique views is not done (and a plane facing away is a wrong pose).
pub const MAX_VIEW_ANGLE_DEG: f64 = 60.0;
/// Tolerance on the stated stereo angle, degrees (rigs are set up to about ±1°).
pub const STEREO_ANGLE_TOL_DEG: f64 = 2.0;
/// Relative tolerance on the stated image scale: a stated scale is nominal (a ruler in the
/// image, a lens table), and foreshortening of a tilted specimen changes it by 1/cos(tilt),
/// 3 % at 15°.
pub const SCALE_REL_TOL: f64 = 0.10;
/// A window mean W below −`REVERSED_SIGMAS` × σ_W is a reversed motion (not noise).
pub const REVERSED_SIGMAS: f64 = 5.0;

/// What the checks measured (`process.json`'s `calibration_checks`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct CalibrationChecks {
    /// Fraction of cam0's valid reference points matched in cam1 and triangulated.
    pub reference_matched_fraction: f64,
    /// RMS distance of the reference points from their best-fit plane, m.
    pub plane_rms_m: f64,
    /// Median propagated σ_z of the reference points, m.
    pub reference_sigma_z_m: f64,
    /// Angle between the plane normal and the line to cam0, cam1, degrees.
    pub view_angles_deg: [f64; 2],
    /// Angle between the calibration's optical axes, degrees.
    pub calibration_stereo_angle_deg: f64,
    /// `experiment.toml`'s `stereo_angle_deg`, if stated.
    pub stated_stereo_angle_deg: Option<f64>,
    /// Reconstructed spacing per pixel of neighbouring grid points, m/px (NaN if unknown).
    pub measured_scale_m_per_px: f64,
    /// `experiment.toml`'s `scale_m_per_px`, if stated.
    pub stated_scale_m_per_px: Option<f64>,
    /// Checks run (all passed unless `--no-guards`).
    pub checked: Vec<String>,
    /// Checks that failed but were accepted (`--no-guards`), with their message.
    pub accepted: Vec<String>,
}

/// The checks on the reference frame's reconstruction (all but `camera order`). With
/// `enforce`, the first failed check is an error naming it and `calib_path`; without, a
/// failed check is recorded in `accepted`.
pub fn check_reference(
    t: &Tracked,
    tri: &Triangulator,
    info: &ExperimentInfo,
    calib_path: &Path,
    enforce: bool,
) -> Result<CalibrationChecks> {
    let np = t.px.len();
    let mut c = CalibrationChecks {
        stated_stereo_angle_deg: info.stereo_angle_deg,
        stated_scale_m_per_px: info.scale_m_per_px,
        plane_rms_m: t.frame.plane_rms_m,
        ..CalibrationChecks::default()
    };
    let fail = |accepted: &mut Vec<String>, name: &str, msg: String| -> Result<()> {
        let m = format!("calibration check `{name}`: {msg}");
        if enforce {
            return Err(Error::format(
                calib_path,
                format!("{m} (--no-guards accepts the calibration as it is)"),
            ));
        }
        accepted.push(m);
        Ok(())
    };

    // Stereo match of the reference frames.
    let cam0_ok = t.status[..np]
        .iter()
        .filter(|&&s| s != status::CAM0_FAILED)
        .count();
    let matched = t.status[..np].iter().filter(|&&s| s == status::OK).count();
    c.reference_matched_fraction = matched as f64 / cam0_ok.max(1) as f64;
    c.checked.push("stereo match".into());
    if c.reference_matched_fraction < MIN_MATCHED_FRACTION {
        fail(
            &mut c.accepted,
            "stereo match",
            format!(
                "only {:.0} % of the {cam0_ok} reference points cam0 sees are matched in \
                 cam1's reference frame and triangulate: is one camera's image mirrored or \
                 rotated (a mirror in its path, a flip on export), are the frames from another \
                 view, or is the calibration another rig's?",
                100.0 * c.reference_matched_fraction
            ),
        )?;
    }

    // Flatness against the reference's own noise: σ_W of frame 0 is √2 σ_z of the reference.
    c.reference_sigma_z_m = median(
        (0..np)
            .filter(|&p| t.status[p] == status::OK)
            .map(|p| t.sigma_w_m[p] / std::f64::consts::SQRT_2)
            .collect(),
    );
    c.checked.push("flatness".into());
    if c.reference_sigma_z_m.is_finite()
        && c.reference_sigma_z_m > 0.0
        && c.plane_rms_m > FLATNESS_FACTOR * c.reference_sigma_z_m
    {
        fail(
            &mut c.accepted,
            "flatness",
            format!(
                "the reference surface lies {:.2} µm RMS from its best-fit plane, {:.1} times \
                 the {:.2} µm the DIC noise allows: the calibration does not fit these frames \
                 (frames/cam0 and frames/cam1 swapped, or a calibration of another rig or \
                 lens setting, bend a flat specimen; if the specimen is really curved, \
                 --no-guards)",
                c.plane_rms_m * 1e6,
                c.plane_rms_m / c.reference_sigma_z_m,
                c.reference_sigma_z_m * 1e6
            ),
        )?;
    }

    // The plane faces both cameras.
    let r = t.frame.to_cam0.rotation.matrix();
    let normal = Vector3::new(r[(0, 2)], r[(1, 2)], r[(2, 2)]);
    let origin = t.frame.to_cam0.translation;
    let pose = tri.pose();
    let centre1 = -(pose.rotation.inverse() * pose.translation);
    c.view_angles_deg = [Vector3::zeros(), centre1].map(|centre| {
        let d = centre - origin;
        (normal.dot(&d) / d.norm())
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees()
    });
    c.checked.push("view angles".into());
    if c.view_angles_deg
        .iter()
        .any(|a| a.is_nan() || *a >= MAX_VIEW_ANGLE_DEG)
    {
        fail(
            &mut c.accepted,
            "view angles",
            format!(
                "the reconstructed specimen plane is seen at {:.1}° by cam0 and {:.1}° by \
                 cam1 from its normal (at most {MAX_VIEW_ANGLE_DEG}°): the calibration's \
                 camera poses do not fit these frames (cameras swapped, or another rig)",
                c.view_angles_deg[0], c.view_angles_deg[1]
            ),
        )?;
    }

    // The stated stereo angle.
    c.calibration_stereo_angle_deg = crate::calibration::stereo::stereo_angle_deg(pose);
    if let Some(stated) = info.stereo_angle_deg {
        c.checked.push("stereo angle".into());
        if (stated - c.calibration_stereo_angle_deg).abs() > STEREO_ANGLE_TOL_DEG {
            fail(
                &mut c.accepted,
                "stereo angle",
                format!(
                    "the calibration's cameras are {:.1}° apart, but experiment.toml says \
                     stereo_angle_deg = {stated}: a calibration of another rig (it would \
                     scale W, and the velocities, by the ratio of the angles' sines)",
                    c.calibration_stereo_angle_deg
                ),
            )?;
        }
    }

    // The stated scale: spacing of grid neighbours along rows and columns, per pixel.
    let (nx, ny) = (t.nx, t.ny);
    let spacing = |a: usize, b: usize, along_x: bool| -> Option<f64> {
        let (ra, rb) = (t.reference_m[a], t.reference_m[b]);
        let dpx = if along_x {
            t.px[b] - t.px[a]
        } else {
            t.py[b] - t.py[a]
        };
        let d = ((rb[0] - ra[0]).powi(2) + (rb[1] - ra[1]).powi(2)).sqrt();
        (d.is_finite() && dpx > 0.0).then(|| d / dpx)
    };
    let mut sx = Vec::new();
    let mut sy = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let p = j * nx + i;
            if i + 1 < nx {
                sx.extend(spacing(p, p + 1, true));
            }
            if j + 1 < ny {
                sy.extend(spacing(p, p + nx, false));
            }
        }
    }
    c.measured_scale_m_per_px = (median(sx) * median(sy)).sqrt();
    if let Some(stated) = info.scale_m_per_px {
        c.checked.push("scale".into());
        let ratio = c.measured_scale_m_per_px / stated;
        if ratio.is_finite() && (ratio - 1.0).abs() > SCALE_REL_TOL {
            fail(
                &mut c.accepted,
                "scale",
                format!(
                    "the reconstructed reference surface has {:.2} µm/px, but experiment.toml \
                     says scale_m_per_px = {} ({:.2} µm/px), {:+.0} %: a calibration of \
                     another lens, distance or target pitch",
                    c.measured_scale_m_per_px * 1e6,
                    crate::guards::fmt_g(stated),
                    stated * 1e6,
                    100.0 * (ratio - 1.0)
                ),
            )?;
        }
    }
    Ok(c)
}

/// The `camera order` check on the window's mean W per frame: a clearly negative motion
/// (away from the cameras) is an error naming swapped camera folders. `sigma_w_m` is the
/// median σ_W of one point (the window mean is less noisy: this errs on the safe side).
pub fn check_camera_order(
    w_mean_m: &[f64],
    sigma_w_m: f64,
    calib_path: &Path,
    checks: &mut CalibrationChecks,
    enforce: bool,
) -> Result<()> {
    let lo = w_mean_m.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = w_mean_m.iter().copied().fold(0.0f64, f64::max);
    checks.checked.push("camera order".into());
    let noise = if sigma_w_m.is_finite() {
        sigma_w_m
    } else {
        0.0
    };
    if lo.is_finite() && lo < -REVERSED_SIGMAS * noise && -lo > 2.0 * hi {
        let m = format!(
            "calibration check `camera order`: the free surface moves away from the cameras \
             (the window's mean W reaches {:.1} µm, σ_W {:.2} µm): frames/cam0 and \
             frames/cam1 are swapped, or the calibration's cameras are (cam0 of the \
             calibration must be the camera of frames/cam0)",
            lo * 1e6,
            noise * 1e6
        );
        if enforce {
            return Err(Error::format(
                calib_path,
                format!("{m} (--no-guards accepts it)"),
            ));
        }
        checks.accepted.push(m);
    }
    Ok(())
}
