//! [`StepMajorBatch`]: a [`Seq2SeqBatch`] laid out for the flat network.

use super::Seq2SeqBatch;

/// A training batch laid out step-major, its rows sorted by delay (longest first), with
/// its teacher-forcing draws. With the rows sorted, the rows still running at step `i` are
/// a prefix, so every step works on its real rows only: padding (44% of the steps of
/// delays uniform in `1..=8`) costs nothing.
#[derive(Clone, Debug, Default)]
pub struct StepMajorBatch {
    pub(super) rows: usize,
    pub(super) steps: usize,
    /// `[B, S]`.
    pub(super) states: Vec<f32>,
    /// `[L, B, A]`.
    pub(super) actions: Vec<f32>,
    /// `[L, B, S]`.
    pub(super) targets: Vec<f32>,
    /// `[L, B]`: 1 where step `i` is fed the true previous state (step 0 unused).
    pub(super) feed: Vec<f32>,
    /// Each sorted row's delay.
    pub(super) sorted_delays: Vec<usize>,
    /// `active[i]`: the rows whose delay is at least `i` (`i = 0..=L`).
    pub(super) active: Vec<usize>,
    /// The batch's row of each sorted row.
    pub(super) order: Vec<usize>,
    /// The sorted row of each of the batch's rows.
    pub(super) position: Vec<usize>,
    /// The delays in the batch's order.
    pub(super) delays: Vec<usize>,
}

impl StepMajorBatch {
    /// `batch` cut to its longest delay `L`, with `feed` its teacher-forcing draws
    /// (`[B, L]` row-major in the batch's order, 1 = feed the true previous state).
    ///
    /// # Panics
    /// If `feed` does not hold `B · L` values.
    pub fn new(batch: &Seq2SeqBatch, feed: &[f32]) -> Self {
        let (n, d) = (batch.len(), batch.max_delay);
        let (s, a) = (batch.state_dim, batch.action_dim);
        let l = batch.delays.iter().copied().max().unwrap_or(0);
        assert_eq!(feed.len(), n * l, "StepMajorBatch: teacher-forcing draws");
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_key(|&b| std::cmp::Reverse(batch.delays[b]));
        let mut position = vec![0; n];
        for (p, &b) in order.iter().enumerate() {
            position[b] = p;
        }
        let sorted: Vec<usize> = order.iter().map(|&b| batch.delays[b]).collect();
        let mut input = Self {
            rows: n,
            steps: l,
            states: Vec::with_capacity(n * s),
            actions: Vec::with_capacity(l * n * a),
            targets: Vec::with_capacity(l * n * s),
            feed: Vec::with_capacity(l * n),
            active: (0..=l)
                .map(|i| sorted.iter().filter(|&&k| k >= i).count())
                .collect(),
            sorted_delays: sorted,
            position,
            delays: batch.delays.clone(),
            order,
        };
        for &b in &input.order {
            input
                .states
                .extend_from_slice(&batch.states[b * s..(b + 1) * s]);
        }
        for i in 0..l {
            for &b in &input.order {
                let at = b * d + i;
                input
                    .actions
                    .extend_from_slice(&batch.actions[at * a..(at + 1) * a]);
                input
                    .targets
                    .extend_from_slice(&batch.targets[at * s..(at + 1) * s]);
                input.feed.push(feed[b * l + i]);
            }
        }
        input
    }

    /// The number of pairs.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// The longest delay `L`.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The teacher-forcing draw of the batch's row `b` at step `i` (1 = the true previous
    /// state fed).
    pub fn feed_at(&self, i: usize, b: usize) -> f32 {
        self.feed[i * self.rows + self.position[b]]
    }

    /// Each pair's delay, in the batch's order.
    pub fn delays(&self) -> &[usize] {
        &self.delays
    }
}
