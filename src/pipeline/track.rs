//! Tracking and triangulation of every frame: cam0 reference → cam0 frame k and cam0
//! reference → cam1 frame k (the first of these is the stereo match), each seeded from the
//! previous frame's solution, then every point's two pixels are triangulated and expressed
//! in the specimen frame fitted to the reference points.
//!
//! Frames are decoded one at a time from disk: only the reference, the current pair and the
//! two previous fields are in memory, plus the per-point output arrays.

use std::time::Instant;

use nalgebra::{Vector2, Vector3};
use rayon::prelude::*;

use crate::correlation::{
    correlate_prepared, correlate_prepared_pair, CorrelationConfig, Field, PreparedReference,
};
use crate::io::FrameStack;
use crate::triangulation::{SpecimenFrame, TriangulationFailure, Triangulator};
use crate::{Error, Result};

use super::status;

/// Displacements of every point in the specimen frame.
#[derive(Debug, Clone)]
pub struct Tracked {
    /// Grid points per row.
    pub nx: usize,
    /// Grid rows.
    pub ny: usize,
    /// cam0 reference pixel of each point, `[point]`.
    pub px: Vec<f64>,
    /// cam0 reference pixel of each point, `[point]`.
    pub py: Vec<f64>,
    /// Reference position in the specimen frame, m, `[point]` (NaN where not reconstructed).
    pub reference_m: Vec<[f64; 3]>,
    /// The specimen frame.
    pub frame: SpecimenFrame,
    /// U, V, W, `[frame][point]`, m.
    pub displacement_m: [Vec<f64>; 3],
    /// Standard uncertainty of W (frame k's and the reference's errors combined), m.
    pub sigma_w_m: Vec<f64>,
    /// Per point: RMS over frames of the per-frame σ of each component that varies from frame
    /// to frame, m. Every frame is matched against the same reference subset, whose image
    /// noise contributes half of the correlation's variance (equal noise in both images) and
    /// the same error to every frame: that half is left out, since a constant error does not
    /// enter a velocity.
    pub sigma_rms_m: Vec<[f64; 3]>,
    /// RMS reprojection error, undistorted px, `[frame][point]`.
    pub reprojection_px: Vec<f32>,
    /// Status code, `[frame][point]` (see [`status`]).
    pub status: Vec<u8>,
    /// Seconds spent decoding frames, correlating, triangulating.
    pub seconds: [f64; 3],
    /// Mean IC-GN iterations per valid point, cam0 and cam1 (over frames ≥ 1).
    pub mean_iterations: [f64; 2],
}

/// What [`track`] may leave out.
#[derive(Debug, Clone, Default)]
pub struct TrackOptions {
    /// Track only the first this many frames (`Some(1)`: the reference's stereo match only).
    pub frames: Option<usize>,
    /// Use this specimen frame instead of fitting one to the reference points (so that a
    /// run on part of the grid expresses its points in the whole grid's frame).
    pub frame: Option<SpecimenFrame>,
}

