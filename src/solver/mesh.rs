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

/// A mesh node (aligned to a cache line: it is exactly one).
#[derive(Debug, Clone, Copy, Default)]
#[repr(align(64))]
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

/// A zone (quadrilateral element; aligned to cache lines, four per zone, so the
/// threads' rows never share one and timings do not depend on where the allocator put
/// the mesh).
#[derive(Debug, Clone, Copy, Default)]
#[repr(align(64))]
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
    /// Zones, row-major, `nx` per row, `nyf + nyt` rows.
    pub zones: Vec<Zone>,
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
            zones: Vec::new(),
            bonded: vec![true; nx + 1],
        };
        let (nrows, ncols) = (l.nrows(), l.ncols());
        let flyer_t = nyf as f64 * cell_m;
        m.nodes = vec![Node::default(); nrows * ncols];
        for r in 0..nrows {
            // Flyer rows 0..=nyf span y in [−flyer_t, 0]; target rows nyf+1.. span [0, H].
            let y = if r <= nyf {
                -flyer_t + r as f64 * cell_m
            } else {
                (r - nyf - 1) as f64 * cell_m
            };
            let v = if r <= nyf { flyer_velocity_mps } else { 0.0 };
            for i in 0..ncols {
                let n = &mut m.nodes[r * ncols + i];
                n.x = i as f64 * cell_m;
                n.y = y;
                n.vy = v;
                n.vcy = v;
            }
        }
        let area = cell_m * cell_m;
        m.zones = vec![Zone::default(); l.nzrows() * nx];
        for jz in 0..l.nzrows() {
            for i in 0..nx {
                let mat = if jz < nyf {
                    flyer_mat
                } else {
                    target_mat[(jz - nyf) * nx + i]
                };
                let z = &mut m.zones[jz * nx + i];
                z.mat = mat;
                z.rho = rho0[mat as usize];
                z.area = area;
                z.mass = z.rho * area;
                z.inv_mass = 1.0 / z.mass;
            }
        }
        // Lumped nodal masses: a quarter of each adjacent zone.
        for r in 0..nrows {
            for i in 0..ncols {
                let mut mass = 0.0;
                for jz in [l.zone_below(r), l.zone_above(r)].into_iter().flatten() {
                    for iz in [l.left_zone(i), l.right_zone(i)].into_iter().flatten() {
                        mass += 0.25 * m.zones[jz * nx + iz].mass;
                    }
                }
                let n = &mut m.nodes[r * ncols + i];
                n.mass = mass;
                n.inv_mass = 1.0 / mass;
            }
        }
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
        let zm: f64 = m.zones.iter().map(|z| z.mass).sum();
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
