//! The complementary error function in double precision, for the cell-integrated Gaussian.
//!
//! std has no erf; `libm` is in the dependency tree (through num-traits) but not a direct
//! dependency of this crate, so this module carries its own. Method:
//! - |x| < [`SPLIT`]: the everywhere-positive series
//!   erf(x) = 2/sqrt(pi) * exp(-x^2) * sum_{n>=0} 2^n x^(2n+1) / (1*3*...*(2n+1))
//!   (Abramowitz & Stegun 7.1.6), which has no cancellation; erfc = 1 - erf there loses at most
//!   log10(1/erfc(SPLIT)) = 1.5 digits, i.e. relative error about 1e-14;
//! - x >= SPLIT: the continued fraction (A&S 7.1.14)
//!   erfc(x) = exp(-x^2)/sqrt(pi) * 1/(x + (1/2)/(x + 1/(x + (3/2)/(x + 2/(x + ...))))),
//!   evaluated by the modified Lentz method (91 terms at x = 1.5, 33 at x = 3), with exp(-x^2) formed from an exact split of x^2 so
//!   that the tail keeps its relative precision out to the underflow (x ~ 27);
//! - erfc(-x) = 2 - erfc(x).
//!
//! Tested against glibc's erf/erfc (through CPython's `math`) below.

use std::f64::consts::{FRAC_2_SQRT_PI, PI};

/// Where the series hands over to the continued fraction.
const SPLIT: f64 = 1.5;

/// erf(x) for |x| < SPLIT by the positive series (A&S 7.1.6).
fn erf_series(x: f64) -> f64 {
    let x2 = x * x;
    let mut term = x;
    let mut sum = x;
    let mut n = 0.0;
    // The terms rise while 2x^2 > 2n+1 and then fall geometrically; at |x| = 1.5 about 35
    // terms reach 1e-17 of the sum.
    loop {
        n += 1.0;
        term *= 2.0 * x2 / (2.0 * n + 1.0);
        sum += term;
        if term.abs() <= 1e-17 * sum.abs() {
            break;
        }
    }
    FRAC_2_SQRT_PI * (-x2).exp() * sum
}

/// exp(-x^2) to nearly full relative precision for large x: x = hi + lo with hi holding the
/// upper 21 bits of the significand, so hi^2 is exact and the rounding of x^2 is avoided.
fn exp_minus_square(x: f64) -> f64 {
    let hi = f64::from_bits(x.to_bits() & 0xFFFF_FFFF_0000_0000);
    let lo = x - hi;
    (-hi * hi).exp() * (-(2.0 * hi + lo) * lo).exp()
}

/// erfc(x) for x >= SPLIT by the continued fraction (A&S 7.1.14), modified Lentz.
fn erfc_continued_fraction(x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    // K = x + a_1/(x + a_2/(x + ...)) with a_n = n/2; erfc = exp(-x^2) / (sqrt(pi) * K).
    let mut f = x;
    let mut c = x;
    let mut d = 0.0;
    for n in 1..500 {
        let a = 0.5 * n as f64;
        d = x + a * d;
        if d.abs() < TINY {
            d = TINY;
        }
        d = 1.0 / d;
        c = x + a / c;
        if c.abs() < TINY {
            c = TINY;
        }
        let delta = c * d;
        f *= delta;
        if (delta - 1.0).abs() <= 1e-16 {
            break;
        }
    }
    exp_minus_square(x) / (PI.sqrt() * f)
}

/// The complementary error function erfc(x) = 1 - erf(x), relative error about 1e-14 or better
/// wherever the result is a normal number (x < 26.5).
pub fn erfc(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x < 0.0 {
        return 2.0 - erfc(-x);
    }
    if x < SPLIT {
        1.0 - erf_series(x)
    } else if x < 27.3 {
        erfc_continued_fraction(x)
    } else {
        // erfc(27.3) ~ 1e-325: below the smallest subnormal.
        0.0
    }
}

/// The error function erf(x), absolute error about 1e-16.
pub fn erf(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x.abs() < SPLIT {
        erf_series(x)
    } else {
        (1.0 - erfc(x.abs())).copysign(x)
    }
}

