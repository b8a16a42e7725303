//! The 2-D explicit Lagrangian shock solver (plane strain): plate impact of a flyer on a
//! target that may hold circular inclusions, in the Wilkins/HEMP staggered-grid tradition
//! (Wilkins 1964, *Calculation of elastic-plastic flow*, Methods Comput. Phys. 3, 211).
//!
//! - [`scene`]: the scene file (TOML).
//! - [`material`]: Mie-Grüneisen EOS, strength models, the built-in library.
//! - [`microstructure`]: random sequential addition of circles, zone assignment.
//! - [`mesh`]: the staggered structured mesh.
//! - [`step`]: the zone and node updates.
//! - [`lanes`]: the four-lane `f64` bundle the zone kernel computes with.
//! - [`sweep`]: one fused node + zone pass per step, in parallel row blocks.
//! - [`boundary`]: flyer–target interface, free and lateral boundaries.
//! - [`output`]: the results written by `shockdic simulate`.
//! - [`bench`]: the grind-time benchmark of `shockdic bench`.
//!
//! A homogeneous target (no inclusions) runs on a one-zone-wide periodic column — the
//! same 2-D kernel, exact for planar impact and a few hundred times cheaper — unless
//! `solver.force_2d` asks for the full strip. Coordinates: x across the strip, y along
//! the impact (the flyer moves in +y; the target spans `0 ≤ y ≤ thickness` and its rear
//! face at `y = thickness` is the free surface, whose normal velocity is `+v_y`).
//! t = 0 is flyer–target contact. Every run is independent of the thread count: each
//! node gathers its force from the zones in a fixed order and each zone's arithmetic does
//! not depend on its neighbours in the kernel's lanes or on the row blocks, so results
//! are bitwise equal.

pub mod bench;
pub mod boundary;
pub mod lanes;
pub mod material;
pub mod mesh;
pub mod microstructure;
pub mod output;
pub mod scene;
pub mod step;
pub mod sweep;

use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::Serialize;

use crate::{Error, Result};
use lanes::LANES;
use material::{Material, StrengthModel};
use mesh::Mesh;
use scene::LateralBoundary;
pub use scene::Scene;
use step::{Physics, Steps, ZoneMaterial};

/// Run-time options that are not part of the scene.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Show an indicatif progress bar.
    pub show_progress: bool,
    /// Override `solver.threads`.
    pub threads: Option<usize>,
}

/// Columns of the free-surface record, per node and output time.
pub const FREE_SURFACE_FIELDS: [&str; 4] = [
    "v_normal_mps",
    "v_transverse_mps",
    "u_normal_m",
    "u_transverse_m",
];

/// Fields of a zone snapshot, per zone.
pub const SNAPSHOT_FIELDS: [&str; 13] = [
    "x_m",
    "y_m",
    "vx_mps",
    "vy_mps",
    "pressure_pa",
    "q_pa",
    "sxx_pa",
    "syy_pa",
    "sxy_pa",
    "stress_yy_pa",
    "density_kgpm3",
    "plastic_strain",
    "material",
];

/// A field snapshot of every zone at one time.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// Time (s).
    pub time_s: f64,
    /// Zone rows (flyer first, then target).
    pub rows: usize,
    /// Zone columns.
    pub cols: usize,
    /// `rows × cols × SNAPSHOT_FIELDS.len()` values, row-major.
    pub data: Vec<f64>,
}

/// Energy balance of a run (per unit depth, J/m).
#[derive(Debug, Clone, Serialize, Default)]
pub struct EnergyBalance {
    /// Kinetic energy at t = 0 (the flyer's).
    pub initial_j_per_m: f64,
    /// Kinetic energy at the end.
    pub kinetic_j_per_m: f64,
    /// Internal energy at the end.
    pub internal_j_per_m: f64,
    /// Kinetic energy lost in interface node collisions (impact and re-contact).
    pub contact_dissipation_j_per_m: f64,
    /// `(kinetic + internal + contact − initial) / initial` at the end.
    pub drift_relative: f64,
    /// Largest |drift| over the output times.
    pub max_abs_drift_relative: f64,
    /// y-momentum at t = 0 (kg/s per m).
    pub initial_momentum: f64,
    /// y-momentum at the end.
    pub final_momentum: f64,
}

