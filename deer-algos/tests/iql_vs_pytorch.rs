//! IQL's update against a PyTorch implementation of the IQL paper's equations
//! (`scripts/iql_reference.py`), on the same networks and batches: the value, critic and
//! policy losses and every gradient at the initial weights (advantages of both signs, two
//! rows past the weight cap, a log std past its clamp), then every weight after two whole
//! updates (the three Adams, the policy's cosine learning rate, Polyak), to 1e-5. And PEX's
//! policy step at the initial weights: the composite actions drawn with the reference's
//! noise and uniforms (rows of both choices), their weights, the loss and its gradient.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use std::path::{Path, PathBuf};

use deer_algos::iql::learner::{
    IqlLearner, IqlSettings, advantage_weight, critic_loss, policy_loss, value_loss,
};
use deer_algos::iql::networks::GaussianPolicy;
use deer_algos::pex::{composite_actions, composite_weights};
use deer_core::replay::Batch;
use deer_nn::AdamSettings;
use deer_nn::autodiff::{matrix, params, plain_device, train_device, values};
use deer_nn::burn::module::Module;
use deer_nn::fixture::{Fixture, assert_close};
use deer_nn::weights::WeightsFile;
use rand::SeedableRng;

const F: usize = 3;
const A: usize = 2;
const ROWS: usize = 6;
const TOLERANCE: f32 = 1e-5;

const SETTINGS: IqlSettings = IqlSettings {
    gamma: 0.9,
    expectile: 0.7,
    beta: 3.0,
    max_weight: 1.2,
    tau: 0.05,
    critic_lr: 1e-3,
    policy_lr: 2e-3,
    policy_schedule: Some(3),
    adam: AdamSettings {
        beta1: 0.9,
        beta2: 0.999,
        eps: 1e-8,
    },
};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// A learner with the fixture's weights.
fn learner() -> IqlLearner {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut learner = IqlLearner::new(F, A, &[5, 5], SETTINGS, &mut rng);
    let w =
        WeightsFile::read_foreign_too(&fixture("iql_nets.safetensors"), "pt", "fixture").unwrap();
    let read = |prefix: &'static str| {
        let w = &w;
        move |n: &str, s: &[usize]| w.get(&format!("{prefix}.{n}"), s)
    };
    learner.policy = params::set_named(learner.policy, &mut read("policy")).unwrap();
    learner.q = params::set_named(learner.q, &mut read("q")).unwrap();
    learner.v = params::set_named(learner.v, &mut read("v")).unwrap();
    learner.q_target = params::set_named(learner.q_target, &mut read("q_target")).unwrap();
    learner
}

fn batch(data: &Fixture, i: usize) -> Batch {
    let get = |name: &str| data.values(&format!("{name}{i}")).unwrap();
    Batch {
        obs: get("obs"),
        actions: get("actions"),
        rewards: get("rewards"),
        next_obs: get("next_obs"),
        terminated: get("terminated"),
        truncated: vec![0.0; ROWS],
    }
}

#[test]
fn the_iql_losses_and_gradients_match_pytorch() {
    let data = Fixture::read(&fixture("iql_data.safetensors")).unwrap();
    let learner = learner();
    let b = batch(&data, 1);
    let device = train_device();
    let plain = plain_device();
    let x = || matrix(b.obs.clone(), ROWS, F, &device);
    let a = || matrix(b.actions.clone(), ROWS, A, &device);
    let column = |v: Vec<f32>| matrix(v, ROWS, 1, &device);

    let q_bar = values(learner.q_target.min(
        matrix(b.obs.clone(), ROWS, F, &plain),
        matrix(b.actions.clone(), ROWS, A, &plain),
    ))
    .unwrap();
    let (value, advantage) = value_loss(&learner.v, x(), column(q_bar), SETTINGS.expectile);
    let u = values(advantage).unwrap();
    assert!(u.iter().any(|&u| u < 0.0) && u.iter().any(|&u| u > 0.0));
    assert_close(
        "value loss",
        &values(value.clone()).unwrap(),
        &data.values("value_loss").unwrap(),
        TOLERANCE,
    );
    let grads = value.backward();
    data.assert_named_close(
        "grad_value.v",
        &params::named_gradients(&learner.v, &grads).unwrap(),
        TOLERANCE,
    );

    let next_v = values(
        learner
            .v
            .valid()
            .forward(matrix(b.next_obs.clone(), ROWS, F, &plain)),
    )
    .unwrap();
    let y: Vec<f32> = (0..ROWS)
        .map(|i| b.rewards[i] + 0.9 * (1.0 - b.terminated[i]) * next_v[i])
        .collect();
    let critic = critic_loss(&learner.q, x(), a(), column(y));
    assert_close(
        "critic loss",
        &values(critic.clone()).unwrap(),
        &data.values("critic_loss").unwrap(),
        TOLERANCE,
    );
    let grads = critic.backward();
    data.assert_named_close(
        "grad_critic.q",
        &params::named_gradients(&learner.q, &grads).unwrap(),
        TOLERANCE,
    );

    let w: Vec<f32> = u
        .iter()
        .map(|&u| advantage_weight(u, SETTINGS.beta, SETTINGS.max_weight))
        .collect();
    assert_eq!(w.iter().filter(|&&w| w == 1.2).count(), 2);
    let policy = policy_loss(&learner.policy, x(), a(), column(w));
    assert_close(
        "policy loss",
        &values(policy.clone()).unwrap(),
        &data.values("policy_loss").unwrap(),
        TOLERANCE,
    );
    let grads = policy.backward();
    data.assert_named_close(
        "grad_policy.policy",
        &params::named_gradients(&learner.policy, &grads).unwrap(),
        TOLERANCE,
    );
}

