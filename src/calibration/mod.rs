//! Stereo (or single-camera) calibration from images of a planar dot grid.
//!
//! ```text
//! DIR/cam0/*.tif, DIR/cam1/*.tif ─► detect (sub-pixel dot centres, grid numbering)
//!     ─► bundle::initial_camera (Zhang, per camera) ─► bundle::adjust (per camera)
//!     ─► stereo::initial_stereo ─► bundle::adjust (joint, one rigid cam0→cam1)
//!     ─► perspective-bias correction of the centroids, re-adjust ─► calib.json
//! ```
//! Views are paired across cameras by sorted file name. A view whose grid is incomplete or
//! ambiguous in any camera is skipped with a warning naming the file. The result reports
//! per-view and overall RMS reprojection error, every dot's residual, every parameter's
//! standard deviation, and warnings when the geometry is weak (few views, few tilted views,
//! a near-singular parameter combination).

pub mod bundle;
pub mod camera;
mod debug;
pub mod detect;
pub mod stereo;
pub mod target;

use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::{Vector2, Vector3};

use crate::error::{Error, Result};
use crate::io::{Frame, FrameStack};

pub use bundle::{BundleConfig, BundleState};
pub use camera::{CalibrationFile, Camera, Pose, StereoExtrinsics};
pub use detect::DetectConfig;
pub use target::Target;

use camera::{CameraStd, ParameterStd, StereoStd, ViewReport};

/// Settings of [`calibrate`].
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationConfig {
    /// Number of cameras, 1 or 2.
    pub cameras: usize,
    /// Dot detection.
    pub detect: DetectConfig,
    /// Free parameters and solver settings.
    pub bundle: BundleConfig,
    /// Passes of centroid perspective-bias correction (each re-runs the adjustment).
    pub bias_iterations: usize,
    /// Fewest usable views.
    pub min_views: usize,
    /// A view counts as tilted when its target normal is at least this far from cam0's
    /// optical axis, degrees.
    pub tilted_deg: f64,
    /// Warn when fewer views than this are tilted.
    pub min_tilted_views: usize,
    /// Warn when fewer views than this are used (weak but solvable).
    pub recommended_views: usize,
    /// Warn when the smallest eigenvalue of the parameter correlation matrix is below this.
    pub singular_eigenvalue: f64,
    /// Warn when σ(f)/f exceeds this.
    pub max_focal_rel_std: f64,
    /// Warn when a free distortion term's one-sigma effect at the image corner exceeds
    /// this, pixels.
    pub max_distortion_std_px: f64,
    /// Show an indicatif progress bar (detection per view, then the adjustment stages).
    pub show_progress: bool,
    /// `--free-dist auto`: start from `bundle.free_distortion`; while a free term is not
    /// determined — its value within 3 σ of zero in every camera — fix the least determined
    /// one at 0 and adjust again. The terms fixed, and why, go to `notes`.
    pub auto_distortion: bool,
    /// Write a PNG per view and camera into this folder: detected dots, their indices, the
    /// residuals ×100, or why the view was refused (`--debug-images DIR`).
    pub debug_images: Option<PathBuf>,
    /// Hollow-marker targets: fewest numbered dots per image for a view to be used.
    pub min_view_dots: usize,
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        CalibrationConfig {
            cameras: 2,
            detect: DetectConfig::default(),
            bundle: BundleConfig::default(),
            bias_iterations: 2,
            min_views: 3,
            tilted_deg: 10.0,
            min_tilted_views: 3,
            recommended_views: 6,
            singular_eigenvalue: 1e-7,
            max_focal_rel_std: 2e-3,
            max_distortion_std_px: 0.1,
            show_progress: false,
            auto_distortion: false,
            debug_images: None,
            min_view_dots: 12,
        }
    }
}

impl CalibrationConfig {
    /// Check the configuration.
    pub fn validate(&self) -> Result<()> {
        if !(1..=2).contains(&self.cameras) {
            return Err(Error::invalid("cameras", "must be 1 or 2"));
        }
        if self.min_views < 3 {
            return Err(Error::invalid("min_views", "must be at least 3"));
        }
        self.detect.validate()?;
        self.bundle.validate()
    }
}

/// One view: its name (cam0's file) and one frame per camera.
#[derive(Debug, Clone)]
pub struct ViewImages {
    /// Name shown in reports and warnings (the file name).
    pub name: String,
    /// One frame per camera.
    pub frames: Vec<Frame>,
}

