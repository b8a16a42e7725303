//! Initial estimate (Zhang) and bundle adjustment (Levenberg–Marquardt) of one or two
//! cameras observing a planar dot grid.
//!
//! **Initialisation** per camera: a homography per view (normalised DLT), then Zhang's
//! orthogonality constraints `h1ᵀ ω h2 = 0`, `h1ᵀ ω h1 = h2ᵀ ω h2` with `ω = K⁻ᵀK⁻¹`,
//! solved for `1/fx²`, `1/fy²` with the principal point at the image centre and zero skew
//! (the reduced form OpenCV's `initIntrinsicParams2D` uses, far better conditioned than the
//! full closed form for long-focal, narrow-field cameras); the pose of each view from
//! `[r1 r2 t] ∝ K⁻¹H`, orthonormalised by SVD.
//!
//! **Bundle adjustment** minimises the sum of squared reprojection errors over every dot of
//! every view in every camera, with parameters: each camera's fx, fy, cx, cy, optional skew
//! and the free subset of `[k1, k2, p1, p2, k3]`; each view's target pose (rotation vector,
//! translation) in cam0; and for a stereo rig one rigid transform cam0 → cam1 shared by all
//! views, so cam1 sees `X_cam1 = R_s (R_v P + t_v) + T_s`. Parameters are scaled (Jacobi
//! preconditioning: each scaled parameter moves the residuals by 1 px RMS per unit at the
//! start), so one LM trust region suits focal lengths of 10⁴ px and rotations of 10⁻² rad
//! alike. The Jacobian is evaluated block-wise by central differences on the analytic
//! projection (each dot depends on ≤ 22 parameters).
//!
//! **Uncertainty**: `Cov = σ̂² (JᵀJ)⁻¹`, `σ̂² = SSR/(m − n)`, at the solution.
//!
//! ## References
//! - Zhang, Z. (2000), "A flexible new technique for camera calibration", IEEE TPAMI
//!   22(11), 1330–1334, doi:10.1109/34.888718 (eqs. 3–4 and §3.1).
//! - Moré, J. J. (1978), "The Levenberg–Marquardt algorithm: implementation and theory",
//!   Lecture Notes in Mathematics 630, 105–116 (the `levenberg-marquardt` crate's MINPACK
//!   port).
//! - Triggs, B. et al. (2000), "Bundle adjustment — a modern synthesis", LNCS 1883,
//!   298–372 (covariance from the Jacobian, gauge and conditioning).

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{storage::Owned, DMatrix, DVector, Dyn, Matrix3, Rotation3, Vector2, Vector3};

use crate::calibration::camera::{Camera, Pose};
use crate::calibration::detect::homography;
use crate::error::{Error, Result};

/// Number of parameters of one camera in the full layout: fx, fy, cx, cy, skew, k1, k2, p1, p2, k3.
pub const CAMERA_PARAMS: usize = 10;

/// Which parameters are adjusted.
#[derive(Debug, Clone, PartialEq)]
pub struct BundleConfig {
    /// Free distortion terms `[k1, k2, p1, p2, k3]`; fixed terms keep their initial value (0).
    pub free_distortion: [bool; 5],
    /// Adjust the skew (otherwise fixed at 0).
    pub free_skew: bool,
    /// Hold the principal point at its initial value (the image centre): for narrow-field
    /// cameras whose principal point the views cannot determine.
    pub fix_principal_point: bool,
    /// Largest number of residual evaluations, as a multiple of (parameters + 1).
    pub patience: usize,
    /// Relative tolerance of the LM stopping tests (ftol = xtol = gtol).
    pub tolerance: f64,
    /// Initial focal length, pixels, when Zhang's closed form is unreliable (0 = estimate).
    pub focal_guess_px: f64,
}

impl Default for BundleConfig {
    fn default() -> Self {
        BundleConfig {
            free_distortion: [true, true, true, true, false],
            free_skew: false,
            fix_principal_point: false,
            patience: 200,
            tolerance: 1e-12,
            focal_guess_px: 0.0,
        }
    }
}

