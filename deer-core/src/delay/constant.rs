//! The constant delay `d` (CDMDP, the paper's appendix).

use rand::RngCore;
use serde::{Deserialize, Serialize};

use super::{DelayEvent, DelayModel, MAX_DELAY};
use crate::error::{Error, Result};
use crate::spec::DelaySpec;

/// Every state arrives exactly `delay` steps late: `i_t = (s_{t-d}, a_{t-d}, ..., a_{t-1})`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstantDelaySpec {
    /// The delay `d` in steps (0 = undelayed).
    pub delay: usize,
}

#[typetag::serde(name = "constant")]
impl DelaySpec for ConstantDelaySpec {
    fn validate(&self) -> Result<()> {
        if self.delay > MAX_DELAY {
            return Err(Error::spec(format!(
                "constant: delay = {} exceeds the largest supported delay {MAX_DELAY}",
                self.delay
            )));
        }
        Ok(())
    }

    fn build(&self) -> Result<Box<dyn DelayModel>> {
        self.validate()?;
        Ok(Box::new(ConstantDelay { delay: self.delay }))
    }

    fn label(&self) -> String {
        format!("const{}", self.delay)
    }
}

crate::register_plugin!(
    Delay,
    "constant",
    "constant delay `delay` (the paper's CDMDP); 0 = undelayed"
);

/// The model built by [`ConstantDelaySpec`].
#[derive(Clone, Debug)]
pub struct ConstantDelay {
    /// The delay `d`.
    pub delay: usize,
}

impl DelayModel for ConstantDelay {
    fn max_delay(&self) -> usize {
        self.delay
    }

    fn reset(&mut self, _rng: &mut dyn RngCore) -> usize {
        self.delay
    }

    fn next(&mut self, _current_delay: usize, _rng: &mut dyn RngCore) -> DelayEvent {
        DelayEvent::Receive { delay: self.delay }
    }
}
