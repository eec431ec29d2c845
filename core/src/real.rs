//! The scalar type of the planner: `f32` on the robot, `f64` for reference checks on the host.
//!
//! Only IEEE-754 basic operations, bit manipulation through `to_bits`/`from_bits`, and the
//! software `exp`/`ln` of `libm` (or, with the `fast-math` feature, micromath's approximations
//! for `f32`) are used, and Rust never fuses `a * b + c` on its own, so a computation gives the
//! same bits on every target.
//!
//! [`Real::exp_pair`] is the planner's hot exponential. For `f32` it is written here from basic
//! operations only (no table, no branch), so that the compiler can inline and vectorise it and
//! so that it is bit-identical on x86_64 and on a Cortex-M FPU. Over every `f32` with
//! `|x| <= EXP_PAIR_MAX` both `e^x` and `e^-x` are within 1.07 ulp of the exact value (an
//! exhaustive sweep against `f64` measured 1.062 ulp at worst; libm's `expf` is below 1 ulp;
//! the `exp_pair_*` tests check it). For
//! `f64` it is `libm::exp` of `x` and `-x`. The `fast-math` feature does not change it.

use core::fmt::Debug;
use core::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

mod sealed {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

/// A floating-point scalar the planner can run on. Implemented for `f32` and `f64` only.
/// (`'static`, so that a host kernel can tell an `f32` solve from an `f64` one with
/// `core::any::Any`, e.g. to send it to a batch.)
pub trait Real:
    sealed::Sealed
    + 'static
    + Copy
    + Debug
    + Default
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// Converts from `f32` (exact for both types).
    fn from_f32(x: f32) -> Self;
    /// Converts to `f64` (exact for both types).
    fn to_f64(self) -> f64;
    /// Rounds to the nearest `f32`.
    fn to_f32(self) -> f32;
    /// `e^self`.
    fn exp(self) -> Self;
    /// Natural logarithm.
    fn ln(self) -> Self;
    /// Neither infinite nor NaN.
    fn is_finite(self) -> bool;
    /// The bound of [`Real::exp_pair`]'s domain: `e^EXP_PAIR_MAX`, five times over, and
    /// `e^-EXP_PAIR_MAX` are finite normal numbers (64 for `f32`, 600 for `f64`).
    const EXP_PAIR_MAX: Self;
    /// `(e^self, e^-self)` for `|self| <= EXP_PAIR_MAX`, each within 1.07 ulp (f32) or as exact as
    /// `libm::exp` (f64). Outside that domain the result is unspecified but never a panic; the
    /// planner detects such arguments and does not use their results.
    fn exp_pair(self) -> (Self, Self);
    /// [`Real::exp_pair`] and a word that is below [`Real::EXP_PAIR_SURE`] only if `self` is in
    /// the domain (`|self| <= EXP_PAIR_MAX`, not NaN). The words of many calls can be or-ed:
    /// the result is below `EXP_PAIR_SURE` only if every argument was in the domain. A word at
    /// or above it says nothing (the argument may still be in the domain): check those
    /// arguments precisely. For `f32` it is two integer operations on bits the range
    /// reduction computes anyway, instead of a float comparison and its flag transfer.
    fn exp_pair_flagged(self) -> (Self, Self, u32);
    /// See [`Real::exp_pair_flagged`].
    const EXP_PAIR_SURE: u32;
}