impl BundleConfig {
    /// Check the configuration.
    pub fn validate(&self) -> Result<()> {
        if self.patience == 0 {
            return Err(Error::invalid("bundle.patience", "must be > 0"));
        }
        if !(self.tolerance > 0.0 && self.tolerance < 1e-2) {
            return Err(Error::invalid("bundle.tolerance", "must be in (0, 0.01)"));
        }
        if !(self.focal_guess_px >= 0.0 && self.focal_guess_px.is_finite()) {
            return Err(Error::invalid(
                "bundle.focal_guess_px",
                "must be >= 0 (0 = estimate)",
            ));
        }
        Ok(())
    }
}

/// The unknowns of the adjustment.
#[derive(Debug, Clone, PartialEq)]
pub struct BundleState {
    /// One or two cameras.
    pub cameras: Vec<Camera>,
    /// Target pose in cam0 per view (target → cam0).
    pub poses: Vec<Pose>,
    /// cam0 → cam1 for a stereo rig.
    pub stereo: Option<Pose>,
}

/// Outcome of one adjustment.
#[derive(Debug, Clone)]
pub struct BundleReport {
    /// The adjusted state.
    pub state: BundleState,
    /// Residuals `detected − projected`, `[view][camera][dot]`, pixels.
    pub residuals_px: Vec<Vec<Vec<Vector2<f64>>>>,
    /// One-sigma uncertainty of every parameter in the full layout (0 for fixed ones).
    pub std_full: Vec<f64>,
    /// Overall RMS reprojection error, pixels.
    pub rms_px: f64,
    /// LM termination reason and evaluations.
    pub solver: String,
    /// Smallest eigenvalue of the parameters' correlation matrix (near 0: near-singular).
    pub min_correlation_eigenvalue: f64,
    /// Names of the free parameters most involved in the weakest direction.
    pub weakest_direction: Vec<String>,
}

/// Which parameter a full-layout index is, for messages.
fn param_name(i: usize, ncam: usize, nview: usize) -> String {
    const CAM: [&str; CAMERA_PARAMS] =
        ["fx", "fy", "cx", "cy", "skew", "k1", "k2", "p1", "p2", "k3"];
    const POSE: [&str; 6] = ["rx", "ry", "rz", "tx", "ty", "tz"];
    if i < ncam * CAMERA_PARAMS {
        format!("cam{}.{}", i / CAMERA_PARAMS, CAM[i % CAMERA_PARAMS])
    } else if i < ncam * CAMERA_PARAMS + 6 * nview {
        let j = i - ncam * CAMERA_PARAMS;
        format!("view{}.{}", j / 6, POSE[j % 6])
    } else {
        format!(
            "stereo.{}",
            POSE[(i - ncam * CAMERA_PARAMS - 6 * nview) % 6]
        )
    }
}

fn camera_to_params(c: &Camera, out: &mut Vec<f64>) {
    out.extend_from_slice(&[c.fx, c.fy, c.cx, c.cy, c.skew]);
    out.extend_from_slice(&c.dist);
}

fn camera_from_params(p: &[f64], template: &Camera) -> Camera {
    Camera {
        fx: p[0],
        fy: p[1],
        cx: p[2],
        cy: p[3],
        skew: p[4],
        dist: [p[5], p[6], p[7], p[8], p[9]],
        width: template.width,
        height: template.height,
    }
}

fn pose_to_params(p: &Pose, out: &mut Vec<f64>) {
    let r = p.rvec();
    out.extend_from_slice(&[
        r.x,
        r.y,
        r.z,
        p.translation.x,
        p.translation.y,
        p.translation.z,
    ]);
}

fn pose_from_params(p: &[f64]) -> Pose {
    Pose::from_rvec(
        Vector3::new(p[0], p[1], p[2]),
        Vector3::new(p[3], p[4], p[5]),
    )
}

