//! [`Mlp`]: linear layers with ReLU between them.

use burn::module::Param;
use burn::nn::Linear;
use burn::prelude::*;
use burn::tensor::TensorData;
use rand::Rng;

use super::tensor::matrix;

/// The sizes of an [`Mlp`]: `input`, then `hidden`, then `output`.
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
    /// Initialises the layers as PyTorch's `nn.Linear` does (weights and biases uniform in
    /// `±1/sqrt(fan_in)`, i.e. Kaiming-uniform with `a = sqrt(5)`), drawing from `rng` so a
    /// seed reproduces the network.
    pub fn init<R: Rng + ?Sized>(&self, rng: &mut R, device: &Device) -> Mlp {
        let mut sizes = vec![self.input];
        sizes.extend(&self.hidden);
        sizes.push(self.output);
        let layers = sizes
            .windows(2)
            .map(|w| {
                let (fan_in, fan_out) = (w[0], w[1]);
                let bound = 1.0 / (fan_in as f32).sqrt();
                let mut uniform = |n: usize| -> Vec<f32> {
                    (0..n).map(|_| rng.random_range(-bound..=bound)).collect()
                };
                let weight = matrix(uniform(fan_in * fan_out), fan_in, fan_out, device);
                let bias = Tensor::from_data(TensorData::new(uniform(fan_out), [fan_out]), device);
                Linear {
                    weight: Param::from_tensor(weight),
                    bias: Some(Param::from_tensor(bias)),
                }
            })
            .collect();
        Mlp { layers }
    }
}

/// A multilayer perceptron: `Linear → ReLU → ... → Linear`. Weights are `[in, out]` (burn's
/// layout; PyTorch's is `[out, in]`, see [`super::store`]).
#[derive(Module, Debug)]
pub struct Mlp {
    /// The layers, input first.
    pub layers: Vec<Linear>,
}

impl Mlp {
    /// `x` (`[batch, input]`) through every layer.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len().saturating_sub(1);
        self.layers.iter().enumerate().fold(x, |x, (i, layer)| {
            let y = layer.forward(x);
            if i < last {
                burn::tensor::activation::relu(y)
            } else {
                y
            }
        })
    }

    /// The hidden features (all layers but the last, with their ReLUs) and the last layer,
    /// for networks with several heads on one trunk.
    pub fn trunk(&self, x: Tensor<2>) -> Tensor<2> {
        self.layers.iter().fold(x, |x, layer| {
            burn::tensor::activation::relu(layer.forward(x))
        })
    }

    /// `tau * online + (1 - tau) * self`, layer by layer (Polyak averaging of a target
    /// network). `online` may live on the autodiff device; `self` keeps its own device.
    pub fn polyak_from(&mut self, online: &Mlp, tau: f32) {
        for (target, source) in self.layers.iter_mut().zip(&online.layers) {
            let device = target.weight.val().device();
            let blend = |t: Tensor<2>, s: Tensor<2>| {
                t.mul_scalar(1.0 - tau) + s.without_autodiff().to_device(&device).mul_scalar(tau)
            };
            target.weight = Param::from_tensor(blend(target.weight.val(), source.weight.val()));
            if let (Some(tb), Some(sb)) = (&target.bias, &source.bias) {
                let b = tb.val().mul_scalar(1.0 - tau)
                    + sb.val()
                        .without_autodiff()
                        .to_device(&device)
                        .mul_scalar(tau);
                target.bias = Some(Param::from_tensor(b));
            }
        }
    }
}
