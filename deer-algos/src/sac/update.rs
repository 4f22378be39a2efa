//! One SAC update: critics, then (every `policy_frequency` updates) actor and α, then targets.

use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use deer_core::agent::Metrics;
use deer_core::{Error, Result};
use deer_encoders::nn::Mlp;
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
        let actor_steps = if (sac.updates + 1).is_multiple_of(sac.spec.policy_frequency as u64) {
            (0..sac.spec.policy_frequency)
                .map(|_| (sac.noise(n, &train), sac.noise(n, &plain)))
                .collect()
        } else {
            Vec::new()
        };
        Self { next, actor_steps }
    }
}

/// The TD target `r + γ (1 - terminated) (min Q'(s', a') - α log π(a'|s'))`, `[batch, 1]`,
/// computed without autodiff from the current actor (next-action noise `next_noise`) and the
/// targets; the two target critics run as parallel tasks.
pub fn td_target(sac: &Sac, batch: &MinibatchTensors, next_noise: Tensor<2>) -> Tensor<2> {
    let plain = plain_device();
    let alpha = sac.alpha() as f32;
    let (scale, bias) = sac.bounds(&plain);
    let next_obs = batch.next_obs.clone().without_autodiff();
    let next = sac
        .acting_actor
        .sample(next_obs.clone(), next_noise, &scale, &bias);
    let input = Tensor::cat(vec![next_obs, next.action], 1);
    let (q1_input, q2_input) = (input.clone(), input);
    let (q1_next, q2_next) = rayon::join(
        move || sac.target.q1.forward(q1_input),
        move || sac.target.q2.forward(q2_input),
    );
    let min_next = q1_next.min_pair(q2_next) - next.log_prob.mul_scalar(alpha);
    let not_done = batch
        .terminated
        .clone()
        .without_autodiff()
        .neg()
        .add_scalar(1.0);
    batch.rewards.clone().without_autodiff() + not_done * min_next.mul_scalar(sac.spec.gamma as f32)
}

/// One critic's loss: the mean squared error of `Q(input)` against `target`.
fn critic_loss(q: &Mlp, input: Tensor<2>, target: Tensor<2>) -> Tensor<1> {
    (q.forward(input) - target).square().mean()
}

/// The critics' losses on `batch`: `(qf1, qf2)`, each the mean squared error against the
/// [`td_target`], with autodiff through the critics.
pub fn critic_losses(
    sac: &Sac,
    batch: &MinibatchTensors,
    next_noise: Tensor<2>,
) -> (Tensor<1>, Tensor<1>) {
    let target = td_target(sac, batch, next_noise).to_device(&batch.obs.device());
    let input = Tensor::cat(vec![batch.obs.clone(), batch.actions.clone()], 1);
    (
        critic_loss(&sac.critic.q1, input.clone(), target.clone()),
        critic_loss(&sac.critic.q2, input, target),
    )
}

/// One critic's Adam step on its loss; returns the loss. The two critics' steps are
/// independent (their own graphs and optimizer states), so they run as parallel tasks.
fn critic_step(
    q: &mut Mlp,
    optim: &mut ModuleOptimizer,
    lr: f64,
    input: Tensor<2>,
    target: Tensor<2>,
) -> Result<f32> {
    let loss = critic_loss(q, input, target);
    let grads = GradientsParams::from_grads(loss.backward(), &*q);
    *q = optim.step(lr, q.clone(), grads);
    scalar(loss)
}

/// The actor's loss `mean(α log π(a|s) - min Q(s, a))`, with a surrogate that has its
/// gradient in the actor's parameters.
pub struct ActorLoss {
    /// The loss.
    pub value: f32,
    /// `α mean(log π(a|s)) - mean(a · ∂min Q/∂a)` with `∂min Q/∂a` held constant: its
    /// backward pass gives the actor loss's gradients.
    pub surrogate: Tensor<1>,
}

