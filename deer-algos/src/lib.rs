//! deer's learning agents, each an [`deer_core::AgentSpec`] plugin.
//!
//! Empty for now: SAC and the delayed-RL algorithms built on it (DEER's RL stage,
//! RLRD, DATS, PEX, BPQL, AD-SAC) land here. The core's `random` agent already runs
//! the whole loop.
