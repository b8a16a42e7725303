//! The experiment folder `process` reads: `frames/cam0/`, `frames/cam1/` and
//! `experiment.toml` (as `shockdic synth` writes it, or written by hand for real data).

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::io::{layout, FrameStack};
use crate::{Error, Result};

/// `experiment.toml`: timing of the frames and the sample's properties.
///
/// ```toml
/// frame_interval_s = 100e-9      # required, > 0
/// first_frame_time_s = 0.5e-6    # time of frame 0 (the reference) after impact, s
/// frame_count = 128              # optional: checked against both stacks
/// cameras = 2                    # optional: 2 (stereo) or 1 (2-D DIC of cam0 only)
/// scale_m_per_px = 70e-6         # image scale at the specimen, m/px: required for 2-D
///                                # (a single camera), checked against the calibration for stereo
/// stereo_angle_deg = 15.6        # optional: the rig's stereo angle, checked against the calibration
/// thickness_m = 6.89e-3          # for the shock metrics (or --thickness)
/// rho0 = 1483.62                 # kg/m³, for the shock metrics (or --rho0)
/// c0 = 2900.0                    # m/s, optional (Bland, viscosity)
/// s = 1.49                       # optional
/// cam_suffix = ["_0", "_1"]      # optional: both cameras' files in frames/, told apart by
///                                # these file-name suffixes (see crate::io::layout)
/// ```
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentInfo {
    /// Time between frames, s.
    pub frame_interval_s: f64,
    /// Time of frame 0 after flyer–target contact, s. Required: a missing value is an
    /// error, never a silent 0 (which would put the arrival, and Us, off by the record's
    /// start).
    #[serde(default = "missing_time")]
    pub first_frame_time_s: f64,
    /// Number of frames per camera, if stated.
    #[serde(default)]
    pub frame_count: Option<usize>,
    /// Number of cameras, if stated.
    #[serde(default)]
    pub cameras: Option<usize>,
    /// Nominal image scale at the specimen, m/px.
    #[serde(default)]
    pub scale_m_per_px: Option<f64>,
    /// The rig's stereo angle (between the optical axes) as set up, degrees: if stated,
    /// `process` checks the calibration against it.
    #[serde(default)]
    pub stereo_angle_deg: Option<f64>,
    /// Sample thickness, m.
    #[serde(default)]
    pub thickness_m: Option<f64>,
    /// Initial density of the sample, kg/m³ (key `rho0`, or `rho0_kgpm3`).
    #[serde(default, alias = "rho0_kgpm3")]
    pub rho0: Option<f64>,
    /// Hugoniot intercept, m/s (key `c0`, or `c0_mps`).
    #[serde(default, alias = "c0_mps")]
    pub c0: Option<f64>,
    /// Hugoniot slope, dimensionless (key `s`, or `hugoniot_slope`).
    #[serde(default, alias = "hugoniot_slope")]
    pub s: Option<f64>,
    /// File-name suffixes of camera 0 and camera 1 when both cameras' frames are in
    /// `frames/` itself (`frame-0000_0.tif`, `frame-0000_1.tif`); detected when absent and
    /// there is no `frames/cam0` (see [`crate::io::layout`]). `process --cam-suffix`
    /// overrides it.
    #[serde(default)]
    pub cam_suffix: Option<[String; 2]>,
}

impl ExperimentInfo {
    /// Read `DIR/experiment.toml`.
    pub fn load(dir: &Path) -> Result<Self> {
        let path = dir.join("experiment.toml");
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
        Self::parse(&text, &path)
    }