/// Summary of a run, written to `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    /// Wall-clock run time (s).
    pub run_time_s: f64,
    /// Time steps taken.
    pub steps: usize,
    /// `"column"` (1-zone-wide) or `"2d"`.
    pub mode: String,
    /// Zone columns.
    pub nx: usize,
    /// Flyer zone rows.
    pub flyer_rows: usize,
    /// Target zone rows.
    pub target_rows: usize,
    /// Zone size (m).
    pub cell_m: f64,
    /// Simulated end time (s).
    pub end_time_s: f64,
    /// Worker threads.
    pub threads: usize,
    /// Grind time: wall time per zone per step (ns), including output.
    pub grind_ns_per_zone_step: f64,
    /// Number of inclusions placed.
    pub inclusions: usize,
    /// Circle area fraction placed by RSA.
    pub placed_volume_fraction: f64,
    /// Fraction of target zones assigned to the inclusion material.
    pub achieved_volume_fraction: f64,
    /// Energy and momentum balance.
    pub energy: EnergyBalance,
    /// Non-fatal notes (rounded thicknesses, ...).
    pub warnings: Vec<String>,
    /// Time the run reached (s); below `end_time_s` when it failed.
    pub reached_time_s: f64,
    /// Why the run stopped early (`null` when it completed).
    pub error: Option<String>,
}

/// Everything a run produces.
#[derive(Debug, Clone)]
pub struct SimulationResult {
    /// Output times (s).
    pub times_s: Vec<f64>,
    /// Free-surface node count.
    pub surface_nodes: usize,
    /// Initial x of each free-surface node (m).
    pub surface_x0_m: Vec<f64>,
    /// `times × nodes × FREE_SURFACE_FIELDS.len()`, row-major.
    pub free_surface: Vec<f64>,
    /// Mean normal free-surface velocity at each output time (m/s).
    pub ufs_mps: Vec<f64>,
    /// Field snapshots.
    pub snapshots: Vec<Snapshot>,
    /// Inclusion centres (m, target frame).
    pub inclusion_centres_m: Vec<(f64, f64)>,
    /// Inclusion radius (m; 0 without inclusions).
    pub inclusion_radius_m: f64,
    /// Names of the material indices used in snapshots.
    pub materials: Vec<String>,
    /// Summary.
    pub summary: RunSummary,
}

fn zone_material(m: &Material, strength: bool) -> ZoneMaterial {
    let on = strength && !matches!(m.strength, StrengthModel::None);
    ZoneMaterial::new(
        m.eos,
        if on { m.shear_modulus_pa } else { 0.0 },
        if on { m.strength } else { StrengthModel::None },
        -m.spall_pa,
    )
}

struct Energies {
    kinetic: f64,
    internal: f64,
    momentum: f64,
}

/// Kinetic energy and y momentum of the nodes (time-centred velocities; a periodic
/// mesh's image column is not counted). Rows are summed in parallel, then in order, so
/// the sums do not depend on the thread count.
fn kinetic_and_momentum(mesh: &Mesh, team: Option<&sweep::Team>) -> (f64, f64) {
    let l = mesh.layout;
    let ncols = l.ncols();
    let last = if l.periodic { l.nx } else { ncols };
    let rows = by_rows(&mesh.nodes, ncols, team, |row| {
        row[..last].iter().fold((0.0, 0.0), |(k, p), n| {
            (
                k + 0.5 * n.mass * (n.vcx * n.vcx + n.vcy * n.vcy),
                p + n.mass * n.vcy,
            )
        })
    });
    rows.iter()
        .fold((0.0, 0.0), |(k, p), &(kr, pr)| (k + kr, p + pr))
}

/// `f` of each row of `items` (rows of `len`), by the run's team when there is one,
/// else in parallel when the pool has more than one thread (the same arithmetic each
/// way).
fn by_rows<T: Sync, R: Send + Sync>(
    items: &[T],
    len: usize,
    team: Option<&sweep::Team>,
    f: impl Fn(&[T]) -> R + Sync + Send,
) -> Vec<R> {
    let len = len.max(1);
    match team {
        Some(t) => t.map(items.len().div_ceil(len), |r| {
            f(&items[r * len..((r + 1) * len).min(items.len())])
        }),
        None if rayon::current_num_threads() > 1 => items.par_chunks(len).map(f).collect(),
        None => items.chunks(len).map(f).collect(),
    }
}

