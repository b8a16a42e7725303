//! The camera model shared by calibration, triangulation and the synthetic renderer.
//!
//! A pinhole camera with OpenCV's distortion model (Brown–Conrady: radial k1, k2, k3 and
//! tangential p1, p2). A point `X = (X, Y, Z)` in the camera frame (x right, y down, z along
//! the optical axis) maps to the pixel `(u, v)` as
//!
//! ```text
//! x = X/Z,  y = Y/Z,  r² = x² + y²
//! x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)
//! y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y
//! u = fx x_d + skew y_d + cx,   v = fy y_d + cy
//! ```
//!
//! Pixel centres are at integer coordinates, origin at the top-left pixel's centre
//! (OpenCV's convention). A pose maps points between frames as `X_b = R · X_a + T`.
//!
//! ## Reference
//! Brown, D. C. (1966), "Decentering distortion of lenses", Photogrammetric Engineering
//! 32(3), 444–462; the parameterisation and ordering `[k1, k2, p1, p2, k3]` of OpenCV's
//! `calib3d` module (Bradski & Kaehler, *Learning OpenCV*, 2008, ch. 11).

use std::path::Path;

use nalgebra::{Matrix2, Matrix3, Rotation3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Iterations allowed to [`Camera::undistort`].
const UNDISTORT_MAX_ITER: usize = 50;
/// Convergence tolerance of [`Camera::undistort`] on the distorted normalised coordinates
/// (1e-13 of the normalised image plane is < 1e-9 px for any realistic focal length).
const UNDISTORT_TOL: f64 = 1e-13;

/// Intrinsic parameters of one camera: pinhole plus OpenCV distortion.
///
/// Serialised exactly as one entry of `calib.json`'s `"cameras"` array:
/// `{"fx":..,"fy":..,"cx":..,"cy":..,"skew":..,"dist":[k1,k2,p1,p2,k3],"width":..,"height":..}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels (pixel centres at integers, origin top-left).
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Skew coefficient, pixels: `u = fx x_d + skew y_d + cx`.
    #[serde(default)]
    pub skew: f64,
    /// Distortion `[k1, k2, p1, p2, k3]` (OpenCV order), dimensionless.
    #[serde(default)]
    pub dist: [f64; 5],
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
}

impl Camera {
    /// A distortion-free camera with the principal point at the image centre.
    pub fn pinhole(fx: f64, fy: f64, width: usize, height: usize) -> Self {
        Camera {
            fx,
            fy,
            cx: (width as f64 - 1.0) / 2.0,
            cy: (height as f64 - 1.0) / 2.0,
            skew: 0.0,
            dist: [0.0; 5],
            width,
            height,
        }
    }

    /// Check that the parameters describe a usable camera.
    pub fn validate(&self) -> Result<()> {
        let all = [self.fx, self.fy, self.cx, self.cy, self.skew];
        if all.iter().chain(self.dist.iter()).any(|v| !v.is_finite()) {
            return Err(Error::invalid("camera", "a parameter is not finite"));
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(Error::invalid(
                "camera",
                format!(
                    "focal lengths must be positive (fx = {}, fy = {})",
                    self.fx, self.fy
                ),
            ));
        }
        if self.width == 0 || self.height == 0 {
            return Err(Error::invalid(
                "camera",
                "image width and height must be > 0",
            ));
        }
        Ok(())
    }