/// `(e^x, e^-x)` from basic operations, for `|x| <= 87`.
///
/// `x = k ln 2 + r` with `k = round(x log2 e)` (by the 1.5 * 2^23 shifter, round to nearest
/// even) and `r = (x - k ln2_hi) - k ln2_lo` (Cody and Waite: `ln2_hi` has 15 significant bits,
/// so `k ln2_hi` is exact for `|k| <= 2^9`), `|r| <= 0.35`. Then `e^r = E + O` and
/// `e^-r = E - O` with the even and odd parts of the Taylor series, `E = 1 + r^2/2 + r^4/24 +
/// r^6/720` and `O = r + r^3/6 + r^5/120 + r^7/5040` (truncation error below `|r|^8/8! < 6e-9`,
/// a tenth of an ulp), so both results share the range reduction and the polynomial. Scaling by
/// `2^k` and `2^-k`, built from their exponent bits, is exact while `|k| <= 126`.
///
/// The third value is `k + 64` as a `u32`: below 128 exactly when `t` is in `[2^23, 2^24)` and
/// `-64 <= k <= 63`, i.e. `|x| <= 44` or so, well inside `|x| <= 64` (any other `t`, including
/// NaN, infinities and negative `t`, has bits that are far from `SHIFTER`'s, so the difference
/// is at least 128 as a `u32`).
#[inline(always)]
fn exp_pair_f32(x: f32) -> (f32, f32, u32) {
    const SHIFTER: f32 = 12_582_912.0; // 1.5 * 2^23: adding it rounds to an integer.
    const LOG2_E: f32 = core::f32::consts::LOG2_E;
    const LN2_HI: f32 = f32::from_bits(0x3f31_7200); // 0.693145751953125
    const LN2_LO: f32 = f32::from_bits(0x35bf_be8e); // 1.42860677e-6
    let t = x * LOG2_E + SHIFTER;
    let kf = t - SHIFTER;
    // The low bits of t hold k + 2^22 (t is in [2^23, 2^24)), so this is k exactly.
    let k = (t.to_bits() as i32).wrapping_sub(SHIFTER.to_bits() as i32);
    let flag = k.wrapping_add(64) as u32;
    let r = (x - kf * LN2_HI) - kf * LN2_LO;
    let r2 = r * r;
    // E - 1 and O - r: adding the large terms 1 and r last keeps the rounding error near 0.5 ulp.
    let even = r2 * (0.5 + r2 * (1.0 / 24.0 + r2 * (1.0 / 720.0)));
    let odd = r * (r2 * (1.0 / 6.0 + r2 * (1.0 / 120.0 + r2 * (1.0 / 5040.0))));
    let up = f32::from_bits((127i32.wrapping_add(k) as u32) << 23);
    let down = f32::from_bits((127i32.wrapping_sub(k) as u32) << 23);
    (
        (1.0 + (r + (even + odd))) * up,
        (1.0 + ((even - odd) - r)) * down,
        flag,
    )
}

impl Real for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    #[inline]
    fn from_f32(x: f32) -> Self {
        x
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
    #[inline]
    fn to_f32(self) -> f32 {
        self
    }
    #[inline]
    fn exp(self) -> Self {
        #[cfg(feature = "fast-math")]
        {
            micromath::F32Ext::exp(self)
        }
        #[cfg(not(feature = "fast-math"))]
        {
            libm::expf(self)
        }
    }
    #[inline]
    fn ln(self) -> Self {
        #[cfg(feature = "fast-math")]
        {
            micromath::F32Ext::ln(self)
        }
        #[cfg(not(feature = "fast-math"))]
        {
            libm::logf(self)
        }
    }
    #[inline]
    fn is_finite(self) -> bool {
        f32::is_finite(self)
    }
    const EXP_PAIR_MAX: Self = 64.0;
    #[inline(always)]
    fn exp_pair(self) -> (Self, Self) {
        let (p, m, _) = exp_pair_f32(self);
        (p, m)
    }
    #[inline(always)]
    fn exp_pair_flagged(self) -> (Self, Self, u32) {
        exp_pair_f32(self)
    }
    const EXP_PAIR_SURE: u32 = 128;
}

