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

#[cfg(test)]
pub(crate) mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    /// A batch of mixed delays (0 included) with mixed teacher forcing.
    pub(crate) fn mixed_batch(rng: &mut ChaCha8Rng) -> (Seq2SeqBatch, Vec<f32>) {
        let (s, a, d) = (2, 1, 3);
        let delays = vec![3, 1, 0, 2, 3];
        let n = delays.len();
        let mut uniform =
            |k: usize| -> Vec<f32> { (0..k).map(|_| rng.random_range(-1.0..1.0)).collect() };
        let (states, mut actions, mut targets) =
            (uniform(n * s), uniform(n * d * a), uniform(n * d * s));
        for (b, &k) in delays.iter().enumerate() {
            actions[(b * d + k) * a..(b + 1) * d * a].fill(0.0);
            targets[(b * d + k) * s..(b + 1) * d * s].fill(0.0);
        }
        let feed = (0..n * d)
            .map(|i| f32::from(u8::from(i % 3 == 1)))
            .collect();
        let batch = Seq2SeqBatch {
            states,
            actions,
            targets,
            delays,
            max_delay: d,
            state_dim: s,
            action_dim: a,
        };
        (batch, feed)
    }

    #[test]
    fn rows_sort_longest_first_and_keep_their_draws() {
        let (batch, feed) = mixed_batch(&mut ChaCha8Rng::seed_from_u64(1));
        let input = StepMajorBatch::new(&batch, &feed);
        assert_eq!((input.rows(), input.steps()), (5, 3));
        // Delays 3, 1, 0, 2, 3: rows running at steps 0..=3 are prefixes of 5, 4, 3, 2.
        assert_eq!(input.active, vec![5, 4, 3, 2]);
        assert_eq!(input.sorted_delays, vec![3, 3, 2, 1, 0]);
        for b in 0..5 {
            for i in 0..3 {
                assert_eq!(input.feed_at(i, b), feed[b * 3 + i]);
            }
        }
        assert_eq!(input.delays(), &batch.delays[..]);
    }
}
