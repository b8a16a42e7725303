//! One explicit time step: the node update (momentum) and the zone update (strain
//! rate, artificial viscosity, deviatoric stress, energy, pressure, forces).
//!
//! Leapfrog in time (Wilkins 1964, *Methods Comput. Phys.* 3, 211): velocities live at
//! half steps, positions and zone states at whole steps. With `dt_n = ½(dt_{n−½} + dt_{n+½})`:
//!
//! ```text
//! v^{n+½} = v^{n−½} + F^n/m · dt_n,           x^{n+1} = x^n + v^{n+½} dt_{n+½}
//! ```
//!
//! Zone kinematics use the single-point quadrilateral gradient operator of Flanagan &
//! Belytschko (1981, *IJNME* 17, 679, eqs. 11–16), which in plane strain is Wilkins'
//! Green's-theorem integral around the zone: `b_x = ½[y1−y3, y2−y0, y3−y1, y0−y2]`,
//! `b_y = ½[x3−x1, x0−x2, x1−x3, x2−x0]`, `A = Σ b_x x`, `∂v_i/∂x_j = Σ_a v_ia b_ja / A`,
//! evaluated on the mid-step geometry `x^{n+½}`. Corner forces are `f_a = −σ·b_a`.
//!
//! - Artificial viscosity (von Neumann & Richtmyer 1950, *J. Appl. Phys.* 21, 232, the
//!   quadratic term; Landshoff 1955, LA-1930, the linear term), in compression only:
//!   `q = ρ (Cq² l² d² + Cl l c |d|)` for `d = ∇·v < 0`, `l = √A`.
//! - Deviatoric stress: hypoelastic Jaumann-rate update
//!   `ṡ = 2G D' + W s − s W` (Wilkins 1964, eqs. for the rotation correction) with radial
//!   return to the von Mises surface (Wilkins 1964; Simo & Hughes, *Computational
//!   Inelasticity* 1998, box 3.2), rate-dependent yield solved implicitly
//!   ([`super::material::StrengthModel::return_map`]); `s_zz = −(s_xx + s_yy)`.
//! - Energy: `e^{n+1} = e^n − (½(p^n + p^{n+1}) + q) ΔV + s̄:D dt/ρ̄`, solved exactly for
//!   `e^{n+1}` because the Mie-Grüneisen pressure is linear in `e` (Wilkins 1964).
//!   Pressures below `−spall_pa` are cut off, with the energy recomputed consistently.
//! - Hourglass control: Flanagan–Belytschko (1981, eqs. 20–25) viscous form,
//!   `f_a = −κ ρ c √A /4 · (Σ_b γ_b v_b) γ_a` with `γ = Γ − (Γ·x) b_x/A − (Γ·y) b_y/A`,
//!   `Γ = [1, −1, 1, −1]`; its (non-negative) dissipation is added to the zone's energy.
//! - Time step: `dt = cfl · l_min / (β + sqrt(β² + c²))`, `β = Cl c + 2 Cq² l |d|`,
//!   `l_min = A / longest diagonal`, `c² = c_bulk² + 4G/3ρ` (Wilkins 1964).

use super::lanes::{corners4, each, Mask, LANES, V};
use super::material::eos::{linear_in_e_lanes, EosConsts};
use super::material::strength::{return_map_lanes, HardeningLaw, ReturnConstants, ReturnTrial};
use super::material::{EosKernel, MieGruneisen, StrengthModel};
use super::mesh::{Layout, Node, Zone, Zone4};

/// Per-material data used by the zone kernel; build it with [`ZoneMaterial::new`], which
/// precomputes the derived constants.
#[derive(Debug, Clone, Copy)]
pub struct ZoneMaterial {
    /// Equation of state.
    pub eos: MieGruneisen,
    /// Shear modulus (Pa); 0 in hydrodynamic mode.
    pub g: f64,
    /// Flow-stress model (`None` in hydrodynamic mode).
    pub strength: StrengthModel,
    /// Minimum pressure (Pa, negative).
    pub p_min: f64,
    /// `eos` with its constants precomputed.
    pub eos_kernel: EosKernel,
    /// `4G/3` (Pa).
    pub g4_3: f64,
    /// Square of the lowest flow stress the model can give: a trial stress below it is
    /// elastic, decided without a square root.
    pub elastic_limit_sq: f64,
    /// The strength model's hardening law.
    pub hardening: HardeningLaw,
    /// The strength model's constants for the radial return.
    pub returns: ReturnConstants,
}

impl ZoneMaterial {
    /// Kernel data of a material.
    pub fn new(eos: MieGruneisen, g: f64, strength: StrengthModel, p_min: f64) -> Self {
        let floor = strength.lowest_flow_stress_pa();
        ZoneMaterial {
            eos,
            g,
            strength,
            p_min,
            eos_kernel: eos.kernel(),
            g4_3: 4.0 / 3.0 * g,
            elastic_limit_sq: floor * floor,
            hardening: strength.hardening_law(),
            returns: strength.return_constants(),
        }
    }
}

/// Global numerical coefficients.
#[derive(Debug, Clone, Copy)]
pub struct Physics {
    /// Quadratic viscosity coefficient Cq.
    pub cq: f64,
    /// Linear viscosity coefficient Cl.
    pub cl: f64,
    /// Hourglass coefficient κ.
    pub hourglass: f64,
    /// Courant number.
    pub cfl: f64,
}

/// Why a zone update failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ZoneFailure {
    /// Non-positive area or a corner turned inside out.
    Inverted,
    /// A non-finite number appeared.
    NotFinite,
    /// Compression beyond the range of the EOS.
    EosRange,
    /// The radial return's Newton iteration did not converge.
    NotConverged,
}

