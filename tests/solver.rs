//! Verification of the shock solver against independent answers: impedance matching with
//! the linear Us–up Hugoniots, the elastic precursor (HEL) of an elastic–perfectly plastic
//! solid, conservation, parallel determinism and robustness, and the study's composite
//! against its Table 4. Coarse meshes keep it fast.

use shockdic::solver::scene::Scene;
use shockdic::solver::{profile_metrics, simulate, RunOptions, SimulationResult};
use shockdic::Error;

/// Plateau and shock-velocity tolerance of the issue's acceptance points (2 %).
const TOL_HUGONIOT: f64 = 0.02;
/// Energy drift allowed by the issue (0.5 %).
const TOL_ENERGY: f64 = 0.005;
/// Momentum is conserved to rounding: every internal force is a pair of equal and
/// opposite corner forces, so only accumulated f64 rounding remains.
const TOL_MOMENTUM: f64 = 1e-9;

fn scene(text: &str) -> Scene {
    Scene::from_toml_str(text).expect("scene")
}

fn run(s: &Scene) -> SimulationResult {
    simulate(s, &RunOptions::default()).expect("simulation")
}

/// (C0, S, ρ0) of the study's Table 3.
fn hug(name: &str) -> (f64, f64, f64) {
    match name {
        "PMMA" => (2600.0, 1.5, 1186.0),
        "Cu" => (3933.0, 1.52, 8950.0),
        "Al" => (5200.0, 1.36, 2804.0),
        "Mg" => (4520.0, 1.242, 1770.0),
        "W" => (4029.0, 1.237, 19300.0),
        "SLG" => (4212.0, 1.0, 2480.0),
        _ => unreachable!(),
    }
}

