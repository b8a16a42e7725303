//! `shockdic synth`: a scene file in, a rendered experiment with its truth out.
//!
//! Output layout (names fixed):
//! ```text
//! DIR/frames/cam0/frame_0000.tif …   frame stacks (16-bit TIFF holding the bit depth's range,
//! DIR/frames/cam1/frame_0000.tif …   MaxSampleValue = 2^b − 1); frame 0 is the undeformed reference
//! DIR/calib/cam0/view_000.tif …      calibration views, paired by sorted name (with [calibration])
//! DIR/calib/cam1/view_000.tif …
//! DIR/experiment.toml                frame_interval_s, first_frame_time_s, thickness_m, rho0 (kg/m³),
//!                                    c0, s where known, frame_count, cameras, scale_m_per_px
//! DIR/truth/calib.json               the true cameras in the calibration output format
//! DIR/truth/rig.json                 specimen → camera poses of the true cameras
//! DIR/truth/fields/                  results bundle: x, y (m), t (s), U, V, W (m), Vx, Vy, Vz (m/s)
//!                                    as [frame][y][x] on a regular grid of the specimen surface
//! DIR/truth/profile.csv              t, ufs: the true mean normal velocity over that grid
//! DIR/truth/scene.toml               the scene, echoed
//! DIR/synth.json                     what the run did: counts, timing and the `skipped` stages
//! ```
//!
//! Only the stages the scene asks for run; each one left out is listed with its reason in
//! [`SynthSummary::skipped`] (and `synth.json`): no `[calibration]` section → no calibration
//! views; an analytic `[motion]` (any `source` but `"solver"`) → no solver run, even when the
//! file also holds the solver's `[impact]`; a solver target without `[target.inclusions]`
//! (or with a zero volume fraction), or an analytic plane wave without `bead_contrast_mps`
//! → no microstructure.
//! Displacements are relative to frame 0 (what DIC measures); velocities are absolute.

use std::path::Path;

use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::{Matrix3, Vector2, Vector3};
use rayon::prelude::*;
use serde::Serialize;

use super::dots::{random_poses, render_views, DotsRenderConfig, PoseSampling};
use super::motion::{Motion, MotionSection, SurfaceHistory};
use super::photometry::{expose, SensorConfig};
use super::render::{CameraRays, RigCamera, Surface};
use super::scene::RenderScene;
use crate::calibration::camera::{CalibrationFile, Camera, Pose, StereoExtrinsics};
use crate::error::{Error, Result};
use crate::io::bundle::{create_bundle, BundleFormat, DataView};
use crate::io::tiff::write_frame_tiff;
use crate::io::{write_csv, Frame};
pub use crate::skipped::Skipped;

/// Options of [`synth_file`].
#[derive(Debug, Clone, Default)]
pub struct SynthOptions {
    /// Show progress bars.
    pub show_progress: bool,
    /// Format of the truth fields.
    pub format: BundleFormat,
}

/// What a synth run produced.
#[derive(Debug, Clone, Serialize)]
pub struct SynthSummary {
    /// Frames per camera.
    pub frames: usize,
    /// Cameras.
    pub cameras: usize,
    /// Calibration views written.
    pub calibration_views: usize,
    /// Working distance, m.
    pub distance_m: f64,
    /// Focal length, px.
    pub fx_px: f64,
    /// Wall time of the frame rendering, s.
    pub render_time_s: f64,
    /// Whether the solver ran.
    pub solver: bool,
    /// Whether a microstructure (the solver's inclusions, or the plane wave's bead map) was
    /// built.
    pub microstructure: bool,
    /// Stages the scene does not need, with the reason each was left out.
    pub skipped: Vec<Skipped>,
}

