//! The online encoders of a pretrained seq2seq model, frozen: `pretrained_seq2seq` (DEER:
//! the encoder's state after the last action, `h_{d+1}`; also read as `gru_seq2seq`, its
//! name from when the GRU was the only model) and `predicted_state` (DOLPS: the decoder's
//! last predicted state, `ŝ_{t+d}`).
//!
//! A checkpoint pretrained with `normalize_states` standardises each received state with
//! the statistics in its `model.toml` before the model sees it, and `predicted_state`
//! returns its prediction in the env's units.
//!
//! Both run any [`Seq2SeqModel`] (the checkpoint's `model.toml` names it) and keep the
//! encoder states of the previous information state: when the new one holds the same
//! received state and one more action (a constant delay between receptions), the
//! representation costs one encoder step whatever the delay.

use std::path::{Path, PathBuf};

use deer_core::{ArtifactStore, Encoder, EncoderContext, EncoderSpec, Error, InfoState, Result};
use serde::{Deserialize, Serialize};

use crate::pretrain::{ModelInfo, PretrainSpec};
use crate::seq2seq_model::{OnlinePrecision, Seq2SeqModel};
use crate::state_normalization::StateNormalization;

/// Which pretrained seq2seq an encoder uses: a pretraining folder (`checkpoint`), or a
/// pretraining spec (`[encoder.pretrain]`) whose checkpoint is a cached artifact, pretrained
/// (with its dataset collected and its expert trained) the first time a run needs it.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PretrainedSeq2Seq {
    /// A pretraining folder (`deer pretrain`), e.g. `pretrained/pendulum-mimic__k256__d8__s0`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checkpoint: Option<PathBuf>,
    /// A pretraining spec, instead of `checkpoint`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pretrain: Option<PretrainSpec>,
    /// The precision of the weights the encoding steps read: `"f32"` (default) or `"f16"`
    /// (faster with AVX-512; see [`OnlinePrecision`]).
    #[serde(default, skip_serializing_if = "OnlinePrecision::is_f32")]
    pub online_weights: OnlinePrecision,
}

impl PretrainedSeq2Seq {
    /// Checks that exactly one source is given, and the source itself.
    fn validate(&self) -> Result<()> {
        match (&self.checkpoint, &self.pretrain) {
            (Some(dir), None) => deer_core::bounds::path("checkpoint", dir),
            (None, Some(pretrain)) => pretrain.validate_in(Some("encoder.pretrain")),
            _ => Err(Error::spec(
                "a seq2seq encoder needs either `checkpoint` (a pretraining folder) or \
                 [encoder.pretrain] (a pretraining spec), not both or neither",
            )),
        }
    }

    /// The checkpoint folder; an error if the pretraining artifact is not built yet.
    fn resolve(&self, store: &ArtifactStore) -> Result<PathBuf> {
        self.validate()?;
        match (&self.checkpoint, &self.pretrain) {
            (Some(dir), _) => {
                let exists = deer_core::bounds::existing_path("checkpoint", dir);
                deer_core::bounds::in_table("[encoder]", exists)?;
                Ok(dir.clone())
            }
            (None, None) => Err(Error::spec("a seq2seq encoder needs a source")),
            (None, Some(pretrain)) => pretrain.built_artifact(store)?.ok_or_else(|| {
                Error::spec(format!(
                    "the encoder's pretraining (in {}) has not run yet; `deer run` runs it first",
                    store.root().display()
                ))
            }),
        }
    }

    fn prepare(&self, store: &ArtifactStore, progress: bool) -> Result<()> {
        match &self.pretrain {
            Some(pretrain) => {
                pretrain.validate_in(Some("encoder.pretrain"))?;
                pretrain.build_artifact(store, progress).map(|_| ())
            }
            None => Ok(()),
        }
    }

    fn missing_artifacts(&self, store: &ArtifactStore) -> Result<Vec<String>> {
        match (&self.checkpoint, &self.pretrain) {
            (_, Some(pretrain)) if pretrain.built_artifact(store)?.is_none() => Ok(vec![
                "the pretrained seq2seq (and its dataset and expert, if missing), which \
                 `deer run` builds first"
                    .into(),
            ]),
            (Some(dir), _) if !dir.exists() => Ok(vec![format!(
                "the pretraining folder {} (`deer pretrain` writes it; relative paths are \
                 from the working folder)",
                dir.display()
            )]),
            _ => Ok(Vec::new()),
        }
    }
}

