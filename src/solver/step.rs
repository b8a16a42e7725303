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

use super::material::{MieGruneisen, StrengthModel};
use super::mesh::{Layout, Node, Zone};

/// Per-material data used by the zone kernel.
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
}

impl ZoneFailure {
    /// Human-readable reason.
    pub fn describe(&self) -> &'static str {
        match self {
            ZoneFailure::Inverted => "zone inverted (non-positive area or tangled corners)",
            ZoneFailure::NotFinite => "a non-finite value (NaN or infinity) appeared",
            ZoneFailure::EosRange => "compression beyond the Mie-Grüneisen range (η ≥ 0.95/S)",
        }
    }
}

#[inline]
fn bmatrix(x: &[f64; 4], y: &[f64; 4]) -> ([f64; 4], [f64; 4], f64) {
    let bx = [
        0.5 * (y[1] - y[3]),
        0.5 * (y[2] - y[0]),
        0.5 * (y[3] - y[1]),
        0.5 * (y[0] - y[2]),
    ];
    let by = [
        0.5 * (x[3] - x[1]),
        0.5 * (x[0] - x[2]),
        0.5 * (x[1] - x[3]),
        0.5 * (x[2] - x[0]),
    ];
    let a = bx[0] * x[0] + bx[1] * x[1] + bx[2] * x[2] + bx[3] * x[3];
    (bx, by, a)
}

/// A quadrilateral is accepted while it is simple: at most one re-entrant corner (a
/// non-convex but untangled zone still has a positive single-point area); two or more
/// negative corner cross products mean a bow-tie (tangled) zone.
#[inline]
fn corners_untangled(x: &[f64; 4], y: &[f64; 4]) -> bool {
    let mut bad = 0;
    for a in 0..4 {
        let n = (a + 1) % 4;
        let p = (a + 3) % 4;
        let cross = (x[n] - x[a]) * (y[p] - y[a]) - (y[n] - y[a]) * (x[p] - x[a]);
        if cross <= 0.0 {
            bad += 1;
        }
    }
    bad <= 1
}

/// Sound speed and stable time step of a zone in its current state.
#[inline]
pub fn sound_and_dt(z: &mut Zone, m: &ZoneMaterial, ph: &Physics, lmin: f64, l: f64, d: f64) {
    let cb2 = m.eos.bulk_sound_speed_sq(z.rho, z.e, z.p);
    set_sound_and_dt(z, cb2, m, ph, lmin, l, d);
}

/// Sound speed and stable time step from the bulk sound speed squared `cb2`.
#[inline]
fn set_sound_and_dt(
    z: &mut Zone,
    cb2: f64,
    m: &ZoneMaterial,
    ph: &Physics,
    lmin: f64,
    l: f64,
    d: f64,
) {
    let c2 = cb2 + 4.0 / 3.0 * m.g / z.rho;
    let c = c2.sqrt();
    z.c = c;
    let beta = ph.cl * c
        + if d < 0.0 {
            2.0 * ph.cq * ph.cq * l * (-d)
        } else {
            0.0
        };
    z.dt = ph.cfl * lmin / (beta + (beta * beta + c2).sqrt());
}

/// Initialise sound speed and time step of a zone at rest of side `cell_m`.
pub fn init_zone(z: &mut Zone, m: &ZoneMaterial, ph: &Physics, cell_m: f64) {
    sound_and_dt(z, m, ph, cell_m / std::f64::consts::SQRT_2, cell_m, 0.0);
}

