//! `deer bench sac-update`: the time of one SAC update, on a pool of a given size.

use std::time::Instant;

use deer_core::agent::{Agent, Transition};
use deer_core::{AgentContext, BoxSpace, Error, InfoState, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{Sac, SacSpec};

/// The shapes of a benchmark: HalfCheetah's by default (17 observations, 6 actions).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UpdateShapes {
    /// Observation features.
    pub obs: usize,
    /// Action dimensions.
    pub act: usize,
    /// Width of both hidden layers.
    pub hidden: usize,
    /// Minibatch size.
    pub batch: usize,
}

impl Default for UpdateShapes {
    fn default() -> Self {
        Self {
            obs: 17,
            act: 6,
            hidden: 256,
            batch: 256,
        }
    }
}

impl UpdateShapes {
    /// Matrix-multiply FLOPs per update, averaged over two consecutive updates (one with the
    /// two actor steps of `policy_frequency = 2`): `2·m·k·n` per product, a backward pass
    /// twice its forward (input and weight gradients), except through the critics in the
    /// actor step, where only the input gradient is computed.
    pub fn flops_per_update(&self) -> f64 {
        let b = self.batch as f64;
        let (o, a, h) = (self.obs as f64, self.act as f64, self.hidden as f64);
        let actor = 2.0 * b * (o * h + h * h + 2.0 * h * a);
        let critic = 2.0 * b * ((o + a) * h + h * h + h);
        // Critic step: target actor and two target critics forward, two critics fwd + bwd.
        let critic_step = actor + 2.0 * critic + 2.0 * 3.0 * critic;
        // Actor step: actor fwd + bwd, two critics fwd + input-gradient bwd, α's actor forward.
        let actor_step = 3.0 * actor + 2.0 * 2.0 * critic + actor;
        (2.0 * critic_step + 2.0 * actor_step) / 2.0
    }
}

/// Median microseconds per update of deer's SAC (CleanRL's settings, HalfCheetah shapes by
/// default) on a rayon pool of `threads` threads: pairs of updates on minibatches from a
/// filled replay buffer, after 10 warm-up updates.
pub fn update_micros(shapes: UpdateShapes, threads: usize, repeats: usize) -> Result<f64> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Other(format!("cannot build a {threads}-thread pool: {e}")))?;
    pool.install(|| {
        let spec = SacSpec {
            hidden: vec![shapes.hidden; 2],
            batch_size: shapes.batch,
            learning_starts: 1,
            buffer_size: 10_000,
            ..SacSpec::default()
        };
        let space = BoxSpace::uniform(-1.0, 1.0, shapes.act)?;
        let mut sac = Sac::new(spec, &AgentContext::new(shapes.obs, space, 0, 0))?;
        fill(&mut sac, shapes, 10_000)?;
        for _ in 0..10 {
            sac.update()?;
        }
        let mut times = Vec::with_capacity(repeats);
        for _ in 0..repeats {
            let start = Instant::now();
            sac.update()?;
            sac.update()?;
            times.push(start.elapsed().as_secs_f64() * 1e6 / 2.0);
        }
        times.sort_by(f64::total_cmp);
        times
            .get(times.len() / 2)
            .copied()
            .ok_or_else(|| Error::spec("sac-update: repeats must be at least 1"))
    })
}

/// `n` random transitions into `sac`'s buffer.
fn fill(sac: &mut Sac, shapes: UpdateShapes, n: usize) -> Result<()> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut random =
        |k: usize| -> Vec<f32> { (0..k).map(|_| rng.random_range(-1.0..1.0)).collect() };
    let info = InfoState {
        state: Vec::new(),
        actions: Vec::new(),
        action_dim: shapes.act,
        time: 0,
        state_time: 0,
    };
    for i in 0..n {
        let (obs, action, next_obs) = (random(shapes.obs), random(shapes.act), random(shapes.obs));
        sac.observe(&Transition {
            obs: &obs,
            info: &info,
            action: &action,
            reward: f64::from(random(1)[0]),
            next_obs: &next_obs,
            next_info: &info,
            terminated: i % 100 == 99,
            truncated: false,
        })?;
    }
    Ok(())
}
