//! Reference subsets and everything about them that IC-GN precomputes once per point.
//!
//! A subset is the square of `size × size` pixels (size odd) centred on an integer pixel.
//! With the reference gradients `∇f` known at every pixel, the inverse-compositional scheme
//! needs per point only: the steepest-descent images `J_i = ∇f_i · ∂W/∂p` at `p = 0`,
//! the Gauss–Newton Hessian `H = Σ J_iᵀ J_i` and its inverse (Pan, Li & Tong 2013, "Fast, robust
//! and accurate digital image correlation calculation without redundant computations",
//! Exp. Mech. 53, 1277, doi:10.1007/s11340-013-9717-6, eqs. 11–14), plus the zero-mean reference
//! values. Since `J_i = [f_x, f_x ξ, f_x η, f_y, f_y ξ, f_y η]`, `H` is assembled from 18 moments
//! `Σ f_a f_b ξ^m η^n` (m + n ≤ 2), accumulated row by row.
//!
//! Masked pixels get weight 0: the sums run over the unmasked part of the square only.

use super::interp::{Interpolator, SubsetPixels};
use super::shape::ShapeFunction;
use super::status::PointStatus;
use crate::io::Frame;

/// The reference frame with its model gradients at every pixel, computed once per frame.
#[derive(Debug, Clone)]
pub struct ReferenceImage {
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    pub(crate) f: Vec<f32>,
    pub(crate) gx: Vec<f32>,
    pub(crate) gy: Vec<f32>,
    /// 1 where usable, 0 where masked.
    pub(crate) weight: Option<Vec<f32>>,
    /// Summed-area tables (`(w+1)×(h+1)`) of `w·f_x²`, `w·f_y²` and `w`, for the texture test.
    sat: [Vec<f64>; 3],
}

impl ReferenceImage {
    /// Take the grey levels of `frame` and the gradients of its interpolation model `interp`
    /// (built from the same frame). `mask` (row-major, `true` = usable) is optional.
    pub fn new<I: Interpolator>(frame: &Frame, interp: &I, mask: Option<&[bool]>) -> Self {
        let (w, h) = (frame.width, frame.height);
        let mut gx = vec![0.0; w * h];
        let mut gy = vec![0.0; w * h];
        for j in 0..h {
            for i in 0..w {
                let [a, b] = interp.gradient_at_node(i, j);
                gx[j * w + i] = a;
                gy[j * w + i] = b;
            }
        }
        let weight: Option<Vec<f32>> =
            mask.map(|m| m.iter().map(|&u| if u { 1.0 } else { 0.0 }).collect());
        let iw = w + 1;
        let mut sat = [
            vec![0.0; iw * (h + 1)],
            vec![0.0; iw * (h + 1)],
            vec![0.0; iw * (h + 1)],
        ];
        for j in 0..h {
            for i in 0..w {
                let k = j * w + i;
                let wk = weight.as_ref().map_or(1.0, |m| m[k] as f64);
                let vals = [wk * (gx[k] as f64).powi(2), wk * (gy[k] as f64).powi(2), wk];
                for (t, v) in sat.iter_mut().zip(vals) {
                    t[(j + 1) * iw + i + 1] =
                        v + t[j * iw + i + 1] + t[(j + 1) * iw + i] - t[j * iw + i];
                }
            }
        }
        ReferenceImage {
            width: w,
            height: h,
            f: frame.data.clone(),
            gx,
            gy,
            weight,
            sat,
        }
    }

    /// `min(Σ w f_x², Σ w f_y²) / Σ w` over the square of half-width `half` centred on
    /// `(cx, cy)`, which must lie inside the frame: the weaker direction's mean squared
    /// gradient, grey levels²/px².
    pub fn texture(&self, cx: usize, cy: usize, half: usize) -> f64 {
        let iw = self.width + 1;
        let (x0, y0, x1, y1) = (cx - half, cy - half, cx + half + 1, cy + half + 1);
        let area =
            |t: &[f64]| t[y1 * iw + x1] - t[y0 * iw + x1] - t[y1 * iw + x0] + t[y0 * iw + x0];
        let n = area(&self.sat[2]);
        if n <= 0.0 {
            return 0.0;
        }
        area(&self.sat[0]).min(area(&self.sat[1])) / n
    }

