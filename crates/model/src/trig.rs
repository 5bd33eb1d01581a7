//! `sin` and `cos` of a joint angle together, inlined (issue 11: libm's `sincos` was a call per
//! joint in every kinematics pass, a quarter of the forward kinematics' time).
//!
//! Cody–Waite reduction by π/2 into `[−π/4, π/4]` and the degree-13/14 minimax polynomials of
//! fdlibm's `__kernel_sin`/`__kernel_cos` (their published coefficients). Within 2 ulp of libm
//! where the result is not tiny, within 1e-19 absolute everywhere (tested); arguments beyond
//! `1e5` rad, infinities and NaN go to libm.

// The coefficients as published, with more digits than an f64 holds (they round to it).
#![allow(clippy::excessive_precision)]

/// `π/2` to 33 bits (so that `n·PIO2_HI` is exact for `|n| < 2²⁰`) and the rest of it.
const PIO2_HI: f64 = f64::from_bits(0x3FF9_21FB_5440_0000);
const PIO2_LO: f64 = f64::from_bits(0x3DD0_B461_1A62_6331);
/// `1.5·2⁵²`: adding and subtracting it rounds a float below `2⁵¹` to the nearest integer.
const ROUNDER: f64 = 6_755_399_441_055_744.0;
/// Beyond this the reduction's error is no longer negligible: libm takes over.
const REDUCTION_LIMIT: f64 = 1e5;

const S1: f64 = -1.666_666_666_666_663_243_48e-1;
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;
const C1: f64 = 4.166_666_666_666_660_190_37e-2;
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// `(sin x, cos x)`.
#[inline]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    if x.is_nan() || x.abs() >= REDUCTION_LIMIT {
        return x.sin_cos();
    }
    // x = n·π/2 + r, |r| ≤ π/4 (to rounding): n·PIO2_HI is exact and x − n·PIO2_HI exact
    // (Sterbenz), so r carries only PIO2_LO's rounding.
    let n = (x * std::f64::consts::FRAC_2_PI + ROUNDER) - ROUNDER;
    let r = (x - n * PIO2_HI) - n * PIO2_LO;
    let z = r * r;
    let sin_r = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    let cos_r = 1.0 - 0.5 * z + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))));
    match (n as i64) & 3 {
        0 => (sin_r, cos_r),
        1 => (cos_r, -sin_r),
        2 => (-sin_r, -cos_r),
        _ => (-cos_r, sin_r),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// `|ours − libm|` in units of the allowed error: 2 ulp of the value, 1e-19 absolute at
    /// the least.
    fn error(ours: f64, libm: f64) -> f64 {
        (ours - libm).abs() / (2.0 * f64::EPSILON * libm.abs()).max(1e-19)
    }

    fn check(x: f64) {
        let (s, c) = sin_cos(x);
        let (ls, lc) = x.sin_cos();
        assert!(error(s, ls) <= 1.0, "sin({x:e}) = {s:e}, libm {ls:e}");
        assert!(error(c, lc) <= 1.0, "cos({x:e}) = {c:e}, libm {lc:e}");
    }

    #[test]
    fn special_points_and_the_quadrant_edges() {
        use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        for k in -40..=40 {
            let base = f64::from(k) * FRAC_PI_4;
            for dx in [-1e-9, -1e-15, 0.0, 1e-15, 1e-9] {
                check(base + dx);
            }
        }
        for x in [FRAC_PI_2, PI, 1e-300, -1e-300, 5e-324, 99_999.9, -99_999.9] {
            check(x);
        }
        // Beyond the reduction, and not finite: libm's answer.
        for x in [1e5, -3e7, 1e300] {
            assert_eq!(sin_cos(x), x.sin_cos());
        }
        let (s, c) = sin_cos(f64::NAN);
        assert!(s.is_nan() && c.is_nan());
        let (s, c) = sin_cos(f64::INFINITY);
        assert!(s.is_nan() && c.is_nan());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4096))]
        #[test]
        fn matches_libm_over_joint_angles(x in -20.0..20.0f64) {
            check(x);
        }

        #[test]
        fn matches_libm_up_to_the_reduction_limit(x in -1e5..1e5f64) {
            check(x);
        }

        #[test]
        fn is_on_the_unit_circle(x in -1e3..1e3f64) {
            let (s, c) = sin_cos(x);
            prop_assert!((s * s + c * c - 1.0).abs() < 4.0 * f64::EPSILON);
        }
    }
}
