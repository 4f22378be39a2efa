//! Ridge regression for [`super`]'s probe: standardised features, centred targets, the
//! normal equations solved by Cholesky in `f64`, and R² per target dimension.

use deer_core::Error;

/// A fitted linear map from standardised features to centred targets.
#[derive(Debug)]
pub struct Ridge {
    features: usize,
    targets: usize,
    feature_mean: Vec<f64>,
    feature_scale: Vec<f64>,
    target_mean: Vec<f64>,
    /// `[features, targets]`, row-major.
    weights: Vec<f64>,
}

impl Ridge {
    /// Fits `y ≈ x W + b` on `n` rows (`x` is `[n, features]`, `y` `[n, targets]`,
    /// row-major) minimising the squared error plus `lambda · n · |W|²` over standardised
    /// features (so `lambda` means the same for any feature scale and row count).
    pub fn fit(
        x: &[f32],
        y: &[f32],
        features: usize,
        targets: usize,
        lambda: f64,
    ) -> deer_core::Result<Self> {
        let n = x.len().checked_div(features).unwrap_or(0);
        if n < 2 || y.len() != n * targets {
            return Err(Error::Other(format!(
                "probe: a ridge fit needs at least 2 rows of {features} features and \
                 {targets} targets; it got {} and {} values",
                x.len(),
                y.len()
            )));
        }
        let (feature_mean, feature_scale) = column_stats(x, features);
        let (target_mean, _) = column_stats(y, targets);
        let mut gram = vec![0.0f64; features * features];
        let mut cross = vec![0.0f64; features * targets];
        let mut row = vec![0.0f64; features];
        for (xr, yr) in x.chunks_exact(features).zip(y.chunks_exact(targets)) {
            for (j, r) in row.iter_mut().enumerate() {
                *r = (f64::from(xr[j]) - feature_mean[j]) / feature_scale[j];
            }
            for i in 0..features {
                let ri = row[i];
                if ri == 0.0 {
                    continue;
                }
                let g = &mut gram[i * features..(i + 1) * features];
                for (gj, rj) in g[i..].iter_mut().zip(&row[i..]) {
                    *gj += ri * rj;
                }
                let c = &mut cross[i * targets..(i + 1) * targets];
                for (ck, (yk, mk)) in c.iter_mut().zip(yr.iter().zip(&target_mean)) {
                    *ck += ri * (f64::from(*yk) - mk);
                }
            }
        }
        let ridge = lambda * n as f64;
        for i in 0..features {
            for j in 0..i {
                gram[i * features + j] = gram[j * features + i];
            }
            gram[i * features + i] += ridge.max(1e-12);
        }
        cholesky_solve(&mut gram, &mut cross, features, targets)?;
        Ok(Self {
            features,
            targets,
            feature_mean,
            feature_scale,
            target_mean,
            weights: cross,
        })
    }

    /// The prediction for each row of `x` (`[n, features]`), `[n, targets]`.
    pub fn predict(&self, x: &[f32]) -> Vec<f64> {
        let mut out = Vec::with_capacity(x.len() / self.features.max(1) * self.targets);
        for xr in x.chunks_exact(self.features) {
            let mut y = self.target_mean.clone();
            for (j, &v) in xr.iter().enumerate() {
                let r = (f64::from(v) - self.feature_mean[j]) / self.feature_scale[j];
                let w = &self.weights[j * self.targets..(j + 1) * self.targets];
                for (yk, wk) in y.iter_mut().zip(w) {
                    *yk += r * wk;
                }
            }
            out.extend(y);
        }
        out
    }
}

/// R² of each target dimension of `predicted` against `y` (both `[n, targets]`): one minus
/// the squared error over the spread around `y`'s own mean; NaN for a dimension that does
/// not vary in `y`.
pub fn r2_per_dim(predicted: &[f64], y: &[f32], targets: usize) -> Vec<f64> {
    let (mean, _) = column_stats(y, targets);
    let (mut error, mut spread) = (vec![0.0f64; targets], vec![0.0f64; targets]);
    for (p, t) in predicted.chunks_exact(targets).zip(y.chunks_exact(targets)) {
        for k in 0..targets {
            let v = f64::from(t[k]);
            error[k] += (v - p[k]).powi(2);
            spread[k] += (v - mean[k]).powi(2);
        }
    }
    error
        .iter()
        .zip(&spread)
        .map(|(e, s)| if *s > 0.0 { 1.0 - e / s } else { f64::NAN })
        .collect()
}

/// Each column's mean and standard deviation (1 for a column that does not vary).
fn column_stats(values: &[f32], width: usize) -> (Vec<f64>, Vec<f64>) {
    let n = (values.len() / width.max(1)).max(1) as f64;
    let (mut sum, mut squares) = (vec![0.0f64; width], vec![0.0f64; width]);
    for row in values.chunks_exact(width.max(1)) {
        for (k, &v) in row.iter().enumerate() {
            sum[k] += f64::from(v);
            squares[k] += f64::from(v) * f64::from(v);
        }
    }
    let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
    let scale = squares
        .iter()
        .zip(&mean)
        .map(|(q, m)| {
            let sd = (q / n - m * m).max(0.0).sqrt();
            if sd > 1e-8 { sd } else { 1.0 }
        })
        .collect();
    (mean, scale)
}

/// Solves `a x = b` in place (`b` becomes `x`) for a symmetric positive definite `a`
/// (`[n, n]`) and `b` `[n, m]`.
fn cholesky_solve(a: &mut [f64], b: &mut [f64], n: usize, m: usize) -> deer_core::Result<()> {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return Err(Error::Other(
                "probe: the ridge system is not positive definite (non-finite features?)".into(),
            ));
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    for c in 0..m {
        for i in 0..n {
            let mut s = b[i * m + c];
            for k in 0..i {
                s -= a[i * n + k] * b[k * m + c];
            }
            b[i * m + c] = s / a[i * n + i];
        }
        for i in (0..n).rev() {
            let mut s = b[i * m + c];
            for k in i + 1..n {
                s -= a[k * n + i] * b[k * m + c];
            }
            b[i * m + c] = s / a[i * n + i];
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn recovers_a_linear_map_and_scores_noise_near_zero() {
        // y0 = 2 x0 - x1 + 3 (exact), y1 = a deterministic scramble unrelated to x.
        let n = 400;
        let mut state = 7u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 33) as f32 / (1u64 << 31) as f32) - 0.5
        };
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for _ in 0..n {
            let (a, b, c) = (next(), next(), next());
            x.extend([a, b, 100.0 * c]);
            y.extend([2.0 * a - b + 3.0, next()]);
        }
        let half = n / 2;
        let fit = Ridge::fit(&x[..half * 3], &y[..half * 2], 3, 2, 1e-9).unwrap();
        let r2 = r2_per_dim(&fit.predict(&x[half * 3..]), &y[half * 2..], 2);
        assert!(r2[0] > 1.0 - 1e-6, "{r2:?}");
        assert!(r2[1] < 0.05, "{r2:?}");
        // A constant target has no R².
        let flat = vec![1.0f32; half * 2];
        let fit = Ridge::fit(&x[..half * 3], &flat, 3, 2, 1e-3).unwrap();
        assert!(r2_per_dim(&fit.predict(&x[..half * 3]), &flat, 2)[0].is_nan());
        assert!(Ridge::fit(&x[..3], &y[..2], 3, 2, 1e-3).is_err());
    }
}
