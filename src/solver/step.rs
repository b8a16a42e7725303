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

use super::lanes::{corners4, each, Lanes, Mask, LANES, V};
use super::material::eos::{linear_in_e_lanes, EosConsts};
use super::material::strength::{return_map_in, HardeningLaw, ReturnConstants, ReturnTrial};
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
struct Quad<W> {
    b0: W,
    b1: W,
    g0: W,
    g1: W,
}

impl<W: Lanes> Quad<W> {
    #[inline(always)]
    fn of(x: &[W; 4], y: &[W; 4]) -> Quad<W> {
        // `x·½` is `½·x` exactly (IEEE multiplication commutes).
        Quad {
            b0: (y[1] - y[3]) * 0.5,
            b1: (y[2] - y[0]) * 0.5,
            g0: (x[3] - x[1]) * 0.5,
            g1: (x[0] - x[2]) * 0.5,
        }
    }

    /// `A = Σ b_x x = 2(β0 γ1 − β1 γ0)` (half the cross product of the diagonals).
    #[inline(always)]
    fn area(&self) -> W {
        self.b0.mul_add(self.g1, -(self.b1 * self.g0)) * 2.0
    }
}

/// A quadrilateral is accepted while it is simple: at most one re-entrant corner (a
/// non-convex but untangled zone still has a positive single-point area); two or more
/// non-positive corner cross products mean a bow-tie (tangled) zone. Returns the
/// number of such corners per lane (tangled: 2 or more).
#[inline(always)]
fn reentrant_corners<W: Lanes>(x: &[W; 4], y: &[W; 4]) -> W {
    // Edges e_a = p_{a+1} − p_a; the corner-a cross product is e_a × (p_{a−1} − p_a)
    // = e_{a−1} × e_a.
    let ex = corners4(|a| x[(a + 1) % 4] - x[a]);
    let ey = corners4(|a| y[(a + 1) % 4] - y[a]);
    let zero = W::splat(0.0);
    let cross = corners4(|a| {
        let p = (a + 3) % 4;
        (ex[p] * ey[a] - ey[p] * ex[a]).le_count(zero)
    });
    (cross[0] + cross[1]) + (cross[2] + cross[3])
}

/// The values a zone update is checked on before it is stored (see [`update_zones`]).
#[derive(Debug, Clone, Copy)]
pub struct Health {
    /// Mid-step area.
    am: V,
    /// New area.
    an: V,
    /// Compression η and its limit.
    eta: V,
    eta_max: V,
    /// Re-entrant corners ([`reentrant_corners`]).
    reentrant: V,
    /// The new state.
    e: V,
    p: V,
    sxx: V,
    syy: V,
    sxy: V,
}

/// The outcome of each of [`Health`]'s checks, per lane.
struct Checks {
    /// Positive mid-step area.
    am_ok: Mask,
    /// Positive new area.
    an_ok: Mask,
    /// η within the EOS range.
    eos_ok: Mask,
    /// At most one re-entrant corner.
    untangled: Mask,
    /// A finite state.
    finite: Mask,
}

impl Health {
    /// Each check, per lane.
    #[inline(always)]
    fn checks(&self) -> Checks {
        let zero = V::splat(0.0);
        let finite = [
            self.e.finite(),
            self.p.finite(),
            self.sxx.finite(),
            self.syy.finite(),
            self.sxy.finite(),
        ];
        Checks {
            am_ok: self.am.gt(zero),
            an_ok: self.an.gt(zero),
            eos_ok: self.eta.lt(self.eta_max),
            untangled: self.reentrant.lt(V::splat(1.5)),
            finite: each(|k| finite.iter().all(|f| f[k])),
        }
    }

    /// Whether every lane is fine: positive areas, η within the EOS range, not tangled,
    /// a finite state.
    #[inline(always)]
    pub fn fine(&self) -> bool {
        let c = self.checks();
        (0..LANES).all(|k| c.am_ok[k] && c.an_ok[k] && c.eos_ok[k] && c.untangled[k] && c.finite[k])
    }

    /// [`Health::fine`] by packed compares and one mask test (`x·0 = 0` exactly when `x`
    /// is finite).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn fine_avx2(&self) -> bool {
        use std::arch::x86_64::{
            __m256d, _mm256_add_pd, _mm256_and_pd, _mm256_cmp_pd, _mm256_loadu_pd,
            _mm256_movemask_pd, _mm256_mul_pd, _mm256_set1_pd, _mm256_setzero_pd, _CMP_EQ_OQ,
            _CMP_GT_OQ, _CMP_LT_OQ,
        };
        #[target_feature(enable = "avx2,fma")]
        #[inline]
        fn ld(v: &V) -> __m256d {
            // SAFETY: `v.0` holds four f64.
            unsafe { _mm256_loadu_pd(v.0.as_ptr()) }
        }
        let z = _mm256_setzero_pd();
        let zero_of = |v: &V| _mm256_mul_pd(ld(v), z);
        let sum = _mm256_add_pd(
            _mm256_add_pd(zero_of(&self.e), zero_of(&self.p)),
            _mm256_add_pd(
                _mm256_add_pd(zero_of(&self.sxx), zero_of(&self.syy)),
                zero_of(&self.sxy),
            ),
        );
        let ok = _mm256_and_pd(
            _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_GT_OQ>(ld(&self.am), z),
                _mm256_cmp_pd::<_CMP_GT_OQ>(ld(&self.an), z),
            ),
            _mm256_and_pd(
                _mm256_and_pd(
                    _mm256_cmp_pd::<_CMP_LT_OQ>(ld(&self.eta), ld(&self.eta_max)),
                    _mm256_cmp_pd::<_CMP_LT_OQ>(ld(&self.reentrant), _mm256_set1_pd(1.5)),
                ),
                _mm256_cmp_pd::<_CMP_EQ_OQ>(sum, z),
            ),
        );
        _mm256_movemask_pd(ok) == 0b1111
    }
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