impl BundleState {
    fn to_full(&self) -> Vec<f64> {
        let mut v = Vec::new();
        for c in &self.cameras {
            camera_to_params(c, &mut v);
        }
        for p in &self.poses {
            pose_to_params(p, &mut v);
        }
        if let Some(s) = &self.stereo {
            pose_to_params(s, &mut v);
        }
        v
    }

    fn with_full(&self, v: &[f64]) -> BundleState {
        let nc = self.cameras.len();
        let cameras = (0..nc)
            .map(|i| {
                camera_from_params(
                    &v[i * CAMERA_PARAMS..(i + 1) * CAMERA_PARAMS],
                    &self.cameras[i],
                )
            })
            .collect();
        let o = nc * CAMERA_PARAMS;
        let poses = (0..self.poses.len())
            .map(|k| pose_from_params(&v[o + 6 * k..o + 6 * k + 6]))
            .collect();
        let stereo = self.stereo.map(|_| {
            let o2 = o + 6 * self.poses.len();
            pose_from_params(&v[o2..o2 + 6])
        });
        BundleState {
            cameras,
            poses,
            stereo,
        }
    }
}

/// Pixel of a target point through the model, without the in-front check (LM trial steps
/// may cross it; a clamped depth keeps the residual finite).
#[inline]
fn project_raw(cam: &Camera, x: &Vector3<f64>) -> Vector2<f64> {
    let z = if x.z.abs() < 1e-12 { 1e-12 } else { x.z };
    cam.normalized_to_pixel(cam.distort(Vector2::new(x.x / z, x.y / z)))
}

/// Observations: `obs[view][camera][dot]` pixels (full grid, row-major); a dot not seen in
/// that view and camera is NaN (it adds no residual).
pub type Observations = Vec<Vec<Vec<Vector2<f64>>>>;

struct Problem<'a> {
    pts: &'a [Vector3<f64>],
    obs: &'a Observations,
    template: BundleState,
    full: Vec<f64>,
    free: Vec<usize>,
    scale: Vec<f64>,
    theta: DVector<f64>,
}