    /// Whether pixel `(x, y)` is usable (inside and not masked).
    pub fn usable(&self, x: usize, y: usize) -> bool {
        x < self.width
            && y < self.height
            && self
                .weight
                .as_ref()
                .is_none_or(|w| w[y * self.width + x] > 0.0)
    }
}

/// One reference subset, ready for IC-GN. Buffers are reused from point to point.
#[derive(Debug, Clone)]
pub struct ReferenceSubset {
    /// Side length, px (odd).
    pub size: usize,
    /// `(size − 1) / 2`.
    pub half: usize,
    /// Centre, px.
    pub cx: usize,
    /// Centre, px.
    pub cy: usize,
    /// Per pixel: weight, weighted zero-mean grey level, weighted gradients (row-major subset).
    pub(crate) w: Vec<f32>,
    pub(crate) fcw: Vec<f32>,
    pub(crate) gxw: Vec<f32>,
    pub(crate) gyw: Vec<f32>,
    /// Offsets `ξ` of one row, `−half … half`.
    pub(crate) xi: Vec<f32>,
    /// Whether `w` holds all ones (set by an unmasked [`ReferenceSubset::load_with`]).
    w_ones: bool,
    /// Offsets `ξ` and `η` of every pixel (row-major, as the pixel values).
    pub(crate) xi_all: Vec<f32>,
    pub(crate) eta_all: Vec<f32>,
    /// Number of (unmasked) pixels.
    pub n_eff: f64,
    /// Mean reference grey level `f̄`.
    pub f_mean: f64,
    /// `Δf = √Σ(f − f̄)²`.
    pub delta_f: f64,
    /// `Σ J_iᵀ (f_i − f̄)`.
    pub(crate) a: [f64; 6],
    /// `Σ J_iᵀ`.
    pub(crate) s: [f64; 6],
    /// `H̃⁻¹`, the inverse of the ZNSSD Gauss–Newton Hessian.
    pub(crate) hinv: [[f64; 6]; 6],
    /// `min(Σf_x², Σf_y²) / n`: the weaker direction's mean squared gradient, grey levels²/px².
    pub texture: f64,
    /// Shape function: with [`ShapeFunction::Translation`] `hinv` is the inverse of the
    /// translation block only (zero elsewhere), so IC-GN never moves the gradient terms.
    pub shape: ShapeFunction,
}

impl ReferenceSubset {
    /// Buffers for subsets of `size` px (odd), affine shape function.
    pub fn new(size: usize) -> Self {
        Self::with_shape(size, ShapeFunction::Affine)
    }

    /// Buffers for subsets of `size` px (odd) and the given shape function.
    pub fn with_shape(size: usize, shape: ShapeFunction) -> Self {
        let n = size * size;
        let half = size / 2;
        ReferenceSubset {
            size,
            half,
            cx: 0,
            cy: 0,
            w: vec![0.0; n],
            fcw: vec![0.0; n],
            gxw: vec![0.0; n],
            gyw: vec![0.0; n],
            xi: (0..size).map(|k| k as f32 - half as f32).collect(),
            w_ones: false,
            xi_all: (0..n).map(|k| (k % size) as f32 - half as f32).collect(),
            eta_all: (0..n).map(|k| (k / size) as f32 - half as f32).collect(),
            n_eff: 0.0,
            f_mean: 0.0,
            delta_f: 0.0,
            a: [0.0; 6],
            s: [0.0; 6],
            hinv: [[0.0; 6]; 6],
            texture: 0.0,
            shape,
        }
    }

