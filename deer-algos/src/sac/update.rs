//! One SAC update: critics, then (every `policy_frequency` updates) actor and α, then targets.

use burn::optim::GradientsParams;
use burn::prelude::*;
use deer_core::agent::Metrics;
use deer_core::{Error, Result};
use deer_encoders::nn::tensor::{matrix, plain_device, scalar, train_device};

use super::Sac;

/// The losses of one update, for the metrics and the PyTorch-equivalence test.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UpdateLosses {
    /// Mean-squared TD error of the first critic.
    pub qf1: f32,
    /// Mean-squared TD error of the second critic.
    pub qf2: f32,
    /// The actor loss, when the actor was updated.
    pub actor: Option<f32>,
    /// The α loss, when α was tuned.
    pub alpha: Option<f32>,
}

/// A sampled minibatch as tensors, on the training device (`[batch, ...]`; rewards and
/// terminations `[batch, 1]`).
pub struct MinibatchTensors {
    /// Observations.
    pub obs: Tensor<2>,
    /// Actions taken.
    pub actions: Tensor<2>,
    /// Rewards.
    pub rewards: Tensor<2>,
    /// Next observations.
    pub next_obs: Tensor<2>,
    /// 1 where the transition terminated (no bootstrap), else 0; truncations bootstrap.
    pub terminated: Tensor<2>,
}

/// Samples a minibatch from the replay buffer and runs [`update_on`] with fresh noise.
pub(super) fn update(sac: &mut Sac) -> Result<Metrics> {
    let n = sac.spec.batch_size;
    sac.buffer.sample_into(n, &mut sac.rng, &mut sac.batch)?;
    let device = train_device();
    let b = &sac.batch;
    let batch = MinibatchTensors {
        obs: matrix(b.obs.clone(), n, sac.obs_dim, &device),
        actions: matrix(b.actions.clone(), n, sac.action_dim, &device),
        rewards: matrix(b.rewards.clone(), n, 1, &device),
        next_obs: matrix(b.next_obs.clone(), n, sac.obs_dim, &device),
        terminated: matrix(b.terminated.clone(), n, 1, &device),
    };
    let noise = Noise::draw(sac, n);
    let losses = update_on(sac, batch, noise)?;
    let mut metrics = vec![
        ("losses/qf1".to_string(), f64::from(losses.qf1)),
        ("losses/qf2".to_string(), f64::from(losses.qf2)),
        ("losses/alpha".to_string(), sac.alpha()),
    ];
    if let Some(actor) = losses.actor {
        sac.last_actor_losses = Some((actor, losses.alpha));
    }
    if let Some((actor, alpha)) = sac.last_actor_losses {
        metrics.push(("losses/actor".to_string(), f64::from(actor)));
        if let Some(alpha) = alpha {
            metrics.push(("losses/alpha_loss".to_string(), f64::from(alpha)));
        }
    }
    Ok(metrics)
}

/// The standard-normal noise one update consumes: for the target's next actions, and for
/// each actor step the actor loss's and the α loss's samples (CleanRL draws each anew).
pub struct Noise {
    /// `[batch, action]` for the next actions of the TD target.
    pub next: Tensor<2>,
    /// Per actor step: `[batch, action]` for the actor loss and for the α loss.
    pub actor_steps: Vec<(Tensor<2>, Tensor<2>)>,
}

impl Noise {
    /// Draws what the next update of `sac` needs.
    pub fn draw(sac: &mut Sac, n: usize) -> Self {
        let plain = plain_device();
        let train = train_device();
        let next = sac.noise(n, &plain);
        // `update_on` counts this update first: the actor steps on every
        // `policy_frequency`-th update, as CleanRL's `global_step % policy_frequency == 0`.
        let actor_steps = if (sac.updates + 1) % sac.spec.policy_frequency as u64 == 0 {
            (0..sac.spec.policy_frequency)
                .map(|_| (sac.noise(n, &train), sac.noise(n, &plain)))
                .collect()
        } else {
            Vec::new()
        };
        Self { next, actor_steps }
    }
}

