//! [`StateNormalization`]: the per-dimension mean and standard deviation of a dataset's
//! states, which a pretraining with `normalize_states = true` standardises states with.
//!
//! The paper says nothing about normalising the seq2seq's inputs. Unnormalised,
//! HalfCheetah's joint velocities (standard deviations up to ~10) dominate the MSE and the
//! positions (~0.1) barely count. With the option, the model is trained on
//! `(s - mean) / std`, the statistics are stored in the checkpoint's `model.toml`, and the
//! online encoders standardise every received state before the model sees it and turn
//! DOLPS's prediction back into the env's units (the representation, `h`, has no units).

use deer_core::{Error, Result};
use serde::{Deserialize, Serialize};

/// A standard deviation below this (a dimension that never moves) is taken as 1: such a
/// dimension is only shifted by its mean.
pub const MIN_STD: f64 = 1e-6;

/// Per-dimension statistics of states; `normalize` maps a state to zero mean and unit
/// variance over the data they were measured on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateNormalization {
    /// The mean of each dimension.
    pub mean: Vec<f32>,
    /// The standard deviation of each dimension (population; [`MIN_STD`] and below read 1).
    pub std: Vec<f32>,
}

impl StateNormalization {
    /// The statistics of `states`, rows of `dim` values one after the other (accumulated in
    /// `f64`).
    pub fn of_rows<'a>(rows: impl Iterator<Item = &'a [f32]>, dim: usize) -> Result<Self> {
        let (mut sum, mut squares, mut n) = (vec![0.0f64; dim], vec![0.0f64; dim], 0usize);
        for row in rows {
            for ((s, q), &x) in sum.iter_mut().zip(&mut squares).zip(row) {
                *s += f64::from(x);
                *q += f64::from(x) * f64::from(x);
            }
            n += 1;
        }
        if n == 0 {
            return Err(Error::spec(
                "normalize_states: there are no training states to measure",
            ));
        }
        let count = n as f64;
        let mean: Vec<f64> = sum.iter().map(|s| s / count).collect();
        let std = squares
            .iter()
            .zip(&mean)
            .map(|(q, m)| {
                let sd = (q / count - m * m).max(0.0).sqrt();
                if sd < MIN_STD { 1.0 } else { sd as f32 }
            })
            .collect();
        Ok(Self {
            mean: mean.iter().map(|&m| m as f32).collect(),
            std,
        })
    }

    /// Values per state.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Checks that it fits `dim`-value states and holds finite means and positive, finite
    /// deviations (`model.toml` can be edited by hand).
    pub fn validate(&self, dim: usize) -> Result<()> {
        if self.mean.len() != dim || self.std.len() != dim {
            return Err(Error::spec(format!(
                "[normalization] holds {} means and {} deviations for {dim}-value states",
                self.mean.len(),
                self.std.len()
            )));
        }
        if let Some(k) = self.mean.iter().position(|m| !m.is_finite()) {
            return Err(Error::spec(format!(
                "[normalization] mean[{k}] = {} is not finite",
                self.mean[k]
            )));
        }
        if let Some(k) = self.std.iter().position(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(Error::spec(format!(
                "[normalization] std[{k}] = {} is not a positive finite number",
                self.std[k]
            )));
        }
        Ok(())
    }

    /// Standardises `states` (one or more states, one after the other) in place.
    pub fn normalize(&self, states: &mut [f32]) {
        for state in states.chunks_exact_mut(self.dim().max(1)) {
            for ((x, m), s) in state.iter_mut().zip(&self.mean).zip(&self.std) {
                *x = (*x - m) / s;
            }
        }
    }

    /// The inverse of [`StateNormalization::normalize`], in place.
    pub fn denormalize(&self, states: &mut [f32]) {
        for state in states.chunks_exact_mut(self.dim().max(1)) {
            for ((x, m), s) in state.iter_mut().zip(&self.mean).zip(&self.std) {
                *x = *x * s + m;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn standardises_each_dimension_and_inverts() {
        let rows = [[1.0f32, 5.0, 3.0], [3.0, 5.0, -1.0]];
        let stats = StateNormalization::of_rows(rows.iter().map(|r| &r[..]), 3).unwrap();
        assert_eq!(stats.mean, [2.0, 5.0, 1.0]);
        // The constant dimension is only shifted.
        assert_eq!(stats.std, [1.0, 1.0, 2.0]);
        let mut both = [1.0f32, 5.0, 3.0, 3.0, 5.0, -1.0];
        stats.normalize(&mut both);
        assert_eq!(both, [-1.0, 0.0, 1.0, 1.0, 0.0, -1.0]);
        stats.denormalize(&mut both);
        assert_eq!(both, [1.0, 5.0, 3.0, 3.0, 5.0, -1.0]);
        stats.validate(3).unwrap();
        assert!(stats.validate(2).is_err());
        let mut bad = stats.clone();
        bad.std[1] = 0.0;
        assert!(
            bad.validate(3)
                .unwrap_err()
                .to_string()
                .contains("std[1] = 0")
        );
        assert!(StateNormalization::of_rows(std::iter::empty(), 3).is_err());
    }
}
