//! Point traces: the rise of every point's own `Vz(t)` record, the spread of arrival times,
//! shock trains and overshoot (the reference study's section 3.3, Figure 6).
//!
//! Every point valid in enough frames is reduced by the same estimator as the macroscale
//! profile — [`crate::metrics::find_plateau`] then [`crate::metrics::estimate_rise`] — on its
//! record restricted to the frames where it is valid. A failure for one point is data: its
//! [`PointStatus`] says why, and [`PointCounts`] counts each reason.
//!
//! - **Arrival spread**: percentiles (Hyndman & Fan 1996, definition 7) of the arrival times
//!   (10 % crossings) of every estimated point; the study reads "the arrival time of the shock
//!   at various points on the free surface varies anywhere between 0–300 ns".
//! - **Shock train** ("multiple shock fronts … travelling at different velocities", Figure 6):
//!   see [`MultiFront`] for the precise test.
//! - **Overshoot** ("some material points on the free surface show velocity overshoot"): a
//!   point overshoots when its lightly smoothed record `s` (centred 3-point mean, so that a
//!   one-frame noise spike or DIC outlier does not count) exceeds `(1 + threshold) · u_fs,H`,
//!   `u_fs,H` the macroscale plateau, at some frame; its overshoot time is the first upward
//!   crossing of that level (linear interpolation).
//! - **Sample of points** for the figure of traces: `points` points spread over the usable
//!   region by a seeded jittered-stratified sample — the bounding box of the usable points is cut
//!   into square cells, the largest cell size giving at least `points` non-empty cells, then
//!   `points` of those cells are drawn without replacement and one point uniformly within each
//!   (stratified sampling: Cochran 1977, "Sampling Techniques", 3rd ed., Wiley, ch. 5). The same
//!   seed and input give the same points.

use rand::seq::index::sample as sample_indices;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use serde::Serialize;

use super::histogram::VelocityField;
use super::stats::{quantile_sorted, select_median, smooth3};
use super::{Fields, MesoConfig};
use crate::error::{Error, Result};
use crate::metrics::rise::RiseMethod;
use crate::metrics::{estimate_rise, find_plateau, PlateauConfig};

/// Fewest valid frames a point's record needs, whatever the fraction: a baseline, a rise and a
/// plateau (as [`crate::metrics::check_profile`] asks).
pub const MIN_RECORD_FRAMES: usize = 8;

/// A front of a shock train must climb at least this fraction of the point's plateau (the
/// brief's "each rise at least 20 %").
pub const FRONT_MIN_FRACTION: f64 = 0.2;

/// The search for a shock train ends where the smoothed record first reaches this fraction of
/// the point's plateau: what happens after (oscillation of the Hugoniot state, release and
/// recompression) is not a train.
pub const TOP_FRACTION: f64 = 0.9;

/// A stall lasts at least this fraction of the point's 10–90 rise time (and two frame
/// intervals): shorter pauses cannot be told from the curvature of one smooth rise.
pub const STALL_RISE_FRACTION: f64 = 0.25;

/// A stall climbs at most this fraction of the point's plateau (or three noise standard
/// deviations of the smoothed difference, whichever is larger).
pub const STALL_CLIMB_FRACTION: f64 = 0.05;

/// When three noise standard deviations of the smoothed difference exceed this fraction of the
/// plateau, a stall cannot be told from noise and the point's train test is undetermined.
pub const MAX_NOISE_FRACTION: f64 = 0.1;

/// What became of one point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PointStatus {
    /// Rise estimated.
    Estimated,
    /// Valid in fewer frames than `min_valid_fraction` of the record (or
    /// [`MIN_RECORD_FRAMES`]): not used at all.
    TooFewValidFrames,
    /// [`crate::metrics::find_plateau`] found no plateau in the point's record.
    NoPlateau,
    /// [`crate::metrics::estimate_rise`] found no rise (or a non-finite one).
    NoRise,
    /// The point is invalid in a frame inside its rise: the crossings would bridge a gap.
    GapInRise,
}