/// The actor's loss on `obs` with noise `eps`.
///
/// The gradient reaches the actor through the action, `∂min Q/∂a`, which the two critics
/// give in parallel tasks: each on its own leaf copy of the action, through a copy of the
/// critic whose parameters do not require gradients (so no weight gradients are computed),
/// and per sample the smaller critic's gradient is taken (as `min`'s backward does).
pub fn actor_loss(sac: &Sac, obs: Tensor<2>, eps: Tensor<2>) -> Result<ActorLoss> {
    let train = obs.device();
    let (scale, bias) = sac.bounds(&train);
    let alpha = sac.alpha() as f32;
    let pi = sac.actor.sample(obs.clone(), eps, &scale, &bias);
    let rows = obs.dims()[0];
    let obs = obs.without_autodiff();
    let action = pi.action.clone().without_autodiff();
    let frozen = sac.critic.clone().no_grad();
    let (o1, a1, o2, a2) = (obs.clone(), action.clone(), obs, action);
    let (first, second) = rayon::join(
        || action_gradient(&frozen.q1, o1, a1),
        || action_gradient(&frozen.q2, o2, a2),
    );
    let ((q1, g1), (q2, g2)) = (first?, second?);
    let first_smaller = q1.clone().lower_equal(q2.clone()).float();
    let grad_min = g1 * first_smaller.clone() + g2 * first_smaller.neg().add_scalar(1.0);
    let log_prob_mean = pi.log_prob.mean();
    let value = alpha * scalar(log_prob_mean.clone())? - scalar(q1.min_pair(q2).mean())?;
    let surrogate =
        log_prob_mean.mul_scalar(alpha) - (pi.action * grad_min).sum().div_scalar(rows as f32);
    Ok(ActorLoss { value, surrogate })
}

/// `Q(obs, action)` and `∂Q/∂action` per sample (one backward pass of `sum Q`: each sample's
/// Q depends on its own action only), both without autodiff.
fn action_gradient(q: &Mlp, obs: Tensor<2>, action: Tensor<2>) -> Result<(Tensor<2>, Tensor<2>)> {
    let action = action.autodiff().require_grad();
    let input = Tensor::cat(vec![obs.autodiff(), action.clone()], 1);
    let value = q.forward(input);
    let grads = value.clone().sum().backward();
    let grad = action
        .grad(&grads)
        .ok_or_else(|| Error::Other("sac: no gradient reached the action".into()))?;
    Ok((value.without_autodiff(), grad))
}

/// One update on a given minibatch and noise (deterministic: the equivalence tests drive it).
pub fn update_on(sac: &mut Sac, batch: MinibatchTensors, noise: Noise) -> Result<UpdateLosses> {
    sac.updates += 1;

    // Critics: each on its own loss (the gradients of CleanRL's summed loss), in parallel.
    // The inputs are constants without autodiff, so the two graphs share no node (a shared
    // node would merge them into one graph, whose backward passes run one at a time).
    let target = td_target(sac, &batch, noise.next);
    let input = Tensor::cat(
        vec![
            batch.obs.clone().without_autodiff(),
            batch.actions.clone().without_autodiff(),
        ],
        1,
    );
    let lr = sac.spec.q_lr;
    let (in1, in2) = (input.clone(), input);
    let (t1, t2) = (target.clone(), target);
    let [optim1, optim2] = &mut sac.critic_optims;
    let (q1, q2) = (&mut sac.critic.q1, &mut sac.critic.q2);
    let (qf1, qf2) = rayon::join(
        move || critic_step(q1, optim1, lr, in1, t1),
        move || critic_step(q2, optim2, lr, in2, t2),
    );
    let mut losses = UpdateLosses {
        qf1: qf1?,
        qf2: qf2?,
        ..UpdateLosses::default()
    };

    // Actor and α, `policy_frequency` times every `policy_frequency` updates.
    let (scale_p, bias_p) = sac.bounds(&plain_device());
    for (eps_actor, eps_alpha) in noise.actor_steps {
        let loss = actor_loss(sac, batch.obs.clone(), eps_actor)?;
        let grads = GradientsParams::from_grads(loss.surrogate.backward(), &sac.actor);
        sac.actor = sac
            .actor_optim
            .step(sac.spec.policy_lr, sac.actor.clone(), grads);
        sac.acting_actor = sac.actor.valid();
        losses.actor = Some(loss.value);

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

    if sac
        .updates
        .is_multiple_of(sac.spec.target_network_frequency as u64)
    {
        let tau = sac.spec.tau as f32;
        sac.target.polyak_from(&sac.critic, tau);
    }
    let actor_finite = losses.actor.is_none_or(f32::is_finite) && sac.log_alpha.is_finite();
    if !losses.qf1.is_finite() || !losses.qf2.is_finite() || !actor_finite {
        return Err(Error::Other(format!(
            "sac: the losses diverged (qf1 {}, qf2 {}, actor {:?}, log α {}) after {} updates",
            losses.qf1, losses.qf2, losses.actor, sac.log_alpha, sac.updates
        )));
    }
    Ok(losses)
}