    /// Load the subset centred on `(cx, cy)`. Fails with [`PointStatus::OutOfBounds`] when the
    /// square leaves the image, [`PointStatus::Masked`] when the centre is masked, and
    /// [`PointStatus::LowTexture`] when the Hessian is singular. Sums the subset pixel by
    /// pixel; the correlation itself takes the same sums from a moment table built once per
    /// reference frame and tested against this.
    #[allow(clippy::needless_range_loop)]
    pub fn load(&mut self, img: &ReferenceImage, cx: usize, cy: usize) -> Result<(), PointStatus> {
        let (size, half) = (self.size, self.half);
        if cx < half || cy < half || cx + half >= img.width || cy + half >= img.height {
            return Err(PointStatus::OutOfBounds);
        }
        if !img.usable(cx, cy) {
            return Err(PointStatus::Masked);
        }
        self.cx = cx;
        self.cy = cy;
        let w = img.width;
        self.w_ones = false;
        // Pass 1: weights and the mean.
        let mut sum_w = 0.0f64;
        let mut sum_f = 0.0f64;
        for r in 0..size {
            let src = (cy + r - half) * w + cx - half;
            let frow = &img.f[src..src + size];
            let wrow = &mut self.w[r * size..(r + 1) * size];
            match &img.weight {
                Some(m) => wrow.copy_from_slice(&m[src..src + size]),
                None => wrow.fill(1.0),
            }
            let (mut sw, mut sf) = (0.0f32, 0.0f32);
            for (&wk, &fk) in wrow.iter().zip(frow) {
                sw += wk;
                sf += wk * fk;
            }
            sum_w += sw as f64;
            sum_f += sf as f64;
        }
        if sum_w < 7.0 {
            return Err(PointStatus::LowTexture);
        }
        let fm = sum_f / sum_w;
        let fm32 = fm as f32;
        // Pass 2: zero-mean values, weighted gradients, and the moments.
        let mut df2 = 0.0f64;
        let mut a = [0.0f64; 6];
        let mut s = [0.0f64; 6];
        // m[p][k]: p ∈ {xx, xy, yy}, k ∈ {1, ξ, η, ξ², ξη, η²}
        let mut m = [[0.0f64; 6]; 3];
        for r in 0..size {
            let eta = r as f64 - half as f64;
            let src = (cy + r - half) * w + cx - half;
            let o = r * size;
            let frow = &img.f[src..src + size];
            let gxr = &img.gx[src..src + size];
            let gyr = &img.gy[src..src + size];
            let mut rf2 = 0.0f32;
            let mut ra = [0.0f32; 4]; // Σ w fc gx, Σ w fc gx ξ, Σ w fc gy, Σ w fc gy ξ
            let mut rs = [0.0f32; 4]; // Σ w gx, Σ w gx ξ, Σ w gy, Σ w gy ξ
            let mut rm = [[0.0f32; 3]; 3]; // p × {1, ξ, ξ²}
            for k in 0..size {
                let wk = self.w[o + k];
                let fc = frow[k] - fm32;
                let xi = self.xi[k];
                let gx = wk * gxr[k];
                let gy = wk * gyr[k];
                let fcw = wk * fc;
                self.fcw[o + k] = fcw;
                self.gxw[o + k] = gx;
                self.gyw[o + k] = gy;
                rf2 += fcw * fc;
                ra[0] += fcw * gx;
                ra[1] += fcw * gx * xi;
                ra[2] += fcw * gy;
                ra[3] += fcw * gy * xi;
                rs[0] += gx;
                rs[1] += gx * xi;
                rs[2] += gy;
                rs[3] += gy * xi;
                let pxx = gx * gxr[k];
                let pxy = gx * gyr[k];
                let pyy = gy * gyr[k];
                for (rmp, pp) in rm.iter_mut().zip([pxx, pxy, pyy]) {
                    rmp[0] += pp;
                    rmp[1] += pp * xi;
                    rmp[2] += pp * xi * xi;
                }
            }
            df2 += rf2 as f64;
            let ra: [f64; 4] = ra.map(|v| v as f64);
            let rs: [f64; 4] = rs.map(|v| v as f64);
            a[0] += ra[0];
            a[1] += ra[1];
            a[2] += ra[0] * eta;
            a[3] += ra[2];
            a[4] += ra[3];
            a[5] += ra[2] * eta;
            s[0] += rs[0];
            s[1] += rs[1];
            s[2] += rs[0] * eta;
            s[3] += rs[2];
            s[4] += rs[3];
            s[5] += rs[2] * eta;
            for (mp, rmp) in m.iter_mut().zip(&rm) {
                let (r0, r1, r2) = (rmp[0] as f64, rmp[1] as f64, rmp[2] as f64);
                mp[0] += r0;
                mp[1] += r1;
                mp[2] += r0 * eta;
                mp[3] += r2;
                mp[4] += r1 * eta;
                mp[5] += r0 * eta * eta;
            }
        }
        let mom = SubsetMoments::from_sums(sum_w, fm, df2, a, s, m, self.shape)?;
        self.set_moments(&mom);
        Ok(())
    }

