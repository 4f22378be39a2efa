//! One SAC update: critics, then (every `policy_frequency` updates) actor and α, then targets.
//!
//! Everything runs on flat buffers kept in a `Workspace` (no allocation once warm), and
//! independent work runs as parallel tasks: the two target critics, the two critics' steps,
//! and the two critics' action gradients in the actor step.

use deer_core::agent::Metrics;
use deer_core::replay::Batch;
use deer_core::{Error, Result};
use deer_nn::{DenseMlp, SliceAdam, Tape};

use super::Sac;
use super::networks::ActorPass;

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

/// One critic's buffers.
#[derive(Clone, Debug, Default)]
pub(super) struct CriticWork {
    tape: Tape,
    /// Its parameters' gradients (critic step).
    grads: Vec<f32>,
    /// The loss's gradient in its output.
    grad_q: Vec<f32>,
    /// Its values (actor step).
    values: Vec<f32>,
    /// `∂Q/∂action` per sample (actor step).
    action_grad: Vec<f32>,
}

/// The buffers one update works in, kept between updates.
#[derive(Clone, Debug, Default)]
pub(super) struct Workspace {
    /// `[obs, action]` rows of the minibatch.
    input: Vec<f32>,
    /// `[next_obs, next_action]` rows for the TD target.
    next_input: Vec<f32>,
    /// `[obs, π(obs)]` rows for the actor loss.
    pi_input: Vec<f32>,
    /// The TD target, `[batch]`.
    target: Vec<f32>,
    /// The actor pass of the TD target and of α's loss (no gradients).
    plain_pass: ActorPass,
    /// The actor pass of the actor loss.
    actor_pass: ActorPass,
    /// The actor's parameter gradients.
    actor_grads: Vec<f32>,
    /// The actor loss's gradient in the actions.
    grad_action: Vec<f32>,
    target_tapes: [Tape; 2],
    critics: [CriticWork; 2],
    /// The actor pass of acting.
    pub(super) act_pass: ActorPass,
}

/// Samples a minibatch from the replay buffer and runs [`update_on`] with fresh noise.
pub(super) fn update(sac: &mut Sac) -> Result<Metrics> {
    let n = sac.spec.batch_size;
    let mut batch = std::mem::take(&mut sac.batch);
    sac.buffer.sample_into(n, &mut sac.rng, &mut batch)?;
    let noise = Noise::draw(sac, n);
    let losses = update_on(sac, &batch, &noise);
    sac.batch = batch;
    let losses = losses?;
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

/// The standard-normal noise one update consumes (`[batch, action]` each): for the target's
/// next actions, and for each actor step the actor loss's and the α loss's samples (CleanRL
/// draws each anew).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Noise {
    /// For the next actions of the TD target.
    pub next: Vec<f32>,
    /// Per actor step: for the actor loss and for the α loss.
    pub actor_steps: Vec<(Vec<f32>, Vec<f32>)>,
}

impl Noise {
    /// Draws what the next update of `sac` needs.
    pub fn draw(sac: &mut Sac, n: usize) -> Self {
        let next = sac.noise(n);
        // `update_on` counts this update first: the actor steps on every
        // `policy_frequency`-th update, as CleanRL's `global_step % policy_frequency == 0`.
        let actor_steps = if (sac.updates + 1).is_multiple_of(sac.spec.policy_frequency as u64) {
            (0..sac.spec.policy_frequency)
                .map(|_| (sac.noise(n), sac.noise(n)))
                .collect()
        } else {
            Vec::new()
        };
        Self { next, actor_steps }
    }
}

/// Writes the rows `[left_i, right_i]` into `dst`.
fn concat_rows(
    dst: &mut Vec<f32>,
    left: &[f32],
    left_cols: usize,
    right: &[f32],
    right_cols: usize,
) {
    dst.clear();
    for (l, r) in left
        .chunks_exact(left_cols)
        .zip(right.chunks_exact(right_cols))
    {
        dst.extend_from_slice(l);
        dst.extend_from_slice(r);
    }
}

