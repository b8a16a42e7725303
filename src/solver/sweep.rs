//! One fused pass per time step: the node update (momentum) and the zone update of the
//! same step in a single sweep down the mesh, in blocks of rows that run in parallel.
//!
//! The two-pass leapfrog (all nodes, then all zones) is reordered without changing any
//! arithmetic. A *node unit* is a node row, or the interface's pair of rows (see
//! [`super::mesh`]); unit `u` lies between zone rows `u − 1` and `u`. Its update needs
//! the step-`n` forces of those two zone rows, and zone row `jz` needs units `jz` and
//! `jz + 1` advanced. So within a block of zone rows `[z0, z1)` the sweep is: for each
//! `jz`, advance unit `jz + 1`, then update zone row `jz`. The first unit of every
//! block reads the zone row above the block, so all block-start units are advanced
//! first, in a short parallel phase of their own; the interface unit is always a block
//! start, so its bonding logic (which carries state across the row) runs there. A node
//! row is read by the zone update right after it is written, while it is still in
//! cache. Blocks are small (about eight per thread) and taken one at a time, so the
//! threads finish a step together.
//!
//! Every node and zone gets exactly the inputs and operations of the two-pass update,
//! so results do not depend on the block partition or the number of threads.

use rayon::prelude::*;

use super::boundary;
use super::lanes::LANES;
use super::mesh::{Layout, Mesh, Node, Zone4};
use super::step::{self, Physics, Steps, ZoneFailure, ZoneMaterial};

/// Zone rows per block, at least, so a block's work outweighs its scheduling.
const MIN_BLOCK_ZONES: usize = 1024;

/// First node row of unit `u` and its number of rows.
#[inline]
fn unit_rows(l: &Layout, u: usize) -> (usize, usize) {
    if u < l.nyf {
        (u, 1)
    } else if u == l.nyf {
        (u, 2)
    } else {
        (u + 1, 1)
    }
}

/// Block starts (zone rows, ascending, beginning with 0 and including the interface
/// unit `nyf`), for about `8 × threads` blocks of at least 1024 zones.
pub fn block_starts(l: &Layout, threads: usize) -> Vec<usize> {
    let nz = l.nzrows();
    let per = (nz / (8 * threads.max(1)))
        .max(MIN_BLOCK_ZONES.div_ceil(l.nx.max(1)))
        .max(1);
    let mut starts: Vec<usize> = (0..nz).step_by(per).collect();
    starts.push(l.nyf);
    starts.sort_unstable();
    starts.dedup();
    starts
}

/// A block-start unit's rows during the first phase of a sweep.
struct StartUnit<'a> {
    /// Its node rows (two for the interface).
    rows: &'a mut [Node],
    /// First node row.
    row: usize,
    /// The interface's bonding state (the interface unit only).
    bonded: Option<&'a mut Vec<bool>>,
}

/// A block's share of the mesh during a sweep.
struct Block<'a> {
    /// Zone rows `[z0, z1)`.
    z0: usize,
    z1: usize,
    /// Whether the block ends at the last zone row (then it owns the free-surface unit).
    last: bool,
    /// Node rows of unit `z0` (already advanced).
    top: &'a [Node],
    /// First node row of `top`.
    top_row: usize,
    /// Node rows of units `z0 + 1 ..` up to unit `z1` excluded (included when `last`).
    mid: &'a mut [Node],
    /// First node row of `mid`.
    mid_row: usize,
    /// Node rows of unit `z1` (already advanced), unless `last`.
    bottom: &'a [Node],
    /// First node row of `bottom`.
    bottom_row: usize,
    /// Zone rows `[z0, z1)` (blocks of four).
    zones: &'a mut [Zone4],
}