/// The experiment a scene describes: the rig, the surface and its motion.
#[derive(Debug, Clone)]
pub struct Experiment {
    /// The renderer's scene sections.
    pub scene: RenderScene,
    /// Cameras with their poses.
    pub rig: Vec<RigCamera>,
    /// The speckled surface.
    pub surface: Surface,
    /// The motion (relative to frame 0 when rendered).
    pub motion: Motion,
    /// Frame times, s.
    pub times: Vec<f64>,
    /// Region of the surface seen by every camera `[x0, x1, y0, y1]`, m.
    pub common_view_m: [f64; 4],
    /// Sample thickness and density, where the scene gives them.
    pub thickness_m: Option<f64>,
    /// Initial density, kg/m³.
    pub rho0_kgpm3: Option<f64>,
    /// Hugoniot C0 and S of the target: a homogeneous target's material, or what the solver
    /// gives for a composite (see `composite_hugoniot`).
    pub c0_s: Option<(f64, f64)>,
    /// Whether the solver ran.
    pub solved: bool,
    /// Whether a microstructure was built (the solver's inclusions, or the bead map of an
    /// analytic plane wave).
    pub microstructure: bool,
}

fn footprint(cam: &RigCamera, z: f64) -> Result<[f64; 4]> {
    let (w, h) = (cam.camera.width as f64, cam.camera.height as f64);
    let o = cam.centre();
    let mut b = [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    for (u, v) in [
        (-0.5, -0.5),
        (w - 0.5, -0.5),
        (-0.5, h - 0.5),
        (w - 0.5, h - 0.5),
        (w / 2.0, -0.5),
        (w / 2.0, h - 0.5),
        (-0.5, h / 2.0),
        (w - 0.5, h / 2.0),
    ] {
        let d = cam.ray(Vector2::new(u, v))?;
        let s = (z - o.z) / d.z;
        let p = o + d * s;
        b[0] = b[0].min(p.x);
        b[1] = b[1].max(p.x);
        b[2] = b[2].min(p.y);
        b[3] = b[3].max(p.y);
    }
    Ok(b)
}

/// The solver's free surface as the renderer needs it (specimen x centred on the strip).
fn surface_history(
    res: &crate::solver::SimulationResult,
    width_m: f64,
    periodic: bool,
) -> Result<SurfaceHistory> {
    let nn = res.surface_nodes;
    let nf = crate::solver::FREE_SURFACE_FIELDS.len();
    let field = |name: &str| -> Result<Vec<Vec<f64>>> {
        let k = crate::solver::FREE_SURFACE_FIELDS
            .iter()
            .position(|f| *f == name)
            .ok_or_else(|| Error::invalid("solver output", format!("no field {name}")))?;
        Ok((0..res.times_s.len())
            .map(|i| {
                (0..nn)
                    .map(|j| res.free_surface[(i * nn + j) * nf + k])
                    .collect()
            })
            .collect())
    };
    let h = SurfaceHistory {
        times_s: res.times_s.clone(),
        x0_m: res.surface_x0_m.iter().map(|x| x - width_m / 2.0).collect(),
        period_m: if periodic { width_m } else { 0.0 },
        ux_m: field("u_transverse_m")?,
        uz_m: field("u_normal_m")?,
        vx_mps: field("v_transverse_mps")?,
        vz_mps: field("v_normal_mps")?,
    };
    h.validate()?;
    Ok(h)
}

impl Experiment {
    /// Build the experiment of a scene file (runs the solver when the scene has `[impact]`).
    pub fn from_file(path: &Path, show_progress: bool) -> Result<(Experiment, String)> {
        let (scene, text) = RenderScene::load(path)?;
        let times = scene.frame_times();
        let (t_first, t_last) = (times[0], times[times.len() - 1]);
        let c = &scene.cameras;
        let fx = scene.fx_px();
        let distance = fx * c.scale_m_per_px;
        let half = 0.5 * c.stereo_angle_deg.to_radians();
        let angles: Vec<f64> = if c.count == 1 {
            vec![0.0]
        } else {
            vec![-half, half]
        };
        let rig: Vec<RigCamera> = angles
            .iter()
            .enumerate()
            .map(|(i, &a)| {
                let mut cam = Camera::pinhole(fx, fx, c.width_px, c.height_px);
                cam.dist = c.distortion;
                RigCamera::converging(cam, distance, a, c.mirror.get(i).copied().unwrap_or(false))
            })
            .collect();
        for r in &rig {
            r.camera.validate().map_err(|e| e.in_file(path))?;
        }
        // The region every camera sees, and the region any camera sees (for the pattern).
        let mut common = [
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
        ];
        let mut any = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for r in &rig {
            let b = footprint(r, 0.0)?;
            common = [
                common[0].max(b[0]),
                common[1].min(b[1]),
                common[2].max(b[2]),
                common[3].min(b[3]),
            ];
            any = [
                any[0].min(b[0]),
                any[1].max(b[1]),
                any[2].min(b[2]),
                any[3].max(b[3]),
            ];
        }
        let mut thickness = None;
        let mut rho0 = None;
        let mut c0_s = None;
        // The solver runs only when the motion asks for it: a file may hold the solver's
        // sections and still render an analytic motion.
        let microstructure;
        let (motion, solved) = if scene.motion.source == "solver" {
            let sc = crate::solver::scene::Scene::load(path)?;
            let res = crate::solver::simulate(
                &sc,
                &crate::solver::RunOptions {
                    show_progress,
                    threads: None,
                },
            )
            .map_err(|e| e.in_file(path))?;
            let end = res.times_s.last().copied().unwrap_or(0.0);
            if t_last > end + 1e-15 || t_first < res.times_s[0] - 1e-15 {
                return Err(Error::format(
                    path,
                    format!("frames span {t_first:e} … {t_last:e} s but the solver's output covers {:e} … {end:e} s: raise solver.end_time_s or shorten [frames]", res.times_s[0]),
                ));
            }
            thickness = Some(sc.target.thickness_m);
            let m = crate::solver::material::resolve(&sc.target.material, &sc.materials)
                .map_err(|e| e.in_file(path))?;
            match &sc.target.inclusions {
                Some(inc) => {
                    let mi = crate::solver::material::resolve(&inc.material, &sc.materials)
                        .map_err(|e| e.in_file(path))?;
                    let f = res.summary.achieved_volume_fraction;
                    let r = (1.0 - f) * m.eos.rho0_kgpm3 + f * mi.eos.rho0_kgpm3;
                    rho0 = Some(r);
                    c0_s = composite_hugoniot(&res, sc.target.thickness_m, r, m.eos.s);
                }
                None => {
                    rho0 = Some(m.eos.rho0_kgpm3);
                    c0_s = Some((m.eos.c0_mps, m.eos.s));
                }
            }
            microstructure = res.summary.inclusions > 0;
            let periodic = matches!(
                sc.solver.lateral_boundary,
                crate::solver::scene::LateralBoundary::Periodic
            );
            let hist =
                surface_history(&res, sc.target.width_m, periodic).map_err(|e| e.in_file(path))?;
            (Motion::Solver(hist), true)
        } else {
            if let Some(t) = &scene.target {
                thickness = t.get("thickness_m").and_then(|v| v.as_float());
                if let Some(name) = t.get("material").and_then(|v| v.as_str()) {
                    let m = crate::solver::material::resolve(name, &Default::default())
                        .map_err(|e| e.in_file(path))?;
                    rho0 = Some(m.eos.rho0_kgpm3);
                    c0_s = Some((m.eos.c0_mps, m.eos.s));
                }
            }
            let section = derived_arrival(&scene.motion, thickness, c0_s);
            let m =
                Motion::analytic(&section, any, t_first, t_last).map_err(|e| e.in_file(path))?;
            microstructure = matches!(&m, Motion::PlaneWave { beads: Some(_), .. });
            (m, false)
        };
        // Pattern bounds: what any camera sees, at the largest out-of-plane excursion too,
        // widened by the largest in-plane motion and a margin of speckles.
        let (mut umax, mut wmax) = (0.0f64, 0.0f64);
        for &t in &times {
            for &(x, y) in &[
                (any[0], any[2]),
                (any[1], any[3]),
                (0.0, 0.0),
                (any[0], any[3]),
                (any[1], any[2]),
            ] {
                let (u, _) = motion.relative(x, y, t, t_first);
                umax = umax.max(u[0].abs()).max(u[1].abs());
                wmax = wmax.max(u[2].abs());
            }
        }
        let mut bounds = any;
        for r in &rig {
            for z in [wmax, -wmax] {
                let b = footprint(r, z)?;
                bounds = [
                    bounds[0].min(b[0]),
                    bounds[1].max(b[1]),
                    bounds[2].min(b[2]),
                    bounds[3].max(b[3]),
                ];
            }
        }
        let margin = 2.0 * umax + 10.0 * c.scale_m_per_px;
        let bounds = [
            bounds[0] - margin,
            bounds[1] + margin,
            bounds[2] - margin,
            bounds[3] + margin,
        ];
        let fs = ((1u32 << c.bit_depth) - 1) as f64;
        let surface = Surface::new(bounds, c.scale_m_per_px, &scene.speckle, fs)
            .map_err(|e| e.in_file(path))?;
        Ok((
            Experiment {
                scene,
                rig,
                surface,
                motion,
                times,
                common_view_m: common,
                thickness_m: thickness,
                rho0_kgpm3: rho0,
                c0_s,
                solved,
                microstructure,
            },
            text,
        ))
    }

    /// The sensor model of the scene.
    pub fn sensor(&self) -> SensorConfig {
        let c = &self.scene.cameras;
        SensorConfig {
            bit_depth: c.bit_depth,
            psf_sigma_px: c.psf_sigma_px,
            vignetting: c.vignetting,
            noise_rel: c.noise_rel,
            read_noise_fraction: c.read_noise_fraction,
        }
    }

    /// Render frame `k` of camera `c` (precomputed rays `rays` of that camera).
    pub fn render_frame(&self, rays: &CameraRays, c: usize, k: usize) -> Result<Frame> {
        let irr = self.irradiance(rays, k)?;
        self.expose_frame(&irr, rays, c, k)
    }

    /// The instants averaged for frame `k` (one, or `blur_samples` over the exposure).
    fn instants(&self, k: usize) -> Vec<f64> {
        let cams = &self.scene.cameras;
        let t = self.times[k];
        let n = if k == 0 { 1 } else { cams.blur_samples };
        if n == 1 {
            vec![t]
        } else {
            (0..n)
                .map(|i| t + cams.exposure_s * ((i as f64 + 0.5) / n as f64 - 0.5))
                .collect()
        }
    }

    /// Whether frame `k` sees the surface exactly as the reference does (the motion has not
    /// started anywhere by the end of its exposure): its irradiance is frame 0's.
    pub fn frame_at_rest(&self, k: usize) -> bool {
        let t_ref = self.times[0];
        self.instants(k)
            .iter()
            .all(|&t| self.motion.at_rest(t, t_ref))
    }

    /// Pixel-integrated irradiance of frame `k` (before the sensor).
    pub fn irradiance(&self, rays: &CameraRays, k: usize) -> Result<Vec<f64>> {
        rays.render(
            &self.surface,
            &self.motion,
            &self.instants(k),
            self.times[0],
        )
    }

    /// The sensor's frame `k` of camera `c` from its irradiance (noise seeded per frame).
    pub fn expose_frame(
        &self,
        irr: &[f64],
        rays: &CameraRays,
        c: usize,
        k: usize,
    ) -> Result<Frame> {
        let seed = self
            .scene
            .cameras
            .seed
            .wrapping_mul(1_000_003)
            .wrapping_add((c * 100_000 + k) as u64);
        expose(irr, rays.width, rays.height, &self.sensor(), seed)
    }

    /// The stages this scene does not need, each with its reason (see the module docs).
    pub fn skipped(&self) -> Vec<Skipped> {
        let mut out = Vec::new();
        if self.scene.calibration.is_none() {
            out.push(Skipped::new(
                "calibration_views",
                "the scene has no [calibration] section",
            ));
        }
        if !self.solved {
            out.push(Skipped::new(
                "solver",
                format!(
                    "the motion is analytic ([motion] source = \"{}\", not \"solver\")",
                    self.scene.motion.source
                ),
            ));
        }
        if !self.microstructure {
            out.push(Skipped::new(
                "microstructure",
                if self.solved {
                    "the solver's target has no inclusions ([target.inclusions] absent or at zero volume fraction)"
                } else {
                    "the analytic motion has no bead map (only a plane_wave with bead_contrast_mps has one)"
                },
            ));
        }
        out
    }

    /// The true calibration (cameras as the images show them; mirrored cameras left-handed).
    pub fn true_calibration(&self) -> CalibrationFile {
        let seen: Vec<(Camera, Matrix3<f64>, Vector3<f64>)> =
            self.rig.iter().map(|r| r.as_seen()).collect();
        let stereo = (seen.len() == 2).then(|| {
            let (r0, t0) = (seen[0].1, seen[0].2);
            let (r1, t1) = (seen[1].1, seen[1].2);
            let r = r1 * r0.transpose();
            let t = t1 - r * t0;
            let mut rr = [[0.0; 3]; 3];
            for (i, row) in rr.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = r[(i, j)];
                }
            }
            StereoExtrinsics {
                r: rr,
                t: [t.x, t.y, t.z],
            }
        });
        CalibrationFile {
            cameras: seen.iter().map(|s| s.0).collect(),
            stereo,
            rms_px: 0.0,
            camera_rms_px: Vec::new(),
            spacing_check: None,
            views: Vec::new(),
            std: Default::default(),
            stereo_angle_deg: (self.rig.len() == 2).then_some(self.scene.cameras.stereo_angle_deg),
            skipped: Vec::new(),
            warnings: Vec::new(),
            solver: "truth: rendered by shockdic synth".into(),
            free_distortion: Vec::new(),
            notes: Vec::new(),
        }
    }
}

