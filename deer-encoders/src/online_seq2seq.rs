//! `online_seq2seq`: online-DEER, the paper's ablation without offline data. The same
//! seq2seq and representation as `pretrained_seq2seq`, randomly initialised, and refit every
//! `refit_every` training steps on the agent's own interaction.
//!
//! The data is what the agent sees: the states that arrive (late) and the actions it took
//! (the initial fill's included). At each episode end the episode's received states are cut
//! into runs of consecutive time steps (a dropped state is never received, so random drops
//! leave gaps), each run becoming an undelayed trajectory for the info-state pairs. A refit
//! continues training the current network on every run so far. Evaluation episodes are not
//! data.

use std::collections::BTreeMap;
use std::path::Path;

use deer_core::agent::{Metrics, Transition};
use deer_core::delay::MAX_DELAY;
use deer_core::trajectories::Episode;
use deer_core::{
    Encoder, EncoderContext, EncoderSpec, Error, InfoState, Result, Trajectories, bounds,
};
use serde::{Deserialize, Serialize};

use crate::info_state_dataset::InfoStateDataset;
use crate::model_spec::ModelSpec;
use crate::pretrain::spec::{default_validation_fraction, validate_fraction};
use crate::pretrain::{PretrainSettings, fit};
use crate::seq2seq_encoder::{Output, Seq2SeqEncoder};
use crate::seq2seq_model::{ModelShape, OnlinePrecision, Seq2SeqModel};

/// online-DEER's encoder.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OnlineSeq2SeqSpec {
    /// Refit after every this many training steps (the paper: 300 000; default 300 000).
    #[serde(default = "default_refit_every")]
    pub refit_every: u64,
    /// The longest info state to train on (default: the delay model's largest delay).
    #[serde(default)]
    pub max_delay: Option<usize>,
    /// The fraction of runs held out for validation at each refit (default 0.1, as
    /// `deer pretrain`'s).
    #[serde(default = "default_validation_fraction")]
    pub validation_fraction: f64,
    /// The model, as `deer pretrain`'s `[model]` (`type`, the GRU seq2seq `gru` when
    /// absent).
    #[serde(default)]
    pub model: ModelSpec,
    /// Each refit's optimisation (`deer pretrain`'s settings; a refit continues from the
    /// current weights with a fresh Adam).
    #[serde(default)]
    pub train: PretrainSettings,
    /// The precision of the weights the encoding steps read: `"f32"` (default) or `"f16"`
    /// (faster with AVX-512; see [`OnlinePrecision`]). Refits train in `f32`.
    #[serde(default, skip_serializing_if = "OnlinePrecision::is_f32")]
    pub online_weights: OnlinePrecision,
}

fn default_refit_every() -> u64 {
    300_000
}

#[typetag::serde(name = "online_seq2seq")]
impl EncoderSpec for OnlineSeq2SeqSpec {
    fn validate(&self) -> Result<()> {
        bounds::in_table("[encoder.model]", self.model.0.validate())?;
        self.train.validate("[encoder.train]")?;
        validate_fraction(
            "online_seq2seq: validation_fraction",
            self.validation_fraction,
        )?;
        bounds::count("online_seq2seq: refit_every", self.refit_every, 1)?;
        if let Some(max_delay) = self.max_delay {
            bounds::size("online_seq2seq: max_delay", max_delay, 1, MAX_DELAY)?;
        }
        Ok(())
    }

