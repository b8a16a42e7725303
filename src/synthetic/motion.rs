//! Motion of the rear free surface: the displacement `U, V, W` and velocity `Vx, Vy, Vz` of
//! every material point `(x, y)` of the surface (specimen frame, metres; z is the surface
//! normal towards the cameras) at time `t`.
//!
//! Sources ([`MotionSection::source`]):
//! - `rigid`: constant velocity from `start_s` on, `U = v · max(t − start, 0)`;
//! - `plane_wave`: a shock arriving at the free surface with an erf velocity profile,
//!   `Vz = H Φ((t − t_m(x, y))/s)`, whose 10 % point is at `t_a(x, y) = arrival_time_s +
//!   δ(x, y)` and whose 10–90 time is `rise_time_s = 2·1.2816 s`; δ is a smooth random field
//!   of RMS `arrival_spread_s` (a bicubic B-spline surface on a lattice of spacing
//!   `correlation_length_m` with seeded Gaussian coefficients, so it is smooth, exact and
//!   cheap to evaluate); optional transverse velocity `(Vx, Vy) = (τx, τy)(x, y) Φ(…)` with
//!   random smooth `τ` of RMS `transverse_rms_mps` per component. The displacement is the
//!   exact time integral, `W = H s (z Φ(z) + φ(z))`, `z = (t − t_m)/s`; optionally the
//!   plateau is raised by `bead_contrast_mps` over the footprints of beads (discs of
//!   `bead_diameter_m` covering `bead_fraction` of the surface, placed by seeded random
//!   sequential addition, edge `½ erfc((r − R)/bead_edge_m)`): a sharp mesoscale velocity
//!   contrast with known truth, `H(x, y) = H + ΔH·b(x, y)`;
//! - `sinusoid`: one displacement component `A sin(2π ξ/λ + φ0)` along `x` or `y`, growing
//!   linearly from 0 at `start_s` to `A` at `start_s + duration_s`;
//! - `solver`: the free-surface history of the 2-D solver, extruded along y (the solver's
//!   plane-strain section is the x–z plane; every y sees the same section): linear in x
//!   between surface nodes (periodic across the width) and linear in time between outputs
//!   (≤ 10 ns apart).
//!
//! The renderer needs the motion relative to the reference (frame 0) time; [`Motion`] gives
//! absolute values and [`Motion::relative`] subtracts the reference.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Φ⁻¹(0.9): the 10 % and 90 % points of an erf rise lie ±Z90·s from its centre.
pub const Z90: f64 = 1.281_551_565_544_600_4;

/// `[motion]` of a scene file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionSection {
    /// `"rigid"`, `"plane_wave"`, `"sinusoid"` or `"solver"`.
    pub source: String,
    /// rigid: velocity `[vx, vy, vz]`, m/s.
    #[serde(default)]
    pub velocity_mps: Option<[f64; 3]>,
    /// rigid and sinusoid: time the motion starts, s (default: the first frame time).
    #[serde(default)]
    pub start_s: Option<f64>,
    /// plane_wave: plateau free-surface velocity H, m/s.
    #[serde(default)]
    pub plateau_mps: Option<f64>,
    /// plane_wave: mean arrival (10 %) time, s. When absent, derived from the scene's
    /// `[target]`: `thickness_m / (C0 + S·plateau/2)` with the material's Hugoniot.
    #[serde(default)]
    pub arrival_time_s: Option<f64>,
    /// plane_wave: 10–90 rise time, s.
    #[serde(default)]
    pub rise_time_s: Option<f64>,
    /// plane_wave: RMS of the arrival-time field, s (default 0: a planar wave).
    #[serde(default)]
    pub arrival_spread_s: f64,
    /// plane_wave: lattice spacing of the random fields, m (default 1 mm, the bead size).
    #[serde(default)]
    pub correlation_length_m: Option<f64>,
    /// plane_wave: RMS of each transverse velocity component on the plateau, m/s.
    #[serde(default)]
    pub transverse_rms_mps: f64,
    /// plane_wave: seed of the random fields (and of the bead placement).
    #[serde(default)]
    pub seed: u64,
    /// plane_wave: plateau raised by this over the bead footprints, m/s (default 0: none).
    #[serde(default)]
    pub bead_contrast_mps: f64,
    /// plane_wave: bead diameter, m (default 1 mm, the study's beads).
    #[serde(default)]
    pub bead_diameter_m: Option<f64>,
    /// plane_wave: area fraction of the bead footprints (default 0.23, the study's).
    #[serde(default)]
    pub bead_fraction: Option<f64>,
    /// plane_wave: edge width of a footprint, m (default 20 µm: sharper than a pixel).
    #[serde(default)]
    pub bead_edge_m: Option<f64>,
    /// sinusoid: which component moves, `"x"`, `"y"` or `"z"`.
    #[serde(default)]
    pub component: Option<String>,
    /// sinusoid: along which in-plane axis the phase varies, `"x"` or `"y"` (default x).
    #[serde(default)]
    pub along: Option<String>,
    /// sinusoid: amplitude, m.
    #[serde(default)]
    pub amplitude_m: Option<f64>,
    /// sinusoid: wavelength, m.
    #[serde(default)]
    pub wavelength_m: Option<f64>,
    /// sinusoid: phase, rad.
    #[serde(default)]
    pub phase_rad: f64,
    /// sinusoid: time over which the amplitude grows from 0 to A, s (default: all frames).
    #[serde(default)]
    pub duration_s: Option<f64>,
}

