//! The [`Encoder`] trait: information state in, fixed-length feature vector out.

use std::path::Path;

use crate::agent::{Metrics, Transition};
use crate::artifacts::ArtifactStore;
use crate::error::Result;
use crate::info_state::InfoState;
use crate::space::BoxSpace;

/// Turns a variable-length [`InfoState`] into the fixed-length vector an agent acts on.
///
/// `encode` must be a function of `info` and the encoder's parameters only: an
/// implementation may cache work between calls (e.g. a recurrent state when the info
/// state only grew by one action) but must return what a fresh call would, since the
/// trainer interleaves training and evaluation episodes on one encoder.
pub trait Encoder: Send {
    /// The length of every vector [`Encoder::encode`] returns.
    fn dim(&self) -> usize;

    /// Encodes one information state.
    fn encode(&mut self, info: &InfoState) -> Result<Vec<f32>>;

    /// Sees one training transition (the warm-up's included; never an evaluation's), after
    /// the agent has: an encoder that learns from the agent's own interaction (online-DEER)
    /// collects its data here. Returns metrics to log at this step. The default ignores it.
    fn observe(&mut self, transition: &Transition<'_>) -> Result<Metrics> {
        let _ = transition;
        Ok(Metrics::new())
    }

    /// Writes what a resumed run needs of this encoder (e.g. weights that change during
    /// training) into the folder `dir`, which exists. The default writes nothing: right for
    /// an encoder whose output depends on its spec alone. An encoder that learns or loads
    /// state must override this and [`Encoder::load`].
    fn save(&self, dir: &Path) -> Result<()> {
        let _ = dir;
        Ok(())
    }

    /// Restores what [`Encoder::save`] wrote into `dir`. The default reads nothing.
    fn load(&mut self, dir: &Path) -> Result<()> {
        let _ = dir;
        Ok(())
    }

    /// A fingerprint of the parameters this encoder read from outside its spec (a
    /// pretrained checkpoint named by its path), which must change whenever they do.
    /// Artifacts derived from the encoder's output, such as the offline stage of `iql` and
    /// `pex`, are keyed by the encoder's spec plus this, so a checkpoint folder pretrained
    /// again in place is not taken for the old one. The default, `None`, is right for an
    /// encoder whose parameters follow from its spec and seed alone.
    fn parameters_fingerprint(&self) -> Option<String> {
        None
    }
}

/// What an encoder is built for.
#[derive(Clone, Debug)]
#[non_exhaustive]
pub struct EncoderContext {
    /// The env's observation space (the received state's space).
    pub observation_space: BoxSpace,
    /// The env's action space.
    pub action_space: BoxSpace,
    /// The most actions an information state can hold: the delay model's
    /// [`crate::DelayModel::max_delay`] (`d_I + d_M` for random dropping).
    pub max_delay: usize,
    /// The encoder's own seed, from the run's seed tree (0 unless set with
    /// [`EncoderContext::with_seed`]).
    pub seed: u64,
    /// Where the encoder's cached stages are (a pretrained network): the store
    /// [`EncoderSpec::prepare`](crate::EncoderSpec::prepare) built them in (default
    /// [`ArtifactStore::from_env`]).
    pub artifacts: ArtifactStore,
}

impl EncoderContext {
    /// A context for the given spaces and delay bound.
    pub fn new(observation_space: BoxSpace, action_space: BoxSpace, max_delay: usize) -> Self {
        Self {
            observation_space,
            action_space,
            max_delay,
            seed: 0,
            artifacts: ArtifactStore::from_env(),
        }
    }

    /// The same context with its stages in `store`.
    #[must_use]
    pub fn with_artifacts(mut self, store: ArtifactStore) -> Self {
        self.artifacts = store;
        self
    }

    /// The same context with the encoder's seed `seed`.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
}
