//! Subset digital image correlation: a displacement field between a reference and a deformed
//! frame (or between the two cameras' reference frames for stereo).
//!
//! For every point of a regular grid (spacing `step_px`) a square subset of the reference is
//! matched in the deformed frame with a first-order (affine) shape function by minimising the
//! ZNSSD criterion ([`criterion`]) with inverse-compositional Gauss–Newton ([`icgn`]) on a
//! cubic B-spline model of the deformed frame ([`interp`]). Initial guesses come from FFT
//! cross-correlation at seed points and reliability-guided propagation ([`initial`]); in a
//! frame sequence the previous frame's solution seeds the next ([`correlate_from`],
//! [`correlate_sequence`]). Every point carries a [`PointStatus`]; failed points have NaN
//! displacements. Stereo matches (cam0 → cam1 reference frames) can be checked against a
//! calibration's epipolar geometry ([`epipolar::epipolar_check`]).
//!
//! Conventions: pixel centres at integer coordinates, origin top-left, x right, y down. A
//! point's `(x, y)` is its subset centre in the reference frame; `(u, v)` moves it to
//! `(x + u, y + v)` in the deformed frame.
//!
//! Cost per point (subset n px): the reference subset's sums (mean, contrast, steepest-descent
//! sums and the 18 Hessian moments) come from a moment table (`subset::MomentTable`) built once per reference
//! frame and grid with separable column and window sums (≈ 1,100 multiply–adds a point at a
//! 1 px step; a sequence reuses it for every frame and both cameras), so loading a subset only
//! copies its pixels. Each IC-GN iteration is one pass over the n pixels fused with the
//! accumulation of the update ([`interp::Interpolator::subset_sums`]); nothing is allocated per
//! point. The B-spline is a per-cell polynomial table built once per deformed frame, so a
//! sample is 16 contiguous `f32` and two Horner schemes; on processors with AVX2/FMA the pass
//! runs four pixels at a time (`BSpline3::subset_sums_avx2`, tested against the portable
//! path). What bounds the speed (callgrind, subset 21, step 1, 2 % noise): the samples, about
//! 24 instructions each and half of all instructions, ≈ 3 × 441 per point.

pub mod criterion;
pub mod epipolar;
pub mod icgn;
pub mod initial;
pub mod interp;
pub mod output;
pub mod shape;
pub mod status;
pub mod subset;

use rayon::prelude::*;

use crate::io::Frame;
use crate::{Error, Result};

pub use icgn::{IcgnOutcome, IcgnSettings};
use initial::{FftCc, Tile};
use interp::{BSpline3, Bilinear, Interpolator};
pub use output::FieldFormat;
pub use shape::{ShapeFunction, Warp};
pub use status::PointStatus;
use subset::{MomentGrid, MomentTable, ReferenceImage, ReferenceSubset};

/// Which interpolation model of the deformed frame IC-GN samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum Interpolation {
    /// Cubic B-spline with exact prefilter (use this).
    #[default]
    BSpline3,
    /// Bilinear: only as a comparison (large systematic error).
    Bilinear,
}

/// A rectangle of subset centres, inclusive, px.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Roi {
    /// Left, px.
    pub x0: usize,
    /// Top, px.
    pub y0: usize,
    /// Right (inclusive), px.
    pub x1: usize,
    /// Bottom (inclusive), px.
    pub y1: usize,
}

impl std::str::FromStr for Roi {
    type Err = Error;
    /// Parse `x0,y0,x1,y1`.
    fn from_str(s: &str) -> Result<Self> {
        let v: Vec<usize> = s
            .split(',')
            .map(|t| t.trim().parse::<usize>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| Error::invalid("roi", format!("`{s}`: {e}; expected x0,y0,x1,y1")))?;
        if v.len() != 4 {
            return Err(Error::invalid(
                "roi",
                format!("`{s}`: expected four numbers x0,y0,x1,y1"),
            ));
        }
        Ok(Roi {
            x0: v[0],
            y0: v[1],
            x1: v[2],
            y1: v[3],
        })
    }
}