/// Smooth random fields: bicubic B-spline surfaces with seeded N(0, 1) coefficients on a
/// square lattice, scaled to unit RMS (on average over the plane). One lattice carries
/// `channels` independent fields, evaluated together (one set of basis weights).
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothField {
    spacing: f64,
    x0: f64,
    y0: f64,
    nx: usize,
    ny: usize,
    channels: usize,
    /// Coefficients per lattice node, three channels (unused ones zero).
    coef: Vec<[f64; 3]>,
    scale: f64,
}

/// Uniform cubic B-spline basis weights for the fractional position `u ∈ [0, 1)`.
#[inline(always)]
fn bspline_weights(u: f64) -> [f64; 4] {
    const S: f64 = 1.0 / 6.0;
    let v = 1.0 - u;
    let u2 = u * u;
    let u3 = u2 * u;
    [
        v * v * v * S,
        (3.0 * u3 - 6.0 * u2 + 4.0) * S,
        (-3.0 * u3 + 3.0 * u2 + 3.0 * u + 1.0) * S,
        u3 * S,
    ]
}

impl SmoothField {
    /// A field covering `[x_min, x_max] × [y_min, y_max]` (m) with lattice `spacing` (m).
    pub fn new(bounds: [f64; 4], spacing: f64, seed: u64) -> Result<Self> {
        Self::with_channels(bounds, spacing, seed, 1)
    }

    /// `channels` independent fields on one lattice (channel `c` drawn from seed `seed + c`).
    pub fn with_channels(
        bounds: [f64; 4],
        spacing: f64,
        seed: u64,
        channels: usize,
    ) -> Result<Self> {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        if !(spacing.is_finite() && spacing > 0.0) {
            return Err(Error::invalid(
                "correlation_length_m",
                format!("must be > 0, got {spacing}"),
            ));
        }
        let [xa, xb, ya, yb] = bounds;
        let x0 = xa - 2.0 * spacing;
        let y0 = ya - 2.0 * spacing;
        let nx = ((xb - x0) / spacing).ceil() as usize + 4;
        let ny = ((yb - y0) / spacing).ceil() as usize + 4;
        if nx * ny > 50_000_000 {
            return Err(Error::invalid(
                "correlation_length_m",
                format!(
                    "{spacing} m is too small for a field of {:.3} × {:.3} m",
                    xb - xa,
                    yb - ya
                ),
            ));
        }
        let channels = channels.clamp(1, 3);
        let mut coef = vec![[0.0; 3]; nx * ny];
        for c in 0..channels {
            let mut rng =
                rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed.wrapping_add(c as u64));
            for node in coef.iter_mut() {
                node[c] = StandardNormal.sample(&mut rng);
            }
        }
        // Mean over a cell of Σ_i B3(u − i)² is ∫B3² = 151/315 per dimension.
        let var = (151.0f64 / 315.0).powi(2);
        Ok(SmoothField {
            spacing,
            x0,
            y0,
            nx,
            ny,
            channels,
            coef,
            scale: 1.0 / var.sqrt(),
        })
    }

    /// An upper bound of `|value|` of channel `c` anywhere: the largest |coefficient| times
    /// the scale (B-spline weights are non-negative and sum to one).
    pub fn channel_bound(&self, c: usize) -> f64 {
        self.coef
            .iter()
            .map(|n| n[c.min(2)].abs())
            .fold(0.0, f64::max)
            * self.scale
    }

    /// The first field's value at `(x, y)` (points outside the lattice are clamped to its edge).
    pub fn value(&self, x: f64, y: f64) -> f64 {
        let mut v = [0.0; 3];
        self.values(x, y, &mut v);
        v[0]
    }

    /// The values of up to three channels at `(x, y)` into `out` (`out[c]` for `c <
    /// channels`; the rest are left alone).
    #[inline(always)]
    pub fn values(&self, x: f64, y: f64, out: &mut [f64; 3]) {
        let hi_x = (self.nx - 3) as f64 - 1e-9;
        let hi_y = (self.ny - 3) as f64 - 1e-9;
        let gx = ((x - self.x0) / self.spacing).max(1.0).min(hi_x);
        let gy = ((y - self.y0) / self.spacing).max(1.0).min(hi_y);
        let (ix, iy) = (gx as usize, gy as usize);
        let wx = bspline_weights(gx - ix as f64);
        let wy = bspline_weights(gy - iy as f64);
        let (mut a0, mut a1, mut a2) = (0.0, 0.0, 0.0);
        let start = (iy - 1) * self.nx + ix - 1;
        for (j, wyj) in wy.iter().enumerate() {
            let row = start + j * self.nx;
            let Some(n) = self.coef.get(row..row + 4) else {
                continue;
            };
            let r0 = wx[0] * n[0][0] + wx[1] * n[1][0] + wx[2] * n[2][0] + wx[3] * n[3][0];
            let r1 = wx[0] * n[0][1] + wx[1] * n[1][1] + wx[2] * n[2][1] + wx[3] * n[3][1];
            let r2 = wx[0] * n[0][2] + wx[1] * n[1][2] + wx[2] * n[2][2] + wx[3] * n[3][2];
            a0 += wyj * r0;
            a1 += wyj * r1;
            a2 += wyj * r2;
        }
        for (o, a) in out.iter_mut().zip([a0, a1, a2]).take(self.channels) {
            *o = a * self.scale;
        }
    }
}

