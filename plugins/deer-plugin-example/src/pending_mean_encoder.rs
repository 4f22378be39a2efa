//! The `pending_mean` encoder: a compact summary of an information state.

use deer::{Encoder, EncoderContext, EncoderSpec, InfoState, Result};
use serde::{Deserialize, Serialize};

/// `(s_j, mean(a_{t-z}..a_{t-1}), z / D)`: the received state, the mean of the pending
/// actions (zeros when none) and the delay over its bound `D`. Fixed size `S + A + 1`
/// whatever the delay.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PendingMeanEncoderSpec {}

#[typetag::serde(name = "pending_mean")]
impl EncoderSpec for PendingMeanEncoderSpec {
    fn build(&self, ctx: &EncoderContext) -> Result<Box<dyn Encoder>> {
        Ok(Box::new(PendingMeanEncoder {
            state_dim: ctx.observation_space.dim(),
            action_dim: ctx.action_space.dim(),
            max_delay: ctx.max_delay,
        }))
    }
}

deer::register_plugin!(
    Encoder,
    "pending_mean",
    "received state + mean of the pending actions + delay / max delay"
);

/// The encoder built by [`PendingMeanEncoderSpec`].
#[derive(Clone, Debug)]
pub struct PendingMeanEncoder {
    state_dim: usize,
    action_dim: usize,
    max_delay: usize,
}

impl Encoder for PendingMeanEncoder {
    fn dim(&self) -> usize {
        self.state_dim + self.action_dim + 1
    }

    fn encode(&mut self, info: &InfoState) -> Result<Vec<f32>> {
        let z = info.delay();
        let mut out = Vec::with_capacity(self.dim());
        out.extend_from_slice(&info.state);
        let mut mean = vec![0.0f32; self.action_dim];
        for action in info.actions() {
            for (m, a) in mean.iter_mut().zip(action) {
                *m += a / z as f32;
            }
        }
        out.extend_from_slice(&mean);
        out.push(if self.max_delay == 0 {
            0.0
        } else {
            z as f32 / self.max_delay as f32
        });
        Ok(out)
    }
}
