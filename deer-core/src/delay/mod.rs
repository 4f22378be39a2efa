//! Delay models: the random process that decides, at each step, which state reaches the agent.
//!
//! A [`DelayModel`] only draws events; [`crate::delayed_env::DelayedEnv`] applies them to
//! the information state, so every model shares the paper's bookkeeping of states,
//! actions and rewards.

mod constant;
mod random_dropping;

pub use constant::{ConstantDelay, ConstantDelaySpec};
pub use random_dropping::{RandomDropping, RandomDroppingSpec};

use rand::RngCore;

/// The largest delay bound deer accepts (an information state of more actions than this
/// is surely a mistake in a spec, and would cost memory for nothing).
pub const MAX_DELAY: usize = 1 << 16;

/// What reaches the agent at one time step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DelayEvent {
    /// The state `s_{t-delay}` arrives; its reward `r_{t-delay}` becomes the delayed reward
    /// of the step taken on this information state.
    /// A state no newer than the one already held, or from before `s_0` (`delay > t`),
    /// counts as [`DelayEvent::Drop`]; a delay above [`DelayModel::max_delay`] is an error
    /// that stops the run.
    Receive {
        /// Its age `t - j` on arrival; at most [`DelayModel::max_delay`].
        delay: usize,
    },
    /// Nothing arrives: the held state stays, the delay grows by one up to the cap,
    /// and at the cap the action window slides (the paper's third case).
    Drop,
}

/// A random process of observation delays (the `z_t` of the paper's RDDMDP).
pub trait DelayModel: Send {
    /// The largest delay this model can produce, `d_I + d_M` for random dropping: also the
    /// cap at which a drop keeps the delay and slides the action window, and what encoders
    /// size their inputs by. Read once, when the delayed env is built.
    fn max_delay(&self) -> usize;

    /// Starts an episode and returns the initial delay: the number of actions taken
    /// before the first state `s_0` reaches the agent (the `c_i` fill). Called after each
    /// env reset, so again (with the same generator, not reseeded) when the env ends
    /// during the fill; everything the model does in an episode must follow from its spec
    /// and `rng` since this call, for runs to resume exactly (the guide's contract).
    fn reset(&mut self, rng: &mut dyn RngCore) -> usize;

    /// Draws the event at the next time step, given the current delay `z_{t-1}`.
    fn next(&mut self, current_delay: usize, rng: &mut dyn RngCore) -> DelayEvent;
}