/// The free-surface history of a solver run, as the renderer needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceHistory {
    /// Output times, s (increasing).
    pub times_s: Vec<f64>,
    /// Initial lateral position of each surface node, m (increasing), specimen x.
    pub x0_m: Vec<f64>,
    /// Width of the periodic strip, m (0: not periodic, clamp at the ends).
    pub period_m: f64,
    /// `[time][node]` lateral displacement, m (specimen x).
    pub ux_m: Vec<Vec<f64>>,
    /// `[time][node]` normal displacement, m (specimen z, towards the cameras).
    pub uz_m: Vec<Vec<f64>>,
    /// `[time][node]` lateral velocity, m/s.
    pub vx_mps: Vec<Vec<f64>>,
    /// `[time][node]` normal velocity, m/s.
    pub vz_mps: Vec<Vec<f64>>,
}

/// A motion ready to evaluate.
#[derive(Debug, Clone)]
pub enum Motion {
    /// Constant velocity from `start`.
    Rigid {
        /// Velocity, m/s.
        velocity: [f64; 3],
        /// Start time, s.
        start: f64,
    },
    /// An erf plane wave with a random arrival-time field and transverse velocity.
    PlaneWave {
        /// Plateau velocity H, m/s.
        plateau: f64,
        /// Mean 10 % time, s.
        arrival: f64,
        /// erf width s (10–90 = 2·Z90·s), s.
        sigma: f64,
        /// RMS of the arrival field, s.
        spread: f64,
        /// Transverse RMS, m/s.
        transverse_rms: f64,
        /// Unit-RMS fields: channel 0 the arrival time, 1 and 2 the transverse velocity
        /// (absent for a planar wave without transverse motion).
        fields: Option<SmoothField>,
        /// Bead footprints raising the plateau, with the contrast ΔH (m/s).
        beads: Option<(BeadMap, f64)>,
    },
    /// A growing sinusoid in one component.
    Sinusoid {
        /// 0, 1, 2 for x, y, z.
        component: usize,
        /// 0, 1 for along x or y.
        along: usize,
        /// Amplitude, m.
        amplitude: f64,
        /// Wavenumber 2π/λ, 1/m.
        k: f64,
        /// Phase, rad.
        phase: f64,
        /// Start time, s.
        start: f64,
        /// Growth duration, s.
        duration: f64,
    },
    /// The solver's free surface, extruded along y.
    Solver(SurfaceHistory),
}

/// Non-overlapping discs on the surface, binned for lookup.
#[derive(Debug, Clone, PartialEq)]
pub struct BeadMap {
    radius: f64,
    edge: f64,
    x0: f64,
    y0: f64,
    bin: f64,
    nx: usize,
    ny: usize,
    /// Disc centres per bin (a disc is in the bin of its centre).
    bins: Vec<Vec<[f64; 2]>>,
}

