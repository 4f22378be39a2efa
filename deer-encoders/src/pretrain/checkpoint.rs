//! A pretraining folder's checkpoint: `model.safetensors` (the weights, PyTorch's layout)
//! and `model.toml` ([`ModelInfo`]: what rebuilds the model). It is written last, the
//! weights renamed into place after `model.toml`: a folder without `model.safetensors` is
//! a pretraining that did not finish.

use std::path::Path;

use deer_core::tensor_file::TensorFile;
use deer_core::{Error, Result, bounds};
use deer_run::manifest;
use deer_run::run_dir::RunDir;
use serde::{Deserialize, Serialize};

use crate::model_spec::ModelSpec;
use crate::seq2seq_model::{ModelShape, Seq2SeqModel};
use crate::state_normalization::StateNormalization;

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
    /// The statistics the model's states are standardised with (`normalize_states`);
    /// absent when it sees the env's states as they are.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normalization: Option<StateNormalization>,
}

impl ModelInfo {
    /// Writes `model` and this description into `dir` (weights last), then their hashes
    /// ([`deer_run::manifest`]), which [`ModelInfo::load`] checks.
    pub fn save(&self, model: &dyn Seq2SeqModel, dir: &Path) -> Result<()> {
        let text = toml::to_string(self)
            .map_err(|e| Error::Other(format!("cannot write the model's description: {e}")))?;
        let weights = dir.join(MODEL_FILE);
        let tmp = weights.with_extension("partial");
        model.save(&tmp)?;
        RunDir::write_atomic(&dir.join(MODEL_INFO_FILE), text.as_bytes())?;
        std::fs::rename(&tmp, &weights).map_err(|e| Error::io(&weights, e))?;
        manifest::write_files(dir, &[MODEL_INFO_FILE.into(), MODEL_FILE.into()])
    }

    /// A fingerprint of the checkpoint in `dir`: the SHA-256 of its two files' hashes, so
    /// it changes whenever either file does (a folder pretrained again in place).
    pub fn fingerprint(dir: &Path) -> Result<String> {
        let mut hashes = String::new();
        for file in [MODEL_INFO_FILE, MODEL_FILE] {
            let path = dir.join(file);
            let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
            hashes.push_str(&manifest::sha256_hex(&bytes));
        }
        Ok(manifest::sha256_hex(hashes.as_bytes()))
    }

    /// Checks the sizes (a hand-edited `model.toml` must not ask for terabytes).
    fn validate(&self) -> Result<()> {
        bounds::size("state_dim", self.state_dim, 1, bounds::MAX_DIM)?;
        bounds::size("action_dim", self.action_dim, 1, bounds::MAX_DIM)?;
        bounds::size("max_delay", self.max_delay, 1, deer_core::delay::MAX_DELAY)?;
        if let Some(stats) = &self.normalization {
            stats.validate(self.state_dim)?;
        }
        bounds::in_table("[model]", self.model.0.validate())
    }

    /// The model of the checkpoint in `dir` (a pretraining folder).
    pub fn load(dir: &Path) -> Result<(Self, Box<dyn Seq2SeqModel>)> {
        let path = dir.join(MODEL_INFO_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            Error::Other(format!(
                "{}: no pretrained seq2seq here ({}: {e}); a pretraining that did not finish \
                 leaves none",
                dir.display(),
                path.display()
            ))
        })?;
        if manifest::verify(dir)? == manifest::Verified::NoManifest {
            let weights = dir.join(MODEL_FILE);
            if TensorFile::open(&weights, "seq2seq weights")?.hashed() {
                // Written by a deer that hashes what it writes: the manifest was removed.
                return Err(Error::Other(format!(
                    "{}: corrupt: {} is missing",
                    dir.display(),
                    manifest::MANIFEST_FILE
                )));
            }
            log::warn!(
                "{} has no {} (written by a deer from before pretrained models were \
                 hashed): its files cannot be checked for corruption",
                dir.display(),
                manifest::MANIFEST_FILE
            );
        }
        let info: ModelInfo =
            toml::from_str(&text).map_err(|e| Error::Other(format!("{}: {e}", path.display())))?;
        info.validate()
            .map_err(|e| Error::Other(format!("{}: {e}", path.display())))?;
        let shape = ModelShape::new(info.state_dim, info.action_dim, info.max_delay);
        let mut model = info.model.0.build(&shape, 0)?;
        model.load(&dir.join(MODEL_FILE))?;
        Ok((info, model))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use deer_nn::seq2seq::{Seq2SeqBatch, Seq2SeqConfig};

