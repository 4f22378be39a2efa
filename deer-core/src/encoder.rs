//! The [`Encoder`] trait: information state in, fixed-length feature vector out.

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
}

/// What an encoder is built for.
#[derive(Clone, Debug)]
#[non_exhaustive]
pub struct EncoderContext {
    /// The env's observation space (the received state's space).
    pub observation_space: BoxSpace,
    /// The env's action space.
    pub action_space: BoxSpace,
    /// The most actions an information state can hold (`d_I + d_M`).
    pub max_delay: usize,
}

impl EncoderContext {
    /// A context for the given spaces and delay bound.
    pub fn new(observation_space: BoxSpace, action_space: BoxSpace, max_delay: usize) -> Self {
        Self {
            observation_space,
            action_space,
            max_delay,
        }
    }
}
