//! [`BoxSpace`]: a box in R^n, the only space deer's environments use.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// A (possibly unbounded) box `low <= x <= high` with a shape, as gymnasium's `Box`.
/// Deserializing checks the bounds as [`BoxSpace::new`] does.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawBoxSpace")]
pub struct BoxSpace {
    low: Vec<f64>,
    high: Vec<f64>,
    shape: Vec<usize>,
}

/// A [`BoxSpace`] as written, before its bounds are checked.
#[derive(Deserialize)]
struct RawBoxSpace {
    low: Vec<f64>,
    high: Vec<f64>,
    shape: Vec<usize>,
}

impl TryFrom<RawBoxSpace> for BoxSpace {
    type Error = Error;

    fn try_from(raw: RawBoxSpace) -> Result<Self> {
        BoxSpace::new(raw.low, raw.high, raw.shape)
    }
}

impl BoxSpace {
    /// A box with per-element bounds; `shape`'s product must equal the bounds' length.
    ///
    /// Bounds may be infinite; `low[i] <= high[i]` and no NaN.
    pub fn new(low: Vec<f64>, high: Vec<f64>, shape: Vec<usize>) -> Result<Self> {
        let n: usize = shape.iter().product();
        if low.len() != n || high.len() != n {
            return Err(Error::Space(format!(
                "box bounds have {} and {} elements but shape {shape:?} needs {n}",
                low.len(),
                high.len()
            )));
        }
        if let Some(i) = (0..n).find(|&i| low[i].is_nan() || high[i].is_nan() || low[i] > high[i]) {
            return Err(Error::Space(format!(
                "box bound {i} is invalid: low {} > high {} (or NaN)",
                low[i], high[i]
            )));
        }
        Ok(Self { low, high, shape })
    }

    /// A flat box of `n` elements with the same bounds everywhere.
    pub fn uniform(low: f64, high: f64, n: usize) -> Result<Self> {
        Self::new(vec![low; n], vec![high; n], vec![n])
    }

    /// Lower bounds, flattened.
    pub fn low(&self) -> &[f64] {
        &self.low
    }

    /// Upper bounds, flattened.
    pub fn high(&self) -> &[f64] {
        &self.high
    }

    /// The shape.
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    /// Number of elements (the product of the shape).
    pub fn dim(&self) -> usize {
        self.low.len()
    }

    /// Whether `x` has the right length and lies within the bounds.
    pub fn contains(&self, x: &[f64]) -> bool {
        x.len() == self.dim()
            && x.iter()
                .zip(self.low.iter().zip(&self.high))
                .all(|(v, (lo, hi))| lo <= v && v <= hi)
    }

    /// Errors unless `x` has this space's length; `what` names it in the message.
    pub fn check_len<T>(&self, x: &[T], what: &str) -> Result<()> {
        if x.len() == self.dim() {
            Ok(())
        } else {
            Err(Error::Space(format!(
                "{what} has {} elements but its space has {} (shape {:?})",
                x.len(),
                self.dim(),
                self.shape
            )))
        }
    }

    /// Clips every element of `x` into the bounds.
    pub fn clip(&self, x: &mut [f64]) {
        for (v, (lo, hi)) in x.iter_mut().zip(self.low.iter().zip(&self.high)) {
            *v = v.clamp(*lo, *hi);
        }
    }

    /// A random element, with gymnasium's law: uniform where both bounds are finite,
    /// standard normal where none is, and a shifted exponential where only one is.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f64> {
        self.low
            .iter()
            .zip(&self.high)
            .map(|(&lo, &hi)| match (lo.is_finite(), hi.is_finite()) {
                (true, true) => lo + (hi - lo) * rng.random::<f64>(),
                (false, false) => standard_normal(rng),
                (true, false) => lo + exponential(rng),
                (false, true) => hi - exponential(rng),
            })
            .collect()
    }

    /// [`BoxSpace::sample`] as `f32`, the type actions travel in.
    pub fn sample_f32<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f32> {
        self.sample(rng).into_iter().map(|v| v as f32).collect()
    }
}

/// A standard normal draw (Box-Muller).
fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    let u1 = 1.0 - rng.random::<f64>(); // in (0, 1]
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A unit-rate exponential draw.
fn exponential<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    -(1.0 - rng.random::<f64>()).ln()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn bounded_samples_stay_inside_and_are_seeded() {
        let space = BoxSpace::new(vec![-2.0, 0.0], vec![2.0, 1.0], vec![2]).unwrap();
        let mut a = ChaCha8Rng::seed_from_u64(3);
        let mut b = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..1000 {
            let x = space.sample(&mut a);
            assert!(space.contains(&x), "{x:?}");
            assert_eq!(x, space.sample(&mut b));
        }
    }

    #[test]
    fn unbounded_and_half_bounded_samples_respect_their_bounds() {
        let inf = f64::INFINITY;
        let space = BoxSpace::new(vec![-inf, 1.0, -inf], vec![inf, inf, -1.0], vec![3]).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let draws: Vec<Vec<f64>> = (0..4000).map(|_| space.sample(&mut rng)).collect();
        assert!(draws.iter().all(|x| space.contains(x)));
        let mean0 = draws.iter().map(|x| x[0]).sum::<f64>() / 4000.0;
        let mean1 = draws.iter().map(|x| x[1]).sum::<f64>() / 4000.0;
        assert!(mean0.abs() < 0.1, "normal mean {mean0}");
        assert!((mean1 - 2.0).abs() < 0.1, "1 + Exp(1) mean {mean1}");
    }

    #[test]
    fn invalid_boxes_and_lengths_are_errors() {
        assert!(BoxSpace::new(vec![1.0], vec![0.0], vec![1]).is_err());
        assert!(BoxSpace::new(vec![0.0; 2], vec![1.0; 2], vec![3]).is_err());
        let space = BoxSpace::uniform(-1.0, 1.0, 2).unwrap();
        let err = space.check_len(&[0.0f32; 3], "action").unwrap_err();
        assert!(err.to_string().contains("action has 3 elements"), "{err}");
        assert!(!space.contains(&[0.0, 2.0]));
        let bad = r#"{"low": [1.0], "high": [0.0], "shape": [1]}"#;
        assert!(serde_json::from_str::<BoxSpace>(bad).is_err());
        let good = serde_json::to_string(&space).unwrap();
        assert_eq!(serde_json::from_str::<BoxSpace>(&good).unwrap(), space);
        let mut x = vec![-3.0, 0.5];
        space.clip(&mut x);
        assert_eq!(x, vec![-1.0, 0.5]);
    }
}