impl Problem<'_> {
    fn nres(&self) -> usize {
        2 * self.pts.len() * self.obs.len() * self.template.cameras.len()
    }

    fn seen(&self, v: usize, c: usize, d: usize) -> bool {
        let o = self.obs[v][c][d];
        o.x.is_finite() && o.y.is_finite()
    }

    fn current_full(&self, theta: &DVector<f64>) -> Vec<f64> {
        let mut f = self.full.clone();
        for (k, &i) in self.free.iter().enumerate() {
            f[i] = theta[k] * self.scale[k];
        }
        f
    }

    fn residuals_of(&self, full: &[f64]) -> DVector<f64> {
        let st = self.template.with_full(full);
        let mut r = DVector::zeros(self.nres());
        let mut k = 0;
        for (v, pose) in st.poses.iter().enumerate() {
            for (c, cam) in st.cameras.iter().enumerate() {
                let p = if c == 0 {
                    *pose
                } else {
                    st.stereo.unwrap_or_default().compose(pose)
                };
                for (d, x) in self.pts.iter().enumerate() {
                    if !self.seen(v, c, d) {
                        k += 2;
                        continue;
                    }
                    let uv = project_raw(cam, &p.apply(x));
                    let e = uv - self.obs[v][c][d];
                    r[k] = e.x;
                    r[k + 1] = e.y;
                    k += 2;
                }
            }
        }
        r
    }

    /// Jacobian (rows: residuals, columns: free parameters, in raw units).
    fn jacobian_raw(&self, full: &[f64]) -> DMatrix<f64> {
        let nc = self.template.cameras.len();
        let nv = self.template.poses.len();
        let st = self.template.with_full(full);
        let mut col_of = vec![usize::MAX; full.len()];
        for (k, &i) in self.free.iter().enumerate() {
            col_of[i] = k;
        }
        // Step per raw parameter: 1e-4 scaled units.
        let step: Vec<f64> = {
            let mut s = vec![0.0; full.len()];
            for (k, &i) in self.free.iter().enumerate() {
                s[i] = 1e-4 * self.scale[k];
            }
            s
        };
        let perturbed = |offset: usize, n: usize| -> Vec<(usize, Vec<f64>, Vec<f64>, f64)> {
            (offset..offset + n)
                .filter(|&i| col_of[i] != usize::MAX)
                .map(|i| {
                    let mut a = full[offset..offset + n].to_vec();
                    let mut b = a.clone();
                    a[i - offset] += step[i];
                    b[i - offset] -= step[i];
                    (col_of[i], a, b, 2.0 * step[i])
                })
                .collect()
        };
        let mut jac = DMatrix::zeros(self.nres(), self.free.len());
        let so = nc * CAMERA_PARAMS + 6 * nv;
        let stereo_pert: Vec<(usize, Pose, Pose, f64)> = if st.stereo.is_some() {
            perturbed(so, 6)
                .into_iter()
                .map(|(c, a, b, h)| (c, pose_from_params(&a), pose_from_params(&b), h))
                .collect()
        } else {
            Vec::new()
        };
        let cam_pert: Vec<Vec<(usize, Camera, Camera, f64)>> = (0..nc)
            .map(|c| {
                perturbed(c * CAMERA_PARAMS, CAMERA_PARAMS)
                    .into_iter()
                    .map(|(k, a, b, h)| {
                        (
                            k,
                            camera_from_params(&a, &st.cameras[c]),
                            camera_from_params(&b, &st.cameras[c]),
                            h,
                        )
                    })
                    .collect()
            })
            .collect();
        let stereo = st.stereo.unwrap_or_default();
        let mut row = 0;
        for (v, pose) in st.poses.iter().enumerate() {
            let pose_pert: Vec<(usize, Pose, Pose, f64)> = perturbed(nc * CAMERA_PARAMS + 6 * v, 6)
                .into_iter()
                .map(|(c, a, b, h)| (c, pose_from_params(&a), pose_from_params(&b), h))
                .collect();
            for (c, cam) in st.cameras.iter().enumerate() {
                let to_cam = |p: &Pose, s: &Pose| if c == 0 { *p } else { s.compose(p) };
                let full_pose = to_cam(pose, &stereo);
                let pose_p: Vec<(usize, Pose, Pose, f64)> = pose_pert
                    .iter()
                    .map(|(k, a, b, h)| (*k, to_cam(a, &stereo), to_cam(b, &stereo), *h))
                    .collect();
                let stereo_p: Vec<(usize, Pose, Pose, f64)> = if c == 0 {
                    Vec::new()
                } else {
                    stereo_pert
                        .iter()
                        .map(|(k, a, b, h)| (*k, a.compose(pose), b.compose(pose), *h))
                        .collect()
                };
                for (d, x) in self.pts.iter().enumerate() {
                    if !self.seen(v, c, d) {
                        row += 2;
                        continue;
                    }
                    let xc = full_pose.apply(x);
                    for (k, ca, cb, h) in &cam_pert[c] {
                        let d = (project_raw(ca, &xc) - project_raw(cb, &xc)) / *h;
                        jac[(row, *k)] = d.x;
                        jac[(row + 1, *k)] = d.y;
                    }
                    for (k, pa, pb, h) in pose_p.iter().chain(stereo_p.iter()) {
                        let d =
                            (project_raw(cam, &pa.apply(x)) - project_raw(cam, &pb.apply(x))) / *h;
                        jac[(row, *k)] = d.x;
                        jac[(row + 1, *k)] = d.y;
                    }
                    row += 2;
                }
            }
        }
        jac
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.theta.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.theta.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let r = self.residuals_of(&self.current_full(&self.theta));
        r.iter().all(|v| v.is_finite()).then_some(r)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let mut j = self.jacobian_raw(&self.current_full(&self.theta));
        for (k, s) in self.scale.iter().enumerate() {
            j.column_mut(k).scale_mut(*s);
        }
        j.iter().all(|v| v.is_finite()).then_some(j)
    }
}