/// Dot centres of one view: its name and, per camera, the numbered centres (or why the
/// grid was not found).
#[derive(Debug, Clone)]
pub struct ViewPoints {
    /// Name of the view (file name).
    pub name: String,
    /// Per camera: row-major dot centres in pixels, or the reason of failure.
    pub points: Vec<std::result::Result<Vec<Vector2<f64>>, String>>,
}

/// Detect the grid in every frame of every view.
pub fn detect_views(views: &[ViewImages], target: &Target, cfg: &DetectConfig) -> Vec<ViewPoints> {
    detect_views_with_progress(views, target, cfg, &ProgressBar::hidden())
}

fn detect_views_with_progress(
    views: &[ViewImages],
    target: &Target,
    cfg: &DetectConfig,
    pb: &ProgressBar,
) -> Vec<ViewPoints> {
    use rayon::prelude::*;
    views
        .par_iter()
        .inspect(|_| pb.inc(1))
        .map(|v| ViewPoints {
            name: v.name.clone(),
            points: v
                .frames
                .iter()
                .map(|f| {
                    detect::detect_grid(f, target, cfg)
                        .map(|g| g.centres_px)
                        .map_err(|e| e.to_string())
                })
                .collect(),
        })
        .collect()
}

/// Calibrate from images (see the module docs).
pub fn calibrate(
    views: &[ViewImages],
    target: &Target,
    cfg: &CalibrationConfig,
) -> Result<CalibrationFile> {
    cfg.validate()?;
    target.validate()?;
    let mut sizes = Vec::new();
    for c in 0..cfg.cameras {
        let mut size = None;
        for v in views {
            let f = v.frames.get(c).ok_or_else(|| {
                Error::invalid(
                    "calibration",
                    format!("view {} has no image for camera {c}", v.name),
                )
            })?;
            match size {
                None => size = Some((f.width, f.height)),
                Some((w, h)) if (w, h) != (f.width, f.height) => {
                    return Err(Error::FrameSizeMismatch {
                        path: PathBuf::from(&v.name),
                        expected_w: w,
                        expected_h: h,
                        got_w: f.width,
                        got_h: f.height,
                    })
                }
                _ => {}
            }
        }
        sizes.push(size.ok_or_else(|| Error::invalid("calibration", "no views"))?);
    }
    let pb = progress_bar(cfg.show_progress, views.len() as u64, "detecting dots");
    if target.is_hollow() {
        use rayon::prelude::*;
        let det: Vec<Vec<detect::HollowDetection>> = views
            .par_iter()
            .inspect(|_| pb.inc(1))
            .map(|v| {
                v.frames
                    .iter()
                    .take(cfg.cameras)
                    .map(|f| detect::detect_hollow(f, target, &cfg.detect))
                    .collect::<Result<Vec<_>>>()
            })
            .collect::<Result<_>>()?;
        pb.finish_and_clear();
        let (model, pts) = hollow_points(views, &det, target);
        let result = calibrate_model(&pts, &sizes, &model, cfg);
        if let Some(dir) = &cfg.debug_images {
            let overlays: Vec<Vec<debug::Overlay>> = det
                .iter()
                .map(|vd| {
                    vd.iter()
                        .map(|d| debug::Overlay {
                            blobs: d
                                .blobs
                                .iter()
                                .map(|b| (b.dot.centre_px, b.hollow))
                                .collect(),
                            numbered: match &d.grid {
                                Ok(g) => g
                                    .indices
                                    .iter()
                                    .copied()
                                    .zip(g.centres_px.iter().copied())
                                    .collect(),
                                Err(_) => Vec::new(),
                            },
                            refused: d.grid.as_ref().err().cloned(),
                        })
                        .collect()
                })
                .collect();
            debug::write_all(dir, views, &overlays, result.as_ref().ok(), &model.labels)?;
        }
        return result;
    }
    let pts = detect_views_with_progress(views, target, &cfg.detect, &pb);
    pb.finish_and_clear();
    let model = DotModel::from_target(target);
    let result = calibrate_model(&pts, &sizes, &model, cfg);
    if let Some(dir) = &cfg.debug_images {
        let overlays: Vec<Vec<debug::Overlay>> = views
            .iter()
            .zip(&pts)
            .map(|(v, vp)| {
                v.frames
                    .iter()
                    .zip(&vp.points)
                    .map(|(f, p)| debug::Overlay {
                        blobs: detect::detect_dots(f, target.dark_dots, &cfg.detect)
                            .unwrap_or_default()
                            .iter()
                            .map(|d| (d.centre_px, false))
                            .collect(),
                        numbered: match p {
                            Ok(c) => model
                                .labels
                                .iter()
                                .copied()
                                .zip(c.iter().copied())
                                .collect(),
                            Err(_) => Vec::new(),
                        },
                        refused: p.as_ref().err().cloned(),
                    })
                    .collect()
            })
            .collect();
        debug::write_all(dir, views, &overlays, result.as_ref().ok(), &model.labels)?;
    }
    result
}

