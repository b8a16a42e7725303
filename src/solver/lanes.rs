//! A fixed-width bundle of `f64` lanes for the zone kernel: the kernel updates
//! [`LANES`] zones at once with element-wise arithmetic, which the compiler turns into
//! packed SIMD instructions. Updating several independent zones in one instruction
//! stream is what lets their long-latency divisions and square roots overlap. There are
//! no intrinsics: the code is portable, and each lane is exactly the scalar IEEE
//! arithmetic, so a zone's result does not depend on which zones share its call.
//!
//! Branch-free selects replace the scalar kernel's `if`s; comparisons give a [`Mask`].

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

/// One flag per lane.
pub type Mask = [bool; LANES];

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

    /// Lanes that are finite.
    #[inline(always)]
    pub fn finite(self) -> Mask {
        self.test(self, |a, _| a.is_finite())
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
}