/// Adjust `init` to the observations `obs[view][camera][dot]` of the target points `pts`.
///
/// Fails with [`Error::NotConverged`] unless the LM terminates on its ftol/xtol/gtol tests
/// (or reports that no further improvement is possible in floating point, which happens
/// when the residuals are at the rounding level).
pub fn adjust(
    pts: &[Vector3<f64>],
    obs: &Observations,
    init: &BundleState,
    cfg: &BundleConfig,
) -> Result<BundleReport> {
    cfg.validate()?;
    let nc = init.cameras.len();
    let nv = init.poses.len();
    if obs.len() != nv
        || obs
            .iter()
            .any(|o| o.len() != nc || o.iter().any(|c| c.len() != pts.len()))
    {
        return Err(Error::invalid(
            "bundle",
            "observations do not match views × cameras × dots",
        ));
    }
    if (nc == 2) != init.stereo.is_some() {
        return Err(Error::invalid(
            "bundle",
            "a stereo pose is needed exactly when there are two cameras",
        ));
    }
    let full = init.to_full();
    let mut free = Vec::new();
    for c in 0..nc {
        let o = c * CAMERA_PARAMS;
        free.extend([o, o + 1]);
        if !cfg.fix_principal_point {
            free.extend([o + 2, o + 3]);
        }
        if cfg.free_skew {
            free.push(o + 4);
        }
        for (k, &f) in cfg.free_distortion.iter().enumerate() {
            if f {
                free.push(o + 5 + k);
            }
        }
    }
    free.extend(nc * CAMERA_PARAMS..full.len());
    let nres = 2 * obs
        .iter()
        .flatten()
        .flatten()
        .filter(|o| o.x.is_finite() && o.y.is_finite())
        .count();
    if nres <= free.len() {
        return Err(Error::invalid(
            "bundle",
            "fewer residuals than parameters; add views",
        ));
    }
    let mut prob = Problem {
        pts,
        obs,
        template: init.clone(),
        full: full.clone(),
        free: free.clone(),
        scale: vec![1.0; free.len()],
        theta: DVector::from_iterator(free.len(), free.iter().map(|&i| full[i])),
    };
    // Jacobi scaling from the initial Jacobian.
    let j0 = prob.jacobian_raw(&full);
    let m = nres as f64;
    for k in 0..free.len() {
        let rms = j0.column(k).norm() / m.sqrt();
        prob.scale[k] = if rms > 0.0 && rms.is_finite() {
            1.0 / rms
        } else {
            1.0
        };
        prob.theta[k] = full[free[k]] / prob.scale[k];
    }
    let lm = LevenbergMarquardt::new()
        .with_tol(cfg.tolerance)
        .with_patience(cfg.patience);
    let (prob, report) = lm.minimize(prob);
    let solver = format!(
        "levenberg-marquardt: {:?} after {} evaluations, objective {:.6e}",
        report.termination, report.number_of_evaluations, report.objective_function
    );
    let ok = report.termination.was_successful()
        || matches!(
            report.termination,
            levenberg_marquardt::TerminationReason::NoImprovementPossible(_)
        );
    if !ok {
        return Err(Error::NotConverged {
            solver: "bundle adjustment (Levenberg–Marquardt)".into(),
            iterations: report.number_of_evaluations,
            detail: format!(
                "{:?}, objective {:.6e}",
                report.termination, report.objective_function
            ),
        });
    }
    let full_sol = prob.current_full(&prob.theta);
    let state = init.with_full(&full_sol);
    let r = prob.residuals_of(&full_sol);
    let ssr = r.norm_squared();
    let rms_px = (ssr / (nres as f64 / 2.0)).sqrt();
    let mut residuals_px = vec![vec![vec![Vector2::zeros(); pts.len()]; nc]; nv];
    let mut k = 0;
    for (v, rv) in residuals_px.iter_mut().enumerate() {
        for (c, rc) in rv.iter_mut().enumerate() {
            for (d, e) in rc.iter_mut().enumerate() {
                // detected − projected (NaN where not seen)
                *e = if prob.seen(v, c, d) {
                    -Vector2::new(r[k], r[k + 1])
                } else {
                    Vector2::new(f64::NAN, f64::NAN)
                };
                k += 2;
            }
        }
    }
    // Covariance from the scaled Jacobian (better conditioned), mapped back.
    let mut js = prob.jacobian_raw(&full_sol);
    for (k, s) in prob.scale.iter().enumerate() {
        js.column_mut(k).scale_mut(*s);
    }
    let jtj = js.transpose() * &js;
    let dof = (nres - free.len()) as f64;
    let sigma2 = ssr / dof;
    let mut std_full = vec![0.0; full.len()];
    let mut min_eig = 0.0;
    let mut weakest = Vec::new();
    let svd = jtj.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let cov = svd
        .pseudo_inverse(smax * 1e-15)
        .map_err(|e| Error::invalid("bundle covariance", e.to_string()))?;
    for (k, &i) in free.iter().enumerate() {
        std_full[i] = (sigma2 * cov[(k, k)]).max(0.0).sqrt() * prob.scale[k];
    }
    // Correlation matrix and its weakest direction.
    let d: Vec<f64> = (0..free.len())
        .map(|k| cov[(k, k)].max(1e-300).sqrt())
        .collect();
    let corr = DMatrix::from_fn(free.len(), free.len(), |a, b| cov[(a, b)] / (d[a] * d[b]));
    let eig = corr.symmetric_eigen();
    if let Some((imin, &ev)) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
    {
        min_eig = ev;
        let v = eig.eigenvectors.column(imin);
        let mut comps: Vec<(f64, usize)> =
            v.iter().enumerate().map(|(k, x)| (x.abs(), k)).collect();
        comps.sort_by(|a, b| b.0.total_cmp(&a.0));
        weakest = comps
            .iter()
            .take(3)
            .map(|&(_, k)| param_name(free[k], nc, nv))
            .collect();
    }
    Ok(BundleReport {
        state,
        residuals_px,
        std_full,
        rms_px,
        solver,
        min_correlation_eigenvalue: min_eig,
        weakest_direction: weakest,
    })
}

