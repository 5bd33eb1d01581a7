//! Numbers for people: error messages and the range comments of `scenario show --full`.

/// Significant digits of [`fmt_value`].
const SIGNIFICANT_DIGITS: i32 = 6;

/// `x` with at most 6 significant digits, trailing zeros dropped, in the style of C's `%g`:
/// plain notation for exponents −4 to 5, `1.5e-7` / `1e308` otherwise. `5000.0` gives `5000`,
/// `0.000123456789` gives `0.000123457`, `-5.0` gives `-5`, `1e308` gives `1e308`; NaN and the
/// infinities give `NaN`, `inf`, `-inf`.
///
/// Messages built with it stay short whatever the input (`f64::to_string` writes 309 digits
/// for `1e308`); the text is not meant to be parsed back exactly.
pub fn fmt_value(x: f64) -> String {
    if x.is_nan() {
        return "NaN".to_owned();
    }
    if x.is_infinite() {
        return if x > 0.0 { "inf" } else { "-inf" }.to_owned();
    }
    if x == 0.0 {
        return if x.is_sign_negative() { "-0" } else { "0" }.to_owned();
    }
    // The exponent after rounding to the significant digits (999999.7 has exponent 6).
    let scientific = format!("{:.*e}", (SIGNIFICANT_DIGITS - 1) as usize, x);
    let Some((mantissa, exponent)) = scientific.split_once('e') else {
        return scientific;
    };
    let Ok(exponent) = exponent.parse::<i32>() else {
        return scientific;
    };
    if (-4..SIGNIFICANT_DIGITS).contains(&exponent) {
        let decimals = (SIGNIFICANT_DIGITS - 1 - exponent).max(0) as usize;
        trim_fraction(&format!("{x:.decimals$}")).to_owned()
    } else {
        format!("{}e{exponent}", trim_fraction(mantissa))
    }
}

/// `1.500` → `1.5`, `2.000` → `2`; text without a decimal point is returned as it is.
fn trim_fraction(text: &str) -> &str {
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.')
    } else {
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fmt_value_gives_at_most_six_significant_digits() {
        for (x, text) in [
            (1e308, "1e308"),
            (5000.0, "5000"),
            (0.000123456789, "0.000123457"),
            (-5.0, "-5"),
            (1e6, "1e6"),
            (100.0, "100"),
            (123456.0, "123456"),
            (1234567.0, "1.23457e6"),
            (999999.7, "1e6"),
            (2.942, "2.942"),
            (1.0 / 3.0, "0.333333"),
            (0.1 + 0.2, "0.3"),
            (0.0001, "0.0001"),
            (0.00001, "1e-5"),
            (6e-6, "6e-6"),
            (-1.5e-300, "-1.5e-300"),
            (f64::MAX, "1.79769e308"),
            (f64::MIN_POSITIVE / 4.0, "5.56268e-309"),
            (5e-324, "4.94066e-324"),
            (0.0, "0"),
            (-0.0, "-0"),
            (f64::NAN, "NaN"),
            (f64::INFINITY, "inf"),
            (f64::NEG_INFINITY, "-inf"),
        ] {
            assert_eq!(fmt_value(x), text, "{x:e}");
        }
    }

    #[test]
    fn fmt_value_reads_back_within_its_rounding() {
        for x in [
            1e308,
            5000.0,
            0.000123456789,
            -5.0,
            2.942,
            1.0 / 3.0,
            6e-6,
            7.77777e-12,
        ] {
            let back: f64 = fmt_value(x).parse().unwrap_or(f64::NAN);
            assert!((back - x).abs() <= 5e-6 * x.abs(), "{x:e} → {back:e}");
        }
    }
}
