//! Delay traces: what an agent sees at each step under a delay model, step by step.

use serde::{Deserialize, Serialize};

use crate::delay::DelayModel;
use crate::delayed_env::{DelayedEnv, FillPolicy};
use crate::error::{Error, Result};
use crate::index_env::IndexEnv;
use crate::info_state::InfoState;
use crate::registry::PluginKind;
use crate::run_spec::DelaySection;
use crate::spec::DelaySpec;
use crate::spec_file;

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

/// Parses a delay spec file: either a bare delay table (`type = "constant"  delay = 3`)
/// or a run spec, of which only the `[delay]` table is read. Returns the model spec and
/// its fill policy.
pub fn parse_delay_file(text: &str, origin: &str) -> Result<(Box<dyn DelaySpec>, FillPolicy)> {
    /// A run spec seen only through its `[delay]` table.
    #[derive(Deserialize)]
    struct DelayOnly {
        delay: DelaySection,
    }
    let root: toml::Table = toml::from_str(text).map_err(|e| {
        Error::spec(format!(
            "{origin}: invalid TOML: {}",
            e.to_string().trim_end()
        ))
    })?;
    let section = if matches!(root.get("delay"), Some(toml::Value::Table(_))) {
        spec_file::parse::<DelayOnly>(text, origin, &[(Some("delay"), PluginKind::Delay)])?.delay
    } else {
        spec_file::parse::<DelaySection>(text, origin, &[(None, PluginKind::Delay)])?
    };
    Ok((section.model, section.fill))
}

/// Traces `steps` env time steps (the initial fill included) of `model` on an
/// [`IndexEnv`], whose states and actions are their own time indices.
pub fn delay_trace(
    model: Box<dyn DelayModel>,
    fill: FillPolicy,
    steps: u64,
    seed: u64,
) -> Result<Vec<TraceRow>> {
    let mut env = DelayedEnv::new(Box::new(IndexEnv::new(1)), model, fill, seed)?;
    let mut info = env.reset(Some(seed))?;
    let z0 = info.delay();
    let mut rows: Vec<TraceRow> = (0..z0 as u64)
        .take(steps as usize)
        .map(|t| TraceRow {
            t,
            z: z0,
            received: None,
            info: None,
            fill: true,
        })
        .collect();
    let mut received = Some(0);
    while (rows.len() as u64) < steps {
        rows.push(TraceRow {
            t: info.time,
            z: info.delay(),
            received,
            info: Some(InfoComposition::from(&info)),
            fill: false,
        });
        let out = env.step(&[info.time as f32])?;
        received = out.received;
        info = out.info;
    }
    Ok(rows)
}