    /// Load the subset centred on `(cx, cy)` with its moments taken from a [`MomentTable`]
    /// (computed for this reference image and subset size): only the per-pixel values are
    /// copied. Same statuses as [`ReferenceSubset::load`].
    #[allow(clippy::needless_range_loop)]
    pub(crate) fn load_with(
        &mut self,
        img: &ReferenceImage,
        cx: usize,
        cy: usize,
        mom: &SubsetMoments,
    ) {
        let (size, half) = (self.size, self.half);
        self.cx = cx;
        self.cy = cy;
        let w = img.width;
        let fm = mom.f_mean as f32;
        for r in 0..size {
            let src = (cy + r - half) * w + cx - half;
            let o = r * size;
            let frow = &img.f[src..src + size];
            let gxr = &img.gx[src..src + size];
            let gyr = &img.gy[src..src + size];
            match &img.weight {
                Some(m) => {
                    self.w_ones = false;
                    let wr = &m[src..src + size];
                    for k in 0..size {
                        let wk = wr[k];
                        self.w[o + k] = wk;
                        self.fcw[o + k] = wk * (frow[k] - fm);
                        self.gxw[o + k] = wk * gxr[k];
                        self.gyw[o + k] = wk * gyr[k];
                    }
                }
                None => {
                    // Unmasked: the weights are all 1, written once per buffer.
                    if !self.w_ones {
                        self.w.fill(1.0);
                        self.w_ones = true;
                    }
                    let (fcw, gxw, gyw) = (
                        &mut self.fcw[o..o + size],
                        &mut self.gxw[o..o + size],
                        &mut self.gyw[o..o + size],
                    );
                    for (d, &f) in fcw.iter_mut().zip(frow) {
                        *d = f - fm;
                    }
                    gxw.copy_from_slice(gxr);
                    gyw.copy_from_slice(gyr);
                }
            }
        }
        self.set_moments(mom);
    }

    /// The pixels IC-GN reads, as one flat view.
    pub(crate) fn pixels(&self) -> SubsetPixels<'_> {
        SubsetPixels {
            size: self.size,
            w: &self.w,
            fcw: &self.fcw,
            gx: &self.gxw,
            gy: &self.gyw,
            xi_row: &self.xi,
            xi: &self.xi_all,
            eta: &self.eta_all,
            f_mean: self.f_mean as f32,
        }
    }

    fn set_moments(&mut self, m: &SubsetMoments) {
        self.n_eff = m.n_eff;
        self.f_mean = m.f_mean;
        self.delta_f = m.delta_f;
        self.a = m.a;
        self.s = m.s;
        self.hinv = m.hinv;
        self.texture = m.texture;
    }
}

/// What IC-GN needs of one reference subset besides its pixels: the sums over it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SubsetMoments {
    pub n_eff: f64,
    pub f_mean: f64,
    pub delta_f: f64,
    pub a: [f64; 6],
    pub s: [f64; 6],
    pub hinv: [[f64; 6]; 6],
    pub texture: f64,
}