/// Impedance match by bisection: flyer stress ρf Usf (v − u)(v − u)... equals target's.
fn impedance_match(flyer: &str, target: &str, v: f64) -> f64 {
    let (cf, sf, rf) = hug(flyer);
    let (ct, st, rt) = hug(target);
    let f = |u: f64| rf * (cf + sf * (v - u)) * (v - u) - rt * (ct + st * u) * u;
    let (mut lo, mut hi) = (0.0, v);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// First time (linearly interpolated) the profile reaches `level`.
fn crossing(t: &[f64], u: &[f64], level: f64) -> f64 {
    for k in 1..u.len() {
        if u[k] >= level && u[k - 1] < level {
            let f = (level - u[k - 1]) / (u[k] - u[k - 1]);
            return t[k - 1] + f * (t[k] - t[k - 1]);
        }
    }
    f64::NAN
}

/// Mean of the profile over [t0, t1].
fn mean_between(t: &[f64], u: &[f64], t0: f64, t1: f64) -> f64 {
    let v: Vec<f64> = t
        .iter()
        .zip(u)
        .filter(|(&tt, _)| tt >= t0 && tt <= t1)
        .map(|(_, &x)| x)
        .collect();
    v.iter().sum::<f64>() / v.len() as f64
}

#[allow(clippy::too_many_arguments)]
fn plate_scene(
    flyer: &str,
    target: &str,
    v: f64,
    hf: f64,
    ht: f64,
    cell: f64,
    end: f64,
    extra: &str,
) -> String {
    format!(
        r#"
[impact]
flyer = "{flyer}"
flyer_thickness_m = {hf}
velocity_mps = {v}
[target]
material = "{target}"
thickness_m = {ht}
width_m = 1e-3
[solver]
cell_m = {cell}
end_time_s = {end}
{extra}
"#
    )
}

#[test]
fn impedance_matching_hydrodynamic() {
    let ht = 4e-3;
    for (flyer, v) in [("Cu", 697.8), ("Al", 499.2), ("Mg", 329.3), ("PMMA", 500.0)] {
        let up = impedance_match(flyer, "PMMA", v);
        let us = hug("PMMA").0 + hug("PMMA").1 * up;
        let t_arr = ht / us;
        let s = scene(&plate_scene(
            flyer,
            "PMMA",
            v,
            6e-3,
            ht,
            20e-6,
            1.6 * t_arr,
            "strength = false",
        ));
        let r = run(&s);
        let plateau = mean_between(&r.times_s, &r.ufs_mps, 1.1 * t_arr, 1.5 * t_arr);
        let t50 = crossing(&r.times_s, &r.ufs_mps, 0.5 * plateau);
        let us_sim = ht / t50;
        let e_plateau = (plateau - 2.0 * up).abs() / (2.0 * up);
        let e_us = (us_sim - us).abs() / us;
        eprintln!("{flyer}->PMMA {v}: ufs {plateau:.1} vs {:.1} ({e_plateau:.4}); Us {us_sim:.0} vs {us:.0} ({e_us:.4})", 2.0 * up);
        assert!(
            e_plateau < TOL_HUGONIOT,
            "{flyer}: plateau {plateau} vs {}",
            2.0 * up
        );
        assert!(e_us < TOL_HUGONIOT, "{flyer}: Us {us_sim} vs {us}");
    }
}

#[test]
fn slg_follows_its_chosen_hugoniot() {
    // Symmetric impact: up = v/2 exactly; Us must be 4212 + 1.0·up (the slope chosen in
    // the material library).
    let (ht, v) = (4e-3, 600.0);
    let up = 0.5 * v;
    let us = 4212.0 + 1.0 * up;
    let t_arr = ht / us;
    let s = scene(&plate_scene(
        "SLG",
        "SLG",
        v,
        4e-3,
        ht,
        20e-6,
        1.4 * t_arr,
        "strength = false",
    ));
    let r = run(&s);
    let plateau = mean_between(&r.times_s, &r.ufs_mps, 1.05 * t_arr, 1.35 * t_arr);
    let us_sim = ht / crossing(&r.times_s, &r.ufs_mps, 0.5 * plateau);
    assert!((plateau - v).abs() / v < TOL_HUGONIOT, "plateau {plateau}");
    assert!(
        (us_sim - us).abs() / us < TOL_HUGONIOT,
        "Us {us_sim} vs {us}"
    );
}

#[test]
fn elastic_precursor_matches_hel() {
    // Symmetric Al→Al at 800 m/s with an elastic–perfectly plastic Y = 546 MPa.
    // σ_HEL = Y (1 − ν)/(1 − 2ν) with ν from K = ρ0 C0² and G; the precursor's free-surface
    // velocity is 2 σ_HEL / (ρ0 c_L) (acoustic doubling of the elastic wave).
    /// The EOS is nonlinear (S = 1.36) over the 1 % elastic strain, which the linear HEL
    /// formula ignores (~1 %), plus the precursor's numerical rounding.
    const TOL_HEL: f64 = 0.03;
    /// Behind the plastic wave the particle velocity of a symmetric impact is v/2 exactly.
    const TOL_UP: f64 = 0.01;
    let (rho, c0, g, y): (f64, f64, f64, f64) = (2804.0, 5200.0, 26.9e9, 546e6);
    let k = rho * c0 * c0;
    let nu = (3.0 * k - 2.0 * g) / (2.0 * (3.0 * k + g));
    let hel = y * (1.0 - nu) / (1.0 - 2.0 * nu);
    let cl = ((k + 4.0 / 3.0 * g) / rho).sqrt();
    let ufs_el = 2.0 * hel / (rho * cl);
    let ht = 12e-3;
    let t_el = ht / cl;
    let t_snap = 0.7 * ht / cl;
    let extra = format!(
        "snapshot_times_s = [{t_snap}]\n[materials.Al]\nstrength = {{ model = \"elastic_perfectly_plastic\", yield_pa = {y} }}"
    );
    let s = scene(&plate_scene(
        "Al",
        "Al",
        800.0,
        6e-3,
        ht,
        20e-6,
        1.2 * ht / 5744.0,
        &extra,
    ));
    let r = run(&s);
    // Between the elastic arrival and the plastic arrival (Us ≈ C0 + S up ≈ 5744 m/s).
    let t_pl = ht / 5744.0;
    let el = mean_between(
        &r.times_s,
        &r.ufs_mps,
        t_el + 0.3 * (t_pl - t_el),
        t_el + 0.7 * (t_pl - t_el),
    );
    eprintln!(
        "precursor ufs {el:.1} vs {ufs_el:.1} (σ_HEL {:.3} GPa)",
        hel / 1e9
    );
    assert!(
        (el - ufs_el).abs() / ufs_el < TOL_HEL,
        "precursor {el} vs {ufs_el}"
    );
    // Plastic state in the material: vy behind the plastic front, from the snapshot.
    let snap = &r.snapshots[0];
    let nf = shockdic::solver::SNAPSHOT_FIELDS.len();
    let flyer_rows = r.summary.flyer_rows;
    // Target zone row at 10 % of the thickness (well behind the plastic front at t_snap).
    let row = flyer_rows + (0.1 * ht / 20e-6) as usize;
    let vy = snap.data[row * nf + 3];
    assert!(
        (vy - 400.0).abs() / 400.0 < TOL_UP,
        "up behind the plastic wave {vy}"
    );
}

#[test]
fn energy_and_momentum_are_conserved() {
    // Closed problem (both outer faces free, periodic sides), long enough for the release
    // from the flyer's rear, the separation at the interface and reverberations.
    for extra in ["strength = false", "strength = true"] {
        let s = scene(&plate_scene(
            "Cu", "PMMA", 697.8, 1e-3, 3e-3, 20e-6, 3e-6, extra,
        ));
        let r = run(&s);
        let e = &r.summary.energy;
        eprintln!(
            "{extra}: drift {:.2e} max {:.2e} contact {:.3e}",
            e.drift_relative,
            e.max_abs_drift_relative,
            e.contact_dissipation_j_per_m / e.initial_j_per_m
        );
        assert!(
            e.max_abs_drift_relative < TOL_ENERGY,
            "energy drift {}",
            e.max_abs_drift_relative
        );
        let dp = (e.final_momentum - e.initial_momentum).abs() / e.initial_momentum;
        assert!(dp < TOL_MOMENTUM, "momentum drift {dp}");
    }
}

#[test]
fn two_d_kernel_equals_column_for_homogeneous_target() {
    /// A uniform 2-D strip under planar impact is the column repeated; only rounding
    /// differs (relative to the impact velocity).
    const TOL_SAME: f64 = 1e-6;
    let base = plate_scene(
        "Al",
        "PMMA",
        499.2,
        2e-3,
        2e-3,
        40e-6,
        1.0e-6,
        "strength = true",
    );
    let col = run(&scene(&base));
    let s2 = base.replace("strength = true", "strength = true\nforce_2d = true");
    let two = run(&scene(&s2));
    assert_eq!(two.summary.nx, 25);
    assert_eq!(col.ufs_mps.len(), two.ufs_mps.len());
    for (a, b) in col.ufs_mps.iter().zip(&two.ufs_mps) {
        assert!((a - b).abs() <= TOL_SAME * 499.2, "{a} vs {b}");
    }
    // Symmetric (mirror) sides give the same planar answer, with 26 surface nodes.
    let s3 = s2.replace(
        "force_2d = true",
        "force_2d = true\nlateral_boundary = \"symmetric\"",
    );
    let sym = run(&scene(&s3));
    assert_eq!(sym.surface_nodes, 26);
    for (a, b) in col.ufs_mps.iter().zip(&sym.ufs_mps) {
        assert!((a - b).abs() <= TOL_SAME * 499.2, "symmetric: {a} vs {b}");
    }
}

fn meso_scene(inclusion: &str, v: f64, threads: usize) -> String {
    format!(
        r#"
[impact]
flyer = "Al"
flyer_thickness_m = 1.5e-3
velocity_mps = {v}
[target]
material = "PMMA"
thickness_m = 2e-3
width_m = 2e-3
[target.inclusions]
material = "{inclusion}"
diameter_m = 0.4e-3
volume_fraction = 0.23
seed = 5
[solver]
cell_m = 40e-6
end_time_s = 1.0e-6
threads = {threads}
"#
    )
}

#[test]
fn results_do_not_depend_on_thread_count() {
    let r1 = run(&scene(&meso_scene("SLG", 499.2, 1)));
    let r2 = run(&scene(&meso_scene("SLG", 499.2, 2)));
    assert_eq!(r1.summary.threads, 1);
    assert_eq!(r2.summary.threads, 2);
    // Bitwise: every node gathers its forces in a fixed order.
    assert_eq!(r1.free_surface, r2.free_surface);
    assert!(
        r1.summary.achieved_volume_fraction > 0.18 && r1.summary.achieved_volume_fraction < 0.28
    );
    // The mesoscale free surface is heterogeneous: transverse velocity appears.
    let nf = shockdic::solver::FREE_SURFACE_FIELDS.len();
    let last = r1.times_s.len() - 1;
    let vt_max = (0..r1.surface_nodes)
        .map(|i| r1.free_surface[(last * r1.surface_nodes + i) * nf + 1].abs())
        .fold(0.0, f64::max);
    assert!(
        vt_max > 1.0,
        "no transverse motion in a heterogeneous target: {vt_max}"
    );
}

/// Mie-Grüneisen pressure of the target written out independently of the library
/// (PMMA: ρ0 1186, C0 2600, S 1.5, Γ0 0.97, Γρ = Γ0 ρ0).
fn pmma_p(rho: f64, e: f64) -> f64 {
    let (r0, c0, s, g0) = (1186.0, 2600.0, 1.5, 0.97);
    let eta = 1.0 - r0 / rho;
    let ph = if eta > 0.0 {
        r0 * c0 * c0 * eta / (1.0 - s * eta).powi(2)
    } else {
        r0 * c0 * c0 * eta
    };
    ph + g0 * r0 * (e - ph * eta / (2.0 * r0))
}

/// Free-surface velocity after a shock of particle velocity `up` in PMMA: the Hugoniot
/// state released along its isentrope to p = 0, `ufs = up + ∫ c dρ/ρ` (Riemann invariant),
/// integrated with RK4 in ρ; `de = p/ρ² dρ`, `c² = dp/dρ|s` by central differences.
fn pmma_free_surface_velocity(up: f64) -> f64 {
    let us = 2600.0 + 1.5 * up;
    let mut rho = 1186.0 / (1.0 - up / us);
    let mut e = 0.5 * up * up;
    let mut u = up;
    let c_of = |rho: f64, e: f64| {
        let h = 1e-4 * rho;
        let p = pmma_p(rho, e);
        let dp =
            pmma_p(rho + h, e + p / (rho * rho) * h) - pmma_p(rho - h, e - p / (rho * rho) * h);
        (dp / (2.0 * h)).sqrt()
    };
    let n = 20000;
    // Hot states release to below ρ0 (thermal pressure), so integrate down to 0.3 ρ0.
    let drho = -(rho - 1186.0 * 0.3) / n as f64;
    for _ in 0..n {
        if pmma_p(rho, e) <= 0.0 {
            break;
        }
        // RK4 on (e, u) with ρ as the variable.
        let f = |rho: f64, e: f64| (pmma_p(rho, e) / (rho * rho), -c_of(rho, e) / rho);
        let (k1e, k1u) = f(rho, e);
        let (k2e, k2u) = f(rho + 0.5 * drho, e + 0.5 * drho * k1e);
        let (k3e, k3u) = f(rho + 0.5 * drho, e + 0.5 * drho * k2e);
        let (k4e, k4u) = f(rho + drho, e + drho * k3e);
        e += drho / 6.0 * (k1e + 2.0 * k2e + 2.0 * k3e + k4e);
        u += drho / 6.0 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u);
        rho += drho;
    }
    u
}