    /// The 3×3 intrinsic matrix `K` (without distortion).
    pub fn k_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.fx, self.skew, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0,
        )
    }

    /// Apply the lens distortion to undistorted normalised coordinates `(x, y) = (X/Z, Y/Z)`.
    pub fn distort(&self, p: Vector2<f64>) -> Vector2<f64> {
        let [k1, k2, p1, p2, k3] = self.dist;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        Vector2::new(
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Jacobian of [`Camera::distort`] with respect to `(x, y)`.
    pub fn distort_jacobian(&self, p: Vector2<f64>) -> Matrix2<f64> {
        let [k1, k2, p1, p2, k3] = self.dist;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        // d(radial)/d(r2)
        let dr = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
        let dxx = radial + 2.0 * x * x * dr + 2.0 * p1 * y + 6.0 * p2 * x;
        let dxy = 2.0 * x * y * dr + 2.0 * p1 * x + 2.0 * p2 * y;
        let dyx = 2.0 * x * y * dr + 2.0 * p1 * x + 2.0 * p2 * y;
        let dyy = radial + 2.0 * y * y * dr + 6.0 * p1 * y + 2.0 * p2 * x;
        Matrix2::new(dxx, dxy, dyx, dyy)
    }

    /// Invert [`Camera::distort`] by Newton's method: distorted normalised coordinates in,
    /// undistorted normalised coordinates out. Fails with [`Error::NotConverged`] when the
    /// iteration does not reach the tolerance (a point far outside the calibrated field,
    /// where the polynomial folds over).
    pub fn undistort(&self, pd: Vector2<f64>) -> Result<Vector2<f64>> {
        if self.dist.iter().all(|&d| d == 0.0) {
            return Ok(pd);
        }
        // First-order inverse of the radial term as the starting point.
        let [k1, k2, ..] = self.dist;
        let rd2 = pd.norm_squared();
        let r0 = 1.0 + rd2 * (k1 + rd2 * k2);
        self.undistort_from(pd, if r0 > 0.2 { pd / r0 } else { pd })
    }

    /// [`Camera::undistort`] starting Newton's iteration from `guess` (e.g. the solution
    /// at a neighbouring pixel), which saves iterations in dense loops.
    pub fn undistort_from(&self, pd: Vector2<f64>, guess: Vector2<f64>) -> Result<Vector2<f64>> {
        let mut p = guess;
        let mut err = f64::INFINITY;
        for _ in 0..UNDISTORT_MAX_ITER {
            let f = self.distort(p) - pd;
            err = f.norm();
            if err < UNDISTORT_TOL {
                return Ok(p);
            }
            let j = self.distort_jacobian(p);
            let Some(ji) = j.try_inverse() else {
                break;
            };
            let step = ji * f;
            // Damp very large steps: the polynomial is only meaningful near the image.
            let s = step.norm();
            p -= if s > 0.5 { step * (0.5 / s) } else { step };
        }
        Err(Error::NotConverged {
            solver: "undistort (Newton)".into(),
            iterations: UNDISTORT_MAX_ITER,
            detail: format!(
                "|distort(x) - x_d| = {err:.3e} at x_d = ({:.4}, {:.4}); the point is likely outside \
                 the calibrated field",
                pd.x, pd.y
            ),
        })
    }

    /// Distorted normalised coordinates → pixel.
    #[inline]
    pub fn normalized_to_pixel(&self, pd: Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            self.fx * pd.x + self.skew * pd.y + self.cx,
            self.fy * pd.y + self.cy,
        )
    }

    /// Pixel → distorted normalised coordinates (inverse of [`Camera::normalized_to_pixel`]).
    #[inline]
    pub fn pixel_to_normalized(&self, uv: Vector2<f64>) -> Vector2<f64> {
        let yd = (uv.y - self.cy) / self.fy;
        let xd = (uv.x - self.cx - self.skew * yd) / self.fx;
        Vector2::new(xd, yd)
    }

    /// Project a point in the camera frame (metres) to a pixel, with distortion.
    /// `None` when the point is not in front of the camera.
    #[inline]
    pub fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        if p.z <= 0.0 {
            return None;
        }
        let n = Vector2::new(p.x / p.z, p.y / p.z);
        Some(self.normalized_to_pixel(self.distort(n)))
    }

    /// Undistorted normalised coordinates `(X/Z, Y/Z)` of the ray through a pixel.
    pub fn pixel_to_undistorted(&self, uv: Vector2<f64>) -> Result<Vector2<f64>> {
        self.undistort(self.pixel_to_normalized(uv))
    }

    /// Unit direction, in the camera frame, of the ray through a pixel.
    pub fn ray(&self, uv: Vector2<f64>) -> Result<Vector3<f64>> {
        let n = self.pixel_to_undistorted(uv)?;
        Ok(Vector3::new(n.x, n.y, 1.0).normalize())
    }

    /// Whether a pixel position lies inside the image (pixel centres 0 … width−1).
    pub fn contains(&self, uv: Vector2<f64>, margin_px: f64) -> bool {
        uv.x >= margin_px
            && uv.y >= margin_px
            && uv.x <= self.width as f64 - 1.0 - margin_px
            && uv.y <= self.height as f64 - 1.0 - margin_px
    }
}