impl SubsetMoments {
    /// From the subset's sums: `n = Σw`, the mean `f̄`, `Δf² = Σw(f − f̄)²`, `a = Σ J(f − f̄)`,
    /// `s = Σ J` and the 18 gradient moments `m[p][k]` (`p ∈ {xx, xy, yy}`,
    /// `k ∈ {1, ξ, η, ξ², ξη, η²}`): the ZNSSD Hessian and its inverse.
    #[allow(clippy::needless_range_loop)]
    fn from_sums(
        sum_w: f64,
        fm: f64,
        df2: f64,
        a: [f64; 6],
        s: [f64; 6],
        m: [[f64; 6]; 3],
        shape: ShapeFunction,
    ) -> Result<Self, PointStatus> {
        let mut out = SubsetMoments {
            n_eff: sum_w,
            f_mean: fm,
            delta_f: df2.max(0.0).sqrt(),
            a,
            s,
            hinv: [[0.0; 6]; 6],
            texture: m[0][0].min(m[2][0]) / sum_w,
        };
        // H from the moments: block (a, b) of J = [g_a·(1, ξ, η)] has entries Σ g_a g_b φ_i φ_j.
        let block = |mm: &[f64; 6]| -> [[f64; 3]; 3] {
            [
                [mm[0], mm[1], mm[2]],
                [mm[1], mm[3], mm[4]],
                [mm[2], mm[4], mm[5]],
            ]
        };
        let (bxx, bxy, byy) = (block(&m[0]), block(&m[1]), block(&m[2]));
        let mut h = [[0.0f64; 6]; 6];
        for i in 0..3 {
            for j in 0..3 {
                h[i][j] = bxx[i][j];
                h[i][j + 3] = bxy[i][j];
                h[i + 3][j] = bxy[j][i];
                h[i + 3][j + 3] = byy[i][j];
            }
        }
        // The exact Gauss–Newton Hessian of ZNSSD: the steepest-descent images with their mean
        // and their component along f − f̄ projected out (the criterion ignores offset and
        // contrast), H̃ = H − S Sᵀ/n − A Aᵀ/Δf². Without the projection the steps are too short
        // along directions that change the subset's mean or contrast, and small noisy subsets
        // creep for dozens of iterations.
        if df2.is_nan() || df2 <= 0.0 {
            return Err(PointStatus::LowTexture);
        }
        for i in 0..6 {
            for j in 0..6 {
                h[i][j] -= s[i] * s[j] / sum_w + a[i] * a[j] / df2;
            }
        }
        if shape == ShapeFunction::Translation {
            // The translation block (u, v) = indices 0 and 3.
            let (a, b, d) = (h[0][0], h[0][3], h[3][3]);
            let det = a * d - b * b;
            if det.is_nan() || det <= 1e-12 * a.abs().max(d.abs()).powi(2) {
                return Err(PointStatus::LowTexture);
            }
            out.hinv[0][0] = d / det;
            out.hinv[0][3] = -b / det;
            out.hinv[3][0] = -b / det;
            out.hinv[3][3] = a / det;
            return Ok(out);
        }
        out.hinv = invert_spd6(&h).ok_or(PointStatus::LowTexture)?;
        Ok(out)
    }
}

/// The grid a [`MomentTable`] covers: centres `x0 + i·step`, `y0 + j·step`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct MomentGrid {
    pub x0: usize,
    pub y0: usize,
    pub nx: usize,
    pub ny: usize,
    pub step: usize,
    pub size: usize,
    pub shape: ShapeFunction,
}

/// The [`SubsetMoments`] of every point of a grid, computed once per reference frame (a
/// sequence correlated against one reference reuses it for every frame and both cameras).
///
/// Every sum `Σ q(x, y) ξ^m η^n` over a subset (`ξ = x − c_x`, `η = y − c_y`) is separable:
/// first the column sums `C_n(x) = Σ_η q(x, c_y + η) η^n` of one grid row, shared by all its
/// points, then `Σ_ξ ξ^m C_n(c_x + ξ)` per point. With the 10 products
/// `w, wf, wf², wf·f_x, wf·f_y, w·f_x, w·f_y, w·f_x², w·f_x f_y, w·f_y²` this is 20 column sums
/// and 33 window sums of `size` terms each, ≈ 1,100 multiply–adds a point at a 1 px step
/// instead of ≈ 30 per subset pixel (13,000 at 21 px). All in `f64`, about the subset centre
/// (no large coordinates, so nothing cancels beyond the `f̄` subtraction).
#[derive(Debug, Clone)]
pub(crate) struct MomentTable {
    pub grid: MomentGrid,
    entries: Vec<Result<SubsetMoments, PointStatus>>,
}