/// Configuration of the correlation stage.
#[derive(Debug, Clone, PartialEq)]
pub struct CorrelationConfig {
    /// Subset side, px (odd, ≥ 7).
    pub subset_px: usize,
    /// Grid spacing of the points, px (≥ 1).
    pub step_px: usize,
    /// Subset shape function.
    pub shape: ShapeFunction,
    /// Interpolation of the deformed frame.
    pub interpolation: Interpolation,
    /// IC-GN stops when an update moves no subset pixel by more than this, px. Seeds use a
    /// tenth of it. (Measured at subset 21, step 1: 1e-2 halves the work — 1.04 instead of 2.0
    /// iterations per point — with unchanged errors for subsets ≥ 17, but the random error of
    /// 11 px subsets grows by 12 %; hence the default 1e-3.)
    pub convergence_px: f64,
    /// IC-GN also stops when its update is within this many standard uncertainties of the
    /// solution (the Mahalanobis length `√(Δpᵀ cov(p)⁻¹ Δp)` of the update over all six warp
    /// parameters, with the point's own residual noise); 0 disables it. What further
    /// iterations would change is a few per cent of that: measured at subset 21 on a 2 %-noise
    /// pair, the default 1 takes 1.43 instead of 2.95 iterations per point and moves the
    /// result by 0.033 σ RMS. Seeds do not use it. In noise-free images it never triggers.
    pub convergence_sigma: f64,
    /// IC-GN iteration cap per point.
    pub max_iterations: usize,
    /// Points whose final ZNCC is below this are `LowCorrelation` (0 … 1).
    pub min_cc: f64,
    /// A subset whose weaker-direction mean squared gradient is below
    /// `min_texture_snr · σ_noise²` is `LowTexture`.
    pub min_texture_snr: f64,
    /// Image noise σ, grey levels; `None` estimates it from the reference frame.
    pub noise_sigma: Option<f64>,
    /// FFT-CC search radius for seeds, px (covers the largest displacement or disparity).
    pub search_px: usize,
    /// Side of a propagation tile, px (tiles are solved independently, in parallel).
    pub tile_px: usize,
    /// The warped subset must stay this far inside the outer pixel centres, px: the B-spline's
    /// boundary condition biases interpolation between the last two or three pixels of a frame
    /// (by ~0.01 px at the last pixel, measured). The default ROI keeps reference subsets one
    /// pixel farther inside.
    pub border_px: usize,
    /// Worker threads; 0 uses all available.
    pub threads: usize,
    /// Subset centres to correlate; `None` is every centre whose subset fits in the frame.
    pub roi: Option<Roi>,
    /// Usable pixels of the reference frame (row-major, `true` = use); `None` uses all.
    pub mask: Option<Vec<bool>>,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

impl Default for CorrelationConfig {
    fn default() -> Self {
        CorrelationConfig {
            subset_px: 21,
            step_px: 1,
            shape: ShapeFunction::Affine,
            interpolation: Interpolation::BSpline3,
            convergence_px: 1e-3,
            convergence_sigma: 1.0,
            max_iterations: 30,
            min_cc: 0.9,
            min_texture_snr: 3.0,
            noise_sigma: None,
            search_px: 32,
            tile_px: 64,
            border_px: 2,
            threads: 0,
            roi: None,
            mask: None,
            progress: false,
        }
    }
}

impl CorrelationConfig {
    /// Check the configuration on its own (frame-dependent checks happen in [`correlate`]).
    pub fn validate(&self) -> Result<()> {
        if self.subset_px < 7 || self.subset_px % 2 == 0 {
            return Err(Error::invalid(
                "subset_px",
                format!("{} px: must be odd and at least 7", self.subset_px),
            ));
        }
        if self.step_px == 0 {
            return Err(Error::invalid("step_px", "must be at least 1 px"));
        }
        if !(self.convergence_px.is_finite() && self.convergence_px > 0.0) {
            return Err(Error::invalid(
                "convergence_px",
                "must be a positive number of px",
            ));
        }
        if !(self.convergence_sigma.is_finite() && self.convergence_sigma >= 0.0) {
            return Err(Error::invalid(
                "convergence_sigma",
                "must be a number of standard uncertainties ≥ 0 (0 disables the test)",
            ));
        }
        if self.max_iterations == 0 {
            return Err(Error::invalid("max_iterations", "must be at least 1"));
        }
        if !(self.min_cc.is_finite() && (-1.0..=1.0).contains(&self.min_cc)) {
            return Err(Error::invalid("min_cc", "must be in −1 … 1"));
        }
        if !(self.min_texture_snr.is_finite() && self.min_texture_snr >= 0.0) {
            return Err(Error::invalid("min_texture_snr", "must be ≥ 0"));
        }
        if let Some(s) = self.noise_sigma {
            if !(s.is_finite() && s > 0.0) {
                return Err(Error::invalid(
                    "noise_sigma",
                    "must be a positive grey level",
                ));
            }
        }
        if self.tile_px == 0 {
            return Err(Error::invalid("tile_px", "must be at least 1 px"));
        }
        if let Some(r) = self.roi {
            if r.x1 < r.x0 || r.y1 < r.y0 {
                return Err(Error::invalid("roi", "x1 ≥ x0 and y1 ≥ y0 required"));
            }
        }
        Ok(())
    }
}

/// One point of a displacement field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldPoint {
    /// Subset centre in the reference frame, px.
    pub x: f64,
    /// Subset centre in the reference frame, px.
    pub y: f64,
    /// Displacement, px (NaN unless converged).
    pub u: f64,
    /// Displacement, px (NaN unless converged).
    pub v: f64,
    /// ∂u/∂x.
    pub du_dx: f64,
    /// ∂u/∂y.
    pub du_dy: f64,
    /// ∂v/∂x.
    pub dv_dx: f64,
    /// ∂v/∂y.
    pub dv_dy: f64,
    /// ZNCC of the match (NaN when never evaluated).
    pub cc: f64,
    /// IC-GN iterations spent.
    pub iterations: u32,
    /// Outcome.
    pub status: PointStatus,
    /// Standard uncertainty of u from the residual and the subset's gradients, px.
    pub sigma_u_px: f64,
    /// Standard uncertainty of v, px.
    pub sigma_v_px: f64,
}

