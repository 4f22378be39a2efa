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
    /// Every layer's width, input first.
    pub fn sizes(&self) -> Vec<usize> {
        let mut sizes = vec![self.input];
        sizes.extend(&self.hidden);
        sizes.push(self.output);
        sizes
    }
}