/// Track and triangulate every frame of the two stacks.
pub fn track(
    stacks: &[FrameStack; 2],
    tri: &Triangulator,
    cfg: &CorrelationConfig,
    stereo_search_px: usize,
    progress: bool,
    opts: &TrackOptions,
) -> Result<Tracked> {
    let nt = opts
        .frames
        .map_or(stacks[0].len(), |n| n.clamp(1, stacks[0].len()));
    let mut secs = [0.0f64; 3];
    let clock = Instant::now();
    let reference = stacks[0].frame(0)?;
    secs[0] += clock.elapsed().as_secs_f64();
    let quiet_cfg = CorrelationConfig {
        progress: false,
        ..cfg.clone()
    };
    let stereo_cfg = CorrelationConfig {
        search_px: stereo_search_px,
        ..quiet_cfg.clone()
    };
    // Every correlation of the run is against cam0's reference: prepare it once.
    let prepared = PreparedReference::new(&reference, &quiet_cfg).map_err(|e| match e {
        Error::Invalid { what, message } => Error::Invalid {
            what: format!("{}: {what}", stacks[0].label(0)),
            message,
        },
        other => other,
    })?;
    let bar = if progress {
        indicatif::ProgressBar::new(nt as u64).with_message("tracking")
    } else {
        indicatif::ProgressBar::hidden()
    };
    let label = |c: usize, k: usize| stacks[c].label(k);
    let mut prev: Option<[Field; 2]> = None;
    let mut prev2: Option<[Field; 2]> = None;
    let mut out: Option<Tracked> = None;
    // Reference positions in cam0's frame, and their σ_z in the specimen frame.
    let mut ref_cam0: Vec<Option<Vector3<f64>>> = Vec::new();
    let mut ref_sigma_z: Vec<f64> = Vec::new();
    let mut iters = [(0.0, 0usize); 2];
    for k in 0..nt {
        let clock = Instant::now();
        let f0 = if k == 0 {
            reference.clone()
        } else {
            stacks[0].frame(k)?
        };
        let f1 = stacks[1].frame(k)?;
        secs[0] += clock.elapsed().as_secs_f64();
        let clock = Instant::now();
        let with_frame = |c: usize, e: Error| -> Error {
            match e {
                Error::Invalid { what, message } => Error::Invalid {
                    what: format!("{}: {what}", label(c, k)),
                    message,
                },
                other => other,
            }
        };
        let fields = match &prev {
            None => [
                correlate_prepared(&prepared, &f0, &quiet_cfg, None)
                    .map_err(|e| with_frame(0, e))?,
                correlate_prepared(&prepared, &f1, &stereo_cfg, None)
                    .map_err(|e| with_frame(1, e))?,
            ],
            Some([p0, p1]) => {
                // Seeds extrapolated linearly from the last two frames (exact for a surface
                // moving at constant velocity, so IC-GN starts within the noise).
                let (s0, s1) = match &prev2 {
                    Some([q0, q1]) => (extrapolate(p0, q0), extrapolate(p1, q1)),
                    None => (p0.clone(), p1.clone()),
                };
                // Both cameras against cam0's reference, each subset loaded once.
                correlate_prepared_pair(&prepared, [&f0, &f1], &quiet_cfg, [&s0, &s1]).map_err(
                    |e| match e {
                        Error::Invalid { what, message } => Error::Invalid {
                            what: format!("{} / {}: {what}", label(0, k), label(1, k)),
                            message,
                        },
                        other => other,
                    },
                )?
            }
        };
        secs[1] += clock.elapsed().as_secs_f64();
        if k > 0 {
            for (c, f) in fields.iter().enumerate() {
                let n = f.valid_count();
                iters[c].0 += f.mean_iterations() * n as f64;
                iters[c].1 += n;
            }
        }
        let clock = Instant::now();
        let np = fields[0].points.len();
        // Triangulate every point of this frame.
        let tri_k: Vec<std::result::Result<crate::triangulation::Point3, u8>> = fields[0]
            .points
            .par_iter()
            .zip(&fields[1].points)
            .map(|(a, b)| {
                if !a.status.is_valid() {
                    return Err(status::CAM0_FAILED);
                }
                if !b.status.is_valid() {
                    return Err(status::CAM1_FAILED);
                }
                let p0 = Vector2::new(a.x + a.u, a.y + a.v);
                let p1 = Vector2::new(b.x + b.u, b.y + b.v);
                let sg = [a.sigma_u_px, a.sigma_v_px, b.sigma_u_px, b.sigma_v_px];
                let sg = if sg.iter().all(|s| s.is_finite()) {
                    Some(sg)
                } else {
                    None
                };
                tri.triangulate(p0, p1, sg).map_err(|f| match f {
                    TriangulationFailure::Reprojection => status::REPROJECTION,
                    _ => status::TRIANGULATION_FAILED,
                })
            })
            .collect();
        if k == 0 {
            ref_cam0 = tri_k.iter().map(|r| r.ok().map(|p| p.position_m)).collect();
            let pts: Vec<Vector3<f64>> = ref_cam0.iter().flatten().copied().collect();
            let grid = &fields[0];
            let (nx, ny) = (grid.nx, grid.ny);
            let centre = (grid.points[0].x + grid.points[nx * ny - 1].x) * 0.5;
            let middle = (grid.points[0].y + grid.points[nx * ny - 1].y) * 0.5;
            let ray = tri.ray0(Vector2::new(centre, middle))?;
            let fitted = match opts.frame {
                Some(f) => Ok(f),
                None => SpecimenFrame::fit(&pts, ray),
            };
            let frame = fitted.map_err(|e| match e {
                Error::Invalid { message, .. } => Error::Invalid {
                    what: format!("reference frames {} and {}", label(0, 0), label(1, 0)),
                    message: format!(
                        "{message} ({} of {} points matched between the cameras){}",
                        pts.len(),
                        np,
                        if 2 * pts.len() < np {
                            "; calibration check `stereo match`: is one camera's image \
                             mirrored or rotated (a mirror in its path, a flip on export), \
                             are the frames from another view, or is the calibration \
                             another rig's?"
                        } else {
                            ""
                        }
                    ),
                },
                other => other,
            })?;
            ref_sigma_z = tri_k
                .iter()
                .map(|r| match r {
                    Ok(p) => frame.covariance_from_cam0(&p.covariance_m2)[(2, 2)].sqrt(),
                    Err(_) => f64::NAN,
                })
                .collect();
            let reference_m = ref_cam0
                .iter()
                .map(|p| match p {
                    Some(p) => {
                        let s = frame.from_cam0(p);
                        [s.x, s.y, s.z]
                    }
                    None => [f64::NAN; 3],
                })
                .collect();
            let nan = || vec![f64::NAN; nt * np];
            out = Some(Tracked {
                nx,
                ny,
                px: grid.points.iter().map(|p| p.x).collect(),
                py: grid.points.iter().map(|p| p.y).collect(),
                reference_m,
                frame,
                displacement_m: [nan(), nan(), nan()],
                sigma_w_m: nan(),
                sigma_rms_m: vec![[0.0; 3]; np],
                reprojection_px: vec![f32::NAN; nt * np],
                status: vec![status::NO_REFERENCE; nt * np],
                seconds: [0.0; 3],
                mean_iterations: [0.0; 2],
            });
        }
        let o = out
            .as_mut()
            .ok_or_else(|| Error::invalid("tracking", "no reference frame"))?;
        for (p, r) in tri_k.iter().enumerate() {
            let idx = k * np + p;
            let Some(x_ref) = ref_cam0[p] else {
                o.status[idx] = if k == 0 {
                    *r.as_ref().err().unwrap_or(&status::TRIANGULATION_FAILED)
                } else {
                    status::NO_REFERENCE
                };
                continue;
            };
            match r {
                Err(code) => o.status[idx] = *code,
                Ok(q) => {
                    let d = o.frame.vector_from_cam0(&(q.position_m - x_ref));
                    let cov = o.frame.covariance_from_cam0(&q.covariance_m2);
                    for c in 0..3 {
                        o.displacement_m[c][idx] = d[c];
                        o.sigma_rms_m[p][c] += 0.5 * cov[(c, c)];
                    }
                    o.sigma_w_m[idx] = (cov[(2, 2)] + ref_sigma_z[p].powi(2)).sqrt();
                    o.reprojection_px[idx] = q.reprojection_px as f32;
                    o.status[idx] = status::OK;
                }
            }
        }
        secs[2] += clock.elapsed().as_secs_f64();
        prev2 = prev.replace(fields);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let mut o = out.ok_or_else(|| Error::invalid("tracking", "no frames"))?;
    let np = o.px.len();
    for p in 0..np {
        let n = (0..nt)
            .filter(|&k| o.status[k * np + p] == status::OK)
            .count();
        for c in 0..3 {
            o.sigma_rms_m[p][c] = if n > 0 {
                (o.sigma_rms_m[p][c] / n as f64).sqrt()
            } else {
                f64::NAN
            };
        }
    }
    o.seconds = secs;
    o.mean_iterations = [0, 1].map(|c| iters[c].0 / iters[c].1.max(1) as f64);
    Ok(o)
}

/// The field `2·last − before` (the warp of every point valid in both), else `last`.
pub(crate) fn extrapolate(last: &Field, before: &Field) -> Field {
    let mut f = last.clone();
    for (p, q) in f.points.iter_mut().zip(&before.points) {
        if p.status.is_valid() && q.status.is_valid() {
            p.u = 2.0 * p.u - q.u;
            p.v = 2.0 * p.v - q.v;
            p.du_dx = 2.0 * p.du_dx - q.du_dx;
            p.du_dy = 2.0 * p.du_dy - q.du_dy;
            p.dv_dx = 2.0 * p.dv_dx - q.dv_dx;
            p.dv_dy = 2.0 * p.dv_dy - q.dv_dy;
        }
    }
    f
}