/// Advance one zone from `n` to `n+1` given its corner positions at `n+1` and
/// velocities at `n+½`, then compute its corner forces for the next node update.
#[inline]
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
pub fn update_zone(
    z: &mut Zone,
    xn: [f64; 4],
    yn: [f64; 4],
    vx: [f64; 4],
    vy: [f64; 4],
    dt: f64,
    m: &ZoneMaterial,
    ph: &Physics,
) -> Result<(), ZoneFailure> {
    // Mid-step geometry and velocity gradient.
    let mut xm = [0.0; 4];
    let mut ym = [0.0; 4];
    for a in 0..4 {
        xm[a] = xn[a] - 0.5 * dt * vx[a];
        ym[a] = yn[a] - 0.5 * dt * vy[a];
    }
    let (bxm, bym, am) = bmatrix(&xm, &ym);
    if am.is_nan() || am <= 0.0 {
        return Err(if am.is_finite() {
            ZoneFailure::Inverted
        } else {
            ZoneFailure::NotFinite
        });
    }
    let inv = 1.0 / am;
    let mut l = [0.0; 4]; // dvx/dx, dvx/dy, dvy/dx, dvy/dy
    for a in 0..4 {
        l[0] += vx[a] * bxm[a];
        l[1] += vx[a] * bym[a];
        l[2] += vy[a] * bxm[a];
        l[3] += vy[a] * bym[a];
    }
    let (dxx, dyy) = (l[0] * inv, l[3] * inv);
    let dxy = 0.5 * (l[1] + l[2]) * inv;
    let w = 0.5 * (l[1] - l[2]) * inv;
    let d = dxx + dyy;

    // New geometry.
    let (bx, by, an) = bmatrix(&xn, &yn);
    if an.is_nan() || an <= 0.0 || !corners_untangled(&xn, &yn) {
        return Err(if an.is_finite() {
            ZoneFailure::Inverted
        } else {
            ZoneFailure::NotFinite
        });
    }
    let inv_mass = 1.0 / z.mass;
    let ia = 1.0 / an;
    let rho_new = z.mass * ia;
    let rho_mid = z.mass * inv;
    let lm = am.sqrt();
    let ln_ = an.sqrt();

    // Artificial viscosity at n+½.
    let q = if d < 0.0 {
        rho_mid * (ph.cq * ph.cq * lm * lm * d * d + ph.cl * lm * z.c * (-d))
    } else {
        0.0
    };

    // Deviatoric stress.
    let (sxx0, syy0, sxy0) = (z.sxx, z.syy, z.sxy);
    let (mut sxx, mut syy, mut sxy) = (sxx0, syy0, sxy0);
    if m.g > 0.0 {
        let dm = d / 3.0;
        let (dpx, dpy) = (dxx - dm, dyy - dm);
        let g2 = 2.0 * m.g * dt;
        sxx = sxx0 + g2 * dpx + 2.0 * w * sxy0 * dt;
        syy = syy0 + g2 * dpy - 2.0 * w * sxy0 * dt;
        sxy = sxy0 + g2 * dxy + w * (syy0 - sxx0) * dt;
        let szz = -(sxx + syy);
        let j2 = 1.5 * (sxx * sxx + syy * syy + szz * szz + 2.0 * sxy * sxy);
        let seq = j2.sqrt();
        let dep = m
            .strength
            .return_map_from(seq, z.eps_p, m.g, dt, z.rate_p * dt);
        z.rate_p = dep / dt;
        if dep > 0.0 {
            let f = ((seq - 3.0 * m.g * dep) / seq).max(0.0);
            sxx *= f;
            syy *= f;
            sxy *= f;
            z.eps_p += dep;
        }
    }
    let de_dev = dt
        * am
        * inv_mass
        * (0.5 * (sxx + sxx0) * dxx + 0.5 * (syy + syy0) * dyy + (sxy + sxy0) * dxy);
    let de_hg = z.hg_power * dt * inv_mass;

    // Energy and pressure (exact for p linear in e); specific volume is area / mass.
    let dv = (an - z.area) * inv_mass;
    let (pa, pb, dpa, dpb) = m
        .eos
        .linear_in_e_with_slopes(rho_new)
        .ok_or(ZoneFailure::EosRange)?;
    let e0 = z.e + de_dev + de_hg;
    let mut e = (e0 - (0.5 * (z.p + pa) + q) * dv) / (1.0 + 0.5 * pb * dv);
    let mut p = pa + pb * e;
    if p < m.p_min {
        p = m.p_min;
        e = e0 - (0.5 * (z.p + p) + q) * dv;
    }
    if !(e.is_finite() && p.is_finite() && sxx.is_finite() && syy.is_finite() && sxy.is_finite()) {
        return Err(ZoneFailure::NotFinite);
    }
    z.area = an;
    z.rho = rho_new;
    z.e = e;
    z.p = p;
    z.q = q;
    z.sxx = sxx;
    z.syy = syy;
    z.sxy = sxy;

    // Sound speed and stable step at the new state.
    let d13 = (xn[2] - xn[0]).powi(2) + (yn[2] - yn[0]).powi(2);
    let d24 = (xn[3] - xn[1]).powi(2) + (yn[3] - yn[1]).powi(2);
    let cb2 = (dpa + dpb * e + p * pb * (an * inv_mass) * (an * inv_mass))
        .max(0.1 * m.eos.c0_mps * m.eos.c0_mps);
    set_sound_and_dt(z, cb2, m, ph, an / d13.max(d24).sqrt(), ln_, d);

    // Corner forces for the next node update: stress part.
    let pq = p + q;
    let (txx, tyy, txy) = (sxx - pq, syy - pq, sxy);
    for a in 0..4 {
        z.fx[a] = -(txx * bx[a] + txy * by[a]);
        z.fy[a] = -(txy * bx[a] + tyy * by[a]);
    }
    // Hourglass part (viscous Flanagan–Belytschko).
    z.hg_power = 0.0;
    if ph.hourglass > 0.0 {
        const GAMMA: [f64; 4] = [1.0, -1.0, 1.0, -1.0];
        let gx = xn[0] - xn[1] + xn[2] - xn[3];
        let gy = yn[0] - yn[1] + yn[2] - yn[3];
        let mut gam = [0.0; 4];
        let (mut qx, mut qy) = (0.0, 0.0);
        for a in 0..4 {
            gam[a] = GAMMA[a] - (gx * bx[a] + gy * by[a]) * ia;
            qx += gam[a] * vx[a];
            qy += gam[a] * vy[a];
        }
        let coef = 0.25 * ph.hourglass * rho_new * z.c * ln_;
        for a in 0..4 {
            z.fx[a] -= coef * qx * gam[a];
            z.fy[a] -= coef * qy * gam[a];
        }
        z.hg_power = coef * (qx * qx + qy * qy);
    }
    Ok(())
}

