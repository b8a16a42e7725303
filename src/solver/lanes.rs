//! A fixed-width bundle of `f64` lanes for the zone kernel: the kernel updates
//! [`LANES`] zones at once with element-wise arithmetic. Updating several independent
//! zones in one instruction stream is what lets their long-latency divisions and square
//! roots overlap. Each lane is exactly the scalar IEEE arithmetic, so a zone's result
//! does not depend on which zones share its call.
//!
//! The kernel is written once over the [`Lanes`] trait, which two types implement:
//! [`V`], a portable `[f64; 4]` whose element-wise loops the compiler may vectorize, and
//! on x86-64 [`avx::Y`], one AVX register operated on by explicit instructions
//! (`std::arch`). The compiler's vectorizer split parts of the kernel into scalar and
//! two-lane pieces and kept flags as bytes; `Y` keeps every value and flag in a
//! register, which cut the instructions per zone-step by a third. `Y` is used only by
//! the AVX2 build of the kernel, chosen at run time; both give the same bits (tested).
//!
//! Branch-free selects replace the scalar kernel's `if`s; comparisons give flags
//! ([`Mask`] for `V`).

use std::ops::{Add, Div, Mul, Neg, Sub};

/// Zones per kernel call.
pub const LANES: usize = 4;

const _: () = assert!(LANES == 4, "`each` spells out four lanes");

/// `[f(0), f(1), f(2), f(3)]`: one value per lane, spelled out so it is always inlined
/// (`std::array::from_fn` is not, inside a `target_feature` function).
#[inline(always)]
pub fn each<T>(mut f: impl FnMut(usize) -> T) -> [T; LANES] {
    [f(0), f(1), f(2), f(3)]
}

/// `[f(0), f(1), f(2), f(3)]` over a zone's four corners, always inlined.
#[inline(always)]
pub fn corners4<T>(mut f: impl FnMut(usize) -> T) -> [T; 4] {
    [f(0), f(1), f(2), f(3)]
}

/// One `f64` per lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct V(pub [f64; LANES]);

/// The arithmetic `f64` and [`V`] share, for a formula written once for one zone and
/// for the kernel's lanes (each lane is exactly the scalar IEEE arithmetic, so both give
/// the same bits).
pub trait Lane:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    /// `x` (in every lane).
    fn splat(x: f64) -> Self;
    /// The larger (per lane; `o` where either is NaN).
    fn max(self, o: Self) -> Self;
}

impl Lane for f64 {
    #[inline(always)]
    fn splat(x: f64) -> f64 {
        x
    }

    #[inline(always)]
    fn max(self, o: f64) -> f64 {
        if self > o {
            self
        } else {
            o
        }
    }
}

impl Lane for V {
    #[inline(always)]
    fn splat(x: f64) -> V {
        V::splat(x)
    }

    #[inline(always)]
    fn max(self, o: V) -> V {
        V::max(self, o)
    }
}

/// One flag per lane.
pub type Mask = [bool; LANES];