impl Real for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    #[inline]
    fn from_f32(x: f32) -> Self {
        x as f64
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline]
    fn to_f32(self) -> f32 {
        self as f32
    }
    #[inline]
    fn exp(self) -> Self {
        libm::exp(self)
    }
    #[inline]
    fn ln(self) -> Self {
        libm::log(self)
    }
    #[inline]
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
    const EXP_PAIR_MAX: Self = 600.0;
    #[inline]
    fn exp_pair(self) -> (Self, Self) {
        (libm::exp(self), libm::exp(-self))
    }
    #[inline]
    fn exp_pair_flagged(self) -> (Self, Self, u32) {
        let (p, m) = self.exp_pair();
        // NaN is not contained, so it is flagged.
        let inside = (-Self::EXP_PAIR_MAX..=Self::EXP_PAIR_MAX).contains(&self);
        (p, m, u32::from(!inside))
    }
    const EXP_PAIR_SURE: u32 = 1;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place between an f32 and the exact (f64) value.
    fn ulps(got: f32, want: f64) -> f64 {
        let w = want as f32;
        let ulp = f32::from_bits(w.to_bits() + 1) - w;
        ((f64::from(got) - want) / f64::from(ulp)).abs()
    }

    fn check(x: f32) -> f64 {
        let (p, m) = x.exp_pair();
        let xd = f64::from(x);
        ulps(p, libm::exp(xd)).max(ulps(m, libm::exp(-xd)))
    }

    #[test]
    fn exp_pair_f32_is_within_1_07_ulp() {
        let max = f32::EXP_PAIR_MAX;
        let mut worst = 0.0f64;
        // Every 1009th f32 of [0, EXP_PAIR_MAX] (about a million), and both signs.
        let top = max.to_bits();
        let mut bits = 0u32;
        while bits <= top {
            let x = f32::from_bits(bits);
            worst = worst.max(check(x)).max(check(-x));
            bits += 1009;
        }
        assert!(worst <= 1.07, "worst error {worst} ulp");
        assert_eq!(0.0f32.exp_pair(), (1.0, 1.0));
        assert_eq!((-0.0f32).exp_pair(), (1.0, 1.0));
    }

    /// Every f32 of `[-EXP_PAIR_MAX, EXP_PAIR_MAX]` (2.2 billion; a few minutes):
    /// `cargo test -p tutelage-core --release --lib exp_pair_f32_exhaustive -- --ignored`.
    #[test]
    #[ignore]
    fn exp_pair_f32_exhaustive() {
        let top = f32::EXP_PAIR_MAX.to_bits();
        let worst = (0..=top)
            .map(|b| {
                let x = f32::from_bits(b);
                check(x).max(check(-x))
            })
            .fold(0.0f64, f64::max);
        assert!(worst <= 1.07, "worst error {worst} ulp");
    }

    /// A flag below `EXP_PAIR_SURE` means the argument is in the domain; the argument is in the
    /// domain whenever `|x| <= 44`.
    #[test]
    fn exp_pair_flag_is_sure_only_inside() {
        let sure = |x: f32| x.exp_pair_flagged().2 < f32::EXP_PAIR_SURE;
        let mut bits = 0u32;
        while bits < f32::INFINITY.to_bits() {
            let x = f32::from_bits(bits);
            for x in [x, -x] {
                if sure(x) {
                    assert!(x.abs() <= f32::EXP_PAIR_MAX, "{x}");
                    let (p, m, _) = x.exp_pair_flagged();
                    assert_eq!((p, m), x.exp_pair());
                }
                if x.abs() <= 44.0 {
                    assert!(sure(x), "{x}");
                }
            }
            bits += 997;
        }
        for x in [
            f32::NAN,
            f32::INFINITY,
            -f32::INFINITY,
            f32::MAX,
            -f32::MAX,
            1e7,
            -1e7,
        ] {
            assert!(!sure(x), "{x}");
        }
        assert!(f64::NAN.exp_pair_flagged().2 >= f64::EXP_PAIR_SURE);
        assert!(1.0f64.exp_pair_flagged().2 < f64::EXP_PAIR_SURE);
    }

    #[test]
    fn exp_pair_f64_is_libm() {
        assert_eq!(1.5f64.exp_pair(), (libm::exp(1.5), libm::exp(-1.5)));
    }
}
