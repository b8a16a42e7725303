//! One fused pass per time step: the node update (momentum) and the zone update of the
//! same step in a single sweep down the mesh, in blocks of rows that run in parallel.
//!
//! The two-pass leapfrog (all nodes, then all zones) is reordered without changing any
//! arithmetic. A *node unit* is a node row, or the interface's pair of rows (see
//! [`super::mesh`]); unit `u` lies between zone rows `u − 1` and `u`. Its update needs
//! the step-`n` forces of those two zone rows, and zone row `jz` needs units `jz` and
//! `jz + 1` advanced. So within a block of zone rows `[z0, z1)` the sweep is: for each
//! `jz`, advance unit `jz + 1`, then update zone row `jz`. A node row is read by the
//! zone update right after it is written, while it is still in cache.
//!
//! The unit at a block's start is shared with the block above, which needs it for its
//! last zone row: whichever of the two blocks comes to it first claims it (an atomic
//! flag) and advances it, and the other waits until it is done. Either way it is
//! advanced from step-`n` forces, because neither zone row beside it is updated before
//! it is done. The interface unit is always a block start, so its bonding logic (which
//! carries state across the row) runs in one piece. Blocks are small (about eight per
//! thread) and claimed one at a time by the run's [`Team`] of threads, so the threads
//! finish a step together; between steps the helpers wait by spinning, not sleeping.
//!
//! Every node and zone gets exactly the inputs and operations of the two-pass update,
//! so results do not depend on the block partition or the number of threads.

use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, AtomicUsize, Ordering};

use super::boundary;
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

/// The zone blocks of a sweep, shared by the threads. Each zone row is written by its
/// own block only, through [`ZoneRows::row_mut`], after every unit that reads it (the
/// units beside it) is advanced; the units read their two zone rows through
/// [`ZoneRows::unit`] before that.
struct ZoneRows {
    base: *mut Zone4,
    /// Blocks per row and zone rows.
    nb: usize,
    nz: usize,
}

// SAFETY: the pointer is to the mesh's zone blocks, borrowed mutably for the sweep;
// the access rule above keeps the threads' reads and writes apart.
unsafe impl Sync for ZoneRows {}

impl ZoneRows {
    /// The zone rows beside unit `u` (`u − 1` and `u`, those that exist) and the first
    /// one's index.
    ///
    /// # Safety
    /// Neither row may be being written (see the type's access rule).
    unsafe fn unit(&self, u: usize) -> (&[Zone4], usize) {
        let lo = u.saturating_sub(1);
        let hi = (u + 1).min(self.nz);
        // SAFETY: rows `lo .. hi` lie in the blocks; nothing writes them meanwhile
        // (the caller's contract).
        let rows =
            unsafe { std::slice::from_raw_parts(self.base.add(lo * self.nb), (hi - lo) * self.nb) };
        (rows, lo)
    }

    /// Zone row `jz`, to update.
    ///
    /// # Safety
    /// Only `jz`'s block may call this, after the units `jz` and `jz + 1` are advanced.
    #[allow(clippy::mut_from_ref)]
    unsafe fn row_mut(&self, jz: usize) -> &mut [Zone4] {
        // SAFETY: the row lies in the blocks, and nothing else touches it until the
        // sweep ends (the caller's contract).
        unsafe { std::slice::from_raw_parts_mut(self.base.add(jz * self.nb), self.nb) }
    }
}

/// Claim states of a shared unit.
const FREE: u8 = 0;
const BUSY: u8 = 1;
const DONE: u8 = 2;

/// The unit at a block's start, advanced by whichever of the two blocks beside it
/// comes first (see the module docs).
struct SharedUnit {
    /// The unit.
    u: usize,
    /// Its node rows (two for the interface).
    nodes: *mut Node,
    len: usize,
    /// The interface's bonding state (the interface unit only).
    bonded: Option<(*mut bool, usize)>,
    /// `FREE`, `BUSY` (claimed, being advanced) or `DONE`.
    state: AtomicU8,
    /// Kinetic energy dissipated at the interface (written by the claimer).
    lost: UnsafeCell<f64>,
}