/// Zhang's initial intrinsics (principal point at the centre, zero skew) and per-view
/// poses for one camera from its views' dot centres. `pts` are target-plane points (z = 0).
pub fn initial_camera(
    pts: &[Vector3<f64>],
    views: &[&Vec<Vector2<f64>>],
    width: usize,
    height: usize,
    focal_guess_px: f64,
) -> Result<(Camera, Vec<Pose>)> {
    let plane: Vec<Vector2<f64>> = pts.iter().map(|p| Vector2::new(p.x, p.y)).collect();
    let hs: Vec<Matrix3<f64>> = views
        .iter()
        .map(|v| {
            // Only the dots seen in this view (NaN marks the others).
            let (src, dst): (Vec<Vector2<f64>>, Vec<Vector2<f64>>) = plane
                .iter()
                .zip(v.iter())
                .filter(|(_, q)| q.x.is_finite() && q.y.is_finite())
                .map(|(p, q)| (*p, *q))
                .unzip();
            homography(&src, &dst)
                .ok_or_else(|| Error::invalid("calibration", "degenerate view: no homography"))
        })
        .collect::<Result<_>>()?;
    let cx = (width as f64 - 1.0) / 2.0;
    let cy = (height as f64 - 1.0) / 2.0;
    let tc = Matrix3::new(1.0, 0.0, -cx, 0.0, 1.0, -cy, 0.0, 0.0, 1.0);
    let (fx, fy) = if focal_guess_px > 0.0 {
        (focal_guess_px, focal_guess_px)
    } else {
        // Rows: [h1x h2x, h1y h2y] · [a, b] = −h1z h2z ; [h1x²−h2x², h1y²−h2y²] · [a, b] = −(h1z² − h2z²)
        let mut a = DMatrix::zeros(2 * hs.len(), 2);
        let mut b = DVector::zeros(2 * hs.len());
        for (i, h) in hs.iter().enumerate() {
            let g = tc * h;
            let g = g / g.column(0).norm().max(g.column(1).norm());
            let (h1, h2) = (g.column(0), g.column(1));
            a[(2 * i, 0)] = h1.x * h2.x;
            a[(2 * i, 1)] = h1.y * h2.y;
            b[2 * i] = -h1.z * h2.z;
            a[(2 * i + 1, 0)] = h1.x * h1.x - h2.x * h2.x;
            a[(2 * i + 1, 1)] = h1.y * h1.y - h2.y * h2.y;
            b[2 * i + 1] = -(h1.z * h1.z - h2.z * h2.z);
        }
        let sol = a
            .clone()
            .svd(true, true)
            .solve(&b, 1e-300)
            .map_err(|e| Error::invalid("calibration", e.to_string()))?;
        if sol[0] > 0.0 && sol[1] > 0.0 {
            (1.0 / sol[0].sqrt(), 1.0 / sol[1].sqrt())
        } else {
            // Fall back to one focal length (square pixels).
            let a1 =
                DVector::from_iterator(a.nrows(), (0..a.nrows()).map(|r| a[(r, 0)] + a[(r, 1)]));
            let s = a1.dot(&b) / a1.norm_squared();
            if s.is_nan() || s <= 0.0 {
                return Err(Error::invalid(
                    "calibration",
                    "Zhang's initialisation found no positive focal length (views too fronto-parallel?); \
                     set a focal length guess",
                ));
            }
            (1.0 / s.sqrt(), 1.0 / s.sqrt())
        }
    };
    let cam = Camera {
        fx,
        fy,
        cx,
        cy,
        skew: 0.0,
        dist: [0.0; 5],
        width,
        height,
    };
    let kinv = cam
        .k_matrix()
        .try_inverse()
        .ok_or_else(|| Error::invalid("camera", "singular K"))?;
    let poses = hs.iter().map(|h| pose_from_homography(&kinv, h)).collect();
    Ok((cam, poses))
}