/// The lane arithmetic of the zone kernel ([`super::step::update_zones`]), which is
/// written once over this trait: [`V`] (portable, one `f64` array, left to the
/// compiler's vectorizer) and, on x86-64, [`avx::Y`] (one AVX register, explicit
/// instructions). Every operation is the scalar IEEE operation per lane, so both give
/// the same bits.
pub trait Lanes:
    Lane
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
    /// One flag per lane.
    type M: Copy;
    /// From the lanes of `v`.
    fn from_v(v: V) -> Self;
    /// The lanes as a [`V`].
    fn to_v(self) -> V;
    /// Smaller of the two per lane (`o` where either is NaN).
    fn min(self, o: Self) -> Self;
    /// Square root per lane.
    fn sqrt(self) -> Self;
    /// `self · a + b` per lane, rounded once (IEEE fused multiply–add, as
    /// [`f64::mul_add`]).
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// `self > o` per lane (false where either is NaN).
    fn gt(self, o: Self) -> Self::M;
    /// `self < o` per lane (false where either is NaN).
    fn lt(self, o: Self) -> Self::M;
    /// 1 where `self <= o`, else 0 (0 where either is NaN).
    fn le_count(self, o: Self) -> Self;
    /// `a` where `m`, else `b`.
    fn select(m: Self::M, a: Self, b: Self) -> Self;
    /// Both flags.
    fn and(a: Self::M, b: Self::M) -> Self::M;
    /// Any flag set.
    fn any(m: Self::M) -> bool;
    /// The flags as a [`Mask`].
    fn mask(m: Self::M) -> Mask;
    /// Flags from a [`Mask`].
    fn from_mask(m: Mask) -> Self::M;
    /// Either flag.
    fn or(a: Self::M, b: Self::M) -> Self::M;
    /// The flag negated.
    fn not(a: Self::M) -> Self::M;
    /// `self <= o` per lane (false where either is NaN).
    fn le(self, o: Self) -> Self::M;
    /// Lanes that are NaN.
    fn is_nan(self) -> Self::M;
    /// Lanes that are finite.
    fn is_finite(self) -> Self::M;
    /// Absolute value per lane.
    fn abs(self) -> Self;
    /// `2^k` from `t = k + 1.5·2^52` (an integer `k` held in the low mantissa bits):
    /// the exponent bits `(bits(t) + 1023) << 52`, wrapping.
    fn pow2_from_shifted(t: Self) -> Self;
    /// `e^x` per lane ([`exp_lanes`]).
    #[inline(always)]
    fn exp(self) -> Self {
        exp_lanes(self)
    }
}

/// `e^x` per lane, within two units in the last place (Cody–Waite reduction
/// `x = k ln2 + r`, `|r| ≤ ½ ln2`, with `ln2` split in two; Taylor series of `e^r` to
/// degree 13, whose truncation is below `4e-18`, by Horner's scheme in fused
/// multiply–adds; `2^k` built in the exponent bits).
/// Lanes with `|x| > 708` or NaN take [`f64::exp`]. One code for every lane type, so
/// they give the same bits.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lanes are indexed alike across arrays
pub fn exp_lanes<W: Lanes>(x_in: W) -> W {
    // 1.5·2^52: adding it rounds to an integer, which lands in the low mantissa bits.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    // ln 2 = LN2_HI + LN2_LO, LN2_HI with 21 trailing zero bits (k·LN2_HI is exact).
    const LN2_HI: f64 = 0.693_147_180_369_123_8;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    // 1/k!, k = 2..=13.
    const INV_FACT: [f64; 12] = [
        0.5,
        0.166_666_666_666_666_66,
        0.041_666_666_666_666_664,
        0.008_333_333_333_333_333,
        0.001_388_888_888_888_889,
        0.000_198_412_698_412_698_4,
        2.480_158_730_158_73e-5,
        2.755_731_922_398_589_3e-6,
        2.755_731_922_398_589e-7,
        2.505_210_838_544_172e-8,
        2.087_675_698_786_81e-9,
        1.605_904_383_682_161_3e-10,
    ];
    let outside = W::or(x_in.is_nan(), x_in.abs().gt(W::splat(708.0)));
    let x = W::select(outside, W::splat(0.0), x_in);
    let t = x * LOG2E + SHIFT;
    let kf = t - SHIFT;
    let r = (x - kf * LN2_HI) - kf * LN2_LO;
    // Horner's scheme in fused multiply–adds.
    let mut p = r.mul_add(W::splat(INV_FACT[11]), W::splat(INV_FACT[10]));
    for &c in INV_FACT[..10].iter().rev() {
        p = p.mul_add(r, W::splat(c));
    }
    let one = W::splat(1.0);
    p = p.mul_add(r, one).mul_add(r, one);
    let mut e = p * W::pow2_from_shifted(t);
    if W::any(outside) {
        let (out, xs) = (W::mask(outside), x_in.to_v());
        let mut ev = e.to_v();
        for k in 0..LANES {
            if out[k] {
                ev.0[k] = xs.0[k].exp();
            }
        }
        e = W::from_v(ev);
    }
    e
}

impl Lanes for V {
    type M = Mask;

