//! Scalar maths through `libm`, so that host and embedded builds give bit-identical results.

/// `sin(x)`.
#[inline(always)]
pub fn sin(x: f64) -> f64 {
    libm::sin(x)
}
/// `cos(x)`.
#[inline(always)]
pub fn cos(x: f64) -> f64 {
    libm::cos(x)
}
/// `(sin(x), cos(x))`.
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    libm::sincos(x)
}
/// `tan(x)`.
#[inline(always)]
pub fn tan(x: f64) -> f64 {
    libm::tan(x)
}
/// `sqrt(x)`.
#[inline(always)]
pub fn sqrt(x: f64) -> f64 {
    libm::sqrt(x)
}
/// `|x|`.
#[inline(always)]
pub fn abs(x: f64) -> f64 {
    libm::fabs(x)
}
/// `exp(x)`.
#[inline(always)]
pub fn exp(x: f64) -> f64 {
    libm::exp(x)
}

/// Largest angle increment `|d|` (rad) for which [`sin_cos_near`] answers.
pub const NEAR_MAX: f64 = 1.0 / 64.0;

/// `(sin(x0 + d), cos(x0 + d))` from `(s0, c0) = (sin x0, cos x0)` by the angle-addition formulas,
/// or `None` when `|d| > NEAR_MAX` (or `d` is not finite): for re-using a known sine and cosine at a
/// nearby angle, at about a third of the cost of `libm::sincos`. With `z = d²`,
/// `sin d = d - d z/6 + d z²/120 - d z³/5040` and `cos d - 1 = -z/2 + z²/24 - z³/720`; for
/// `|d| <= 1/64` the Taylor remainders (`d⁹/9!`, `d⁸/8!`) are below 1e-19, and the small
/// correction is added last (`s0 + (s0 (cos d - 1) + c0 sin d)`), so the result is within about an
/// ulp of `libm::sincos(x0 + d)`. Plain arithmetic: bit-identical on the host and on a Cortex-M.
#[inline(always)]
pub fn sin_cos_near(s0: f64, c0: f64, d: f64) -> Option<(f64, f64)> {
    // NaN fails the comparison too.
    if abs(d) <= NEAR_MAX {
        Some(sin_cos_add(s0, c0, d))
    } else {
        None
    }
}

/// The formula of [`sin_cos_near`] without its range check, for any [`Real`] (one angle, or one
/// per lane of [`Lanes`]): the caller has checked `|d| <= NEAR_MAX`, or re-does the lanes where
/// it does not hold. The same operations in the same order for `f64` and for every lane, so a
/// lane's result is bit-identical to the scalar one.
#[inline(always)]
pub fn sin_cos_add<T: Real>(s0: T, c0: T, d: T) -> (T, T) {
    let k = T::splat;
    let z = d * d;
    let sd = d + d * z * (k(-1.0 / 6.0) + z * (k(1.0 / 120.0) - z * k(1.0 / 5040.0)));
    let cm1 = z * (k(-0.5) + z * (k(1.0 / 24.0) - z * k(1.0 / 720.0)));
    (s0 + (s0 * cm1 + c0 * sd), c0 + (c0 * cm1 - s0 * sd))
}

/// The arithmetic the dynamics need, for `f64` and for [`Lanes`] of several independent walkers:
/// the formulas written once over `T` run on one walker or on `N` at a time (one SIMD instruction
/// per operation when the compiler vectorises the lanes), with the same IEEE operations per lane.
/// No fused multiply-add is ever formed (Rust does not contract), so every lane equals the scalar
/// evaluation bit for bit.
pub trait Real:
    Copy
    + core::ops::Add<Output = Self>
    + core::ops::Sub<Output = Self>
    + core::ops::Mul<Output = Self>
    + core::ops::Div<Output = Self>
    + core::ops::Neg<Output = Self>
{
    /// `v` (in every lane).
    fn splat(v: f64) -> Self;
    /// `|self|`.
    fn abs(self) -> Self;
}

impl Real for f64 {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn abs(self) -> Self {
        abs(self)
    }
}