/// An encoder plugin over a [`PretrainedSeq2Seq`] that returns `output`: the spec type, its
/// `EncoderSpec` impl and its registration.
macro_rules! seq2seq_encoder_plugin {
    ($(#[$doc:meta])* $spec:ident, $name:literal, $output:expr, $summary:literal) => {
        $(#[$doc])*
        #[derive(Debug, Serialize, Deserialize)]
        #[serde(transparent)]
        pub struct $spec(pub PretrainedSeq2Seq);

        #[typetag::serde(name = $name)]
        impl EncoderSpec for $spec {
            fn validate(&self) -> Result<()> {
                self.0.validate()
            }

            fn build(&self, ctx: &EncoderContext) -> Result<Box<dyn Encoder>> {
                let dir = self.0.resolve(&ctx.artifacts)?;
                let encoder = Seq2SeqEncoder::load(&dir, ctx, $output)?;
                Ok(Box::new(encoder.with_online_precision(self.0.online_weights)?))
            }

            fn prepare(&self, store: &ArtifactStore, progress: bool) -> Result<()> {
                self.0.prepare(store, progress)
            }

            fn missing_artifacts(&self, store: &ArtifactStore) -> Result<Vec<String>> {
                self.0.missing_artifacts(store)
            }
        }

        deer_core::register_plugin!(Encoder, $name, $summary);
    };
}

seq2seq_encoder_plugin!(
    /// DEER's encoder: the pretrained seq2seq model's representation `h_{d+1}` (`K1` values
    /// for the GRU), any model the checkpoint names.
    PretrainedSeq2SeqEncoderSpec,
    "pretrained_seq2seq",
    Output::Representation,
    "DEER: a pretrained seq2seq model's representation of the info state (any `[model]`, the GRU `gru` by default; frozen; `checkpoint` or [encoder.pretrain])"
);

seq2seq_encoder_plugin!(
    /// `pretrained_seq2seq` under its name from when the GRU was the only model: the same
    /// encoder. A spec that says `gru_seq2seq` resolves, names its runs and keys its cached
    /// stages as it always did.
    GruSeq2SeqEncoderSpec,
    "gru_seq2seq",
    Output::Representation,
    "the former name of `pretrained_seq2seq` (DEER), kept: the same encoder, and specs that use it keep their run names and cached stages"
);

seq2seq_encoder_plugin!(
    /// DOLPS's encoder: the pretrained seq2seq's prediction of the current state, `ŝ_{t+d}`.
    PredictedStateEncoderSpec,
    "predicted_state",
    Output::PredictedState,
    "DOLPS: a pretrained seq2seq decoder's prediction of the current state (`checkpoint` or [encoder.pretrain])"
);

/// What a [`Seq2SeqEncoder`] returns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Output {
    /// `h_{d+1}`.
    Representation,
    /// `ŝ_{t+d}` (the received state itself at delay 0).
    PredictedState,
}

/// The encoder states of the last information state encoded.
struct Cache {
    state: Vec<f32>,
    state_time: u64,
    actions: Vec<f32>,
    /// The model's encoder states after the state and each action, one after the other.
    states: Vec<f32>,
}

/// A frozen pretrained seq2seq as an [`Encoder`].
pub struct Seq2SeqEncoder {
    model: Box<dyn Seq2SeqModel>,
    output: Output,
    normalization: Option<StateNormalization>,
    cache: Option<Cache>,
    /// [`ModelInfo::fingerprint`] of the checkpoint it was loaded from.
    fingerprint: Option<String>,
}

impl Seq2SeqEncoder {
    /// Loads the checkpoint in `dir` for the env of `ctx`, whose sizes it must fit and whose
    /// largest delay must not exceed the one it was pretrained for.
    pub fn load(dir: &Path, ctx: &EncoderContext, output: Output) -> Result<Self> {
        let (info, model) = ModelInfo::load(dir)?;
        let (s, a) = (ctx.observation_space.dim(), ctx.action_space.dim());
        if (info.state_dim, info.action_dim) != (s, a) {
            return Err(Error::spec(format!(
                "the seq2seq in {} is for {}-d states and {}-d actions; this env has {s}-d and \
                 {a}-d",
                dir.display(),
                info.state_dim,
                info.action_dim
            )));
        }
        if ctx.max_delay > info.max_delay {
            return Err(Error::spec(format!(
                "the seq2seq in {} was pretrained for delays up to {}; this delay model reaches \
                 {} (pretrain with a larger max_delay)",
                dir.display(),
                info.max_delay,
                ctx.max_delay
            )));
        }
        let mut encoder = Self::new(model, output).with_normalization(info.normalization);
        encoder.fingerprint = Some(ModelInfo::fingerprint(dir)?);
        Ok(encoder)
    }

    /// An encoder over `model`, which sees states as they are.
    pub fn new(model: Box<dyn Seq2SeqModel>, output: Output) -> Self {
        Self {
            model,
            output,
            normalization: None,
            cache: None,
            fingerprint: None,
        }
    }

    /// The encoder with its model's states standardised by `normalization` (the
    /// statistics the model was pretrained with), or as they are with `None`.
    pub fn with_normalization(mut self, normalization: Option<StateNormalization>) -> Self {
        self.normalization = normalization;
        self.cache = None;
        self
    }

    /// The encoder with its model's online steps at `precision`.
    ///
    /// # Errors
    /// If the model has no such path, or its weights do not fit the precision.
    pub fn with_online_precision(mut self, precision: OnlinePrecision) -> Result<Self> {
        self.model
            .set_online_precision(precision)
            .map_err(|e| Error::spec(format!("[encoder] online_weights: {e}")))?;
        if precision == OnlinePrecision::F16 && !deer_nn::HalfMatrix::has_fast_kernel() {
            log::warn!(
                "online_weights = \"f16\": this processor has neither AVX-512 nor AVX2 \
                 with F16C, so the half-precision product runs element by element, slower \
                 than \"f32\""
            );
        }
        self.cache = None;
        Ok(self)
    }

    /// The model.
    pub fn model(&self) -> &dyn Seq2SeqModel {
        self.model.as_ref()
    }

    /// Brings the cache to `info`: one encoder step per action beyond the cached ones when
    /// the cached info state is a prefix of `info`, else from the received state.
    fn update_cache(&mut self, info: &InfoState) -> Result<()> {
        // Bit for bit (`-0.0` is not `0.0` here), so an encoding never depends on the
        // info states before it.
        let same = |a: &[f32], b: &[f32]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
        };
        let reusable = self.cache.as_ref().is_some_and(|c| {
            c.state_time == info.state_time
                && same(&c.state, &info.state)
                && info.actions.len() >= c.actions.len()
                && same(&c.actions, &info.actions[..c.actions.len()])
        });
        let mut cache = match self.cache.take() {
            Some(cache) if reusable => cache,
            old => {
                let mut states = old.map(|c| c.states).unwrap_or_default();
                match &self.normalization {
                    Some(stats) => {
                        let mut state = info.state.clone();
                        stats.normalize(&mut state);
                        self.model.start(&state, &mut states)?;
                    }
                    None => self.model.start(&info.state, &mut states)?,
                }
                Cache {
                    state: info.state.clone(),
                    state_time: info.state_time,
                    actions: Vec::new(),
                    states,
                }
            }
        };
        let new = &info.actions[cache.actions.len()..];
        if !new.is_empty() {
            self.model.push_actions(new, &mut cache.states)?;
            cache.actions.extend_from_slice(new);
        }
        self.cache = Some(cache);
        Ok(())
    }
}