impl BeadMap {
    /// Place discs of `diameter` by random sequential addition over `bounds` (plus a margin
    /// of one diameter) until `fraction` of the area is covered or placements keep failing.
    pub fn new(
        bounds: [f64; 4],
        diameter: f64,
        fraction: f64,
        edge: f64,
        seed: u64,
    ) -> Result<Self> {
        use rand::{RngExt, SeedableRng};
        if !(diameter.is_finite() && diameter > 0.0 && edge.is_finite() && edge > 0.0) {
            return Err(Error::invalid(
                "[motion]",
                "`bead_diameter_m` and `bead_edge_m` must be > 0",
            ));
        }
        if !(fraction.is_finite() && fraction > 0.0 && fraction <= 0.5) {
            return Err(Error::invalid(
                "[motion]",
                format!("`bead_fraction` must be in (0, 0.5] (random packing), got {fraction}"),
            ));
        }
        let r = diameter / 2.0;
        let (x0, y0) = (bounds[0] - diameter, bounds[2] - diameter);
        let (w, h) = (
            bounds[1] - bounds[0] + 2.0 * diameter,
            bounds[3] - bounds[2] + 2.0 * diameter,
        );
        let bin = diameter;
        let nx = (w / bin).ceil().max(1.0) as usize;
        let ny = (h / bin).ceil().max(1.0) as usize;
        let mut map = BeadMap {
            radius: r,
            edge,
            x0,
            y0,
            bin,
            nx,
            ny,
            bins: vec![Vec::new(); nx * ny],
        };
        let target = (fraction * w * h / (std::f64::consts::PI * r * r)).round() as usize;
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed ^ 0xBEAD);
        let (mut placed, mut misses) = (0usize, 0usize);
        while placed < target && misses < 100_000 {
            let c = [x0 + rng.random::<f64>() * w, y0 + rng.random::<f64>() * h];
            if map.nearest(c[0], c[1]).is_some_and(|(d, _)| d < diameter) {
                misses += 1;
                continue;
            }
            let (i, j) = map.bin_of(c[0], c[1]);
            map.bins[j * nx + i].push(c);
            placed += 1;
        }
        Ok(map)
    }

    fn bin_of(&self, x: f64, y: f64) -> (usize, usize) {
        let i = ((x - self.x0) / self.bin)
            .floor()
            .clamp(0.0, (self.nx - 1) as f64) as usize;
        let j = ((y - self.y0) / self.bin)
            .floor()
            .clamp(0.0, (self.ny - 1) as f64) as usize;
        (i, j)
    }

    /// Distance to the nearest disc centre within one bin, and that centre.
    fn nearest(&self, x: f64, y: f64) -> Option<(f64, [f64; 2])> {
        let (i, j) = self.bin_of(x, y);
        let mut best: Option<(f64, [f64; 2])> = None;
        for jj in j.saturating_sub(1)..(j + 2).min(self.ny) {
            for ii in i.saturating_sub(1)..(i + 2).min(self.nx) {
                for c in &self.bins[jj * self.nx + ii] {
                    let d = ((x - c[0]).powi(2) + (y - c[1]).powi(2)).sqrt();
                    if best.is_none_or(|(b, _)| d < b) {
                        best = Some((d, *c));
                    }
                }
            }
        }
        best
    }

    /// Footprint indicator `½ erfc((r − R)/edge)` of the nearest disc (0 … 1).
    pub fn indicator(&self, x: f64, y: f64) -> f64 {
        match self.nearest(x, y) {
            Some((d, _)) => {
                let z = (d - self.radius) / self.edge;
                if z > 6.0 {
                    0.0
                } else {
                    0.5 * libm::erfc(z)
                }
            }
            None => 0.0,
        }
    }

    /// Number of discs.
    pub fn len(&self) -> usize {
        self.bins.iter().map(Vec::len).sum()
    }

    /// Whether no disc was placed.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

fn phi_cdf(z: f64) -> f64 {
    0.5 * (1.0 + libm::erf(z / std::f64::consts::SQRT_2))
}