/// The dots the adjustment works on: target-frame points, their diameters and `(i, j)`
/// labels, on a rectangular block of the grid (row-major, `cols` wide).
#[derive(Debug, Clone)]
struct DotModel {
    points: Vec<Vector3<f64>>,
    diameters: Vec<f64>,
    labels: Vec<[i64; 2]>,
    cols: usize,
    spacing: f64,
    /// Hollow-marker form: views list only their seen dots, with labels.
    partial: bool,
}

impl DotModel {
    fn from_target(t: &Target) -> Self {
        DotModel {
            points: t.points(),
            diameters: (0..t.len()).map(|d| t.diameter_of(d)).collect(),
            labels: (0..t.len())
                .map(|d| [(d % t.cols) as i64, (d / t.cols) as i64])
                .collect(),
            cols: t.cols,
            spacing: t.spacing,
            partial: false,
        }
    }

    fn len(&self) -> usize {
        self.points.len()
    }
}

/// The block of the hollow-marker grid every numbered dot of every view falls in, and each
/// view's centres on it (NaN for dots not seen); refused images carry their reason.
fn hollow_points(
    views: &[ViewImages],
    det: &[Vec<detect::HollowDetection>],
    target: &Target,
) -> (DotModel, Vec<ViewPoints>) {
    let (mut imin, mut imax, mut jmin, mut jmax) = (0i64, 0i64, 0i64, 0i64);
    for g in det.iter().flatten().filter_map(|d| d.grid.as_ref().ok()) {
        for ij in &g.indices {
            imin = imin.min(ij[0]);
            imax = imax.max(ij[0]);
            jmin = jmin.min(ij[1]);
            jmax = jmax.max(ij[1]);
        }
    }
    let cols = (imax - imin + 1) as usize;
    let rows = (jmax - jmin + 1) as usize;
    let (xo, yo) = target.marker_offsets();
    let (outer, _) = target.hollow_marker_diameters();
    let mut model = DotModel {
        points: Vec::with_capacity(rows * cols),
        diameters: Vec::with_capacity(rows * cols),
        labels: Vec::with_capacity(rows * cols),
        cols,
        spacing: target.spacing,
        partial: true,
    };
    for r in 0..rows {
        for c in 0..cols {
            let ij = [imin + c as i64, jmin + r as i64];
            model.points.push(Vector3::new(
                ij[0] as f64 * target.spacing,
                ij[1] as f64 * target.spacing,
                0.0,
            ));
            let marker = ij == [0, 0] || ij == [xo, 0] || ij == [0, yo];
            model
                .diameters
                .push(if marker { outer } else { target.dot_diameter });
            model.labels.push(ij);
        }
    }
    let pts = views
        .iter()
        .zip(det)
        .map(|(v, vd)| ViewPoints {
            name: v.name.clone(),
            points: vd
                .iter()
                .map(|d| match &d.grid {
                    Ok(g) => {
                        let mut out = vec![Vector2::new(f64::NAN, f64::NAN); rows * cols];
                        for (ij, p) in g.indices.iter().zip(&g.centres_px) {
                            let k = (ij[1] - jmin) as usize * cols + (ij[0] - imin) as usize;
                            out[k] = *p;
                        }
                        Ok(out)
                    }
                    Err(e) => Err(e.clone()),
                })
                .collect(),
        })
        .collect();
    (model, pts)
}

/// Calibrate from detected dot centres; `sizes[camera] = (width, height)`.
pub fn calibrate_points(
    views: &[ViewPoints],
    sizes: &[(usize, usize)],
    target: &Target,
    cfg: &CalibrationConfig,
) -> Result<CalibrationFile> {
    calibrate_model(views, sizes, &DotModel::from_target(target), cfg)
}