/// The TD target `r + γ (1 - terminated) (min Q'(s', a') - α log π(a'|s'))` into
/// `sac.work.target`, from the current actor (next-action noise `next_noise`) and the
/// target critics, which run as two parallel tasks.
fn td_target(sac: &mut Sac, batch: &Batch, next_noise: &[f32]) {
    let n = batch.rewards.len();
    let alpha = sac.alpha() as f32;
    let gamma = sac.spec.gamma as f32;
    let work = &mut sac.work;
    let pass = &mut work.plain_pass;
    sac.actor
        .sample(&batch.next_obs, n, next_noise, &sac.scale, &sac.bias, pass);
    concat_rows(
        &mut work.next_input,
        &batch.next_obs,
        sac.obs_dim,
        &pass.action,
        sac.action_dim,
    );
    let input = &work.next_input;
    let [t1, t2] = &mut work.target_tapes;
    let [q1, q2] = &sac.target.q;
    let (next1, next2) = rayon::join(|| q1.forward(input, n, t1), || q2.forward(input, n, t2));
    work.target.clear();
    work.target.extend((0..n).map(|i| {
        let min_next = next1[i].min(next2[i]) - alpha * pass.log_prob[i];
        batch.rewards[i] + (1.0 - batch.terminated[i]) * (gamma * min_next)
    }));
}

/// One critic's mean squared error against `target` on `input`, with its parameters'
/// gradients left in `work.grads`.
fn critic_loss_and_gradients(
    q: &DenseMlp,
    input: &[f32],
    target: &[f32],
    work: &mut CriticWork,
) -> f32 {
    let n = target.len();
    let values = q.forward(input, n, &mut work.tape);
    work.grad_q.resize(n, 0.0);
    let mut sum = 0.0f64;
    for ((g, v), t) in work.grad_q.iter_mut().zip(values).zip(target) {
        let d = v - t;
        sum += f64::from(d * d);
        *g = 2.0 * d / n as f32;
    }
    work.grads.resize(q.params().len(), 0.0);
    q.backward(
        input,
        &mut work.tape,
        &work.grad_q,
        Some(&mut work.grads),
        None,
    );
    (sum / n as f64) as f32
}

/// The critics' losses `(qf1, qf2)` on `batch`, each the mean squared error against the
/// TD target, and their gradients (in [`DenseMlp::params`]' layout of `q1` and `q2`),
/// without stepping. The two run as parallel tasks.
pub fn critic_gradients(
    sac: &mut Sac,
    batch: &Batch,
    next_noise: &[f32],
) -> ([f32; 2], [Vec<f32>; 2]) {
    let losses = critic_passes(sac, batch, next_noise, None);
    let [w1, w2] = &sac.work.critics;
    (losses, [w1.grads.clone(), w2.grads.clone()])
}

/// The TD target, then both critics' losses and gradients as parallel tasks, each followed
/// by its Adam step at learning rate `step` when given.
fn critic_passes(sac: &mut Sac, batch: &Batch, next_noise: &[f32], step: Option<f64>) -> [f32; 2] {
    td_target(sac, batch, next_noise);
    let work = &mut sac.work;
    concat_rows(
        &mut work.input,
        &batch.obs,
        sac.obs_dim,
        &batch.actions,
        sac.action_dim,
    );
    let (input, target) = (&work.input, &work.target);
    let [w1, w2] = &mut work.critics;
    let [q1, q2] = &mut sac.critic.q;
    let [o1, o2] = &mut sac.critic_optims;
    let adam = sac.spec.adam;
    let one = |q: &mut DenseMlp, w: &mut CriticWork, optim: &mut SliceAdam| {
        let loss = critic_loss_and_gradients(q, input, target, w);
        if let Some(lr) = step {
            optim.step(q.params_mut(), &w.grads, lr, &adam);
        }
        loss
    };
    let (l1, l2) = rayon::join(|| one(q1, w1, o1), || one(q2, w2, o2));
    [l1, l2]
}