/// Internal energy of the zones (J per unit depth), by rows as
/// [`kinetic_and_momentum`].
fn internal_energy(mesh: &Mesh, team: Option<&sweep::Team>) -> f64 {
    let nx = mesh.zones.nx();
    let rows = by_rows(
        mesh.zones.blocks(),
        mesh.zones.blocks_per_row(),
        team,
        |blocks| {
            (0..nx)
                .map(|i| {
                    let b = &blocks[i / LANES];
                    b.mass.0[i % LANES] * b.e.0[i % LANES]
                })
                .sum::<f64>()
        },
    );
    rows.iter().sum()
}

fn energies(mesh: &Mesh) -> Energies {
    let (kinetic, momentum) = kinetic_and_momentum(mesh, None);
    Energies {
        kinetic,
        internal: internal_energy(mesh, None),
        momentum,
    }
}

/// The solver's thread pool of `threads` threads (0: one per core), built once per
/// process and kept: runs in a batch reuse its threads instead of starting new ones.
fn thread_pool(threads: usize) -> Result<std::sync::Arc<rayon::ThreadPool>> {
    use std::collections::HashMap;
    use std::sync::{Arc, Mutex, OnceLock};
    static POOLS: OnceLock<Mutex<HashMap<usize, Arc<rayon::ThreadPool>>>> = OnceLock::new();
    let mut pools = POOLS
        .get_or_init(|| Mutex::new(HashMap::new()))
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    if let Some(p) = pools.get(&threads) {
        return Ok(p.clone());
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::invalid("solver.threads", e.to_string()))?;
    let pool = Arc::new(pool);
    pools.insert(threads, pool.clone());
    Ok(pool)
}

/// Run a scene. A run that reaches an invalid state returns
/// [`Error::SimulationFailed`] (see [`simulate_partial`] to keep what was computed).
pub fn simulate(scene: &Scene, opts: &RunOptions) -> Result<SimulationResult> {
    match simulate_partial(scene, opts)? {
        (r, None) => Ok(r),
        (_, Some(e)) => Err(e),
    }
}

/// Run a scene and keep the record up to a failure: the outer error is bad input; the
/// inner `Some(error)` says the run stopped early (the result then ends at the last
/// output time before the failure, and its summary carries the message).
pub fn simulate_partial(
    scene: &Scene,
    opts: &RunOptions,
) -> Result<(SimulationResult, Option<Error>)> {
    scene.validate()?;
    let threads = opts.threads.unwrap_or(scene.solver.threads);
    let pool = thread_pool(threads)?;
    let threads_used = pool.current_num_threads();
    pool.install(|| run(scene, opts, threads_used))
}