/// Outcome of the shock-train test of one point.
///
/// On the point's smoothed record `s` (centred 3-point mean), with its plateau `P` and 10–90
/// rise time `Δt` from [`crate::metrics::estimate_rise`] and its baseline noise `σ_b`: a
/// **stall** is a pair of samples `a < b` with `t_b − t_a ≥ D = max(2 frame intervals,`
/// [`STALL_RISE_FRACTION`]`· Δt)` (taking the first `b` that far) over which the record climbs
/// at most `δ = max(`[`STALL_CLIMB_FRACTION`]`· P, 3 √(2/3) σ_b)` — a plateau or a dip
/// (`√(2/3) σ_b` is the standard deviation of a difference of two 3-point means). The point has
/// **several fronts** when some stall before the record first reaches [`TOP_FRACTION`]` · P` is
/// preceded by a climb of at least [`FRONT_MIN_FRACTION`]` · P` above the baseline (the median
/// of `s` before the arrival) and followed by a climb of at least the same from `s_b` to that
/// first `0.9 P` sample. When `3 √(2/3) σ_b >`[`MAX_NOISE_FRACTION`]` · P` the test is
/// undetermined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MultiFront {
    /// One front.
    Single,
    /// Two or more fronts separated by a stall.
    Several,
    /// Too noisy to tell.
    Undetermined,
}

/// How many points ended how.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct PointCounts {
    /// Points in the fields.
    pub total: usize,
    /// Points valid in enough frames (the population of the overshoot fraction).
    pub usable: usize,
    /// Points whose rise was estimated (the population of the arrival spread).
    pub estimated: usize,
    /// Skipped: valid in too few frames.
    pub too_few_valid_frames: usize,
    /// Skipped: no plateau in the record.
    pub no_plateau: usize,
    /// Skipped: no rise in the record.
    pub no_rise: usize,
    /// Skipped: invalid frames inside the rise.
    pub gap_in_rise: usize,
    /// Estimated points with several fronts.
    pub multi_front: usize,
    /// Estimated points whose shock-train test was undetermined (too noisy).
    pub multi_front_undetermined: usize,
    /// Estimated points whose rise came from the split-normal fit ([`RiseMethod`]).
    pub rise_split_normal_fit: usize,
    /// Estimated points whose rise came from the symmetric erf fit (the split normal failed).
    pub rise_erf_fit: usize,
    /// Estimated points whose rise came from the sample crossings (no fit could be trusted).
    pub rise_crossing: usize,
}

/// Spread of a per-point time over the estimated points (NaN when none).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimeSpread {
    /// Width between the 5th and 95th percentiles, s.
    pub p05_p95_s: f64,
    /// Width between the 10th and 90th percentiles, s.
    pub p10_p90_s: f64,
    /// Width between the smallest and the largest, s.
    pub min_max_s: f64,
    /// Median, s.
    pub median_s: f64,
    /// Points counted.
    pub points: usize,
    /// 5th percentile, s.
    pub p05_s: f64,
    /// 10th percentile, s.
    pub p10_s: f64,
    /// 90th percentile, s.
    pub p90_s: f64,
    /// 95th percentile, s.
    pub p95_s: f64,
    /// Smallest, s.
    pub min_s: f64,
    /// Largest, s.
    pub max_s: f64,
}

impl TimeSpread {
    /// Percentiles of the finite values of `v`.
    pub fn of(v: &[f64]) -> TimeSpread {
        let mut x: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        x.sort_unstable_by(f64::total_cmp);
        let q = |p: f64| quantile_sorted(&x, p);
        let (p05, p10, p50, p90, p95, lo, hi) =
            (q(0.05), q(0.10), q(0.5), q(0.90), q(0.95), q(0.0), q(1.0));
        TimeSpread {
            p05_p95_s: p95 - p05,
            p10_p90_s: p90 - p10,
            min_max_s: hi - lo,
            median_s: p50,
            points: x.len(),
            p05_s: p05,
            p10_s: p10,
            p90_s: p90,
            p95_s: p95,
            min_s: lo,
            max_s: hi,
        }
    }
}

/// Points that overshoot the macroscale plateau.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Overshoot {
    /// Fraction of the usable points whose smoothed record exceeds `(1 + threshold) · u_fs,H`.
    pub fraction: f64,
    /// The threshold, as a fraction of the macroscale plateau (0.1 = 10 %).
    pub threshold: f64,
    /// Median over the overshooting points of the time each first exceeds the level, s (NaN
    /// when none does).
    pub median_time_s: f64,
    /// The level `(1 + threshold) · u_fs,H`, m/s.
    pub level_mps: f64,
    /// Overshooting points.
    pub points: usize,
}