/// The actor's loss `mean(α log π(a|s) - min Q(s, a))` on `obs` with noise `eps`, and its
/// gradient in the actor's parameters (left in the workspace; see [`actor_gradient`]).
///
/// The gradient reaches the actor through the action, `∂min Q/∂a`: the two critics give
/// theirs as parallel tasks (input gradients only, no weight gradients), and per sample the
/// smaller critic's is taken (as `min`'s backward does).
fn actor_pass(sac: &mut Sac, obs: &[f32], eps: &[f32]) -> f32 {
    let (o, a) = (sac.obs_dim, sac.action_dim);
    let n = obs.len() / o;
    let alpha = sac.alpha() as f32;
    let work = &mut sac.work;
    let pass = &mut work.actor_pass;
    sac.actor.sample(obs, n, eps, &sac.scale, &sac.bias, pass);
    concat_rows(&mut work.pi_input, obs, o, &pass.action, a);
    let input = &work.pi_input;
    let [w1, w2] = &mut work.critics;
    let [q1, q2] = &sac.critic.q;
    let one = |q: &DenseMlp, w: &mut CriticWork| {
        let values = q.forward(input, n, &mut w.tape);
        w.values.clear();
        w.values.extend_from_slice(values);
        w.grad_q.clear();
        w.grad_q.resize(n, 1.0);
        w.action_grad.resize(n * a, 0.0);
        q.backward(
            input,
            &mut w.tape,
            &w.grad_q,
            None,
            Some((&mut w.action_grad, o..o + a)),
        );
    };
    rayon::join(|| one(q1, w1), || one(q2, w2));
    let [w1, w2] = &work.critics;
    work.grad_action.resize(n * a, 0.0);
    let (mut log_prob_sum, mut min_q_sum) = (0.0f64, 0.0f64);
    for i in 0..n {
        let first = w1.values[i] <= w2.values[i];
        let (q, g) = if first {
            (w1, &w1.action_grad)
        } else {
            (w2, &w2.action_grad)
        };
        min_q_sum += f64::from(q.values[i]);
        log_prob_sum += f64::from(pass.log_prob[i]);
        for j in 0..a {
            work.grad_action[i * a + j] = -g[i * a + j] / n as f32;
        }
    }
    work.actor_grads.resize(sac.actor.net.params().len(), 0.0);
    sac.actor.backward(
        obs,
        &work.grad_action,
        alpha / n as f32,
        &sac.scale,
        pass,
        &mut work.actor_grads,
    );
    (f64::from(alpha) * (log_prob_sum / n as f64) - min_q_sum / n as f64) as f32
}

/// The actor's loss on `obs` with noise `eps` and its gradient (in the layout of the
/// actor network's parameters), without stepping.
pub fn actor_gradient(sac: &mut Sac, obs: &[f32], eps: &[f32]) -> (f32, Vec<f32>) {
    let loss = actor_pass(sac, obs, eps);
    (loss, sac.work.actor_grads.clone())
}

/// One update on a given minibatch and noise (deterministic: the equivalence tests drive it).
pub fn update_on(sac: &mut Sac, batch: &Batch, noise: &Noise) -> Result<UpdateLosses> {
    sac.updates += 1;
    let [qf1, qf2] = critic_passes(sac, batch, &noise.next, Some(sac.spec.q_lr));
    let mut losses = UpdateLosses {
        qf1,
        qf2,
        ..UpdateLosses::default()
    };

    // Actor and α, `policy_frequency` times every `policy_frequency` updates.
    let n = batch.rewards.len();
    for (eps_actor, eps_alpha) in &noise.actor_steps {
        let loss = actor_pass(sac, &batch.obs, eps_actor);
        let adam = sac.spec.adam;
        sac.actor_optim.step(
            sac.actor.net.params_mut(),
            &sac.work.actor_grads,
            sac.spec.policy_lr,
            &adam,
        );
        losses.actor = Some(loss);

        if sac.spec.autotune {
            // α loss = mean(-α (log π + target entropy)), its gradient in log α by hand,
            // on a fresh sample from the updated actor.
            let pass = &mut sac.work.plain_pass;
            sac.actor
                .sample(&batch.obs, n, eps_alpha, &sac.scale, &sac.bias, pass);
            let log_prob_mean = pass.log_prob.iter().map(|&l| f64::from(l)).sum::<f64>() / n as f64;
            let mean_term = log_prob_mean + sac.target_entropy;
            let alpha = sac.alpha();
            losses.alpha = Some((-alpha * mean_term) as f32);
            let grad = -alpha * mean_term;
            sac.alpha_optim
                .step(&mut sac.log_alpha, grad, sac.spec.q_lr, &adam);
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
