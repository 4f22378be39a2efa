//! [`IqlCore`]: what the `iql` and `pex` agents share. The offline transitions and the
//! online ones in two buffers; IQL's offline stage (its result cached as an artifact); the
//! online batches, half from each buffer; the checkpoint of all of it.

use std::path::Path;

use deer_core::progress::Progress;
use deer_core::replay::{Batch, ReplayBuffer};
use deer_core::{AgentContext, Error, Metrics, OfflineStage, Result, Transition, state_file};
use deer_nn::autodiff::{Adam, matrix, params, plain_device};
use deer_nn::burn;
use deer_nn::noise::{self, SeededRng};
use serde::{Deserialize, Serialize};

use super::IqlSpec;
use super::learner::{IqlLearner, IqlLosses};
use crate::action_units::ActionUnits;

/// The artifact kind of IQL's offline stage.
pub const ARTIFACT_KIND: &str = "iql";

/// The `format` tag of IQL's weight files.
const WEIGHTS: &str = "deer-iql-v1";

/// The networks a weights folder holds, by file name.
const NETWORK_FILES: [&str; 4] = [
    "iql_policy.safetensors",
    "iql_q.safetensors",
    "iql_q_target.safetensors",
    "iql_v.safetensors",
];

/// The offline stage's figures, kept beside its weights so a cached stage reports them too.
const OFFLINE_FIGURES: &str = "offline_figures.json";

/// What identifies an offline stage: the data and every setting it trains with.
#[derive(Serialize)]
struct StageKey<'a> {
    /// Changes when IQL's code changes what a stage learns.
    version: &'a str,
    data: &'a str,
    agent_seed: u64,
    features: usize,
    actions: usize,
    hidden: &'a [usize],
    gamma: f64,
    expectile: f64,
    beta: f64,
    max_weight: f64,
    learning_rate: f64,
    /// Named as when the field was `polyak`, so stages cached before are found again.
    #[serde(rename = "polyak")]
    tau: f64,
    batch_size: usize,
    offline_steps: u64,
    adam: deer_nn::AdamSettings,
}

/// The shared state of the `iql` and `pex` agents.
pub struct IqlCore {
    /// The settings.
    pub spec: IqlSpec,
    /// IQL's networks and optimisers.
    pub learner: IqlLearner,
    /// The offline transitions (actions in `[−1, 1]`).
    pub offline: ReplayBuffer,
    /// The online transitions.
    pub online: ReplayBuffer,
    /// Env actions ↔ the policy's `[−1, 1]`.
    pub units: ActionUnits,
    /// The online stream of randomness (exploration, batches).
    pub rng: SeededRng,
    /// Whether the offline stage has run (online training goes on from it).
    pub offline_done: bool,
    /// What errors call the settings: `iql`, or `pex: iql`.
    label: &'static str,
    seed: u64,
    features: usize,
    actions: usize,
    unit_action: Vec<f32>,
    halves: (Batch, Batch),
}

/// What `iql_state.json` holds beside the weight files.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct State {
    rng: SeededRng,
    offline_done: bool,
    policy_schedule: Option<u64>,
}

impl IqlCore {
    /// A fresh core for `ctx` (`ctx.obs_dim` features from the encoder), networks drawn
    /// from `ctx.seed`; the online stream from its own seed. `label` names the settings in
    /// errors (`iql`, `pex: iql`).
    pub fn new(spec: IqlSpec, ctx: &AgentContext, label: &'static str) -> Result<Self> {
        let (f, a) = (ctx.obs_dim, ctx.action_space.dim());
        if f == 0 || a == 0 {
            return Err(Error::spec(format!(
                "{label}: needs non-empty features and actions"
            )));
        }
        let units = ActionUnits::of_space(label, &ctx.action_space)?;
        let mut init = noise::seeded(deer_core::rng::derive_seed(ctx.seed, "init"));
        let learner = IqlLearner::new(f, a, &spec.hidden, spec.settings(), &mut init);
        Ok(Self {
            learner,
            offline: ReplayBuffer::new(spec.offline_buffer_size, f, a)?,
            online: ReplayBuffer::new(spec.buffer_size, f, a)?,
            units,
            rng: noise::seeded(deer_core::rng::derive_seed(ctx.seed, "online")),
            offline_done: false,
            label,
            seed: ctx.seed,
            features: f,
            actions: a,
            unit_action: Vec::new(),
            halves: (Batch::default(), Batch::default()),
            spec,
        })
    }

    /// Values per feature vector and per action.
    pub fn shape(&self) -> (usize, usize) {
        (self.features, self.actions)
    }

    /// `obs` as a `[1, features]` tensor (no autodiff); a wrong length is an error.
    pub fn features_row(&self, obs: &[f32]) -> Result<burn::prelude::Tensor<2>> {
        if obs.len() != self.features {
            return Err(Error::Space(format!(
                "{}: built for {} features, got {}",
                self.label,
                self.features,
                obs.len()
            )));
        }
        Ok(matrix(obs.to_vec(), 1, self.features, &plain_device()))
    }