fn calibrate_model(
    views: &[ViewPoints],
    sizes: &[(usize, usize)],
    model: &DotModel,
    cfg: &CalibrationConfig,
) -> Result<CalibrationFile> {
    cfg.validate()?;
    let nc = cfg.cameras;
    if sizes.len() != nc {
        return Err(Error::invalid(
            "calibration",
            "one image size per camera is needed",
        ));
    }
    let mut skipped = Vec::new();
    let mut names = Vec::new();
    let mut raw: bundle::Observations = Vec::new();
    for v in views {
        let mut per_cam = Vec::with_capacity(nc);
        let mut why = Vec::new();
        for c in 0..nc {
            let seen = |p: &Vec<Vector2<f64>>| p.iter().filter(|q| q.x.is_finite()).count();
            match v.points.get(c) {
                Some(Ok(p))
                    if p.len() == model.len()
                        && (!model.partial || seen(p) >= cfg.min_view_dots) =>
                {
                    per_cam.push(p.clone())
                }
                Some(Ok(p)) if p.len() == model.len() => why.push(format!(
                    "cam{c}: only {} dots numbered, need {}",
                    seen(p),
                    cfg.min_view_dots
                )),
                Some(Ok(p)) => why.push(format!(
                    "cam{c}: {} dots, expected {}",
                    p.len(),
                    model.len()
                )),
                Some(Err(e)) => why.push(format!("cam{c}: {e}")),
                None => why.push(format!("cam{c}: no image")),
            }
        }
        if why.is_empty() {
            names.push(v.name.clone());
            raw.push(per_cam);
        } else {
            skipped.push(format!("{}: skipped ({})", v.name, why.join("; ")));
        }
    }
    if raw.len() < cfg.min_views {
        return Err(Error::invalid(
            "calibration",
            format!(
                "only {} usable view(s) of {} (need at least {}); {}",
                raw.len(),
                views.len(),
                cfg.min_views,
                if skipped.is_empty() {
                    "add views".to_string()
                } else {
                    skipped.join(" | ")
                }
            ),
        ));
    }
    if nc == 2 {
        check_handedness(&names, &raw, model)?;
    }
    let stages = nc as u64 + 1 + cfg.bias_iterations as u64;
    let pb = progress_bar(cfg.show_progress, stages, "bundle adjustment");
    let mut run = cfg.clone();
    let (mut report, mut corrected) = adjust_views(&raw, model, sizes, &run, &pb)?;
    let mut notes = Vec::new();
    if cfg.auto_distortion {
        for _ in 0..5 {
            let weak = undetermined_terms(&report, &run);
            if weak.is_empty() {
                break;
            }
            for (k, why) in weak {
                run.bundle.free_distortion[k] = false;
                notes.push(format!(
                    "--free-dist auto fixed {} at 0: {why}",
                    DISTORTION_TERMS[k]
                ));
            }
            pb.inc_length(stages);
            (report, corrected) = adjust_views(&raw, model, sizes, &run, &pb)?;
        }
    }
    pb.finish_and_clear();
    let mut file = build_file(&names, skipped, &report, &run, model);
    file.spacing_check = spacing_check(&corrected, &report.state, model)?;
    notes.append(&mut file.notes);
    file.notes = notes;
    Ok(file)
}

/// Names of the distortion coefficients, in `Camera::dist` order.
pub const DISTORTION_TERMS: [&str; 5] = ["k1", "k2", "p1", "p2", "k3"];

/// One-sigma and value effects of each distortion term at the image corner, px, per camera:
/// `(σ_px, value_px)` for k1, k2, p1, p2, k3.
fn distortion_effects(rep: &bundle::BundleReport) -> Vec<[(f64, f64); 5]> {
    rep.state
        .cameras
        .iter()
        .enumerate()
        .map(|(c, cam)| {
            let o = c * bundle::CAMERA_PARAMS;
            let (w, h) = (cam.width as f64 - 1.0, cam.height as f64 - 1.0);
            let r = [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]
                .iter()
                .map(|&(x, y)| ((x - cam.cx) / cam.fx).hypot((y - cam.cy) / cam.fy))
                .fold(0.0, f64::max);
            let effect = [r.powi(3), r.powi(5), 3.0 * r * r, 3.0 * r * r, r.powi(7)];
            let mut out = [(0.0, 0.0); 5];
            for k in 0..5 {
                out[k] = (
                    rep.std_full[o + 5 + k] * effect[k] * cam.fx,
                    cam.dist[k].abs() * effect[k] * cam.fx,
                );
            }
            out
        })
        .collect()
}