impl ZoneFailure {
    /// Human-readable reason.
    pub fn describe(&self) -> &'static str {
        match self {
            ZoneFailure::Inverted => "zone inverted (non-positive area or tangled corners)",
            ZoneFailure::NotFinite => "a non-finite value (NaN or infinity) appeared",
            ZoneFailure::EosRange => "compression beyond the Mie-Grüneisen range (η ≥ 0.95/S)",
            ZoneFailure::NotConverged => "the strength model's radial return did not converge",
        }
    }
}

/// The single-point gradient operator of a quadrilateral, lane-wise, by its four
/// distinct entries: `b_x = [β0, β1, −β0, −β1]`, `b_y = [γ0, γ1, −γ0, −γ1]` with
/// `β0 = ½(y1 − y3)`, `β1 = ½(y2 − y0)`, `γ0 = ½(x3 − x1)`, `γ1 = ½(x0 − x2)` (the
/// operator of the module docs: opposite corners carry opposite entries).
#[derive(Clone, Copy)]
struct Quad {
    b0: V,
    b1: V,
    g0: V,
    g1: V,
}

impl Quad {
    #[inline(always)]
    fn of(x: &[V; 4], y: &[V; 4]) -> Quad {
        Quad {
            b0: 0.5 * (y[1] - y[3]),
            b1: 0.5 * (y[2] - y[0]),
            g0: 0.5 * (x[3] - x[1]),
            g1: 0.5 * (x[0] - x[2]),
        }
    }

    /// `A = Σ b_x x = 2(β0 γ1 − β1 γ0)` (half the cross product of the diagonals).
    #[inline(always)]
    fn area(&self) -> V {
        2.0 * (self.b0 * self.g1 - self.b1 * self.g0)
    }
}

/// A quadrilateral is accepted while it is simple: at most one re-entrant corner (a
/// non-convex but untangled zone still has a positive single-point area); two or more
/// negative corner cross products mean a bow-tie (tangled) zone. Lane-wise.
#[inline(always)]
fn tangled(x: &[V; 4], y: &[V; 4]) -> Mask {
    // Edges e_a = p_{a+1} − p_a; the corner-a cross product is e_a × (p_{a−1} − p_a)
    // = e_{a−1} × e_a.
    let ex = corners4(|a| x[(a + 1) % 4] - x[a]);
    let ey = corners4(|a| y[(a + 1) % 4] - y[a]);
    let mut bad = [0u8; LANES];
    for a in 0..4 {
        let p = (a + 3) % 4;
        let cross = ex[p] * ey[a] - ey[p] * ex[a];
        for (b, le) in bad.iter_mut().zip(cross.le(V::splat(0.0))) {
            *b += u8::from(le);
        }
    }
    each(|k| bad[k] > 1)
}

/// Longitudinal sound speed `c` (with `c² = c_b² + 4G/3ρ`, `v = 1/ρ`) and the zone's
/// signal rate `(β + sqrt(β² + c²)) / l_min` (1/s): the zone's stable step is
/// `cfl / rate` (Wilkins 1964), kept as a rate so the kernel needs no division for it.
#[inline]
fn sound_and_rate(
    cb2: f64,
    m: &ZoneMaterial,
    ph: &Physics,
    v: f64,
    inv_lmin: f64,
    l: f64,
    d: f64,
) -> (f64, f64) {
    let c2 = cb2 + m.g4_3 * v;
    let c = c2.sqrt();
    let beta = ph.cl * c
        + if d < 0.0 {
            2.0 * ph.cq * ph.cq * l * (-d)
        } else {
            0.0
        };
    (c, (beta + (beta * beta + c2).sqrt()) * inv_lmin)
}

/// Initialise the sound speed of a zone at rest of side `cell_m`; returns its signal
/// rate (the stable step is `cfl / rate`).
pub fn init_zone(z: &mut Zone, m: &ZoneMaterial, ph: &Physics, cell_m: f64) -> f64 {
    let cb2 = m.eos.bulk_sound_speed_sq(z.rho, z.e, z.p);
    let (c, rate) = sound_and_rate(
        cb2,
        m,
        ph,
        1.0 / z.rho,
        std::f64::consts::SQRT_2 / cell_m,
        cell_m,
        0.0,
    );
    z.c = c;
    rate
}

/// Corner data of up to [`LANES`] zones: positions at `n+1` and velocities at `n+½` of
/// corners 0–3 (counter-clockwise, see [`super::mesh`]).
#[derive(Debug, Clone, Copy)]
pub struct Corners {
    /// x of each corner (m).
    pub x: [V; 4],
    /// y of each corner (m).
    pub y: [V; 4],
    /// Velocity x of each corner (m/s).
    pub vx: [V; 4],
    /// Velocity y of each corner (m/s).
    pub vy: [V; 4],
}

impl Corners {
    /// The corners of zones `i0 .. i0 + n` of a row between node rows `top` and `bot`;
    /// lanes past `n` repeat the last zone.
    #[inline(always)]
    pub fn of_row(top: &[Node], bot: &[Node], i0: usize, n: usize) -> Corners {
        let node = |k: usize, a: usize| {
            let i = i0 + k.min(n - 1);
            match a {
                0 => &top[i],
                1 => &top[i + 1],
                2 => &bot[i + 1],
                _ => &bot[i],
            }
        };
        Corners {
            x: corners4(|a| V::from_fn(|k| node(k, a).x)),
            y: corners4(|a| V::from_fn(|k| node(k, a).y)),
            vx: corners4(|a| V::from_fn(|k| node(k, a).vx)),
            vy: corners4(|a| V::from_fn(|k| node(k, a).vy)),
        }
    }

