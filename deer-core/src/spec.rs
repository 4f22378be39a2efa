//! The spec traits: each plugin is a plain-data spec that builds its runtime object.
//!
//! Specs are (de)serialized with typetag under a `type` key, so a run is a TOML file of
//! tables such as `[delay] type = "constant"  delay = 4`. Use `deer_run::spec_file` to
//! parse them: it checks the `type`s against the [registry](crate::registry::plugins) first, for
//! "did you mean" errors with file positions.

use std::fmt::Debug;

use crate::agent::{Agent, AgentContext};
use crate::artifacts::ArtifactStore;
use crate::delay::DelayModel;
use crate::encoder::{Encoder, EncoderContext};
use crate::env::Env;
use crate::error::Result;
use crate::memory::MemoryEstimate;
use crate::registry::{self, PluginKind};

/// Builds an [`Env`]. Register with `#[typetag::serde(name = "...")]` and
/// [`register_plugin!`](crate::register_plugin)`(Env, ...)`.
#[typetag::serde(tag = "type")]
pub trait EnvSpec: Debug + Send + Sync {
    /// Checks the fields without building anything (bounds from [`crate::bounds`]); what
    /// `deer check` and every run call first. The default accepts everything.
    fn validate(&self) -> Result<()> {
        Ok(())
    }

    /// Builds a fresh environment (with its time limit, if it has one).
    fn build(&self) -> Result<Box<dyn Env>>;

    /// A short label for run names, e.g. `pendulum`.
    fn label(&self) -> String {
        self.typetag_name().to_string()
    }

    /// The gymnasium env that this one ports, with the same arguments, if any: what
    /// `deer env verify` compares it with.
    fn gymnasium_equivalent(&self) -> Result<Option<GymnasiumEquivalent>> {
        Ok(None)
    }
}

/// A gymnasium env and the arguments that make it the same as a native port.
#[derive(Clone, Debug, PartialEq)]
pub struct GymnasiumEquivalent {
    /// The registered id, e.g. `HalfCheetah-v5`.
    pub id: String,
    /// Keyword arguments of `gymnasium.make`, as TOML values (which, unlike JSON, carry
    /// `inf` and `nan`, e.g. Hopper's `healthy_z_range = [0.7, inf]`).
    pub kwargs: toml::Table,
    /// The time limit (`gymnasium.make(..., max_episode_steps=...)`).
    pub max_episode_steps: u64,
}

impl GymnasiumEquivalent {
    /// The equivalent of a port whose spec fields are gymnasium's constructor arguments,
    /// plus `max_episode_steps`: every field becomes a kwarg except that one.
    pub fn from_spec<S: serde::Serialize>(id: &str, spec: &S) -> Result<Self> {
        let value = toml::Value::try_from(spec)
            .map_err(|e| crate::Error::spec(format!("{id}: cannot serialize the spec: {e}")))?;
        let toml::Value::Table(mut kwargs) = value else {
            return Err(crate::Error::spec(format!("{id}: the spec is not a table")));
        };
        let max_episode_steps = kwargs
            .remove("max_episode_steps")
            .and_then(|v| v.as_integer())
            .and_then(|v| u64::try_from(v).ok())
            .ok_or_else(|| {
                crate::Error::spec(format!("{id}: the spec has no max_episode_steps"))
            })?;
        Ok(Self {
            id: id.to_string(),
            kwargs,
            max_episode_steps,
        })
    }
}

/// Builds a [`DelayModel`].
#[typetag::serde(tag = "type")]
pub trait DelaySpec: Debug + Send + Sync {
    /// Checks the fields without building anything, as [`EnvSpec::validate`].
    fn validate(&self) -> Result<()> {
        Ok(())
    }

    /// Builds the model; inconsistent parameters are [`crate::Error::Spec`] errors.
    fn build(&self) -> Result<Box<dyn DelayModel>>;

    /// A short label for run names, e.g. `const4`.
    fn label(&self) -> String;
}