// SAFETY: the rows and the bonding state are touched only by the thread that claimed
// the unit until it is `DONE` (release), and only read after (acquire).
unsafe impl Sync for SharedUnit {}

impl SharedUnit {
    /// Advance the unit unless the other block has (waiting while it does); its rows.
    fn ensure(&self, l: &Layout, zones: &ZoneRows, s: Steps) -> &[Node] {
        if self
            .state
            .compare_exchange(FREE, BUSY, Ordering::Acquire, Ordering::Acquire)
            .is_ok()
        {
            // SAFETY: the claim gives this thread the only access to the rows and the
            // bonding state until `DONE`; the zone rows beside the unit are not
            // written before it is `DONE` (both blocks wait for it).
            let lost = unsafe {
                let rows = std::slice::from_raw_parts_mut(self.nodes, self.len);
                let (zr, zrow0) = zones.unit(self.u);
                match self.bonded {
                    Some((b, n)) => {
                        let (flyer, target) = rows.split_at_mut(l.ncols());
                        let bonded = std::slice::from_raw_parts_mut(b, n);
                        boundary::interface_rows(l, zr, zrow0, flyer, target, bonded, s)
                    }
                    None => {
                        step::node_row(l, zr, zrow0, unit_rows(l, self.u).0, rows, s);
                        0.0
                    }
                }
            };
            // SAFETY: only the claimer writes it, before `DONE`.
            unsafe { *self.lost.get() = lost };
            self.state.store(DONE, Ordering::Release);
        } else {
            wait_until(|| self.state.load(Ordering::Acquire) == DONE);
        }
        // SAFETY: `DONE`: nothing writes the rows for the rest of the sweep.
        unsafe { std::slice::from_raw_parts(self.nodes, self.len) }
    }
}

/// A block's share of the mesh during a sweep.
struct Block<'a> {
    /// Zone rows `[z0, z1)`.
    z0: usize,
    z1: usize,
    /// Node rows of units `z0 + 1 ..` up to unit `z1` excluded (included when the
    /// block ends at the last zone row and so owns the free-surface unit).
    mid: &'a mut [Node],
    /// First node row of `mid`.
    mid_row: usize,
}

impl Block<'_> {
    /// Advance the block's units and update its zone rows (or only the units); `top`
    /// is unit `z0`, `bottom` unit `z1` (none after the last block).
    #[allow(clippy::too_many_arguments)]
    fn sweep(
        &mut self,
        l: &Layout,
        zr: &ZoneRows,
        top: &SharedUnit,
        bottom: Option<&SharedUnit>,
        s: Steps,
        zones_too: bool,
        mats: &[ZoneMaterial],
        ph: &Physics,
    ) -> Result<f64, (usize, usize, ZoneFailure)> {
        let ncols = l.ncols();
        let (z0, z1, mid_row) = (self.z0, self.z1, self.mid_row);
        let top_rows = top.ensure(l, zr, s);
        let top_row = unit_rows(l, z0).0;
        let mut bottom_rows: Option<(&[Node], usize)> = None;
        let mut rmax = 0.0f64;
        for jz in z0..z1 {
            let u = jz + 1;
            match bottom {
                Some(b) if u == z1 => bottom_rows = Some((b.ensure(l, zr, s), unit_rows(l, u).0)),
                _ => {
                    let (r, _) = unit_rows(l, u);
                    let k = r - mid_row;
                    // SAFETY: zone rows `jz` and `jz + 1` are this block's and not
                    // updated yet; only their own units read them (not concurrently
                    // with a write).
                    let (zs, zrow0) = unsafe { zr.unit(u) };
                    step::node_row(
                        l,
                        zs,
                        zrow0,
                        r,
                        &mut self.mid[k * ncols..(k + 1) * ncols],
                        s,
                    );
                }
            }
            if zones_too {
                let mid: &[Node] = self.mid;
                let row = |r: usize| -> &[Node] {
                    let (piece, r0): (&[Node], usize) = match bottom_rows {
                        Some((b, r0)) if r >= r0 => (b, r0),
                        _ if r >= mid_row => (mid, mid_row),
                        _ => (top_rows, top_row),
                    };
                    &piece[(r - r0) * ncols..(r - r0 + 1) * ncols]
                };
                let tr = l.top_row(jz);
                // SAFETY: zone row `jz` is this block's, and units `jz` and `jz + 1`
                // (the only others to read it) are advanced.
                let zones = unsafe { zr.row_mut(jz) };
                let rate = step::update_row(zones, row(tr), row(tr + 1), s.next, mats, ph)
                    .map_err(|(i, f)| (i, jz, f))?;
                rmax = rmax.max(rate);
            }
        }
        Ok(rmax)
    }
}