/// A rigid transform `X_b = R · X_a + T` (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Rotation from frame a to frame b.
    pub rotation: Rotation3<f64>,
    /// Translation, metres: the origin of frame a expressed in frame b.
    pub translation: Vector3<f64>,
}

impl Default for Pose {
    fn default() -> Self {
        Pose::identity()
    }
}

impl Pose {
    /// The identity transform.
    pub fn identity() -> Self {
        Pose {
            rotation: Rotation3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// A pose from a rotation vector (axis × angle, radians; Rodrigues) and a translation.
    pub fn from_rvec(rvec: Vector3<f64>, translation: Vector3<f64>) -> Self {
        Pose {
            rotation: Rotation3::from_scaled_axis(rvec),
            translation,
        }
    }

    /// The rotation vector (axis × angle, radians).
    pub fn rvec(&self) -> Vector3<f64> {
        self.rotation.scaled_axis()
    }

    /// Map a point from frame a to frame b.
    #[inline]
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// The inverse transform (b → a).
    pub fn inverse(&self) -> Pose {
        let r = self.rotation.inverse();
        Pose {
            rotation: r,
            translation: -(r * self.translation),
        }
    }

    /// `self ∘ first`: apply `first`, then `self`.
    pub fn compose(&self, first: &Pose) -> Pose {
        Pose {
            rotation: self.rotation * first.rotation,
            translation: self.rotation * first.translation + self.translation,
        }
    }
}

/// The stereo block of `calib.json`: `X_cam1 = R · X_cam0 + T`, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StereoExtrinsics {
    /// Rotation matrix cam0 → cam1, rows.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// Translation cam0 → cam1, metres.
    #[serde(rename = "T")]
    pub t: [f64; 3],
}

impl StereoExtrinsics {
    /// From a pose cam0 → cam1.
    pub fn from_pose(p: &Pose) -> Self {
        let m = p.rotation.matrix();
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = m[(i, j)];
            }
        }
        StereoExtrinsics {
            r,
            t: [p.translation.x, p.translation.y, p.translation.z],
        }
    }

    /// As a pose cam0 → cam1 (the matrix is re-orthonormalised).
    pub fn to_pose(&self) -> Result<Pose> {
        let m = Matrix3::from_fn(|i, j| self.r[i][j]);
        if m.iter().any(|v| !v.is_finite()) || (m.determinant() - 1.0).abs() > 1e-6 {
            return Err(Error::invalid(
                "stereo.R",
                "not a rotation matrix (determinant must be 1)",
            ));
        }
        // A determinant of 1 alone lets a shear or a stretch through (diag(2, 0.5, 1)).
        if (m.transpose() * m - Matrix3::identity()).amax() > 1e-6 {
            return Err(Error::invalid(
                "stereo.R",
                "not a rotation matrix (R^T R must be the identity)",
            ));
        }
        if self.t.iter().any(|v| !v.is_finite()) {
            return Err(Error::invalid("stereo.T", "a component is not finite"));
        }
        Ok(Pose {
            rotation: Rotation3::from_matrix(&m),
            translation: Vector3::new(self.t[0], self.t[1], self.t[2]),
        })
    }

    /// Baseline length |T|, metres.
    pub fn baseline_m(&self) -> f64 {
        Vector3::from(self.t).norm()
    }
}

/// Per-view summary in `calib.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewReport {
    /// File name of the view (cam0's file for a stereo pair).
    pub file: String,
    /// RMS reprojection error of this view in each camera, pixels.
    pub rms_px: Vec<f64>,
    /// Reprojection residual (detected − projected, pixels) of every dot, per camera,
    /// in row-major grid order: `residuals_px[camera][row * cols + col] = [du, dv]`.
    pub residuals_px: Vec<Vec<[f64; 2]>>,
    /// Hollow-marker targets: per camera, the `(i, j)` index of each dot listed in
    /// `residuals_px[camera]` (only the dots seen in that image; absent for the filled form).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub dots: Vec<Vec<[i64; 2]>>,
    /// Target pose in cam0: rotation vector (axis × angle), radians.
    pub rvec_rad: [f64; 3],
    /// Target pose in cam0: translation, metres.
    pub tvec_m: [f64; 3],
    /// One-sigma uncertainty of `rvec_rad`, radians.
    #[serde(default)]
    pub rvec_std_rad: [f64; 3],
    /// One-sigma uncertainty of `tvec_m`, metres.
    #[serde(default)]
    pub tvec_std_m: [f64; 3],
}