#[derive(Serialize)]
struct RigJson {
    /// Per camera: `X_cam = R X_spec + T` (metres), as the images show the camera.
    cameras: Vec<RigPose>,
}

#[derive(Serialize)]
struct RigPose {
    #[serde(rename = "R")]
    r: [[f64; 3]; 3],
    #[serde(rename = "T")]
    t: [f64; 3],
    mirrored: bool,
}

fn mkdir(p: &Path) -> Result<()> {
    std::fs::create_dir_all(p).map_err(|e| Error::io(p, e))
}

fn flip_lr(f: &mut Frame) {
    for row in f.data.chunks_mut(f.width) {
        row.reverse();
    }
}

fn bar(show: bool, len: u64, what: &str) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(len);
    if let Ok(s) = ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} ({eta})") {
        b.set_style(s.progress_chars("=> "));
    }
    b.set_message(what.to_owned());
    b
}

/// Render the scene at `scene_path` into `out` (see the module docs for the layout).
pub fn synth_file(scene_path: &Path, out: &Path, opts: &SynthOptions) -> Result<SynthSummary> {
    opts.format.ensure_available()?;
    let (exp, text) = Experiment::from_file(scene_path, opts.show_progress)?;
    synth_experiment(&exp, &text, scene_path, out, opts)
}