    #[inline(always)]
    fn from_v(v: V) -> V {
        v
    }

    #[inline(always)]
    fn to_v(self) -> V {
        self
    }

    #[inline(always)]
    fn min(self, o: V) -> V {
        V::min(self, o)
    }

    #[inline(always)]
    fn sqrt(self) -> V {
        V::sqrt(self)
    }

    #[inline(always)]
    fn mul_add(self, a: V, b: V) -> V {
        V::from_fn(|k| self.0[k].mul_add(a.0[k], b.0[k]))
    }

    #[inline(always)]
    fn gt(self, o: V) -> Mask {
        V::gt(self, o)
    }

    #[inline(always)]
    fn lt(self, o: V) -> Mask {
        V::lt(self, o)
    }

    #[inline(always)]
    fn le_count(self, o: V) -> V {
        V::le_count(self, o)
    }

    #[inline(always)]
    fn select(m: Mask, a: V, b: V) -> V {
        V::select(m, a, b)
    }

    #[inline(always)]
    fn and(a: Mask, b: Mask) -> Mask {
        each(|k| a[k] && b[k])
    }

    #[inline(always)]
    fn any(m: Mask) -> bool {
        m.iter().any(|&b| b)
    }

    #[inline(always)]
    fn mask(m: Mask) -> Mask {
        m
    }

    #[inline(always)]
    fn from_mask(m: Mask) -> Mask {
        m
    }

    #[inline(always)]
    fn or(a: Mask, b: Mask) -> Mask {
        each(|k| a[k] || b[k])
    }

    #[inline(always)]
    fn not(a: Mask) -> Mask {
        each(|k| !a[k])
    }

    #[inline(always)]
    fn le(self, o: V) -> Mask {
        V::le(self, o)
    }

    #[inline(always)]
    fn is_nan(self) -> Mask {
        self.test(self, |a, _| a.is_nan())
    }

    #[inline(always)]
    fn is_finite(self) -> Mask {
        self.finite()
    }

    #[inline(always)]
    fn abs(self) -> V {
        V::abs(self)
    }

    #[inline(always)]
    fn pow2_from_shifted(t: V) -> V {
        V(each(|k| {
            f64::from_bits(t.0[k].to_bits().wrapping_add(1023) << 52)
        }))
    }
}

/// Whether this processor runs the AVX2 builds of the kernels ([`avx::Y`]): AVX2 and FMA
/// (every x86-64 processor with AVX2 since 2013 has both).
#[cfg(target_arch = "x86_64")]
#[inline]
pub fn avx2_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// [`Lanes`] in one AVX register.
#[cfg(target_arch = "x86_64")]
pub mod avx {
    use super::{Lane, Lanes, Mask, V};
    use std::arch::x86_64::{
        __m256d, _mm256_add_epi64, _mm256_add_pd, _mm256_and_pd, _mm256_andnot_pd,
        _mm256_blendv_pd, _mm256_castpd_si256, _mm256_castsi256_pd, _mm256_cmp_pd, _mm256_div_pd,
        _mm256_fmadd_pd, _mm256_loadu_pd, _mm256_max_pd, _mm256_min_pd, _mm256_movemask_pd,
        _mm256_mul_pd, _mm256_or_pd, _mm256_set1_epi64x, _mm256_set1_pd, _mm256_set_epi64x,
        _mm256_slli_epi64, _mm256_sqrt_pd, _mm256_storeu_pd, _mm256_sub_pd, _mm256_xor_pd,
        _CMP_GT_OQ, _CMP_LE_OQ, _CMP_LT_OQ, _CMP_UNORD_Q,
    };
    use std::ops::{Add, Div, Mul, Neg, Sub};

    /// Four `f64` lanes in an AVX register.
    ///
    /// Only the AVX2 build of the zone kernel makes these: it runs after
    /// [`super::avx2_fma`], and the operations (`#[inline(always)]`) are
    /// compiled into it. Making one anywhere else is a bug (checked in debug builds).
    #[derive(Debug, Clone, Copy)]
    pub struct Y(__m256d);