impl FieldPoint {
    /// The point's warp (zero where not valid).
    pub fn warp(&self) -> Warp {
        let z = |v: f64| if v.is_finite() { v } else { 0.0 };
        Warp {
            p: [
                z(self.u),
                z(self.du_dx),
                z(self.du_dy),
                z(self.v),
                z(self.dv_dx),
                z(self.dv_dy),
            ],
        }
    }
}

/// A displacement field on a regular grid of subset centres.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    /// Points per row.
    pub nx: usize,
    /// Rows.
    pub ny: usize,
    /// Subset side, px.
    pub subset_px: usize,
    /// Grid spacing, px.
    pub step_px: usize,
    /// Row-major points (`points[j * nx + i]`).
    pub points: Vec<FieldPoint>,
}

impl Field {
    /// Number of points with status `Converged`.
    pub fn valid_count(&self) -> usize {
        self.points.iter().filter(|p| p.status.is_valid()).count()
    }

    /// Mean IC-GN iterations over the valid points.
    pub fn mean_iterations(&self) -> f64 {
        let (s, n) = self
            .points
            .iter()
            .filter(|p| p.status.is_valid())
            .fold((0.0, 0usize), |(s, n), p| (s + p.iterations as f64, n + 1));
        if n == 0 {
            0.0
        } else {
            s / n as f64
        }
    }

    /// The point whose subset centre is `(x, y)`, if it is on the grid.
    pub fn at(&self, x: usize, y: usize) -> Option<&FieldPoint> {
        let p0 = self.points.first()?;
        let (x0, y0) = (p0.x as usize, p0.y as usize);
        if x < x0 || y < y0 || (x - x0) % self.step_px != 0 || (y - y0) % self.step_px != 0 {
            return None;
        }
        let (i, j) = ((x - x0) / self.step_px, (y - y0) / self.step_px);
        if i >= self.nx || j >= self.ny {
            return None;
        }
        self.points.get(j * self.nx + i)
    }
}

/// Internal per-point result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PointResult {
    pub warp: Warp,
    pub cc: f64,
    pub iterations: u32,
    pub status: PointStatus,
    pub sigma_u: f64,
    pub sigma_v: f64,
}

impl PointResult {
    pub(crate) fn failed(status: PointStatus) -> Self {
        PointResult {
            warp: Warp::default(),
            cc: f64::NAN,
            iterations: 0,
            status,
            sigma_u: f64::NAN,
            sigma_v: f64::NAN,
        }
    }
}

/// Per-thread buffers.
pub(crate) struct Scratch {
    rs: ReferenceSubset,
    line: Vec<f32>,
    fft: FftCc,
}

impl Scratch {
    fn new(cfg: &CorrelationConfig) -> Self {
        Scratch {
            rs: ReferenceSubset::with_shape(cfg.subset_px, cfg.shape),
            line: vec![0.0; cfg.subset_px],
            fft: FftCc::new(cfg.subset_px, cfg.search_px),
        }
    }
}

/// The grid of points: centres `x0 + i·step`, `y0 + j·step`.
#[derive(Debug, Clone, Copy)]
struct Grid {
    x0: usize,
    y0: usize,
    nx: usize,
    ny: usize,
    step: usize,
}

/// Everything a worker needs to solve points of one frame pair.
pub(crate) struct Context<'a> {
    reference: &'a ReferenceImage,
    moments: &'a MomentTable,
    deformed: &'a Frame,
    def: &'a dyn SolvePoints,
    grid: Grid,
    subset_half: usize,
    pub(crate) step_px: usize,
    pub(crate) seed_spacing_points: usize,
    pub(crate) max_seed_attempts: usize,
    settings: IcgnSettings,
    min_cc: f64,
    min_texture: f64,
    /// A previous field seeding this one, and its mean valid displacement (rounded).
    prior: Option<&'a Field>,
    prior_centre: (isize, isize),
}