/// One point of the sample drawn for the figure of traces.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointSample {
    /// Point index (`j·nx + i`).
    pub index: usize,
    /// Reference position along x, m.
    pub x_m: f64,
    /// Reference position along y, m.
    pub y_m: f64,
    /// What became of the point (the times below are NaN unless `estimated`).
    pub status: PointStatus,
    /// Arrival time (10 % crossing of its own plateau), s.
    pub arrival_time_s: f64,
    /// Standard error of the arrival time, s.
    pub arrival_time_se_s: f64,
    /// 10–90 rise time, s.
    pub rise_time_s: f64,
    /// Standard error of the rise time, s.
    pub rise_time_se_s: f64,
    /// Its own plateau level, m/s.
    pub plateau_mps: f64,
    /// Shock-train test (undetermined unless estimated).
    pub multi_front: MultiFront,
    /// The point's `Vz(t)` over every frame (of the traces' field: the filtered one when
    /// used; NaN where invalid), m/s; for the figure, not serialised.
    #[serde(skip)]
    pub vz_mps: Vec<f64>,
}

/// The point-trace statistics of one field.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointTraces {
    /// Which field the traces were taken on.
    pub field: VelocityField,
    /// Spread of arrival times over the estimated points.
    pub arrival: TimeSpread,
    /// Spread of 10–90 rise times over the estimated points.
    pub rise_time: TimeSpread,
    /// Fraction of the estimated points (whose test was determined) with several fronts.
    pub multi_front_fraction: f64,
    /// Points overshooting the macroscale plateau.
    pub overshoot: Overshoot,
    /// The sample of points for the figure.
    pub points: Vec<PointSample>,
    /// How many points ended how.
    pub counts: PointCounts,
    /// Per-point arrays for the maps; not serialised.
    #[serde(skip)]
    pub maps: PointMaps,
}

/// Per-point arrays (`[point]`, grid order) of the point-trace statistics, for the figures.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointMaps {
    /// Arrival time of every point, s (NaN where not estimated).
    pub arrival_time_s: Vec<f64>,
    /// Rise time of every point, s (NaN where not estimated).
    pub rise_time_s: Vec<f64>,
    /// Plateau of every point, m/s (NaN where not estimated).
    pub plateau_mps: Vec<f64>,
    /// Status of every point.
    pub status: Vec<PointStatus>,
    /// Shock-train outcome of every point (undetermined where not estimated).
    pub multi_front: Vec<MultiFront>,
    /// First time every point exceeds the overshoot level, s (NaN where it does not).
    pub overshoot_time_s: Vec<f64>,
}

/// Everything known about one point after its reduction.
#[derive(Debug, Clone, Copy)]
struct PointResult {
    status: PointStatus,
    arrival_s: f64,
    arrival_se_s: f64,
    rise_s: f64,
    rise_se_s: f64,
    plateau_mps: f64,
    multi: MultiFront,
    overshoot_s: f64,
    method: Option<RiseMethod>,
}

impl PointResult {
    fn skipped(status: PointStatus) -> Self {
        PointResult {
            status,
            arrival_s: f64::NAN,
            arrival_se_s: f64::NAN,
            rise_s: f64::NAN,
            rise_se_s: f64::NAN,
            plateau_mps: f64::NAN,
            multi: MultiFront::Undetermined,
            overshoot_s: f64::NAN,
            method: None,
        }
    }
}

/// Points gathered together: one block reads each frame's values for its points as one
/// contiguous run (the fields are `[frame][point]`; a point's record alone would be strided by
/// the whole frame).
const BLOCK: usize = 64;

/// Per-thread buffers: a block of records `[point][frame]` and one compacted record.
#[derive(Default)]
struct Scratch {
    block_v: Vec<f64>,
    block_ok: Vec<bool>,
    rec: Record,
}

/// One point's record restricted to its valid frames, and its smoothed copy.
#[derive(Default)]
struct Record {
    t: Vec<f64>,
    v: Vec<f64>,
    frame: Vec<usize>,
    s: Vec<f64>,
}