/// The critics' losses on `batch`: `(qf1, qf2)`, each the mean squared error against the TD
/// target `r + γ (1 - terminated) (min Q'(s', a') - α log π(a'|s'))`, the target computed
/// without autodiff from the current actor (next-action noise `next_noise`) and the targets.
pub fn critic_losses(
    sac: &Sac,
    batch: &MinibatchTensors,
    next_noise: Tensor<2>,
) -> (Tensor<1>, Tensor<1>) {
    let plain = plain_device();
    let alpha = sac.alpha() as f32;
    let (scale, bias) = sac.bounds(&plain);
    let next_obs = batch.next_obs.clone().without_autodiff();
    let next = sac
        .acting_actor
        .sample(next_obs.clone(), next_noise, &scale, &bias);
    let (q1_next, q2_next) = sac.target.forward(next_obs, next.action);
    let min_next = q1_next.min_pair(q2_next) - next.log_prob.mul_scalar(alpha);
    let not_done = batch
        .terminated
        .clone()
        .without_autodiff()
        .neg()
        .add_scalar(1.0);
    let target = batch.rewards.clone().without_autodiff()
        + not_done * min_next.mul_scalar(sac.spec.gamma as f32);
    let target = target.to_device(&batch.obs.device());
    let (q1, q2) = sac.critic.forward(batch.obs.clone(), batch.actions.clone());
    (
        (q1 - target.clone()).square().mean(),
        (q2 - target).square().mean(),
    )
}

/// The actor's loss on `obs` with noise `eps`: `mean(α log π(a|s) - min Q(s, a))`.
///
/// The critics enter through a copy whose parameters do not require gradients: the
/// gradient flows through them to the action, but their weight gradients (which the actor
/// step would drop) are never computed.
pub fn actor_loss(sac: &Sac, obs: Tensor<2>, eps: Tensor<2>) -> Tensor<1> {
    let (scale, bias) = sac.bounds(&obs.device());
    let alpha = sac.alpha() as f32;
    let pi = sac.actor.sample(obs.clone(), eps, &scale, &bias);
    let frozen = sac.critic.clone().no_grad();
    let (q1_pi, q2_pi) = frozen.forward(obs, pi.action);
    (pi.log_prob.mul_scalar(alpha) - q1_pi.min_pair(q2_pi)).mean()
}

/// One update on a given minibatch and noise (deterministic: the equivalence tests drive it).
pub fn update_on(sac: &mut Sac, batch: MinibatchTensors, noise: Noise) -> Result<UpdateLosses> {
    sac.updates += 1;
    let train = train_device();

    // Critics: one optimizer over both, on the sum of their losses.
    let (qf1_loss, qf2_loss) = critic_losses(sac, &batch, noise.next);
    let qf_loss = qf1_loss.clone() + qf2_loss.clone();
    let grads = GradientsParams::from_grads(qf_loss.backward(), &sac.critic);
    let critic = std::mem::replace(&mut sac.critic, sac.target.clone().to_device(&train));
    sac.critic = sac.critic_optim.step(sac.spec.q_lr, critic, grads);
    let mut losses = UpdateLosses {
        qf1: scalar(qf1_loss)?,
        qf2: scalar(qf2_loss)?,
        ..UpdateLosses::default()
    };

    // Actor and α, `policy_frequency` times every `policy_frequency` updates.
    let (scale_p, bias_p) = sac.bounds(&plain_device());
    for (eps_actor, eps_alpha) in noise.actor_steps {
        let actor_loss = actor_loss(sac, batch.obs.clone(), eps_actor);
        let grads = GradientsParams::from_grads(actor_loss.backward(), &sac.actor);
        let actor = std::mem::replace(&mut sac.actor, sac.acting_actor.clone().to_device(&train));
        sac.actor = sac.actor_optim.step(sac.spec.policy_lr, actor, grads);
        sac.acting_actor = sac.actor.valid();
        losses.actor = Some(scalar(actor_loss)?);

        if sac.spec.autotune {
            // α loss = mean(-α (log π + target entropy)), its gradient in log α by hand.
            let obs_p = batch.obs.clone().without_autodiff();
            let sample = sac.acting_actor.sample(obs_p, eps_alpha, &scale_p, &bias_p);
            let mean_term = f64::from(scalar(sample.log_prob.mean())?) + sac.target_entropy;
            let alpha = sac.alpha();
            losses.alpha = Some((-alpha * mean_term) as f32);
            let grad = -alpha * mean_term;
            let lr = sac.spec.q_lr;
            let adam = sac.spec.adam;
            sac.alpha_optim.step(&mut sac.log_alpha, grad, lr, &adam);
        }
    }

    if sac.updates % sac.spec.target_network_frequency as u64 == 0 {
        let tau = sac.spec.tau as f32;
        sac.target.polyak_from(&sac.critic, tau);
    }
    if !losses.qf1.is_finite() || !losses.qf2.is_finite() {
        return Err(Error::Other(format!(
            "sac: the critic loss diverged (qf1 {}, qf2 {}) after {} updates",
            losses.qf1, losses.qf2, sac.updates
        )));
    }
    Ok(losses)
}
