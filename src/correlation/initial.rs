//! Initial guesses: FFT cross-correlation at seed points and reliability-guided propagation.
//!
//! **FFT-CC.** The zero-mean reference subset is cross-correlated with a search window of the
//! deformed frame (`subset + 2·search` px square) through the FFT, and normalised per shift with
//! the window's local sums — the fast normalised cross-correlation of Lewis 1995 ("Fast
//! normalized cross-correlation", Vision Interface, 120–123) — so the peak is the integer shift
//! of highest ZNCC. A three-point parabola through the peak and its neighbours, per axis, gives
//! the sub-pixel part (accurate to ~0.1 px; IC-GN does the rest).
//!
//! **Reliability-guided propagation.** As Ncorr's RG-DIC (Pan 2009, "Reliability-guided digital
//! image correlation for image deformation measurement", Appl. Opt. 48(8), 1535,
//! doi:10.1364/AO.48.001535; Blaber, Adair & Antoniou 2015, doi:10.1007/s11340-015-0009-1):
//! solved points wait in a max-priority queue keyed by ZNCC; the best one is popped and its
//! unsolved 4-neighbours are solved with its warp carried over (displacement extrapolated with
//! its gradients), then queued if valid. Failures never propagate.
//!
//! The point grid is cut into fixed tiles, each propagated independently from its own seeds.
//! Tiles do not depend on the thread count, so parallel results equal serial ones bit for bit.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::sync::Arc;

use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};

use super::shape::Warp;
use super::status::PointStatus;
use super::subset::ReferenceImage;
use super::{Context, PointResult, Scratch};
use crate::io::Frame;

/// FFT-CC search at one point: plans and buffers are reused between calls.
pub struct FftCc {
    size: usize,
    search: usize,
    n: usize,
    fft: Arc<dyn Fft<f64>>,
    ifft: Arc<dyn Fft<f64>>,
    t: Vec<Complex<f64>>,
    d: Vec<Complex<f64>>,
    col: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
    win: Vec<f64>,
    valid: Vec<bool>,
    sum1: Vec<f64>,
    sum2: Vec<f64>,
}

impl std::fmt::Debug for FftCc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FftCc")
            .field("size", &self.size)
            .field("search", &self.search)
            .field("n", &self.n)
            .finish()
    }
}

/// A translation found by FFT-CC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FftPeak {
    /// Displacement, px.
    pub u: f64,
    /// Displacement, px.
    pub v: f64,
    /// ZNCC at the integer peak.
    pub cc: f64,
}

impl FftCc {
    /// Plans for subsets of `size` px searched over ±`search` px.
    pub fn new(size: usize, search: usize) -> Self {
        let n = (size + 2 * search).next_power_of_two();
        let mut planner = FftPlanner::<f64>::new();
        let fft = planner.plan_fft_forward(n);
        let ifft = planner.plan_fft_inverse(n);
        let scratch_len = fft
            .get_inplace_scratch_len()
            .max(ifft.get_inplace_scratch_len());
        let wsz = size + 2 * search;
        FftCc {
            size,
            search,
            n,
            fft,
            ifft,
            t: vec![Complex::default(); n * n],
            d: vec![Complex::default(); n * n],
            col: vec![Complex::default(); n],
            scratch: vec![Complex::default(); scratch_len],
            win: vec![0.0; wsz * wsz],
            valid: vec![false; wsz * wsz],
            sum1: vec![0.0; (wsz + 1) * (wsz + 1)],
            sum2: vec![0.0; (wsz + 1) * (wsz + 1)],
        }
    }

    fn fft2(&mut self, forward: bool, which_t: bool) {
        let n = self.n;
        let plan = if forward { &self.fft } else { &self.ifft };
        let buf = if which_t { &mut self.t } else { &mut self.d };
        for row in buf.chunks_exact_mut(n) {
            plan.process_with_scratch(row, &mut self.scratch);
        }
        for i in 0..n {
            for j in 0..n {
                self.col[j] = buf[j * n + i];
            }
            plan.process_with_scratch(&mut self.col, &mut self.scratch);
            for j in 0..n {
                buf[j * n + i] = self.col[j];
            }
        }
    }