/// [`synth_file`] for an experiment already built from the scene at `scene_path` (whose
/// text is `text`): the closed loop builds it once, runs the solver once, and keeps it for
/// the truth comparison.
pub fn synth_experiment(
    exp: &Experiment,
    text: &str,
    scene_path: &Path,
    out: &Path,
    opts: &SynthOptions,
) -> Result<SynthSummary> {
    opts.format.ensure_available()?;
    let cams = &exp.scene.cameras;
    let nframes = exp.times.len();
    let ncam = exp.rig.len();
    for sub in ["frames", "truth"] {
        mkdir(&out.join(sub))?;
    }
    // Calibration poses first: a grid that cannot fit in view is an error before any
    // frame is rendered.
    let mut calib_plan = None;
    if let Some(cal) = &exp.scene.calibration {
        let target = cal.load_target(scene_path)?;
        let p0 = exp.rig[0].pose;
        let cameras: Vec<(Camera, Pose)> = exp
            .rig
            .iter()
            .map(|r| (r.camera, r.pose.compose(&p0.inverse())))
            .collect();
        let distance = exp.rig[0].centre().norm();
        let sampling = PoseSampling {
            max_tilt_deg: cal.max_tilt_deg,
            min_tilt_deg: 0.0,
            max_roll_deg: 10.0,
            centre_m: Vector3::new(0.0, 0.0, distance),
            jitter_m: Vector3::new(0.002, 0.001, 0.02 * distance),
            from_behind: false,
            margin_px: 5.0,
            seed: cal.seed,
        };
        let poses = random_poses(&target, &cameras, cal.views, &sampling).map_err(|e| {
            Error::format(scene_path, format!("calibration views: {e} (the {}×{} grid of {} m pitch does not fit the {}×{} px view at {:.1} µm/px)", target.rows, target.cols, target.spacing, cams.width_px, cams.height_px, cams.scale_m_per_px * 1e6))
        })?;
        calib_plan = Some((cal, target, cameras, poses));
    }
    // Frames.
    let start = std::time::Instant::now();
    let pb = bar(opts.show_progress, (nframes * ncam) as u64, "frames");
    for (c, rc) in exp.rig.iter().enumerate() {
        let dir = out.join("frames").join(format!("cam{c}"));
        mkdir(&dir)?;
        let rays = CameraRays::new(rc, cams.supersample)?;
        // Frames before the motion starts anywhere see exactly the reference irradiance.
        let reference = exp.irradiance(&rays, 0)?;
        // Frames in small batches rendered side by side, so the sensor model and the
        // noise (serial within a frame) run in parallel too; written in order.
        let batch = 2 * rayon::current_num_threads().max(1);
        for first in (0..nframes).step_by(batch) {
            let ks: Vec<usize> = (first..(first + batch).min(nframes)).collect();
            let frames: Vec<Frame> = ks
                .par_iter()
                .map(|&k| {
                    if exp.frame_at_rest(k) {
                        exp.expose_frame(&reference, &rays, c, k)
                    } else {
                        exp.expose_frame(&exp.irradiance(&rays, k)?, &rays, c, k)
                    }
                })
                .collect::<Result<Vec<_>>>()?;
            for (k, f) in ks.iter().zip(&frames) {
                write_frame_tiff(dir.join(format!("frame_{k:04}.tif")), f)?;
                pb.inc(1);
            }
        }
    }
    pb.finish_and_clear();
    let render_time = start.elapsed().as_secs_f64();

    // Calibration views.
    let mut nviews = 0;
    if let Some((cal, target, cameras, poses)) = calib_plan {
        let cfg = DotsRenderConfig {
            supersample: 8,
            blur_sigma_px: cams.psf_sigma_px,
            vignetting: cams.vignetting,
            noise_sigma: cams.noise_rel,
            bit_depth: cams.bit_depth,
            seed: cal.seed,
            light_gradient: cal
                .light_gradient
                .unwrap_or(DotsRenderConfig::default().light_gradient),
            ..DotsRenderConfig::default()
        };
        let pb = bar(opts.show_progress, 1, "calibration");
        let views = render_views(&cameras, &poses, &target, &cfg)?;
        pb.finish_and_clear();
        for c in 0..ncam {
            mkdir(&out.join("calib").join(format!("cam{c}")))?;
        }
        for v in views {
            for (c, mut f) in v.frames.into_iter().enumerate() {
                if exp.rig[c].mirrored {
                    flip_lr(&mut f);
                }
                write_frame_tiff(out.join("calib").join(format!("cam{c}")).join(&v.name), &f)?;
            }
            nviews += 1;
        }
    }

    // experiment.toml.
    let mut e = toml::map::Map::new();
    e.insert(
        "frame_interval_s".into(),
        toml::Value::Float(exp.scene.frames.interval_s),
    );
    e.insert(
        "first_frame_time_s".into(),
        toml::Value::Float(exp.scene.frames.first_frame_time_s),
    );
    e.insert("frame_count".into(), toml::Value::Integer(nframes as i64));
    e.insert("cameras".into(), toml::Value::Integer(ncam as i64));
    e.insert(
        "scale_m_per_px".into(),
        toml::Value::Float(cams.scale_m_per_px),
    );
    if ncam == 2 {
        e.insert(
            "stereo_angle_deg".into(),
            toml::Value::Float(cams.stereo_angle_deg),
        );
    }
    if let Some(h) = exp.thickness_m {
        e.insert("thickness_m".into(), toml::Value::Float(h));
    }
    if let Some(r) = exp.rho0_kgpm3 {
        e.insert("rho0".into(), toml::Value::Float(r));
    }
    if let Some((c0, s)) = exp.c0_s {
        e.insert("c0".into(), toml::Value::Float(c0));
        e.insert("s".into(), toml::Value::Float(s));
    }
    let etext = toml::to_string(&toml::Value::Table(e))
        .map_err(|e| Error::invalid("experiment.toml", e.to_string()))?;
    let epath = out.join("experiment.toml");
    crate::io::write_atomic(&epath, etext)?;

    // Truth.
    let truth = out.join("truth");
    exp.true_calibration().save(&truth.join("calib.json"))?;
    let rig = RigJson {
        cameras: exp
            .rig
            .iter()
            .map(|r| {
                let (_, m, t) = r.as_seen();
                let mut rr = [[0.0; 3]; 3];
                for (i, row) in rr.iter_mut().enumerate() {
                    for (j, v) in row.iter_mut().enumerate() {
                        *v = m[(i, j)];
                    }
                }
                RigPose {
                    r: rr,
                    t: [t.x, t.y, t.z],
                    mirrored: r.mirrored,
                }
            })
            .collect(),
    };
    let rpath = truth.join("rig.json");
    crate::io::write_atomic(
        &rpath,
        serde_json::to_string_pretty(&rig)
            .map_err(|e| Error::invalid("rig.json", e.to_string()))?,
    )?;
    let spath = truth.join("scene.toml");
    crate::io::write_atomic(&spath, text)?;
    write_truth_fields(exp, &truth, opts.format)?;
    let summary = SynthSummary {
        frames: nframes,
        cameras: ncam,
        calibration_views: nviews,
        distance_m: exp.rig[0].centre().norm(),
        fx_px: exp.rig[0].camera.fx,
        render_time_s: render_time,
        solver: exp.solved,
        microstructure: exp.microstructure,
        skipped: exp.skipped(),
    };
    let jpath = out.join("synth.json");
    let jtext = serde_json::to_string_pretty(&summary)
        .map_err(|e| Error::invalid("synth.json", e.to_string()))?;
    std::fs::write(&jpath, jtext + "\n").map_err(|e| Error::io(&jpath, e))?;
    Ok(summary)
}