#[test]
fn stiff_cases_run_without_nan() {
    // W → PMMA at 1500 m/s and Cu → PMMA at 5 km/s, hydrodynamic, against the impedance
    // match and the isentropic release of the Hugoniot state (at 5 km/s PMMA is compressed
    // to η ≈ 0.45 and ufs exceeds 2 up by ~5 %, which the release integral accounts for).
    for (flyer, v) in [("W", 1500.0), ("Cu", 5000.0)] {
        let up = impedance_match(flyer, "PMMA", v);
        let ufs = pmma_free_surface_velocity(up);
        let us = 2600.0 + 1.5 * up;
        let ht = 3e-3;
        let s = scene(&plate_scene(
            flyer,
            "PMMA",
            v,
            3e-3,
            ht,
            20e-6,
            1.5 * ht / us,
            "strength = false",
        ));
        let r = run(&s);
        assert!(r.free_surface.iter().all(|x| x.is_finite()));
        let plateau = mean_between(&r.times_s, &r.ufs_mps, 1.1 * ht / us, 1.4 * ht / us);
        eprintln!(
            "{flyer} {v}: {plateau:.0} vs release {ufs:.0} (2 up = {:.0})",
            2.0 * up
        );
        assert!(
            (plateau - ufs).abs() / ufs < TOL_HUGONIOT,
            "{flyer}: {plateau} vs {ufs}"
        );
    }
    // W inclusions in PMMA: extreme impedance mismatch in 2-D.
    match simulate(&scene(&meso_scene("W", 499.2, 0)), &RunOptions::default()) {
        Ok(r) => assert!(r.free_surface.iter().all(|x| x.is_finite())),
        Err(Error::SimulationFailed { .. }) => {}
        Err(e) => panic!("unexpected error {e}"),
    }
    // A one-zone-thick target layer cannot carry a pulse: refused before any step (plates
    // need at least two zones; synthetic/extreme/README.md).
    let text = plate_scene(
        "Cu",
        "PMMA",
        697.8,
        1e-3,
        20e-6,
        20e-6,
        0.3e-6,
        "strength = false",
    );
    let e = Scene::from_toml_str(&text).unwrap_err().to_string();
    assert!(
        e.contains("target.thickness_m") && e.contains("at least 2 zones"),
        "{e}"
    );
}

