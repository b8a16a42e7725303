//! Rendered views of a dot-grid calibration target, with exact geometry.
//!
//! Each pixel is supersampled (`supersample × supersample` points); every subsample is
//! mapped through the inverse camera model (pixel → undistorted ray) and intersected with
//! the target plane at its pose, and counts as "dot" when it lands inside a dot. The image
//! therefore carries the exact perspective and distortion of the camera model, with no image
//! interpolation. Pixels whose footprint on the target is far from every dot edge are
//! decided from their centre alone. Then, in order: Gaussian blur (optics), vignetting and
//! a linear light gradient (illumination), seeded Gaussian noise, quantisation to the bit
//! depth.
//!
//! Also: a converging stereo rig, and seeded random target poses that keep the whole grid in
//! view of every camera.

use nalgebra::{Rotation3, Unit, Vector2, Vector3};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;

use super::photometry::gaussian_blur_truncated;
use crate::calibration::camera::{Camera, Pose};
use crate::calibration::target::Target;
use crate::calibration::ViewImages;
use crate::error::{Error, Result};
use crate::io::Frame;

/// How a view is rendered.
#[derive(Debug, Clone, PartialEq)]
pub struct DotsRenderConfig {
    /// Subsamples per pixel along each axis (8 → 64 per pixel).
    pub supersample: usize,
    /// Background (target surface) level, fraction of full scale.
    pub background: f64,
    /// Dot level, fraction of full scale.
    pub dot_level: f64,
    /// Gaussian blur sigma, pixels (0 = none).
    pub blur_sigma_px: f64,
    /// Relative light loss in the image corners, `I · (1 − v · r²/r_corner²)`.
    pub vignetting: f64,
    /// Relative light change from left to right edge (uneven lighting).
    pub light_gradient: f64,
    /// Gaussian noise sigma, fraction of full scale (0.01 = 1 %).
    pub noise_sigma: f64,
    /// Bits per sample of the output.
    pub bit_depth: u8,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for DotsRenderConfig {
    fn default() -> Self {
        DotsRenderConfig {
            supersample: 8,
            background: 0.8,
            dot_level: 0.15,
            blur_sigma_px: 0.8,
            vignetting: 0.2,
            light_gradient: 0.1,
            noise_sigma: 0.01,
            bit_depth: 8,
            seed: 1,
        }
    }
}

impl DotsRenderConfig {
    /// Check the configuration.
    pub fn validate(&self) -> Result<()> {
        if self.supersample == 0 || self.supersample > 64 {
            return Err(Error::invalid("supersample", "must be 1 … 64"));
        }
        if !(1..=16).contains(&self.bit_depth) {
            return Err(Error::invalid("bit_depth", "must be 1 … 16"));
        }
        if self.blur_sigma_px < 0.0 || self.noise_sigma < 0.0 {
            return Err(Error::invalid("blur/noise", "must be >= 0"));
        }
        Ok(())
    }
}

/// Index range `(i0, i1, j0, j1)` of a hollow-marker target's printed grid: `cols × rows`
/// dots centred on the markers' L, or `None` (unbounded: the plate fills every view) when
/// rows/cols are not given.
pub fn hollow_extent(target: &Target) -> Option<(i64, i64, i64, i64)> {
    if target.rows == 0 || target.cols == 0 {
        return None;
    }
    let (xo, yo) = target.marker_offsets();
    let i0 = -((target.cols as i64 - 1 - xo) / 2);
    let j0 = -((target.rows as i64 - 1 - yo) / 2);
    Some((
        i0,
        i0 + target.cols as i64 - 1,
        j0,
        j0 + target.rows as i64 - 1,
    ))
}

/// Hollow-marker form of [`dot_at`]: equal dots on the (bounded or unbounded) grid, the
/// three markers rings.
fn hollow_dot_at(target: &Target, p: &Vector3<f64>) -> (bool, f64) {
    let s = target.spacing;
    let mut i = (p.x / s).round();
    let mut j = (p.y / s).round();
    if let Some((i0, i1, j0, j1)) = hollow_extent(target) {
        i = i.clamp(i0 as f64, i1 as f64);
        j = j.clamp(j0 as f64, j1 as f64);
    }
    let d = ((p.x - i * s).powi(2) + (p.y - j * s).powi(2)).sqrt();
    let (xo, yo) = target.marker_offsets();
    let ij = (i as i64, j as i64);
    if ij == (0, 0) || ij == (xo, 0) || ij == (0, yo) {
        let (outer, hole) = target.hollow_marker_diameters();
        let (ro, rh) = (outer / 2.0, hole / 2.0);
        return (d < ro && d >= rh, (d - ro).abs().min((d - rh).abs()));
    }
    let rad = target.dot_diameter / 2.0;
    (d < rad, (d - rad).abs())
}

/// Fraction of the target that is dot at target-plane point `p` (0 or 1), and the distance
/// from `p` to the nearest dot edge, metres.
fn dot_at(target: &Target, p: &Vector3<f64>) -> (bool, f64) {
    if target.is_hollow() {
        return hollow_dot_at(target, p);
    }
    let s = target.spacing;
    let c = (p.x / s).round();
    let r = (p.y / s).round();
    if c < 0.0 || r < 0.0 || c >= target.cols as f64 || r >= target.rows as f64 {
        // Outside the grid: distance to the nearest grid dot's edge is large enough that
        // a conservative answer ("far") only matters near the border dots.
        let cc = c.clamp(0.0, target.cols as f64 - 1.0);
        let rr = r.clamp(0.0, target.rows as f64 - 1.0);
        let idx = rr as usize * target.cols + cc as usize;
        let d = ((p.x - cc * s).powi(2) + (p.y - rr * s).powi(2)).sqrt();
        let rad = target.diameter_of(idx) / 2.0;
        return (d < rad, (d - rad).abs());
    }
    let idx = r as usize * target.cols + c as usize;
    let rad = target.diameter_of(idx) / 2.0;
    let d = ((p.x - c * s).powi(2) + (p.y - r * s).powi(2)).sqrt();
    (d < rad, (d - rad).abs())
}

/// Ray (undistorted normalised coordinates) through pixel `uv`, Newton started at `guess`.
fn pixel_ray(
    camera: &Camera,
    uv: Vector2<f64>,
    guess: Option<Vector2<f64>>,
) -> Option<Vector2<f64>> {
    let pd = camera.pixel_to_normalized(uv);
    match guess {
        Some(g) => camera.undistort_from(pd, g).ok(),
        None => camera.undistort(pd).ok(),
    }
}

/// Target-plane point on the ray `n` (undistorted normalised coordinates), or `None` when
/// the ray misses the plane.
fn plane_point(
    pose: &Pose,
    inv: &Pose,
    normal: &Vector3<f64>,
    n: Vector2<f64>,
) -> Option<Vector3<f64>> {
    let d = Vector3::new(n.x, n.y, 1.0);
    let den = normal.dot(&d);
    if den.abs() < 1e-15 {
        return None;
    }
    let s = normal.dot(&pose.translation) / den;
    if s <= 0.0 {
        return None;
    }
    Some(inv.apply(&(d * s)))
}

/// Render one view of `target` at `pose` (target → camera) seen by `camera`.
pub fn render_view(
    camera: &Camera,
    pose: &Pose,
    target: &Target,
    cfg: &DotsRenderConfig,
    seed: u64,
) -> Result<Frame> {
    cfg.validate()?;
    camera.validate()?;
    target.validate()?;
    let (w, h) = (camera.width, camera.height);
    let inv = pose.inverse();
    let normal = pose.rotation * Vector3::z();
    let ns = cfg.supersample;
    let (bg, dot) = if target.dark_dots {
        (cfg.background, cfg.dot_level)
    } else {
        (cfg.dot_level, cfg.background)
    };
    // Target-plane point of every pixel centre, with one extra column and row for the
    // footprint of the last pixels.
    let (gw, gh) = (w + 1, h + 1);
    let mut rays: Vec<Option<Vector2<f64>>> = vec![None; gw * gh];
    rays.par_chunks_mut(gw).enumerate().for_each(|(y, row)| {
        let mut guess = None;
        for (x, out) in row.iter_mut().enumerate() {
            *out = pixel_ray(camera, Vector2::new(x as f64, y as f64), guess);
            guess = *out;
        }
    });
    let grid: Vec<Option<Vector3<f64>>> = rays
        .par_iter()
        .map(|n| n.and_then(|n| plane_point(pose, &inv, &normal, n)))
        .collect();
    // Coverage of each pixel by dots, 0 … 1.
    let mut cover = vec![0.0f64; w * h];
    cover.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, out) in row.iter_mut().enumerate() {
            let uv = Vector2::new(x as f64, y as f64);
            let Some(p) = grid[y * gw + x] else {
                continue;
            };
            let (inside, edge) = dot_at(target, &p);
            // Footprint of the pixel on the target (one pixel step in u and v): the whole
            // pixel lies within `foot` of its centre's plane point.
            let foot = match (grid[y * gw + x + 1], grid[(y + 1) * gw + x]) {
                (Some(a), Some(b)) => (a - p).norm().max((b - p).norm()),
                _ => f64::INFINITY,
            };
            if edge > foot {
                *out = if inside { 1.0 } else { 0.0 };
                continue;
            }
            let mut hits = 0usize;
            for j in 0..ns {
                for i in 0..ns {
                    let off = Vector2::new(
                        (i as f64 + 0.5) / ns as f64 - 0.5,
                        (j as f64 + 0.5) / ns as f64 - 0.5,
                    );
                    let q = pixel_ray(camera, uv + off, rays[y * gw + x])
                        .and_then(|n| plane_point(pose, &inv, &normal, n));
                    if let Some(q) = q {
                        if dot_at(target, &q).0 {
                            hits += 1;
                        }
                    }
                }
            }
            *out = hits as f64 / (ns * ns) as f64;
        }
    });
    let mut img: Vec<f64> = cover.iter().map(|c| bg + (dot - bg) * c).collect();
    if cfg.blur_sigma_px > 0.0 {
        // The kernel is cut at 3 σ here (4 σ in the speckle frames' optics).
        gaussian_blur_truncated(&mut img, w, h, cfg.blur_sigma_px, 3.0, true);
    }
    // Illumination.
    let (xc, yc) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let rc2 = xc * xc + yc * yc;
    let full = ((1u32 << cfg.bit_depth) - 1) as f64;
    let mut rng =
        Xoshiro256PlusPlus::seed_from_u64(cfg.seed ^ seed.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let normal_dist = Normal::new(0.0, cfg.noise_sigma.max(0.0))
        .map_err(|e| Error::invalid("noise_sigma", e.to_string()))?;
    let mut frame = Frame::zeros(w, h, cfg.bit_depth);
    for y in 0..h {
        for x in 0..w {
            let r2 = ((x as f64 - xc).powi(2) + (y as f64 - yc).powi(2)) / rc2.max(1.0);
            let light = (1.0 - cfg.vignetting * r2)
                * (1.0 + cfg.light_gradient * ((x as f64 - xc) / (w as f64).max(1.0)));
            let mut v = img[y * w + x] * light;
            if cfg.noise_sigma > 0.0 {
                v += normal_dist.sample(&mut rng);
            }
            frame.data[y * w + x] = (v * full).round().clamp(0.0, full) as f32;
        }
    }
    Ok(frame)
}

