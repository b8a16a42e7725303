//! The renderer's sections of a scene file (TOML). The solver's sections (`[impact]`,
//! `[target]`, `[solver]`, `[materials]`) are read by [`crate::solver::scene::Scene`]; this
//! module reads the file again for the renderer's own sections and rejects unknown keys in
//! them.
//!
//! ```toml
//! [cameras]
//! count = 2                 # 1 or 2
//! width_px = 400
//! height_px = 250
//! pixel_pitch_m = 32e-6
//! scale_m_per_px = 70e-6    # image scale at the specimen (68–74 µm/px in the study)
//! # fx_px = 13800           # or: focal_length_m = 0.3 (thin lens at the scale above)
//! stereo_angle_deg = 15.6
//! distortion = [0.0, 0.0, 0.0, 0.0, 0.0]   # k1 k2 p1 p2 k3 (both cameras)
//! mirror = [false, false]   # a camera seeing the surface through a 45° mirror
//! bit_depth = 10
//! noise_rel = 0.01          # noise std at mid-scale / full scale
//! psf_sigma_px = 0.5
//! vignetting = 0.0
//! supersample = 4           # Gauss–Legendre points per pixel and axis
//! exposure_s = 50e-9
//! blur_samples = 1          # > 1: motion blur over the exposure
//! seed = 1
//!
//! [speckle]
//! size_px = 5.0             # speckle diameter on the sensor (4–6 px)
//! density = 0.03            # speckle centres per px²
//! contrast = 0.6            # fraction of full scale
//! background = 0.75         # paint level, fraction of full scale
//! dark_speckles = true      # black speckles on white paint
//! seed = 1
//!
//! [frames]
//! count = 128
//! interval_s = 100e-9
//! first_frame_time_s = 0.0
//!
//! [calibration]             # optional
//! target = "calib/targets/grid-9x9-2mm.toml"   # relative to the scene file
//! views = 20
//! max_tilt_deg = 35.0
//! # light_gradient = 0.1   # optional: light change across the views (uneven illumination)
//! # a hollow-marker target (marker_style = "hollow") is drawn as an endless plate running
//! # off every view, or as its cols × rows grid centred on the markers' L when given.
//! seed = 1
//!
//! [motion]
//! source = "plane_wave"     # or "rigid", "sinusoid", "solver"
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::motion::MotionSection;
use crate::calibration::target::Target;
use crate::error::{Error, Result};

/// `[cameras]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CamerasSection {
    /// Number of cameras, 1 or 2.
    pub count: usize,
    /// Image width, px.
    pub width_px: usize,
    /// Image height, px.
    pub height_px: usize,
    /// Sensor pixel pitch, m.
    pub pixel_pitch_m: f64,
    /// Image scale at the specimen, m per px (sets the working distance).
    pub scale_m_per_px: f64,
    /// Focal length, px (takes precedence over `focal_length_m`).
    pub fx_px: Option<f64>,
    /// Lens focal length, m: with the scale and pitch, the thin-lens image distance gives
    /// `fx = f (1 + m) / pitch`, `m = pitch / scale`.
    pub focal_length_m: Option<f64>,
    /// Angle between the two optical axes, degrees (cameras at ±half of it about y).
    pub stereo_angle_deg: f64,
    /// Distortion `[k1, k2, p1, p2, k3]` of both cameras.
    pub distortion: [f64; 5],
    /// Per camera: seen through a 45° first-surface mirror (a mirrored, left-handed image).
    pub mirror: Vec<bool>,
    /// Bits per pixel.
    pub bit_depth: u8,
    /// Noise standard deviation at mid-scale as a fraction of full scale.
    pub noise_rel: f64,
    /// Fraction of the mid-scale noise variance that is read noise.
    pub read_noise_fraction: f64,
    /// Gaussian PSF standard deviation, px.
    pub psf_sigma_px: f64,
    /// Relative light fall-off at the corners.
    pub vignetting: f64,
    /// Gauss–Legendre subsamples per pixel and axis.
    pub supersample: usize,
    /// Exposure time, s.
    pub exposure_s: f64,
    /// Time samples over the exposure (1: no motion blur).
    pub blur_samples: usize,
    /// Seed of the sensor noise.
    pub seed: u64,
}

impl Default for CamerasSection {
    fn default() -> Self {
        CamerasSection {
            count: 2,
            width_px: 400,
            height_px: 250,
            pixel_pitch_m: 32e-6,
            scale_m_per_px: 70e-6,
            fx_px: None,
            focal_length_m: None,
            stereo_angle_deg: 15.6,
            distortion: [0.0; 5],
            mirror: Vec::new(),
            bit_depth: 10,
            noise_rel: 0.01,
            read_noise_fraction: 0.3,
            psf_sigma_px: 0.5,
            vignetting: 0.0,
            supersample: 4,
            exposure_s: 50e-9,
            blur_samples: 1,
            seed: 1,
        }
    }
}