    /// Parse and check `experiment.toml` text; `path` names the source in error messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let info: ExperimentInfo =
            toml::from_str(text).map_err(|e| Error::format(path, e.to_string()))?;
        if !(info.frame_interval_s.is_finite() && info.frame_interval_s > 0.0) {
            return Err(Error::format(
                path,
                format!(
                    "frame_interval_s = {} s: frame times must increase (a positive interval)",
                    info.frame_interval_s
                ),
            ));
        }
        if info.first_frame_time_s.is_nan() {
            return Err(Error::format(
                path,
                "first_frame_time_s is missing: give the time of frame 0 (the reference) after \
                 flyer–target contact, in s (0 if frame 0 is at contact)",
            ));
        }
        if !info.first_frame_time_s.is_finite() {
            return Err(Error::format(path, "first_frame_time_s is not finite"));
        }
        if let Some(c) = info.cameras {
            if c != 1 && c != 2 {
                return Err(Error::format(
                    path,
                    format!("cameras = {c}: 1 (2-D DIC) or 2 (stereo)"),
                ));
            }
        }
        if let Some(s) = &info.cam_suffix {
            crate::io::layout::check_suffixes(s).map_err(|e| e.in_file(path))?;
        }
        for (name, v) in [
            ("thickness_m", info.thickness_m),
            ("rho0", info.rho0),
            ("scale_m_per_px", info.scale_m_per_px),
            ("stereo_angle_deg", info.stereo_angle_deg),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0) {
                    return Err(Error::format(
                        path,
                        format!("{name} = {v}: must be positive"),
                    ));
                }
            }
        }
        Ok(info)
    }

    /// Plausibility guards ([`crate::guards`]) on the timing and the sample: the frame
    /// interval (1 ns – 1 ms), the record's duration, the time of frame 0 against the
    /// record, the thickness, density and image scale. `path` is the file named in the
    /// message.
    pub fn check_plausible(&self, path: &Path) -> Result<()> {
        use crate::guards;
        let named = |m: String| Error::format(path, m);
        guards::FRAME_INTERVAL
            .check(self.frame_interval_s)
            .map_err(named)?;
        if self.first_frame_time_s.abs() > 1e-3 {
            return Err(named(format!(
                "first_frame_time_s = {} s is more than 1 ms from contact: did you mean {} s \
                 (µs)? (values are in SI units; --no-guards accepts it as it is)",
                guards::fmt_g(self.first_frame_time_s),
                guards::fmt_g(self.first_frame_time_s * 1e-6)
            )));
        }
        if let Some(h) = self.thickness_m {
            guards::Range {
                name: "thickness_m",
                ..guards::THICKNESS
            }
            .check(h)
            .map_err(named)?;
        }
        if let Some(r) = self.rho0 {
            guards::DENSITY.check(r).map_err(named)?;
        }
        if let Some(sc) = self.scale_m_per_px {
            guards::Range {
                name: "scale_m_per_px",
                unit: "m/px",
                min: 1e-7,
                max: 1e-2,
                range_text: "0.1 µm/px – 10 mm/px",
                slips: &[(1e-3, "mm/px"), (1e-6, "µm/px")],
            }
            .check(sc)
            .map_err(named)?;
        }
        Ok(())
    }

    /// Frame times, s.
    pub fn times(&self, frames: usize) -> Vec<f64> {
        (0..frames)
            .map(|k| self.first_frame_time_s + k as f64 * self.frame_interval_s)
            .collect()
    }
}

fn missing_time() -> f64 {
    f64::NAN
}

/// How many cameras `process` uses: 1 when `experiment.toml` says `cameras = 1` or there is
/// neither a `frames/cam1` folder nor a camera-suffix layout in `frames/` (2-D DIC of cam0),
/// else 2.
pub fn camera_count(dir: &Path, info: &ExperimentInfo) -> usize {
    match info.cameras {
        Some(1) => 1,
        Some(_) => 2,
        None if layout::has_two_cameras(&dir.join("frames"), info.cam_suffix.as_ref()) => 2,
        None => 1,
    }
}

/// [`ExperimentInfo::load`], with `cam_suffix` replaced by `overrides` when given
/// (`process --cam-suffix`).
pub fn load_info(dir: &Path, overrides: Option<&[String; 2]>) -> Result<ExperimentInfo> {
    let mut info = ExperimentInfo::load(dir)?;
    if let Some(s) = overrides {
        layout::check_suffixes(s)?;
        info.cam_suffix = Some(s.clone());
    }
    Ok(info)
}

/// The `experiment.toml` that `shockdic init` writes: every key [`ExperimentInfo`] reads,
/// commented out, with its unit, range and purpose. Uncomment and fill at least
/// `frame_interval_s` and `first_frame_time_s`; the values shown are examples (the reference study's), not defaults.
pub const TEMPLATE: &str = r#"# experiment.toml: timing of the frames and the sample, read by `shockdic process`.
# Every value is SI (s, m, kg/m^3, m/s). Uncomment a line to use it: a line left commented
# keeps the default named in its comment. Unknown keys are refused.
# The frames go to frames/cam0/ and frames/cam1/ beside this file: one image per frame
# (8/16-bit grey TIFF, or JPEG/PNG/BMP; colour is read as its luminance; natural name order,
# no gaps in the numbering) or one multi-page TIFF each; or both cameras in frames/ with a
# camera suffix (cam_suffix below). Frame 0 of cam0 is the undeformed reference.

# REQUIRED. Time between frames, s (> 0). HPV-X2 at 10 Mfps: 100e-9. Typical 1e-9 ... 1e-3.
# frame_interval_s = 100e-9

# REQUIRED. Time of frame 0 after flyer-target contact, s (0 if frame 0 is at contact;
# within 1 ms). Frame k is at first_frame_time_s + k * frame_interval_s, and the shock
# velocity is the thickness over (arrival - contact): a wrong value gives a wrong Us.
# first_frame_time_s = 0.5e-6

# Frames per camera (optional): checked against both stacks, so a missing frame is caught.
# frame_count = 128

# Number of cameras (optional): 2 for stereo, 1 for 2-D DIC of cam0 (also chosen when
# there is no frames/cam1 folder).
# cameras = 2