/// A converging stereo rig: cam1 is cam0 rotated by `stereo_angle_deg` about the vertical
/// axis through the working point `(0, 0, distance_m)` of cam0, so both optical axes meet
/// there. Returns the pose cam0 → cam1 (`X_cam1 = R · X_cam0 + T`).
pub fn converging_rig(distance_m: f64, stereo_angle_deg: f64) -> Pose {
    let a = stereo_angle_deg.to_radians();
    let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), a);
    let c1 = Vector3::new(-distance_m * a.sin(), 0.0, distance_m * (1.0 - a.cos()));
    let r = ry.inverse();
    Pose {
        rotation: r,
        translation: -(r * c1),
    }
}

/// How random target poses are drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseSampling {
    /// Largest tilt of the target out of the fronto-parallel plane, degrees.
    pub max_tilt_deg: f64,
    /// Smallest tilt, degrees.
    pub min_tilt_deg: f64,
    /// Largest in-plane rotation, degrees.
    pub max_roll_deg: f64,
    /// Working point (grid centre's mean position) in cam0, metres.
    pub centre_m: Vector3<f64>,
    /// Random shift of the grid centre, metres (x, y, z half-ranges).
    pub jitter_m: Vector3<f64>,
    /// Seen from behind (a transparent target): every image is mirrored.
    pub from_behind: bool,
    /// Dots must stay this far inside every image, pixels.
    pub margin_px: f64,
    /// Seed.
    pub seed: u64,
}