/// The free distortion term the views determine least, if it is not determined (see
/// [`CalibrationConfig::auto_distortion`]), with the reason in words: the term whose
/// largest significance over the cameras (value / σ, both as effects at the image corner)
/// is the smallest, when that is below 3.
fn undetermined_terms(rep: &bundle::BundleReport, cfg: &CalibrationConfig) -> Vec<(usize, String)> {
    let effects = distortion_effects(rep);
    let mut worst: Option<(usize, f64)> = None;
    for k in (0..5).filter(|&k| cfg.bundle.free_distortion[k]) {
        let z = effects
            .iter()
            .map(|e| {
                if e[k].0 > 0.0 {
                    e[k].1 / e[k].0
                } else {
                    f64::INFINITY
                }
            })
            .fold(0.0, f64::max);
        if z < 3.0 && worst.is_none_or(|(_, zw)| z < zw) {
            worst = Some((k, z));
        }
    }
    worst
        .map(|(k, z)| {
            let per_cam: Vec<String> = effects
                .iter()
                .enumerate()
                .map(|(c, e)| format!("cam{c} {:.3} ± {:.3} px", e[k].1, e[k].0))
                .collect();
            (
                k,
                format!(
                    "its effect at the image corner ({}) is within {z:.1} σ of zero: these views do \
                     not determine it",
                    per_cam.join(", ")
                ),
            )
        })
        .into_iter()
        .collect()
}

/// Zhang per camera, single-camera adjustments, the joint adjustment, then the bias passes.
fn adjust_views(
    raw: &bundle::Observations,
    model: &DotModel,
    sizes: &[(usize, usize)],
    cfg: &CalibrationConfig,
    pb: &ProgressBar,
) -> Result<(bundle::BundleReport, bundle::Observations)> {
    let nc = cfg.cameras;
    let tpts = &model.points[..];
    // Per camera: Zhang, then a single-camera adjustment.
    let mut mono = Vec::with_capacity(nc);
    for c in 0..nc {
        let vs: Vec<&Vec<Vector2<f64>>> = raw.iter().map(|v| &v[c]).collect();
        let (cam, poses) =
            bundle::initial_camera(tpts, &vs, sizes[c].0, sizes[c].1, cfg.bundle.focal_guess_px)?;
        let obs: bundle::Observations = raw.iter().map(|v| vec![v[c].clone()]).collect();
        let st = BundleState {
            cameras: vec![cam],
            poses,
            stereo: None,
        };
        let rep = bundle::adjust(tpts, &obs, &st, &cfg.bundle)?;
        mono.push(rep.state);
        pb.inc(1);
    }
    let mut state = if nc == 2 {
        let s = stereo::initial_stereo(&mono[0].poses, &mono[1].poses)?;
        BundleState {
            cameras: vec![mono[0].cameras[0], mono[1].cameras[0]],
            poses: mono[0].poses.clone(),
            stereo: Some(s),
        }
    } else {
        mono[0].clone()
    };
    let mut report = bundle::adjust(tpts, raw, &state, &cfg.bundle)?;
    state = report.state.clone();
    pb.inc(1);
    let mut corrected = raw.clone();
    for _ in 0..cfg.bias_iterations {
        corrected = correct_bias(raw, &state, model)?;
        report = bundle::adjust(tpts, &corrected, &state, &cfg.bundle)?;
        state = report.state.clone();
        pb.inc(1);
    }
    Ok((report, corrected))
}

/// Whether the numbered grid appears mirrored (negative handedness) in an image: the sign
/// of the target-plane → image homography's Jacobian at the seen dots' mean.
fn is_mirrored(pts: &[Vector2<f64>], model: &DotModel) -> bool {
    let (src, dst): (Vec<Vector2<f64>>, Vec<Vector2<f64>>) = model
        .points
        .iter()
        .zip(pts)
        .filter(|(_, q)| q.x.is_finite() && q.y.is_finite())
        .map(|(p, q)| (Vector2::new(p.x, p.y), *q))
        .unzip();
    let Some(h) = detect::homography(&src, &dst) else {
        return false;
    };
    let m = src.iter().sum::<Vector2<f64>>() / src.len().max(1) as f64;
    let s = model.spacing;
    let map = |p: Vector2<f64>| {
        let q = h * Vector3::new(p.x, p.y, 1.0);
        Vector2::new(q.x / q.z, q.y / q.z)
    };
    let o = map(m);
    (map(m + Vector2::new(s, 0.0)) - o).perp(&(map(m + Vector2::new(0.0, s)) - o)) < 0.0
}