/// Reduce every point of `field` (see the module documentation); `macro_plateau_mps` is the
/// macroscale `u_fs,H` the overshoot is measured against. Runs on rayon's current pool.
pub fn point_traces(
    fields: &Fields,
    field: VelocityField,
    macro_plateau_mps: f64,
    cfg: &MesoConfig,
) -> Result<PointTraces> {
    fields.validate()?;
    cfg.validate()?;
    if !(macro_plateau_mps.is_finite() && macro_plateau_mps > 0.0) {
        return Err(Error::invalid(
            "macroscale plateau",
            format!("{macro_plateau_mps} m/s: the overshoot needs a positive plateau level"),
        ));
    }
    let data = field.data(fields)?;
    let (nt, np) = (fields.frames(), fields.points());
    let min_frames = MIN_RECORD_FRAMES.max((cfg.min_valid_fraction * nt as f64).ceil() as usize);
    let level = (1.0 + cfg.overshoot_threshold) * macro_plateau_mps;
    let results: Vec<PointResult> = (0..np.div_ceil(BLOCK))
        .into_par_iter()
        .map_init(Scratch::default, |sc, b| {
            let (p0, p1) = (b * BLOCK, ((b + 1) * BLOCK).min(np));
            let w = p1 - p0;
            sc.block_v.resize(w * nt, 0.0);
            sc.block_ok.resize(w * nt, false);
            for f in 0..nt {
                let a = f * np + p0;
                for j in 0..w {
                    sc.block_v[j * nt + f] = data[a + j];
                    sc.block_ok[j * nt + f] = fields.valid[a + j];
                }
            }
            (0..w)
                .map(|j| {
                    let r = j * nt..(j + 1) * nt;
                    reduce_point(
                        &fields.t_s,
                        &sc.block_v[r.clone()],
                        &sc.block_ok[r],
                        min_frames,
                        level,
                        &cfg.plateau,
                        &mut sc.rec,
                    )
                })
                .collect::<Vec<_>>()
        })
        .flatten_iter()
        .collect();

    let mut counts = PointCounts {
        total: np,
        ..PointCounts::default()
    };
    for r in &results {
        match r.status {
            PointStatus::Estimated => counts.estimated += 1,
            PointStatus::TooFewValidFrames => counts.too_few_valid_frames += 1,
            PointStatus::NoPlateau => counts.no_plateau += 1,
            PointStatus::NoRise => counts.no_rise += 1,
            PointStatus::GapInRise => counts.gap_in_rise += 1,
        }
        match r.method {
            Some(RiseMethod::SplitNormalFit) => counts.rise_split_normal_fit += 1,
            Some(RiseMethod::ErfFit(_)) => counts.rise_erf_fit += 1,
            Some(RiseMethod::Crossing(_)) => counts.rise_crossing += 1,
            None => {}
        }
        if r.status == PointStatus::Estimated {
            match r.multi {
                MultiFront::Several => counts.multi_front += 1,
                MultiFront::Undetermined => counts.multi_front_undetermined += 1,
                MultiFront::Single => {}
            }
        }
    }
    counts.usable = np - counts.too_few_valid_frames;

    let arrival_time_s: Vec<f64> = results.iter().map(|r| r.arrival_s).collect();
    let rise_time_s: Vec<f64> = results.iter().map(|r| r.rise_s).collect();
    let overshoot_time_s: Vec<f64> = results.iter().map(|r| r.overshoot_s).collect();
    let determined = counts.estimated - counts.multi_front_undetermined;
    let multi_front_fraction = if determined > 0 {
        counts.multi_front as f64 / determined as f64
    } else {
        f64::NAN
    };
    let mut over: Vec<f64> = overshoot_time_s
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    let overshoot = Overshoot {
        fraction: if counts.usable > 0 {
            over.len() as f64 / counts.usable as f64
        } else {
            f64::NAN
        },
        threshold: cfg.overshoot_threshold,
        median_time_s: select_median(&mut over),
        level_mps: level,
        points: over.len(),
    };

    let usable: Vec<usize> = (0..np)
        .filter(|&p| results[p].status != PointStatus::TooFewValidFrames)
        .collect();
    let chosen = spread_sample(&fields.x_m, &fields.y_m, &usable, cfg.points, cfg.seed);
    let points = chosen
        .into_iter()
        .map(|p| {
            let r = &results[p];
            PointSample {
                index: p,
                x_m: fields.x_m[p],
                y_m: fields.y_m[p],
                status: r.status,
                arrival_time_s: r.arrival_s,
                arrival_time_se_s: r.arrival_se_s,
                rise_time_s: r.rise_s,
                rise_time_se_s: r.rise_se_s,
                plateau_mps: r.plateau_mps,
                multi_front: r.multi,
                vz_mps: (0..nt)
                    .map(|f| {
                        let k = f * np + p;
                        if fields.valid[k] {
                            data[k]
                        } else {
                            f64::NAN
                        }
                    })
                    .collect(),
            }
        })
        .collect();

    Ok(PointTraces {
        field,
        arrival: TimeSpread::of(&arrival_time_s),
        rise_time: TimeSpread::of(&rise_time_s),
        multi_front_fraction,
        overshoot,
        points,
        counts,
        maps: PointMaps {
            arrival_time_s,
            rise_time_s,
            plateau_mps: results.iter().map(|r| r.plateau_mps).collect(),
            status: results.iter().map(|r| r.status).collect(),
            multi_front: results.iter().map(|r| r.multi).collect(),
            overshoot_time_s,
        },
    })
}