    fn build(&self, ctx: &EncoderContext) -> Result<Box<dyn Encoder>> {
        self.validate()?;
        if let Some(max_delay) = self.max_delay.filter(|&m| m < ctx.max_delay) {
            return Err(Error::spec(format!(
                "online_seq2seq: max_delay = {max_delay} is below the delay model's largest \
                 delay {} (a model built for shorter information states cannot encode them)",
                ctx.max_delay
            )));
        }
        let max_delay = self.max_delay.unwrap_or(ctx.max_delay).max(1);
        let (s, a) = (ctx.observation_space.dim(), ctx.action_space.dim());
        let model = self
            .model
            .0
            .build(&ModelShape::new(s, a, max_delay), ctx.seed)?;
        Ok(Box::new(OnlineSeq2SeqEncoder {
            frozen: Seq2SeqEncoder::new(model.clone_model(), Output::Representation)
                .with_online_precision(self.online_weights)?,
            model,
            spec: self.clone(),
            max_delay,
            seed: ctx.seed,
            data: Trajectories::new(s, a),
            episode: EpisodeLog::default(),
            state: OnlineState::default(),
        }))
    }
}

deer_core::register_plugin!(
    Encoder,
    "online_seq2seq",
    "online-DEER: a seq2seq model (any `[model]`, the GRU `gru` by default) trained from scratch on the agent's own interaction, refit every `refit_every` steps"
);

/// What one episode showed the agent so far, by env time.
#[derive(Default)]
struct EpisodeLog {
    states: BTreeMap<u64, Vec<f32>>,
    actions: BTreeMap<u64, Vec<f32>>,
}

impl EpisodeLog {
    fn record(&mut self, info: &InfoState) {
        self.states
            .entry(info.state_time)
            .or_insert_with(|| info.state.clone());
        let first = info.first_action_time();
        for (k, action) in info.actions().enumerate() {
            self.actions
                .entry(first + k as u64)
                .or_insert_with(|| action.to_vec());
        }
    }

    /// The runs of consecutive received states (with the actions between them), each of at
    /// least one step, as undelayed episodes appended to `data`.
    fn flush_into(&mut self, data: &mut Trajectories) -> Result<()> {
        let states = std::mem::take(&mut self.states);
        let actions = std::mem::take(&mut self.actions);
        let mut run: Vec<(u64, &Vec<f32>)> = Vec::new();
        let push = |run: &[(u64, &Vec<f32>)], data: &mut Trajectories| -> Result<()> {
            if run.len() < 2 {
                return Ok(());
            }
            let t = run.len() - 1;
            let observations: Vec<f32> = run.iter().flat_map(|(_, s)| s.iter().copied()).collect();
            let acts: Vec<f32> = run[..t]
                .iter()
                .flat_map(|(time, _)| actions[time].iter().copied())
                .collect();
            let mut truncated = vec![false; t];
            truncated[t - 1] = true;
            data.push(Episode {
                observations: &observations,
                actions: &acts,
                rewards: &vec![0.0; t],
                terminated: &vec![false; t],
                truncated: &truncated,
            })
        };
        for (&time, state) in &states {
            let continues = run
                .last()
                .is_some_and(|&(last, _)| last + 1 == time && actions.contains_key(&last));
            if !continues {
                push(&run, data)?;
                run.clear();
            }
            run.push((time, state));
        }
        push(&run, data)
    }
}

/// The counters a checkpoint keeps.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct OnlineState {
    steps: u64,
    refits: u64,
}

/// The encoder built by [`OnlineSeq2SeqSpec`].
pub struct OnlineSeq2SeqEncoder {
    /// The model being refit.
    model: Box<dyn Seq2SeqModel>,
    /// Its frozen copy that encodes.
    frozen: Seq2SeqEncoder,
    spec: OnlineSeq2SeqSpec,
    max_delay: usize,
    seed: u64,
    data: Trajectories,
    episode: EpisodeLog,
    state: OnlineState,
}

const STATE_FILE: &str = "online_state.json";
const DATA_FILE: &str = "online_data.safetensors";
const MODEL_FILE: &str = "online_model.safetensors";

