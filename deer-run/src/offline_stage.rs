//! The offline-data stage of a run (its `[offline]` table): the stored episodes replayed
//! through the run's delay process ([`crate::offline_transitions`]), encoded by the run's
//! encoder and handed to the agent, which may then learn from them before the first step.

use deer_core::agent::{Metrics, OfflineStage, Transition};
use deer_core::rng::derive_seed;
use std::sync::atomic::AtomicBool;

use deer_core::{ArtifactStore, Error, InfoState, Result, Trajectories};
use serde::Serialize;

use crate::offline_transitions::{OfflineCount, OfflineDataSpec, for_each_offline_transition};
use crate::run_spec::{RunComponents, RunSpec};
use crate::trainer::encode::encode;

/// What the offline-data stage takes of a run's options.
pub(crate) struct OfflineStageOptions<'a> {
    /// Where the data and the agent's offline stage are cached.
    pub artifacts: &'a ArtifactStore,
    /// Show progress.
    pub progress: bool,
    /// The run's stop flag.
    pub stop: Option<&'a AtomicBool>,
}

/// Replays the `[offline]` episodes through the run's delay process, encodes them with
/// the run's encoder and hands each transition to the agent's
/// [`Agent::observe_offline`](deer_core::Agent::observe_offline) (the encoder does not
/// learn from them), then lets the agent learn from them offline.
pub(crate) fn observe_offline_data(
    spec: &RunSpec,
    offline: &OfflineDataSpec,
    components: &mut RunComponents,
    options: &OfflineStageOptions<'_>,
) -> Result<(OfflineCount, Metrics)> {
    let path = offline
        .source()
        .path("[offline] ", options.artifacts, options.progress)?;
    let data = Trajectories::load(&path)?;
    let finite = !spec.train.allow_non_finite;
    let RunComponents {
        env,
        encoder,
        agent,
        ..
    } = components;
    let observation_dim = env.observation_space().dim();
    let mut carried: Option<(InfoState, Vec<f32>)> = None;
    let count = for_each_offline_transition(
        &data,
        observation_dim,
        env.action_space(),
        spec.delay.model.as_ref(),
        derive_seed(spec.seed, "offline_delay"),
        &mut |t| {
            // Within an episode a transition starts where the one before ended: its
            // features are encoded once, as the trainer's loop does.
            let obs = match carried.take() {
                Some((info, obs)) if info == t.info => obs,
                _ => encode(encoder.as_mut(), &t.info, finite)?,
            };
            let next_obs = encode(encoder.as_mut(), &t.step.info, finite)?;
            agent.observe_offline(&Transition {
                obs: &obs,
                info: &t.info,
                action: &t.action,
                reward: t.step.reward,
                next_obs: &next_obs,
                next_info: &t.step.info,
                terminated: t.step.terminated,
                truncated: t.step.truncated,
            })?;
            if !t.step.done() {
                carried = Some((t.step.info, next_obs));
            }
            Ok(())
        },
    )
    .map_err(|e| {
        let origin = format!("[offline] data {}", path.display());
        match e {
            Error::Other(msg) => Error::Other(format!("{origin}: {msg}")),
            other => other.with_origin(&origin),
        }
    })?;
    if count.transitions == 0 {
        return Err(Error::spec(format!(
            "[offline] data {}: its {} episodes give no transition under this delay (each \
             ends during the initial fill)",
            path.display(),
            count.episodes
        )));
    }
    let data_key = offline_data_key(spec, &data, encoder.parameters_fingerprint())?;
    let stage =
        OfflineStage::new(options.artifacts, &data_key, options.progress).with_stop(options.stop);
    let learned = agent.learn_offline(&stage)?;
    Ok((count, learned))
}

/// What identifies the offline transitions, as TOML: the seed, the env, the delay model,
/// the encoder and the SHA-256 of the episodes' contents (so a rewritten file is new data,
/// and two paths to the same data are the same). The fill policy is left out: the stored
/// first actions are the fill. An encoder is keyed by its spec plus
/// [`deer_core::Encoder::parameters_fingerprint`] (a `checkpoint` folder by its contents, not
/// only its path).
fn offline_data_key(
    spec: &RunSpec,
    data: &Trajectories,
    encoder_parameters: Option<String>,
) -> Result<String> {
    #[derive(Serialize)]
    struct Key<'a> {
        seed: u64,
        data_sha256: String,
        #[serde(skip_serializing_if = "Option::is_none")]
        encoder_parameters: Option<String>,
        env: &'a dyn deer_core::spec::EnvSpec,
        delay: &'a dyn deer_core::spec::DelaySpec,
        encoder: &'a dyn deer_core::spec::EncoderSpec,
    }
    toml::to_string(&Key {
        seed: spec.seed,
        data_sha256: data.content_sha256(),
        encoder_parameters,
        env: spec.env.as_ref(),
        delay: spec.delay.model.as_ref(),
        encoder: spec.encoder.as_ref(),
    })
    .map_err(|e| Error::Other(format!("cannot write the offline data's key as TOML: {e}")))
}