    /// One zone's corners in every lane.
    pub fn splat(x: [f64; 4], y: [f64; 4], vx: [f64; 4], vy: [f64; 4]) -> Corners {
        Corners {
            x: x.map(V::splat),
            y: y.map(V::splat),
            vx: vx.map(V::splat),
            vy: vy.map(V::splat),
        }
    }
}

/// Advance one zone from `n` to `n+1` given its corner positions at `n+1` and
/// velocities at `n+½`, then compute its corner forces for the next node update.
/// Returns the zone's signal rate at the new state: its stable step is `cfl / rate`.
/// (The one-zone form of [`update_zones`].)
#[allow(clippy::too_many_arguments)]
pub fn update_zone(
    z: &mut Zone,
    xn: [f64; 4],
    yn: [f64; 4],
    vx: [f64; 4],
    vy: [f64; 4],
    dt: f64,
    m: &ZoneMaterial,
    ph: &Physics,
) -> Result<f64, ZoneFailure> {
    let mut b = Zone4::splat(&Zone { mat: 0, ..*z });
    let r = update_zones(
        &mut b,
        1,
        &Corners::splat(xn, yn, vx, vy),
        dt,
        std::slice::from_ref(m),
        ph,
    );
    *z = Zone {
        mat: z.mat,
        ..b.get(0)
    };
    r.map(|rate| rate.0[0]).map_err(|(_, f)| f)
}