/// P(a <= Z <= b) for a standard normal Z and a <= b, computed from the tail on the side where
/// both ends lie so that a cell far out in the tail keeps its relative precision.
pub fn normal_mass(a: f64, b: f64) -> f64 {
    debug_assert!(a <= b, "normal_mass: {a} > {b}");
    let s = std::f64::consts::FRAC_1_SQRT_2;
    if a >= 0.0 {
        // Upper tail: Q(a) - Q(b), Q(z) = erfc(z/sqrt 2)/2.
        0.5 * (erfc(a * s) - erfc(b * s))
    } else if b <= 0.0 {
        // Lower tail, by symmetry.
        0.5 * (erfc(-b * s) - erfc(-a * s))
    } else {
        // Straddling 0: 1 - Q(b) - Q(-a), both tails at most 1/2.
        1.0 - 0.5 * erfc(b * s) - 0.5 * erfc(-a * s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (x, erfc(x), erf(x)) from glibc, printed by CPython 3.11's `math.erfc` / `math.erf`
    /// with `repr` (17 significant digits).
    const TABLE: [(f64, f64, f64); 14] = [
        (0.1, 0.8875370839817152, 0.1124629160182849),
        (0.5, 0.4795001221869535, 0.5204998778130465),
        (1.0, 0.15729920705028513, 0.8427007929497149),
        (1.5, 0.033894853524689274, 0.9661051464753108),
        (2.0, 0.004677734981047265, 0.9953222650189527),
        (2.5, 0.0004069520174449589, 0.999593047982555),
        (3.0, 2.2090496998585438e-05, 0.9999779095030014),
        (4.0, 1.541725790028002e-08, 0.9999999845827421),
        (5.0, 1.5374597944280351e-12, 0.9999999999984626),
        (6.0, 2.1519736712498916e-17, 1.0),
        (8.0, 1.1224297172982928e-29, 1.0),
        (10.0, 2.088487583762545e-45, 1.0),
        (15.0, 7.212994172451206e-100, 1.0),
        (26.0, 5.663192408856143e-296, 1.0),
    ];

    #[test]
    fn erfc_matches_glibc_to_1e13_relative() {
        for (x, want_c, want) in TABLE {
            let got = erfc(x);
            assert!(
                ((got - want_c) / want_c).abs() < 1e-13,
                "erfc({x}) = {got:e}, glibc {want_c:e}"
            );
            assert!((erf(x) - want).abs() < 2e-16, "erf({x})");
            assert!((erf(-x) + want).abs() < 2e-16, "erf(-{x})");
            assert!(((erfc(-x) - (2.0 - want_c)) / (2.0 - want_c)).abs() < 1e-15);
        }
    }

    #[test]
    fn erfc_is_continuous_across_the_split() {
        let below = erfc(SPLIT * (1.0 - 1e-15));
        let above = erfc(SPLIT);
        assert!(
            ((below - above) / above).abs() < 1e-13,
            "{below:e} vs {above:e}"
        );
    }

    #[test]
    fn special_values() {
        assert_eq!(erfc(0.0), 1.0);
        assert_eq!(erf(0.0), 0.0);
        assert_eq!(erfc(f64::INFINITY), 0.0);
        assert_eq!(erfc(f64::NEG_INFINITY), 2.0);
        assert_eq!(erf(f64::INFINITY), 1.0);
        assert!(erfc(f64::NAN).is_nan());
    }

    #[test]
    fn normal_mass_of_standard_intervals() {
        // 68-95-99.7: P(|Z| <= 1) = erf(1/sqrt 2) = 0.6826894921370859 (glibc).
        assert!((normal_mass(-1.0, 1.0) - 0.6826894921370859).abs() < 1e-15);
        // A far tail cell keeps relative precision: P(8 <= Z <= 9) = (erfc(8/sqrt 2) -
        // erfc(9/sqrt 2))/2, both erfc values from glibc.
        let want = 0.5 * (1.2441921148543639e-15 - 2.2571768119076845e-19);
        assert!(((normal_mass(8.0, 9.0) - want) / want).abs() < 1e-12);
        assert!(((normal_mass(-9.0, -8.0) - want) / want).abs() < 1e-12);
        let total = normal_mass(-40.0, 40.0);
        assert!((total - 1.0).abs() < 1e-16);
    }
}