fn run(
    scene: &Scene,
    opts: &RunOptions,
    threads: usize,
) -> Result<(SimulationResult, Option<Error>)> {
    let started = Instant::now();
    let sv = &scene.solver;
    let mut warnings = Vec::new();
    let flyer = material::resolve(&scene.impact.flyer, &scene.materials)?;
    let matrix = material::resolve(&scene.target.material, &scene.materials)?;
    let inc_spec = scene
        .target
        .inclusions
        .as_ref()
        .filter(|i| i.volume_fraction > 0.0);
    let mut mats = vec![flyer, matrix];
    if let Some(inc) = inc_spec {
        mats.push(material::resolve(&inc.material, &scene.materials)?);
    }
    let zmats: Vec<ZoneMaterial> = mats.iter().map(|m| zone_material(m, sv.strength)).collect();
    let rho0: Vec<f64> = mats.iter().map(|m| m.eos.rho0_kgpm3).collect();
    let ph = Physics {
        cq: sv.viscosity_quadratic,
        cl: sv.viscosity_linear,
        hourglass: sv.hourglass,
        cfl: sv.cfl,
    };

    let cell = sv.cell_m;
    let two_d = inc_spec.is_some() || sv.force_2d;
    let nx = if two_d {
        ((scene.target.width_m / cell).round() as usize).max(1)
    } else {
        1
    };
    let nyf = ((scene.impact.flyer_thickness_m / cell).round() as usize).max(1);
    let nyt = ((scene.target.thickness_m / cell).round() as usize).max(1);
    for (what, want, got) in [
        (
            "target.thickness_m",
            scene.target.thickness_m,
            nyt as f64 * cell,
        ),
        (
            "impact.flyer_thickness_m",
            scene.impact.flyer_thickness_m,
            nyf as f64 * cell,
        ),
    ] {
        if (want - got).abs() > 1e-9 * want.max(1e-12) + 1e-3 * cell {
            warnings.push(format!(
                "{what} = {want} m rounded to {got} m ({} cells)",
                (got / cell).round()
            ));
        }
    }
    if two_d && (scene.target.width_m - nx as f64 * cell).abs() > 1e-3 * cell {
        warnings.push(format!("target.width_m rounded to {} m", nx as f64 * cell));
    }
    let periodic = !two_d || sv.lateral_boundary == LateralBoundary::Periodic;
    if sv.output_interval_s > 10e-9 {
        warnings.push(format!(
            "solver.output_interval_s = {} s is coarser than the 10 ns the renderer expects",
            sv.output_interval_s
        ));
    }

    let mut target_mat = vec![1u16; nx * nyt];
    let (mut placed_fraction, mut achieved_fraction, mut centres) = (0.0, 0.0, Vec::new());
    if let Some(inc) = inc_spec {
        let pl = microstructure::place(
            nx as f64 * cell,
            nyt as f64 * cell,
            inc.diameter_m,
            inc.volume_fraction,
            inc.min_gap_m,
            inc.seed,
        )?;
        let (mask, f) = pl.zone_mask(nx, nyt, cell);
        for (m, &is) in target_mat.iter_mut().zip(&mask) {
            if is {
                *m = 2;
            }
        }
        placed_fraction = pl.placed_fraction;
        achieved_fraction = f;
        centres = pl.centres_m;
    }

    let v0 = scene.impact.velocity_mps;
    let mut mesh = Mesh::new(nx, nyf, nyt, cell, periodic, 0, &target_mat, &rho0, v0);
    let rate0 = mesh
        .zones
        .update_max(|_, _, z| step::init_zone(z, &zmats[z.mat as usize], &ph, cell));
    let l = mesh.layout;
    let end_time = scene.end_time_s(mats[1].eos.c0_mps);
    let interval = sv.output_interval_s;
    let mut snaps_t: Vec<f64> = sv
        .snapshot_times_s
        .iter()
        .copied()
        .filter(|&t| t <= end_time)
        .collect();
    snaps_t.sort_by(f64::total_cmp);
    snaps_t.dedup();
    if snaps_t.len() < sv.snapshot_times_s.len() {
        warnings.push("snapshot times after end_time_s were skipped".into());
    }

    let ncols = l.ncols();
    let fs_row = l.free_surface_row();
    let n_fs = if periodic { nx } else { nx + 1 };
    let surface_x0: Vec<f64> = (0..n_fs)
        .map(|i| mesh.nodes[fs_row * ncols + i].x)
        .collect();
    let surface_y0 = mesh.nodes[fs_row * ncols].y;
    let fs_weights: Vec<f64> = (0..n_fs)
        .map(|i| {
            if !periodic && nx > 0 && (i == 0 || i == nx) {
                0.5
            } else {
                1.0
            }
        })
        .collect();
    let wsum: f64 = fs_weights.iter().sum();

    let e0 = energies(&mesh);
    let mut contact_lost = 0.0;
    let mut max_drift: f64 = 0.0;
    let mut times = Vec::new();
    let mut fs_data = Vec::new();
    let mut ufs = Vec::new();
    let mut snapshots = Vec::new();

    let pb = if opts.show_progress {
        let pb = ProgressBar::new(1000);
        pb.set_style(
            ProgressStyle::with_template(
                "simulate [{elapsed_precise}] {bar:40} {percent:>3}% {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        pb
    } else {
        ProgressBar::hidden()
    };

    let starts = sweep::block_starts(&l, threads);
    let mut t = 0.0f64;
    let mut failure: Option<Error> = None;
    let mut k_out = 0usize;
    let mut k_snap = 0usize;
    let mut dt_cfl = ph.cfl / rate0;
    let mut s = Steps {
        prev: 0.0,
        next: 0.0,
    };
    let mut base_prev = f64::INFINITY;
    let mut steps = 0usize;
    // The steps, swept by a team of `threads` threads (see `sweep::Team`).
    sweep::with_team(threads, |team| {
        loop {
            // Events at the current time, and the next event after it.
            let tol = 1e-9 * interval;
            let out_now = (t - k_out as f64 * interval).abs() <= tol;
            let snap_now = snaps_t.get(k_snap).is_some_and(|&ts| (t - ts).abs() <= tol);
            let finished = t >= end_time - tol;
            let t_out = (k_out + usize::from(out_now)) as f64 * interval;
            let t_snap = snaps_t
                .get(k_snap + usize::from(snap_now))
                .copied()
                .unwrap_or(f64::INFINITY);
            let t_event = t_out.min(t_snap).min(end_time);
            let base = dt_cfl.min(1.2 * base_prev);
            base_prev = base;
            let rem = t_event - t;
            let dt = if finished {
                0.0
            } else if rem <= base {
                rem
            } else if rem < 2.0 * base {
                0.5 * rem
            } else {
                base
            };
            s.next = dt;
            let landing = !finished && rem <= base;

            // Outputs at t need the zones' state at t, which the sweep advances: keep it.
            let internal_t = if out_now {
                internal_energy(&mesh, Some(team))
            } else {
                0.0
            };
            let mut snap_mesh = snap_now.then(|| mesh.clone());

            // Node update (momentum) and, unless finished, the zone update (stress,
            // energy, forces) with the stable step, in one sweep (see `sweep`).
            let swept = sweep::sweep(&mut mesh, &starts, s, !finished, &zmats, &ph, team);
            let rate = match swept {
                Ok((lost, rate)) => {
                    contact_lost += lost;
                    Some(rate)
                }
                Err((i, jz, f)) => {
                    let mat = &mats[mesh.zones.get(jz, i).mat as usize].name;
                    let (part, row) = if jz < nyf {
                        ("flyer", jz)
                    } else {
                        ("target", jz - nyf)
                    };
                    failure = Some(Error::SimulationFailed {
                        column: i,
                        row,
                        part: part.to_string(),
                        time_s: t + dt,
                        material: mat.clone(),
                        reason: f.describe().to_string(),
                    });
                    None
                }
            };

            // Outputs at t (node velocities centred at t, positions x^n = x^{n+1} − v dt).
            if out_now {
                times.push(t);
                let mut sum = 0.0;
                for i in 0..n_fs {
                    let n = &mesh.nodes[fs_row * ncols + i];
                    let xn = n.x - n.vx * s.next;
                    let yn = n.y - n.vy * s.next;
                    fs_data.extend_from_slice(&[n.vcy, n.vcx, yn - surface_y0, xn - surface_x0[i]]);
                    sum += fs_weights[i] * n.vcy;
                }
                ufs.push(sum / wsum);
                let (kinetic, _) = kinetic_and_momentum(&mesh, Some(team));
                if e0.kinetic > 0.0 {
                    let drift = (kinetic + internal_t + contact_lost - e0.kinetic) / e0.kinetic;
                    max_drift = max_drift.max(drift.abs());
                }
                k_out += 1;
            }
            if let Some(sm) = snap_mesh.as_mut() {
                sm.nodes.copy_from_slice(&mesh.nodes);
                snapshots.push(output::snapshot(sm, t, s.next));
                k_snap += 1;
            }
            let Some(rate) = rate else { break };
            if finished {
                break;
            }
            dt_cfl = ph.cfl / rate;
            s.prev = dt;
            t = if landing { t_event } else { t + dt };
            steps += 1;
            if steps % 50 == 0 {
                pb.set_position((t / end_time * 1000.0) as u64);
                pb.set_message(format!("t = {:.3} µs", t * 1e6));
            }
            if !(dt_cfl > 0.0 && dt_cfl.is_finite()) {
                failure = Some(Error::invalid(
                    "solver time step",
                    format!("collapsed to {dt_cfl} s at t = {t} s"),
                ));
                break;
            }
        }
    });
    pb.finish_and_clear();

    let ef = energies(&mesh);
    let drift = if e0.kinetic > 0.0 {
        (ef.kinetic + ef.internal + contact_lost - e0.kinetic) / e0.kinetic
    } else {
        0.0
    };
    let run_time = started.elapsed().as_secs_f64();
    let zones = mesh.zones.len();
    let summary = RunSummary {
        run_time_s: run_time,
        steps,
        mode: if two_d { "2d".into() } else { "column".into() },
        nx,
        flyer_rows: nyf,
        target_rows: nyt,
        cell_m: cell,
        end_time_s: end_time,
        threads,
        grind_ns_per_zone_step: run_time * 1e9 / (zones as f64 * steps.max(1) as f64),
        inclusions: centres.len(),
        placed_volume_fraction: placed_fraction,
        achieved_volume_fraction: achieved_fraction,
        energy: EnergyBalance {
            initial_j_per_m: e0.kinetic,
            kinetic_j_per_m: ef.kinetic,
            internal_j_per_m: ef.internal,
            contact_dissipation_j_per_m: contact_lost,
            drift_relative: drift,
            max_abs_drift_relative: max_drift.max(drift.abs()),
            initial_momentum: e0.momentum,
            final_momentum: ef.momentum,
        },
        warnings,
        reached_time_s: times.last().copied().unwrap_or(0.0),
        error: failure.as_ref().map(|e| e.to_string()),
    };
    let result = SimulationResult {
        times_s: times,
        surface_nodes: n_fs,
        surface_x0_m: surface_x0,
        free_surface: fs_data,
        ufs_mps: ufs,
        snapshots,
        inclusion_centres_m: centres,
        inclusion_radius_m: inc_spec.map_or(0.0, |i| 0.5 * i.diameter_m),
        materials: mats.iter().map(|m| m.name.clone()).collect(),
        summary,
    };
    Ok((result, failure))
}

/// Shock metrics of a run's mean profile ([`crate::metrics::analyze`]) with the target's
/// thickness, the (mixture) initial density and, for a homogeneous target, its C0 and S.
pub fn profile_metrics(
    scene: &Scene,
    res: &SimulationResult,
) -> Result<crate::metrics::ShockMetrics> {
    let matrix = material::resolve(&scene.target.material, &scene.materials)?;
    let f = res.summary.achieved_volume_fraction;
    let mut cfg = crate::metrics::MetricsConfig::new(
        res.summary.target_rows as f64 * res.summary.cell_m,
        matrix.eos.rho0_kgpm3,
    );
    match scene.target.inclusions.as_ref().filter(|_| f > 0.0) {
        Some(inc) => {
            let m = material::resolve(&inc.material, &scene.materials)?;
            cfg.rho0_kgpm3 = (1.0 - f) * matrix.eos.rho0_kgpm3 + f * m.eos.rho0_kgpm3;
        }
        None => {
            cfg.c0_mps = Some(matrix.eos.c0_mps);
            cfg.s = Some(matrix.eos.s);
        }
    }
    crate::metrics::analyze(&res.times_s, &res.ufs_mps, &cfg)
}

/// `shockdic simulate`: load the scene file, run it, write every output into `out_dir`.
pub fn simulate_file(
    scene_path: &std::path::Path,
    out_dir: &std::path::Path,
    opts: &RunOptions,
) -> Result<RunSummary> {
    let scene = Scene::load(scene_path)?;
    let (res, failure) = simulate_partial(&scene, opts).map_err(|e| e.in_file(scene_path))?;
    let metrics = profile_metrics(&scene, &res)
        .map_err(|e| e.to_string())
        .and_then(|m| serde_json::to_value(m).map_err(|e| e.to_string()));
    // A failed run still leaves its record up to the failure (summary.json says why).
    output::write(&res, out_dir, metrics)?;
    match failure {
        None => Ok(res.summary),
        Some(e) => Err(e.in_file(scene_path)),
    }
}