/// `[speckle]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpeckleSection {
    /// Speckle diameter on the sensor, px.
    pub size_px: f64,
    /// Speckle centres per px² (at the nominal scale).
    pub density: f64,
    /// Speckle amplitude, fraction of full scale.
    pub contrast: f64,
    /// Paint level, fraction of full scale.
    pub background: f64,
    /// Dark speckles on bright paint (true) or bright on dark.
    pub dark_speckles: bool,
    /// Seed of the pattern.
    pub seed: u64,
}

impl Default for SpeckleSection {
    fn default() -> Self {
        SpeckleSection {
            size_px: 5.0,
            density: 0.03,
            contrast: 0.6,
            background: 0.75,
            dark_speckles: true,
            seed: 1,
        }
    }
}

/// `[frames]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FramesSection {
    /// Number of frames per camera (frame 0 is the undeformed reference).
    pub count: usize,
    /// Frame interval, s.
    pub interval_s: f64,
    /// Time of frame 0 (t = 0 at impact), s.
    #[serde(default)]
    pub first_frame_time_s: f64,
}

/// `[calibration]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationSection {
    /// Target definition file (relative paths are relative to the scene file).
    pub target: PathBuf,
    /// Number of views.
    pub views: usize,
    /// Largest tilt of the target, degrees.
    #[serde(default = "default_tilt")]
    pub max_tilt_deg: f64,
    /// Seed of the poses.
    #[serde(default)]
    pub seed: u64,
    /// Relative change of the light from the left to the right edge of the calibration
    /// views (uneven illumination; default 0.1).
    #[serde(default)]
    pub light_gradient: Option<f64>,
}

fn default_tilt() -> f64 {
    35.0
}

impl CalibrationSection {
    /// Load the target file of the scene file `scene_path` (a relative `target` is taken
    /// from the scene file's folder); an error names the scene file.
    pub fn load_target(&self, scene_path: &Path) -> Result<Target> {
        let path = if self.target.is_absolute() {
            self.target.clone()
        } else {
            scene_path
                .parent()
                .unwrap_or(Path::new("."))
                .join(&self.target)
        };
        Target::load(&path).map_err(|e| e.in_file(scene_path))
    }
}

/// The renderer's view of a scene file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderScene {
    /// Cameras (defaults: the study's two HPV-X2).
    #[serde(default)]
    pub cameras: CamerasSection,
    /// Speckle pattern.
    #[serde(default)]
    pub speckle: SpeckleSection,
    /// Frame timing.
    pub frames: FramesSection,
    /// Calibration views (optional).
    pub calibration: Option<CalibrationSection>,
    /// Surface motion.
    pub motion: MotionSection,
    /// Solver section (read by the solver).
    pub impact: Option<toml::Value>,
    /// Solver section (read by the solver).
    pub target: Option<toml::Value>,
    /// Solver section (read by the solver).
    pub solver: Option<toml::Value>,
    /// Solver section (read by the solver).
    pub materials: Option<toml::Value>,
}

fn check(ok: bool, what: &str, message: String) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(Error::invalid(what, message))
    }
}