/// Reduce one point's record `v` (valid where `ok`) at times `t_s`: its compacted record,
/// overshoot, plateau, rise and shock-train test.
fn reduce_point(
    t_s: &[f64],
    v: &[f64],
    ok: &[bool],
    min_frames: usize,
    overshoot_level: f64,
    plateau_cfg: &PlateauConfig,
    sc: &mut Record,
) -> PointResult {
    sc.t.clear();
    sc.v.clear();
    sc.frame.clear();
    for (f, ((&t, &x), &good)) in t_s.iter().zip(v).zip(ok).enumerate() {
        if good && x.is_finite() {
            sc.t.push(t);
            sc.v.push(x);
            sc.frame.push(f);
        }
    }
    if sc.t.len() < min_frames {
        return PointResult::skipped(PointStatus::TooFewValidFrames);
    }
    smooth3(&sc.v, &mut sc.s);
    let overshoot_s = first_up_crossing(&sc.t, &sc.s, overshoot_level);
    let with_overshoot = |mut r: PointResult| {
        r.overshoot_s = overshoot_s;
        r
    };
    let Ok(plateau) = find_plateau(&sc.t, &sc.v, plateau_cfg) else {
        return with_overshoot(PointResult::skipped(PointStatus::NoPlateau));
    };
    let rise = match estimate_rise(&sc.t, &sc.v, &plateau) {
        Ok(r)
            if r.arrival_time_s.is_finite()
                && r.t90_s.is_finite()
                && r.rise_time_s.is_finite()
                && r.plateau_mps.is_finite() =>
        {
            r
        }
        _ => return with_overshoot(PointResult::skipped(PointStatus::NoRise)),
    };
    // The samples bracketing the rise: the last at or before t10, the first at or after t90.
    let kb = sc.t.partition_point(|&x| x <= rise.arrival_time_s).max(1) - 1;
    let ka =
        sc.t.partition_point(|&x| x < rise.t90_s)
            .min(sc.t.len() - 1);
    if ka > kb && sc.frame[ka] - sc.frame[kb] != ka - kb {
        return with_overshoot(PointResult::skipped(PointStatus::GapInRise));
    }
    let multi = shock_train(
        &sc.t,
        &sc.s,
        rise.plateau_mps,
        rise.baseline_noise_mps,
        rise.arrival_time_s,
        rise.rise_time_s,
    );
    PointResult {
        status: PointStatus::Estimated,
        arrival_s: rise.arrival_time_s,
        arrival_se_s: rise.arrival_time_se_s,
        rise_s: rise.rise_time_s,
        rise_se_s: rise.rise_time_se_s,
        plateau_mps: rise.plateau_mps,
        multi,
        overshoot_s,
        method: Some(rise.method),
    }
}

