//! Helpers shared by the v5 ports: NumPy's `clip` and `linalg.norm` to the bit, and range
//! arguments that JSON cannot carry to gymnasium.

use deer_core::{Error, GymnasiumEquivalent, Result};

/// `np.clip(x, lo, hi)` for float64, to the bit: a NaN in `x` or in a bound gives NaN (that
/// of `lo`, else of `hi`, else of `x`, as NumPy picks it), and a tie keeps `x` (so
/// `clip(-0.0, 0.0, 1.0)` is `-0.0`); with `lo > hi` the result is `hi`. Checked against
/// NumPy 2.4.6 on every combination of ±0, ±1, ±2, ±inf and NaN, and NaNs of both signs.
pub(crate) fn clip(x: f64, lo: f64, hi: f64) -> f64 {
    if lo.is_nan() {
        return lo;
    }
    if hi.is_nan() {
        return hi;
    }
    if x.is_nan() {
        return x;
    }
    let above = if x < lo { lo } else { x };
    if above > hi { hi } else { above }
}

/// `np.linalg.norm(x)` for a short float64 vector: `sqrt(x.dot(x))`, where the dot product is
/// OpenBLAS's `ddot`, whose scalar loop (every vector under 16 values) accumulates with fused
/// multiply-adds from 0 in order. Measured against NumPy 2.4.6 (scipy-openblas 0.3.31) on
/// 3-vectors: the FMA chain matched every case, a plain sum of squares about 79 % of them.
pub(crate) fn norm(x: &[f64]) -> f64 {
    x.iter().fold(0.0f64, |acc, &v| v.mul_add(v, acc)).sqrt()
}

/// Makes a `(low, high)` range kwarg expressible as JSON. JSON has no infinity (serde turns
/// it into `null`, which gymnasium would get as `None`), so a range with a non-finite bound
/// is left out of the kwargs when it equals gymnasium's default (gymnasium then uses that
/// same default), and is an error otherwise.
pub(crate) fn range_kwarg(
    eq: &mut GymnasiumEquivalent,
    name: &str,
    range: (f64, f64),
    default: (f64, f64),
) -> Result<()> {
    if range.0.is_finite() && range.1.is_finite() {
        return Ok(());
    }
    if range == default {
        eq.kwargs.remove(name);
        Ok(())
    } else {
        Err(Error::spec(format!(
            "{}: {name} = ({}, {}) has a non-finite bound other than gymnasium's default, \
             which cannot be passed to gymnasium as JSON",
            eq.id, range.0, range.1
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_propagates_nan_and_keeps_ties() {
        assert!(clip(f64::NAN, -1.0, 1.0).is_nan());
        assert!(clip(0.5, f64::NAN, 1.0).is_nan());
        assert!(clip(-0.0, 0.0, 1.0).is_sign_negative());
        assert!(clip(0.0, -1.0, -0.0).is_sign_positive());
        assert_eq!(clip(-20.0, -10.0, 10.0), -10.0);
        assert_eq!(clip(20.0, -10.0, 10.0), 10.0);
        assert_eq!(clip(0.0, 1.0, -1.0), -1.0);
    }

    #[test]
    fn norm_of_a_3_4_5_triangle() {
        assert_eq!(norm(&[3.0, 4.0, 0.0]), 5.0);
        assert_eq!(norm(&[]), 0.0);
    }
}
