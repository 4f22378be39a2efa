//! Delay traces: what an agent sees at each step under a delay model, step by step.

use serde::{Deserialize, Serialize};

use crate::delay::DelayModel;
use crate::delayed_env::{DelayedEnv, FillPolicy};
use crate::error::Result;
use crate::index_env::IndexEnv;
use crate::info_state::InfoState;

/// One row of a trace: env time `t`, the delay, what arrived, the information state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TraceRow {
    /// Env time step.
    pub t: u64,
    /// The delay `z_t` (during the initial fill: the initial delay).
    pub z: usize,
    /// The env time `j` of the state that arrived at `t`, if any.
    pub received: Option<u64>,
    /// The information state at `t` (none during the initial fill).
    pub info: Option<InfoComposition>,
    /// The action taken at `t` is `a_t`; `fill` marks the initial `c_i`.
    pub fill: bool,
}

/// An information state by time indices: `(s_state, a_actions[0], ...)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InfoComposition {
    /// The `j` of the held state `s_j`.
    pub state: u64,
    /// The times of the held actions, oldest first.
    pub actions: Vec<u64>,
}

impl From<&InfoState> for InfoComposition {
    fn from(info: &InfoState) -> Self {
        Self {
            state: info.state_time,
            actions: (info.first_action_time()..info.time).collect(),
        }
    }
}

/// Traces `steps` env time steps (the initial fill included) of `model` on an
/// [`IndexEnv`], whose states and actions are their own time indices. The rows are
/// produced one at a time, in constant memory, so a long trace can be streamed.
pub fn delay_trace(
    model: Box<dyn DelayModel>,
    fill: FillPolicy,
    steps: u64,
    seed: u64,
) -> Result<DelayTrace> {
    let mut env = DelayedEnv::new(Box::new(IndexEnv::new(1)), model, fill, seed)?;
    let info = env.reset(Some(seed))?;
    Ok(DelayTrace {
        env,
        fill_steps: info.delay() as u64,
        info,
        received: Some(0),
        t: 0,
        steps,
    })
}

/// The rows of a delay trace, as [`delay_trace`] makes them.
pub struct DelayTrace {
    env: DelayedEnv,
    fill_steps: u64,
    info: InfoState,
    received: Option<u64>,
    t: u64,
    steps: u64,
}

impl Iterator for DelayTrace {
    type Item = Result<TraceRow>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.t >= self.steps {
            return None;
        }
        let t = self.t;
        self.t += 1;
        if t < self.fill_steps {
            return Some(Ok(TraceRow {
                t,
                z: self.fill_steps as usize,
                received: None,
                info: None,
                fill: true,
            }));
        }
        let row = TraceRow {
            t,
            z: self.info.delay(),
            received: self.received,
            info: Some(InfoComposition::from(&self.info)),
            fill: false,
        };
        // Step only when another row needs the next information state.
        if self.t < self.steps {
            match self.env.step(&[t as f32]) {
                Ok(out) => {
                    self.received = out.received;
                    self.info = out.info;
                }
                Err(e) => {
                    self.t = self.steps; // nothing sensible follows a failed step
                    return Some(Err(e));
                }
            }
        }
        Some(Ok(row))
    }
}