    /// Four lane flags: all bits set (true) or clear, as AVX compares give them.
    #[derive(Debug, Clone, Copy)]
    pub struct YMask(__m256d);

    #[inline(always)]
    fn avx_present() {
        debug_assert!(super::avx2_fma());
    }

    macro_rules! avx_binop {
        ($tr:ident, $f:ident, $intr:ident) => {
            impl $tr for Y {
                type Output = Y;
                #[inline(always)]
                fn $f(self, o: Y) -> Y {
                    // SAFETY: a `Y` exists only where the processor has AVX2 (see `Y`).
                    Y(unsafe { $intr(self.0, o.0) })
                }
            }
            impl $tr<f64> for Y {
                type Output = Y;
                #[inline(always)]
                fn $f(self, o: f64) -> Y {
                    self.$f(Y::splat(o))
                }
            }
        };
    }
    avx_binop!(Add, add, _mm256_add_pd);
    avx_binop!(Sub, sub, _mm256_sub_pd);
    avx_binop!(Mul, mul, _mm256_mul_pd);
    avx_binop!(Div, div, _mm256_div_pd);

    impl Neg for Y {
        type Output = Y;
        #[inline(always)]
        fn neg(self) -> Y {
            // SAFETY: as for the arithmetic. Flipping the sign bit is `-x` exactly.
            Y(unsafe { _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)) })
        }
    }

    impl Lane for Y {
        #[inline(always)]
        fn splat(x: f64) -> Y {
            avx_present();
            // SAFETY: see `Y`.
            Y(unsafe { _mm256_set1_pd(x) })
        }

        #[inline(always)]
        fn max(self, o: Y) -> Y {
            // SAFETY: see `Y`. `maxpd` is `a > b ? a : b`, as `V::max`.
            Y(unsafe { _mm256_max_pd(self.0, o.0) })
        }
    }

    impl Lanes for Y {
        type M = YMask;

        #[inline(always)]
        fn from_v(v: V) -> Y {
            avx_present();
            // SAFETY: see `Y`; `v.0` holds four f64.
            Y(unsafe { _mm256_loadu_pd(v.0.as_ptr()) })
        }

        #[inline(always)]
        fn to_v(self) -> V {
            let mut v = V::splat(0.0);
            // SAFETY: see `Y`; `v.0` holds four f64.
            unsafe { _mm256_storeu_pd(v.0.as_mut_ptr(), self.0) };
            v
        }

        #[inline(always)]
        fn min(self, o: Y) -> Y {
            // SAFETY: see `Y`. `minpd` is `a < b ? a : b`, as `V::min`.
            Y(unsafe { _mm256_min_pd(self.0, o.0) })
        }

        #[inline(always)]
        fn sqrt(self) -> Y {
            // SAFETY: see `Y`. Correctly rounded, as `f64::sqrt`.
            Y(unsafe { _mm256_sqrt_pd(self.0) })
        }

        #[inline(always)]
        fn mul_add(self, a: Y, b: Y) -> Y {
            // SAFETY: see `Y`. One rounding, as `f64::mul_add`.
            Y(unsafe { _mm256_fmadd_pd(self.0, a.0, b.0) })
        }

        #[inline(always)]
        fn gt(self, o: Y) -> YMask {
            // SAFETY: see `Y`. Ordered compare: false where either is NaN.
            YMask(unsafe { _mm256_cmp_pd::<_CMP_GT_OQ>(self.0, o.0) })
        }

        #[inline(always)]
        fn lt(self, o: Y) -> YMask {
            // SAFETY: see `Y`.
            YMask(unsafe { _mm256_cmp_pd::<_CMP_LT_OQ>(self.0, o.0) })
        }

        #[inline(always)]
        fn le_count(self, o: Y) -> Y {
            // SAFETY: see `Y`. The all-ones lanes of the compare keep 1.0, the others 0.
            Y(unsafe {
                _mm256_and_pd(
                    _mm256_cmp_pd::<_CMP_LE_OQ>(self.0, o.0),
                    _mm256_set1_pd(1.0),
                )
            })
        }

        #[inline(always)]
        fn select(m: YMask, a: Y, b: Y) -> Y {
            // SAFETY: see `Y`. `blendvpd` takes `a` where the flag's sign bit is set.
            Y(unsafe { _mm256_blendv_pd(b.0, a.0, m.0) })
        }

        #[inline(always)]
        fn and(a: YMask, b: YMask) -> YMask {
            // SAFETY: see `Y`.
            YMask(unsafe { _mm256_and_pd(a.0, b.0) })
        }

        #[inline(always)]
        fn any(m: YMask) -> bool {
            // SAFETY: see `Y`.
            unsafe { _mm256_movemask_pd(m.0) != 0 }
        }

        #[inline(always)]
        fn mask(m: YMask) -> Mask {
            // SAFETY: see `Y`.
            let bits = unsafe { _mm256_movemask_pd(m.0) };
            [bits & 1 != 0, bits & 2 != 0, bits & 4 != 0, bits & 8 != 0]
        }

        #[inline(always)]
        fn from_mask(m: Mask) -> YMask {
            let f = |b: bool| -i64::from(b);
            // SAFETY: see `Y`. `set_epi64x` takes the lanes last first.
            YMask(unsafe {
                _mm256_castsi256_pd(_mm256_set_epi64x(f(m[3]), f(m[2]), f(m[1]), f(m[0])))
            })
        }

        #[inline(always)]
        fn or(a: YMask, b: YMask) -> YMask {
            // SAFETY: see `Y`.
            YMask(unsafe { _mm256_or_pd(a.0, b.0) })
        }

        #[inline(always)]
        fn not(a: YMask) -> YMask {
            // SAFETY: see `Y`.
            YMask(unsafe { _mm256_xor_pd(a.0, _mm256_castsi256_pd(_mm256_set1_epi64x(-1))) })
        }

        #[inline(always)]
        fn le(self, o: Y) -> YMask {
            // SAFETY: see `Y`.
            YMask(unsafe { _mm256_cmp_pd::<_CMP_LE_OQ>(self.0, o.0) })
        }

        #[inline(always)]
        fn is_nan(self) -> YMask {
            // SAFETY: see `Y`. Unordered with itself exactly where NaN.
            YMask(unsafe { _mm256_cmp_pd::<_CMP_UNORD_Q>(self.0, self.0) })
        }

        #[inline(always)]
        fn is_finite(self) -> YMask {
            // SAFETY: see `Y`. |x| < ∞ is false for ±∞ and NaN.
            YMask(unsafe {
                _mm256_cmp_pd::<_CMP_LT_OQ>(self.abs().0, _mm256_set1_pd(f64::INFINITY))
            })
        }

        #[inline(always)]
        fn abs(self) -> Y {
            // SAFETY: see `Y`. Clearing the sign bit is `f64::abs` exactly.
            Y(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
        }

        #[inline(always)]
        fn pow2_from_shifted(t: Y) -> Y {
            // SAFETY: see `Y` (AVX2 has the 64-bit integer lanes).
            Y(unsafe {
                let bits = _mm256_add_epi64(_mm256_castpd_si256(t.0), _mm256_set1_epi64x(1023));
                _mm256_castsi256_pd(_mm256_slli_epi64::<52>(bits))
            })
        }
    }
}

