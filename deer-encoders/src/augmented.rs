//! `augmented`: the augmented state of SACAS.

use deer_core::{Encoder, EncoderContext, EncoderSpec, Error, InfoState, Result};
use serde::{Deserialize, Serialize};

/// The augmented state `(s_j, a_{t-z}, ..., a_{t-1}, 0, ..., 0)`: the received state, then
/// `D` action slots filled oldest first and zero-padded, optionally followed by a one-hot
/// of the delay `z` over `0..=D`. SAC over this encoder is the SACAS baseline.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AugmentedEncoderSpec {
    /// Action slots `D` (default: the delay model's largest delay).
    pub slots: Option<usize>,
    /// Append a one-hot of the delay (useful under random delays).
    pub delay_one_hot: bool,
}

#[typetag::serde(name = "augmented")]
impl EncoderSpec for AugmentedEncoderSpec {
    fn validate(&self) -> Result<()> {
        match self.slots {
            Some(slots) if slots > deer_core::delay::MAX_DELAY => Err(Error::spec(format!(
                "augmented encoder: slots = {slots} exceeds the largest supported delay {}",
                deer_core::delay::MAX_DELAY
            ))),
            _ => Ok(()),
        }
    }

    fn build(&self, ctx: &EncoderContext) -> Result<Box<dyn Encoder>> {
        let slots = self.slots.unwrap_or(ctx.max_delay);
        if slots > deer_core::delay::MAX_DELAY {
            return Err(Error::spec(format!(
                "augmented encoder: slots = {slots} exceeds the largest supported delay {}",
                deer_core::delay::MAX_DELAY
            )));
        }
        if slots < ctx.max_delay {
            return Err(Error::spec(format!(
                "augmented encoder: slots = {slots} is less than the delay model's largest \
                 delay {}; raise it or leave it out",
                ctx.max_delay
            )));
        }
        Ok(Box::new(AugmentedEncoder {
            state_dim: ctx.observation_space.dim(),
            action_dim: ctx.action_space.dim(),
            slots,
            delay_one_hot: self.delay_one_hot,
        }))
    }
}

deer_core::register_plugin!(
    Encoder,
    "augmented",
    "SACAS's augmented state: received state + `slots` zero-padded actions (+ `delay_one_hot`)"
);

/// The encoder built by [`AugmentedEncoderSpec`].
#[derive(Clone, Debug)]
pub struct AugmentedEncoder {
    state_dim: usize,
    action_dim: usize,
    slots: usize,
    delay_one_hot: bool,
}

impl Encoder for AugmentedEncoder {
    fn dim(&self) -> usize {
        self.state_dim
            + self.slots * self.action_dim
            + if self.delay_one_hot {
                self.slots + 1
            } else {
                0
            }
    }

    fn encode(&mut self, info: &InfoState) -> Result<Vec<f32>> {
        let z = info.delay();
        if z > self.slots
            || info.state.len() != self.state_dim
            || info.action_dim != self.action_dim
        {
            return Err(Error::Space(format!(
                "augmented encoder built for state {} + {} slots of {} got an info state with \
                 state {}, {z} actions of {}",
                self.state_dim,
                self.slots,
                self.action_dim,
                info.state.len(),
                info.action_dim
            )));
        }
        let mut out = Vec::with_capacity(self.dim());
        out.extend_from_slice(&info.state);
        out.extend_from_slice(&info.actions);
        out.resize(self.state_dim + self.slots * self.action_dim, 0.0);
        if self.delay_one_hot {
            let start = out.len();
            out.resize(start + self.slots + 1, 0.0);
            out[start + z] = 1.0;
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use deer_core::BoxSpace;

    fn ctx(max_delay: usize) -> EncoderContext {
        EncoderContext::new(
            BoxSpace::uniform(-1.0, 1.0, 2).unwrap(),
            BoxSpace::uniform(-1.0, 1.0, 1).unwrap(),
            max_delay,
        )
    }

    #[test]
    fn pads_actions_and_marks_the_delay() {
        let spec = AugmentedEncoderSpec {
            slots: None,
            delay_one_hot: true,
        };
        let mut enc = spec.build(&ctx(3)).unwrap();
        assert_eq!(enc.dim(), 2 + 3 + 4);
        let info = InfoState {
            state: vec![0.5, -0.5],
            actions: vec![0.1, 0.2],
            action_dim: 1,
            time: 5,
            state_time: 3,
        };
        let h = enc.encode(&info).unwrap();
        assert_eq!(h, vec![0.5, -0.5, 0.1, 0.2, 0.0, 0.0, 0.0, 1.0, 0.0]);
    }

    #[test]
    fn too_few_slots_is_a_spec_error() {
        let spec = AugmentedEncoderSpec {
            slots: Some(2),
            delay_one_hot: false,
        };
        let err = spec.build(&ctx(3)).err().unwrap();
        assert!(
            err.is_usage() && err.to_string().contains("slots = 2"),
            "{err}"
        );
    }
}