/// Both cameras must see the grid with the same handedness: a rigid transform cannot map a
/// direct view onto a mirrored one (one camera behind a mirror is a left-handed camera,
/// which this model does not represent). Both cameras mirrored is fine.
fn check_handedness(names: &[String], raw: &bundle::Observations, model: &DotModel) -> Result<()> {
    let differ: Vec<&str> = names
        .iter()
        .zip(raw)
        .filter(|(_, v)| is_mirrored(&v[0], model) != is_mirrored(&v[1], model))
        .map(|(n, _)| n.as_str())
        .collect();
    if differ.is_empty() {
        return Ok(());
    }
    Err(Error::invalid(
        "calibration",
        format!(
            "cam1 sees the grid mirrored relative to cam0 in {} of {} views (e.g. {}): one camera \
             looks through a mirror; flip that camera's images left-right before calibrating (a \
             left-handed camera is not supported), or view the target through the mirror in both",
            differ.len(),
            names.len(),
            differ[0]
        ),
    ))
}

fn progress_bar(show: bool, len: u64, msg: &'static str) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template("{msg:>18} [{bar:30}] {pos}/{len} {elapsed}") {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(msg);
    pb
}

/// Subtract each dot's centroid bias (Heikkilä 2000) predicted by the current estimate.
fn correct_bias(
    raw: &bundle::Observations,
    st: &BundleState,
    model: &DotModel,
) -> Result<bundle::Observations> {
    let tpts = &model.points;
    let stereo = st.stereo.unwrap_or_default();
    raw.iter()
        .zip(&st.poses)
        .map(|(v, pose)| {
            v.iter()
                .enumerate()
                .map(|(c, pts)| {
                    let p = if c == 0 { *pose } else { stereo.compose(pose) };
                    pts.iter()
                        .enumerate()
                        .map(|(d, uv)| {
                            if !uv.x.is_finite() {
                                return Ok(*uv);
                            }
                            let b = detect::centroid_bias_px(
                                &st.cameras[c],
                                &p,
                                &tpts[d],
                                model.diameters[d] / 2.0,
                            )
                            .ok_or_else(|| {
                                Error::invalid("calibration", "a dot projects behind the camera")
                            })?;
                            Ok(uv - b)
                        })
                        .collect()
                })
                .collect()
        })
        .collect()
}

/// Triangulate every view's dots seen by both cameras with the calibration and compare the
/// distances of 4-neighbours with the spacing (`None` for one camera).
fn spacing_check(
    obs: &bundle::Observations,
    st: &BundleState,
    model: &DotModel,
) -> Result<Option<camera::SpacingCheck>> {
    let Some(stereo) = st.stereo else {
        return Ok(None);
    };
    let tri = crate::triangulation::Triangulator::new(
        st.cameras[0],
        st.cameras[1],
        stereo,
        crate::triangulation::TriangulationConfig {
            max_reprojection_px: f64::INFINITY,
            ..Default::default()
        },
    )?;
    let (mut n, mut sum, mut sum2) = (0usize, 0.0, 0.0);
    let cols = model.cols;
    for v in obs {
        let x: Vec<Option<Vector3<f64>>> = v[0]
            .iter()
            .zip(&v[1])
            .map(|(a, b)| {
                if a.x.is_finite() && b.x.is_finite() {
                    tri.triangulate(*a, *b, None).ok().map(|p| p.position_m)
                } else {
                    None
                }
            })
            .collect();
        for d in 0..x.len() {
            let Some(p) = x[d] else { continue };
            let right = (d % cols + 1 < cols).then(|| d + 1);
            let down = (d + cols < x.len()).then(|| d + cols);
            for q in [right, down].into_iter().flatten() {
                if let Some(pq) = x[q] {
                    let e = (pq - p).norm() / model.spacing - 1.0;
                    n += 1;
                    sum += e;
                    sum2 += e * e;
                }
            }
        }
    }
    if n == 0 {
        return Ok(None);
    }
    Ok(Some(camera::SpacingCheck {
        mean_rel_error: sum / n as f64,
        rms_rel_error: (sum2 / n as f64).sqrt(),
        pairs: n,
    }))
}