/// Draw `n` random target poses (target → cam0) keeping every dot in view of every camera;
/// `cameras` holds each camera with its pose from cam0 (identity for cam0 itself).
pub fn random_poses(
    target: &Target,
    cameras: &[(Camera, Pose)],
    n: usize,
    s: &PoseSampling,
) -> Result<Vec<Pose>> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(s.seed);
    let (pts, centre) = if target.is_hollow() {
        // The dots that must be in view: the whole printed grid, or (unbounded) the
        // markers' L with one pitch around it.
        let (xo, yo) = target.marker_offsets();
        let (i0, i1, j0, j1) = hollow_extent(target).unwrap_or((-1, xo + 1, -1, yo + 1));
        let sp = target.spacing;
        let pts: Vec<Vector3<f64>> = (j0..=j1)
            .flat_map(|j| (i0..=i1).map(move |i| Vector3::new(i as f64 * sp, j as f64 * sp, 0.0)))
            .collect();
        let c = Vector3::new(
            (i0 + i1) as f64 * sp / 2.0,
            (j0 + j1) as f64 * sp / 2.0,
            0.0,
        );
        (pts, c)
    } else {
        let c = Vector3::new(
            (target.cols as f64 - 1.0) * target.spacing / 2.0,
            (target.rows as f64 - 1.0) * target.spacing / 2.0,
            0.0,
        );
        (target.points(), c)
    };
    let mut out = Vec::with_capacity(n);
    let mut attempts = 0usize;
    while out.len() < n {
        attempts += 1;
        if attempts > 20_000 * n.max(1) {
            return Err(Error::invalid(
                "pose sampling",
                "could not place the whole grid in view of every camera; reduce tilts or grid size",
            ));
        }
        let phi = rng.random_range(0.0..std::f64::consts::TAU);
        let tilt = rng
            .random_range(s.min_tilt_deg..=s.max_tilt_deg.max(s.min_tilt_deg))
            .to_radians();
        let roll = rng
            .random_range(-s.max_roll_deg..=s.max_roll_deg)
            .to_radians();
        let axis = Unit::new_normalize(Vector3::new(phi.cos(), phi.sin(), 0.0));
        let mut r = Rotation3::from_axis_angle(&axis, tilt)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), roll);
        if s.from_behind {
            r *= Rotation3::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI);
        }
        let j = Vector3::new(
            rng.random_range(-1.0..=1.0) * s.jitter_m.x,
            rng.random_range(-1.0..=1.0) * s.jitter_m.y,
            rng.random_range(-1.0..=1.0) * s.jitter_m.z,
        );
        let c = s.centre_m + j;
        let pose = Pose {
            rotation: r,
            translation: c - r * centre,
        };
        let ok = cameras.iter().all(|(cam, rel)| {
            let p = rel.compose(&pose);
            pts.iter().all(|x| {
                cam.project(&p.apply(x))
                    .is_some_and(|uv| cam.contains(uv, s.margin_px))
            })
        });
        if ok {
            out.push(pose);
        }
    }
    Ok(out)
}