/// One step's blocks, shared with the team while the step runs.
struct StepWork<'a> {
    /// Each touched only by the thread that claimed it.
    blocks: Vec<UnsafeCell<Block<'a>>>,
    /// Each written only by the thread that claimed its block.
    results: Vec<UnsafeCell<BlockResult>>,
    shared: Vec<SharedUnit>,
    l: Layout,
    zr: ZoneRows,
    s: Steps,
    zones_too: bool,
    mats: &'a [ZoneMaterial],
    ph: &'a Physics,
}

type BlockResult = Result<f64, (usize, usize, ZoneFailure)>;

// SAFETY: a block and its result are touched by the one thread that claimed the block
// (the claim is an atomic increment), the shared units and zone rows by their own
// rules.
unsafe impl Sync for StepWork<'_> {}

impl StepWork<'_> {
    /// Sweep block `b`.
    ///
    /// # Safety
    /// Only the thread that claimed `b`, once.
    unsafe fn sweep(&self, b: usize) {
        // SAFETY: the caller's claim makes this the only access to block `b` and its
        // result.
        let (blk, out) = unsafe { (&mut *self.blocks[b].get(), &mut *self.results[b].get()) };
        *out = blk.sweep(
            &self.l,
            &self.zr,
            &self.shared[b],
            self.shared.get(b + 1),
            self.s,
            self.zones_too,
            self.mats,
            self.ph,
        );
    }
}

/// The threads that sweep the steps of a run: the caller and `threads − 1` helpers,
/// which stay in `Team::help` for the whole run and wait for each step by spinning.
///
/// A step's blocks are claimed one at a time from one atomic word (the step's number,
/// its block count and the next block), so a helper late for a step can claim nothing
/// of it, and finished when every block is done. rayon's fork–join had cost ~50 µs a
/// step on a virtual machine: the caller, out of work before the last block ended, slept,
/// and waking it took that long. Which thread sweeps which block changes no result.
pub struct Team {
    /// `step << 32 | blocks << 16 | next`.
    claim: AtomicU64,
    /// Items finished in the current job.
    done: AtomicUsize,
    /// The current job, called with each claimed item: written before the job is
    /// posted, read after a claim (and so valid: the job waits for all its items).
    job: UnsafeCell<Option<&'static (dyn Fn(usize) + Sync)>>,
    /// The run is over: helpers return.
    stop: AtomicBool,
}

// SAFETY: `job` is written by the posting thread only while no item of any job is
// unfinished, and read only by a thread holding a claim of the posted job (the claim's
// acquire pairs with the posting's release); the rest is atomic.
unsafe impl Sync for Team {}

/// Spin this many times before yielding the processor in a wait.
const SPINS: u32 = 1 << 14;

/// Wait until `ready()`, spinning first.
#[inline]
fn wait_until(mut ready: impl FnMut() -> bool) {
    let mut spins = 0u32;
    while !ready() {
        if spins < SPINS {
            std::hint::spin_loop();
            spins += 1;
        } else {
            std::thread::yield_now();
        }
    }
}

impl Team {
    /// A team with no step posted.
    fn new() -> Team {
        Team {
            claim: AtomicU64::new(0),
            done: AtomicUsize::new(0),
            job: UnsafeCell::new(None),
            stop: AtomicBool::new(false),
        }
    }