#[test]
fn cfl_above_one_is_refused() {
    let text = plate_scene("Cu", "PMMA", 697.8, 1e-3, 1e-3, 20e-6, 0.3e-6, "cfl = 1.2");
    let e = Scene::from_toml_str(&text).unwrap_err().to_string();
    assert!(e.contains("cfl"), "{e}");
}

#[test]
fn failure_names_zone_time_and_material() {
    // An EOS with a large slope saturates (η → 1/S) under a 30 km/s impact: the run must
    // stop with an error naming the zone, time and material, not return numbers.
    let text = plate_scene(
        "Cu",
        "PMMA",
        30000.0,
        1e-3,
        1e-3,
        20e-6,
        0.5e-6,
        "strength = false\n[materials.PMMA]\ns = 3.0",
    );
    let e = simulate(&scene(&text), &RunOptions::default()).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, Error::SimulationFailed { .. }), "{msg}");
    assert!(
        msg.contains("PMMA") && msg.contains("zone") && msg.contains("t = "),
        "{msg}"
    );
}

#[test]
fn column_mesh_convergence() {
    // Hydrodynamic Al→PMMA: the plateau converges, and the numerical 10–90 % rise time of a
    // homogeneous target shrinks with the cell (first order: the shock is spread over a
    // fixed number of zones).
    let up = impedance_match("Al", "PMMA", 499.2);
    let ht = 4e-3;
    let us = 2600.0 + 1.5 * up;
    let mut rise = Vec::new();
    let mut plat = Vec::new();
    for cell in [80e-6, 40e-6, 20e-6] {
        let s = scene(&plate_scene(
            "Al",
            "PMMA",
            499.2,
            6e-3,
            ht,
            cell,
            1.5 * ht / us,
            "strength = false",
        ));
        let r = run(&s);
        let p = mean_between(&r.times_s, &r.ufs_mps, 1.15 * ht / us, 1.45 * ht / us);
        let dt =
            crossing(&r.times_s, &r.ufs_mps, 0.9 * p) - crossing(&r.times_s, &r.ufs_mps, 0.1 * p);
        rise.push(dt);
        plat.push(p);
    }
    let order = (rise[0] / rise[1]).log2().min((rise[1] / rise[2]).log2());
    eprintln!("rise times {rise:?}, plateaus {plat:?}, observed order {order:.2}");
    assert!(rise[0] > rise[1] && rise[1] > rise[2]);
    assert!(order > 0.7, "observed order {order}");
    assert!((plat[2] - 2.0 * up).abs() / (2.0 * up) < TOL_HUGONIOT);
}

