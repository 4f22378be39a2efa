//! A training step of the GRU seq2seq on two cores: the batch split in two fixed halves
//! whose forward and backward passes run as parallel tasks (each with its own tape), the
//! gradients then summed. The split does not depend on the thread count, so neither do
//! the numbers.

use deer_nn::seq2seq::{Seq2Seq, Seq2SeqBatch, Seq2SeqTape, StepMajorBatch};
use deer_nn::{AdamSettings, SliceAdam};

/// A training batch as two halves (the second empty for a single pair), each with its
/// teacher-forcing draws.
pub struct SplitBatch {
    halves: Vec<StepMajorBatch>,
    /// `Σ d · S` over the whole batch: the loss's denominator.
    values: usize,
}

impl SplitBatch {
    /// `batch` with its teacher-forcing draws `feed` (`[B, L]` row-major, `L` the batch's
    /// longest delay; 1 = feed the true previous state).
    ///
    /// # Panics
    /// If `feed` does not hold `B · L` values.
    pub fn new(batch: &Seq2SeqBatch, feed: &[f32]) -> Self {
        let n = batch.len();
        let steps = batch.delays.iter().copied().max().unwrap_or(0);
        assert_eq!(feed.len(), n * steps, "SplitBatch: teacher-forcing draws");
        let cut = n.div_ceil(2);
        let halves = [0..cut, cut..n]
            .into_iter()
            .filter(|rows| !rows.is_empty())
            .map(|rows| {
                let half = batch.rows(rows.clone());
                let own = half.delays.iter().copied().max().unwrap_or(0);
                let draws: Vec<f32> = rows
                    .flat_map(|b| feed[b * steps..b * steps + own].iter().copied())
                    .collect();
                StepMajorBatch::new(&half, &draws)
            })
            .collect();
        Self {
            halves,
            values: batch.delays.iter().sum::<usize>() * batch.state_dim,
        }
    }

    /// The halves.
    pub fn halves(&self) -> &[StepMajorBatch] {
        &self.halves
    }
}

/// The buffers of [`train_step`], one tape and gradient vector per half, kept between steps.
#[derive(Clone, Debug, Default)]
pub struct StepBuffers {
    tapes: [Seq2SeqTape; 2],
    grads: [Vec<f32>; 2],
}

impl StepBuffers {
    /// The gradients of the last [`gradients`] call (the layout of [`Seq2Seq::params`]).
    pub fn gradients(&self) -> &[f32] {
        &self.grads[0]
    }
}

/// The loss on `batch` and its gradients (the halves' as parallel tasks, then summed, into
/// `buffers`), without stepping.
pub fn gradients(model: &Seq2Seq, batch: &SplitBatch, buffers: &mut StepBuffers) -> f64 {
    let scale = 1.0 / batch.values.max(1) as f64;
    let [t0, t1] = &mut buffers.tapes;
    let [g0, g1] = &mut buffers.grads;
    let half = |k: usize, tape: &mut Seq2SeqTape, grads: &mut Vec<f32>| -> Option<f64> {
        let input = batch.halves.get(k)?;
        grads.resize(model.params().len(), 0.0);
        let squared = model.forward(input, tape);
        model.backward(input, tape, scale as f32, grads);
        Some(squared * scale)
    };
    let (first, second) = rayon::join(|| half(0, t0, g0), || half(1, t1, g1));
    if first.is_none() {
        g0.clear();
        g0.resize(model.params().len(), 0.0);
    }
    if second.is_some() {
        for (a, b) in g0.iter_mut().zip(g1.iter()) {
            *a += b;
        }
    }
    first.unwrap_or(0.0) + second.unwrap_or(0.0)
}

/// One Adam step (learning rate and settings `adam`) of `model` on `batch`; returns the
/// loss before the step.
pub fn train_step(
    model: &mut Seq2Seq,
    optim: &mut SliceAdam,
    adam: (f64, &AdamSettings),
    batch: &SplitBatch,
    buffers: &mut StepBuffers,
) -> f64 {
    let value = gradients(model, batch, buffers);
    optim.step(model.params_mut(), buffers.gradients(), adam.0, adam.1);
    value
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use deer_nn::seq2seq::Seq2SeqConfig;

    #[test]
    fn the_gradients_of_a_split_batch_equal_those_of_the_whole_batch() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let config = Seq2SeqConfig {
            hidden: 6,
            embedding: 4,
            ..Seq2SeqConfig::default()
        };
        let model = config.init(2, 1, &mut rng);
        let shapes = super::super::bench::PretrainShapes {
            state: 2,
            action: 1,
            hidden: 6,
            embedding: 4,
            max_delay: 3,
            batch: 5,
        };
        let batch = super::super::bench::random_batch(shapes, &mut rng);
        let steps = batch.delays.iter().copied().max().unwrap();
        let feed: Vec<f32> = (0..batch.len() * steps)
            .map(|_| f32::from(u8::from(rng.random_bool(0.5))))
            .collect();
        let split = SplitBatch::new(&batch, &feed);
        assert_eq!(split.halves().len(), 2);
        let whole = StepMajorBatch::new(&batch, &feed);
        let mut tape = Seq2SeqTape::default();
        let values = (batch.delays.iter().sum::<usize>() * 2) as f64;
        let whole_value = model.forward(&whole, &mut tape) / values;
        let mut whole_grads = vec![0.0; model.params().len()];
        model.backward(&whole, &mut tape, (1.0 / values) as f32, &mut whole_grads);

        let mut buffers = StepBuffers::default();
        let split_value = gradients(&model, &split, &mut buffers);
        assert!(
            (whole_value - split_value).abs() < 1e-6,
            "{whole_value} vs {split_value}"
        );
        assert!(whole_grads.iter().any(|g| *g != 0.0));
        for (x, y) in whole_grads.iter().zip(buffers.gradients()) {
            assert!((x - y).abs() < 1e-6, "{x} vs {y}");
        }
        // A step moves the weights.
        let mut stepped = model.clone();
        let adam = AdamSettings::default();
        let mut optim = SliceAdam::new(model.params().len());
        train_step(
            &mut stepped,
            &mut optim,
            (1e-3, &adam),
            &split,
            &mut buffers,
        );
        assert_ne!(stepped, model);
    }
}