    /// Claim and sweep blocks of the step in `word` until none is left.
    fn take(&self, mut word: u64) {
        loop {
            let (n, next) = ((word >> 16) & 0xffff, word & 0xffff);
            if next >= n {
                return;
            }
            match self.claim.compare_exchange_weak(
                word,
                word + 1,
                Ordering::Acquire,
                Ordering::Acquire,
            ) {
                Ok(_) => {
                    // Counted done even if the item panics (the panic then reaches the
                    // caller through the scope, and nobody waits forever).
                    let _done = Done(&self.done);
                    // SAFETY: this thread holds a claim of the posted job (see `job`).
                    if let Some(job) = unsafe { *self.job.get() } {
                        job(next as usize);
                    }
                    word += 1;
                }
                Err(now) => {
                    if now >> 32 != word >> 32 {
                        return;
                    }
                    word = now;
                }
            }
        }
    }

    /// A helper's life: take part in every step until the run is over.
    fn help(&self) {
        let mut seen = self.claim.load(Ordering::Acquire) >> 32;
        loop {
            let mut word = 0;
            wait_until(|| {
                word = self.claim.load(Ordering::Acquire);
                word >> 32 != seen || self.stop.load(Ordering::Acquire)
            });
            if self.stop.load(Ordering::Acquire) {
                return;
            }
            seen = word >> 32;
            self.take(word);
        }
    }

    /// `f(i)` for every `i < n`, each once, by the team (the caller and the helpers);
    /// returns when all are done. Only the team's caller may post jobs.
    pub fn for_each(&self, n: usize, f: &(dyn Fn(usize) + Sync)) {
        assert!(n < 1 << 16, "too many items for a team job");
        let step = (self.claim.load(Ordering::Relaxed) >> 32) + 1;
        self.done.store(0, Ordering::Relaxed);
        // SAFETY: no item of an earlier job is unfinished (each job waits for all of
        // its items), so nobody reads `job` now. The lifetime is this call's: every
        // claim of the job is finished before it returns, also when unwinding.
        unsafe {
            *self.job.get() = Some(std::mem::transmute::<
                &(dyn Fn(usize) + Sync),
                &'static (dyn Fn(usize) + Sync),
            >(f));
        }
        let word = (step << 32) | ((n as u64) << 16);
        self.claim.store(word, Ordering::Release);
        let _all_done = AllDone(&self.done, n);
        self.take(word);
    }

    /// `f(i)` for every `i < n` by the team, in order of `i`.
    pub fn map<T: Send + Sync>(&self, n: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
        let slots: Vec<std::sync::OnceLock<T>> =
            (0..n).map(|_| std::sync::OnceLock::new()).collect();
        self.for_each(n, &|i| {
            let _ = slots[i].set(f(i));
        });
        slots
            .into_iter()
            .map(|s| match s.into_inner() {
                Some(v) => v,
                None => unreachable!("every item of a team job is done"),
            })
            .collect()
    }
}

/// Counts a claimed block done when dropped.
struct Done<'a>(&'a AtomicUsize);

impl Drop for Done<'_> {
    fn drop(&mut self) {
        self.0.fetch_add(1, Ordering::Release);
    }
}

/// Waits, when dropped, until `n` blocks are done.
struct AllDone<'a>(&'a AtomicUsize, usize);

impl Drop for AllDone<'_> {
    fn drop(&mut self) {
        wait_until(|| self.0.load(Ordering::Acquire) == self.1);
    }
}

