//! The structured staggered mesh of Wilkins' HEMP (Wilkins 1964, *Methods Comput. Phys.*
//! 3, 211): positions and velocities at nodes; density, energy, pressure, deviatoric
//! stress and artificial viscosity in zones (per unit depth, plane strain).
//!
//! Layout: `nx` zone columns across (x), zone rows along the impact direction (y, +y is
//! the flyer's direction of motion). The flyer's `nyf` rows come first (y from
//! `−flyer_thickness` to 0), then the target's `nyt` rows (y from 0 to the free surface).
//! Node rows: `nyf + 1` for the flyer and `nyt + 1` for the target — the interface is a
//! pair of coincident node rows, bonded while the interface is in compression (see
//! [`super::boundary`]). Node columns: `nx + 1`; with periodic lateral boundaries column
//! `nx` is the image of column 0 (it gathers the same forces and moves identically).
//! Zone corners are numbered counter-clockwise in (x, y): 0 = (i, top), 1 = (i+1, top),
//! 2 = (i+1, bottom), 3 = (i, bottom), where "top" is the node row of smaller y.

use super::lanes::{LANES, V};
use rayon::prelude::*;

/// A mesh node (aligned to a cache line: it is exactly one). The field order is fixed
/// (`repr(C)`): the zone kernel loads `x, y, vx, vy` as one 32-byte vector.
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(64))]
pub struct Node {
    /// Position x (m).
    pub x: f64,
    /// Position y (m).
    pub y: f64,
    /// Velocity x at the half step (m/s).
    pub vx: f64,
    /// Velocity y at the half step (m/s).
    pub vy: f64,
    /// Velocity x at the whole step (time-centred, for output and energy).
    pub vcx: f64,
    /// Velocity y at the whole step.
    pub vcy: f64,
    /// Lumped mass per unit depth (kg/m).
    pub mass: f64,
    /// `1 / mass`.
    pub inv_mass: f64,
}

/// A zone (quadrilateral element): one lane of a [`Zone4`], as the mesh's accessors
/// give and take it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Zone {
    /// Material index into the run's material table.
    pub mat: u16,
    /// Mass per unit depth (kg/m), constant.
    pub mass: f64,
    /// `1 / mass`.
    pub inv_mass: f64,
    /// Area (m²).
    pub area: f64,
    /// Density (kg/m³).
    pub rho: f64,
    /// Specific internal energy (J/kg).
    pub e: f64,
    /// Pressure (Pa).
    pub p: f64,
    /// Artificial viscosity (Pa).
    pub q: f64,
    /// Deviatoric stress xx (Pa).
    pub sxx: f64,
    /// Deviatoric stress yy (Pa).
    pub syy: f64,
    /// Deviatoric stress xy (Pa).
    pub sxy: f64,
    /// Equivalent plastic strain.
    pub eps_p: f64,
    /// `eps_p^n` of the material's hardening law, kept incrementally
    /// ([`super::material::strength::HardeningLaw::advance_pow`]).
    pub eps_pow_n: f64,
    /// Log plastic strain rate of the last plastic step relative to the strength
    /// model's reference rate, the radial return's warm start
    /// ([`super::material::strength::ReturnMap::log_rate`]).
    pub log_rate_p: f64,
    /// `exp(log_rate_p)`; 0 before the zone's first rate-dependent plastic step (no
    /// warm start).
    pub rate_ratio_p: f64,
    /// Longitudinal sound speed (m/s).
    pub c: f64,
    /// Power dissipated by the hourglass forces (W per unit depth).
    pub hg_power: f64,
    /// Corner forces x (N per unit depth), applied at the next node update.
    pub fx: [f64; 4],
    /// Corner forces y.
    pub fy: [f64; 4],
}