/// One-sigma uncertainties of a camera's parameters (same keys as [`Camera`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CameraStd {
    /// σ(fx), pixels.
    pub fx: f64,
    /// σ(fy), pixels.
    pub fy: f64,
    /// σ(cx), pixels.
    pub cx: f64,
    /// σ(cy), pixels.
    pub cy: f64,
    /// σ(skew), pixels (0 when fixed).
    pub skew: f64,
    /// σ of `[k1, k2, p1, p2, k3]` (0 when fixed).
    pub dist: [f64; 5],
}

/// One-sigma uncertainties of the stereo transform.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StereoStd {
    /// σ of the rotation vector cam0 → cam1, radians.
    pub rvec_rad: [f64; 3],
    /// σ of T, metres.
    #[serde(rename = "T")]
    pub t: [f64; 3],
}

/// Parameter standard deviations from the Jacobian at the solution,
/// `Cov = σ̂² (JᵀJ)⁻¹` with `σ̂² = SSR / (m − n)`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ParameterStd {
    /// Per camera.
    pub cameras: Vec<CameraStd>,
    /// Stereo transform (absent for one camera).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stereo: Option<StereoStd>,
}

/// `spacing_check` of `calib.json`: relative errors `d / spacing − 1` (dimensionless) of the
/// distances `d` between triangulated 4-neighbour dots.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpacingCheck {
    /// Mean relative error (dimensionless).
    pub mean_rel_error: f64,
    /// RMS relative error (dimensionless).
    pub rms_rel_error: f64,
    /// Number of neighbour pairs compared.
    pub pairs: usize,
}

/// The contents of `calib.json`: what `shockdic calibrate` writes and triangulation reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationFile {
    /// One or two cameras.
    pub cameras: Vec<Camera>,
    /// Pose cam0 → cam1 (absent for a single-camera calibration).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stereo: Option<StereoExtrinsics>,
    /// Overall RMS reprojection error, pixels (all cameras, all views).
    pub rms_px: f64,
    /// RMS reprojection error per camera over all views, pixels.
    #[serde(default)]
    pub camera_rms_px: Vec<f64>,
    /// Reconstruction check of a stereo calibration: the dots of every view triangulated
    /// with the result, their 4-neighbour distances against the target's spacing.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spacing_check: Option<SpacingCheck>,
    /// Per-view results, in the order of the sorted file names.
    pub views: Vec<ViewReport>,
    /// Standard deviations of the parameters.
    #[serde(default)]
    pub std: ParameterStd,
    /// Stereo angle between the optical axes, degrees (absent for one camera).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stereo_angle_deg: Option<f64>,
    /// Files skipped (incomplete or ambiguous grid), with the reason.
    #[serde(default)]
    pub skipped: Vec<String>,
    /// Weak-geometry and other warnings.
    #[serde(default)]
    pub warnings: Vec<String>,
    /// Optimizer report: termination reason and function evaluations.
    #[serde(default)]
    pub solver: String,
    /// The distortion terms that were free in the final adjustment (of k1, k2, p1, p2, k3).
    #[serde(default)]
    pub free_distortion: Vec<String>,
    /// Notes on choices the calibration made, e.g. the terms `--free-dist auto` fixed and
    /// why.
    #[serde(default)]
    pub notes: Vec<String>,
}