    use super::*;
    use crate::gru_model::GruModelSpec;
    use crate::seq2seq_model::Seq2SeqModelSpec;

    #[test]
    fn a_checkpoint_reloads_the_same_model_and_an_untyped_one_is_a_gru() {
        let config = Seq2SeqConfig {
            hidden: 4,
            embedding: 3,
            ..Seq2SeqConfig::default()
        };
        let model = GruModelSpec(config.clone())
            .build(&ModelShape::new(2, 1, 2), 9)
            .unwrap();
        let info = ModelInfo {
            state_dim: 2,
            action_dim: 1,
            max_delay: 2,
            model: ModelSpec(Box::new(GruModelSpec(config))),
            normalization: None,
        };
        let dir = tempfile::tempdir().unwrap();
        info.save(model.as_ref(), dir.path()).unwrap();
        let text = std::fs::read_to_string(dir.path().join(MODEL_INFO_FILE)).unwrap();
        assert!(text.contains("type = \"gru\""), "{text}");
        let (back, mut loaded) = ModelInfo::load(dir.path()).unwrap();
        assert_eq!(back.max_delay, 2);
        let batch = Seq2SeqBatch {
            states: vec![0.3, -0.2],
            actions: vec![0.5, -0.5],
            targets: vec![0.1, 0.2, 0.3, 0.4],
            delays: vec![2],
            max_delay: 2,
            state_dim: 2,
            action_dim: 1,
        };
        let mut original = model;
        assert_eq!(
            loaded.row_errors(&batch).unwrap(),
            original.row_errors(&batch).unwrap()
        );
        // Edited after it was written: refused, naming the file.
        let untyped = text.replace("type = \"gru\"\n", "");
        std::fs::write(dir.path().join(MODEL_INFO_FILE), &untyped).unwrap();
        let e = ModelInfo::load(dir.path()).err().unwrap().to_string();
        assert!(e.contains("model.toml: corrupt: its SHA-256 is"), "{e}");
        // Without its manifest, a folder whose weights carry their hash (written by a deer
        // that hashes) is refused too.
        std::fs::remove_file(dir.path().join(manifest::MANIFEST_FILE)).unwrap();
        let e = ModelInfo::load(dir.path()).err().unwrap().to_string();
        assert!(e.ends_with("corrupt: SHA256SUMS is missing"), "{e}");
        // A model.toml that names no type (written before models were plugins; the whole
        // old folder is tests/checkpoint_compat.rs's fixture) is a GRU.
        manifest::write(dir.path()).unwrap();
        let (old, _) = ModelInfo::load(dir.path()).unwrap();
        assert_eq!(old.model.0.typetag_name(), "gru");
        // A folder whose weights never landed is no checkpoint.
        std::fs::remove_file(dir.path().join(MODEL_FILE)).unwrap();
        assert!(ModelInfo::load(dir.path()).is_err());
    }

    #[test]
    fn a_folder_pretrained_again_in_place_has_a_new_fingerprint() {
        let config = Seq2SeqConfig {
            hidden: 4,
            embedding: 3,
            ..Seq2SeqConfig::default()
        };
        let info = ModelInfo {
            state_dim: 2,
            action_dim: 1,
            max_delay: 2,
            model: ModelSpec(Box::new(GruModelSpec(config.clone()))),
            normalization: None,
        };
        let shape = ModelShape::new(2, 1, 2);
        let dir = tempfile::tempdir().unwrap();
        let first = GruModelSpec(config.clone()).build(&shape, 1).unwrap();
        info.save(first.as_ref(), dir.path()).unwrap();
        let before = ModelInfo::fingerprint(dir.path()).unwrap();
        assert_eq!(ModelInfo::fingerprint(dir.path()).unwrap(), before);
        // The same description, other weights: what an offline stage keyed by the folder's
        // path alone would have taken for the old model.
        let second = GruModelSpec(config).build(&shape, 2).unwrap();
        info.save(second.as_ref(), dir.path()).unwrap();
        let after = ModelInfo::fingerprint(dir.path()).unwrap();
        assert_ne!(after, before);
        assert_eq!(after.len(), 64);
    }
}