    /// Stores an offline transition; more than `offline_buffer_size` is an error (the
    /// offline data is kept whole, as PEX keeps its dataset).
    pub fn observe_offline(&mut self, t: &Transition<'_>) -> Result<()> {
        if self.offline.len() == self.offline.capacity() {
            return Err(Error::spec(format!(
                "{}: the offline data holds more than offline_buffer_size = {} transitions; \
                 raise it",
                self.label,
                self.offline.capacity()
            )));
        }
        self.unit_action.clear();
        self.units.extend_unit(t.action, &mut self.unit_action);
        let action = std::mem::take(&mut self.unit_action);
        let pushed = push(&mut self.offline, t, &action);
        self.unit_action = action;
        pushed
    }

    /// Stores an online transition.
    pub fn observe(&mut self, t: &Transition<'_>) -> Result<()> {
        self.unit_action.clear();
        self.units.extend_unit(t.action, &mut self.unit_action);
        let action = std::mem::take(&mut self.unit_action);
        let pushed = push(&mut self.online, t, &action);
        self.unit_action = action;
        pushed
    }

    /// IQL's offline stage: `offline_steps` updates on batches of the offline buffer, or
    /// the same stage from `stage.store` when it was built before (its key: the data's and
    /// every offline setting); the networks then come from the artifact either way, so a
    /// run is the same whether it built the stage or found it. Online training then starts
    /// with fresh optimisers and a constant policy learning rate (PEX's online phase).
    pub fn learn_offline(&mut self, stage: &OfflineStage<'_>) -> Result<Metrics> {
        let what = self.label;
        if self.offline.is_empty() {
            return Err(Error::spec(format!(
                "{what}: the offline data gave no transition"
            )));
        }
        let s = &self.spec;
        let key = serde_json::to_string(&StageKey {
            version: WEIGHTS,
            data: stage.data_key,
            agent_seed: self.seed,
            features: self.features,
            actions: self.actions,
            hidden: &s.hidden,
            gamma: s.gamma,
            expectile: s.expectile,
            beta: s.beta,
            max_weight: s.max_weight,
            learning_rate: s.learning_rate,
            tau: s.tau,
            batch_size: s.batch_size,
            offline_steps: s.offline_steps,
            adam: s.adam,
        })
        .map_err(|e| Error::Other(format!("{what}: cannot write the stage's key: {e}")))?;
        let bar = Progress::new(s.offline_steps, stage.progress);
        let dir = stage.store.get_or_build(
            ARTIFACT_KIND,
            &key,
            &format!("{what}: offline IQL"),
            &bar,
            |dir| self.train_offline(dir, &bar, stage),
        )?;
        bar.finish();
        self.load_networks(&dir)?;
        let path = dir.join(OFFLINE_FIGURES);
        let text = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
        let figures: Metrics = serde_json::from_slice::<Vec<(String, f64)>>(&text)
            .map_err(|e| Error::Other(format!("{}: corrupt: {e}", path.display())))?;
        let adam = self.spec.adam;
        self.learner.policy_adam = Adam::new(adam);
        self.learner.q_adam = Adam::new(adam);
        self.learner.v_adam = Adam::new(adam);
        self.learner.end_policy_schedule();
        self.offline_done = true;
        Ok(figures)
    }

    /// The offline updates, written into `dir`: the networks and the mean figures of the
    /// last 1 000 updates.
    fn train_offline(
        &mut self,
        dir: &Path,
        bar: &Progress,
        stage: &OfflineStage<'_>,
    ) -> Result<()> {
        let mut rng = noise::seeded(deer_core::rng::derive_seed(self.seed, "offline"));
        let mut batch = Batch::default();
        let steps = self.spec.offline_steps;
        let window = steps.clamp(1, 1000);
        let mut sums = [0.0f64; 5];
        for step in 1..=steps {
            self.offline
                .sample_into(self.spec.batch_size, &mut rng, &mut batch)?;
            let l: IqlLosses = self.learner.update(&batch)?;
            if step > steps - window {
                let values = [l.value, l.critic, l.policy, l.advantage, l.weight];
                for (sum, v) in sums.iter_mut().zip(values) {
                    *sum += f64::from(v);
                }
            }
            if step % 100 == 0 || step == steps {
                bar.update(step, 0.0, None);
                if stage.stop_requested() {
                    return Err(Error::Other(format!(
                        "{}: stopped during the offline stage, at update {step} of {steps}; \
                         nothing of it is kept (run it again)",
                        self.label
                    )));
                }
            }
        }
        self.save_networks(dir)?;
        let names = [
            "offline/value_loss",
            "offline/critic_loss",
            "offline/policy_loss",
            "offline/advantage",
            "offline/advantage_weight",
        ];
        let figures: Metrics = names
            .iter()
            .zip(sums)
            .map(|(n, s)| (n.to_string(), s / window as f64))
            .collect();
        let json = serde_json::to_vec(&figures).map_err(|e| Error::Other(e.to_string()))?;
        let path = dir.join(OFFLINE_FIGURES);
        std::fs::write(&path, json).map_err(|e| Error::io(&path, e))
    }