/// How the zone kernel gathers a block's corners and checks its results: with the
/// portable lane arithmetic ([`Portable`]) or with AVX2 instructions (`Avx2`). Both
/// move and compare the same values, so results are the same bits.
pub trait Kernel: Copy {
    /// The lane arithmetic.
    type W: Lanes;
    /// The corners of zones `i0 .. i0 + n` ([`Corners::of_row`]).
    fn corners(self, top: &[Node], bot: &[Node], i0: usize, n: usize) -> Corners;
    /// Whether every lane passes the checks ([`Health::fine`]).
    fn fine(self, h: &Health) -> bool;
}

/// The portable [`Kernel`].
#[derive(Debug, Clone, Copy)]
pub struct Portable;

impl Kernel for Portable {
    type W = V;

    #[inline(always)]
    fn corners(self, top: &[Node], bot: &[Node], i0: usize, n: usize) -> Corners {
        Corners::of_row(top, bot, i0, n)
    }

    #[inline(always)]
    fn fine(self, h: &Health) -> bool {
        h.fine()
    }
}

/// The AVX2 [`Kernel`]; only made where the processor has AVX2 ([`update_row`]).
#[cfg(target_arch = "x86_64")]
#[derive(Debug, Clone, Copy)]
struct Avx2(());

#[cfg(target_arch = "x86_64")]
impl Kernel for Avx2 {
    type W = super::lanes::avx::Y;

    #[inline(always)]
    fn corners(self, top: &[Node], bot: &[Node], i0: usize, n: usize) -> Corners {
        fn full(r: &[Node], i0: usize) -> Option<&[Node; LANES + 1]> {
            r.get(i0..i0 + LANES + 1)
                .and_then(|s| <&[Node; LANES + 1]>::try_from(s).ok())
        }
        match (full(top, i0), full(bot, i0)) {
            // SAFETY: an `Avx2` exists only where the processor has AVX2.
            (Some(t), Some(b)) if n == LANES => unsafe { Corners::of_full_avx2(t, b) },
            _ => Corners::of_row(top, bot, i0, n),
        }
    }

    #[inline(always)]
    fn fine(self, h: &Health) -> bool {
        // SAFETY: an `Avx2` exists only where the processor has AVX2.
        unsafe { h.fine_avx2() }
    }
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