impl V {
    /// All lanes `x`.
    #[inline(always)]
    pub fn splat(x: f64) -> V {
        V([x; LANES])
    }

    /// Lane `k` from `f(k)`.
    #[inline(always)]
    pub fn from_fn(f: impl FnMut(usize) -> f64) -> V {
        V(each(f))
    }

    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> V {
        V(each(|k| f(self.0[k])))
    }

    #[inline(always)]
    fn zip(self, o: V, f: impl Fn(f64, f64) -> f64) -> V {
        V(each(|k| f(self.0[k], o.0[k])))
    }

    #[inline(always)]
    fn test(self, o: V, f: impl Fn(f64, f64) -> bool) -> Mask {
        each(|k| f(self.0[k], o.0[k]))
    }

    /// Square root per lane.
    #[inline(always)]
    pub fn sqrt(self) -> V {
        self.map(f64::sqrt)
    }

    /// Larger of the two per lane (`o` where either is NaN, like `maxpd`).
    #[inline(always)]
    pub fn max(self, o: V) -> V {
        self.zip(o, |a, b| if a > b { a } else { b })
    }

    /// Smaller of the two per lane (`o` where either is NaN, like `minpd`).
    #[inline(always)]
    pub fn min(self, o: V) -> V {
        self.zip(o, |a, b| if a < b { a } else { b })
    }