/// Object-safe bridge to the monomorphised IC-GN (one vtable call per point, not per pixel).
trait SolvePoints: Sync {
    fn solve(
        &self,
        rs: &ReferenceSubset,
        guess: Warp,
        s: &IcgnSettings,
        line: &mut [f32],
    ) -> IcgnOutcome;
}

struct Solver<I: Interpolator>(I);

impl<I: Interpolator> SolvePoints for Solver<I> {
    fn solve(
        &self,
        rs: &ReferenceSubset,
        guess: Warp,
        s: &IcgnSettings,
        line: &mut [f32],
    ) -> IcgnOutcome {
        icgn::solve(rs, &self.0, guess, s, line)
    }
}

impl Context<'_> {
    /// Status of a point that cannot be correlated at all (subset outside, centre masked).
    pub(crate) fn precheck(&self, gi: usize, gj: usize) -> Option<PointStatus> {
        let (cx, cy) = self.centre(gi, gj);
        let h = self.reference_half();
        if cx < h || cy < h || cx + h >= self.reference.width || cy + h >= self.reference.height {
            return Some(PointStatus::OutOfBounds);
        }
        if !self.reference.usable(cx, cy) {
            return Some(PointStatus::Masked);
        }
        if self.reference.texture(cx, cy, h) < self.min_texture {
            return Some(PointStatus::LowTexture);
        }
        None
    }

    fn reference_half(&self) -> usize {
        self.subset_half
    }

    fn centre(&self, gi: usize, gj: usize) -> (usize, usize) {
        (
            self.grid.x0 + gi * self.grid.step,
            self.grid.y0 + gj * self.grid.step,
        )
    }

    /// Solve grid point `(gi, gj)` from `guess`.
    pub(crate) fn solve_point(
        &self,
        gi: usize,
        gj: usize,
        guess: Warp,
        sc: &mut Scratch,
    ) -> PointResult {
        self.solve_with(gi, gj, guess, &self.settings, sc)
    }

    fn solve_with(
        &self,
        gi: usize,
        gj: usize,
        guess: Warp,
        settings: &IcgnSettings,
        sc: &mut Scratch,
    ) -> PointResult {
        if let Err(st) = self.load(gi, gj, sc) {
            return PointResult::failed(st);
        }
        self.solve_loaded(guess, settings, sc)
    }

    /// Load grid point `(gi, gj)`'s reference subset into the scratch.
    fn load(&self, gi: usize, gj: usize, sc: &mut Scratch) -> std::result::Result<(), PointStatus> {
        let (cx, cy) = self.centre(gi, gj);
        let m = self.moments.get(gi, gj)?;
        if m.texture < self.min_texture {
            return Err(PointStatus::LowTexture);
        }
        sc.rs.load_with(self.reference, cx, cy, m);
        Ok(())
    }

    /// Solve the subset already in the scratch (loaded by [`Context::load`] from the same
    /// reference) against this context's deformed frame.
    fn solve_loaded(&self, guess: Warp, settings: &IcgnSettings, sc: &mut Scratch) -> PointResult {
        let o = self.def.solve(&sc.rs, guess, settings, &mut sc.line);
        let mut status = o.status;
        if status == PointStatus::Converged && (o.cc.is_nan() || o.cc < self.min_cc) {
            status = PointStatus::LowCorrelation;
        }
        PointResult {
            warp: o.warp,
            cc: o.cc,
            iterations: o.iterations,
            status,
            sigma_u: o.sigma_u_px,
            sigma_v: o.sigma_v_px,
        }
    }

    /// Solve grid point `(gi, gj)` from an FFT-CC guess.
    pub(crate) fn solve_seed(&self, gi: usize, gj: usize, sc: &mut Scratch) -> PointResult {
        let (cx, cy) = self.centre(gi, gj);
        // Search around the prior solution of this point, else the prior field's mean.
        let centre = self
            .prior
            .and_then(|f| f.points.get(gj * self.grid.nx + gi))
            .filter(|p| p.status.is_valid())
            .map_or(self.prior_centre, |p| {
                (p.u.round() as isize, p.v.round() as isize)
            });
        match initial::fft_guess(&mut sc.fft, self.reference, self.deformed, cx, cy, centre) {
            // Seeds start from a coarse guess and every neighbour inherits their solution:
            // converge them ten times tighter, so no seed error spreads over the field.
            Some(g) => {
                let tight = IcgnSettings {
                    convergence_px: self.settings.convergence_px / 10.0,
                    convergence_sigma: 0.0,
                    max_iterations: self.settings.max_iterations * 2,
                    ..self.settings
                };
                self.solve_with(gi, gj, g, &tight, sc)
            }
            None => PointResult::failed(PointStatus::NoInitialGuess),
        }
    }
}