/// Four consecutive zones of a row, field by field (struct of arrays per four lanes),
/// as the zone kernel reads and writes them: one vector load or store per field. The
/// last block of a row holds copies of the row's last zone in its spare lanes; they get
/// the same inputs and so stay copies (see [`Zones`]). Aligned to cache lines, so the
/// threads' rows never share one.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
#[allow(missing_docs)] // the fields of [`Zone`], per lane
pub struct Zone4 {
    pub mass: V,
    pub inv_mass: V,
    pub area: V,
    pub rho: V,
    pub e: V,
    pub p: V,
    pub q: V,
    pub sxx: V,
    pub syy: V,
    pub sxy: V,
    pub eps_p: V,
    pub eps_pow_n: V,
    pub log_rate_p: V,
    pub rate_ratio_p: V,
    pub c: V,
    pub hg_power: V,
    pub fx: [V; 4],
    pub fy: [V; 4],
    pub mat: [u16; LANES],
}

impl Default for Zone4 {
    fn default() -> Self {
        Zone4::splat(&Zone::default())
    }
}

impl Zone4 {
    /// `z` in every lane.
    pub fn splat(z: &Zone) -> Zone4 {
        let mut b = Zone4 {
            mass: V::splat(0.0),
            inv_mass: V::splat(0.0),
            area: V::splat(0.0),
            rho: V::splat(0.0),
            e: V::splat(0.0),
            p: V::splat(0.0),
            q: V::splat(0.0),
            sxx: V::splat(0.0),
            syy: V::splat(0.0),
            sxy: V::splat(0.0),
            eps_p: V::splat(0.0),
            eps_pow_n: V::splat(0.0),
            log_rate_p: V::splat(0.0),
            rate_ratio_p: V::splat(0.0),
            c: V::splat(0.0),
            hg_power: V::splat(0.0),
            fx: [V::splat(0.0); 4],
            fy: [V::splat(0.0); 4],
            mat: [0; LANES],
        };
        for k in 0..LANES {
            b.set(k, z);
        }
        b
    }

    /// Lane `k`.
    pub fn get(&self, k: usize) -> Zone {
        Zone {
            mat: self.mat[k],
            mass: self.mass.0[k],
            inv_mass: self.inv_mass.0[k],
            area: self.area.0[k],
            rho: self.rho.0[k],
            e: self.e.0[k],
            p: self.p.0[k],
            q: self.q.0[k],
            sxx: self.sxx.0[k],
            syy: self.syy.0[k],
            sxy: self.sxy.0[k],
            eps_p: self.eps_p.0[k],
            eps_pow_n: self.eps_pow_n.0[k],
            log_rate_p: self.log_rate_p.0[k],
            rate_ratio_p: self.rate_ratio_p.0[k],
            c: self.c.0[k],
            hg_power: self.hg_power.0[k],
            fx: self.fx.map(|f| f.0[k]),
            fy: self.fy.map(|f| f.0[k]),
        }
    }

    /// Set lane `k` to `z`.
    pub fn set(&mut self, k: usize, z: &Zone) {
        self.mat[k] = z.mat;
        self.mass.0[k] = z.mass;
        self.inv_mass.0[k] = z.inv_mass;
        self.area.0[k] = z.area;
        self.rho.0[k] = z.rho;
        self.e.0[k] = z.e;
        self.p.0[k] = z.p;
        self.q.0[k] = z.q;
        self.sxx.0[k] = z.sxx;
        self.syy.0[k] = z.syy;
        self.sxy.0[k] = z.sxy;
        self.eps_p.0[k] = z.eps_p;
        self.eps_pow_n.0[k] = z.eps_pow_n;
        self.log_rate_p.0[k] = z.log_rate_p;
        self.rate_ratio_p.0[k] = z.rate_ratio_p;
        self.c.0[k] = z.c;
        self.hg_power.0[k] = z.hg_power;
        for a in 0..4 {
            self.fx[a].0[k] = z.fx[a];
            self.fy[a].0[k] = z.fy[a];
        }
    }
}