#[test]
fn synthetic_scenes_hold_table_4() {
    // (file, flyer, flyer mm, target mm, impact m/s) from the study's Table 4.
    let rows = [
        ("mg-gpc-1", "Mg", 4.890, 9.03, 329.3),
        ("mg-gpc-2", "Mg", 4.986, 6.23, 364.6),
        ("al-gpc", "Al", 9.806, 6.89, 499.2),
        ("cu-gpc", "Cu", 4.969, 7.34, 697.8),
    ];
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("synthetic");
    for (name, flyer, hf, ht, v) in rows {
        let s = Scene::load(&dir.join(format!("{name}.toml"))).expect("scene loads");
        assert_eq!(s.impact.flyer, flyer);
        assert!((s.impact.flyer_thickness_m - hf * 1e-3).abs() < 1e-12);
        assert!((s.target.thickness_m - ht * 1e-3).abs() < 1e-12);
        assert!((s.impact.velocity_mps - v).abs() < 1e-9);
        let inc = s.target.inclusions.as_ref().expect("inclusions");
        assert_eq!(inc.material, "SLG");
        assert!(
            (inc.diameter_m - 1e-3).abs() < 1e-12 && (inc.volume_fraction - 0.23).abs() < 1e-12
        );
        assert_eq!(s.target.material, "PMMA");
    }
}

