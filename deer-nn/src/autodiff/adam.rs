//! [`Adam`]: PyTorch's Adam for a burn module, with a state that saves and loads (so a
//! resumed run continues exactly).
//!
//! The arithmetic is the fast path's [`SliceAdam`] (PyTorch's single-tensor Adam) over the
//! module's parameters flattened by [`super::params`]: one Adam in deer. burn's own
//! `AdamConfig` differs (ε 1e-5 by default, bias corrections in f32) and keeps its state
//! by parameter ids, which a weights file does not carry.

use std::collections::BTreeMap;
use std::path::Path;

use burn::module::Module;
use burn::tensor::Gradients;
use deer_core::tensor_file::{self, Column, TensorFile};
use deer_core::{Error, Result};

use super::params::{flat_gradients, flat_values, set_flat};
use crate::{AdamSettings, SliceAdam};

/// The `format` tag of an [`Adam`] state file.
pub const ADAM_FORMAT: &str = "deer-adam-v1";

/// Adam over a burn module's parameters: its settings and its moments.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Adam {
    /// β₁, β₂ and ε (PyTorch's defaults).
    pub settings: AdamSettings,
    state: SliceAdam,
}

impl Adam {
    /// An Adam with no step taken (its moments are sized at the first step).
    pub fn new(settings: AdamSettings) -> Self {
        Self {
            settings,
            state: SliceAdam::default(),
        }
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.state.t
    }

    /// One step of learning rate `lr` on `module` with the gradients `grads` (from
    /// `loss.backward()`; a parameter without one gets a zero gradient, as PyTorch's Adam
    /// would skip it only when its `.grad` is `None`). Returns the stepped module.
    pub fn step<M: Module>(&mut self, module: M, grads: &Gradients, lr: f64) -> Result<M> {
        let mut params = flat_values(&module)?;
        let g = flat_gradients(&module, grads)?;
        if self.state.t == 0 && self.state.m.len() != params.len() {
            self.state = SliceAdam::new(params.len());
        }
        if self.state.m.len() != params.len() {
            return Err(Error::Other(format!(
                "Adam: its moments are for {} parameters, the module has {}",
                self.state.m.len(),
                params.len()
            )));
        }
        self.state.step(&mut params, &g, lr, &self.settings);
        set_flat(module, &params)
    }

    /// Writes the moments and the step count to `path`.
    pub fn save(&self, path: &Path) -> Result<()> {
        let len = self.state.m.len();
        let columns = [
            Column::f32("m", vec![len], &self.state.m),
            Column::f32("v", vec![len], &self.state.v),
        ];
        let metadata = BTreeMap::from([
            ("format".to_string(), ADAM_FORMAT.to_string()),
            ("steps".to_string(), self.state.t.to_string()),
            ("parameters".to_string(), len.to_string()),
        ]);
        tensor_file::write(path, &columns, &metadata)
    }