/// Column-sum slots: the 10 products at `η⁰`, then 7 at `η¹`, then 3 at `η²`.
const NQ: usize = 20;

impl MomentTable {
    /// Compute the table for `grid` over `img` (in parallel over grid rows).
    pub(crate) fn new(img: &ReferenceImage, grid: MomentGrid) -> Self {
        use rayon::prelude::*;
        let rows: Vec<Vec<Result<SubsetMoments, PointStatus>>> = (0..grid.ny)
            .into_par_iter()
            .map(|gj| Self::row(img, &grid, grid.y0 + gj * grid.step))
            .collect();
        MomentTable {
            grid,
            entries: rows.into_iter().flatten().collect(),
        }
    }

    /// The moments of grid point `(gi, gj)`, or why its subset cannot be used.
    pub(crate) fn get(&self, gi: usize, gj: usize) -> Result<&SubsetMoments, PointStatus> {
        match &self.entries[gj * self.grid.nx + gi] {
            Ok(m) => Ok(m),
            Err(st) => Err(*st),
        }
    }

    #[allow(clippy::needless_range_loop)]
    fn row(
        img: &ReferenceImage,
        g: &MomentGrid,
        cy: usize,
    ) -> Vec<Result<SubsetMoments, PointStatus>> {
        let half = g.size / 2;
        let (w, h) = (img.width, img.height);
        let mut out = vec![Err(PointStatus::OutOfBounds); g.nx];
        if cy < half || cy + half >= h || w < g.size {
            return out;
        }
        // Columns every in-bounds subset of this row touches.
        let xa = g.x0.saturating_sub(half);
        let xb = (g.x0 + (g.nx - 1) * g.step + half).min(w - 1);
        let ncol = xb + 1 - xa;
        let mut col = vec![0.0f64; ncol * NQ];
        for r in 0..g.size {
            let eta = r as f64 - half as f64;
            let e2 = eta * eta;
            let y = cy + r - half;
            let o = y * w;
            for c in 0..ncol {
                let k = o + xa + c;
                let wk = img.weight.as_ref().map_or(1.0, |m| m[k] as f64);
                let (f, gx, gy) = (img.f[k] as f64, img.gx[k] as f64, img.gy[k] as f64);
                let wf = wk * f;
                let wgx = wk * gx;
                let wgy = wk * gy;
                let q = [
                    wk,
                    wf,
                    wf * f,
                    wf * gx,
                    wf * gy,
                    wgx,
                    wgy,
                    wgx * gx,
                    wgx * gy,
                    wgy * gy,
                ];
                let cs = &mut col[c * NQ..(c + 1) * NQ];
                for i in 0..10 {
                    cs[i] += q[i];
                }
                for i in 0..7 {
                    cs[10 + i] += eta * q[3 + i];
                }
                for i in 0..3 {
                    cs[17 + i] += e2 * q[7 + i];
                }
            }
        }
        for (gi, slot) in out.iter_mut().enumerate() {
            let cx = g.x0 + gi * g.step;
            if cx < half || cx + half >= w {
                continue;
            }
            if !img.usable(cx, cy) {
                *slot = Err(PointStatus::Masked);
                continue;
            }
            // t[i][m]: Σ_ξ ξ^m C_i(c_x + ξ), m = 0, 1, 2.
            let mut t = [[0.0f64; 3]; NQ];
            for xi in 0..g.size {
                let d = xi as f64 - half as f64;
                let c = cx + xi - half - xa;
                let cs = &col[c * NQ..(c + 1) * NQ];
                for i in 0..NQ {
                    t[i][0] += cs[i];
                    t[i][1] += d * cs[i];
                    t[i][2] += d * d * cs[i];
                }
            }
            let sum_w = t[0][0];
            if sum_w < 7.0 {
                *slot = Err(PointStatus::LowTexture);
                continue;
            }
            let fm = t[1][0] / sum_w;
            let df2 = t[2][0] - sum_w * fm * fm;
            // Products 3..6 (wf·f_x, wf·f_y, w·f_x, w·f_y): η-weighted sums in slots 10..13.
            let lin = |i: usize| [t[i][0], t[i][1], t[10 + i - 3][0]];
            let (fgx, fgy, sgx, sgy) = (lin(3), lin(4), lin(5), lin(6));
            let mut a = [0.0f64; 6];
            let mut s = [0.0f64; 6];
            for k in 0..3 {
                a[k] = fgx[k] - fm * sgx[k];
                a[3 + k] = fgy[k] - fm * sgy[k];
                s[k] = sgx[k];
                s[3 + k] = sgy[k];
            }
            // Gradient products 7..9: {1, ξ, η, ξ², ξη, η²}.
            let mut m = [[0.0f64; 6]; 3];
            for (p, mp) in m.iter_mut().enumerate() {
                let i = 7 + p;
                *mp = [
                    t[i][0],
                    t[i][1],
                    t[10 + i - 3][0],
                    t[i][2],
                    t[10 + i - 3][1],
                    t[17 + p][0],
                ];
            }
            *slot = SubsetMoments::from_sums(sum_w, fm, df2, a, s, m, g.shape);
        }
        out
    }
}