    /// `a` where `m`, else `b`.
    #[inline(always)]
    pub fn select(m: Mask, a: V, b: V) -> V {
        V(each(|k| if m[k] { a.0[k] } else { b.0[k] }))
    }

    /// `self < o` per lane.
    #[inline(always)]
    pub fn lt(self, o: V) -> Mask {
        self.test(o, |a, b| a < b)
    }

    /// `self > o` per lane.
    #[inline(always)]
    pub fn gt(self, o: V) -> Mask {
        self.test(o, |a, b| a > b)
    }

    /// `self <= o` per lane (false where either is NaN).
    #[inline(always)]
    pub fn le(self, o: V) -> Mask {
        self.test(o, |a, b| a <= b)
    }

    /// Absolute value per lane.
    #[inline(always)]
    pub fn abs(self) -> V {
        self.map(f64::abs)
    }

    /// `e^x` per lane ([`exp_lanes`]).
    #[inline(always)]
    pub fn exp(self) -> V {
        exp_lanes(self)
    }

    /// Lanes that are finite.
    #[inline(always)]
    pub fn finite(self) -> Mask {
        self.test(self, |a, _| a.is_finite())
    }

    /// 1 where `self <= o`, else 0 (0 where either is NaN): a flag that sums.
    #[inline(always)]
    pub fn le_count(self, o: V) -> V {
        self.zip(o, |a, b| if a <= b { 1.0 } else { 0.0 })
    }
}

macro_rules! binop {
    ($tr:ident, $f:ident, $op:tt) => {
        impl $tr for V {
            type Output = V;
            #[inline(always)]
            fn $f(self, o: V) -> V {
                self.zip(o, |a, b| a $op b)
            }
        }
        impl $tr<f64> for V {
            type Output = V;
            #[inline(always)]
            fn $f(self, o: f64) -> V {
                self.map(|a| a $op o)
            }
        }
        impl $tr<V> for f64 {
            type Output = V;
            #[inline(always)]
            fn $f(self, o: V) -> V {
                o.map(|b| self $op b)
            }
        }
    };
}
binop!(Add, add, +);
binop!(Sub, sub, -);
binop!(Mul, mul, *);
binop!(Div, div, /);

