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
            m: file.f32s("m", &[len])?,
            v: file.f32s("v", &[len])?,
            t: steps as u64,
        };
        Ok(())
    }
}