fn write_truth_fields(exp: &Experiment, truth: &Path, format: BundleFormat) -> Result<()> {
    let sc = exp.scene.cameras.scale_m_per_px;
    let b = exp.common_view_m;
    let nx = ((b[1] - b[0]) / sc).floor().max(1.0) as usize;
    let ny = ((b[3] - b[2]) / sc).floor().max(1.0) as usize;
    let xs: Vec<f64> = (0..nx)
        .map(|i| b[0] + (i as f64 + 0.5) * (b[1] - b[0]) / nx as f64)
        .collect();
    let ys: Vec<f64> = (0..ny)
        .map(|j| b[2] + (j as f64 + 0.5) * (b[3] - b[2]) / ny as f64)
        .collect();
    let nt = exp.times.len();
    let t_ref = exp.times[0];
    // Frame by frame in parallel: every value is an independent evaluation of the motion.
    let per_frame: Vec<(Vec<[f64; 6]>, f64)> = exp
        .times
        .par_iter()
        .map(|&t| {
            let mut vals = Vec::with_capacity(nx * ny);
            let mut sum = 0.0;
            for &y in &ys {
                for &x in &xs {
                    let (u, v) = exp.motion.relative(x, y, t, t_ref);
                    vals.push([u[0], u[1], u[2], v[0], v[1], v[2]]);
                    sum += v[2];
                }
            }
            (vals, sum / (nx * ny) as f64)
        })
        .collect();
    let mut fields = vec![vec![0.0f64; nt * ny * nx]; 6];
    let mut profile = vec![0.0; nt];
    for (k, (vals, mean)) in per_frame.into_iter().enumerate() {
        for (i, v) in vals.iter().enumerate() {
            for (c, f) in fields.iter_mut().enumerate() {
                f[k * nx * ny + i] = v[c];
            }
        }
        profile[k] = mean;
    }
    let mut w = create_bundle(
        truth.join(if format == BundleFormat::H5 {
            "fields.h5"
        } else {
            "fields"
        }),
        format,
    )?;
    w.write_dataset(
        "x",
        DataView::from(xs.as_slice()),
        "m",
        "specimen x of the grid columns",
    )?;
    w.write_dataset(
        "y",
        DataView::from(ys.as_slice()),
        "m",
        "specimen y of the grid rows",
    )?;
    w.write_dataset(
        "t",
        DataView::from(exp.times.as_slice()),
        "s",
        "frame times",
    )?;
    let names = [
        ("U", "m", "in-plane displacement x"),
        ("V", "m", "in-plane displacement y"),
        ("W", "m", "out-of-plane displacement (towards the cameras)"),
        ("Vx", "m/s", "in-plane velocity x"),
        ("Vy", "m/s", "in-plane velocity y"),
        ("Vz", "m/s", "normal free-surface velocity"),
    ];
    for (f, (name, unit, desc)) in fields.into_iter().zip(names) {
        let a = ndarray::Array3::from_shape_vec((nt, ny, nx), f)
            .map_err(|e| Error::invalid("truth fields", e.to_string()))?;
        w.write_dataset(name, DataView::of(&a), unit, desc)?;
    }
    w.finish()?;
    write_csv(
        truth.join("profile.csv"),
        &["t", "ufs"],
        &[&exp.times, &profile],
    )
}