/// Sum of corner forces on node `(r, i)` from the adjacent zones.
#[inline]
pub fn gather(l: &Layout, zones: &[Zone], r: usize, i: usize) -> (f64, f64) {
    let nx = l.nx;
    let (mut fx, mut fy) = (0.0, 0.0);
    if let Some(jz) = l.zone_below(r) {
        // This node is corner 0 of the zone to its right, corner 1 of the one to its left.
        if let Some(iz) = l.right_zone(i) {
            let z = &zones[jz * nx + iz];
            fx += z.fx[0];
            fy += z.fy[0];
        }
        if let Some(iz) = l.left_zone(i) {
            let z = &zones[jz * nx + iz];
            fx += z.fx[1];
            fy += z.fy[1];
        }
    }
    if let Some(jz) = l.zone_above(r) {
        if let Some(iz) = l.right_zone(i) {
            let z = &zones[jz * nx + iz];
            fx += z.fx[3];
            fy += z.fy[3];
        }
        if let Some(iz) = l.left_zone(i) {
            let z = &zones[jz * nx + iz];
            fx += z.fx[2];
            fy += z.fy[2];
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
    let ax = if fix_x { 0.0 } else { fx / n.mass };
    let ay = fy / n.mass;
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

/// Node update of one whole row that has no interface coupling.
pub fn node_row(l: &Layout, zones: &[Zone], r: usize, row: &mut [Node], s: Steps) {
    let ncols = l.ncols();
    for (i, n) in row.iter_mut().enumerate().take(ncols) {
        let (fx, fy) = gather(l, zones, r, i);
        let fix_x = !l.periodic && (i == 0 || i == l.nx);
        advance_node(n, fx, fy, fix_x, s);
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn pmma() -> ZoneMaterial {
        ZoneMaterial {
            eos: MieGruneisen {
                rho0_kgpm3: 1186.0,
                c0_mps: 2600.0,
                s: 1.5,
                gamma0: 0.97,
                b: 0.0,
            },
            g: 2.2e9,
            strength: StrengthModel::ElasticPerfectlyPlastic { yield_pa: 357e6 },
            p_min: -2e8,
        }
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