fn build_file(
    names: &[String],
    skipped: Vec<String>,
    rep: &bundle::BundleReport,
    cfg: &CalibrationConfig,
    model: &DotModel,
) -> CalibrationFile {
    let seen = |e: &&Vector2<f64>| e.x.is_finite();
    let st = &rep.state;
    let nc = st.cameras.len();
    let nv = st.poses.len();
    let mut views = Vec::with_capacity(nv);
    for (v, name) in names.iter().enumerate() {
        let rms: Vec<f64> = rep.residuals_px[v]
            .iter()
            .map(|r| {
                let k = r.iter().filter(seen).count().max(1);
                (r.iter().filter(seen).map(|e| e.norm_squared()).sum::<f64>() / k as f64).sqrt()
            })
            .collect();
        let rv = st.poses[v].rvec();
        let o = nc * bundle::CAMERA_PARAMS + 6 * v;
        let po = &rep.std_full[o..o + 6];
        let t = st.poses[v].translation;
        views.push(ViewReport {
            file: name.clone(),
            rms_px: rms,
            residuals_px: rep.residuals_px[v]
                .iter()
                .map(|r| r.iter().filter(seen).map(|e| [e.x, e.y]).collect())
                .collect(),
            dots: if model.partial {
                rep.residuals_px[v]
                    .iter()
                    .map(|r| {
                        r.iter()
                            .zip(&model.labels)
                            .filter(|(e, _)| e.x.is_finite())
                            .map(|(_, l)| *l)
                            .collect()
                    })
                    .collect()
            } else {
                Vec::new()
            },
            rvec_rad: [rv.x, rv.y, rv.z],
            tvec_m: [t.x, t.y, t.z],
            rvec_std_rad: [po[0], po[1], po[2]],
            tvec_std_m: [po[3], po[4], po[5]],
        });
    }
    let s = &rep.std_full;
    let cams_std: Vec<CameraStd> = (0..nc)
        .map(|c| {
            let o = c * bundle::CAMERA_PARAMS;
            CameraStd {
                fx: s[o],
                fy: s[o + 1],
                cx: s[o + 2],
                cy: s[o + 3],
                skew: s[o + 4],
                dist: [s[o + 5], s[o + 6], s[o + 7], s[o + 8], s[o + 9]],
            }
        })
        .collect();
    let so = nc * bundle::CAMERA_PARAMS + 6 * nv;
    let stereo_std = st.stereo.map(|_| StereoStd {
        rvec_rad: [s[so], s[so + 1], s[so + 2]],
        t: [s[so + 3], s[so + 4], s[so + 5]],
    });
    // Weak geometry.
    let mut warnings = Vec::new();
    if nv < cfg.recommended_views {
        warnings.push(format!(
            "weak geometry: only {nv} views; at least {} well-tilted views are recommended",
            cfg.recommended_views
        ));
    }
    let tilts: Vec<f64> = st
        .poses
        .iter()
        .map(|p| {
            (p.rotation * Vector3::z())
                .z
                .abs()
                .clamp(0.0, 1.0)
                .acos()
                .to_degrees()
        })
        .collect();
    let tilted = tilts.iter().filter(|&&t| t >= cfg.tilted_deg).count();
    if tilted < cfg.min_tilted_views {
        warnings.push(format!(
            "weak geometry: only {tilted} view(s) tilted by {}° or more (max tilt {:.1}°); focal length and \
             target distance are poorly separated — add views tilted by 20–40°",
            cfg.tilted_deg,
            tilts.iter().cloned().fold(0.0, f64::max)
        ));
    }
    // The correlation eigenvalue is scale-free: it says parameters are strongly correlated,
    // not that any is poorly known. At a narrow field of view the focal length and the target
    // distance are separated only by the views' tilts and stay correlated however many views
    // there are (1.7° field: 7e-10 … 5e-9 with 6 to 16 views up to 40°), yet with enough
    // tilted views each focal length is known to σ/f below `max_focal_rel_std`, and the
    // correlated errors compensate in triangulation. Then it is a note, not a warning.
    let focal_determined = st
        .cameras
        .iter()
        .zip(&cams_std)
        .all(|(cam, sd)| (sd.fx / cam.fx).max(sd.fy / cam.fy) <= cfg.max_focal_rel_std);
    let mut notes = Vec::new();
    if rep.min_correlation_eigenvalue < cfg.singular_eigenvalue {
        let m = format!(
            "near-singular parameters (smallest correlation eigenvalue {:.2e}, mostly {})",
            rep.min_correlation_eigenvalue,
            rep.weakest_direction.join(", ")
        );
        // Only the focal length – distance combination (view and stereo translations and
        // rotations); one with the principal point or a distortion term is a real weakness.
        let scale_like = rep.min_correlation_eigenvalue > 0.0
            && rep.weakest_direction.iter().all(|n| {
                let p = n.rsplit('.').next().unwrap_or("");
                matches!(p, "tx" | "ty" | "tz" | "rx" | "ry" | "rz" | "fx" | "fy")
            });
        if scale_like
            && focal_determined
            && nv >= cfg.recommended_views
            && tilted >= cfg.min_tilted_views
        {
            notes.push(format!(
                "{m}: strongly correlated, but every focal length is determined to σ/f ≤ {:.1e} \
                 (focal length and target distance are separated by the tilts alone at a narrow \
                 field of view; their errors compensate in triangulation)",
                cfg.max_focal_rel_std
            ));
        } else {
            warnings.push(format!("weak geometry: {m}"));
        }
    }
    for (c, (cam, sd)) in st.cameras.iter().zip(&cams_std).enumerate() {
        let rel = (sd.fx / cam.fx).max(sd.fy / cam.fy);
        if rel > cfg.max_focal_rel_std {
            warnings.push(format!(
                "weak geometry: cam{c} focal length uncertain (σ/f = {:.2e} > {:.1e})",
                rel, cfg.max_focal_rel_std
            ));
        }
    }
    // A free distortion term whose one-sigma effect at the image corner is large is not
    // determined by the views (typically k2/k3 of a narrow-field camera).
    for (c, e) in distortion_effects(rep).iter().enumerate() {
        let (cam, sd) = (&st.cameras[c], &cams_std[c]);
        for k in 0..5 {
            let sigma_px = e[k].0;
            if cfg.bundle.free_distortion[k] && sigma_px > cfg.max_distortion_std_px {
                warnings.push(format!(
                    "weak geometry: cam{c} {} is poorly determined ({:.3e} ± {:.1e}, ±{:.3} px at the \
                     image corner); consider fixing it (--free-dist without {})",
                    DISTORTION_TERMS[k], cam.dist[k], sd.dist[k], sigma_px, DISTORTION_TERMS[k]
                ));
            }
        }
    }
    CalibrationFile {
        cameras: st.cameras.clone(),
        stereo: st.stereo.as_ref().map(StereoExtrinsics::from_pose),
        rms_px: rep.rms_px,
        camera_rms_px: (0..nc)
            .map(|c| {
                let e: Vec<&Vector2<f64>> = rep
                    .residuals_px
                    .iter()
                    .flat_map(|v| v[c].iter())
                    .filter(seen)
                    .collect();
                (e.iter().map(|r| r.norm_squared()).sum::<f64>() / e.len().max(1) as f64).sqrt()
            })
            .collect(),
        spacing_check: None,
        views,
        std: ParameterStd {
            cameras: cams_std,
            stereo: stereo_std,
        },
        stereo_angle_deg: st.stereo.as_ref().map(stereo::stereo_angle_deg),
        skipped,
        warnings,
        solver: rep.solver.clone(),
        free_distortion: (0..5)
            .filter(|&k| cfg.bundle.free_distortion[k])
            .map(|k| DISTORTION_TERMS[k].to_string())
            .collect(),
        notes,
    }
}

