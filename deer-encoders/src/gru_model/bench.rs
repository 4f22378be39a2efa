//! `deer bench pretrain`: the time of one seq2seq training step, on a pool of a given size,
//! and the latency of the online encoder.

use std::time::Instant;

use deer_core::{Encoder, Error, InfoState, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use deer_nn::seq2seq::{Seq2Seq, Seq2SeqBatch, Seq2SeqConfig};
use deer_nn::{AdamSettings, SliceAdam};

use super::GruModel;
use super::split_batch::{SplitBatch, StepBuffers, train_step};
use crate::seq2seq_encoder::{Output, Seq2SeqEncoder};
use crate::seq2seq_model::OnlinePrecision;

/// The shapes of a benchmark: HalfCheetah's (17-d states, 6-d actions), the paper's
/// recommended `K1 = 256`, `K2 = 64`, delays up to 8, batches of 256.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PretrainShapes {
    /// Values per state.
    pub state: usize,
    /// Values per action.
    pub action: usize,
    /// `K1`.
    pub hidden: usize,
    /// `K2`.
    pub embedding: usize,
    /// `D`.
    pub max_delay: usize,
    /// Pairs per batch.
    pub batch: usize,
}

impl Default for PretrainShapes {
    fn default() -> Self {
        Self {
            state: 17,
            action: 6,
            hidden: 256,
            embedding: 64,
            max_delay: 8,
            batch: 256,
        }
    }
}

/// A random batch of these shapes, delays uniform in `1..=D`.
pub(crate) fn random_batch(shapes: PretrainShapes, rng: &mut ChaCha8Rng) -> Seq2SeqBatch {
    let (n, d, s, a) = (shapes.batch, shapes.max_delay, shapes.state, shapes.action);
    let mut normal =
        |k: usize| -> Vec<f32> { (0..k).map(|_| rng.random_range(-1.0..1.0)).collect() };
    let (states, mut actions, mut targets) = (normal(n * s), normal(n * d * a), normal(n * d * s));
    let delays: Vec<usize> = (0..n).map(|_| rng.random_range(1..=d)).collect();
    for (b, &k) in delays.iter().enumerate() {
        actions[(b * d + k) * a..(b + 1) * d * a].fill(0.0);
        targets[(b * d + k) * s..(b + 1) * d * s].fill(0.0);
    }
    Seq2SeqBatch {
        states,
        actions,
        targets,
        delays,
        max_delay: d,
        state_dim: s,
        action_dim: a,
    }
}

/// A rayon pool of `threads` threads.
fn pool(threads: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Other(format!("cannot build a {threads}-thread pool: {e}")))
}

/// A network of the benchmark's sizes (dot attention, ReLU embeddings), drawn from `rng`.
fn network(shapes: PretrainShapes, rng: &mut ChaCha8Rng) -> Seq2Seq {
    let config = Seq2SeqConfig {
        hidden: shapes.hidden,
        embedding: shapes.embedding,
        ..Seq2SeqConfig::default()
    };
    config.init(shapes.state, shapes.action, rng)
}

/// Median microseconds per training step (forward, backward, Adam; teacher forcing with
/// probability 0.5; the batch's halves as parallel tasks, as pretraining runs them) on a
/// rayon pool of `threads` threads, after 5 warm-up steps.
pub fn train_step_micros(shapes: PretrainShapes, threads: usize, repeats: usize) -> Result<f64> {
    pool(threads)?.install(|| {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut model = network(shapes, &mut rng);
        let mut optim = SliceAdam::new(model.params().len());
        let adam = AdamSettings::default();
        let mut buffers = StepBuffers::default();
        let batch = random_batch(shapes, &mut rng);
        let mut step = |rng: &mut ChaCha8Rng| -> Result<()> {
            let steps = batch.delays.iter().copied().max().unwrap_or(0);
            let feed: Vec<f32> = (0..batch.len() * steps)
                .map(|_| f32::from(u8::from(rng.random_bool(0.5))))
                .collect();
            let split = SplitBatch::new(&batch, &feed);
            let loss = train_step(&mut model, &mut optim, (1e-3, &adam), &split, &mut buffers);
            if loss.is_finite() {
                Ok(())
            } else {
                Err(Error::Other(format!(
                    "bench pretrain: the loss became {loss}"
                )))
            }
        };
        for _ in 0..5 {
            step(&mut rng)?;
        }
        let mut times = Vec::with_capacity(repeats);
        for _ in 0..repeats {
            let start = Instant::now();
            step(&mut rng)?;
            times.push(start.elapsed().as_secs_f64() * 1e6);
        }
        times.sort_by(f64::total_cmp);
        times
            .get(times.len() / 2)
            .copied()
            .ok_or_else(|| Error::spec("pretrain bench: repeats must be at least 1"))
    })
}