/// Advance up to [`LANES`] zones (`zones`, with corner data `c`, lane `k` = zone `k`)
/// from `n` to `n+1` and compute their corner forces; returns the signal rates (each
/// zone's stable step is `cfl / rate`), or the first failing zone and why. On failure
/// no zone is modified.
///
/// Per zone: strain rate and spin from the mid-step geometry, artificial viscosity,
/// Jaumann update of the deviatoric stress with the radial return, energy and
/// pressure solved together, sound speed and signal rate, then stress and hourglass
/// corner forces (see the module docs). The lanes run branch-free (selects for the
/// compression-only viscosity, the EOS's tension branch and the pressure cutoff); the
/// radial return of the plastically loaded lanes runs out of line, all four lanes at
/// once (`radial_return`). Written for few long-latency operations: the inverse mass
/// is stored, density and specific volume come from the area by multiplication, the
/// EOS costs one division, the elastic test compares squares, and the time-step limit
/// is a rate. `zb` holds the zones (lanes past `n` are the spare copies of a row's
/// last zone, updated alike).
#[inline(always)]
#[allow(clippy::needless_range_loop)]
pub fn update_zones(
    zb: &mut Zone4,
    n: usize,
    c: &Corners,
    dt: f64,
    mats: &[ZoneMaterial],
    ph: &Physics,
) -> Result<V, (usize, ZoneFailure)> {
    debug_assert!((1..=LANES).contains(&n));
    let zero = V::splat(0.0);
    let mk: [&ZoneMaterial; LANES] = each(|k| &mats[zb.mat[k] as usize]);
    // Material constants per lane: broadcast when the lanes share a material (the rule).
    let same = zb.mat.iter().all(|&m| m == zb.mat[0]);
    let mv = |f: fn(&ZoneMaterial) -> f64| {
        if same {
            V::splat(f(mk[0]))
        } else {
            V::from_fn(|k| f(mk[k]))
        }
    };

    // Geometry at n+1 and at the mid-step (x − ½dt v, whose operator entries follow from
    // the velocity differences across the diagonals), and the velocity gradient.
    let dvx02 = c.vx[0] - c.vx[2];
    let dvx13 = c.vx[1] - c.vx[3];
    let dvy02 = c.vy[0] - c.vy[2];
    let dvy13 = c.vy[1] - c.vy[3];
    let qn = Quad::of(&c.x, &c.y);
    let qdt = 0.25 * dt;
    let qm = Quad {
        b0: qn.b0 - qdt * dvy13,
        b1: qn.b1 + qdt * dvy02,
        g0: qn.g0 + qdt * dvx13,
        g1: qn.g1 - qdt * dvx02,
    };
    let am = qm.area();
    let inv = 1.0 / am;
    // Σ_a v_a b_a over the corners, with opposite corners' entries opposite.
    let l0 = qm.b0 * dvx02 + qm.b1 * dvx13; // ∂vx/∂x · A
    let l1 = qm.g0 * dvx02 + qm.g1 * dvx13; // ∂vx/∂y · A
    let l2 = qm.b0 * dvy02 + qm.b1 * dvy13; // ∂vy/∂x · A
    let l3 = qm.g0 * dvy02 + qm.g1 * dvy13; // ∂vy/∂y · A
    let (dxx, dyy) = (l0 * inv, l3 * inv);
    let dxy = 0.5 * (l1 + l2) * inv;
    let w = 0.5 * (l1 - l2) * inv;
    let d = dxx + dyy;
    let dneg = d.min(zero); // compression part of the divergence
    let an = qn.area();
    let tangle = tangled(&c.x, &c.y);
    let mass = zb.mass;
    let inv_mass = zb.inv_mass;
    let ia = 1.0 / an;
    let rho_new = mass * ia;
    let v_new = an * inv_mass;

    // Artificial viscosity at n+½ (ρ and l² = A of the mid-step zone).
    let c_old = zb.c;
    let q = mass * inv * (ph.cq * ph.cq * am * dneg * dneg - ph.cl * am.sqrt() * c_old * dneg);

    // Deviatoric stress: Jaumann trial, then the radial return of the yielding lanes.
    let g = mv(|m| m.g);
    let (sxx0, syy0, sxy0) = (zb.sxx, zb.syy, zb.sxy);
    let dm = d * (1.0 / 3.0);
    let g2 = 2.0 * g * dt;
    let sxx = sxx0 + g2 * (dxx - dm) + 2.0 * w * sxy0 * dt;
    let syy = syy0 + g2 * (dyy - dm) - 2.0 * w * sxy0 * dt;
    let sxy = sxy0 + g2 * dxy + w * (syy0 - sxx0) * dt;
    let szz = -(sxx + syy);
    let j2 = 1.5 * (sxx * sxx + syy * syy + szz * szz + 2.0 * sxy * sxy);
    let has_g = g.gt(zero);
    let plastic = j2.gt(mv(|m| m.elastic_limit_sq));
    // Every lane, the spare ones too: they must stay copies of the row's last zone.
    let yielding: Mask = each(|k| has_g[k] && plastic[k]);
    let mut flow = Flow {
        sxx,
        syy,
        sxy,
        eps_p: zb.eps_p,
        eps_pow: zb.eps_pow_n,
        log_rate: zb.log_rate_p,
        rate_ratio: zb.rate_ratio_p,
    };
    let not_converged = if yielding.iter().any(|&y| y) {
        radial_return_lanes(&mk, same, yielding, g, dt, j2, &mut flow)
    } else {
        [false; LANES]
    };
    let Flow {
        sxx,
        syy,
        sxy,
        eps_p,
        eps_pow,
        log_rate,
        rate_ratio,
    } = flow;
    let sxx = V::select(has_g, sxx, sxx0);
    let syy = V::select(has_g, syy, syy0);
    let sxy = V::select(has_g, sxy, sxy0);
    let de_dev = dt
        * am
        * inv_mass
        * (0.5 * (sxx + sxx0) * dxx + 0.5 * (syy + syy0) * dyy + (sxy + sxy0) * dxy);
    let de_hg = zb.hg_power * dt * inv_mass;

    // Energy and pressure, exact for p = A(ρ) + B(ρ) e (Mie-Grüneisen,
    // `linear_in_e_lanes`).
    let dv = (an - zb.area) * inv_mass;
    let ec = EosConsts {
        r0: mv(|m| m.eos_kernel.r0),
        k0: mv(|m| m.eos_kernel.k0),
        s: mv(|m| m.eos_kernel.s),
        gr0: mv(|m| m.eos_kernel.gr0),
        b: mv(|m| m.eos_kernel.b),
        half_inv_r0: mv(|m| m.eos_kernel.half_inv_r0),
    };
    let (eta, pa, pb, dpa, dpb) = linear_in_e_lanes(&ec, rho_new, v_new);
    let e0 = zb.e + de_dev + de_hg;
    let p_old = zb.p;
    let e_free = (e0 - (0.5 * (p_old + pa) + q) * dv) / (1.0 + 0.5 * pb * dv);
    let p_free = pa + pb * e_free;
    let p_min = mv(|m| m.p_min);
    let cut = p_free.lt(p_min);
    let p = V::select(cut, p_min, p_free);
    let e = V::select(cut, e0 - (0.5 * (p_old + p_min) + q) * dv, e_free);

    // Sound speed and signal rate at the new state (1/l_min = longest diagonal / A).
    let cb2 = (dpa + dpb * e + p * pb * v_new * v_new).max(mv(|m| m.eos_kernel.c2_floor));
    let c2 = cb2 + mv(|m| m.g4_3) * v_new;
    let cs = c2.sqrt();
    let ln_ = an.sqrt();
    let beta = ph.cl * cs + 2.0 * ph.cq * ph.cq * ln_ * (-dneg);
    // Longest diagonal² = 4 max(β1² + γ1², β0² + γ0²).
    let half_diag2 = (qn.b1 * qn.b1 + qn.g1 * qn.g1).max(qn.b0 * qn.b0 + qn.g0 * qn.g0);
    let rate = (beta + (beta * beta + c2).sqrt()) * (2.0 * half_diag2.sqrt() * ia);

    // Corner forces for the next node update, f_a = −σ·b_a: stress part (opposite
    // corners opposite).
    let pq = p + q;
    let (txx, tyy, txy) = (sxx - pq, syy - pq, sxy);
    let fx0 = -(txx * qn.b0 + txy * qn.g0);
    let fx1 = -(txx * qn.b1 + txy * qn.g1);
    let fy0 = -(txy * qn.b0 + tyy * qn.g0);
    let fy1 = -(txy * qn.b1 + tyy * qn.g1);
    let mut fx = [fx0, fx1, -fx0, -fx1];
    let mut fy = [fy0, fy1, -fy0, -fy1];
    // Hourglass part (viscous Flanagan–Belytschko): γ = Γ − (Γ·x) b_x/A − (Γ·y) b_y/A
    // = [1 − u0, −1 − u1, 1 + u0, −1 + u1] with u_a = (Γ·x β_a + Γ·y γ_a)/A.
    let mut hg_power = zero;
    if ph.hourglass > 0.0 {
        let gx = c.x[0] - c.x[1] + c.x[2] - c.x[3];
        let gy = c.y[0] - c.y[1] + c.y[2] - c.y[3];
        let u0 = (gx * qn.b0 + gy * qn.g0) * ia;
        let u1 = (gx * qn.b1 + gy * qn.g1) * ia;
        let gam = [1.0 - u0, -1.0 - u1, 1.0 + u0, -1.0 + u1];
        // Σ γ_a v_a = Γ·v − u0 (v0 − v2) − u1 (v1 − v3).
        let qx = c.vx[0] - c.vx[1] + c.vx[2] - c.vx[3] - u0 * dvx02 - u1 * dvx13;
        let qy = c.vy[0] - c.vy[1] + c.vy[2] - c.vy[3] - u0 * dvy02 - u1 * dvy13;
        let coef = 0.25 * ph.hourglass * rho_new * cs * ln_;
        let (cx, cy) = (coef * qx, coef * qy);
        for a in 0..4 {
            fx[a] = fx[a] - cx * gam[a];
            fy[a] = fy[a] - cy * gam[a];
        }
        hg_power = coef * (qx * qx + qy * qy);
    }

    // Failures, in the order the scalar update would meet them, before any store.
    let (am_ok, an_ok, eos_ok) = (
        am.gt(zero),
        an.gt(zero),
        eta.lt(mv(|m| m.eos_kernel.eta_max)),
    );
    let finite = [
        e.finite(),
        p.finite(),
        sxx.finite(),
        syy.finite(),
        sxy.finite(),
    ];
    let all = |m: Mask| m.iter().all(|&b| b);
    let fine = all(am_ok)
        && all(an_ok)
        && all(eos_ok)
        && !tangle.iter().any(|&b| b)
        && !not_converged.iter().any(|&b| b)
        && finite.iter().all(|&f| all(f));
    for k in 0..if fine { 0 } else { n } {
        let reason = if !am_ok[k] {
            Some(if am.0[k].is_finite() {
                ZoneFailure::Inverted
            } else {
                ZoneFailure::NotFinite
            })
        } else if !an_ok[k] || tangle[k] {
            Some(if an.0[k].is_finite() {
                ZoneFailure::Inverted
            } else {
                ZoneFailure::NotFinite
            })
        } else if not_converged[k] {
            Some(ZoneFailure::NotConverged)
        } else if !eos_ok[k] {
            Some(ZoneFailure::EosRange)
        } else if !finite.iter().all(|f| f[k]) {
            Some(ZoneFailure::NotFinite)
        } else {
            None
        };
        if let Some(r) = reason {
            return Err((k, r));
        }
    }
    zb.area = an;
    zb.rho = rho_new;
    zb.e = e;
    zb.p = p;
    zb.q = q;
    zb.sxx = sxx;
    zb.syy = syy;
    zb.sxy = sxy;
    zb.eps_p = eps_p;
    zb.eps_pow_n = eps_pow;
    zb.log_rate_p = log_rate;
    zb.rate_ratio_p = rate_ratio;
    zb.c = cs;
    zb.hg_power = hg_power;
    zb.fx = fx;
    zb.fy = fy;
    Ok(rate)
}