impl Neg for V {
    type Output = V;
    #[inline(always)]
    fn neg(self) -> V {
        self.map(|a| -a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx_lanes_give_the_portable_bits() {
        use super::avx::Y;
        if !crate::solver::lanes::avx2_fma() {
            return;
        }
        fn ops<W: Lanes>(a: V, b: V) -> ([V; 10], [Mask; 7]) {
            let (x, y) = (W::from_v(a), W::from_v(b));
            let vals = [
                x + y * 3.0 - x / y,
                -x * (y - 1.5),
                x.sqrt(),
                x.min(y),
                x.max(y),
                x.abs(),
                (x * 1e-2).exp(),
                x.le_count(y),
                W::select(x.lt(y), x, y),
                x.mul_add(y, x * 0.5),
            ]
            .map(W::to_v);
            let masks = [
                x.gt(y),
                x.lt(y),
                x.le(y),
                x.is_nan(),
                x.is_finite(),
                W::or(W::and(x.gt(y), y.is_finite()), W::not(x.le(y))),
                W::from_mask([true, false, false, true]),
            ]
            .map(W::mask);
            (vals, masks)
        }
        // The multiply–add rounds once: (1 + 2⁻³⁰)(1 − 2⁻³⁰) − 1 = −2⁻⁶⁰ exactly, where
        // the product alone rounds to 1.
        fn fused<W: Lanes>() -> V {
            let (a, b) = (1.0 + 2f64.powi(-30), 1.0 - 2f64.powi(-30));
            W::splat(a).mul_add(W::splat(b), W::splat(-1.0)).to_v()
        }
        assert_eq!(fused::<V>(), V::splat(-(2f64.powi(-60))));
        assert_eq!(fused::<Y>(), V::splat(-(2f64.powi(-60))));
        let special = [
            0.0,
            -0.0,
            1.0,
            -2.5,
            1e300,
            -1e-310,
            f64::NAN,
            f64::INFINITY,
        ];
        let mut n = 0;
        for (i, &p) in special.iter().enumerate() {
            for (j, &q) in special.iter().enumerate() {
                let a = V([p, q, 0.1 * i as f64 - 0.3, 7e4 * (j as f64 + 1.0)]);
                let b = V([q, p, 1e-3 * j as f64, -3e4 * i as f64]);
                let (pv, pm) = ops::<V>(a, b);
                let (yv, ym) = ops::<Y>(a, b);
                // Bit for bit, except that a NaN is any NaN (neither Rust nor the
                // processor fixes a NaN result's sign and payload; the kernel stops on
                // any NaN).
                let bits = |v: &V| v.0.map(|x| if x.is_nan() { u64::MAX } else { x.to_bits() });
                for (u, w) in pv.iter().zip(&yv) {
                    assert_eq!(bits(u), bits(w), "{a:?} {b:?}");
                }
                assert_eq!(pm, ym, "{a:?} {b:?}");
                n += 1;
            }
        }
        assert_eq!(n, 64);
    }

    #[test]
    fn lanes_match_scalar_arithmetic() {
        let a = V::from_fn(|k| 1.0 + k as f64);
        let b = V::splat(3.0);
        let r = (a * b - a / b).sqrt() + (-a).max(b);
        for k in 0..LANES {
            let x = 1.0 + k as f64;
            assert_eq!(r.0[k], (x * 3.0 - x / 3.0).sqrt() + (-x).max(3.0));
        }
        let m = a.lt(b);
        let s = V::select(m, a, b);
        for (k, (&mk, &sk)) in m.iter().zip(s.0.iter()).enumerate() {
            assert_eq!(mk, (1.0 + k as f64) < 3.0);
            assert_eq!(sk, if mk { a.0[k] } else { 3.0 });
        }
    }

    #[test]
    fn exp_is_within_two_ulp_of_the_library() {
        // Against f64::exp (glibc's is correctly rounded to < 1 ulp): 2 ulp of the
        // lanes' error plus 1 of the reference, relative to the value.
        let tol = 3.0 * f64::EPSILON;
        let mut worst: f64 = 0.0;
        let n = 200_000;
        for i in 0..n {
            // Dense near 0 (the radial return's ξ), then the whole range.
            let x = if i % 2 == 0 {
                -20.0 + 40.0 * (i as f64 / n as f64)
            } else {
                -707.9 + 1415.8 * (i as f64 / n as f64)
            };
            let v = V::from_fn(|k| x + k as f64 * 1e-3);
            let e = v.exp();
            for k in 0..LANES {
                let want = v.0[k].exp();
                let rel = ((e.0[k] - want) / want).abs();
                worst = worst.max(rel);
            }
        }
        assert!(worst <= tol, "worst relative error {worst:e}");
        assert_eq!(V::splat(0.0).exp(), V::splat(1.0));
        let e1 = V::splat(1.0).exp().0[0];
        assert!((e1 - std::f64::consts::E).abs() <= std::f64::consts::E * f64::EPSILON);
        // Outside the reduced range: the library's value, NaN stays NaN.
        let odd = V([f64::NAN, 710.0, -750.0, f64::NEG_INFINITY]).exp();
        assert!(odd.0[0].is_nan());
        assert_eq!(odd.0[1], f64::INFINITY);
        assert_eq!(odd.0[2], 0.0);
        assert_eq!(odd.0[3], 0.0);
    }
}
