//! Standard normal samples for the camera noise: a SplitMix64 bit stream and an inverse-CDF
//! table that turns 32 random bits into N(0, 1).

/// SplitMix64 (Steele, Lea & Flood 2014): 64 well-mixed bits per step. It fills the noise
/// table from a fixed seed, and per frame, seeded from two draws of the scenario's noise
/// stream, gives the rows' offsets into it.
pub(super) struct SplitMix64(pub(super) u64);

impl SplitMix64 {
    pub(super) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// Standard normal samples from 32 random bits by inverse transform, `z = Φ⁻¹(u)`: the top
/// 12 bits pick one of 4096 equal-probability bins, in which `Φ⁻¹` is interpolated linearly
/// between its values at the bin ends; the two outer bins (`|z| > 3.49`) are computed exactly,
/// so the tails reach ±6.3σ.
#[derive(Debug, Clone)]
pub(super) struct NormalTable {
    /// `Φ⁻¹(i/4096)` for `i = 0..=4096` (the ends, ±∞, are never read).
    knots: Vec<f32>,
    /// `knots[i + 1] − knots[i]` (f32, as the interpolation computed it each time).
    steps: Vec<f32>,
}

impl NormalTable {
    const BITS: u32 = 12;

    pub(super) fn new() -> Self {
        let bins = 1usize << Self::BITS;
        let knots: Vec<f32> = (0..=bins)
            .map(|i| probit(i as f64 / bins as f64) as f32)
            .collect();
        let steps = knots.windows(2).map(|k| k[1] - k[0]).collect();
        Self { knots, steps }
    }

    pub(super) fn sample(&self, bits: u32) -> f32 {
        let bin = (bits >> (32 - Self::BITS)) as usize;
        if bin == 0 || bin == (1 << Self::BITS) - 1 {
            return probit((f64::from(bits) + 0.5) / 4_294_967_296.0) as f32;
        }
        let frac =
            (bits & ((1 << (32 - Self::BITS)) - 1)) as f32 / (1u32 << (32 - Self::BITS)) as f32;
        self.knots[bin] + frac * self.steps[bin]
    }
}

/// `Φ⁻¹(p)`, the standard normal quantile, by P. J. Acklam's rational approximation (relative
/// error below 1.2·10⁻⁹); ±∞ at 0 and 1, NaN outside.
fn probit(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    const P_LOW: f64 = 0.02425;
    let tail = |q: f64| {
        let q = (-2.0 * q.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if !(0.0..=1.0).contains(&p) {
        f64::NAN
    } else if p < P_LOW {
        tail(p)
    } else if p > 1.0 - P_LOW {
        -tail(1.0 - p)
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn probit_matches_reference_quantiles() {
        // Reference values: Python's statistics.NormalDist().inv_cdf.
        for (p, z) in [
            (0.975, 1.959_963_984_540_054),
            (0.841_344_746_068_542_9, 1.0),
            (1e-6, -4.753_424_308_822_899),
            (0.5 / 4_294_967_296.0, -6.337_957_754_553_789),
            (0.5, 0.0),
        ] {
            assert!(
                (probit(p) - z).abs() < 1e-8 * z.abs().max(1.0),
                "Φ⁻¹({p}) = {}",
                probit(p)
            );
            assert!((probit(1.0 - p) + z).abs() < 1e-7 * z.abs().max(1.0));
        }
        assert!(probit(-0.1).is_nan() && probit(f64::NAN).is_nan());
    }

    #[test]
    fn table_normal_samples_have_normal_moments_and_tails() {
        let table = NormalTable::new();
        let mut rng = SplitMix64(4);
        let n = 2_000_000;
        let (mut m1, mut m2, mut m4, mut beyond_3) = (0.0, 0.0, 0.0, 0usize);
        for _ in 0..n {
            let z = f64::from(table.sample(rng.next_u64() as u32));
            m1 += z;
            m2 += z * z;
            m4 += z.powi(4);
            beyond_3 += (z.abs() > 3.0) as usize;
        }
        let (mean, var, kurt) = (m1 / n as f64, m2 / n as f64, m4 / n as f64);
        let tail = beyond_3 as f64 / n as f64;
        assert!(
            mean.abs() < 3e-3 && (var - 1.0).abs() < 4e-3,
            "mean {mean}, variance {var}"
        );
        assert!((kurt - 3.0).abs() < 0.03, "fourth moment {kurt}");
        // P(|z| > 3) = 0.0026998.
        assert!(
            (tail / 0.002_699_8 - 1.0).abs() < 0.05,
            "P(|z| > 3) = {tail}"
        );
        assert!(table.sample(0) < -6.0 && table.sample(u32::MAX) > 6.0);
    }
}