impl Block<'_> {
    /// Advance the block's own units and update its zone rows (or only the units).
    fn sweep(
        &mut self,
        l: &Layout,
        s: Steps,
        zones_too: bool,
        mats: &[ZoneMaterial],
        ph: &Physics,
    ) -> Result<f64, (usize, usize, ZoneFailure)> {
        let (nb, ncols) = (l.nx.div_ceil(LANES), l.ncols());
        let Block {
            z0,
            z1,
            last,
            top,
            top_row,
            mid,
            mid_row,
            bottom,
            bottom_row,
            zones,
        } = self;
        let (z0, z1, last) = (*z0, *z1, *last);
        let mut rmax = 0.0f64;
        for jz in z0..z1 {
            let u = jz + 1;
            if u < z1 || last {
                let (r, _) = unit_rows(l, u);
                let k = r - *mid_row;
                step::node_row(l, zones, z0, r, &mut mid[k * ncols..(k + 1) * ncols], s);
            }
            if zones_too {
                let row = |r: usize| -> &[Node] {
                    let (piece, r0): (&[Node], usize) = if !last && r >= *bottom_row {
                        (bottom, *bottom_row)
                    } else if r >= *mid_row {
                        (mid, *mid_row)
                    } else {
                        (top, *top_row)
                    };
                    &piece[(r - r0) * ncols..(r - r0 + 1) * ncols]
                };
                let tr = l.top_row(jz);
                let k = (jz - z0) * nb;
                let rate = step::update_row(
                    &mut zones[k..k + nb],
                    row(tr),
                    row(tr + 1),
                    s.next,
                    mats,
                    ph,
                )
                .map_err(|(i, f)| (i, jz, f))?;
                rmax = rmax.max(rate);
            }
        }
        Ok(rmax)
    }
}

