//! [`MlpConfig`]: the sizes of a multilayer perceptron, on either path.

/// The sizes of a perceptron `Linear → ReLU → … → Linear`: `input`, then `hidden`, then
/// `output` ([`crate::DenseMlp`] on the fast path, [`crate::autodiff::Mlp`] on burn).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MlpConfig {
    /// Input features.
    pub input: usize,
    /// Hidden layer widths (each followed by a ReLU).
    pub hidden: Vec<usize>,
    /// Output features (no activation).
    pub output: usize,
}

impl MlpConfig {
    /// The perceptron from `input` through `hidden` to `output`.
    pub fn new(input: usize, hidden: &[usize], output: usize) -> Self {
        Self {
            input,
            hidden: hidden.to_vec(),
            output,
        }
    }

    /// Its weights and biases, `Σ (inputs + 1) · outputs` over the layers (in `u128`, so
    /// that a memory estimate of unchecked sizes cannot overflow).
    pub fn parameter_count(&self) -> u128 {
        self.sizes()
            .windows(2)
            .map(|w| (w[0] as u128 + 1) * w[1] as u128)
            .sum()
    }

    /// Every layer's width, input first.
    pub fn sizes(&self) -> Vec<usize> {
        let mut sizes = vec![self.input];
        sizes.extend(&self.hidden);
        sizes.push(self.output);
        sizes
    }
}