/// `N` independent `f64`s, operated on lane by lane ([`Real`]): the batch path's number type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lanes<const N: usize>(pub [f64; N]);

impl<const N: usize> Lanes<N> {
    /// The lanes `f(0), …, f(N - 1)`.
    #[inline(always)]
    pub fn from_fn(f: impl FnMut(usize) -> f64) -> Self {
        Self(core::array::from_fn(f))
    }
}

// The lanes' operations are index loops over `0..N`, the form that inlines into the caller (and
// its target features) and vectorises; iterator chains over two arrays do not always.
macro_rules! lanes_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const N: usize> core::ops::$tr for Lanes<N> {
            type Output = Self;
            #[inline(always)]
            #[allow(clippy::needless_range_loop)]
            fn $f(self, r: Self) -> Self {
                // A plain loop, not `from_fn`: it inlines into the caller (and its target
                // features) and vectorises.
                let mut o = [0.0; N];
                for i in 0..N {
                    o[i] = self.0[i] $op r.0[i];
                }
                Self(o)
            }
        }
    };
}
lanes_op!(Add, add, +);
lanes_op!(Sub, sub, -);
lanes_op!(Mul, mul, *);
lanes_op!(Div, div, /);

impl<const N: usize> core::ops::Neg for Lanes<N> {
    type Output = Self;
    #[inline(always)]
    #[allow(clippy::needless_range_loop)]
    fn neg(self) -> Self {
        let mut o = [0.0; N];
        for i in 0..N {
            o[i] = -self.0[i];
        }
        Self(o)
    }
}

impl<const N: usize> Real for Lanes<N> {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        Self([v; N])
    }
    #[inline(always)]
    #[allow(clippy::needless_range_loop)]
    fn abs(self) -> Self {
        let mut o = [0.0; N];
        for i in 0..N {
            o[i] = abs(self.0[i]);
        }
        Self(o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Within 2 ulp (of 1) of `libm::sincos` over the whole range of `x0` and `d`.
    #[test]
    fn sin_cos_near_matches_libm() {
        let mut worst: f64 = 0.0;
        for i in 0..=400 {
            let x0 = -3.2 + 6.4 * i as f64 / 400.0;
            let (s0, c0) = sin_cos(x0);
            for j in 0..=64 {
                let d = NEAR_MAX * (j as f64 / 32.0 - 1.0);
                let x = x0 + d;
                // The increment as the caller forms it: the difference of two stored angles.
                let (s, c) = sin_cos_near(s0, c0, x - x0).unwrap();
                let (se, ce) = sin_cos(x);
                worst = worst.max(abs(s - se)).max(abs(c - ce));
            }
        }
        assert!(worst <= 4.5e-16, "worst deviation {worst:e}");
        assert!(sin_cos_near(0.0, 1.0, 1.01 * NEAR_MAX).is_none());
        assert!(sin_cos_near(0.0, 1.0, f64::NAN).is_none());
    }

    /// Every lane of the generic formula is the scalar formula, bit for bit.
    #[test]
    fn lanes_equal_the_scalar_formula() {
        let d = Lanes([-NEAR_MAX, -1e-9, 0.0, 0.37 * NEAR_MAX]);
        let (s0, c0) = sin_cos(0.7);
        let (s, c) = sin_cos_add(Lanes::splat(s0), Lanes::splat(c0), d);
        for i in 0..4 {
            let (se, ce) = sin_cos_near(s0, c0, d.0[i]).unwrap();
            assert_eq!((s.0[i].to_bits(), c.0[i].to_bits()), (se.to_bits(), ce.to_bits()));
        }
        let a = Lanes([1.5, -2.0, 0.0, f64::NAN]);
        let b = Lanes([0.25, 3.0, -0.0, 1.0]);
        let r = (a * b - a / b + -a).abs();
        for i in 0..4 {
            let e = abs(a.0[i] * b.0[i] - a.0[i] / b.0[i] + -a.0[i]);
            assert_eq!(r.0[i].to_bits(), e.to_bits());
        }
    }
}