/// Correlate `deformed` against `reference`: FFT-CC seeds and reliability-guided propagation.
///
/// Also the stereo matching between the two cameras' reference frames (set `search_px` above
/// the largest disparity).
pub fn correlate(reference: &Frame, deformed: &Frame, cfg: &CorrelationConfig) -> Result<Field> {
    run(reference, deformed, cfg, None)
}

/// Correlate `deformed` against `reference`, seeding every point from `previous` (a field of
/// the same grid, typically the preceding frame of a sequence). Points whose seeded solve fails
/// are retried by propagation from valid neighbours, then from FFT-CC seeds searched around the
/// previous solution (so the motion may grow beyond `search_px` over a sequence).
pub fn correlate_from(
    reference: &Frame,
    deformed: &Frame,
    cfg: &CorrelationConfig,
    previous: &Field,
) -> Result<Field> {
    run(reference, deformed, cfg, Some(previous))
}

/// Correlate every frame of a sequence against `reference`; frame k + 1 is seeded from the
/// solution of frame k.
pub fn correlate_sequence(
    reference: &Frame,
    frames: &[Frame],
    cfg: &CorrelationConfig,
) -> Result<Vec<Field>> {
    let mut out: Vec<Field> = Vec::with_capacity(frames.len());
    for (k, f) in frames.iter().enumerate() {
        let field = match out.last() {
            None => correlate(reference, f, cfg),
            Some(prev) => correlate_from(reference, f, cfg, prev),
        }
        .map_err(|e| match e {
            Error::Invalid { what, message } => Error::Invalid {
                what: format!("frame {k}: {what}"),
                message,
            },
            other => other,
        })?;
        out.push(field);
    }
    Ok(out)
}

fn make_grid(reference: &Frame, cfg: &CorrelationConfig) -> Result<Grid> {
    // One pixel of slack beyond the border, so that small motions keep edge points valid.
    let h = cfg.subset_px / 2 + cfg.border_px + 1;
    let (w, ht) = (reference.width, reference.height);
    let roi = match cfg.roi {
        Some(r) => {
            if r.x1 >= w || r.y1 >= ht {
                return Err(Error::invalid(
                    "roi",
                    format!(
                        "{},{},{},{} reaches outside the {w}x{ht} px frame",
                        r.x0, r.y0, r.x1, r.y1
                    ),
                ));
            }
            r
        }
        None => {
            if w < 2 * h + 1 || ht < 2 * h + 1 {
                return Err(Error::invalid(
                    "subset_px",
                    format!(
                        "{} px subsets (plus the {} px border) do not fit in a {w}x{ht} px frame",
                        cfg.subset_px, cfg.border_px
                    ),
                ));
            }
            Roi {
                x0: h,
                y0: h,
                x1: w - 1 - h,
                y1: ht - 1 - h,
            }
        }
    };
    Ok(Grid {
        x0: roi.x0,
        y0: roi.y0,
        nx: (roi.x1 - roi.x0) / cfg.step_px + 1,
        ny: (roi.y1 - roi.y0) / cfg.step_px + 1,
        step: cfg.step_px,
    })
}

/// A reference frame prepared once for many correlations: its interpolation model's
/// gradients, the texture tables and the noise estimate (what every [`correlate`] call would
/// otherwise rebuild). A sequence correlated against one reference — every frame of both
/// cameras against cam0's reference — prepares it once ([`correlate_prepared`]).
#[derive(Debug, Clone)]
pub struct PreparedReference {
    frame: Frame,
    image: ReferenceImage,
    moments: MomentCache,
    sigma: f64,
    interpolation: Interpolation,
    mask: Option<Vec<bool>>,
    noise_sigma: Option<f64>,
}

impl PreparedReference {
    /// Prepare `reference` for the interpolation, mask and noise settings of `cfg`.
    pub fn new(reference: &Frame, cfg: &CorrelationConfig) -> Result<Self> {
        cfg.validate()?;
        check_frame("reference frame", reference)?;
        if let Some(m) = &cfg.mask {
            if m.len() != reference.width * reference.height {
                return Err(Error::invalid(
                    "mask",
                    format!(
                        "{} values for a {}x{} px frame",
                        m.len(),
                        reference.width,
                        reference.height
                    ),
                ));
            }
        }
        let mask = cfg.mask.as_deref();
        let image = match cfg.interpolation {
            Interpolation::BSpline3 => {
                ReferenceImage::new(reference, &BSpline3::new(reference), mask)
            }
            Interpolation::Bilinear => {
                ReferenceImage::new(reference, &Bilinear::new(reference), mask)
            }
        };
        let sigma = cfg
            .noise_sigma
            .unwrap_or_else(|| criterion::estimate_noise_sigma(reference));
        Ok(PreparedReference {
            frame: reference.clone(),
            image,
            moments: MomentCache::default(),
            sigma,
            interpolation: cfg.interpolation,
            mask: cfg.mask.clone(),
            noise_sigma: cfg.noise_sigma,
        })
    }