/// Builds an [`Encoder`] for the spaces and delay bound in the context.
#[typetag::serde(tag = "type")]
pub trait EncoderSpec: Debug + Send + Sync {
    /// Checks the fields without building anything, as [`EnvSpec::validate`]: everything
    /// [`EncoderSpec::prepare`] and [`EncoderSpec::build`] would refuse that can be told
    /// from the spec alone, so that `deer check` refuses it too.
    fn validate(&self) -> Result<()> {
        Ok(())
    }

    /// The memory the encoder will hold for `ctx` (its large buffers and networks), so a
    /// run can refuse a spec the machine cannot hold before allocating. The default is
    /// nothing.
    fn memory(&self, ctx: &EncoderContext) -> MemoryEstimate {
        let _ = ctx;
        MemoryEstimate::new()
    }

    /// Builds the encoder.
    fn build(&self, ctx: &EncoderContext) -> Result<Box<dyn Encoder>>;

    /// Builds, as cached artifacts of `store`, what [`EncoderSpec::build`] needs and is
    /// missing (e.g. pretrains the encoder's network); the trainer calls it before building.
    /// The default needs nothing.
    fn prepare(&self, store: &ArtifactStore, progress: bool) -> Result<()> {
        let _ = (store, progress);
        Ok(())
    }

    /// The stages [`EncoderSpec::prepare`] would build (empty when all are in `store`), so
    /// `deer check` can say what a run would build first instead of building it.
    fn missing_artifacts(&self, store: &ArtifactStore) -> Result<Vec<String>> {
        let _ = store;
        Ok(Vec::new())
    }

    /// A short label for run names.
    fn label(&self) -> String {
        self.typetag_name().to_string()
    }
}

/// Builds an [`Agent`] for the feature size and action space in the context.
#[typetag::serde(tag = "type")]
pub trait AgentSpec: Debug + Send + Sync {
    /// Checks the fields without building anything, as [`EncoderSpec::validate`].
    fn validate(&self) -> Result<()> {
        Ok(())
    }

    /// The memory the agent will hold for `ctx` (replay buffer, networks with their
    /// optimizer state, batches), as [`EncoderSpec::memory`]. The default is nothing.
    fn memory(&self, ctx: &AgentContext) -> MemoryEstimate {
        let _ = ctx;
        MemoryEstimate::new()
    }

    /// Builds the agent.
    fn build(&self, ctx: &AgentContext) -> Result<Box<dyn Agent>>;

    /// Whether the agent cannot start without offline data (a run's `[offline]` table):
    /// a run spec without it is refused when checked. The default is false.
    fn requires_offline_data(&self) -> bool {
        false
    }

    /// A short label for run names, e.g. `sac`.
    fn label(&self) -> String {
        self.typetag_name().to_string()
    }
}

/// Checks that every plugin in the registry also deserializes through typetag under the
/// same name (and so was linked in); returns the names that do not. Models are checked by
/// deer-encoders (`seq2seq_model::check_registry`), which defines their trait.
pub fn check_registry() -> std::result::Result<(), Vec<String>> {
    let missing: Vec<String> = registry::plugins()
        .into_iter()
        .filter(|p| {
            let probe = serde_json::json!({ "type": p.name });
            let err = match p.kind {
                PluginKind::Env => serde_json::from_value::<Box<dyn EnvSpec>>(probe).err(),
                PluginKind::Delay => serde_json::from_value::<Box<dyn DelaySpec>>(probe).err(),
                PluginKind::Encoder => serde_json::from_value::<Box<dyn EncoderSpec>>(probe).err(),
                PluginKind::Agent => serde_json::from_value::<Box<dyn AgentSpec>>(probe).err(),
                PluginKind::Model => None,
            };
            err.is_some_and(|e| e.to_string().contains("unknown variant"))
        })
        .map(|p| format!("{} `{}`", p.kind, p.name))
        .collect();
    if missing.is_empty() {
        Ok(())
    } else {
        Err(missing)
    }
}