# Both cameras' frames in frames/ itself, told apart by a file-name suffix (optional; or
# process --cam-suffix): frames/shot-0000_0.tif, frames/shot-0000_1.tif, ... Detected
# without this key when there is no frames/cam0 and every image ends in one of two suffixes.
# cam_suffix = ["_0", "_1"]

# Image scale at the specimen, m/px (> 0): required for 2-D DIC. For stereo, `process`
# checks the calibration against it (the reconstructed reference within 10 %). 70 um/px: 70e-6.
# scale_m_per_px = 70e-6

# Stereo angle of the rig as set up, degrees (optional, stereo only): the angle between the
# two cameras' optical axes. `process` checks the calibration against it (within 2 deg), so
# a calibration of another rig is refused instead of scaling W. The study's rig: 15.6.
# stereo_angle_deg = 15.6

# Sample (target) thickness, m (> 0; or `process --thickness`). 6.89 mm: 6.89e-3.
# Needed for the shock metrics (Us, stress, strain rate).
# thickness_m = 6.89e-3

# Initial density of the sample, kg/m^3 (> 0; or `process --rho0`). PMMA: 1186; the
# study's PMMA-glass composite: 1483.62. Needed for the stress.
# rho0 = 1483.62

# Hugoniot of the sample, Us = c0 + s * up (optional; or --c0, --s): the bulk sound speed
# c0 in m/s and the dimensionless slope s. Used for Bland's minimum thickness and the
# shock viscosity.
# c0 = 2900.0
# s = 1.49
"#;

/// `shockdic init DIR`: create `DIR/frames/cam0`, `DIR/frames/cam1` and write
/// [`TEMPLATE`] to `DIR/experiment.toml`. An existing `experiment.toml` is never replaced
/// (an error naming it); the folders are created if missing. Returns the file written.
pub fn init(dir: &Path) -> Result<PathBuf> {
    let path = dir.join("experiment.toml");
    if path.exists() {
        return Err(Error::format(
            &path,
            "already exists; init never overwrites it: edit it, or remove it first to get the \
             template",
        ));
    }
    for cam in ["cam0", "cam1"] {
        let d = dir.join("frames").join(cam);
        std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
    }
    // create_new: a file appearing between the check and the write is not replaced either.
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&path)
        .map_err(|e| Error::io(&path, e))?;
    f.write_all(TEMPLATE.as_bytes())
        .map_err(|e| Error::io(&path, e))?;
    Ok(path)
}

/// The two cameras' frame stacks of an experiment folder, checked against each other and
/// against `experiment.toml`.
pub fn open_stacks(dir: &Path, info: &ExperimentInfo) -> Result<[FrameStack; 2]> {
    let [s0, s1] = layout::camera_stacks(&dir.join("frames"), info.cam_suffix.as_ref())?;
    let paths: [PathBuf; 2] = [s0.location(), s1.location()];
    check_numbering(&s0)?;
    check_numbering(&s1)?;
    if s0.len() != s1.len() {
        return Err(Error::format(
            &paths[1],
            format!(
                "{} frames, but {} has {}: the cameras' stacks must have the same frame count",
                s1.len(),
                paths[0].display(),
                s0.len()
            ),
        ));
    }
    if let Some(n) = info.frame_count {
        if n != s0.len() {
            return Err(Error::format(
                &paths[0],
                format!(
                    "{} frames, but experiment.toml says frame_count = {n} (a frame is missing?)",
                    s0.len()
                ),
            ));
        }
    }
    if s0.width() != s1.width() || s0.height() != s1.height() {
        return Err(Error::format(
            &paths[1],
            format!(
                "{}x{} px frames, but cam0's are {}x{} px",
                s1.width(),
                s1.height(),
                s0.width(),
                s0.height()
            ),
        ));
    }
    if s0.len() < 3 {
        return Err(Error::format(
            &paths[0],
            format!("{} frames: at least 3 are needed", s0.len()),
        ));
    }
    Ok([s0, s1])
}

/// In a folder stack whose file names end in frame numbers (`frame_0000.tif` …), a gap in
/// the numbering is a missing frame: refuse it rather than silently shift the times.
pub fn check_numbering(stack: &FrameStack) -> Result<()> {
    let paths = stack.paths();
    let numbers: Option<Vec<u64>> = (0..paths.len())
        .map(|i| {
            // Without the camera suffix: `shot-0007_1` is frame 7.
            let stem = stack.frame_stem(i)?;
            let digits: String = stem
                .chars()
                .rev()
                .take_while(char::is_ascii_digit)
                .collect::<Vec<_>>()
                .into_iter()
                .rev()
                .collect();
            digits.parse::<u64>().ok()
        })
        .collect();
    if let Some(n) = numbers {
        for (w, p) in n.windows(2).zip(paths.windows(2)) {
            if w[1] != w[0] + 1 {
                return Err(Error::format(
                    &p[1],
                    format!(
                        "frame number {} follows {} ({}): frame(s) missing from the stack",
                        w[1],
                        w[0],
                        p[0].display()
                    ),
                ));
            }
        }
    }
    Ok(())
}