    /// `cfg` must carry the settings this reference was prepared with.
    fn check(&self, cfg: &CorrelationConfig) -> Result<()> {
        if cfg.interpolation != self.interpolation
            || cfg.mask != self.mask
            || cfg.noise_sigma != self.noise_sigma
        {
            return Err(Error::invalid(
                "prepared reference",
                "prepared with other interpolation, mask or noise settings than this configuration",
            ));
        }
        Ok(())
    }

    /// The reference subsets' moments for `grid` and `cfg`'s subset, computed on first use
    /// and kept for the next call with the same grid.
    fn moments(&self, grid: &Grid, cfg: &CorrelationConfig) -> std::sync::Arc<MomentTable> {
        let key = MomentGrid {
            x0: grid.x0,
            y0: grid.y0,
            nx: grid.nx,
            ny: grid.ny,
            step: grid.step,
            size: cfg.subset_px,
            shape: cfg.shape,
        };
        let mut slot = self
            .moments
            .0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        match slot.as_ref() {
            Some(t) if t.grid == key => t.clone(),
            _ => {
                let t = std::sync::Arc::new(MomentTable::new(&self.image, key));
                *slot = Some(t.clone());
                t
            }
        }
    }

    /// The reference frame.
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    /// The image noise σ used for the texture test, grey levels.
    pub fn noise_sigma(&self) -> f64 {
        self.sigma
    }
}

/// The last moment table of a [`PreparedReference`] (shared by its clones' first use).
#[derive(Debug, Default)]
struct MomentCache(std::sync::Mutex<Option<std::sync::Arc<MomentTable>>>);

impl Clone for MomentCache {
    fn clone(&self) -> Self {
        let t = self
            .0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone();
        MomentCache(std::sync::Mutex::new(t))
    }
}

/// Correlate `deformed` against a prepared reference, optionally seeded from `previous` (as
/// [`correlate_from`]). `cfg` must have the interpolation, mask and noise settings the
/// reference was prepared with; the other settings (search radius, thresholds, …) may differ.
pub fn correlate_prepared(
    reference: &PreparedReference,
    deformed: &Frame,
    cfg: &CorrelationConfig,
    previous: Option<&Field>,
) -> Result<Field> {
    cfg.validate()?;
    reference.check(cfg)?;
    run_prepared(reference, deformed, cfg, previous)
}

fn check_deformed(reference: &Frame, deformed: &Frame) -> Result<()> {
    check_frame("deformed frame", deformed)?;
    if reference.width != deformed.width || reference.height != deformed.height {
        return Err(Error::invalid(
            "deformed frame",
            format!(
                "{}x{} px but the reference is {}x{} px",
                deformed.width, deformed.height, reference.width, reference.height
            ),
        ));
    }
    Ok(())
}

fn check_previous(p: &Field, grid: &Grid) -> Result<()> {
    let first = p.points.first();
    let same = p.nx == grid.nx
        && p.ny == grid.ny
        && p.step_px == grid.step
        && first.is_some_and(|q| q.x == grid.x0 as f64 && q.y == grid.y0 as f64);
    if !same {
        return Err(Error::invalid(
            "previous field",
            "its grid differs from this configuration's (subset, step, ROI)",
        ));
    }
    Ok(())
}

fn check_frame(name: &str, f: &Frame) -> Result<()> {
    if f.data.len() != f.width * f.height || f.width == 0 || f.height == 0 {
        return Err(Error::invalid(
            name,
            format!("{}x{} px but {} samples", f.width, f.height, f.data.len()),
        ));
    }
    if f.data.iter().any(|v| !v.is_finite()) {
        return Err(Error::invalid(name, "contains NaN or infinite grey levels"));
    }
    Ok(())
}

fn run(
    reference: &Frame,
    deformed: &Frame,
    cfg: &CorrelationConfig,
    previous: Option<&Field>,
) -> Result<Field> {
    cfg.validate()?;
    check_frame("reference frame", reference)?;
    check_frame("deformed frame", deformed)?;
    let prepared = PreparedReference::new(reference, cfg)?;
    run_prepared(&prepared, deformed, cfg, previous)
}

