//! `deer bench dcac-update`: the time of one DC/AC update on a pool of a given size.

use std::time::Instant;

use deer_core::{AgentContext, BoxSpace, Error, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::replay::WindowBatch;
use super::{Dcac, DcacSpec};

/// The shapes of the benchmark: HalfCheetah's (17-d states, 6-d actions) at a constant
/// delay of 4 (`K = 4`), RLRD's 256×256 networks and batch of 128.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DcacShapes {
    /// Values per state.
    pub state: usize,
    /// Values per action.
    pub action: usize,
    /// `K`, the action slots (and the window's length).
    pub slots: usize,
    /// The hidden layers' width.
    pub hidden: usize,
    /// Sub-trajectories per update.
    pub batch: usize,
}

impl Default for DcacShapes {
    fn default() -> Self {
        Self {
            state: 17,
            action: 6,
            slots: 4,
            hidden: 256,
            batch: 128,
        }
    }
}

/// A batch of windows of `K` transitions at a constant delay `K` (every row backs up `K`
/// steps, the longest), random inputs and rewards.
fn constant_delay_batch(shapes: DcacShapes, width: usize, rng: &mut ChaCha8Rng) -> WindowBatch {
    let (rows, k) = (shapes.batch, shapes.slots);
    let mut random =
        |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
    WindowBatch {
        rows,
        steps: k,
        inputs: random(rows * (k + 1) * width),
        rewards: random(rows * k),
        ages: vec![k as u64; rows * (k + 1)],
        delays: vec![k; rows * (k + 1)],
        lengths: vec![k; rows],
        terminated: vec![false; rows],
    }
}

/// Median microseconds per DC/AC update (the losses, backward, Adam, Polyak) of
/// `shapes` on a rayon pool of `threads` threads, after 5 warm-up updates.
pub fn update_micros(shapes: DcacShapes, threads: usize, repeats: usize) -> Result<f64> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Other(format!("cannot build a {threads}-thread pool: {e}")))?;
    pool.install(|| {
        let spec = DcacSpec {
            hidden: vec![shapes.hidden; 2],
            batch_size: shapes.batch,
            buffer_size: 1,
            learning_starts: 1,
            ..DcacSpec::default()
        };
        let space = BoxSpace::uniform(-1.0, 1.0, shapes.action)?;
        let ctx = AgentContext::new(shapes.state, space, shapes.slots, 0);
        let mut dcac = Dcac::new(spec, &ctx)?;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let batch = constant_delay_batch(shapes, dcac.input_shape().width(), &mut rng);
        let noise_len = shapes.slots * shapes.batch * shapes.action;
        let mut step = |rng: &mut ChaCha8Rng| -> Result<f64> {
            let noise: Vec<f32> = (0..noise_len)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let start = Instant::now();
            dcac.update_on(&batch, &noise)?;
            Ok(start.elapsed().as_secs_f64() * 1e6)
        };
        for _ in 0..5 {
            step(&mut rng)?;
        }
        let mut times = (0..repeats)
            .map(|_| step(&mut rng))
            .collect::<Result<Vec<f64>>>()?;
        times.sort_by(f64::total_cmp);
        times
            .get(times.len() / 2)
            .copied()
            .ok_or_else(|| Error::spec("dcac-update: repeats must be at least 1"))
    })
}