impl Encoder for Seq2SeqEncoder {
    fn parameters_fingerprint(&self) -> Option<String> {
        self.fingerprint.clone()
    }

    fn dim(&self) -> usize {
        match self.output {
            Output::Representation => self.model.representation_dim(),
            Output::PredictedState => self.model.state_dim(),
        }
    }

    fn encode(&mut self, info: &InfoState) -> Result<Vec<f32>> {
        let (s, a) = (self.model.state_dim(), self.model.action_dim());
        if info.state.len() != s
            || info.action_dim != a
            || !info.actions.len().is_multiple_of(a.max(1))
        {
            return Err(Error::Space(format!(
                "the seq2seq encoder is for {s}-d states and {a}-d actions; it got a {}-d state \
                 and {} action values of {}",
                info.state.len(),
                info.actions.len(),
                info.action_dim
            )));
        }
        if self.output == Output::PredictedState && info.delay() == 0 {
            return Ok(info.state.clone());
        }
        let width = self.model.representation_dim();
        self.update_cache(info)?;
        let states = match &self.cache {
            Some(cache) => &cache.states,
            None => return Err(Error::Other("the seq2seq encoder lost its cache".into())),
        };
        match self.output {
            Output::Representation => Ok(states[states.len().saturating_sub(width)..].to_vec()),
            Output::PredictedState => {
                let mut predicted = self.model.predict_last(states)?;
                if let Some(stats) = &self.normalization {
                    stats.denormalize(&mut predicted);
                }
                Ok(predicted)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use deer_nn::seq2seq::{Seq2Seq, Seq2SeqBatch, Seq2SeqConfig, Seq2SeqTape, StepMajorBatch};
    use rand::SeedableRng;

    use super::*;
    use crate::gru_model::GruModel;

    fn net() -> Seq2Seq {
        let config = Seq2SeqConfig {
            hidden: 6,
            embedding: 4,
            ..Seq2SeqConfig::default()
        };
        config.init(3, 2, &mut rand_chacha::ChaCha8Rng::seed_from_u64(3))
    }

    fn encoder(output: Output) -> Seq2SeqEncoder {
        Seq2SeqEncoder::new(Box::new(GruModel::new(net())), output)
    }

    fn info(state: [f32; 3], actions: &[f32], state_time: u64) -> InfoState {
        InfoState {
            state: state.to_vec(),
            actions: actions.to_vec(),
            action_dim: 2,
            time: state_time + (actions.len() / 2) as u64,
            state_time,
        }
    }

    /// The training pass on a one-row batch of `info` (the decoder fed its own
    /// predictions): its representation and predictions.
    fn batch_pass(info: &InfoState) -> (Vec<f32>, Vec<f32>) {
        let z = info.delay();
        let batch = Seq2SeqBatch {
            states: info.state.clone(),
            actions: info.actions.clone(),
            targets: vec![0.0; 3 * z],
            delays: vec![z],
            max_delay: z,
            state_dim: 3,
            action_dim: 2,
        };
        let input = StepMajorBatch::new(&batch, &vec![0.0; z]);
        let (net, mut tape) = (net(), Seq2SeqTape::default());
        net.forward(&input, &mut tape);
        (
            net.representation(&input, &tape),
            net.predictions_by_row(&input, &tape),
        )
    }

    fn assert_close(a: &[f32], b: &[f32], what: &str) {
        assert_eq!(a.len(), b.len(), "{what}");
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < 1e-6, "{what}: {x} vs {y}");
        }
    }

    #[test]
    fn cached_encodings_equal_fresh_ones_and_the_training_pass() {
        let actions = [0.1, -0.2, 0.3, 0.4, -0.5, 0.6, 0.7, -0.8];
        let mut cached = encoder(Output::Representation);
        for z in 0..=4 {
            let i = info([0.5, -1.0, 2.0], &actions[..2 * z], 7);
            let ours = cached.encode(&i).unwrap();
            // A fresh encoder (no cache) agrees, and so does the training pass.
            assert_eq!(ours, encoder(Output::Representation).encode(&i).unwrap());
            assert_close(&ours, &batch_pass(&i).0, &format!("z = {z}"));
        }
        // A newly received state, and a slid window (same state, oldest action gone), are
        // encoded from scratch.
        let slid = info([0.5, -1.0, 2.0], &actions[2..8], 7);
        assert_eq!(
            cached.encode(&slid).unwrap(),
            encoder(Output::Representation).encode(&slid).unwrap()
        );
        let other = info([0.0, 0.0, 1.0], &actions[..2], 9);
        assert_eq!(
            cached.encode(&other).unwrap(),
            encoder(Output::Representation).encode(&other).unwrap()
        );
    }

    fn half_encoder(net: Seq2Seq) -> Seq2SeqEncoder {
        Seq2SeqEncoder::new(Box::new(GruModel::new(net)), Output::Representation)
            .with_online_precision(OnlinePrecision::F16)
            .unwrap()
    }

    #[test]
    fn half_precision_encodings_stay_near_f32_and_follow_loaded_weights() {
        let actions = [0.1, -0.2, 0.3, 0.4, -0.5, 0.6, 0.7, -0.8];
        let mut half = half_encoder(net());
        let mut full = encoder(Output::Representation);
        for z in 0..=4 {
            let i = info([0.5, -1.0, 2.0], &actions[..2 * z], 7);
            let ours = half.encode(&i).unwrap();
            let exact = full.encode(&i).unwrap();
            let worst = ours.iter().zip(&exact).map(|(a, b)| (a - b).abs());
            assert!(worst.fold(0.0f32, f32::max) < 1e-3, "z = {z}");
            assert_ne!(ours, exact, "z = {z}: the copies run on the state too");
            // Cached and fresh agree at half precision too.
            assert_eq!(ours, half_encoder(net()).encode(&i).unwrap(), "z = {z}");
        }
        // Loading other weights remakes the copy from them.
        let other = Seq2SeqConfig {
            hidden: 6,
            embedding: 4,
            ..Seq2SeqConfig::default()
        }
        .init(3, 2, &mut rand_chacha::ChaCha8Rng::seed_from_u64(9));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("model.safetensors");
        other.save(&path).unwrap();
        let mut model = GruModel::new(net());
        model.set_online_precision(OnlinePrecision::F16).unwrap();
        model.load(&path).unwrap();
        let mut loaded = Seq2SeqEncoder::new(Box::new(model), Output::Representation);
        let i = info([0.5, -1.0, 2.0], &actions, 7);
        assert_eq!(
            loaded.encode(&i).unwrap(),
            half_encoder(other).encode(&i).unwrap()
        );
    }

    #[test]
    fn online_weights_reads_from_toml_and_is_written_only_when_not_f32() {
        let spec: GruSeq2SeqEncoderSpec =
            toml::from_str("checkpoint = \"x\"\nonline_weights = \"f16\"").unwrap();
        assert_eq!(spec.0.online_weights, OnlinePrecision::F16);
        let plain: GruSeq2SeqEncoderSpec = toml::from_str("checkpoint = \"x\"").unwrap();
        assert_eq!(plain.0.online_weights, OnlinePrecision::F32);
        assert!(!toml::to_string(&plain).unwrap().contains("online_weights"));
        let err =
            toml::from_str::<GruSeq2SeqEncoderSpec>("checkpoint = \"x\"\nonline_weights = \"f8\"")
                .unwrap_err()
                .to_string();
        assert!(err.contains("f16"), "{err}");
    }

    #[test]
    fn predicted_states_are_the_decoders_last_prediction() {
        let mut dolps = encoder(Output::PredictedState);
        assert_eq!(dolps.dim(), 3);
        let undelayed = info([0.5, -1.0, 2.0], &[], 3);
        assert_eq!(dolps.encode(&undelayed).unwrap(), vec![0.5, -1.0, 2.0]);
        let delayed = info([0.5, -1.0, 2.0], &[0.1, -0.2, 0.3, 0.4], 3);
        let ours = dolps.encode(&delayed).unwrap();
        assert_close(&ours, &batch_pass(&delayed).1[3..6], "ŝ_{t+2}");
        let wrong = InfoState {
            state: vec![0.0; 4],
            ..delayed
        };
        assert!(dolps.encode(&wrong).is_err());
    }

    #[test]
    fn a_normalised_checkpoint_sees_standardised_states_and_predicts_in_env_units() {
        let stats = StateNormalization {
            mean: vec![1.0, -2.0, 0.5],
            std: vec![2.0, 0.5, 4.0],
        };
        let raw = info([0.5, -1.0, 2.0], &[0.1, -0.2, 0.3, 0.4], 3);
        let mut standardised = raw.clone();
        stats.normalize(&mut standardised.state);
        for output in [Output::Representation, Output::PredictedState] {
            let mut normalised = encoder(output).with_normalization(Some(stats.clone()));
            let mut expected = encoder(output).encode(&standardised).unwrap();
            if output == Output::PredictedState {
                stats.denormalize(&mut expected);
            }
            assert_eq!(normalised.encode(&raw).unwrap(), expected, "{output:?}");
        }
    }
}