/// Render every pose in every camera: `cameras[c] = (camera, pose cam0 → camera c)`.
/// Views are named `view_000.tif`, `view_001.tif`, …; each frame gets its own noise seed.
pub fn render_views(
    cameras: &[(Camera, Pose)],
    poses: &[Pose],
    target: &Target,
    cfg: &DotsRenderConfig,
) -> Result<Vec<ViewImages>> {
    poses
        .iter()
        .enumerate()
        .map(|(v, pose)| {
            let frames = cameras
                .iter()
                .enumerate()
                .map(|(c, (cam, rel))| {
                    render_view(
                        cam,
                        &rel.compose(pose),
                        target,
                        cfg,
                        (v * cameras.len() + c) as u64,
                    )
                })
                .collect::<Result<Vec<_>>>()?;
            Ok(ViewImages {
                name: format!("view_{v:03}.tif"),
                frames,
            })
        })
        .collect()
}

/// A stereo rig with its pose sampling: what the calibration tests and benches render.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoRig {
    /// Each camera with its pose from cam0 (identity for cam0).
    pub cameras: Vec<(Camera, Pose)>,
    /// How target poses are drawn.
    pub sampling: PoseSampling,
}

/// The study's rig, approximately: two 400×250 cameras with ≈ 13,800 px focal length (a
/// 300 mm lens on the HPV-X2), 15.6° stereo angle, mild distortion, ≈ 95 µm/px at 1.3 m
/// (a little coarser than the study's 68–74 µm/px so the whole 9×9 grid stays in view at
/// ±35° tilt).
pub fn study_like_rig(seed: u64) -> StereoRig {
    let d = 1.3;
    let cam0 = Camera {
        fx: 13800.0,
        fy: 13795.0,
        cx: 203.2,
        cy: 121.7,
        skew: 0.0,
        dist: [0.3, 0.0, 0.0, 0.0, 0.0],
        width: 400,
        height: 250,
    };
    let cam1 = Camera {
        fx: 13760.0,
        fy: 13768.0,
        cx: 196.5,
        cy: 127.9,
        skew: 0.0,
        dist: [-0.2, 0.0, 0.0, 0.0, 0.0],
        width: 400,
        height: 250,
    };
    StereoRig {
        cameras: vec![(cam0, Pose::identity()), (cam1, converging_rig(d, 15.6))],
        sampling: PoseSampling {
            max_tilt_deg: 35.0,
            min_tilt_deg: 0.0,
            max_roll_deg: 5.0,
            centre_m: Vector3::new(0.0, 0.0, d),
            jitter_m: Vector3::new(0.003, 0.0015, 0.03),
            from_behind: false,
            margin_px: 10.0,
            seed,
        },
    }
}

