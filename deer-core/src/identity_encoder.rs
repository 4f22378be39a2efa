//! The `identity` encoder: the received state as it is.

use serde::{Deserialize, Serialize};

use crate::encoder::{Encoder, EncoderContext};
use crate::error::Result;
use crate::info_state::InfoState;
use crate::spec::EncoderSpec;

/// The last received state, unchanged: the undelayed observation at delay 0, and the
/// naive "act on the stale state" baseline under a delay (the actions are ignored).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IdentityEncoderSpec {}

#[typetag::serde(name = "identity")]
impl EncoderSpec for IdentityEncoderSpec {
    fn build(&self, ctx: &EncoderContext) -> Result<Box<dyn Encoder>> {
        Ok(Box::new(IdentityEncoder {
            dim: ctx.observation_space.dim(),
        }))
    }
}

crate::register_plugin!(
    Encoder,
    "identity",
    "the last received state as is (undelayed at delay 0; the stale-state baseline otherwise)"
);

/// The encoder built by [`IdentityEncoderSpec`].
#[derive(Clone, Debug)]
pub struct IdentityEncoder {
    dim: usize,
}

impl Encoder for IdentityEncoder {
    fn dim(&self) -> usize {
        self.dim
    }

    fn encode(&mut self, info: &InfoState) -> Result<Vec<f32>> {
        Ok(info.state.clone())
    }
}