/// Pose of the target plane from its homography: `[r1 r2 t] ∝ K⁻¹H` (Zhang 2000, §3.1).
pub fn pose_from_homography(kinv: &Matrix3<f64>, h: &Matrix3<f64>) -> Pose {
    let m = kinv * h;
    let mut lambda = 2.0 / (m.column(0).norm() + m.column(1).norm());
    if m[(2, 2)] * lambda < 0.0 {
        lambda = -lambda;
    }
    let r1 = m.column(0) * lambda;
    let r2 = m.column(1) * lambda;
    let r3 = r1.cross(&r2);
    let t = m.column(2) * lambda;
    let q = Matrix3::from_columns(&[r1, r2, r3]);
    let svd = q.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return Pose::identity();
    };
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        let mut u2 = u;
        u2.column_mut(2).neg_mut();
        r = u2 * vt;
    }
    Pose {
        rotation: Rotation3::from_matrix_unchecked(r),
        translation: t,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn jacobian_matches_residual_differences() {
        // Independent check: the scatter of block-wise derivatives equals a brute-force
        // finite difference of the whole residual vector.
        let pts: Vec<Vector3<f64>> = (0..9)
            .map(|i| Vector3::new((i % 3) as f64 * 0.01, (i / 3) as f64 * 0.01, 0.0))
            .collect();
        let mut cam = Camera::pinhole(1000.0, 1010.0, 640, 480);
        cam.dist = [-0.1, 0.02, 0.001, 0.002, 0.0];
        let poses = vec![Pose::from_rvec(
            Vector3::new(0.2, -0.1, 0.05),
            Vector3::new(-0.01, -0.01, 0.3),
        )];
        let stereo = Pose::from_rvec(Vector3::new(0.0, -0.2, 0.0), Vector3::new(0.05, 0.0, 0.01));
        let st = BundleState {
            cameras: vec![cam, cam],
            poses,
            stereo: Some(stereo),
        };
        let obs: Observations = vec![vec![vec![Vector2::zeros(); 9]; 2]];
        let full = st.to_full();
        let free: Vec<usize> = (0..full.len())
            .filter(|&i| i % CAMERA_PARAMS != 9 || i >= 20)
            .collect();
        let prob = Problem {
            pts: &pts,
            obs: &obs,
            template: st.clone(),
            full: full.clone(),
            free: free.clone(),
            scale: vec![1.0; free.len()],
            theta: DVector::zeros(free.len()),
        };
        let j = prob.jacobian_raw(&full);
        for (k, &i) in free.iter().enumerate() {
            let h = 1e-4 * full[i].abs().max(0.1);
            let mut a = full.clone();
            let mut b = full.clone();
            a[i] += h;
            b[i] -= h;
            let fd = (prob.residuals_of(&a) - prob.residuals_of(&b)) / (2.0 * h);
            let err = (fd - j.column(k)).norm() / (j.column(k).norm() + 1e-9);
            assert!(err < 1e-5, "param {} rel err {err}", param_name(i, 2, 1));
        }
    }

    #[test]
    fn adjust_recovers_exact_parameters_from_perfect_observations() {
        // Exact projections of a 7×7 grid in 6 views of a stereo rig; start 2 % off in f,
        // 5 px off in the principal point, with zero distortion and perturbed poses.
        let pts: Vec<Vector3<f64>> = (0..49)
            .map(|i| Vector3::new((i % 7) as f64 * 0.003, (i / 7) as f64 * 0.003, 0.0))
            .collect();
        let mut c0 = Camera::pinhole(2400.0, 2395.0, 1024, 768);
        c0.cx += 7.0;
        c0.dist = [-0.2, 0.08, 0.0005, -0.0003, 0.0];
        let mut c1 = c0;
        c1.fx = 2410.0;
        c1.cy -= 4.0;
        let stereo = Pose::from_rvec(
            Vector3::new(0.01, -0.27, 0.005),
            Vector3::new(0.02, 0.001, 0.003),
        );
        let poses: Vec<Pose> = (0..6)
            .map(|k| {
                let a = k as f64;
                Pose::from_rvec(
                    Vector3::new(0.4 * (a * 1.3).sin(), 0.4 * (a * 0.7).cos(), 0.1 * a),
                    Vector3::new(-0.009, -0.009, 0.08 + 0.004 * a),
                )
            })
            .collect();
        let truth = BundleState {
            cameras: vec![c0, c1],
            poses: poses.clone(),
            stereo: Some(stereo),
        };
        let obs: Observations = poses
            .iter()
            .map(|p| {
                [*p, stereo.compose(p)]
                    .iter()
                    .zip([c0, c1])
                    .map(|(q, c)| {
                        pts.iter()
                            .map(|x| c.project(&q.apply(x)).unwrap())
                            .collect()
                    })
                    .collect()
            })
            .collect();
        let mut init = truth.clone();
        for c in init.cameras.iter_mut() {
            c.fx *= 1.02;
            c.fy *= 1.02;
            c.cx += 5.0;
            c.dist = [0.0; 5];
        }
        for p in init.poses.iter_mut() {
            *p = Pose::from_rvec(
                p.rvec() + Vector3::new(0.01, -0.01, 0.005),
                p.translation * 1.01,
            );
        }
        let rep = adjust(&pts, &obs, &init, &BundleConfig::default()).unwrap();
        assert!(rep.rms_px < 1e-6, "rms {}", rep.rms_px);
        for (e, t) in rep.state.cameras.iter().zip(&truth.cameras) {
            assert!(
                (e.fx / t.fx - 1.0).abs() < 1e-7 && (e.cx - t.cx).abs() < 1e-4,
                "{e:?} vs {t:?}"
            );
            assert!((e.dist[0] - t.dist[0]).abs() < 1e-6);
        }
        let s = rep.state.stereo.unwrap();
        assert!((s.rvec() - stereo.rvec()).norm() < 1e-8);
        assert!((s.translation - stereo.translation).norm() < 1e-9);
    }
}