    /// Best integer-plus-parabola shift of the subset centred on `(cx, cy)` of `reference`
    /// within ±search px of the shift `centre` in `deformed`; `None` if no shift keeps the
    /// subset inside.
    pub fn search(
        &mut self,
        reference: &ReferenceImage,
        deformed: &Frame,
        cx: usize,
        cy: usize,
        centre: (isize, isize),
    ) -> Option<FftPeak> {
        let (s, r, n) = (self.size, self.search, self.n);
        let half = s / 2;
        let wsz = s + 2 * r;
        let w = reference.width;
        // Template: zero-mean reference subset (masked pixels count as the mean).
        let mut mean = 0.0;
        let mut cnt = 0.0;
        for j in 0..s {
            for i in 0..s {
                let (x, y) = (cx + i - half, cy + j - half);
                if reference.usable(x, y) {
                    mean += reference.f[y * w + x] as f64;
                    cnt += 1.0;
                }
            }
        }
        if cnt < 1.0 {
            return None;
        }
        mean /= cnt;
        self.t.fill(Complex::default());
        let mut tnorm2 = 0.0;
        for j in 0..s {
            for i in 0..s {
                let (x, y) = (cx + i - half, cy + j - half);
                if reference.usable(x, y) {
                    let v = reference.f[y * w + x] as f64 - mean;
                    self.t[j * n + i] = Complex::new(v, 0.0);
                    tnorm2 += v * v;
                }
            }
        }
        if tnorm2 <= 0.0 {
            return None;
        }
        // Window of the deformed frame; τ' = τ + r.
        let ox = cx as isize - half as isize - r as isize + centre.0;
        let oy = cy as isize - half as isize - r as isize + centre.1;
        self.d.fill(Complex::default());
        for j in 0..wsz {
            for i in 0..wsz {
                let (x, y) = (ox + i as isize, oy + j as isize);
                let inside = x >= 0
                    && y >= 0
                    && (x as usize) < deformed.width
                    && (y as usize) < deformed.height;
                let v = if inside {
                    deformed.data[y as usize * deformed.width + x as usize] as f64
                } else {
                    0.0
                };
                self.win[j * wsz + i] = v;
                self.valid[j * wsz + i] = inside;
                self.d[j * n + i] = Complex::new(v, 0.0);
            }
        }
        // Integral images of the window and its square.
        let iw = wsz + 1;
        for j in 0..=wsz {
            for i in 0..=wsz {
                if i == 0 || j == 0 {
                    self.sum1[j * iw + i] = 0.0;
                    self.sum2[j * iw + i] = 0.0;
                    continue;
                }
                let v = self.win[(j - 1) * wsz + i - 1];
                self.sum1[j * iw + i] = v + self.sum1[(j - 1) * iw + i] + self.sum1[j * iw + i - 1]
                    - self.sum1[(j - 1) * iw + i - 1];
                self.sum2[j * iw + i] =
                    v * v + self.sum2[(j - 1) * iw + i] + self.sum2[j * iw + i - 1]
                        - self.sum2[(j - 1) * iw + i - 1];
            }
        }
        self.fft2(true, true);
        self.fft2(true, false);
        for (d, t) in self.d.iter_mut().zip(&self.t) {
            *d *= t.conj();
        }
        self.fft2(false, false);
        let scale = 1.0 / (n * n) as f64;
        let tnorm = tnorm2.sqrt();
        let np = (s * s) as f64;
        let side = 2 * r + 1;
        let mut zn = vec![f64::NAN; side * side];
        let mut best: Option<(usize, usize, f64)> = None;
        for tj in 0..side {
            for ti in 0..side {
                // Deformed subset inside the frame?
                if !(self.valid[tj * wsz + ti] && self.valid[(tj + s - 1) * wsz + ti + s - 1]) {
                    continue;
                }
                let area = |sum: &[f64]| {
                    sum[(tj + s) * iw + ti + s] - sum[tj * iw + ti + s] - sum[(tj + s) * iw + ti]
                        + sum[tj * iw + ti]
                };
                let a1 = area(&self.sum1);
                let a2 = area(&self.sum2);
                let var = a2 - a1 * a1 / np;
                if var <= 1e-9 * a2.abs().max(1e-300) {
                    continue;
                }
                let c = self.d[tj * n + ti].re * scale / (tnorm * var.sqrt());
                zn[tj * side + ti] = c;
                if best.is_none_or(|(_, _, b)| c > b) {
                    best = Some((ti, tj, c));
                }
            }
        }
        let (bi, bj, bc) = best?;
        let fit = |m: f64, c0: f64, p: f64| -> f64 {
            let den = m - 2.0 * c0 + p;
            if m.is_finite() && p.is_finite() && den < 0.0 {
                (0.5 * (m - p) / den).clamp(-0.5, 0.5)
            } else {
                0.0
            }
        };
        let at = |i: isize, j: isize| -> f64 {
            if i < 0 || j < 0 || i as usize >= side || j as usize >= side {
                f64::NAN
            } else {
                zn[j as usize * side + i as usize]
            }
        };
        let (bi_, bj_) = (bi as isize, bj as isize);
        let dx = fit(at(bi_ - 1, bj_), bc, at(bi_ + 1, bj_));
        let dy = fit(at(bi_, bj_ - 1), bc, at(bi_, bj_ + 1));
        Some(FftPeak {
            u: bi as f64 - r as f64 + dx + centre.0 as f64,
            v: bj as f64 - r as f64 + dy + centre.1 as f64,
            cc: bc,
        })
    }
}