/// The plastic state of a zone kernel call's lanes, which the radial return updates.
struct Flow {
    sxx: V,
    syy: V,
    sxy: V,
    eps_p: V,
    eps_pow: V,
    log_rate: V,
    rate_ratio: V,
}

/// The radial return of the `yielding` lanes ([`return_map_lanes`]): scales the trial
/// stress back to the yield surface, advances εp and `εp^n` (by the lanes' series where
/// one material fills them) and keeps the rate-dependent solution as the next warm
/// start. Returns the lanes whose iteration did not converge. Called out of line
/// ([`radial_return_lanes`]): inlined, it costs the elastic zones' path registers.
#[inline(always)]
fn radial_return(
    mk: &[&ZoneMaterial; LANES],
    same: bool,
    yielding: Mask,
    g: V,
    dt: f64,
    j2: V,
    f: &mut Flow,
) -> Mask {
    let zero = V::splat(0.0);
    let seq = j2.sqrt();
    let h = V::from_fn(|k| mk[k].hardening.stress(f.eps_p.0[k], f.eps_pow.0[k]));
    let rl = return_map_lanes(
        &each(|k| &mk[k].returns),
        same,
        yielding,
        ReturnTrial {
            seq,
            h,
            g,
            dt,
            log_rate: f.log_rate,
            rate_ratio: f.rate_ratio,
        },
    );
    let solved = rl.rate_ratio.gt(zero);
    f.log_rate = V::select(solved, rl.log_rate, f.log_rate);
    f.rate_ratio = V::select(solved, rl.rate_ratio, f.rate_ratio);
    let dep = rl.dep;
    let flowed = dep.gt(zero);
    let back = ((seq - 3.0 * g * dep) / seq).max(zero);
    f.sxx = V::select(flowed, f.sxx * back, f.sxx);
    f.syy = V::select(flowed, f.syy * back, f.syy);
    f.sxy = V::select(flowed, f.sxy * back, f.sxy);
    let (mut pow, direct) = if same {
        mk[0].hardening.advance_pow_lanes(f.eps_p, f.eps_pow, dep)
    } else {
        (zero, [true; LANES])
    };
    for k in 0..LANES {
        if flowed[k] && direct[k] {
            pow.0[k] = mk[k]
                .hardening
                .advance_pow(f.eps_p.0[k], f.eps_pow.0[k], dep.0[k]);
        }
    }
    f.eps_pow = V::select(flowed, pow, f.eps_pow);
    f.eps_p = V::select(flowed, f.eps_p + dep, f.eps_p);
    rl.failed
}

