//! The numbers of a report: the normalized score, mean and spread over seeds, and the 95%
//! confidence half-width of a mean.

/// The two reference returns of the normalized score.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Normalization {
    /// The random policy's return (score 0).
    pub random: f64,
    /// The expert's return (score 1).
    pub expert: f64,
}

impl Normalization {
    /// `(r - random) / (expert - random)`.
    pub fn score(&self, r: f64) -> f64 {
        (r - self.random) / (self.expert - self.random)
    }

    /// Each return's score.
    pub fn scores(&self, returns: &[f64]) -> Vec<f64> {
        returns.iter().map(|&r| self.score(r)).collect()
    }
}

/// Mean, standard deviation and variance (the population's, over the seeds, as the
/// paper's tables report them).
pub fn mean_and_spread(values: &[f64]) -> (f64, f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt(), var)
}

/// The half-width of the 95% confidence interval of the mean of `values`: Student's t
/// quantile for `n − 1` degrees of freedom times the standard error (sample standard
/// deviation / √n); 0 for fewer than two values.
pub fn ci95_half_width(values: &[f64]) -> f64 {
    let n = values.len();
    if n < 2 {
        return 0.0;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let sample_var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    t_975(n - 1) * (sample_var / n as f64).sqrt()
}

/// Student's t 0.975 quantile for `df` degrees of freedom (tabulated to 30, then the
/// normal quantile 1.96 with the first two terms of the Cornish–Fisher expansion in
/// `1/df`, within 1e-4 beyond).
fn t_975(df: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::INFINITY,
        1..=30 => TABLE[df - 1],
        _ => 1.959_964 + 2.372 / df as f64 + 2.82 / (df * df) as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scores_spreads_and_intervals() {
        let n = Normalization {
            random: -1200.0,
            expert: -150.0,
        };
        assert!((n.score(-150.0) - 1.0).abs() < 1e-12);
        assert!((n.score(-675.0) - 0.5).abs() < 1e-12);
        assert_eq!(mean_and_spread(&[1.0, 3.0]), (2.0, 1.0, 1.0));
        // scipy.stats.t.ppf(0.975, 2) * stdev([1, 2, 3]) / sqrt(3) = 2.4841
        assert!((ci95_half_width(&[1.0, 2.0, 3.0]) - 2.4841).abs() < 1e-3);
        assert_eq!(ci95_half_width(&[5.0]), 0.0);
        // t(0.975, 40) = 2.0211, t(0.975, 100) = 1.9840
        assert!((t_975(40) - 2.0211).abs() < 1e-4);
        assert!((t_975(100) - 1.9840).abs() < 1e-4);
    }
}