/// Timed encodes per precision before the next precision's turn: the precisions take
/// turns in blocks, so a slow spell of the (shared) machine falls on all of them.
const ENCODE_BLOCK: usize = 25;

/// The online encoders of a GRU of the benchmark's sizes, one per precision.
///
/// # Errors
/// If a precision has no path here.
pub fn gru_encoders(
    shapes: PretrainShapes,
    precisions: &[OnlinePrecision],
) -> Result<Vec<Seq2SeqEncoder>> {
    let net = network(shapes, &mut ChaCha8Rng::seed_from_u64(0));
    precisions
        .iter()
        .map(|&p| {
            Seq2SeqEncoder::new(Box::new(GruModel::new(net.clone())), Output::Representation)
                .with_online_precision(p)
        })
        .collect()
}

/// The three information states [`encode_micros`] times, each one's median microseconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EncodeMicros {
    /// The info state of the previous call plus one action: one encoder step from the
    /// cached states.
    pub one_more_action: f64,
    /// The next step of a delayed env's stream at constant delay `D`: a newly received
    /// state, its `D` actions those of the info state before (the oldest gone) and one new.
    pub newly_received_state: f64,
    /// A newly received state whose `D` actions were never seen (the worst case; a stream
    /// adds at most one new action per step).
    pub all_actions_new: f64,
}

/// Median microseconds of one `encode` by each of `encoders` (DEER's online encoder over
/// any model, of `shapes`' state and action sizes) at delay `shapes.max_delay` on a
/// one-thread pool, for the three info states of [`EncodeMicros`]. Each encoder is timed
/// `repeats` times, the encoders taking turns in blocks.
pub fn encode_micros(
    shapes: PretrainShapes,
    repeats: usize,
    encoders: &mut [Seq2SeqEncoder],
) -> Result<Vec<EncodeMicros>> {
    if encoders.is_empty() {
        return Ok(Vec::new());
    }
    pool(1)?.install(|| {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let (d, a) = (shapes.max_delay, shapes.action);
        let mut uniform =
            |k: usize| -> Vec<f32> { (0..k).map(|_| rng.random_range(-1.0..1.0)).collect() };
        let info = |state_time: u64, actions: Vec<f32>, state: Vec<f32>| InfoState {
            time: state_time + (actions.len() / a) as u64,
            state,
            actions,
            action_dim: a,
            state_time,
        };
        let median = |mut times: Vec<f64>| -> Result<f64> {
            times.sort_by(f64::total_cmp);
            times
                .get(times.len() / 2)
                .copied()
                .ok_or_else(|| Error::spec("encode bench: repeats must be at least 1"))
        };
        let timed = |encoder: &mut Seq2SeqEncoder, info: &InfoState| -> Result<f64> {
            let start = Instant::now();
            encoder.encode(info)?;
            Ok(start.elapsed().as_secs_f64() * 1e6)
        };
        let repeats = repeats.max(1);
        let mut times = vec![[Vec::new(), Vec::new(), Vec::new()]; encoders.len()];
        let mut t = 0u64;
        while times[0][0].len() < repeats {
            for (encoder, [grown, received, new]) in encoders.iter_mut().zip(&mut times) {
                // Three untimed rounds first: the weights into the cache.
                for r in 0..ENCODE_BLOCK + 3 {
                    let (state, actions) = (uniform(shapes.state), uniform(d * a));
                    t += 100;
                    // Warm the cache at delay D - 1, then time the step that adds the
                    // D-th action.
                    encoder.encode(&info(t, actions[..(d - 1) * a].to_vec(), state.clone()))?;
                    let one = timed(encoder, &info(t, actions.clone(), state))?;
                    // One step on: the state of time t + 1 arrives, and the action of
                    // time t + D is sent.
                    let mut slid = actions[a..].to_vec();
                    slid.extend(uniform(a));
                    let next = timed(encoder, &info(t + 1, slid, uniform(shapes.state)))?;
                    let unseen = info(t + 2, uniform(d * a), uniform(shapes.state));
                    let worst = timed(encoder, &unseen)?;
                    if r >= 3 && grown.len() < repeats {
                        grown.push(one);
                        received.push(next);
                        new.push(worst);
                    }
                }
            }
        }
        times
            .into_iter()
            .map(|[grown, received, new]| {
                Ok(EncodeMicros {
                    one_more_action: median(grown)?,
                    newly_received_state: median(received)?,
                    all_actions_new: median(new)?,
                })
            })
            .collect()
    })
}
