//! Adam with PyTorch's defaults and arithmetic: on a flat parameter vector
//! ([`SliceAdam`]: the fast path's networks, and, parameter by parameter, the autodiff
//! path's [`crate::autodiff::Adam`]) and on one scalar ([`ScalarAdam`], SAC's `log α`).

use serde::{Deserialize, Serialize};

/// Adam's settings. The defaults are PyTorch's `torch.optim.Adam` (betas 0.9/0.999,
/// eps 1e-8; burn's own default eps is 1e-5), which CleanRL's and SB3's SAC use.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdamSettings {
    /// β₁, the decay of the first moment (default 0.9).
    pub beta1: f32,
    /// β₂, the decay of the second moment (default 0.999).
    pub beta2: f32,
    /// ε, added to the root of the second moment (default 1e-8).
    pub eps: f32,
}

impl AdamSettings {
    /// Checks the settings (`field` names the table in errors): β₁ and β₂ in `[0, 1)`,
    /// ε in `(0, 1]`. Each is an `f32`, so a value too large for one (`1e39`) reads as
    /// infinity and is refused here too.
    pub fn validate(&self, field: &str) -> deer_core::Result<()> {
        use std::ops::Bound::{Excluded, Included};
        for (name, v) in [("beta1", self.beta1), ("beta2", self.beta2)] {
            deer_core::bounds::real(
                &format!("{field}.{name}"),
                f64::from(v),
                Included(0.0),
                Excluded(1.0),
            )?;
        }
        deer_core::bounds::real(
            &format!("{field}.eps"),
            f64::from(self.eps),
            Excluded(0.0),
            Included(1.0),
        )
    }
}

impl Default for AdamSettings {
    fn default() -> Self {
        Self {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

/// Adam's moments for a flat parameter vector, stepped in one pass with the arithmetic of
/// PyTorch's `torch.optim.Adam` (single-tensor path): `m ← β₁ m + (1−β₁) g`,
/// `v ← β₂ v + (1−β₂) g²`, `θ ← θ − (lr / (1−β₁ᵗ)) · m / (sqrt(v) / sqrt(1−β₂ᵗ) + ε)`,
/// except that moments below `f32::MIN_POSITIVE` (subnormal) are flushed to 0.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SliceAdam {
    /// The first moments, one per parameter.
    pub m: Vec<f32>,
    /// The second moments, one per parameter.
    pub v: Vec<f32>,
    /// Steps taken.
    pub t: u64,
}

impl SliceAdam {
    /// Fresh moments for `len` parameters.
    pub fn new(len: usize) -> Self {
        Self {
            m: vec![0.0; len],
            v: vec![0.0; len],
            t: 0,
        }
    }

    /// One step on `params` with gradients `grads`.
    ///
    /// # Panics
    /// If `params`, `grads` and the moments differ in length.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32], lr: f64, settings: &AdamSettings) {
        assert!(
            params.len() == grads.len() && grads.len() == self.m.len(),
            "Adam: {} parameters, {} gradients, {} moments",
            params.len(),
            grads.len(),
            self.m.len()
        );
        self.t += 1;
        let t = i32::try_from(self.t).unwrap_or(i32::MAX);
        let (b1, b2) = (settings.beta1, settings.beta2);
        let step_size = (lr / (1.0 - f64::from(b1).powi(t))) as f32;
        // sqrt(v) / sqrt(1−β₂ᵗ) as a product with the reciprocal: one division per
        // parameter instead of two (within an ulp of PyTorch's quotient).
        let inv_bias_correction2_sqrt = (1.0 / (1.0 - f64::from(b2).powi(t)).sqrt()) as f32;
        let eps = settings.eps;
        for (((p, g), m), v) in params
            .iter_mut()
            .zip(grads)
            .zip(&mut self.m)
            .zip(&mut self.v)
        {
            // Moments that decay below the smallest normal f32 (a parameter whose gradient
            // stays 0, e.g. into a dead ReLU) are flushed to 0: subnormal arithmetic is
            // ~100x slower on x86 and made Adam a third of a training update.
            let m_next = *m + (g - *m) * (1.0 - b1);
            let v_next = *v * b2 + (1.0 - b2) * g * g;
            *m = if m_next.abs() < f32::MIN_POSITIVE {
                0.0
            } else {
                m_next
            };
            *v = if v_next < f32::MIN_POSITIVE {
                0.0
            } else {
                v_next
            };
            *p -= step_size * *m / (v.sqrt() * inv_bias_correction2_sqrt + eps);
        }
    }
}

/// Adam on one scalar (SAC's `log α`), with PyTorch's update arithmetic:
/// `θ -= lr · m̂ / (sqrt(v̂) + ε)`, `m̂ = m / (1-β₁ᵗ)`, `v̂ = v / (1-β₂ᵗ)`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ScalarAdam {
    /// The first moment.
    pub m: f64,
    /// The second moment.
    pub v: f64,
    /// Steps taken.
    pub t: u64,
}

impl ScalarAdam {
    /// One step on `theta` with gradient `grad`.
    pub fn step(&mut self, theta: &mut f64, grad: f64, lr: f64, settings: &AdamSettings) {
        let (b1, b2) = (f64::from(settings.beta1), f64::from(settings.beta2));
        self.t += 1;
        self.m = b1 * self.m + (1.0 - b1) * grad;
        self.v = b2 * self.v + (1.0 - b2) * grad * grad;
        let t = i32::try_from(self.t).unwrap_or(i32::MAX);
        let m_hat = self.m / (1.0 - b1.powi(t));
        let v_hat = self.v / (1.0 - b2.powi(t));
        *theta -= lr * m_hat / (v_hat.sqrt() + f64::from(settings.eps));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_slice_step_moves_each_parameter_by_lr_towards_its_gradients_sign() {
        let mut adam = SliceAdam::new(3);
        let mut params = vec![1.0f32, 2.0, 3.0];
        adam.step(
            &mut params,
            &[0.5, -2.0, 0.0],
            0.01,
            &AdamSettings::default(),
        );
        assert!((params[0] - 0.99).abs() < 1e-6);
        assert!((params[1] - 2.01).abs() < 1e-6);
        assert_eq!(params[2], 3.0);
        assert_eq!(adam.t, 1);
    }

    #[test]
    fn the_first_scalar_step_moves_by_lr_in_the_gradients_direction() {
        let mut adam = ScalarAdam::default();
        let mut theta = 1.0;
        adam.step(&mut theta, 0.5, 0.01, &AdamSettings::default());
        // m̂ = g, v̂ = g²: the first step is lr · g / (|g| + ε).
        assert!((theta - (1.0 - 0.01 * 0.5 / (0.5 + 1e-8))).abs() < 1e-12);
        assert_eq!(adam.t, 1);
    }
}