    /// [`Corners::of_row`] for a full block, from the `LANES + 1` nodes above and below
    /// it, by 4×4 transposes of the nodes' leading `(x, y, vx, vy)`: ten aligned vector
    /// loads and 32 shuffles where the lane-wise gather takes 64 scalar loads. The same
    /// values, moved, not computed.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn of_full_avx2(top: &[Node; LANES + 1], bot: &[Node; LANES + 1]) -> Corners {
        use std::arch::x86_64::{__m256d, _mm256_load_pd, _mm256_storeu_pd};
        const _: () = assert!(std::mem::align_of::<Node>() >= 32 && LANES == 4);
        #[target_feature(enable = "avx2,fma")]
        #[inline]
        fn load(n: &Node) -> __m256d {
            // SAFETY: `Node` is `repr(C)`, 64-byte aligned and begins with the four f64
            // fields x, y, vx, vy; the pointer comes from the whole node.
            unsafe { _mm256_load_pd((n as *const Node).cast::<f64>()) }
        }
        #[target_feature(enable = "avx2,fma")]
        #[inline]
        fn lane(m: __m256d) -> V {
            let mut v = V::splat(0.0);
            // SAFETY: `v.0` holds four f64.
            unsafe { _mm256_storeu_pd(v.0.as_mut_ptr(), m) };
            v
        }
        // Spelled out: `array::map` here made the kernel 10 % more instructions.
        let t = [
            load(&top[0]),
            load(&top[1]),
            load(&top[2]),
            load(&top[3]),
            load(&top[4]),
        ];
        let b = [
            load(&bot[0]),
            load(&bot[1]),
            load(&bot[2]),
            load(&bot[3]),
            load(&bot[4]),
        ];
        // (x, y, vx, vy) of four nodes, each as one vector over the nodes. Corner 0 =
        // top nodes i0.., 1 = top i0+1.., 2 = bottom i0+1.., 3 = bottom i0...
        let lanes = |r: [__m256d; 4]| {
            let [x, y, vx, vy] = transpose4_avx2(r);
            [lane(x), lane(y), lane(vx), lane(vy)]
        };
        let c0 = lanes([t[0], t[1], t[2], t[3]]);
        let c1 = lanes([t[1], t[2], t[3], t[4]]);
        let c2 = lanes([b[1], b[2], b[3], b[4]]);
        let c3 = lanes([b[0], b[1], b[2], b[3]]);
        Corners {
            x: [c0[0], c1[0], c2[0], c3[0]],
            y: [c0[1], c1[1], c2[1], c3[1]],
            vx: [c0[2], c1[2], c2[2], c3[2]],
            vy: [c0[3], c1[3], c2[3], c3[3]],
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
        Portable,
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
pub fn update_zones<K: Kernel>(
    zb: &mut Zone4,
    n: usize,
    c: &Corners,
    dt: f64,
    mats: &[ZoneMaterial],
    ph: &Physics,
    kern: K,
) -> Result<V, (usize, ZoneFailure)> {
    zone_kernel::<K::W>(zb, n, c, dt, mats, ph, |h| kern.fine(h))
}

/// [`update_zones`] in the lane arithmetic `W`, with the check `fine`. Scalars stand
/// right of the lanes (`x * 0.5`, not `0.5 * x`): the same bits, as IEEE addition and
/// multiplication commute, and the form every lane type has.
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn zone_kernel<W: Lanes>(
    zb: &mut Zone4,
    n: usize,
    c: &Corners,
    dt: f64,
    mats: &[ZoneMaterial],
    ph: &Physics,
    fine: impl Fn(&Health) -> bool,
) -> Result<V, (usize, ZoneFailure)> {
    debug_assert!((1..=LANES).contains(&n));
    let zero = W::splat(0.0);
    let (cx, cy) = (c.x.map(W::from_v), c.y.map(W::from_v));
    let (cvx, cvy) = (c.vx.map(W::from_v), c.vy.map(W::from_v));
    let mk: [&ZoneMaterial; LANES] = each(|k| &mats[zb.mat[k] as usize]);
    // Material constants per lane: broadcast when the lanes share a material (the rule).
    let same = zb.mat.iter().all(|&m| m == zb.mat[0]);
    let mv = |f: fn(&ZoneMaterial) -> f64| {
        if same {
            W::splat(f(mk[0]))
        } else {
            W::from_v(V::from_fn(|k| f(mk[k])))
        }
    };

    // Geometry at n+1 and at the mid-step (x − ½dt v, whose operator entries follow from
    // the velocity differences across the diagonals), and the velocity gradient.
    let dvx02 = cvx[0] - cvx[2];
    let dvx13 = cvx[1] - cvx[3];
    let dvy02 = cvy[0] - cvy[2];
    let dvy13 = cvy[1] - cvy[3];
    let qn = Quad::of(&cx, &cy);
    let (qdt, mqdt) = (W::splat(0.25 * dt), W::splat(-0.25 * dt));
    let qm = Quad {
        b0: dvy13.mul_add(mqdt, qn.b0),
        b1: dvy02.mul_add(qdt, qn.b1),
        g0: dvx13.mul_add(qdt, qn.g0),
        g1: dvx02.mul_add(mqdt, qn.g1),
    };
    let am = qm.area();
    let inv = W::splat(1.0) / am;
    // Σ_a v_a b_a over the corners, with opposite corners' entries opposite.
    let l0 = qm.b0.mul_add(dvx02, qm.b1 * dvx13); // ∂vx/∂x · A
    let l1 = qm.g0.mul_add(dvx02, qm.g1 * dvx13); // ∂vx/∂y · A
    let l2 = qm.b0.mul_add(dvy02, qm.b1 * dvy13); // ∂vy/∂x · A
    let l3 = qm.g0.mul_add(dvy02, qm.g1 * dvy13); // ∂vy/∂y · A
    let (dxx, dyy) = (l0 * inv, l3 * inv);
    let dxy = (l1 + l2) * 0.5 * inv;
    let w = (l1 - l2) * 0.5 * inv;
    let d = dxx + dyy;
    let dneg = d.min(zero); // compression part of the divergence
    let an = qn.area();
    let reentrant = reentrant_corners(&cx, &cy);
    let mass = W::from_v(zb.mass);
    let inv_mass = W::from_v(zb.inv_mass);
    let ia = W::splat(1.0) / an;
    let rho_new = mass * ia;
    let v_new = an * inv_mass;

    // Artificial viscosity at n+½ (ρ and l² = A of the mid-step zone).
    let c_old = W::from_v(zb.c);
    let q = mass
        * inv
        * (am * (ph.cq * ph.cq) * dneg).mul_add(dneg, -(am.sqrt() * ph.cl * c_old * dneg));

    // Deviatoric stress: Jaumann trial, then the radial return of the yielding lanes.
    let g = mv(|m| m.g);
    let (sxx0, syy0, sxy0) = (W::from_v(zb.sxx), W::from_v(zb.syy), W::from_v(zb.sxy));
    let dm = d * (1.0 / 3.0);
    let g2 = g * 2.0 * dt;
    let (wdt, w2dt) = (w * dt, w * (2.0 * dt));
    let sxx = w2dt.mul_add(sxy0, g2.mul_add(dxx - dm, sxx0));
    let syy = (-w2dt).mul_add(sxy0, g2.mul_add(dyy - dm, syy0));
    let sxy = wdt.mul_add(syy0 - sxx0, g2.mul_add(dxy, sxy0));
    let szz = -(sxx + syy);
    let j2 = sxx.mul_add(sxx, syy.mul_add(syy, szz.mul_add(szz, sxy * 2.0 * sxy))) * 1.5;
    let has_g = g.gt(zero);
    let plastic = j2.gt(mv(|m| m.elastic_limit_sq));
    // Every lane, the spare ones too: they must stay copies of the row's last zone.
    let yielding = W::and(has_g, plastic);
    let mut flow = Flow {
        sxx: sxx.to_v(),
        syy: syy.to_v(),
        sxy: sxy.to_v(),
        eps_p: zb.eps_p,
        eps_pow: zb.eps_pow_n,
        log_rate: zb.log_rate_p,
        rate_ratio: zb.rate_ratio_p,
    };
    let not_converged = if W::any(yielding) {
        radial_return_lanes(
            &mk,
            same,
            W::mask(yielding),
            g.to_v(),
            dt,
            j2.to_v(),
            &mut flow,
        )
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
    let sxx = W::select(has_g, W::from_v(sxx), sxx0);
    let syy = W::select(has_g, W::from_v(syy), syy0);
    let sxy = W::select(has_g, W::from_v(sxy), sxy0);
    let de_dev = am
        * dt
        * inv_mass
        * ((sxx + sxx0) * 0.5).mul_add(dxx, ((syy + syy0) * 0.5).mul_add(dyy, (sxy + sxy0) * dxy));
    let de_hg = W::from_v(zb.hg_power) * dt * inv_mass;

    // Energy and pressure, exact for p = A(ρ) + B(ρ) e (Mie-Grüneisen,
    // `linear_in_e_lanes`).
    let dv = (an - W::from_v(zb.area)) * inv_mass;
    let ec = EosConsts {
        r0: mv(|m| m.eos_kernel.r0),
        k0: mv(|m| m.eos_kernel.k0),
        s: mv(|m| m.eos_kernel.s),
        gr0: mv(|m| m.eos_kernel.gr0),
        b: mv(|m| m.eos_kernel.b),
        half_inv_r0: mv(|m| m.eos_kernel.half_inv_r0),
    };
    let (eta, pa, pb, dpa, dpb) = linear_in_e_lanes(&ec, rho_new, v_new);
    let e0 = W::from_v(zb.e) + de_dev + de_hg;
    let p_old = W::from_v(zb.p);
    let e_free =
        (-((p_old + pa) * 0.5 + q)).mul_add(dv, e0) / (pb * 0.5).mul_add(dv, W::splat(1.0));
    let p_free = pb.mul_add(e_free, pa);
    let p_min = mv(|m| m.p_min);
    let cut = p_free.lt(p_min);
    let p = W::select(cut, p_min, p_free);
    let e = W::select(cut, (-((p_old + p_min) * 0.5 + q)).mul_add(dv, e0), e_free);

    // Sound speed and signal rate at the new state (1/l_min = longest diagonal / A).
    let cb2 = (p * pb * v_new)
        .mul_add(v_new, dpb.mul_add(e, dpa))
        .max(mv(|m| m.eos_kernel.c2_floor));
    let c2 = mv(|m| m.g4_3).mul_add(v_new, cb2);
    let cs = c2.sqrt();
    let ln_ = an.sqrt();
    let beta = (ln_ * (2.0 * ph.cq * ph.cq)).mul_add(-dneg, cs * ph.cl);
    // Longest diagonal² = 4 max(β1² + γ1², β0² + γ0²).
    let half_diag2 = qn
        .b1
        .mul_add(qn.b1, qn.g1 * qn.g1)
        .max(qn.b0.mul_add(qn.b0, qn.g0 * qn.g0));
    let rate = (beta + beta.mul_add(beta, c2).sqrt()) * (half_diag2.sqrt() * 2.0 * ia);

    // Corner forces for the next node update, f_a = −σ·b_a: stress part (opposite
    // corners opposite).
    let pq = p + q;
    let (txx, tyy, txy) = (sxx - pq, syy - pq, sxy);
    let fx0 = -txx.mul_add(qn.b0, txy * qn.g0);
    let fx1 = -txx.mul_add(qn.b1, txy * qn.g1);
    let fy0 = -txy.mul_add(qn.b0, tyy * qn.g0);
    let fy1 = -txy.mul_add(qn.b1, tyy * qn.g1);
    let mut fx = [fx0, fx1, -fx0, -fx1];
    let mut fy = [fy0, fy1, -fy0, -fy1];
    // Hourglass part (viscous Flanagan–Belytschko): γ = Γ − (Γ·x) b_x/A − (Γ·y) b_y/A
    // = [1 − u0, −1 − u1, 1 + u0, −1 + u1] with u_a = (Γ·x β_a + Γ·y γ_a)/A.
    let mut hg_power = zero;
    if ph.hourglass > 0.0 {
        let gx = cx[0] - cx[1] + cx[2] - cx[3];
        let gy = cy[0] - cy[1] + cy[2] - cy[3];
        let u0 = gx.mul_add(qn.b0, gy * qn.g0) * ia;
        let u1 = gx.mul_add(qn.b1, gy * qn.g1) * ia;
        let gam = [
            W::splat(1.0) - u0,
            W::splat(-1.0) - u1,
            u0 + 1.0,
            u1 + (-1.0),
        ];
        // Σ γ_a v_a = Γ·v − u0 (v0 − v2) − u1 (v1 − v3).
        let (mu0, mu1) = (-u0, -u1);
        let qx = mu1.mul_add(dvx13, mu0.mul_add(dvx02, cvx[0] - cvx[1] + cvx[2] - cvx[3]));
        let qy = mu1.mul_add(dvy13, mu0.mul_add(dvy02, cvy[0] - cvy[1] + cvy[2] - cvy[3]));
        let coef = rho_new * (0.25 * ph.hourglass) * cs * ln_;
        let (mcx, mcy) = (-(coef * qx), -(coef * qy));
        for a in 0..4 {
            fx[a] = mcx.mul_add(gam[a], fx[a]);
            fy[a] = mcy.mul_add(gam[a], fy[a]);
        }
        hg_power = coef * qx.mul_add(qx, qy * qy);
    }

    // Failures, before any store: whether there is one (`fine`), then, only if there
    // is, which lane fails and why, in the order the scalar update would meet them.
    let health = Health {
        am: am.to_v(),
        an: an.to_v(),
        eta: eta.to_v(),
        eta_max: mv(|m| m.eos_kernel.eta_max).to_v(),
        reentrant: reentrant.to_v(),
        e: e.to_v(),
        p: p.to_v(),
        sxx: sxx.to_v(),
        syy: syy.to_v(),
        sxy: sxy.to_v(),
    };
    let fine = !not_converged.iter().any(|&b| b) && fine(&health);
    for k in 0..if fine { 0 } else { n } {
        let (h, c) = (&health, health.checks());
        let reason = if !c.am_ok[k] {
            Some(if h.am.0[k].is_finite() {
                ZoneFailure::Inverted
            } else {
                ZoneFailure::NotFinite
            })
        } else if !c.an_ok[k] || !c.untangled[k] {
            Some(if h.an.0[k].is_finite() {
                ZoneFailure::Inverted
            } else {
                ZoneFailure::NotFinite
            })
        } else if not_converged[k] {
            Some(ZoneFailure::NotConverged)
        } else if !c.eos_ok[k] {
            Some(ZoneFailure::EosRange)
        } else if !c.finite[k] {
            Some(ZoneFailure::NotFinite)
        } else {
            None
        };
        if let Some(r) = reason {
            return Err((k, r));
        }
    }
    zb.area = health.an;
    zb.rho = rho_new.to_v();
    zb.e = health.e;
    zb.p = health.p;
    zb.q = q.to_v();
    zb.sxx = health.sxx;
    zb.syy = health.syy;
    zb.sxy = health.sxy;
    zb.eps_p = eps_p;
    zb.eps_pow_n = eps_pow;
    zb.log_rate_p = log_rate;
    zb.rate_ratio_p = rate_ratio;
    zb.c = cs.to_v();
    zb.hg_power = hg_power.to_v();
    zb.fx = fx.map(W::to_v);
    zb.fy = fy.map(W::to_v);
    Ok(rate.to_v())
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

/// The radial return of the `yielding` lanes ([`return_map_in`]): scales the trial
/// stress back to the yield surface, advances εp and `εp^n` (by the lanes' series where
/// one material fills them) and keeps the rate-dependent solution as the next warm
/// start. Returns the lanes whose iteration did not converge. Called out of line
/// ([`radial_return_lanes`]): inlined, it costs the elastic zones' path registers.
#[inline(always)]
fn radial_return<W: Lanes>(
    mk: &[&ZoneMaterial; LANES],
    same: bool,
    yielding: Mask,
    g: V,
    dt: f64,
    j2: V,
    f: &mut Flow,
) -> Mask {
    let zero = W::splat(0.0);
    let seq = W::from_v(j2).sqrt();
    let h = V::from_fn(|k| mk[k].hardening.stress(f.eps_p.0[k], f.eps_pow.0[k]));
    let rl = return_map_in::<W>(
        &each(|k| &mk[k].returns),
        same,
        yielding,
        ReturnTrial {
            seq: seq.to_v(),
            h,
            g,
            dt,
            log_rate: f.log_rate,
            rate_ratio: f.rate_ratio,
        },
    );
    let rate_ratio = W::from_v(rl.rate_ratio);
    let solved = rate_ratio.gt(zero);
    f.log_rate = W::select(solved, W::from_v(rl.log_rate), W::from_v(f.log_rate)).to_v();
    f.rate_ratio = W::select(solved, rate_ratio, W::from_v(f.rate_ratio)).to_v();
    let dep = W::from_v(rl.dep);
    let flowed = dep.gt(zero);
    let back = ((seq - W::from_v(g) * 3.0 * dep) / seq).max(zero);
    let scaled = |s: V| {
        let s = W::from_v(s);
        W::select(flowed, s * back, s).to_v()
    };
    f.sxx = scaled(f.sxx);
    f.syy = scaled(f.syy);
    f.sxy = scaled(f.sxy);
    let (flowed, dep) = (W::mask(flowed), dep.to_v());
    let (mut pow, direct) = if same {
        mk[0].hardening.advance_pow_lanes(f.eps_p, f.eps_pow, dep)
    } else {
        (V::splat(0.0), [true; LANES])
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
    if crate::solver::lanes::avx2_fma() {
        // SAFETY: `radial_return_avx2` only requires AVX2 and FMA, which this processor has
        // (checked just above).
        return unsafe { radial_return_avx2(mk, same, yielding, g, dt, j2, f) };
    }
    radial_return::<V>(mk, same, yielding, g, dt, j2, f)
}

/// [`radial_return`] compiled with AVX2 enabled, in AVX instructions.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn radial_return_avx2(
    mk: &[&ZoneMaterial; LANES],
    same: bool,
    yielding: Mask,
    g: V,
    dt: f64,
    j2: V,
    f: &mut Flow,
) -> Mask {
    radial_return::<super::lanes::avx::Y>(mk, same, yielding, g, dt, j2, f)
}

/// Update one row of zones between node rows `top` and `bot` (positions at `n+1`,
/// velocities at `n+½`), [`LANES`] zones per call of [`update_zones`]. Returns the
/// largest signal rate of the row, or the column and reason of the first failing zone.
///
/// On x86-64 processors with AVX2 and FMA the same kernel runs in AVX instructions (the
/// lane type [`super::lanes::avx::Y`], the [`Kernel`] `Avx2`: corners gathered by 4×4
/// transposes, the checks as packed compares). Rust never contracts `a·b + c` into a
/// fused multiply-add on its own: the kernel's fused multiply–adds are written out
/// ([`Lanes::mul_add`]: `vfmadd` in AVX, [`f64::mul_add`] lane by lane in the portable
/// build), the AVX instructions are the same IEEE operations lane by lane, and
/// division and square root are correctly rounded, so both builds give bit-identical
/// results (tested). The fused form rounds once where `a·b + c` rounds twice, and
/// shortens the dependency chains (the trial stress, the energy and pressure, the
/// sound speed, the corner and hourglass forces).
pub fn update_row(
    row: &mut [Zone4],
    top: &[Node],
    bot: &[Node],
    dt: f64,
    mats: &[ZoneMaterial],
    ph: &Physics,
) -> Result<f64, (usize, ZoneFailure)> {
    #[cfg(target_arch = "x86_64")]
    if crate::solver::lanes::avx2_fma() {
        // SAFETY: `update_row_avx2` only requires AVX2 and FMA, which this processor has
        // (checked just above).
        return unsafe { update_row_avx2(row, top, bot, dt, mats, ph) };
    }
    update_row_with(row, top, bot, dt, mats, ph, Portable)
}

/// [`update_row`] with the AVX2 [`Kernel`], compiled with AVX2 enabled.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn update_row_avx2(
    row: &mut [Zone4],
    top: &[Node],
    bot: &[Node],
    dt: f64,
    mats: &[ZoneMaterial],
    ph: &Physics,
) -> Result<f64, (usize, ZoneFailure)> {
    update_row_with(row, top, bot, dt, mats, ph, Avx2(()))
}

/// [`update_row`] with the kernel `kern`.
#[inline(always)]
fn update_row_with(
    row: &mut [Zone4],
    top: &[Node],
    bot: &[Node],
    dt: f64,
    mats: &[ZoneMaterial],
    ph: &Physics,
    kern: impl Kernel,
) -> Result<f64, (usize, ZoneFailure)> {
    let mut rmax = 0.0f64;
    let nx = top.len() - 1;
    for (j, block) in row.iter_mut().enumerate() {
        let i0 = j * LANES;
        let n = (nx - i0).min(LANES);
        let c = kern.corners(top, bot, i0, n);
        let rate = update_zones(block, n, &c, dt, mats, ph, kern).map_err(|(k, f)| (i0 + k, f))?;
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

/// Node update of one whole row that has no interface coupling (`zones` from zone row
/// `zrow0` on).
///
/// The interior columns (both neighbouring zone columns present) take a branch-free
/// path that sums the corner forces in the same order as [`gather`], so every node gets
/// the same bits either way; the two edge columns go through [`gather`].
pub fn node_row(l: &Layout, zones: &[Zone4], zrow0: usize, r: usize, row: &mut [Node], s: Steps) {
    #[cfg(target_arch = "x86_64")]
    if crate::solver::lanes::avx2_fma() {
        // SAFETY: `node_row_avx2` only requires AVX2 and FMA, which this processor has (checked
        // just above).
        return unsafe { node_row_avx2(l, zones, zrow0, r, row, s) };
    }
    node_row_with::<false>(l, zones, zrow0, r, row, s);
}

/// [`node_row`] compiled with AVX2 enabled, its interior blocks by [`node_block_avx2`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn node_row_avx2(l: &Layout, zones: &[Zone4], zrow0: usize, r: usize, row: &mut [Node], s: Steps) {
    node_row_with::<true>(l, zones, zrow0, r, row, s);
}

/// [`node_row`]; `AVX2`: the processor has AVX2.
#[inline(always)]
fn node_row_with<const AVX2: bool>(
    l: &Layout,
    zones: &[Zone4],
    zrow0: usize,
    r: usize,
    row: &mut [Node],
    s: Steps,
) {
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
    let empty: &[Zone4] = &[];
    match (below, above) {
        (Some(b), Some(a)) => node_interior::<true, true, AVX2>(b, a, row, nx, s),
        (Some(b), None) => node_interior::<true, false, AVX2>(b, empty, row, nx, s),
        (None, Some(a)) => node_interior::<false, true, AVX2>(empty, a, row, nx, s),
        (None, None) => {
            for n in row[1..nx].iter_mut() {
                advance_node(n, 0.0, 0.0, false, s);
            }
        }
    }
}

/// The interior nodes `1 .. nx` of a row, with the zone row below (`BELOW`) and/or
/// above (`ABOVE`), block by block so every corner force is read at a constant lane
/// (zone `i − 1` of lane 0 is lane 3 of the block before). The sums are those of
/// [`gather`], term for term. With `AVX2` (the processor has it) the blocks of four
/// interior nodes go through [`node_block_avx2`]; the first block (node 0 is an edge
/// node) and a partial last one take the lane loop here.
#[inline(always)]
fn node_interior<const BELOW: bool, const ABOVE: bool, const AVX2: bool>(
    below: &[Zone4],
    above: &[Zone4],
    row: &mut [Node],
    nx: usize,
    s: Steps,
) {
    // Blocks 1 .. full hold four interior nodes each.
    let full = (nx / LANES).max(1);
    let vector_blocks = if AVX2 && cfg!(target_arch = "x86_64") {
        1..full
    } else {
        1..1
    };
    for j in (0..nx.div_ceil(LANES)).filter(|j| !vector_blocks.contains(j)) {
        for k in 0..LANES {
            let i = j * LANES + k;
            if i == 0 || i >= nx {
                continue;
            }
            let (jp, kp) = if k == 0 {
                (j - 1, LANES - 1)
            } else {
                (j, k - 1)
            };
            let (mut fx, mut fy) = (0.0, 0.0);
            if BELOW {
                fx = fx + below[j].fx[0].0[k] + below[jp].fx[1].0[kp];
                fy = fy + below[j].fy[0].0[k] + below[jp].fy[1].0[kp];
            }
            if ABOVE {
                fx = fx + above[j].fx[3].0[k] + above[jp].fx[2].0[kp];
                fy = fy + above[j].fy[3].0[k] + above[jp].fy[2].0[kp];
            }
            advance_node(&mut row[i], fx, fy, false, s);
        }
    }
    #[cfg(target_arch = "x86_64")]
    for j in vector_blocks {
        let nodes: &mut [Node; LANES] = match (&mut row[j * LANES..(j + 1) * LANES]).try_into() {
            Ok(n) => n,
            Err(_) => unreachable!("a block of LANES nodes"),
        };
        // SAFETY: `vector_blocks` is non-empty only with `AVX2`: the processor has it.
        unsafe {
            node_block_avx2::<BELOW, ABOVE>(below.get(j - 1..=j), above.get(j - 1..=j), nodes, s)
        };
    }
}

/// The 4×4 transpose of four rows of four `f64`: element `j` of row `k` becomes element
/// `k` of row `j` (four nodes' leading fields into one vector per field, and back).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn transpose4_avx2(r: [std::arch::x86_64::__m256d; 4]) -> [std::arch::x86_64::__m256d; 4] {
    use std::arch::x86_64::{_mm256_permute2f128_pd, _mm256_unpackhi_pd, _mm256_unpacklo_pd};
    let t0 = _mm256_unpacklo_pd(r[0], r[1]); // r0[0] r1[0] r0[2] r1[2]
    let t1 = _mm256_unpackhi_pd(r[0], r[1]); // r0[1] r1[1] r0[3] r1[3]
    let t2 = _mm256_unpacklo_pd(r[2], r[3]);
    let t3 = _mm256_unpackhi_pd(r[2], r[3]);
    [
        _mm256_permute2f128_pd::<0x20>(t0, t2),
        _mm256_permute2f128_pd::<0x20>(t1, t3),
        _mm256_permute2f128_pd::<0x31>(t0, t2),
        _mm256_permute2f128_pd::<0x31>(t1, t3),
    ]
}

/// Four interior nodes `4j .. 4j + 4` of a row at once ([`node_interior`]), with AVX2:
/// the nodes' `(x, y, vx, vy)` and `(vcx, vcy, mass, 1/mass)` halves transposed into
/// lanes, the corner forces read as vectors (zone `i − 1` by a lane rotation), the
/// update of [`advance_node`] per lane, and the transpose back. `below` and `above`
/// hold blocks `j − 1` and `j` of the zone rows (`None` where there is no row).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn node_block_avx2<const BELOW: bool, const ABOVE: bool>(
    below: Option<&[Zone4]>,
    above: Option<&[Zone4]>,
    nodes: &mut [Node; LANES],
    s: Steps,
) {
    use std::arch::x86_64::{
        __m256d, _mm256_add_pd, _mm256_blend_pd, _mm256_load_pd, _mm256_loadu_pd, _mm256_mul_pd,
        _mm256_permute4x64_pd, _mm256_set1_pd, _mm256_setzero_pd, _mm256_store_pd,
    };
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn ld(v: &V) -> __m256d {
        // SAFETY: `v.0` holds four f64.
        unsafe { _mm256_loadu_pd(v.0.as_ptr()) }
    }
    // Lanes [p3, c0, c1, c2]: zone i − 1 of each lane, from this block `c` and the
    // previous one `p`.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    fn before(p: &V, c: &V) -> __m256d {
        _mm256_blend_pd::<0b0001>(
            _mm256_permute4x64_pd::<0b10_01_00_11>(ld(c)),
            _mm256_permute4x64_pd::<0b10_01_00_11>(ld(p)),
        )
    }
    const _: () = assert!(std::mem::size_of::<Node>() == 64 && LANES == 4);
    let zero = _mm256_setzero_pd();
    let (mut fx, mut fy) = (zero, zero);
    if let (true, Some([p, c])) = (BELOW, below) {
        fx = _mm256_add_pd(_mm256_add_pd(fx, ld(&c.fx[0])), before(&p.fx[1], &c.fx[1]));
        fy = _mm256_add_pd(_mm256_add_pd(fy, ld(&c.fy[0])), before(&p.fy[1], &c.fy[1]));
    }
    if let (true, Some([p, c])) = (ABOVE, above) {
        fx = _mm256_add_pd(_mm256_add_pd(fx, ld(&c.fx[3])), before(&p.fx[2], &c.fx[2]));
        fy = _mm256_add_pd(_mm256_add_pd(fy, ld(&c.fy[3])), before(&p.fy[2], &c.fy[2]));
    }
    let base = nodes.as_mut_ptr().cast::<f64>();
    // SAFETY: four 64-byte aligned `repr(C)` nodes of eight f64 each, read and written
    // through a pointer to the whole array.
    let (lo, hi) = unsafe {
        (
            transpose4_avx2([0, 1, 2, 3].map(|k| _mm256_load_pd(base.add(8 * k)))),
            transpose4_avx2([0, 1, 2, 3].map(|k| _mm256_load_pd(base.add(8 * k + 4)))),
        )
    };
    let [x, y, vx, vy] = lo;
    let [_, _, mass, inv_mass] = hi;
    // advance_node with fix_x = false, operation for operation.
    let dtn = _mm256_set1_pd(0.5 * (s.prev + s.next));
    let half_prev = _mm256_set1_pd(0.5 * s.prev);
    let next = _mm256_set1_pd(s.next);
    let ax = _mm256_mul_pd(fx, inv_mass);
    let ay = _mm256_mul_pd(fy, inv_mass);
    let vcx = _mm256_add_pd(vx, _mm256_mul_pd(half_prev, ax));
    let vcy = _mm256_add_pd(vy, _mm256_mul_pd(half_prev, ay));
    let vx = _mm256_add_pd(vx, _mm256_mul_pd(ax, dtn));
    let vy = _mm256_add_pd(vy, _mm256_mul_pd(ay, dtn));
    let x = _mm256_add_pd(x, _mm256_mul_pd(vx, next));
    let y = _mm256_add_pd(y, _mm256_mul_pd(vy, next));
    let lo = transpose4_avx2([x, y, vx, vy]);
    let hi = transpose4_avx2([vcx, vcy, mass, inv_mass]);
    for k in 0..LANES {
        // SAFETY: as for the loads.
        unsafe {
            _mm256_store_pd(base.add(8 * k), lo[k]);
            _mm256_store_pd(base.add(8 * k + 4), hi[k]);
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
        let ra = update_row_with(a.blocks_mut(), &top, &bot, 1e-8, &[m], &PH, Portable).unwrap();
        assert!(
            (0..nx).any(|i| a.get(0, i).eps_p > 0.0),
            "the test must exercise plasticity"
        );
        let mut b = row.clone();
        let rb = update_row(b.blocks_mut(), &top, &bot, 1e-8, &[m], &PH).unwrap();
        assert_eq!(ra.to_bits(), rb.to_bits());
        let bits = |z: &Zone| {
            [
                z.e, z.p, z.q, z.sxx, z.syy, z.sxy, z.eps_p, z.c, z.fx[0], z.fx[1], z.fx[2],
                z.fx[3], z.fy[0], z.fy[1], z.fy[2], z.fy[3], z.hg_power,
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
    fn packed_health_check_agrees_with_lanes() {
        // Each check failing in one lane, and values at the edges of each test: the
        // AVX2 check must accept and reject exactly what the lane-wise one does.
        let ok = Health {
            am: V::splat(1e-8),
            an: V::splat(1e-8),
            eta: V::splat(0.1),
            eta_max: V::splat(0.5),
            reentrant: V::splat(1.0),
            e: V::splat(-3.0),
            p: V::splat(-0.0),
            sxx: V::splat(1e9),
            syy: V::splat(f64::MAX),
            sxy: V::splat(f64::MIN_POSITIVE),
        };
        let bad = [
            0.0,
            -0.0,
            -1e-30,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut cases = vec![ok];
        for k in 0..LANES {
            for &x in &bad {
                let lane = |v: V| {
                    let mut v = v;
                    v.0[k] = x;
                    v
                };
                cases.push(Health {
                    am: lane(ok.am),
                    ..ok
                });
                cases.push(Health {
                    an: lane(ok.an),
                    ..ok
                });
                cases.push(Health {
                    e: lane(ok.e),
                    ..ok
                });
                cases.push(Health {
                    p: lane(ok.p),
                    ..ok
                });
                cases.push(Health {
                    sxx: lane(ok.sxx),
                    ..ok
                });
                cases.push(Health {
                    syy: lane(ok.syy),
                    ..ok
                });
                cases.push(Health {
                    sxy: lane(ok.sxy),
                    ..ok
                });
                cases.push(Health {
                    eta: lane(ok.eta),
                    ..ok
                });
            }
            for x in [0.5, 0.6, f64::NAN] {
                let mut eta = ok.eta;
                eta.0[k] = x;
                cases.push(Health { eta, ..ok });
            }
            for x in [1.0, 2.0, 4.0] {
                let mut reentrant = ok.reentrant;
                reentrant.0[k] = x;
                cases.push(Health { reentrant, ..ok });
            }
        }
        let mut rejected = 0;
        for h in &cases {
            let want = h.fine();
            rejected += usize::from(!want);
            #[cfg(target_arch = "x86_64")]
            if crate::solver::lanes::avx2_fma() {
                // SAFETY: the processor has AVX2 and FMA (checked just above).
                assert_eq!(unsafe { h.fine_avx2() }, want);
            }
        }
        // Accepted per lane, by hand: +∞ area (2 cases: finiteness is checked on the
        // state), a zero or tiny state value (3 values × 5 fields), η of 0, −0, −1e-30 or
        // −∞ (4), one re-entrant corner (1): 22; and the good case.
        assert!(ok.fine());
        assert_eq!(rejected, cases.len() - 1 - 22 * LANES);
    }

    #[test]
    fn node_row_fast_path_equals_gather() {
        // Random corner forces on two zone rows; every node of the row between them
        // must get exactly the bits of `gather` + `advance_node`.
        // 13 columns: a first block with the edge node, two full interior blocks (the
        // AVX2 path where the processor has it) and a partial last block.
        let l = Layout {
            nx: 13,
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
                // The portable build (what runs without AVX2) gives the same bits.
                let mut portable = vec![node; l.ncols()];
                node_row_with::<false>(&l, zones, 0, r, &mut portable, s);
                for (i, (n, p)) in row.iter().zip(&portable).enumerate() {
                    assert_eq!(
                        [n.x, n.y, n.vx, n.vy, n.vcx, n.vcy].map(f64::to_bits),
                        [p.x, p.y, p.vx, p.vy, p.vcx, p.vcy].map(f64::to_bits),
                        "row {r} column {i}"
                    );
                }
                for (i, n) in row.iter().enumerate() {
                    let mut want = node;
                    let (fx, fy) = gather(&l, zones, 0, r, i);
                    advance_node(&mut want, fx, fy, !periodic && (i == 0 || i == l.nx), s);
                    let bits = |n: &Node| {
                        [n.x, n.y, n.vx, n.vy, n.vcx, n.vcy, n.mass, n.inv_mass].map(f64::to_bits)
                    };
                    assert_eq!(bits(n), bits(&want), "row {r} column {i}");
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