/// A scene of the study's experiments from `synthetic/`, without snapshots.
fn study_scene(name: &str) -> Scene {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("synthetic");
    let mut s = Scene::load(&dir.join(format!("{name}.toml"))).expect("scene loads");
    s.solver.snapshot_times_s.clear();
    s
}

/// The study scenes' matrix hydrostat tracks Table 3's PMMA Hugoniot within this (1.5 %;
/// the values were chosen to give 1 %, the rest is the 20 µm shock front's arrival
/// uncertainty, a fraction of a zone over 7–9 mm).
const TOL_PMMA_HUGONIOT: f64 = 0.015;

#[test]
fn pmma_matrix_reproduces_table_3_hugoniot() {
    // Plain PMMA targets (no beads: the 1-D column) with the study scenes' flyers and matrix
    // hydrostat (C0 = 2100 m/s, S = 1.8) under Table 2's strength must shock along Table 3's
    // measured Hugoniot Us = 2600 + 1.5 up (Us by the 10 % arrival, as the study reads it).
    let (c0, slope, _) = hug("PMMA");
    for name in ["mg-gpc-1", "al-gpc", "cu-gpc"] {
        let mut s = study_scene(name);
        s.target.inclusions = None;
        let pmma = &s.materials["PMMA"];
        assert_eq!((pmma.c0_mps, pmma.s), (Some(2100.0), Some(1.8)));
        let m = profile_metrics(&s, &run(&s)).expect("metrics");
        let want = c0 + slope * m.up_mps;
        let err = (m.shock_velocity_mps - want) / want;
        eprintln!(
            "{name}: up {:.1} m/s, Us {:.1} m/s, Table 3 {want:.1} m/s ({:+.2} %)",
            m.up_mps,
            m.shock_velocity_mps,
            100.0 * err
        );
        assert!(err.abs() < TOL_PMMA_HUGONIOT, "{name}: {err}");
        // Table 3's values as the hydrostat count the shear stiffness twice: the wave runs
        // near the elastic speed, 8–13 % faster than the measured Hugoniot.
        s.materials.remove("PMMA");
        let m = profile_metrics(&s, &run(&s)).expect("metrics");
        let over = m.shock_velocity_mps / (c0 + slope * m.up_mps) - 1.0;
        eprintln!(
            "{name}: with Table 3 as the hydrostat {:+.2} %",
            100.0 * over
        );
        assert!(over > 0.05, "{name}: {over}");
    }
}