fn phi_pdf(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

fn need(v: Option<f64>, key: &str, source: &str) -> Result<f64> {
    v.ok_or_else(|| Error::invalid("[motion]", format!("source = \"{source}\" needs `{key}`")))
}

fn axis(name: Option<&str>, default: usize, allowed: &[&str]) -> Result<usize> {
    match name {
        None => Ok(default),
        Some(n) => allowed.iter().position(|a| *a == n).ok_or_else(|| {
            Error::invalid("[motion]", format!("axis `{n}` is not one of {allowed:?}"))
        }),
    }
}

impl Motion {
    /// Build an analytic motion from its scene section. `bounds` `[x_min, x_max, y_min,
    /// y_max]` (m) is the part of the surface the cameras see (for the random fields);
    /// `t_first` and `t_last` are the first and last frame times. `source = "solver"` is
    /// built from a [`SurfaceHistory`] instead ([`Motion::Solver`]).
    pub fn analytic(
        m: &MotionSection,
        bounds: [f64; 4],
        t_first: f64,
        t_last: f64,
    ) -> Result<Motion> {
        let finite = |v: f64, key: &str| -> Result<f64> {
            if v.is_finite() {
                Ok(v)
            } else {
                Err(Error::invalid(
                    "[motion]",
                    format!("`{key}` must be finite, got {v}"),
                ))
            }
        };
        match m.source.as_str() {
            "rigid" => {
                let v = m.velocity_mps.ok_or_else(|| {
                    Error::invalid("[motion]", "source = \"rigid\" needs `velocity_mps = [vx, vy, vz]`")
                })?;
                for c in v {
                    finite(c, "velocity_mps")?;
                }
                Ok(Motion::Rigid {
                    velocity: v,
                    start: finite(m.start_s.unwrap_or(t_first), "start_s")?,
                })
            }
            "plane_wave" => {
                let plateau = finite(need(m.plateau_mps, "plateau_mps", "plane_wave")?, "plateau_mps")?;
                let arrival = m.arrival_time_s.ok_or_else(|| {
                    Error::invalid(
                        "[motion]",
                        "source = \"plane_wave\" needs `arrival_time_s`, or a [target] with `thickness_m` \
                         and a built-in `material` from whose Hugoniot the arrival is derived",
                    )
                })?;
                let arrival = finite(arrival, "arrival_time_s")?;
                let rise = need(m.rise_time_s, "rise_time_s", "plane_wave")?;
                if !(rise.is_finite() && rise > 0.0) {
                    return Err(Error::invalid("[motion]", format!("`rise_time_s` must be > 0, got {rise}")));
                }
                let non_negative = |v: f64| v.is_finite() && v >= 0.0;
                if !(non_negative(m.arrival_spread_s) && non_negative(m.transverse_rms_mps)) {
                    return Err(Error::invalid("[motion]", "`arrival_spread_s` and `transverse_rms_mps` must be ≥ 0"));
                }
                let lc = m.correlation_length_m.unwrap_or(1e-3);
                let fields = if m.arrival_spread_s > 0.0 || m.transverse_rms_mps > 0.0 {
                    Some(SmoothField::with_channels(bounds, lc, m.seed, 3)?)
                } else {
                    None
                };
                let beads = if m.bead_contrast_mps != 0.0 {
                    let contrast = finite(m.bead_contrast_mps, "bead_contrast_mps")?;
                    let map = BeadMap::new(
                        bounds,
                        m.bead_diameter_m.unwrap_or(1e-3),
                        m.bead_fraction.unwrap_or(0.23),
                        m.bead_edge_m.unwrap_or(20e-6),
                        m.seed,
                    )?;
                    Some((map, contrast))
                } else {
                    None
                };
                Ok(Motion::PlaneWave {
                    plateau,
                    arrival,
                    sigma: rise / (2.0 * Z90),
                    spread: m.arrival_spread_s,
                    transverse_rms: m.transverse_rms_mps,
                    fields,
                    beads,
                })
            }
            "sinusoid" => {
                let component = axis(m.component.as_deref(), 2, &["x", "y", "z"])?;
                let along = axis(m.along.as_deref(), 0, &["x", "y"])?;
                let amplitude = finite(need(m.amplitude_m, "amplitude_m", "sinusoid")?, "amplitude_m")?;
                let lambda = need(m.wavelength_m, "wavelength_m", "sinusoid")?;
                if !(lambda.is_finite() && lambda > 0.0) {
                    return Err(Error::invalid("[motion]", format!("`wavelength_m` must be > 0, got {lambda}")));
                }
                let start = m.start_s.unwrap_or(t_first);
                let duration = m.duration_s.unwrap_or(t_last - start);
                if !(duration.is_finite() && duration > 0.0) {
                    return Err(Error::invalid("[motion]", format!("`duration_s` must be > 0, got {duration}")));
                }
                Ok(Motion::Sinusoid {
                    component,
                    along,
                    amplitude,
                    k: 2.0 * std::f64::consts::PI / lambda,
                    phase: m.phase_rad,
                    start,
                    duration,
                })
            }
            "solver" => Err(Error::invalid(
                "[motion]",
                "source = \"solver\" needs the solver's free-surface history (a scene with [impact])",
            )),
            other => Err(Error::invalid(
                "[motion]",
                format!("unknown source `{other}`: expected \"rigid\", \"plane_wave\", \"sinusoid\" or \"solver\""),
            )),
        }
    }

    /// Absolute displacement `[U, V, W]` (m) and velocity `[Vx, Vy, Vz]` (m/s) of the
    /// material point `(x, y)` at time `t`.
    pub fn state(&self, x: f64, y: f64, t: f64) -> ([f64; 3], [f64; 3]) {
        match self {
            Motion::Rigid { velocity, start } => {
                let dt = (t - start).max(0.0);
                let on = if t > *start { 1.0 } else { 0.0 };
                (
                    [velocity[0] * dt, velocity[1] * dt, velocity[2] * dt],
                    [velocity[0] * on, velocity[1] * on, velocity[2] * on],
                )
            }
            Motion::PlaneWave { .. } => self.plane_wave(x, y, t, None),
            Motion::Sinusoid {
                component,
                along,
                amplitude,
                k,
                phase,
                start,
                duration,
            } => {
                let xi = if *along == 0 { x } else { y };
                let grow = ((t - start) / duration).clamp(0.0, 1.0);
                let rate = if t > *start && t < start + duration {
                    1.0 / duration
                } else {
                    0.0
                };
                let s = amplitude * (k * xi + phase).sin();
                let mut u = [0.0; 3];
                let mut v = [0.0; 3];
                u[*component] = s * grow;
                v[*component] = s * rate;
                (u, v)
            }
            Motion::Solver(h) => h.state(x, t),
        }
    }

    /// Displacement and velocity relative to the reference time `t_ref` (what DIC measures
    /// against frame 0); the velocity is the absolute one.
    pub fn relative(&self, x: f64, y: f64, t: f64, t_ref: f64) -> ([f64; 3], [f64; 3]) {
        if let Motion::PlaneWave { .. } = self {
            return self.plane_wave(x, y, t, Some(t_ref));
        }
        let (u, v) = self.state(x, y, t);
        let (u0, _) = self.state(x, y, t_ref);
        ([u[0] - u0[0], u[1] - u0[1], u[2] - u0[2]], v)
    }
}

impl Motion {
    /// The plane wave's state at `t`, relative to `t_ref` when given (the random fields are
    /// evaluated once for both instants; far ahead of the wave, Φ < 1e-17, nothing moves).
    #[inline]
    fn plane_wave(&self, x: f64, y: f64, t: f64, t_ref: Option<f64>) -> ([f64; 3], [f64; 3]) {
        let Motion::PlaneWave {
            plateau,
            arrival,
            sigma,
            spread,
            transverse_rms,
            fields,
            beads,
        } = self
        else {
            return ([0.0; 3], [0.0; 3]);
        };
        let plateau = match beads {
            Some((map, contrast)) => plateau + contrast * map.indicator(x, y),
            None => *plateau,
        };
        let mut f = [0.0; 3];
        if let Some(fl) = fields {
            fl.values(x, y, &mut f);
        }
        let tm = arrival + spread * f[0] + Z90 * sigma;
        let z = (t - tm) / sigma;
        if z < -8.5 {
            return ([0.0; 3], [0.0; 3]);
        }
        // Far behind the front Φ = 1 and φ = 0 to double precision (φ(8.5)/8.5 < 1e-17).
        let (cdf, mut integral) = if z > 8.5 {
            (1.0, sigma * z)
        } else {
            let c = phi_cdf(z);
            (c, sigma * (z * c + phi_pdf(z)))
        };
        if let Some(tr) = t_ref {
            let z0 = (tr - tm) / sigma;
            if z0 >= -8.5 {
                integral -= sigma * (z0 * phi_cdf(z0) + phi_pdf(z0));
            }
        }
        let (tx, ty) = (transverse_rms * f[1], transverse_rms * f[2]);
        (
            [tx * integral, ty * integral, plateau * integral],
            [tx * cdf, ty * cdf, plateau * cdf],
        )
    }
}

impl Motion {
    /// True when the displacement relative to `t_ref` is exactly zero at every material
    /// point at time `t` (the motion has not started by `t` nor by `t_ref`). Conservative:
    /// false whenever that cannot be shown.
    pub fn at_rest(&self, t: f64, t_ref: f64) -> bool {
        let latest = t.max(t_ref);
        match self {
            Motion::Rigid { start, .. } | Motion::Sinusoid { start, .. } => latest <= *start,
            Motion::PlaneWave {
                arrival,
                sigma,
                spread,
                fields,
                ..
            } => {
                // The arrival field is bounded by its largest coefficient (non-negative
                // B-spline weights summing to one).
                let fmax = fields.as_ref().map_or(0.0, |f| f.channel_bound(0));
                let earliest_tm = arrival - spread * fmax + Z90 * sigma;
                (latest - earliest_tm) / sigma < -8.5
            }
            Motion::Solver(h) => {
                let moving = |i: usize| {
                    h.ux_m[i]
                        .iter()
                        .chain(&h.uz_m[i])
                        .chain(&h.vx_mps[i])
                        .chain(&h.vz_mps[i])
                        .any(|v| *v != 0.0)
                };
                // Linear interpolation in time: at rest up to the output time before the first
                // moving one.
                match (0..h.times_s.len()).find(|&i| moving(i)) {
                    None => true,
                    Some(0) => false,
                    Some(i) => latest <= h.times_s[i - 1],
                }
            }
        }
    }
}

impl SurfaceHistory {
    /// Check sizes and ordering.
    pub fn validate(&self) -> Result<()> {
        let (nt, nn) = (self.times_s.len(), self.x0_m.len());
        if nt < 2 || nn < 1 {
            return Err(Error::invalid(
                "surface history",
                "needs at least 2 times and 1 node",
            ));
        }
        for f in [&self.ux_m, &self.uz_m, &self.vx_mps, &self.vz_mps] {
            if f.len() != nt || f.iter().any(|r| r.len() != nn) {
                return Err(Error::invalid(
                    "surface history",
                    "field sizes differ from times × nodes",
                ));
            }
        }
        if self.times_s.windows(2).any(|w| w[1] <= w[0])
            || self.x0_m.windows(2).any(|w| w[1] <= w[0])
        {
            return Err(Error::invalid(
                "surface history",
                "times and node positions must increase",
            ));
        }
        Ok(())
    }

    /// Linear interpolation in x (periodic if `period_m > 0`) and in t.
    fn state(&self, x: f64, t: f64) -> ([f64; 3], [f64; 3]) {
        let nt = self.times_s.len();
        let (i0, ft) = bracket(&self.times_s, t);
        let i1 = (i0 + 1).min(nt - 1);
        let nn = self.x0_m.len();
        let (j0, j1, fx) = if self.period_m > 0.0 && nn > 1 {
            let xa = self.x0_m[0];
            let xp = xa + (x - xa).rem_euclid(self.period_m);
            if xp >= self.x0_m[nn - 1] {
                let gap = self.period_m - (self.x0_m[nn - 1] - xa);
                (nn - 1, 0, (xp - self.x0_m[nn - 1]) / gap)
            } else {
                let (j, f) = bracket(&self.x0_m, xp);
                (j, (j + 1).min(nn - 1), f)
            }
        } else {
            let (j, f) = bracket(&self.x0_m, x);
            (j, (j + 1).min(nn - 1), f)
        };
        let lerp = |f: &Vec<Vec<f64>>| {
            let a = f[i0][j0] + fx * (f[i0][j1] - f[i0][j0]);
            let b = f[i1][j0] + fx * (f[i1][j1] - f[i1][j0]);
            a + ft * (b - a)
        };
        (
            [lerp(&self.ux_m), 0.0, lerp(&self.uz_m)],
            [lerp(&self.vx_mps), 0.0, lerp(&self.vz_mps)],
        )
    }
}

/// Index `i` and fraction `f ∈ [0, 1]` with `v ≈ xs[i] + f (xs[i+1] − xs[i])`, clamped.
fn bracket(xs: &[f64], v: f64) -> (usize, f64) {
    let n = xs.len();
    if n == 1 || v <= xs[0] {
        return (0, 0.0);
    }
    if v >= xs[n - 1] {
        return (n - 2, 1.0);
    }
    let i = xs.partition_point(|&a| a <= v) - 1;
    (i, (v - xs[i]) / (xs[i + 1] - xs[i]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(spread: f64, trms: f64) -> Motion {
        let m = MotionSection {
            source: "plane_wave".into(),
            plateau_mps: Some(746.0),
            arrival_time_s: Some(2e-6),
            rise_time_s: Some(600e-9),
            arrival_spread_s: spread,
            transverse_rms_mps: trms,
            seed: 3,
            ..serde_default()
        };
        Motion::analytic(&m, [-0.01, 0.01, -0.01, 0.01], 0.0, 1e-5).unwrap()
    }

    fn serde_default() -> MotionSection {
        toml::from_str("source = \"rigid\"").unwrap()
    }

    #[test]
    fn plane_wave_velocity_is_the_derivative_of_displacement() {
        let m = plane(50e-9, 10.0);
        for &t in &[1.5e-6, 2.0e-6, 2.3e-6, 3e-6] {
            let h = 1e-12;
            let (u1, _) = m.state(1e-3, -2e-3, t + h);
            let (u0, _) = m.state(1e-3, -2e-3, t - h);
            let (_, v) = m.state(1e-3, -2e-3, t);
            for c in 0..3 {
                let fd = (u1[c] - u0[c]) / (2.0 * h);
                assert!(
                    (fd - v[c]).abs() < 1e-5 * (1.0 + v[c].abs()),
                    "c{c} t{t}: {fd} vs {}",
                    v[c]
                );
            }
        }
    }

    #[test]
    fn relative_plane_wave_equals_the_difference_of_states() {
        let m = plane(40e-9, 12.0);
        let (x, y, t, t0) = (1.3e-3, 0.4e-3, 2.4e-6, 1.9e-6);
        let (u, v) = m.relative(x, y, t, t0);
        let (ua, va) = m.state(x, y, t);
        let (ub, _) = m.state(x, y, t0);
        for c in 0..3 {
            assert!((u[c] - (ua[c] - ub[c])).abs() < 1e-15 && (v[c] - va[c]).abs() < 1e-12);
        }
    }

    #[test]
    fn at_rest_is_exact_before_the_wave_and_false_during_it() {
        let m = plane(50e-9, 10.0);
        let t_ref = -3e-6;
        let mut t = t_ref;
        while m.at_rest(t, t_ref) {
            for i in 0..50 {
                for j in 0..50 {
                    let (x, y) = (-0.01 + 4e-4 * i as f64, -0.01 + 4e-4 * j as f64);
                    let (u, _) = m.relative(x, y, t, t_ref);
                    assert!(u.iter().all(|c| *c == 0.0), "moves at t = {t}");
                }
            }
            t += 50e-9;
        }
        // The wave's 10 % point is at 2 µs; rest ends a few erf widths (234 ns) before.
        assert!(t > -1e-6 && t < 2e-6, "{t}");
        assert!(!m.at_rest(2e-6, t_ref));
    }

    #[test]
    fn planar_wave_has_its_10_and_90_percent_points() {
        let m = plane(0.0, 0.0);
        let (_, v10) = m.state(0.0, 0.0, 2e-6);
        let (_, v90) = m.state(0.0, 0.0, 2.6e-6);
        assert!((v10[2] - 74.6).abs() < 1e-9 && (v90[2] - 671.4).abs() < 1e-9);
    }

    #[test]
    fn smooth_field_has_about_unit_rms_and_is_smooth() {
        let f = SmoothField::new([0.0, 0.05, 0.0, 0.05], 1e-3, 9).unwrap();
        let mut s2 = 0.0;
        let n = 200;
        for i in 0..n {
            for j in 0..n {
                let v = f.value(i as f64 * 2.5e-4, j as f64 * 2.5e-4);
                s2 += v * v;
            }
        }
        let rms = (s2 / (n * n) as f64).sqrt();
        // 2 500 lattice cells: the sample RMS is within ~10 % of one.
        assert!((rms - 1.0).abs() < 0.15, "{rms}");
        let d = (f.value(0.010, 0.02) - f.value(0.010 + 1e-6, 0.02)).abs();
        assert!(d < 0.01, "{d}");
    }

    #[test]
    fn solver_history_interpolates_and_wraps() {
        let h = SurfaceHistory {
            times_s: vec![0.0, 1.0],
            x0_m: vec![0.0, 1.0, 2.0],
            period_m: 3.0,
            ux_m: vec![vec![0.0; 3], vec![1.0, 2.0, 3.0]],
            uz_m: vec![vec![0.0; 3], vec![0.0, 0.0, 6.0]],
            vx_mps: vec![vec![0.0; 3]; 2],
            vz_mps: vec![vec![0.0; 3]; 2],
        };
        h.validate().unwrap();
        let m = Motion::Solver(h);
        let (u, _) = m.state(0.5, 7.0, 0.5);
        assert!((u[0] - 0.75).abs() < 1e-12);
        // x = 2.5 lies between the last node (2.0) and the first one again (3.0 ≡ 0.0).
        let (u, _) = m.state(2.5, 0.0, 1.0);
        assert!((u[0] - 2.0).abs() < 1e-12 && (u[2] - 3.0).abs() < 1e-12);
    }
}