/// The Hugoniot a composite target's solver run gives, for its experiment.toml: the shock
/// metrics of the solver's mean free-surface velocity (the same analysis `process` makes of
/// a measured profile: Us = h / arrival, up = plateau / 2) give one point (up, Us); the
/// line through it with the matrix's slope S is stated, `C0 = Us − S·up`. A composite has
/// no tabulated Hugoniot, and the matrix's would be wrong by the inclusions' effect (the
/// SLG beads raise Us), so the scene states what its own solver gives at this impact. None
/// (no Hugoniot stated) when the run has no plateau to measure.
fn composite_hugoniot(
    res: &crate::solver::SimulationResult,
    thickness_m: f64,
    rho0_kgpm3: f64,
    matrix_s: f64,
) -> Option<(f64, f64)> {
    let cfg = crate::metrics::MetricsConfig {
        guards: false,
        ..crate::metrics::MetricsConfig::new(thickness_m, rho0_kgpm3)
    };
    let m = crate::metrics::analyze(&res.times_s, &res.ufs_mps, &cfg).ok()?;
    let c0 = m.shock_velocity_mps - matrix_s * m.up_mps;
    (c0.is_finite() && c0 > 0.0).then_some((c0, matrix_s))
}

/// A `plane_wave` motion without `arrival_time_s` arrives when the target's Hugoniot says:
/// the 10 % point at `h / (C0 + S·up)` with `up = plateau/2`, so that the scene's
/// experiment.toml (thickness, C0, S) and its rendered arrival agree. Any other section is
/// returned as it is (a stated arrival is the scene's choice, and its comment says why).
pub fn derived_arrival(
    m: &MotionSection,
    thickness_m: Option<f64>,
    c0_s: Option<(f64, f64)>,
) -> MotionSection {
    let mut m = m.clone();
    if m.source == "plane_wave" && m.arrival_time_s.is_none() {
        if let (Some(h), Some((c0, s)), Some(ufs)) = (thickness_m, c0_s, m.plateau_mps) {
            m.arrival_time_s = Some(h / (c0 + s * 0.5 * ufs));
        }
    }
    m
}