#[test]
fn study_composites_match_table_4() {
    // The mesoscale scenes (10 mm wide) at 40 µm (the scenes' 20 µm gives Us within 1 % of
    // this; see the README) against Table 4: Us (10 % arrival) within 5 %, plateau within 10 % — the
    // issue's tolerances. (name, ufs m/s, Us m/s, and the range of the 100 free-surface
    // points' velocity after the rise the study reports where it does, m/s.)
    let table4 = [
        ("mg-gpc-1", 450.0, 3220.0, Some((300.0, 550.0))),
        ("mg-gpc-2", 500.0, 3280.0, None),
        ("al-gpc", 746.0, 3470.0, Some((580.0, 854.0))),
        ("cu-gpc", 1150.0, 3750.0, Some((750.0, 1455.0))),
    ];
    let mut rises = Vec::new();
    for (name, ufs, us, study_range) in table4 {
        let mut s = study_scene(name);
        s.solver.cell_m = 40e-6;
        let r = run(&s);
        let m = profile_metrics(&s, &r).expect("metrics");
        let e_us = m.shock_velocity_mps / us - 1.0;
        let e_ufs = m.hugoniot_ufs_mps / ufs - 1.0;
        // Point-to-point spread: 100 evenly spaced surface nodes over the plateau window.
        let n = r.surface_nodes;
        let nf = shockdic::solver::FREE_SURFACE_FIELDS.len();
        let (mut vmin, mut vmax) = (f64::INFINITY, f64::NEG_INFINITY);
        for (k, &t) in r.times_s.iter().enumerate() {
            if t < m.plateau.start_s || t > m.plateau.end_s {
                continue;
            }
            for p in 0..100 {
                let j = (p * (n - 1) + 49) / 99;
                let v = r.free_surface[(k * n + j) * nf];
                vmin = vmin.min(v);
                vmax = vmax.max(v);
            }
        }
        let spread = (vmax - vmin) / m.hugoniot_ufs_mps;
        eprintln!(
            "{name}: ufs {:.1} m/s ({:+.1} %), Us {:.0} m/s ({:+.1} %), rise {:.0} ns, \
             points {vmin:.0}–{vmax:.0} m/s: spread {spread:.2} of the plateau",
            m.hugoniot_ufs_mps,
            100.0 * e_ufs,
            m.shock_velocity_mps,
            100.0 * e_us,
            m.rise_time_s * 1e9
        );
        assert!(e_us.abs() < 0.05, "{name}: Us {e_us}");
        assert!(e_ufs.abs() < 0.10, "{name}: ufs {e_ufs}");
        // Of the study's size: within a factor 2.5 either way (the study reads its ranges
        // off plotted curves; a homogeneous target gives a spread below 1 %).
        if let Some((lo, hi)) = study_range {
            let study_spread = (hi - lo) / ufs;
            eprintln!("{name}: the study's spread {study_spread:.2}");
            assert!(
                spread > study_spread / 2.5 && spread < study_spread * 2.5,
                "{name}: spread {spread}"
            );
        }
        rises.push(m.rise_time_s);
    }
    // A finite rise, far longer than the homogeneous column's (~20 ns at 20 µm, the
    // artificial viscosity's width), that shrinks with stress: 1.1–1.2 GPa (the two Mg
    // experiments, 4 % apart in stress), then 1.9 GPa, then 3.1 GPa.
    assert!(rises.iter().all(|&r| r > 100e-9), "{rises:?}");
    assert!(
        rises[0].min(rises[1]) > rises[2] && rises[2] > rises[3],
        "{rises:?}"
    );
}