/// Read `DIR/cam0/*` (and `DIR/cam1/*` for two cameras), paired by sorted (natural
/// order) file name, through [`crate::io::FrameStack`], which checks that every image of a
/// camera is readable and of the same size, naming the offending file.
pub fn read_views(dir: &Path, cameras: usize) -> Result<Vec<ViewImages>> {
    read_views_in(dir, cameras, None)
}

/// [`read_views`] in either folder layout of [`crate::io::layout`]: `cam0/`, `cam1/`, or one
/// folder whose files carry the camera suffixes `suffix` (detected when `None` and there is
/// no `cam0/`).
pub fn read_views_in(
    dir: &Path,
    cameras: usize,
    suffix: Option<&[String; 2]>,
) -> Result<Vec<ViewImages>> {
    let stacks: Vec<FrameStack> = if cameras == 2 {
        crate::io::camera_stacks(dir, suffix)?.into()
    } else {
        vec![crate::io::camera_stack(dir, 0, suffix)?]
    };
    for (c, st) in stacks.iter().enumerate().skip(1) {
        if st.len() != stacks[0].len() {
            return Err(Error::format(
                dir.join(format!("cam{c}")),
                format!(
                    "{} views but cam0 has {}; views are paired by sorted file name",
                    st.len(),
                    stacks[0].len()
                ),
            ));
        }
    }
    let mut views = Vec::with_capacity(stacks[0].len());
    for i in 0..stacks[0].len() {
        let frames = stacks
            .iter()
            .map(|s| s.frame(i))
            .collect::<Result<Vec<_>>>()?;
        let name = stacks[0]
            .paths()
            .get(i)
            .and_then(|p| p.file_name())
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| stacks[0].label(i));
        views.push(ViewImages { name, frames });
    }
    Ok(views)
}

/// `shockdic calibrate`: read the folder, detect, calibrate.
pub fn calibrate_dir(
    dir: &Path,
    target: &Target,
    cfg: &CalibrationConfig,
) -> Result<CalibrationFile> {
    let views = read_views(dir, cfg.cameras)?;
    calibrate(&views, target, cfg)
}