impl OnlineSeq2SeqEncoder {
    fn refit(&mut self) -> Result<Metrics> {
        let seed = deer_core::rng::derive_seed(self.seed, &format!("refit{}", self.state.refits));
        let dataset = InfoStateDataset::new(
            self.data.clone(),
            self.max_delay,
            self.spec.validation_fraction,
            seed,
        )?;
        self.state.refits += 1;
        if dataset.train().is_empty() {
            return Ok(Metrics::new());
        }
        let (best, summary) = fit(
            self.model.clone_model(),
            &dataset,
            &self.spec.train,
            seed,
            None,
            false,
        )?;
        self.set_model(best)?;
        let best_mse = summary
            .epochs
            .iter()
            .find(|e| e.epoch == summary.best_epoch)
            .map_or(f64::NAN, |e| e.val_mse);
        Ok(vec![
            ("encoder/refit_val_mse".to_string(), best_mse),
            (
                "encoder/refit_pairs".to_string(),
                summary.train_pairs as f64,
            ),
        ])
    }

    fn set_model(&mut self, model: Box<dyn Seq2SeqModel>) -> Result<()> {
        self.frozen = Seq2SeqEncoder::new(model.clone_model(), Output::Representation)
            .with_online_precision(self.spec.online_weights)?;
        self.model = model;
        Ok(())
    }
}

impl Encoder for OnlineSeq2SeqEncoder {
    fn dim(&self) -> usize {
        self.frozen.dim()
    }

    fn encode(&mut self, info: &InfoState) -> Result<Vec<f32>> {
        self.frozen.encode(info)
    }

    fn observe(&mut self, transition: &Transition<'_>) -> Result<Metrics> {
        self.episode.record(transition.info);
        self.episode.record(transition.next_info);
        if transition.terminated || transition.truncated {
            self.episode.flush_into(&mut self.data)?;
        }
        self.state.steps += 1;
        if self.state.steps.is_multiple_of(self.spec.refit_every) {
            return self.refit();
        }
        Ok(Metrics::new())
    }

    fn save(&self, dir: &Path) -> Result<()> {
        deer_core::state_file::write(&dir.join(STATE_FILE), &self.state)?;
        self.data.save(&dir.join(DATA_FILE))?;
        self.model.save(&dir.join(MODEL_FILE))
    }

    fn load(&mut self, dir: &Path) -> Result<()> {
        self.state = deer_core::state_file::read(&dir.join(STATE_FILE))?;
        self.data = Trajectories::load(&dir.join(DATA_FILE))?;
        let mut model = self.model.clone_model();
        model.load(&dir.join(MODEL_FILE))?;
        self.set_model(model)?;
        self.episode = EpisodeLog::default();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn info(state_time: u64, time: u64) -> InfoState {
        InfoState {
            state: vec![state_time as f32],
            actions: (state_time..time).map(|t| -(t as f32)).collect(),
            action_dim: 1,
            time,
            state_time,
        }
    }

    #[test]
    fn a_max_delay_below_the_delay_models_is_refused() {
        let space = deer_core::BoxSpace::uniform(-1.0, 1.0, 1).unwrap();
        let ctx = EncoderContext::new(space.clone(), space, 4);
        let spec: OnlineSeq2SeqSpec = toml::from_str("max_delay = 2").unwrap();
        let err = spec.build(&ctx).err().unwrap().to_string();
        assert!(err.contains("max_delay = 2 is below"), "{err}");
    }

    #[test]
    fn received_states_become_runs_of_consecutive_steps() {
        let mut log = EpisodeLog::default();
        // States 0, 1, 2 arrive, 3 is dropped, 4 and 5 arrive.
        for (j, t) in [(0, 2), (1, 3), (2, 4), (2, 5), (4, 6), (5, 7)] {
            log.record(&info(j, t));
        }
        let mut data = Trajectories::new(1, 1);
        log.flush_into(&mut data).unwrap();
        assert_eq!(data.episode_lengths(), &[2, 1]);
        let first = data.episode(0).unwrap();
        assert_eq!(first.observations, &[0.0, 1.0, 2.0]);
        assert_eq!(first.actions, &[0.0, -1.0]);
        assert_eq!(data.episode(1).unwrap().observations, &[4.0, 5.0]);
        assert!(log.states.is_empty() && log.actions.is_empty());
    }
}