/// [`radial_return`], out of line: compiled with AVX2 where the processor has it.
#[inline(never)]
fn radial_return_lanes(
    mk: &[&ZoneMaterial; LANES],
    same: bool,
    yielding: Mask,
    g: V,
    dt: f64,
    j2: V,
    f: &mut Flow,
) -> Mask {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: `radial_return_avx2` only requires AVX2, which this processor has
        // (checked just above).
        return unsafe { radial_return_avx2(mk, same, yielding, g, dt, j2, f) };
    }
    radial_return(mk, same, yielding, g, dt, j2, f)
}

/// [`radial_return`] compiled with AVX2 enabled.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn radial_return_avx2(
    mk: &[&ZoneMaterial; LANES],
    same: bool,
    yielding: Mask,
    g: V,
    dt: f64,
    j2: V,
    f: &mut Flow,
) -> Mask {
    radial_return(mk, same, yielding, g, dt, j2, f)
}

/// Update one row of zones between node rows `top` and `bot` (positions at `n+1`,
/// velocities at `n+½`), [`LANES`] zones per call of [`update_zones`]. Returns the
/// largest signal rate of the row, or the column and reason of the first failing zone.
///
/// On x86-64 processors with AVX2 the same code runs compiled for 256-bit vectors
/// (one register holds the four lanes). Rust never contracts `a·b + c` into a fused
/// multiply-add on its own, and division and square root are correctly rounded, so both
/// builds give bit-identical results.
pub fn update_row(
    row: &mut [Zone4],
    top: &[Node],
    bot: &[Node],
    dt: f64,
    mats: &[ZoneMaterial],
    ph: &Physics,
) -> Result<f64, (usize, ZoneFailure)> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: `update_row_avx2` only requires AVX2, which this processor has
        // (checked just above).
        return unsafe { update_row_avx2(row, top, bot, dt, mats, ph) };
    }
    update_row_lanes(row, top, bot, dt, mats, ph)
}

/// [`update_row_lanes`] compiled with AVX2 enabled.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn update_row_avx2(
    row: &mut [Zone4],
    top: &[Node],
    bot: &[Node],
    dt: f64,
    mats: &[ZoneMaterial],
    ph: &Physics,
) -> Result<f64, (usize, ZoneFailure)> {
    update_row_lanes(row, top, bot, dt, mats, ph)
}

#[inline(always)]
fn update_row_lanes(
    row: &mut [Zone4],
    top: &[Node],
    bot: &[Node],
    dt: f64,
    mats: &[ZoneMaterial],
    ph: &Physics,
) -> Result<f64, (usize, ZoneFailure)> {
    let mut rmax = 0.0f64;
    let nx = top.len() - 1;
    for (j, block) in row.iter_mut().enumerate() {
        let i0 = j * LANES;
        let n = (nx - i0).min(LANES);
        let c = Corners::of_row(top, bot, i0, n);
        let rate = update_zones(block, n, &c, dt, mats, ph).map_err(|(k, f)| (i0 + k, f))?;
        // Lanes past `n` repeat the last zone: not counted.
        rmax = rate.0[..n].iter().fold(rmax, |a, &b| a.max(b));
    }
    Ok(rmax)
}

/// Sum of corner forces on node `(r, i)` from the adjacent zones; `zones` holds the
/// zone rows from `zrow0` on.
#[inline]
pub fn gather(l: &Layout, zones: &[Zone4], zrow0: usize, r: usize, i: usize) -> (f64, f64) {
    let nb = l.nx.div_ceil(LANES);
    let (mut fx, mut fy) = (0.0, 0.0);
    let mut add = |jz: usize, iz: usize, a: usize| {
        let z = &zones[(jz - zrow0) * nb + iz / LANES];
        fx += z.fx[a].0[iz % LANES];
        fy += z.fy[a].0[iz % LANES];
    };
    if let Some(jz) = l.zone_below(r) {
        // This node is corner 0 of the zone to its right, corner 1 of the one to its left.
        if let Some(iz) = l.right_zone(i) {
            add(jz, iz, 0);
        }
        if let Some(iz) = l.left_zone(i) {
            add(jz, iz, 1);
        }
    }
    if let Some(jz) = l.zone_above(r) {
        if let Some(iz) = l.right_zone(i) {
            add(jz, iz, 3);
        }
        if let Some(iz) = l.left_zone(i) {
            add(jz, iz, 2);
        }
    }
    (fx, fy)
}

/// Time steps of one leapfrog step.
#[derive(Debug, Clone, Copy)]
pub struct Steps {
    /// `dt_{n−½}`.
    pub prev: f64,
    /// `dt_{n+½}`.
    pub next: f64,
}

/// Advance one free node (not an interface node) with force `(fx, fy)`.
#[inline]
pub fn advance_node(n: &mut Node, fx: f64, fy: f64, fix_x: bool, s: Steps) {
    let dtn = 0.5 * (s.prev + s.next);
    let ax = if fix_x { 0.0 } else { fx * n.inv_mass };
    let ay = fy * n.inv_mass;
    n.vcx = n.vx + 0.5 * s.prev * ax;
    n.vcy = n.vy + 0.5 * s.prev * ay;
    n.vx += ax * dtn;
    n.vy += ay * dtn;
    if fix_x {
        n.vx = 0.0;
        n.vcx = 0.0;
    }
    n.x += n.vx * s.next;
    n.y += n.vy * s.next;
}

/// Corner `a`'s x force of zone `i` in a row of blocks.
#[inline(always)]
fn fx_of(row: &[Zone4], i: usize, a: usize) -> f64 {
    row[i / LANES].fx[a].0[i % LANES]
}

