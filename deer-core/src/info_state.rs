//! [`InfoState`]: what a delayed agent knows, `(s_j, a_{t-z}, ..., a_{t-1})`.

/// The information state `i_t` of the paper (§3.2): the last received state and the
/// actions taken since (or, once the delay is at its cap, the last `z` actions).
///
/// Its length varies with the delay `z`; [`crate::encoder::Encoder`]s turn it into a
/// fixed-length vector. Time indices are env time steps from the start of the episode
/// (the initial action fill included), so `state_time` is the `j` of `s_j`.
#[derive(Clone, Debug, PartialEq)]
pub struct InfoState {
    /// The last received state `s_j`.
    pub state: Vec<f32>,
    /// The actions `a_{t-z}, ..., a_{t-1}`, flattened, `z * action_dim` values.
    pub actions: Vec<f32>,
    /// Elements per action.
    pub action_dim: usize,
    /// The env time `t` this information state belongs to.
    pub time: u64,
    /// The env time `j` of the received state (`j <= t - z`; equal unless drops hit the cap).
    pub state_time: u64,
}

impl InfoState {
    /// The delay `z_t`: how many actions the information state holds.
    pub fn delay(&self) -> usize {
        self.actions.len().checked_div(self.action_dim).unwrap_or(0)
    }

    /// The env time of the first action held, `t - z`.
    pub fn first_action_time(&self) -> u64 {
        self.time - self.delay() as u64
    }

    /// The held actions, oldest first.
    pub fn actions(&self) -> std::slice::ChunksExact<'_, f32> {
        self.actions.chunks_exact(self.action_dim.max(1))
    }

    /// The `k`-th held action (0 = oldest, `a_{t-z+k}`).
    ///
    /// # Panics
    /// If `k >= self.delay()`, as slice indexing does.
    pub fn action(&self, k: usize) -> &[f32] {
        &self.actions[k * self.action_dim..(k + 1) * self.action_dim]
    }
}