/// Queue entry: a valid solved point, ordered by ZNCC then by lower index.
#[derive(Debug, Clone, Copy)]
struct Ready {
    cc: f64,
    idx: usize,
}
impl PartialEq for Ready {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Ready {}
impl PartialOrd for Ready {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Ready {
    fn cmp(&self, other: &Self) -> Ordering {
        self.cc
            .total_cmp(&other.cc)
            .then_with(|| other.idx.cmp(&self.idx))
    }
}

/// A rectangle of grid points `[i0, i1) × [j0, j1)`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Tile {
    pub i0: usize,
    pub i1: usize,
    pub j0: usize,
    pub j1: usize,
}

/// Solve every point of a tile. `preset[k]` (tile-local, row-major) is an already solved valid
/// point, or a provisional failure to be overwritten if a neighbour reaches the point.
pub(crate) fn propagate_tile(
    ctx: &Context<'_>,
    tile: Tile,
    preset: Vec<Option<PointResult>>,
    scratch: &mut Scratch,
) -> Vec<PointResult> {
    let tw = tile.i1 - tile.i0;
    let th = tile.j1 - tile.j0;
    let n = tw * th;
    let mut res: Vec<PointResult> = vec![PointResult::failed(PointStatus::NoInitialGuess); n];
    let mut done = vec![false; n];
    let mut heap = BinaryHeap::new();
    for (k, p) in preset.into_iter().enumerate() {
        if let Some(p) = p {
            // Valid presets are final and start the flood; failed ones are provisional.
            if p.status.is_valid() {
                heap.push(Ready { cc: p.cc, idx: k });
                done[k] = true;
            }
            res[k] = p;
        }
    }
    // Points whose subset cannot be loaded at all are final now.
    for k in 0..n {
        if done[k] {
            continue;
        }
        let (gi, gj) = (tile.i0 + k % tw, tile.j0 + k / tw);
        if let Some(st) = ctx.precheck(gi, gj) {
            res[k] = PointResult::failed(st);
            done[k] = true;
        }
    }
    // Seed candidates on a sub-grid, nearest the tile centre first.
    let spacing = ctx.seed_spacing_points.max(1);
    let mut seeds: Vec<usize> = Vec::new();
    let (ci, cj) = (tw / 2, th / 2);
    for lj in (cj % spacing..th).step_by(spacing) {
        for li in (ci % spacing..tw).step_by(spacing) {
            seeds.push(lj * tw + li);
        }
    }
    seeds.sort_by_key(|&k| {
        let (li, lj) = ((k % tw) as isize, (k / tw) as isize);
        ((li - ci as isize).pow(2) + (lj - cj as isize).pow(2), k)
    });
    let mut next_seed = 0;
    let mut attempts = 0;
    let mut scan = 0;
    // The best valid point so far, for the last-resort guesses.
    let mut best: Option<usize> = None;
    let better = |best: Option<usize>, k: usize, res: &[PointResult]| match best {
        Some(b) if res[k].cc.is_nan() || res[k].cc <= res[b].cc => Some(b),
        _ => Some(k),
    };
    for (k, r) in res.iter().enumerate() {
        if r.status.is_valid() {
            best = better(best, k, &res);
        }
    }
    let d = ctx.step_px as f64;
    loop {
        if let Some(top) = heap.pop() {
            let from = res[top.idx];
            let (li, lj) = (top.idx % tw, top.idx / tw);
            let neighbours = [
                (li as isize - 1, lj as isize),
                (li as isize + 1, lj as isize),
                (li as isize, lj as isize - 1),
                (li as isize, lj as isize + 1),
            ];
            for (ni, nj) in neighbours {
                if ni < 0 || nj < 0 || ni as usize >= tw || nj as usize >= th {
                    continue;
                }
                let k = nj as usize * tw + ni as usize;
                if done[k] {
                    continue;
                }
                done[k] = true;
                let (gi, gj) = (tile.i0 + ni as usize, tile.j0 + nj as usize);
                let guess = from
                    .warp
                    .shifted((ni - li as isize) as f64 * d, (nj - lj as isize) as f64 * d);
                let r = ctx.solve_point(gi, gj, guess, scratch);
                res[k] = r;
                if r.status.is_valid() {
                    heap.push(Ready { cc: r.cc, idx: k });
                    best = better(best, k, &res);
                }
            }
            continue;
        }
        // Flood finished: start again from a new FFT-CC seed in an unreached part.
        let mut seeded = false;
        while next_seed < seeds.len() && attempts < ctx.max_seed_attempts {
            let k = seeds[next_seed];
            next_seed += 1;
            if done[k] {
                continue;
            }
            attempts += 1;
            let (gi, gj) = (tile.i0 + k % tw, tile.j0 + k / tw);
            let r = ctx.solve_seed(gi, gj, scratch);
            res[k] = r;
            if r.status.is_valid() {
                done[k] = true;
                heap.push(Ready { cc: r.cc, idx: k });
                best = better(best, k, &res);
                seeded = true;
                break;
            }
            // A failed seed stays open: a neighbour may still reach it.
        }
        if seeded {
            continue;
        }
        // Last resort for points no flood reached (isolated by failures): one solve from the
        // best point of the tile, so that they too get a measured status.
        while scan < n && done[scan] {
            scan += 1;
        }
        if scan >= n {
            break;
        }
        let k = scan;
        done[k] = true;
        if let Some(b) = best {
            let (bi, bj) = ((b % tw) as f64, (b / tw) as f64);
            let (li, lj) = ((k % tw) as f64, (k / tw) as f64);
            let guess = res[b].warp.shifted((li - bi) * d, (lj - bj) * d);
            let r = ctx.solve_point(tile.i0 + k % tw, tile.j0 + k / tw, guess, scratch);
            res[k] = r;
            if r.status.is_valid() {
                heap.push(Ready { cc: r.cc, idx: k });
                best = better(best, k, &res);
            }
        }
    }
    res
}

/// Seed guess for a point: FFT-CC translation, or `None` if nothing matched.
pub(crate) fn fft_guess(
    fft: &mut FftCc,
    reference: &ReferenceImage,
    deformed: &Frame,
    cx: usize,
    cy: usize,
    centre: (isize, isize),
) -> Option<Warp> {
    fft.search(reference, deformed, cx, cy, centre)
        .map(|p| Warp::translation(p.u, p.v))
}