/// A moderate rig: 1024×768, fx ≈ 2400 px, stronger distortion (≈ 12 px at the corners),
/// 15.6° stereo angle, ≈ 29 µm/px at 70 mm.
pub fn moderate_rig(seed: u64) -> StereoRig {
    let d = 0.07;
    let cam0 = Camera {
        fx: 2400.0,
        fy: 2398.0,
        cx: 515.3,
        cy: 380.1,
        skew: 0.0,
        dist: [-0.25, 0.12, 0.0008, -0.0005, 0.0],
        width: 1024,
        height: 768,
    };
    let cam1 = Camera {
        fx: 2410.0,
        fy: 2405.0,
        cx: 508.7,
        cy: 388.4,
        skew: 0.0,
        dist: [-0.22, 0.09, -0.0006, 0.0004, 0.0],
        width: 1024,
        height: 768,
    };
    StereoRig {
        cameras: vec![(cam0, Pose::identity()), (cam1, converging_rig(d, 15.6))],
        sampling: PoseSampling {
            max_tilt_deg: 35.0,
            min_tilt_deg: 0.0,
            max_roll_deg: 20.0,
            centre_m: Vector3::new(0.0, 0.0, d),
            jitter_m: Vector3::new(0.003, 0.002, 0.006),
            from_behind: false,
            margin_px: 20.0,
            seed,
        },
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn target() -> Target {
        Target {
            rows: 5,
            cols: 5,
            spacing: 0.002,
            dot_diameter: 0.001,
            dark_dots: true,
            marker_diameter: None,
            markers: vec![],
            ..Default::default()
        }
    }

    #[test]
    fn dot_area_matches_geometry() {
        // Fronto-parallel, no distortion: each dot covers π r² (f/Z)² pixels.
        let cam = Camera::pinhole(2000.0, 2000.0, 200, 200);
        let t = target();
        let pose = Pose::from_rvec(Vector3::zeros(), Vector3::new(-0.004, -0.004, 0.2));
        let cfg = DotsRenderConfig {
            blur_sigma_px: 0.0,
            vignetting: 0.0,
            light_gradient: 0.0,
            noise_sigma: 0.0,
            bit_depth: 16,
            background: 1.0,
            dot_level: 0.0,
            ..Default::default()
        };
        let f = render_view(&cam, &pose, &t, &cfg, 0).unwrap();
        let full = f.max_level() as f64;
        let dark: f64 = f.data.iter().map(|&v| 1.0 - v as f64 / full).sum();
        let r_px = 0.0005 * 2000.0 / 0.2;
        let expected = 25.0 * std::f64::consts::PI * r_px * r_px;
        // 64 subsamples per edge pixel: area error well under 0.5 %.
        assert!(
            (dark - expected).abs() / expected < 5e-3,
            "{dark} vs {expected}"
        );
    }

    #[test]
    fn rig_axes_meet_at_working_point() {
        let rig = converging_rig(1.0, 15.6);
        let w = rig.apply(&Vector3::new(0.0, 0.0, 1.0));
        assert!(w.x.abs() < 1e-12 && w.y.abs() < 1e-12);
        assert!((rig.rotation.angle().to_degrees() - 15.6).abs() < 1e-9);
    }
}
