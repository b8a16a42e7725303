//! Random non-overlapping circular inclusions and their assignment to zones.
//!
//! Placement is random sequential addition (RSA; Widom 1966, *J. Chem. Phys.* 44, 3888;
//! Feder 1980, *J. Theor. Biol.* 87, 237): candidate centres are drawn uniformly in the
//! target and accepted if they clear every accepted circle by `diameter + min_gap`,
//! distances taken periodically across the lateral boundary (x wraps with the strip width),
//! until the clipped circle area is as close to the requested fraction as one more
//! circle can bring it. Circles may be cut by the
//! impact face and the free surface, as a lapped sample's beads are. A seeded
//! `Xoshiro256PlusPlus` makes the placement reproducible.
//!
//! Zones get the inclusion material when most of `SUBSAMPLES²` points sampled on a
//! regular sub-grid inside them fall in a circle (sub-zone sampling); the achieved volume
//! fraction is the fraction of target zones so assigned.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::{Error, Result};

/// Sub-samples per zone edge for the material assignment.
pub const SUBSAMPLES: usize = 4;

/// Candidates tried per accepted circle before giving up (RSA is far from jamming at
/// the study's 23 %, so this is only reached for impossible requests).
const ATTEMPTS_PER_CIRCLE: usize = 20_000;

/// Placed circles in target coordinates (x across, y from the impact face).
#[derive(Debug, Clone, PartialEq)]
pub struct Inclusions {
    /// Circle centres (x, y) in metres.
    pub centres_m: Vec<(f64, f64)>,
    /// Radius (m).
    pub radius_m: f64,
    /// Strip width (m), the lateral period.
    pub width_m: f64,
    /// Target thickness (m).
    pub thickness_m: f64,
    /// Clipped circle area over target area (before zoning).
    pub placed_fraction: f64,
}

/// Area of the part of a circle of radius `r` centred at height `c` that lies in `[0, h]`.
fn clipped_area(c: f64, r: f64, h: f64) -> f64 {
    // Area of the circle below the line y = t (t relative to centre).
    let below = |t: f64| -> f64 {
        let t = t.clamp(-r, r);
        r * r * (t / r).asin() + t * (r * r - t * t).sqrt() + 0.5 * std::f64::consts::PI * r * r
    };
    below(h - c) - below(-c)
}

/// Place circles of `diameter_m` to fill `fraction` of a `width_m × thickness_m` strip.
pub fn place(
    width_m: f64,
    thickness_m: f64,
    diameter_m: f64,
    fraction: f64,
    min_gap_m: f64,
    seed: u64,
) -> Result<Inclusions> {
    let r = 0.5 * diameter_m;
    let clear = diameter_m + min_gap_m;
    let area = width_m * thickness_m;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut centres: Vec<(f64, f64)> = Vec::new();
    let mut covered = 0.0;
    // Bins of side >= clear so only neighbouring bins need checking.
    let nbx = ((width_m / clear).floor() as usize).max(1);
    let nby = ((thickness_m / clear).floor() as usize).max(1) + 2;
    let bw = width_m / nbx as f64;
    let bh = (thickness_m + 2.0 * r) / (nby as f64);
    let mut bins: Vec<Vec<usize>> = vec![Vec::new(); nbx * nby];
    let bin_of = |x: f64, y: f64| {
        let bx = ((x / bw) as usize).min(nbx - 1);
        let by = (((y + r) / bh) as usize).min(nby - 1);
        (bx, by)
    };
    while covered < fraction * area {
        let mut accepted = false;
        for _ in 0..ATTEMPTS_PER_CIRCLE {
            let x = rng.random::<f64>() * width_m;
            let y = rng.random::<f64>() * thickness_m;
            let (bx, by) = bin_of(x, y);
            let mut ok = true;
            'outer: for dby in -1i64..=1 {
                let yy = by as i64 + dby;
                if yy < 0 || yy >= nby as i64 {
                    continue;
                }
                for dbx in -1i64..=1 {
                    let xx = (bx as i64 + dbx).rem_euclid(nbx as i64) as usize;
                    for &k in &bins[yy as usize * nbx + xx] {
                        let (cx, cy) = centres[k];
                        let mut dx = (x - cx).abs();
                        if dx > 0.5 * width_m {
                            dx = width_m - dx;
                        }
                        let dy = y - cy;
                        if dx * dx + dy * dy < clear * clear {
                            ok = false;
                            break 'outer;
                        }
                    }
                }
            }
            if ok {
                let add = clipped_area(y, r, thickness_m);
                // Keep the last circle only if it brings the fraction closer to the target.
                if covered + add - fraction * area > fraction * area - covered {
                    return Ok(Inclusions {
                        centres_m: centres,
                        radius_m: r,
                        width_m,
                        thickness_m,
                        placed_fraction: covered / area,
                    });
                }
                bins[by * nbx + bx].push(centres.len());
                centres.push((x, y));
                covered += add;
                accepted = true;
                break;
            }
        }
        if !accepted {
            return Err(Error::NotConverged {
                solver: "random sequential addition".into(),
                iterations: centres.len(),
                detail: format!(
                    "no room for another circle after reaching {:.3} of the requested {:.3} fraction; lower volume_fraction or min_gap_m",
                    covered / area,
                    fraction
                ),
            });
        }
    }
    Ok(Inclusions {
        centres_m: centres,
        radius_m: r,
        width_m,
        thickness_m,
        placed_fraction: covered / area,
    })
}