/// First time `y` crosses above `level` (linear interpolation; the first sample's time when it
/// starts above; NaN when it never does).
fn first_up_crossing(t: &[f64], y: &[f64], level: f64) -> f64 {
    match y.iter().position(|&v| v > level) {
        None => f64::NAN,
        Some(0) => t[0],
        Some(k) => {
            let (y0, y1) = (y[k - 1], y[k]);
            t[k - 1] + (level - y0) / (y1 - y0) * (t[k] - t[k - 1])
        }
    }
}

/// The shock-train test of [`MultiFront`] on the smoothed record `s(t)` of a point with plateau
/// `plateau`, baseline noise `noise`, arrival `t10` and rise time `rise_s`.
pub(crate) fn shock_train(
    t: &[f64],
    s: &[f64],
    plateau: f64,
    noise: f64,
    t10: f64,
    rise_s: f64,
) -> MultiFront {
    let n = t.len();
    if n < 4 || plateau.is_nan() || plateau <= 0.0 {
        return MultiFront::Undetermined;
    }
    let noise_climb = 3.0 * (2.0f64 / 3.0).sqrt() * if noise.is_finite() { noise } else { 0.0 };
    if noise_climb > MAX_NOISE_FRACTION * plateau {
        return MultiFront::Undetermined;
    }
    let delta = noise_climb.max(STALL_CLIMB_FRACTION * plateau);
    let front = FRONT_MIN_FRACTION * plateau;
    let Some(top) = s.iter().position(|&v| v >= TOP_FRACTION * plateau) else {
        return MultiFront::Single;
    };
    let mut dts: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let dt = select_median(&mut dts);
    let dur = (2.0 * dt).max(STALL_RISE_FRACTION * rise_s.max(0.0));
    let base_end = t.partition_point(|&x| x < t10);
    let baseline = if base_end > 0 {
        let mut b = s[..base_end].to_vec();
        select_median(&mut b)
    } else {
        s[0]
    };
    let mut b = 0;
    for a in 0..top {
        if b <= a {
            b = a + 1;
        }
        while b < top && t[b] - t[a] < dur {
            b += 1;
        }
        if t[b] - t[a] < dur * (1.0 - 1e-9) {
            break; // no window of full length before the top
        }
        if s[b] - s[a] <= delta && s[a] - baseline >= front && s[top] - s[b] >= front {
            return MultiFront::Several;
        }
    }
    MultiFront::Single
}