/// All zones, row-major in blocks of four ([`Zone4`]): row `jz` is blocks
/// `jz·nb .. (jz+1)·nb`, `nb = ⌈nx/4⌉`, zone `(jz, i)` is lane `i mod 4` of block
/// `jz·nb + i/4`. Zones are read and written through [`Zones::get`] and
/// [`Zones::set`], which keep the spare lanes of a row's last block copies of its last
/// zone.
#[derive(Debug, Clone)]
pub struct Zones {
    nx: usize,
    nb: usize,
    rows: usize,
    blocks: Vec<Zone4>,
}

impl Zones {
    /// `rows` rows of `nx` zones, all `Zone::default()`.
    pub fn new(nx: usize, rows: usize) -> Zones {
        let nb = nx.div_ceil(LANES);
        Zones {
            nx,
            nb,
            rows,
            blocks: vec![Zone4::default(); nb * rows],
        }
    }

    /// Zones per row.
    pub fn nx(&self) -> usize {
        self.nx
    }

    /// Blocks per row.
    pub fn blocks_per_row(&self) -> usize {
        self.nb
    }

    /// Number of zones.
    pub fn len(&self) -> usize {
        self.nx * self.rows
    }

    /// Whether there are no zones.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Zone `i` of row `jz`.
    #[inline]
    pub fn get(&self, jz: usize, i: usize) -> Zone {
        self.blocks[jz * self.nb + i / LANES].get(i % LANES)
    }

    /// Set zone `i` of row `jz` (and the spare lanes after the row's last zone).
    pub fn set(&mut self, jz: usize, i: usize, z: &Zone) {
        let b = &mut self.blocks[jz * self.nb + i / LANES];
        b.set(i % LANES, z);
        if i + 1 == self.nx {
            for k in i % LANES + 1..LANES {
                b.set(k, z);
            }
        }
    }

    /// Change every zone with `f(row, column, zone)`.
    pub fn update(&mut self, mut f: impl FnMut(usize, usize, &mut Zone)) {
        for jz in 0..self.rows {
            for i in 0..self.nx {
                let mut z = self.get(jz, i);
                f(jz, i, &mut z);
                self.set(jz, i, &z);
            }
        }
    }

    /// Change every zone with `f(row, column, zone)`, the rows in parallel; returns the
    /// largest value `f` returns (0 without zones; NaNs ignored, as `f64::max` does),
    /// which does not depend on the order.
    pub fn update_max(&mut self, f: impl Fn(usize, usize, &mut Zone) -> f64 + Sync + Send) -> f64 {
        use rayon::prelude::*;
        let nx = self.nx;
        self.blocks
            .par_chunks_mut(self.nb.max(1))
            .enumerate()
            .map(|(jz, row)| {
                let mut most = 0.0f64;
                for i in 0..nx {
                    let b = &mut row[i / LANES];
                    let mut z = b.get(i % LANES);
                    most = most.max(f(jz, i, &mut z));
                    // The spare lanes after the row's last zone are its copies.
                    let end = if i + 1 == nx { LANES } else { i % LANES + 1 };
                    for k in i % LANES..end {
                        b.set(k, &z);
                    }
                }
                most
            })
            .reduce(|| 0.0, f64::max)
    }

    /// Mass of zone `i` of row `jz`.
    #[inline]
    pub fn mass(&self, jz: usize, i: usize) -> f64 {
        self.blocks[jz * self.nb + i / LANES].mass.0[i % LANES]
    }

    /// The blocks, row-major.
    pub fn blocks(&self) -> &[Zone4] {
        &self.blocks
    }

    /// The blocks, row-major, mutable (the kernel keeps the spare lanes copies).
    pub fn blocks_mut(&mut self) -> &mut [Zone4] {
        &mut self.blocks
    }
}

/// Index layout of the mesh (see the module docs); `Copy` so kernels can hold it while
/// the node and zone arrays are borrowed separately.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Zone columns.
    pub nx: usize,
    /// Flyer zone rows.
    pub nyf: usize,
    /// Target zone rows.
    pub nyt: usize,
    /// Periodic lateral boundary (else symmetric).
    pub periodic: bool,
}