#[test]
fn two_iql_updates_match_pytorch() {
    let data = Fixture::read(&fixture("iql_data.safetensors")).unwrap();
    let mut learner = learner();
    let first = learner.update(&batch(&data, 1)).unwrap();
    assert_close(
        "first update's losses",
        &[first.value, first.critic, first.policy],
        &[
            data.values("value_loss").unwrap()[0],
            data.values("critic_loss").unwrap()[0],
            data.values("policy_loss").unwrap()[0],
        ],
        TOLERANCE,
    );
    learner.update(&batch(&data, 2)).unwrap();
    for (name, named) in [
        ("after.policy", params::named(&learner.policy).unwrap()),
        ("after.q", params::named(&learner.q).unwrap()),
        ("after.v", params::named(&learner.v).unwrap()),
        ("after.q_target", params::named(&learner.q_target).unwrap()),
    ] {
        data.assert_named_close(name, &named, TOLERANCE);
    }
}

#[test]
fn pex_policy_step_matches_pytorch() {
    let data = Fixture::read(&fixture("iql_data.safetensors")).unwrap();
    let learner = learner();
    let w =
        WeightsFile::read_foreign_too(&fixture("iql_nets.safetensors"), "pt", "fixture").unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let new_policy = GaussianPolicy::init(F, &[5, 5], A, &mut rng, &train_device());
    let new_policy =
        params::set_named(new_policy, &mut |n, s| w.get(&format!("new_policy.{n}"), s)).unwrap();
    let b = batch(&data, 1);
    let plain = plain_device();
    let x = || matrix(b.obs.clone(), ROWS, F, &plain);
    let (actions, second) = composite_actions(
        &learner.policy.valid(),
        &new_policy.valid(),
        &learner.q.valid(),
        x(),
        Some(&data.values("pex_eps").unwrap()),
        Some(&data.values("pex_uniforms").unwrap()),
        40.0,
    )
    .unwrap();
    let chosen = data.values("pex_chosen").unwrap();
    assert_eq!(second, chosen.iter().filter(|&&c| c > 0.5).count());
    assert!(second > 0 && second < ROWS);
    assert_close(
        "composite actions",
        &actions,
        &data.values("pex_actions").unwrap(),
        TOLERANCE,
    );
    let (_, weights) = composite_weights(
        &learner.q_target,
        &learner.v.valid(),
        x(),
        &actions,
        SETTINGS.beta,
        SETTINGS.max_weight,
    )
    .unwrap();
    assert_close(
        "weights",
        &weights,
        &data.values("pex_weights").unwrap(),
        TOLERANCE,
    );
    let device = train_device();
    let loss = policy_loss(
        &new_policy,
        matrix(b.obs.clone(), ROWS, F, &device),
        matrix(actions, ROWS, A, &device),
        matrix(weights, ROWS, 1, &device),
    );
    assert_close(
        "pex loss",
        &values(loss.clone()).unwrap(),
        &data.values("pex_loss").unwrap(),
        TOLERANCE,
    );
    data.assert_named_close(
        "grad_pex.new_policy",
        &params::named_gradients(&new_policy, &loss.backward()).unwrap(),
        TOLERANCE,
    );
}