impl Inclusions {
    /// Whether the point (x, y) lies inside one of the circles `which` (x periodic; the
    /// test of [`Inclusions::contains`]).
    fn in_any(&self, which: &[usize], x: f64, y: f64) -> bool {
        let r2 = self.radius_m * self.radius_m;
        which.iter().any(|&k| {
            let (cx, cy) = self.centres_m[k];
            let mut dx = (x - cx).abs();
            if dx > 0.5 * self.width_m {
                dx = self.width_m - dx;
            }
            let dy = y - cy;
            dx * dx + dy * dy <= r2
        })
    }

    /// Whether the point (x, y) lies inside a circle (x periodic).
    #[cfg(test)]
    fn contains(&self, grid: &Grid, x: f64, y: f64) -> bool {
        let r2 = self.radius_m * self.radius_m;
        let (bx, by) = grid.bin(x, y);
        for dby in -1i64..=1 {
            let yy = by as i64 + dby;
            if yy < 0 || yy >= grid.ny as i64 {
                continue;
            }
            for dbx in -1i64..=1 {
                let xx = (bx as i64 + dbx).rem_euclid(grid.nx as i64) as usize;
                for &k in &grid.bins[yy as usize * grid.nx + xx] {
                    let (cx, cy) = self.centres_m[k];
                    let mut dx = (x - cx).abs();
                    if dx > 0.5 * self.width_m {
                        dx = self.width_m - dx;
                    }
                    let dy = y - cy;
                    if dx * dx + dy * dy <= r2 {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Assign `nx × ny` square zones of side `cell_m` (row-major, y rows from the impact
    /// face): `true` where the zone is inclusion. Returns the mask and the achieved fraction.
    pub fn zone_mask(&self, nx: usize, ny: usize, cell_m: f64) -> (Vec<bool>, f64) {
        use rayon::prelude::*;
        let grid = Grid::new(self);
        let mut mask = vec![false; nx * ny];
        let half = SUBSAMPLES * SUBSAMPLES / 2;
        // Rows in parallel (the run's pool); each zone's decision is independent.
        let count: usize = mask
            .par_chunks_mut(nx.max(1))
            .enumerate()
            .map(|(j, row)| {
                let mut count = 0usize;
                let mut near = Vec::new();
                let sample =
                    |i: usize, s: usize| (i as f64 + (s as f64 + 0.5) / SUBSAMPLES as f64) * cell_m;
                for (i, m) in row.iter_mut().enumerate() {
                    // The circles that can hold a sample of this zone: those in the bins
                    // next to the bins of its first and last samples (a superset of each
                    // sample's own search in `contains`, so the same answers).
                    let (lo, hi) = (
                        grid.bin(sample(i, 0), sample(j, 0)),
                        grid.bin(sample(i, SUBSAMPLES - 1), sample(j, SUBSAMPLES - 1)),
                    );
                    grid.circles_near(lo, hi, &mut near);
                    let mut inside = 0;
                    if !near.is_empty() {
                        for sj in 0..SUBSAMPLES {
                            for si in 0..SUBSAMPLES {
                                if self.in_any(&near, sample(i, si), sample(j, sj)) {
                                    inside += 1;
                                }
                            }
                        }
                    }
                    if inside > half || (inside == half && (i + j) % 2 == 0) {
                        *m = true;
                        count += 1;
                    }
                }
                count
            })
            .sum();
        (mask, count as f64 / (nx * ny).max(1) as f64)
    }
}

struct Grid {
    nx: usize,
    ny: usize,
    bw: f64,
    bh: f64,
    r: f64,
    bins: Vec<Vec<usize>>,
}

impl Grid {
    fn new(inc: &Inclusions) -> Grid {
        let d = 2.0 * inc.radius_m;
        let nx = ((inc.width_m / d).floor() as usize).max(1);
        let ny = ((inc.thickness_m / d).floor() as usize).max(1) + 2;
        let bw = inc.width_m / nx as f64;
        let bh = (inc.thickness_m + d) / ny as f64;
        let mut g = Grid {
            nx,
            ny,
            bw,
            bh,
            r: inc.radius_m,
            bins: vec![Vec::new(); nx * ny],
        };
        for (k, &(x, y)) in inc.centres_m.iter().enumerate() {
            let (bx, by) = g.bin(x, y);
            g.bins[by * nx + bx].push(k);
        }
        g
    }

    /// The circles in the bins from one bin before `lo` to one after `hi` (x wrapping
    /// periodically), into `out`.
    fn circles_near(&self, lo: (usize, usize), hi: (usize, usize), out: &mut Vec<usize>) {
        out.clear();
        // The columns `lo.0 − 1 ..= hi.0 + 1`, as offsets from `lo.0` (`hi.0` may have
        // wrapped below `lo.0`), each at most once.
        let span = (hi.0 + self.nx - lo.0) % self.nx + 3;
        let (y0, y1) = (lo.1.saturating_sub(1), (hi.1 + 1).min(self.ny - 1));
        for by in y0..=y1 {
            for d in 0..span.min(self.nx) {
                let bx = (lo.0 + self.nx - 1 + d) % self.nx;
                out.extend_from_slice(&self.bins[by * self.nx + bx]);
            }
        }
    }

    fn bin(&self, x: f64, y: f64) -> (usize, usize) {
        let xw = x.rem_euclid(self.bw * self.nx as f64);
        let bx = ((xw / self.bw) as usize).min(self.nx - 1);
        let by = (((y + self.r).max(0.0) / self.bh) as usize).min(self.ny - 1);
        (bx, by)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn circles_do_not_overlap_across_the_periodic_edge() {
        let inc = place(5e-3, 4e-3, 1e-3, 0.23, 50e-6, 7).unwrap();
        let n = inc.centres_m.len();
        for a in 0..n {
            for b in a + 1..n {
                let (xa, ya) = inc.centres_m[a];
                let (xb, yb) = inc.centres_m[b];
                let mut dx = (xa - xb).abs();
                dx = dx.min(5e-3 - dx);
                let d = (dx * dx + (ya - yb).powi(2)).sqrt();
                assert!(d >= 1.05e-3 - 1e-12, "circles {a},{b} at {d}");
            }
        }
        // Within half a circle's share of the strip area (0.785 mm² of 20 mm²).
        assert!((inc.placed_fraction - 0.23).abs() <= 0.5 * 0.785 / 20.0 + 1e-12);
    }

    #[test]
    fn zoned_fraction_is_close_to_placed_fraction() {
        // 20 µm zones resolve a 1 mm circle's area to well under 1 %.
        let inc = place(4e-3, 4e-3, 1e-3, 0.23, 0.0, 3).unwrap();
        let (_, f) = inc.zone_mask(200, 200, 20e-6);
        assert!(
            (f - inc.placed_fraction).abs() < 0.01,
            "{f} vs {}",
            inc.placed_fraction
        );
    }

    #[test]
    fn clipped_area_of_full_and_half_circles() {
        let r = 1.0;
        let full = std::f64::consts::PI;
        assert!((clipped_area(5.0, r, 10.0) - full).abs() < 1e-12);
        assert!((clipped_area(0.0, r, 10.0) - full / 2.0).abs() < 1e-12);
    }

    #[test]
    fn zone_mask_matches_point_by_point_sampling() {
        // Every zone's samples tested against the grid search of `contains`: the mask
        // from the per-zone candidate lists must be the same, zone for zone. A narrow
        // strip (two bins across) and coarse zones stress the wrap and bin edges.
        for (w, t, d, cell, seed) in [
            (4e-3, 2e-3, 1e-3, 20e-6, 3),
            (2.2e-3, 1.5e-3, 1e-3, 55e-6, 5),
            (3e-3, 3e-3, 0.4e-3, 33e-6, 9),
        ] {
            let inc = place(w, t, d, 0.23, 0.0, seed).unwrap();
            let (nx, ny) = ((w / cell).round() as usize, (t / cell).round() as usize);
            let (mask, _) = inc.zone_mask(nx, ny, cell);
            let grid = Grid::new(&inc);
            let half = SUBSAMPLES * SUBSAMPLES / 2;
            for j in 0..ny {
                for i in 0..nx {
                    let mut inside = 0;
                    for sj in 0..SUBSAMPLES {
                        for si in 0..SUBSAMPLES {
                            let x = (i as f64 + (si as f64 + 0.5) / SUBSAMPLES as f64) * cell;
                            let y = (j as f64 + (sj as f64 + 0.5) / SUBSAMPLES as f64) * cell;
                            inside += usize::from(inc.contains(&grid, x, y));
                        }
                    }
                    let want = inside > half || (inside == half && (i + j) % 2 == 0);
                    assert_eq!(mask[j * nx + i], want, "zone ({i}, {j}) of {w} × {t}");
                }
            }
            assert!(mask.iter().any(|&m| m) && !mask.iter().all(|&m| m));
        }
    }

    #[test]
    fn same_seed_same_placement() {
        let a = place(3e-3, 3e-3, 0.5e-3, 0.2, 0.0, 11).unwrap();
        let b = place(3e-3, 3e-3, 0.5e-3, 0.2, 0.0, 11).unwrap();
        assert_eq!(a, b);
    }
}
