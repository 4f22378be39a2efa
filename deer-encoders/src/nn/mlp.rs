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
            .map(|w| init_linear(w[0], w[1], rng, device))
            .collect();
        Mlp { layers }
    }
}

/// A `fan_in → fan_out` linear layer initialised as PyTorch's `nn.Linear` (weights and bias
/// uniform in `±1/sqrt(fan_in)`), drawn from `rng`.
pub fn init_linear<R: Rng + ?Sized>(
    fan_in: usize,
    fan_out: usize,
    rng: &mut R,
    device: &Device,
) -> Linear {
    init_linear_with_bound(fan_in, fan_out, 1.0 / (fan_in as f32).sqrt(), rng, device)
}

/// A `fan_in → fan_out` linear layer with weights and bias uniform in `±bound`.
pub fn init_linear_with_bound<R: Rng + ?Sized>(
    fan_in: usize,
    fan_out: usize,
    bound: f32,
    rng: &mut R,
    device: &Device,
) -> Linear {
    let mut uniform =
        |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-bound..=bound)).collect() };
    let weight = matrix(uniform(fan_in * fan_out), fan_in, fan_out, device);
    let bias = Tensor::from_data(TensorData::new(uniform(fan_out), [fan_out]), device);
    Linear {
        weight: Param::from_tensor(weight),
        bias: Some(Param::from_tensor(bias)),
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

    /// Every layer, each followed by a ReLU: the trunk of a network with several heads
    /// (the heads are other `Mlp`s).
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::nn::tensor::{matrix, train_device, values};
    use rand::SeedableRng;

    #[test]
    fn every_parameter_receives_a_gradient() {
        // burn initialises parameters lazily, and a lazily frozen parameter gets no
        // gradient without any error: check each one.
        let device = train_device();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mlp = MlpConfig {
            input: 3,
            hidden: vec![4, 4],
            output: 2,
        }
        .init(&mut rng, &device);
        let x = matrix(vec![0.5, -1.0, 2.0, 1.0, 0.0, -0.5], 2, 3, &device);
        let grads = mlp.forward(x).square().mean().backward();
        for (i, layer) in mlp.layers.iter().enumerate() {
            let w = values(layer.weight.val().grad(&grads).unwrap()).unwrap();
            assert!(
                w.iter().any(|g| *g != 0.0),
                "layer {i} weight gradient is all zero"
            );
            let b = layer.bias.as_ref().unwrap().val().grad(&grads);
            assert!(b.is_some(), "layer {i} bias has no gradient");
        }
    }

    #[test]
    fn a_seed_reproduces_the_weights_and_polyak_blends() {
        let device = crate::nn::tensor::plain_device();
        let config = MlpConfig {
            input: 2,
            hidden: vec![3],
            output: 1,
        };
        let init = |seed| config.init(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed), &device);
        let (a, b) = (init(1), init(1));
        let w = |m: &Mlp| values(m.layers[0].weight.val()).unwrap();
        assert_eq!(w(&a), w(&b));
        let mut target = init(2);
        let before = w(&target);
        target.polyak_from(&a, 0.25);
        for ((t, s), new) in before.iter().zip(w(&a)).zip(w(&target)) {
            assert!((new - (0.75 * t + 0.25 * s)).abs() < 1e-6);
        }
    }

    #[test]
    fn safetensors_round_trip() {
        let device = crate::nn::tensor::plain_device();
        let config = MlpConfig {
            input: 2,
            hidden: vec![3],
            output: 1,
        };
        let a = config.init(&mut rand_chacha::ChaCha8Rng::seed_from_u64(1), &device);
        let mut b = config.init(&mut rand_chacha::ChaCha8Rng::seed_from_u64(2), &device);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mlp.safetensors");
        crate::nn::store::save(&a, &path).unwrap();
        crate::nn::store::load(&mut b, &path).unwrap();
        for (la, lb) in a.layers.iter().zip(&b.layers) {
            assert_eq!(
                values(la.weight.val()).unwrap(),
                values(lb.weight.val()).unwrap()
            );
        }
        assert!(crate::nn::store::load(&mut b, &dir.path().join("missing.safetensors")).is_err());
    }
}