impl RenderScene {
    /// Parse and validate; errors name the file.
    pub fn load(path: &Path) -> Result<(RenderScene, String)> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let scene = Self::parse(&text, path)?;
        Ok((scene, text))
    }

    /// Parse and validate scene TOML text; `path` names the source in error messages.
    pub fn parse(text: &str, path: &Path) -> Result<RenderScene> {
        let scene: RenderScene =
            toml::from_str(text).map_err(|e| Error::format(path, e.to_string()))?;
        scene.validate().map_err(|e| e.in_file(path))?;
        Ok(scene)
    }

    /// Check ranges.
    pub fn validate(&self) -> Result<()> {
        let c = &self.cameras;
        check(
            c.count == 1 || c.count == 2,
            "cameras.count",
            format!("must be 1 or 2, got {}", c.count),
        )?;
        check(
            c.width_px >= 16 && c.height_px >= 16,
            "cameras.width_px/height_px",
            format!("must be at least 16 px, got {}×{}", c.width_px, c.height_px),
        )?;
        check(
            c.width_px
                .checked_mul(c.height_px)
                .is_some_and(|n| n <= 16_000_000),
            "cameras.width_px/height_px",
            "larger than 16 Mpx".into(),
        )?;
        for (v, n) in [
            (c.pixel_pitch_m, "cameras.pixel_pitch_m"),
            (c.scale_m_per_px, "cameras.scale_m_per_px"),
            (c.exposure_s, "cameras.exposure_s"),
        ] {
            check(v.is_finite() && v > 0.0, n, format!("must be > 0, got {v}"))?;
        }
        if let Some(f) = c.fx_px {
            check(
                f.is_finite() && f > 0.0,
                "cameras.fx_px",
                format!("must be > 0, got {f}"),
            )?;
        }
        if let Some(f) = c.focal_length_m {
            check(
                f.is_finite() && f > 0.0,
                "cameras.focal_length_m",
                format!("must be > 0, got {f}"),
            )?;
        }
        check(
            c.stereo_angle_deg.is_finite() && (0.0..=60.0).contains(&c.stereo_angle_deg),
            "cameras.stereo_angle_deg",
            format!("must be in [0, 60], got {}", c.stereo_angle_deg),
        )?;
        check(
            c.count == 1 || c.stereo_angle_deg > 0.0,
            "cameras.stereo_angle_deg",
            "two cameras need a stereo angle > 0".into(),
        )?;
        check(
            c.mirror.is_empty() || c.mirror.len() == c.count,
            "cameras.mirror",
            format!(
                "needs one entry per camera ({}), got {}",
                c.count,
                c.mirror.len()
            ),
        )?;
        check(
            c.distortion.iter().all(|d| d.is_finite()),
            "cameras.distortion",
            "must be finite".into(),
        )?;
        check(
            (1..=16).contains(&c.supersample),
            "cameras.supersample",
            format!("must be 1 … 16, got {}", c.supersample),
        )?;
        check(
            (1..=64).contains(&c.blur_samples),
            "cameras.blur_samples",
            format!("must be 1 … 64, got {}", c.blur_samples),
        )?;
        let s = &self.speckle;
        check(
            s.size_px.is_finite() && s.size_px > 0.5,
            "speckle.size_px",
            format!("must be > 0.5 px, got {}", s.size_px),
        )?;
        check(
            s.density.is_finite() && s.density > 0.0 && s.density < 1.0,
            "speckle.density",
            format!("must be in (0, 1) per px², got {}", s.density),
        )?;
        check(
            (0.0..=1.0).contains(&s.contrast) && (0.0..=1.0).contains(&s.background),
            "speckle.contrast/background",
            "must be fractions of full scale in [0, 1]".into(),
        )?;
        let f = &self.frames;
        check(f.count >= 1, "frames.count", "must be at least 1".into())?;
        check(
            f.count <= 100_000,
            "frames.count",
            format!("{} frames is too many", f.count),
        )?;
        check(
            f.interval_s.is_finite() && f.interval_s > 0.0,
            "frames.interval_s",
            format!("must be > 0, got {}", f.interval_s),
        )?;
        check(
            f.first_frame_time_s.is_finite(),
            "frames.first_frame_time_s",
            "must be finite".into(),
        )?;
        if let Some(cal) = &self.calibration {
            check(
                cal.views >= 1,
                "calibration.views",
                "must be at least 1".into(),
            )?;
            check(
                cal.max_tilt_deg.is_finite() && (0.0..80.0).contains(&cal.max_tilt_deg),
                "calibration.max_tilt_deg",
                format!("must be in [0, 80), got {}", cal.max_tilt_deg),
            )?;
            if let Some(g) = cal.light_gradient {
                check(
                    g.is_finite() && g.abs() < 1.0,
                    "calibration.light_gradient",
                    format!("must be in (-1, 1) (a relative change), got {g}"),
                )?;
            }
        }
        check(
            self.motion.source != "solver" || self.impact.is_some(),
            "motion.source",
            "\"solver\" needs an [impact] section (and [target]) for the solver".into(),
        )?;
        Ok(())
    }

    /// Frame times, s.
    pub fn frame_times(&self) -> Vec<f64> {
        (0..self.frames.count)
            .map(|k| self.frames.first_frame_time_s + k as f64 * self.frames.interval_s)
            .collect()
    }

    /// Focal length in px from `fx_px`, `focal_length_m` (thin lens) or the default lens
    /// (a 300 mm lens at the configured scale).
    pub fn fx_px(&self) -> f64 {
        let c = &self.cameras;
        c.fx_px.unwrap_or_else(|| {
            let f = c.focal_length_m.unwrap_or(0.3);
            let m = c.pixel_pitch_m / c.scale_m_per_px;
            f * (1.0 + m) / c.pixel_pitch_m
        })
    }
}