fn run_prepared(
    prepared: &PreparedReference,
    deformed: &Frame,
    cfg: &CorrelationConfig,
    previous: Option<&Field>,
) -> Result<Field> {
    let reference = &prepared.frame;
    check_deformed(reference, deformed)?;
    let grid = make_grid(reference, cfg)?;
    if let Some(p) = previous {
        check_previous(p, &grid)?;
    }
    let sigma = prepared.sigma;
    let work = |def: &dyn SolvePoints, refimg: &ReferenceImage| -> Result<Field> {
        let moments = prepared.moments(&grid, cfg);
        let ctx = make_context(refimg, &moments, deformed, def, grid, cfg, sigma, previous);
        let seeded = seeded_pass(&ctx, cfg, previous);
        finish_grid(&ctx, cfg, seeded)
    };
    let go = || match cfg.interpolation {
        Interpolation::BSpline3 => work(&Solver(BSpline3::new(deformed)), &prepared.image),
        Interpolation::Bilinear => work(&Solver(Bilinear::new(deformed)), &prepared.image),
    };
    crate::with_threads(cfg.threads, go)?
}

#[allow(clippy::too_many_arguments)]
fn make_context<'a>(
    refimg: &'a ReferenceImage,
    moments: &'a MomentTable,
    deformed: &'a Frame,
    def: &'a dyn SolvePoints,
    grid: Grid,
    cfg: &CorrelationConfig,
    sigma: f64,
    previous: Option<&'a Field>,
) -> Context<'a> {
    Context {
        reference: refimg,
        moments,
        deformed,
        def,
        grid,
        subset_half: cfg.subset_px / 2,
        step_px: cfg.step_px,
        seed_spacing_points: (16 / cfg.step_px).max(1),
        max_seed_attempts: 16,
        settings: IcgnSettings {
            convergence_px: cfg.convergence_px,
            convergence_sigma: cfg.convergence_sigma,
            max_iterations: cfg.max_iterations,
            max_excursion_px: (cfg.subset_px / 2) as f64,
            border_px: cfg.border_px as f64,
            give_up_cc: cfg.min_cc,
        },
        min_cc: cfg.min_cc,
        min_texture: cfg.min_texture_snr * sigma * sigma,
        prior: previous,
        prior_centre: previous.map_or((0, 0), |f| {
            let (mut su, mut sv, mut n) = (0.0, 0.0, 0.0);
            for p in f.points.iter().filter(|p| p.status.is_valid()) {
                su += p.u;
                sv += p.v;
                n += 1.0;
            }
            if n > 0.0 {
                ((su / n).round() as isize, (sv / n).round() as isize)
            } else {
                (0, 0)
            }
        }),
    }
}

/// Seeded pass: every point with a valid previous solution starts from it.
fn seeded_pass(
    ctx: &Context<'_>,
    cfg: &CorrelationConfig,
    previous: Option<&Field>,
) -> Vec<Option<PointResult>> {
    let grid = ctx.grid;
    match previous {
        None => vec![None; grid.nx * grid.ny],
        Some(prev) => prev
            .points
            .par_iter()
            .enumerate()
            .map_init(
                || Scratch::new(cfg),
                |sc, (k, p)| {
                    if p.status.is_valid() {
                        Some(ctx.solve_point(k % grid.nx, k / grid.nx, p.warp(), sc))
                    } else {
                        None
                    }
                },
            )
            .collect(),
    }
}