    /// Reads what [`Adam::save`] wrote (the settings stay this Adam's).
    pub fn load(&mut self, path: &Path) -> Result<()> {
        let file = TensorFile::read(path, ADAM_FORMAT, "an Adam state")?;
        let len = file.number("parameters")?;
        let steps = file.number("steps")?;
        self.state = SliceAdam {
            m: file.finite_f32s("m", &[len])?,
            v: file.finite_f32s("v", &[len])?,
            t: steps as u64,
        };
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::autodiff::params::{self, flat_values, polyak};
    use crate::autodiff::{Mlp, matrix, train_device};
    use crate::{DenseMlp, MlpConfig, Tape};

    const ROWS: usize = 4;

    fn config() -> MlpConfig {
        MlpConfig {
            input: 3,
            hidden: vec![5],
            output: 2,
        }
    }

    fn data() -> (Vec<f32>, Vec<f32>) {
        let x = (0..ROWS * 3).map(|i| (i as f32 * 0.37).sin()).collect();
        let y = (0..ROWS * 2).map(|i| (i as f32 * 0.51).cos()).collect();
        (x, y)
    }

    /// One Adam step of `mlp` on the mean squared error of its outputs against `y`.
    fn burn_step(mlp: Mlp, adam: &mut Adam) -> Mlp {
        let device = train_device();
        let (x, y) = data();
        let out = mlp.forward(matrix(x, ROWS, 3, &device));
        let loss = (out - matrix(y, ROWS, 2, &device)).square().mean();
        adam.step(mlp, &loss.backward(), 1e-2).unwrap()
    }

    #[test]
    fn burn_with_this_adam_trains_as_the_fast_path_does() {
        let seed = || ChaCha8Rng::seed_from_u64(7);
        let mut mlp = Mlp::init(&config(), &mut seed(), &train_device());
        let mut dense = DenseMlp::init(&config(), &mut seed());
        assert_eq!(flat_values(&mlp).unwrap(), dense.params());
        let (mut adam, mut slice) = (Adam::default(), SliceAdam::new(dense.params().len()));
        let (x, y) = data();
        let (mut tape, mut grads) = (Tape::default(), vec![0.0; dense.params().len()]);
        for _ in 0..3 {
            mlp = burn_step(mlp, &mut adam);
            // The same loss by hand: d/dout of mean (out - y)² is 2 (out - y) / n.
            let out = dense.forward(&x, ROWS, &mut tape).to_vec();
            let upstream: Vec<f32> = out
                .iter()
                .zip(&y)
                .map(|(o, t)| 2.0 * (o - t) / out.len() as f32)
                .collect();
            dense.backward(&x, &mut tape, &upstream, Some(&mut grads), None);
            slice.step(dense.params_mut(), &grads, 1e-2, &AdamSettings::default());
        }
        assert_eq!(adam.steps(), 3);
        for (a, b) in flat_values(&mlp).unwrap().iter().zip(dense.params()) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn weights_and_adam_state_saved_and_loaded_continue_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let (weights, state) = (
            dir.path().join("w.safetensors"),
            dir.path().join("adam.safetensors"),
        );
        let mut mlp = Mlp::init(
            &config(),
            &mut ChaCha8Rng::seed_from_u64(1),
            &train_device(),
        );
        let mut adam = Adam::default();
        for _ in 0..2 {
            mlp = burn_step(mlp, &mut adam);
        }
        params::save(&mlp, &weights, "test-mlp-v1").unwrap();
        adam.save(&state).unwrap();
        let straight = burn_step(mlp, &mut adam);

        // Another network and a fresh Adam, loaded from the files, then the same step.
        let other = Mlp::init(
            &config(),
            &mut ChaCha8Rng::seed_from_u64(2),
            &train_device(),
        );
        let mut resumed = params::load(other, &weights, "test-mlp-v1").unwrap();
        let mut loaded = Adam::default();
        loaded.load(&state).unwrap();
        assert_eq!(loaded.steps(), 2);
        resumed = burn_step(resumed, &mut loaded);
        assert_eq!(
            flat_values(&resumed).unwrap(),
            flat_values(&straight).unwrap()
        );

        // The file is PyTorch's layout: the first layer's weight is [out, in].
        let file = crate::weights::WeightsFile::read(&weights, "test-mlp-v1", "test").unwrap();
        assert!(file.get("layers.0.weight", &[5, 3]).is_ok());
        assert!(params::load(resumed, &weights, "other-format").is_err());
    }

    #[test]
    fn polyak_blends_and_keeps_the_target_frozen() {
        let device = crate::autodiff::plain_device();
        let online = Mlp::init(&config(), &mut ChaCha8Rng::seed_from_u64(1), &device);
        let target = Mlp::init(&config(), &mut ChaCha8Rng::seed_from_u64(2), &device);
        let (o, t) = (flat_values(&online).unwrap(), flat_values(&target).unwrap());
        let blended = polyak(target, &online, 0.25).unwrap();
        for ((b, o), t) in flat_values(&blended).unwrap().iter().zip(&o).zip(&t) {
            assert!((b - (0.25 * o + 0.75 * t)).abs() < 1e-6);
        }
        assert!(!blended.layers[0].weight.val().is_require_grad());
    }
}