/// The whole mesh.
#[derive(Debug, Clone)]
pub struct Mesh {
    /// Index layout.
    pub layout: Layout,
    /// Zone size (m).
    pub cell_m: f64,
    /// Lateral period / width of the strip (m).
    pub width_m: f64,
    /// Nodes, row-major, `nx + 1` per row, `nyf + nyt + 2` rows.
    pub nodes: Vec<Node>,
    /// Zones, `nx` per row, `nyf + nyt` rows.
    pub zones: Zones,
    /// Interface node pairs currently bonded.
    pub bonded: Vec<bool>,
}

impl Layout {
    /// Nodes per row.
    #[inline]
    pub fn ncols(&self) -> usize {
        self.nx + 1
    }

    /// Number of node rows.
    #[inline]
    pub fn nrows(&self) -> usize {
        self.nyf + self.nyt + 2
    }

    /// Zone rows.
    #[inline]
    pub fn nzrows(&self) -> usize {
        self.nyf + self.nyt
    }

    /// Node row at the top (smaller y) of zone row `jz`.
    #[inline]
    pub fn top_row(&self, jz: usize) -> usize {
        if jz < self.nyf {
            jz
        } else {
            jz + 1
        }
    }

    /// Zone row whose top edge is node row `r`.
    #[inline]
    pub fn zone_below(&self, r: usize) -> Option<usize> {
        if r < self.nyf {
            Some(r)
        } else if r == self.nyf {
            None
        } else if r - 1 < self.nzrows() {
            Some(r - 1)
        } else {
            None
        }
    }

    /// Zone row whose bottom edge is node row `r`.
    #[inline]
    pub fn zone_above(&self, r: usize) -> Option<usize> {
        if r == 0 || r == self.nyf + 1 {
            None
        } else if r <= self.nyf {
            Some(r - 1)
        } else {
            Some(r - 2)
        }
    }

    /// Node row of the target's free surface.
    pub fn free_surface_row(&self) -> usize {
        self.nrows() - 1
    }

    /// Node row of the flyer's side of the interface.
    pub fn interface_flyer_row(&self) -> usize {
        self.nyf
    }

    /// Zone column to the left of node column `i` (wrapping when periodic).
    #[inline]
    pub fn left_zone(&self, i: usize) -> Option<usize> {
        if i > 0 {
            Some(i - 1)
        } else if self.periodic {
            Some(self.nx - 1)
        } else {
            None
        }
    }

    /// Zone column to the right of node column `i` (wrapping when periodic).
    #[inline]
    pub fn right_zone(&self, i: usize) -> Option<usize> {
        if i < self.nx {
            Some(i)
        } else if self.periodic {
            Some(0)
        } else {
            None
        }
    }
}