/// The seeded pass of two deformed frames against one reference: each point's reference
/// subset is loaded once and solved against both (the load is a fifth of a point's cost).
fn seeded_pass_pair(
    ctx: [&Context<'_>; 2],
    cfg: &CorrelationConfig,
    previous: [&Field; 2],
) -> [Vec<Option<PointResult>>; 2] {
    let grid = ctx[0].grid;
    let both: Vec<[Option<PointResult>; 2]> = previous[0]
        .points
        .par_iter()
        .zip(&previous[1].points)
        .enumerate()
        .map_init(
            || Scratch::new(cfg),
            |sc, (k, (p0, p1))| {
                let (gi, gj) = (k % grid.nx, k / grid.nx);
                if !(p0.status.is_valid() || p1.status.is_valid()) {
                    return [None, None];
                }
                if let Err(st) = ctx[0].load(gi, gj, sc) {
                    let f = Some(PointResult::failed(st));
                    return [
                        if p0.status.is_valid() { f } else { None },
                        if p1.status.is_valid() { f } else { None },
                    ];
                }
                let mut out = [None, None];
                for (c, p) in [p0, p1].into_iter().enumerate() {
                    if p.status.is_valid() {
                        out[c] = Some(ctx[c].solve_loaded(p.warp(), &ctx[c].settings, sc));
                    }
                }
                out
            },
        )
        .collect();
    let mut a = Vec::with_capacity(both.len());
    let mut b = Vec::with_capacity(both.len());
    for [x, y] in both {
        a.push(x);
        b.push(y);
    }
    [a, b]
}

/// Correlate two deformed frames against one prepared reference, each seeded from its own
/// previous field (as [`correlate_prepared`] twice, e.g. cam0's and cam1's frame k against
/// cam0's reference), loading each reference subset once for both.
pub fn correlate_prepared_pair(
    reference: &PreparedReference,
    deformed: [&Frame; 2],
    cfg: &CorrelationConfig,
    previous: [&Field; 2],
) -> Result<[Field; 2]> {
    cfg.validate()?;
    reference.check(cfg)?;
    let frame = &reference.frame;
    for d in deformed {
        check_deformed(frame, d)?;
    }
    let grid = make_grid(frame, cfg)?;
    for p in previous {
        check_previous(p, &grid)?;
    }
    let sigma = reference.sigma;
    let work = |d0: &dyn SolvePoints, d1: &dyn SolvePoints| -> Result<[Field; 2]> {
        let img = &reference.image;
        let mom = reference.moments(&grid, cfg);
        let c0 = make_context(
            img,
            &mom,
            deformed[0],
            d0,
            grid,
            cfg,
            sigma,
            Some(previous[0]),
        );
        let c1 = make_context(
            img,
            &mom,
            deformed[1],
            d1,
            grid,
            cfg,
            sigma,
            Some(previous[1]),
        );
        let [s0, s1] = seeded_pass_pair([&c0, &c1], cfg, previous);
        Ok([finish_grid(&c0, cfg, s0)?, finish_grid(&c1, cfg, s1)?])
    };
    let go = || match cfg.interpolation {
        Interpolation::BSpline3 => work(
            &Solver(BSpline3::new(deformed[0])),
            &Solver(BSpline3::new(deformed[1])),
        ),
        Interpolation::Bilinear => work(
            &Solver(Bilinear::new(deformed[0])),
            &Solver(Bilinear::new(deformed[1])),
        ),
    };
    crate::with_threads(cfg.threads, go)?
}

fn finish_grid(
    ctx: &Context<'_>,
    cfg: &CorrelationConfig,
    seeded: Vec<Option<PointResult>>,
) -> Result<Field> {
    let grid = ctx.grid;
    let tile_pts = (cfg.tile_px / cfg.step_px).max(1);
    let mut tiles = Vec::new();
    for j0 in (0..grid.ny).step_by(tile_pts) {
        for i0 in (0..grid.nx).step_by(tile_pts) {
            tiles.push(Tile {
                i0,
                i1: (i0 + tile_pts).min(grid.nx),
                j0,
                j1: (j0 + tile_pts).min(grid.ny),
            });
        }
    }
    let bar = if cfg.progress {
        indicatif::ProgressBar::new(tiles.len() as u64).with_message("correlating")
    } else {
        indicatif::ProgressBar::hidden()
    };
    let solved: Vec<Vec<PointResult>> = tiles
        .par_iter()
        .map_init(
            || Scratch::new(cfg),
            |sc, t| {
                let mut preset = Vec::with_capacity((t.i1 - t.i0) * (t.j1 - t.j0));
                for j in t.j0..t.j1 {
                    for i in t.i0..t.i1 {
                        preset.push(seeded[j * grid.nx + i]);
                    }
                }
                let r = initial::propagate_tile(ctx, *t, preset, sc);
                bar.inc(1);
                r
            },
        )
        .collect();
    bar.finish_and_clear();
    let nan = f64::NAN;
    let mut points = vec![
        FieldPoint {
            x: 0.0,
            y: 0.0,
            u: nan,
            v: nan,
            du_dx: nan,
            du_dy: nan,
            dv_dx: nan,
            dv_dy: nan,
            cc: nan,
            iterations: 0,
            status: PointStatus::NoInitialGuess,
            sigma_u_px: nan,
            sigma_v_px: nan,
        };
        grid.nx * grid.ny
    ];
    for (k, p) in points.iter_mut().enumerate() {
        let (cx, cy) = ctx.centre(k % grid.nx, k / grid.nx);
        p.x = cx as f64;
        p.y = cy as f64;
    }
    for (t, res) in tiles.iter().zip(solved) {
        let tw = t.i1 - t.i0;
        for (k, r) in res.into_iter().enumerate() {
            let (i, j) = (t.i0 + k % tw, t.j0 + k / tw);
            let p = &mut points[j * grid.nx + i];
            p.cc = r.cc;
            p.iterations = r.iterations;
            p.status = r.status;
            if r.status.is_valid() {
                let w = r.warp.p;
                p.u = w[0];
                p.du_dx = w[1];
                p.du_dy = w[2];
                p.v = w[3];
                p.dv_dx = w[4];
                p.dv_dy = w[5];
                p.sigma_u_px = r.sigma_u;
                p.sigma_v_px = r.sigma_v;
            }
        }
    }
    Ok(Field {
        nx: grid.nx,
        ny: grid.ny,
        subset_px: cfg.subset_px,
        step_px: cfg.step_px,
        points,
    })
}
