//! A pretraining folder's checkpoint: `model.safetensors` (the weights, PyTorch's layout)
//! and `model.toml` ([`ModelInfo`]: what rebuilds the model). It is written last, the
//! weights renamed into place after `model.toml`: a folder without `model.safetensors` is
//! a pretraining that did not finish.

use std::path::Path;

use deer_core::run_dir::RunDir;
use deer_core::{Error, Result};
use serde::{Deserialize, Serialize};

use crate::seq2seq_model::{ModelSpec, Seq2SeqModel};

/// The checkpoint's weights file.
pub const MODEL_FILE: &str = "model.safetensors";
/// The checkpoint's sizes file.
pub const MODEL_INFO_FILE: &str = "model.toml";

/// What a checkpoint's model is rebuilt from (`model.toml`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelInfo {
    /// Values per state.
    pub state_dim: usize,
    /// Values per action.
    pub action_dim: usize,
    /// The `D` it was trained for.
    pub max_delay: usize,
    /// The model's spec (its `type`, `gru` when absent, and its fields).
    pub model: ModelSpec,
}

impl ModelInfo {
    /// Writes `model` and this description into `dir` (weights last).
    pub fn save(&self, model: &dyn Seq2SeqModel, dir: &Path) -> Result<()> {
        let text = toml::to_string(self)
            .map_err(|e| Error::Other(format!("cannot write the model's description: {e}")))?;
        let weights = dir.join(MODEL_FILE);
        let tmp = weights.with_extension("partial");
        model.save(&tmp)?;
        RunDir::write_atomic(&dir.join(MODEL_INFO_FILE), text.as_bytes())?;
        std::fs::rename(&tmp, &weights).map_err(|e| Error::io(&weights, e))
    }

    /// The model of the checkpoint in `dir` (a pretraining folder).
    pub fn load(dir: &Path) -> Result<(Self, Box<dyn Seq2SeqModel>)> {
        let path = dir.join(MODEL_INFO_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            Error::Other(format!(
                "{}: no pretrained seq2seq here ({e}); a pretraining that did not finish \
                 leaves none",
                dir.display()
            ))
        })?;
        let info: ModelInfo =
            toml::from_str(&text).map_err(|e| Error::Other(format!("{}: {e}", path.display())))?;
        info.model
            .0
            .validate()
            .map_err(|e| Error::Other(format!("{}: {e}", path.display())))?;
        let mut model = info.model.0.build(info.state_dim, info.action_dim, 0)?;
        model.load(&dir.join(MODEL_FILE))?;
        Ok((info, model))
    }
}
