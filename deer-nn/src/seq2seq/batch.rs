//! [`Seq2SeqBatch`]: pairs of information states and the states they lead to, padded,
//! as the seq2seq models train on them (made by the encoders' `InfoStateDataset`).

/// A batch of pairs padded to the maximum delay `D`, row-major, ready for the seq2seq.
#[derive(Clone, Debug, PartialEq)]
pub struct Seq2SeqBatch {
    /// The received states `s_t`, `[batch, state_dim]`.
    pub states: Vec<f32>,
    /// The actions, `[batch, D, action_dim]`, zeros after the `d` real ones.
    pub actions: Vec<f32>,
    /// The labels `s_{t+1..t+d}`, `[batch, D, state_dim]`, zeros after the `d` real ones.
    pub targets: Vec<f32>,
    /// Each pair's delay `d` (`0..=D`; 0 holds no action and predicts nothing).
    pub delays: Vec<usize>,
    /// The padded length `D`.
    pub max_delay: usize,
    /// Values per state.
    pub state_dim: usize,
    /// Values per action.
    pub action_dim: usize,
}

impl Seq2SeqBatch {
    /// The number of pairs.
    pub fn len(&self) -> usize {
        self.delays.len()
    }

    /// Whether the batch holds no pair.
    pub fn is_empty(&self) -> bool {
        self.delays.is_empty()
    }

    /// The pairs `rows` of this batch (a range within `0..len()`) as a batch of their own.
    pub fn rows(&self, rows: std::ops::Range<usize>) -> Seq2SeqBatch {
        let (s, a, d) = (self.state_dim, self.action_dim, self.max_delay);
        Seq2SeqBatch {
            states: self.states[rows.start * s..rows.end * s].to_vec(),
            actions: self.actions[rows.start * d * a..rows.end * d * a].to_vec(),
            targets: self.targets[rows.start * d * s..rows.end * d * s].to_vec(),
            delays: self.delays[rows].to_vec(),
            max_delay: d,
            state_dim: s,
            action_dim: a,
        }
    }
}