/// `n` indices of `cand` spread over the positions `(x, y)` (the jittered-stratified sample of
/// the module documentation), ascending. Candidates without a finite position are left out;
/// all are returned when there are at most `n`.
fn spread_sample(x: &[f64], y: &[f64], cand: &[usize], n: usize, seed: u64) -> Vec<usize> {
    let cand: Vec<usize> = cand
        .iter()
        .copied()
        .filter(|&p| x[p].is_finite() && y[p].is_finite())
        .collect();
    if cand.len() <= n {
        return cand;
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &p in &cand {
        x0 = x0.min(x[p]);
        x1 = x1.max(x[p]);
        y0 = y0.min(y[p]);
        y1 = y1.max(y[p]);
    }
    let (wx, wy) = (x1 - x0, y1 - y0);
    let extent = wx.max(wy);
    if extent <= 0.0 {
        let mut out: Vec<usize> = sample_indices(&mut rng, cand.len(), n)
            .into_iter()
            .map(|i| cand[i])
            .collect();
        out.sort_unstable();
        return out;
    }
    // Cell size: start from the one giving n cells over the box, shrink until n are occupied.
    let mut cell = if wx > 0.0 && wy > 0.0 {
        (wx * wy / n as f64).sqrt()
    } else {
        extent / n as f64
    };
    let mut keyed: Vec<(u64, usize)> = Vec::with_capacity(cand.len());
    // Coincident positions could ask for ever smaller cells: a millionth of the extent is the
    // floor (and keeps the cell keys far from overflow).
    let min_cell = 1e-6 * extent;
    for _ in 0..200 {
        let ncx = ((wx / cell).floor() as u64) + 1;
        keyed.clear();
        keyed.extend(cand.iter().map(|&p| {
            let cx = ((x[p] - x0) / cell).floor() as u64;
            let cy = ((y[p] - y0) / cell).floor() as u64;
            (cy * ncx + cx, p)
        }));
        keyed.sort_unstable();
        let occupied = 1 + keyed.windows(2).filter(|w| w[0].0 != w[1].0).count();
        if occupied >= n || cell <= min_cell {
            break;
        }
        cell = (0.9 * cell).max(min_cell);
    }
    // Runs of equal cells.
    let mut starts: Vec<usize> = vec![0];
    starts.extend((1..keyed.len()).filter(|&i| keyed[i].0 != keyed[i - 1].0));
    let cells = starts.len();
    let take = n.min(cells);
    let mut out: Vec<usize> = sample_indices(&mut rng, cells, take)
        .into_iter()
        .map(|c| {
            let a = starts[c];
            let b = starts.get(c + 1).copied().unwrap_or(keyed.len());
            keyed[rng.random_range(a..b)].1
        })
        .collect();
    if out.len() < n {
        // Fewer occupied cells than points (coincident positions): top up at random.
        out.sort_unstable();
        let rest: Vec<usize> = cand
            .iter()
            .copied()
            .filter(|p| out.binary_search(p).is_err())
            .collect();
        let extra = sample_indices(&mut rng, rest.len(), n - out.len());
        out.extend(extra.into_iter().map(|i| rest[i]));
    }
    out.sort_unstable();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn erf_rise(t: &[f64], h: f64, tm: f64, s: f64) -> Vec<f64> {
        t.iter()
            .map(|&x| 0.5 * h * (1.0 + libm::erf((x - tm) / (std::f64::consts::SQRT_2 * s))))
            .collect()
    }

    #[test]
    fn one_smooth_front_is_single_two_fronts_are_several() {
        let t: Vec<f64> = (0..128).map(|i| i as f64 * 50e-9).collect();
        let one = erf_rise(&t, 400.0, 2e-6, 100e-9);
        let mut s = Vec::new();
        smooth3(&one, &mut s);
        let z90 = 1.2815515655446004;
        let t10 = 2e-6 - z90 * 100e-9;
        assert_eq!(
            shock_train(&t, &s, 400.0, 0.0, t10, 2.0 * z90 * 100e-9),
            MultiFront::Single
        );
        // Half the plateau at 2 µs, the other half 800 ns later.
        let a = erf_rise(&t, 200.0, 2e-6, 60e-9);
        let b = erf_rise(&t, 200.0, 2.8e-6, 60e-9);
        let two: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x + y).collect();
        smooth3(&two, &mut s);
        let t10 = t[s.iter().position(|&v| v >= 40.0).unwrap()];
        let t90 = t[s.iter().position(|&v| v >= 360.0).unwrap()];
        assert_eq!(
            shock_train(&t, &s, 400.0, 0.0, t10, t90 - t10),
            MultiFront::Several
        );
        // Too noisy to tell.
        assert_eq!(
            shock_train(&t, &s, 400.0, 30.0, t10, t90 - t10),
            MultiFront::Undetermined
        );
    }

    #[test]
    fn spread_sample_is_reproducible_and_spread() {
        let (nx, ny) = (60, 40);
        let x: Vec<f64> = (0..nx * ny).map(|i| (i % nx) as f64 * 1e-4).collect();
        let y: Vec<f64> = (0..nx * ny).map(|i| (i / nx) as f64 * 1e-4).collect();
        let cand: Vec<usize> = (0..nx * ny).collect();
        let a = spread_sample(&x, &y, &cand, 100, 7);
        let b = spread_sample(&x, &y, &cand, 100, 7);
        let c = spread_sample(&x, &y, &cand, 100, 8);
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(a.len(), 100);
        // Every quarter of the field holds some of the points.
        for (qx, qy) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
            let k = a
                .iter()
                .filter(|&&p| (p % nx) / (nx / 2) == qx && (p / nx) / (ny / 2) == qy)
                .count();
            assert!(k >= 15, "quarter ({qx},{qy}) has {k} points");
        }
        assert_eq!(spread_sample(&x, &y, &cand[..50], 100, 7).len(), 50);
        // Coincident positions: still 100 distinct points.
        let xs: Vec<f64> = (0..nx * ny).map(|i| (i % 3) as f64).collect();
        let ys = vec![0.0; nx * ny];
        let mut d = spread_sample(&xs, &ys, &cand, 100, 7);
        assert_eq!(d.len(), 100);
        d.dedup();
        assert_eq!(d.len(), 100);
    }
}