/// One step: advance every node unit with the step-`n` forces and, if `zones_too`,
/// update every zone over `s.next`. Returns the kinetic energy dissipated at the
/// interface and the largest zone signal rate (0 without zones), or the column, zone
/// row and reason of a failing zone.
pub fn sweep(
    mesh: &mut Mesh,
    starts: &[usize],
    s: Steps,
    zones_too: bool,
    mats: &[ZoneMaterial],
    ph: &Physics,
) -> Result<(f64, f64), (usize, usize, ZoneFailure)> {
    let l = mesh.layout;
    let (nb, ncols, nz) = (l.nx.div_ceil(LANES), l.ncols(), l.nzrows());
    let Mesh {
        nodes,
        zones,
        bonded,
        ..
    } = mesh;

    // Split the nodes into the block-start units and the blocks' own rows.
    let mut starts_units: Vec<StartUnit> = Vec::with_capacity(starts.len());
    let mut mids: Vec<(&mut [Node], usize)> = Vec::with_capacity(starts.len());
    let mut nodes_rest: &mut [Node] = nodes;
    let mut bonded = Some(bonded);
    for (b, &z0) in starts.iter().enumerate() {
        let (r0, n0) = unit_rows(&l, z0);
        let (top, rest) = std::mem::take(&mut nodes_rest).split_at_mut(n0 * ncols);
        starts_units.push(StartUnit {
            rows: top,
            row: r0,
            bonded: if n0 == 2 { bonded.take() } else { None },
        });
        let mid_row = r0 + n0;
        let mid_end = match starts.get(b + 1) {
            Some(&z1) => unit_rows(&l, z1).0,
            None => l.nrows(),
        };
        let (mid, rest) = rest.split_at_mut((mid_end - mid_row) * ncols);
        mids.push((mid, mid_row));
        nodes_rest = rest;
    }

    // Block-start units first (they read the zone row above their block), in
    // parallel: each writes only its own rows, the interface unit its bonding state.
    let all_zones: &[Zone4] = zones.blocks();
    let lost: f64 = starts_units
        .par_iter_mut()
        .with_max_len(1)
        .map(|u| match u.bonded.as_mut() {
            Some(bonded) => {
                let (flyer, target) = u.rows.split_at_mut(ncols);
                boundary::interface_rows(&l, all_zones, flyer, target, bonded, s)
            }
            None => {
                step::node_row(&l, all_zones, 0, u.row, u.rows, s);
                0.0
            }
        })
        .sum();

    // The blocks: own rows mutable, the start units on either side shared.
    let tops: Vec<(&[Node], usize)> = starts_units.iter().map(|u| (&*u.rows, u.row)).collect();
    let mut blocks = Vec::with_capacity(starts.len());
    let mut zones_rest: &mut [Zone4] = zones.blocks_mut();
    for (b, ((mid, mid_row), &z0)) in mids.into_iter().zip(starts).enumerate() {
        let z1 = starts.get(b + 1).copied().unwrap_or(nz);
        let (zb, rest) = std::mem::take(&mut zones_rest).split_at_mut((z1 - z0) * nb);
        zones_rest = rest;
        let (bottom, bottom_row) = tops.get(b + 1).copied().unwrap_or((&[], usize::MAX));
        blocks.push(Block {
            z0,
            z1,
            last: b + 1 == starts.len(),
            top: tops[b].0,
            top_row: tops[b].1,
            mid,
            mid_row,
            bottom,
            bottom_row,
            zones: zb,
        });
    }

    let rate = blocks
        .par_iter_mut()
        .with_max_len(1)
        .map(|blk| blk.sweep(&l, s, zones_too, mats, ph))
        .try_reduce(|| 0.0, |a, b| Ok(a.max(b)))?;
    Ok((lost, rate))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::solver::material::builtin;

    /// Al on PMMA with a column of SLG zones, 40 steps, swept with the given blocks.
    fn run(starts: &[usize]) -> Mesh {
        let (nx, nyf, nyt, cell) = (9, 5, 12, 1e-4);
        let mats: Vec<_> = ["Al", "PMMA", "SLG"]
            .iter()
            .map(|n| builtin(n).unwrap())
            .collect();
        let zm: Vec<ZoneMaterial> = mats
            .iter()
            .map(|m| ZoneMaterial::new(m.eos, m.shear_modulus_pa, m.strength, -m.spall_pa))
            .collect();
        let rho0: Vec<f64> = mats.iter().map(|m| m.eos.rho0_kgpm3).collect();
        let target: Vec<u16> = (0..nx * nyt)
            .map(|k| if k % nx == 4 || k % 7 == 0 { 2 } else { 1 })
            .collect();
        let mut mesh = Mesh::new(nx, nyf, nyt, cell, true, 0, &target, &rho0, 800.0);
        let ph = Physics {
            cq: 1.5,
            cl: 0.1,
            hourglass: 0.1,
            cfl: 0.5,
        };
        let mut rate = 0.0f64;
        mesh.zones.update(|_, _, z| {
            rate = rate.max(step::init_zone(z, &zm[z.mat as usize], &ph, cell));
        });
        let mut s = Steps {
            prev: 0.0,
            next: 0.0,
        };
        for _ in 0..40 {
            s.next = ph.cfl / rate;
            rate = sweep(&mut mesh, starts, s, true, &zm, &ph).unwrap().1;
            s.prev = s.next;
        }
        mesh
    }

    #[test]
    fn results_do_not_depend_on_the_blocks() {
        let l = Layout {
            nx: 9,
            nyf: 5,
            nyt: 12,
            periodic: true,
        };
        let coarse = run(&[0, 5]);
        let every_row: Vec<usize> = (0..l.nzrows()).collect();
        let fine = run(&every_row);
        let mixed = run(&block_starts(&l, 3));
        for other in [&fine, &mixed] {
            for (a, b) in coarse.nodes.iter().zip(&other.nodes) {
                assert_eq!((a.x, a.y, a.vx, a.vy), (b.x, b.y, b.vx, b.vy));
            }
            for jz in 0..l.nzrows() {
                for i in 0..l.nx {
                    let (a, b) = (coarse.zones.get(jz, i), other.zones.get(jz, i));
                    assert_eq!((a.e, a.p, a.sxx, a.sxy), (b.e, b.p, b.sxx, b.sxy));
                }
            }
        }
        // The shock has entered the target: the test compares moving material.
        let moving = coarse
            .nodes
            .iter()
            .filter(|n| n.vy > 1.0 && n.y > 0.0)
            .count();
        assert!(moving > 9, "{moving}");
    }
}