impl Mesh {
    /// Build a mesh at rest with flyer zones of material `flyer_mat`, target zones of
    /// `target_mat[k]` (row-major over the target), densities `rho0[mat]`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        nx: usize,
        nyf: usize,
        nyt: usize,
        cell_m: f64,
        periodic: bool,
        flyer_mat: u16,
        target_mat: &[u16],
        rho0: &[f64],
        flyer_velocity_mps: f64,
    ) -> Mesh {
        let width_m = nx as f64 * cell_m;
        let l = Layout {
            nx,
            nyf,
            nyt,
            periodic,
        };
        let mut m = Mesh {
            layout: l,
            cell_m,
            width_m,
            nodes: Vec::new(),
            zones: Zones::new(nx, l.nzrows()),
            bonded: vec![true; nx + 1],
        };
        let (nrows, ncols) = (l.nrows(), l.ncols());
        let flyer_t = nyf as f64 * cell_m;
        let area = cell_m * cell_m;
        m.zones.update_max(|jz, i, z| {
            let mat = if jz < nyf {
                flyer_mat
            } else {
                target_mat[(jz - nyf) * nx + i]
            };
            z.mat = mat;
            z.rho = rho0[mat as usize];
            z.area = area;
            z.mass = z.rho * area;
            z.inv_mass = 1.0 / z.mass;
            0.0
        });
        // Positions and velocities; lumped nodal masses, a quarter of each adjacent zone.
        m.nodes = vec![Node::default(); nrows * ncols];
        let zones = &m.zones;
        m.nodes
            .par_chunks_mut(ncols)
            .enumerate()
            .for_each(|(r, row)| {
                // Flyer rows 0..=nyf span y in [−flyer_t, 0]; target rows nyf+1.. [0, H].
                let y = if r <= nyf {
                    -flyer_t + r as f64 * cell_m
                } else {
                    (r - nyf - 1) as f64 * cell_m
                };
                let v = if r <= nyf { flyer_velocity_mps } else { 0.0 };
                for (i, n) in row.iter_mut().enumerate() {
                    n.x = i as f64 * cell_m;
                    n.y = y;
                    n.vy = v;
                    n.vcy = v;
                    let mut mass = 0.0;
                    for jz in [l.zone_below(r), l.zone_above(r)].into_iter().flatten() {
                        for iz in [l.left_zone(i), l.right_zone(i)].into_iter().flatten() {
                            mass += 0.25 * zones.mass(jz, iz);
                        }
                    }
                    n.mass = mass;
                    n.inv_mass = 1.0 / mass;
                }
            });
        m
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn masses_sum_to_zone_masses() {
        let (nx, nyf, nyt) = (3, 2, 4);
        let mats = vec![0u16; nx * nyt];
        let m = Mesh::new(nx, nyf, nyt, 1e-3, false, 0, &mats, &[1000.0], 1.0);
        let zm: f64 = (0..m.layout.nzrows())
            .flat_map(|jz| (0..nx).map(move |i| (jz, i)))
            .map(|(jz, i)| m.zones.get(jz, i).mass)
            .sum();
        let nm: f64 = m.nodes.iter().map(|n| n.mass).sum();
        assert!((zm - nm).abs() < 1e-12 * zm);
        // Periodic: column nx duplicates column 0, so count columns 0..nx only.
        let mp = Mesh::new(nx, nyf, nyt, 1e-3, true, 0, &mats, &[1000.0], 1.0);
        let nm: f64 = (0..mp.layout.nrows())
            .flat_map(|r| (0..nx).map(move |i| (r, i)))
            .map(|(r, i)| mp.nodes[r * (nx + 1) + i].mass)
            .sum();
        assert!((zm - nm).abs() < 1e-12 * zm);
    }

    #[test]
    fn update_max_sets_every_zone_and_the_spare_lanes() {
        // Five zones a row: the second block's lanes 1–3 are spares, copies of zone 4.
        let (nx, rows) = (5, 3);
        let mut z = Zones::new(nx, rows);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let most = pool.install(|| {
            z.update_max(|jz, i, zone| {
                zone.e = (10 * jz + i) as f64;
                zone.mass = 1.0 + i as f64;
                zone.e
            })
        });
        assert_eq!(most, 24.0);
        for jz in 0..rows {
            for i in 0..nx {
                assert_eq!(z.get(jz, i).e, (10 * jz + i) as f64);
                assert_eq!(z.mass(jz, i), 1.0 + i as f64);
            }
            let last = &z.blocks()[jz * 2 + 1];
            assert_eq!(last.e.0, [(10 * jz + 4) as f64; LANES]);
        }
    }

    #[test]
    fn row_maps_are_consistent() {
        let mats = vec![0u16; 2 * 3];
        let m = Mesh::new(2, 2, 3, 1e-3, true, 0, &mats, &[1.0], 0.0).layout;
        for jz in 0..m.nzrows() {
            let t = m.top_row(jz);
            assert_eq!(m.zone_below(t), Some(jz));
            assert_eq!(m.zone_above(t + 1), Some(jz));
        }
        assert_eq!(m.zone_below(m.free_surface_row()), None);
        assert_eq!(m.zone_above(0), None);
    }
}