    /// A batch of `batch_size` rows: `offline_batch_size` from the offline buffer, the rest
    /// from the online one (PEX's "double buffer"), both drawn with replacement. `None`
    /// until the online buffer holds more than `learning_starts` transitions.
    pub fn mixed_batch(&mut self, out: &mut Batch) -> Result<bool> {
        if self.online.len() <= self.spec.learning_starts {
            return Ok(false);
        }
        let offline_rows = self.spec.offline_batch_size.min(self.spec.batch_size);
        let (first, second) = &mut self.halves;
        self.offline
            .sample_into(offline_rows, &mut self.rng, first)?;
        self.online
            .sample_into(self.spec.batch_size - offline_rows, &mut self.rng, second)?;
        *out = first.clone();
        for (to, from) in [
            (&mut out.obs, &second.obs),
            (&mut out.actions, &second.actions),
            (&mut out.rewards, &second.rewards),
            (&mut out.next_obs, &second.next_obs),
            (&mut out.terminated, &second.terminated),
            (&mut out.truncated, &second.truncated),
        ] {
            to.extend_from_slice(from);
        }
        Ok(true)
    }

    fn save_networks(&self, dir: &Path) -> Result<()> {
        let l = &self.learner;
        params::save(&l.policy, &dir.join(NETWORK_FILES[0]), WEIGHTS)?;
        params::save(&l.q, &dir.join(NETWORK_FILES[1]), WEIGHTS)?;
        params::save(&l.q_target, &dir.join(NETWORK_FILES[2]), WEIGHTS)?;
        params::save(&l.v, &dir.join(NETWORK_FILES[3]), WEIGHTS)
    }

    fn load_networks(&mut self, dir: &Path) -> Result<()> {
        let l = &self.learner;
        let policy = params::load(l.policy.clone(), &dir.join(NETWORK_FILES[0]), WEIGHTS)?;
        let q = params::load(l.q.clone(), &dir.join(NETWORK_FILES[1]), WEIGHTS)?;
        let q_target = params::load(l.q_target.clone(), &dir.join(NETWORK_FILES[2]), WEIGHTS)?;
        let v = params::load(l.v.clone(), &dir.join(NETWORK_FILES[3]), WEIGHTS)?;
        let l = &mut self.learner;
        (l.policy, l.q, l.q_target, l.v) = (policy, q, q_target, v);
        Ok(())
    }

    /// Writes the networks, the optimisers, both buffers and the generator into `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        self.save_networks(dir)?;
        let l = &self.learner;
        l.policy_adam
            .save(&dir.join("iql_policy_adam.safetensors"))?;
        l.q_adam.save(&dir.join("iql_q_adam.safetensors"))?;
        l.v_adam.save(&dir.join("iql_v_adam.safetensors"))?;
        self.offline.save(&dir.join("iql_offline.safetensors"))?;
        self.online.save(&dir.join("iql_online.safetensors"))?;
        state_file::write(
            &dir.join("iql_state.json"),
            &State {
                rng: self.rng.clone(),
                offline_done: self.offline_done,
                policy_schedule: l.settings().policy_schedule,
            },
        )
    }

    /// Restores what [`IqlCore::save`] wrote; everything is read before anything changes.
    pub fn load(&mut self, dir: &Path) -> Result<()> {
        let state: State = state_file::read(&dir.join("iql_state.json"))?;
        let adam = |name: &str| -> Result<Adam> {
            let mut a = Adam::new(self.spec.adam);
            a.load(&dir.join(name))?;
            Ok(a)
        };
        let adams = (
            adam("iql_policy_adam.safetensors")?,
            adam("iql_q_adam.safetensors")?,
            adam("iql_v_adam.safetensors")?,
        );
        let (f, a) = (self.features, self.actions);
        let offline = ReplayBuffer::load(
            &dir.join("iql_offline.safetensors"),
            self.spec.offline_buffer_size,
            f,
            a,
        )?;
        let online = ReplayBuffer::load(
            &dir.join("iql_online.safetensors"),
            self.spec.buffer_size,
            f,
            a,
        )?;
        // Reads all four files before it replaces any network.
        self.load_networks(dir)?;
        let l = &mut self.learner;
        (l.policy_adam, l.q_adam, l.v_adam) = adams;
        if state.policy_schedule.is_none() {
            l.end_policy_schedule();
        }
        (self.offline, self.online) = (offline, online);
        self.rng = state.rng;
        self.offline_done = state.offline_done;
        Ok(())
    }
}

/// Pushes `t` with its action in the policy's units into `buffer`.
fn push(buffer: &mut ReplayBuffer, t: &Transition<'_>, action: &[f32]) -> Result<()> {
    buffer.push(
        t.obs,
        action,
        t.reward as f32,
        t.next_obs,
        t.terminated,
        t.truncated,
    )
}