/// Inverse of a symmetric positive-definite 6×6 matrix by Cholesky factorisation; `None` if
/// it is not positive definite (to a relative tolerance).
#[allow(clippy::needless_range_loop)]
pub(crate) fn invert_spd6(a: &[[f64; 6]; 6]) -> Option<[[f64; 6]; 6]> {
    const N: usize = 6;
    let scale = (0..N).map(|i| a[i][i].abs()).fold(0.0, f64::max);
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    let mut l = [[0.0f64; N]; N];
    for i in 0..N {
        for j in 0..=i {
            let mut sum = a[i][j];
            for k in 0..j {
                sum -= l[i][k] * l[j][k];
            }
            if i == j {
                if sum <= 1e-12 * scale {
                    return None;
                }
                l[i][i] = sum.sqrt();
            } else {
                l[i][j] = sum / l[j][j];
            }
        }
    }
    // Invert L (lower triangular), then A⁻¹ = L⁻ᵀ L⁻¹.
    let mut li = [[0.0f64; N]; N];
    for i in 0..N {
        li[i][i] = 1.0 / l[i][i];
        for j in 0..i {
            let mut sum = 0.0;
            for k in j..i {
                sum -= l[i][k] * li[k][j];
            }
            li[i][j] = sum / l[i][i];
        }
    }
    let mut inv = [[0.0f64; N]; N];
    for i in 0..N {
        for j in 0..=i {
            let mut sum = 0.0;
            for k in i..N {
                sum += li[k][i] * li[k][j];
            }
            inv[i][j] = sum;
            inv[j][i] = sum;
        }
    }
    Some(inv)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The separable moment table gives what the direct per-subset load computes (which sums
    /// the subset pixel by pixel), with and without a mask, for every status.
    #[test]
    fn moment_table_matches_the_direct_load() {
        use crate::correlation::interp::BSpline3;
        let (w, h) = (47, 39);
        let mut fr = Frame::zeros(w, h, 16);
        for j in 0..h {
            for i in 0..w {
                let (x, y) = (i as f64, j as f64);
                let v = 400.0
                    + 120.0 * (0.9 * x + 0.2 * y).sin() * (0.7 * y - 0.3 * x).cos()
                    + 60.0 * (1.7 * x * 0.31 + 2.3 * y * 0.17).sin()
                    + if j > 30 && i < 12 {
                        0.0
                    } else {
                        30.0 * ((i * 7 + j * 13) % 5) as f64
                    };
                fr.data[j * w + i] = v as f32;
            }
        }
        let interp = BSpline3::new(&fr);
        // A masked corner and a masked column.
        let mask: Vec<bool> = (0..w * h)
            .map(|k| !((k % w < 9 && k / w < 9) || k % w == 30))
            .collect();
        for (mask, shape) in [
            (None, ShapeFunction::Affine),
            (Some(&mask[..]), ShapeFunction::Affine),
            (Some(&mask[..]), ShapeFunction::Translation),
        ] {
            let img = ReferenceImage::new(&fr, &interp, mask);
            let size = 11;
            let grid = MomentGrid {
                x0: 3,
                y0: 2,
                nx: 21,
                ny: 18,
                step: 2,
                size,
                shape,
            };
            let table = MomentTable::new(&img, grid);
            let mut rs = ReferenceSubset::with_shape(size, shape);
            let mut other = ReferenceSubset::with_shape(size, shape);
            let mut statuses = std::collections::BTreeSet::new();
            for gj in 0..grid.ny {
                for gi in 0..grid.nx {
                    let (cx, cy) = (grid.x0 + gi * grid.step, grid.y0 + gj * grid.step);
                    let direct = rs.load(&img, cx, cy);
                    let tab = table.get(gi, gj);
                    statuses.insert(format!("{:?}", direct.err()));
                    match (direct, tab) {
                        (Err(a), Err(b)) => assert_eq!(a, b, "({cx},{cy})"),
                        (Ok(()), Ok(m)) => {
                            other.load_with(&img, cx, cy, m);
                            let close = |a: f64, b: f64, scale: f64| {
                                assert!(
                                    (a - b).abs() <= 2e-5 * scale,
                                    "({cx},{cy}): {a} vs {b} (scale {scale})"
                                )
                            };
                            close(rs.n_eff, other.n_eff, rs.n_eff);
                            close(rs.f_mean, other.f_mean, rs.f_mean);
                            close(rs.delta_f, other.delta_f, rs.delta_f);
                            close(rs.texture, other.texture, rs.texture);
                            let an = rs.a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                            let sn = rs.s.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                            for k in 0..6 {
                                close(rs.a[k], other.a[k], an);
                                close(rs.s[k], other.s[k], sn);
                            }
                            let hn = rs.hinv.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
                            for (r0, r1) in rs.hinv.iter().zip(&other.hinv) {
                                for (a, b) in r0.iter().zip(r1) {
                                    close(*a, *b, hn);
                                }
                            }
                            for k in 0..size * size {
                                assert!((rs.w[k] - other.w[k]).abs() == 0.0);
                                assert!((rs.fcw[k] - other.fcw[k]).abs() < 1e-3);
                                assert_eq!(rs.gxw[k], other.gxw[k]);
                                assert_eq!(rs.gyw[k], other.gyw[k]);
                            }
                        }
                        (a, b) => panic!("({cx},{cy}): direct {a:?}, table {:?}", b.err()),
                    }
                }
            }
            // The grid reaches the frame's edges, the masked corner and column.
            assert!(statuses.contains("None") && statuses.contains("Some(OutOfBounds)"));
            if mask.is_some() {
                assert!(statuses.contains("Some(Masked)"), "{statuses:?}");
            }
        }
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn spd_inverse() {
        let mut a = [[0.0; 6]; 6];
        for (i, row) in a.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = 1.0 / (1.0 + (i as f64 - j as f64).abs()) + if i == j { 3.0 } else { 0.0 };
            }
        }
        let inv = invert_spd6(&a).expect("spd");
        for i in 0..6 {
            for j in 0..6 {
                let p: f64 = (0..6).map(|k| a[i][k] * inv[k][j]).sum();
                assert!((p - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        let zero = [[0.0; 6]; 6];
        assert!(invert_spd6(&zero).is_none());
    }
}