/// Corner `a`'s y force of zone `i` in a row of blocks.
#[inline(always)]
fn fy_of(row: &[Zone4], i: usize, a: usize) -> f64 {
    row[i / LANES].fy[a].0[i % LANES]
}

/// Node update of one whole row that has no interface coupling (`zones` from zone row
/// `zrow0` on).
///
/// The interior columns (both neighbouring zone columns present) take a branch-free
/// path that sums the corner forces in the same order as [`gather`], so every node gets
/// the same bits either way; the two edge columns go through [`gather`].
pub fn node_row(l: &Layout, zones: &[Zone4], zrow0: usize, r: usize, row: &mut [Node], s: Steps) {
    let (nx, ncols) = (l.nx, l.ncols());
    let nb = nx.div_ceil(LANES);
    let zone_row =
        |jz: Option<usize>| jz.map(|jz| &zones[(jz - zrow0) * nb..(jz - zrow0 + 1) * nb]);
    let (below, above) = (zone_row(l.zone_below(r)), zone_row(l.zone_above(r)));
    for i in [0, nx] {
        if i < ncols {
            let (fx, fy) = gather(l, zones, zrow0, r, i);
            let fix_x = !l.periodic && (i == 0 || i == nx);
            advance_node(&mut row[i], fx, fy, fix_x, s);
        }
    }
    if nx < 2 {
        return;
    }
    // Node i of the interior is corner 0 of zone i and corner 1 of zone i − 1 below it,
    // corner 3 of zone i and corner 2 of zone i − 1 above it.
    let interior = &mut row[1..nx];
    match (below, above) {
        (Some(b), Some(a)) => {
            for (k, n) in interior.iter_mut().enumerate() {
                let fx = 0.0 + fx_of(b, k + 1, 0) + fx_of(b, k, 1);
                let fx = fx + fx_of(a, k + 1, 3) + fx_of(a, k, 2);
                let fy = 0.0 + fy_of(b, k + 1, 0) + fy_of(b, k, 1);
                let fy = fy + fy_of(a, k + 1, 3) + fy_of(a, k, 2);
                advance_node(n, fx, fy, false, s);
            }
        }
        (Some(b), None) => {
            for (k, n) in interior.iter_mut().enumerate() {
                let fx = 0.0 + fx_of(b, k + 1, 0) + fx_of(b, k, 1);
                let fy = 0.0 + fy_of(b, k + 1, 0) + fy_of(b, k, 1);
                advance_node(n, fx, fy, false, s);
            }
        }
        (None, Some(a)) => {
            for (k, n) in interior.iter_mut().enumerate() {
                let fx = 0.0 + fx_of(a, k + 1, 3) + fx_of(a, k, 2);
                let fy = 0.0 + fy_of(a, k + 1, 3) + fy_of(a, k, 2);
                advance_node(n, fx, fy, false, s);
            }
        }
        (None, None) => {
            for n in interior.iter_mut() {
                advance_node(n, 0.0, 0.0, false, s);
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::solver::mesh::Zones;

    fn pmma() -> ZoneMaterial {
        ZoneMaterial::new(
            MieGruneisen {
                rho0_kgpm3: 1186.0,
                c0_mps: 2600.0,
                s: 1.5,
                gamma0: 0.97,
                b: 0.0,
            },
            2.2e9,
            StrengthModel::ElasticPerfectlyPlastic { yield_pa: 357e6 },
            -2e8,
        )
    }

    const PH: Physics = Physics {
        cq: 1.5,
        cl: 0.1,
        hourglass: 0.1,
        cfl: 0.6,
    };

    fn zone_at_rest(h: f64, m: &ZoneMaterial) -> Zone {
        let mut z = Zone {
            rho: m.eos.rho0_kgpm3,
            area: h * h,
            mass: m.eos.rho0_kgpm3 * h * h,
            inv_mass: 1.0 / (m.eos.rho0_kgpm3 * h * h),
            ..Default::default()
        };
        init_zone(&mut z, m, &PH, h);
        z
    }

    #[test]
    fn uniaxial_compression_matches_hand_calculation() {
        // Top edge moves down by 0.1 % of h in one step: an elastic uniaxial strain
        // ε = 1e-3, so σ_yy = −(K + 4G/3) ε to first order, and the corner forces balance.
        let m = pmma();
        let h = 1e-4;
        let z = zone_at_rest(h, &m);
        let dt = 1e-9;
        let v = 1e-3 * h / dt;
        let xs = [0.0, h, h, 0.0];
        let ys = [1e-3 * h, 1e-3 * h, h, h];
        let vy = [v, v, 0.0, 0.0];
        let mut zz = z;
        zz.c = 0.0; // no linear q from the initial sound speed, to isolate the stress
        let ph = Physics {
            cq: 0.0,
            cl: 0.0,
            ..PH
        };
        update_zone(&mut zz, xs, ys, [0.0; 4], vy, dt, &m, &ph).unwrap();
        let k = m.eos.rho0_kgpm3 * 2600.0f64.powi(2);
        let expect = -(k + 4.0 / 3.0 * m.g) * 1e-3;
        let syy = zz.syy - zz.p;
        assert!(
            (syy - expect).abs() / expect.abs() < 5e-3,
            "{syy} vs {expect}"
        );
        let (fx, fy): (f64, f64) = (zz.fx.iter().sum(), zz.fy.iter().sum());
        assert!(fx.abs() < 1e-9 * zz.fy[0].abs() && fy.abs() < 1e-9 * zz.fy[0].abs());
        // Energy: the work −σ_yy dε per unit volume, to second order.
        let work = 0.5 * (-syy) * 1e-3 / m.eos.rho0_kgpm3;
        assert!((zz.e - work).abs() / work < 1e-2, "{} vs {work}", zz.e);
    }

    #[test]
    fn vector_builds_agree_bitwise() {
        // A row of 7 zones (one partial lane group) in a compressing, shearing, rotating
        // motion, strong enough to flow plastically: the AVX2 build and the generic
        // build must give the same bits (on a processor without AVX2 both are generic).
        let m = pmma();
        let h = 1e-4;
        let nx = 7;
        let top: Vec<Node> = (0..=nx)
            .map(|i| Node {
                x: i as f64 * h + 2e-7 * (i * i) as f64,
                y: 3e-7 * i as f64,
                vx: 40.0 * (i as f64).sin(),
                vy: 300.0 + 25.0 * i as f64,
                ..Default::default()
            })
            .collect();
        let bot: Vec<Node> = (0..=nx)
            .map(|i| Node {
                x: i as f64 * h,
                y: h,
                vx: -10.0 * i as f64,
                vy: 0.0,
                ..Default::default()
            })
            .collect();
        let mut z0 = zone_at_rest(h, &m);
        z0.sxy = 300e6;
        let mut row = Zones::new(nx, 1);
        row.update(|_, _, z| *z = z0);
        let mut a = row.clone();
        let ra = update_row_lanes(a.blocks_mut(), &top, &bot, 1e-8, &[m], &PH).unwrap();
        assert!(
            (0..nx).any(|i| a.get(0, i).eps_p > 0.0),
            "the test must exercise plasticity"
        );
        let mut b = row.clone();
        let rb = update_row(b.blocks_mut(), &top, &bot, 1e-8, &[m], &PH).unwrap();
        assert_eq!(ra.to_bits(), rb.to_bits());
        let bits = |z: &Zone| {
            [
                z.e, z.p, z.q, z.sxx, z.syy, z.sxy, z.eps_p, z.c, z.fx[2], z.fy[1],
            ]
            .map(f64::to_bits)
        };
        for i in 0..nx {
            assert_eq!(bits(&a.get(0, i)), bits(&b.get(0, i)));
        }
        // The spare lane after the last zone (7 zones in two blocks) is still its copy.
        assert_eq!(bits(&a.blocks()[1].get(3)), bits(&a.get(0, nx - 1)));
        // And lane-wise the same as one zone at a time.
        for i in 0..nx {
            let za = a.get(0, i);
            let mut z = row.get(0, i);
            let c = [&top[i], &top[i + 1], &bot[i + 1], &bot[i]];
            update_zone(
                &mut z,
                c.map(|n| n.x),
                c.map(|n| n.y),
                c.map(|n| n.vx),
                c.map(|n| n.vy),
                1e-8,
                &m,
                &PH,
            )
            .unwrap();
            assert_eq!(
                (z.e.to_bits(), z.sxy.to_bits()),
                (za.e.to_bits(), za.sxy.to_bits())
            );
        }
    }

    #[test]
    fn node_row_fast_path_equals_gather() {
        // Random corner forces on two zone rows; every node of the row between them
        // must get exactly the bits of `gather` + `advance_node`.
        let l = Layout {
            nx: 6,
            nyf: 2,
            nyt: 3,
            periodic: true,
        };
        let mut zones = Zones::new(l.nx, l.nzrows());
        zones.update(|jz, i, z| {
            let k = jz * l.nx + i;
            for a in 0..4 {
                z.fx[a] = ((k * 7 + a * 3) as f64 * 0.37).sin() * 1e3;
                z.fy[a] = ((k * 5 + a * 11) as f64 * 0.23).cos() * 1e3;
            }
        });
        let zones = zones.blocks();
        let s = Steps {
            prev: 1e-9,
            next: 1.1e-9,
        };
        for periodic in [true, false] {
            let l = Layout { periodic, ..l };
            for r in [0, 1, 4, l.nrows() - 1] {
                let node = Node {
                    x: 1e-4,
                    y: 2e-4,
                    vx: 3.0,
                    vy: -4.0,
                    mass: 2e-6,
                    inv_mass: 5e5,
                    ..Default::default()
                };
                let mut row = vec![node; l.ncols()];
                node_row(&l, zones, 0, r, &mut row, s);
                for (i, n) in row.iter().enumerate() {
                    let mut want = node;
                    let (fx, fy) = gather(&l, zones, 0, r, i);
                    advance_node(&mut want, fx, fy, !periodic && (i == 0 || i == l.nx), s);
                    assert_eq!(
                        (n.vx.to_bits(), n.vy.to_bits(), n.x.to_bits()),
                        (want.vx.to_bits(), want.vy.to_bits(), want.x.to_bits()),
                        "row {r} column {i}"
                    );
                }
            }
        }
    }

    #[test]
    fn tangled_zone_is_reported() {
        let m = pmma();
        let h = 1e-4;
        let mut z = zone_at_rest(h, &m);
        // Corners 1 and 2 swapped: a bow-tie.
        let xs = [0.0, h, h, 0.0];
        let ys = [0.0, h, 0.0, h];
        let r = update_zone(&mut z, xs, ys, [0.0; 4], [0.0; 4], 1e-9, &m, &PH);
        assert_eq!(r, Err(ZoneFailure::Inverted));
        // A NaN position.
        let mut z = zone_at_rest(h, &m);
        let r = update_zone(
            &mut z,
            [0.0, h, f64::NAN, 0.0],
            [0.0, 0.0, h, h],
            [0.0; 4],
            [0.0; 4],
            1e-9,
            &m,
            &PH,
        );
        assert!(r.is_err());
    }
}