/// Run `f` with a team of `threads` threads (helpers from the current rayon pool);
/// the helpers return when `f` does (or unwinds).
pub fn with_team<R: Send>(threads: usize, f: impl FnOnce(&Team) -> R + Send) -> R {
    let team = Team::new();
    struct Stop<'a>(&'a Team);
    impl Drop for Stop<'_> {
        fn drop(&mut self) {
            self.0.stop.store(true, Ordering::Release);
        }
    }
    rayon::scope(|sc| {
        for _ in 1..threads.max(1) {
            sc.spawn(|_| team.help());
        }
        let _stop = Stop(&team);
        f(&team)
    })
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
    team: &Team,
) -> Result<(f64, f64), (usize, usize, ZoneFailure)> {
    let l = mesh.layout;
    let (ncols, nz) = (l.ncols(), l.nzrows());
    let Mesh {
        nodes,
        zones,
        bonded,
        ..
    } = mesh;
    let zr = ZoneRows {
        nb: zones.blocks_per_row(),
        nz,
        base: zones.blocks_mut().as_mut_ptr(),
    };

    // Split the nodes into the block-start units (shared) and the blocks' own rows.
    let mut shared: Vec<SharedUnit> = Vec::with_capacity(starts.len());
    let mut blocks: Vec<Block> = Vec::with_capacity(starts.len());
    let mut nodes_rest: &mut [Node] = nodes;
    let mut bonded = Some(bonded.as_mut_slice());
    for (b, &z0) in starts.iter().enumerate() {
        let (r0, n0) = unit_rows(&l, z0);
        let (top, rest) = std::mem::take(&mut nodes_rest).split_at_mut(n0 * ncols);
        shared.push(SharedUnit {
            u: z0,
            len: top.len(),
            nodes: top.as_mut_ptr(),
            bonded: if n0 == 2 {
                bonded.take().map(|v| (v.as_mut_ptr(), v.len()))
            } else {
                None
            },
            state: AtomicU8::new(FREE),
            lost: UnsafeCell::new(0.0),
        });
        let mid_row = r0 + n0;
        let mid_end = match starts.get(b + 1) {
            Some(&z1) => unit_rows(&l, z1).0,
            None => l.nrows(),
        };
        let (mid, rest) = rest.split_at_mut((mid_end - mid_row) * ncols);
        blocks.push(Block {
            z0,
            z1: starts.get(b + 1).copied().unwrap_or(nz),
            mid,
            mid_row,
        });
        nodes_rest = rest;
    }

    let work = StepWork {
        blocks: blocks.into_iter().map(UnsafeCell::new).collect(),
        results: (0..starts.len())
            .map(|_| UnsafeCell::new(Ok(0.0)))
            .collect(),
        shared,
        l,
        zr,
        s,
        zones_too,
        mats,
        ph,
    };
    // SAFETY: the team calls each block index once.
    team.for_each(work.blocks.len(), &|b| unsafe { work.sweep(b) });
    // The first failing block (in mesh order), else the largest rate.
    let mut rate = 0.0f64;
    for r in work.results {
        rate = rate.max(r.into_inner()?);
    }
    // Every unit is `DONE` (each block advanced or waited for its own start).
    let lost = work.shared.into_iter().map(|u| u.lost.into_inner()).sum();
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
        // A team of the pool's threads (one outside a pool of two).
        with_team(rayon::current_num_threads(), |team| {
            for _ in 0..40 {
                s.next = ph.cfl / rate;
                rate = sweep(&mut mesh, starts, s, true, &zm, &ph, team).unwrap().1;
                s.prev = s.next;
            }
        });
        mesh
    }

    #[test]
    fn a_team_does_each_item_of_each_job_once() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let counts: Vec<AtomicUsize> = (0..600).map(|_| AtomicUsize::new(0)).collect();
        pool.install(|| {
            with_team(2, |team| {
                // Many short jobs of every size (0 and 1 among them), back to back.
                for job in 0..400usize {
                    let n = job % 600;
                    let v = team.map(n, |i| i * i + job);
                    assert_eq!(v, (0..n).map(|i| i * i + job).collect::<Vec<_>>());
                    team.for_each(n, &|i| {
                        counts[i].fetch_add(1, Ordering::Relaxed);
                    });
                }
            })
        });
        // Item i is in the jobs whose size exceeds it: those with job % 600 > i.
        for (i, c) in counts.iter().enumerate() {
            assert_eq!(
                c.load(Ordering::Relaxed),
                400usize.saturating_sub(i + 1),
                "{i}"
            );
        }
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
        // One-row blocks on two threads: the shared units are claimed from both sides.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let contended = pool.install(|| run(&every_row));
        for other in [&fine, &mixed, &contended] {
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