impl CalibrationFile {
    /// Read and validate a `calib.json`.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text, path)
    }

    /// Parse and validate `calib.json` text; `path` names the source in error messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let c: CalibrationFile = serde_json::from_str(text)
            .map_err(|e| Error::format(path, format!("not a calib.json: {e}")))?;
        if c.cameras.is_empty() || c.cameras.len() > 2 {
            return Err(Error::format(path, "`cameras` must hold 1 or 2 cameras"));
        }
        for cam in &c.cameras {
            cam.validate().map_err(|e| e.in_file(path))?;
        }
        if c.cameras.len() == 2 {
            match &c.stereo {
                None => return Err(Error::format(path, "two cameras but no `stereo` block")),
                Some(s) => {
                    s.to_pose().map_err(|e| e.in_file(path))?;
                }
            }
        }
        Ok(c)
    }

    /// Write as pretty-printed JSON.
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| Error::format(path, format!("cannot serialise: {e}")))?;
        crate::io::write_atomic(path, text)
    }

    /// The pose cam0 → cam1, if the file is a stereo calibration.
    pub fn stereo_pose(&self) -> Result<Option<Pose>> {
        self.stereo.as_ref().map(|s| s.to_pose()).transpose()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera {
            fx: 2400.0,
            fy: 2410.0,
            cx: 515.0,
            cy: 380.0,
            skew: 0.5,
            dist: [-0.25, 0.12, 0.001, -0.0008, -0.02],
            width: 1024,
            height: 768,
        }
    }

    #[test]
    fn undistort_inverts_distort() {
        let c = cam();
        for &(x, y) in &[(0.0, 0.0), (0.2, -0.15), (-0.21, 0.16), (0.05, 0.1)] {
            let p = Vector2::new(x, y);
            let back = c.undistort(c.distort(p)).unwrap();
            assert!((back - p).norm() < 1e-12, "{p:?} -> {back:?}");
        }
    }

    #[test]
    fn distort_jacobian_matches_finite_differences() {
        let c = cam();
        let p = Vector2::new(0.17, -0.11);
        let j = c.distort_jacobian(p);
        let h = 1e-7;
        for k in 0..2 {
            let mut dp = Vector2::zeros();
            dp[k] = h;
            let fd = (c.distort(p + dp) - c.distort(p - dp)) / (2.0 * h);
            assert!((fd - j.column(k)).norm() < 1e-7);
        }
    }

    #[test]
    fn undistort_reports_non_convergence() {
        // Strong negative k1 folds the polynomial over beyond r ≈ 1.3.
        let mut c = cam();
        c.dist = [-0.2, 0.0, 0.0, 0.0, 0.0];
        assert!(matches!(
            c.undistort(Vector2::new(3.0, 3.0)),
            Err(Error::NotConverged { .. })
        ));
    }

    #[test]
    fn ray_reprojects_to_the_pixel() {
        let c = cam();
        let uv = Vector2::new(900.3, 20.7);
        let ray = c.ray(uv).unwrap();
        let back = c.project(&(ray * 0.3)).unwrap();
        assert!((back - uv).norm() < 1e-9);
    }

    #[test]
    fn pose_inverse_and_compose() {
        let a = Pose::from_rvec(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.01, 0.2, -0.3));
        let id = a.compose(&a.inverse());
        assert!((id.rotation.matrix() - Matrix3::identity()).norm() < 1e-14);
        assert!(id.translation.norm() < 1e-14);
        let s = StereoExtrinsics::from_pose(&a);
        let b = s.to_pose().unwrap();
        assert!((b.rvec() - a.rvec()).norm() < 1e-12);
    }

    proptest::proptest! {
        #[test]
        fn distortion_round_trip_and_jacobian(
            k1 in -0.3f64..0.3, k2 in -0.1f64..0.1, p1 in -2e-3f64..2e-3, p2 in -2e-3f64..2e-3,
            k3 in -0.05f64..0.05, x in -0.3f64..0.3, y in -0.3f64..0.3,
        ) {
            let mut c = cam();
            c.dist = [k1, k2, p1, p2, k3];
            let p = Vector2::new(x, y);
            let back = c.undistort(c.distort(p)).unwrap();
            proptest::prop_assert!((back - p).norm() < 1e-11);
            let j = c.distort_jacobian(p);
            let h = 1e-6;
            for k in 0..2 {
                let mut dp = Vector2::zeros();
                dp[k] = h;
                let fd = (c.distort(p + dp) - c.distort(p - dp)) / (2.0 * h);
                proptest::prop_assert!((fd - j.column(k)).norm() < 1e-8);
            }
        }
    }
}
