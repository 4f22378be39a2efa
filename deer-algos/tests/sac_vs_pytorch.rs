//! deer's SAC update against PyTorch's (CleanRL's), on the same weights, batch and noise:
//! losses, gradients, and the weights after one update (Adam steps, α tuning, Polyak).
//! The fixtures come from `scripts/sac_reference.py`.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use std::path::{Path, PathBuf};

use burn::prelude::*;
use deer_algos::sac::update::{MinibatchTensors, Noise, actor_loss, critic_losses, update_on};
use deer_algos::{Sac, SacSpec};
use deer_core::{AgentContext, BoxSpace};
use deer_encoders::nn::Mlp;
use deer_encoders::nn::store;
use deer_encoders::nn::tensor::{matrix, plain_device, train_device, values};
use safetensors::SafeTensors;

const OBS: usize = 5;
const ACT: usize = 2;
const BATCH: usize = 16;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

/// The fixture's tensors by name, as (shape, values).
struct Data {
    bytes: Vec<u8>,
}

impl Data {
    fn load() -> Self {
        Self {
            bytes: std::fs::read(fixtures().join("data.safetensors")).unwrap(),
        }
    }

    fn get(&self, name: &str) -> (Vec<usize>, Vec<f32>) {
        let tensors = SafeTensors::deserialize(&self.bytes).unwrap();
        let view = tensors
            .tensor(name)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let values = view
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        (view.shape().to_vec(), values)
    }

    fn matrix(&self, name: &str, device: &Device) -> Tensor<2> {
        let (shape, v) = self.get(name);
        matrix(v, shape[0], shape[1], device)
    }

    fn scalar(&self, name: &str) -> f32 {
        self.get(name).1[0]
    }

    fn batch(&self) -> MinibatchTensors {
        let d = train_device();
        MinibatchTensors {
            obs: self.matrix("obs", &d),
            actions: self.matrix("actions", &d),
            rewards: self.matrix("rewards", &d),
            next_obs: self.matrix("next_obs", &d),
            terminated: self.matrix("terminated", &d),
        }
    }
}

/// A SAC with the fixture's shapes and PyTorch's initial weights.
fn sac() -> Sac {
    let spec = SacSpec {
        hidden: vec![32, 32],
        batch_size: BATCH,
        learning_starts: 1,
        ..SacSpec::default()
    };
    let space = BoxSpace::uniform(-2.0, 2.0, ACT).unwrap();
    let mut sac = Sac::new(spec, &AgentContext::new(OBS, space, 0, 0)).unwrap();
    store::load(sac.actor_mut(), &fixtures().join("actor.safetensors")).unwrap();
    store::load(sac.critic_mut(), &fixtures().join("critic.safetensors")).unwrap();
    sac.sync_copies();
    sac
}

/// `(name, weight, bias)` of every layer, names as PyTorch's.
fn layers<'a>(prefix: &str, mlp: &'a Mlp) -> Vec<(String, &'a burn::nn::Linear)> {
    mlp.layers
        .iter()
        .enumerate()
        .map(|(i, l)| (format!("{prefix}.layers.{i}"), l))
        .collect()
}

/// PyTorch's `[out, in]` weight as burn's `[in, out]`.
fn transpose(shape: &[usize], v: &[f32]) -> Vec<f32> {
    let (rows, cols) = (shape[0], shape[1]);
    (0..cols)
        .flat_map(|c| (0..rows).map(move |r| v[r * cols + c]))
        .collect()
}

fn assert_close(what: &str, ours: &[f32], theirs: &[f32]) {
    assert_eq!(ours.len(), theirs.len(), "{what}: lengths");
    let worst = ours
        .iter()
        .zip(theirs)
        .map(|(a, b)| (a - b).abs() / b.abs().max(1.0))
        .fold(0.0f32, f32::max);
    assert!(worst <= 1e-5, "{what}: largest scaled difference {worst:e}");
}

/// Compares each layer's weight and bias (or their gradients) with the fixture's `key.*`.
fn compare_layers(
    data: &Data,
    key: &str,
    named: Vec<(String, &burn::nn::Linear)>,
    read: impl Fn(&burn::nn::Linear) -> (Vec<f32>, Vec<f32>),
) {
    for (name, layer) in named {
        let (w, b) = read(layer);
        let (shape, expected_w) = data.get(&format!("{key}.{name}.weight"));
        assert_close(
            &format!("{key}.{name}.weight"),
            &w,
            &transpose(&shape, &expected_w),
        );
        let (_, expected_b) = data.get(&format!("{key}.{name}.bias"));
        assert_close(&format!("{key}.{name}.bias"), &b, &expected_b);
    }
}

fn critic_layers(sac: &mut Sac) -> Vec<(String, &burn::nn::Linear)> {
    let critic = sac.critic_mut();
    let mut all = layers("q1", &critic.q1);
    all.extend(layers("q2", &critic.q2));
    all
}

#[test]
fn critic_losses_and_gradients_match_pytorch() {
    let data = Data::load();
    let mut sac = sac();
    let batch = data.batch();
    let (qf1, qf2) = critic_losses(&sac, &batch, data.matrix("noise_next", &plain_device()));
    assert_close(
        "qf1",
        &values(qf1.clone()).unwrap(),
        &[data.scalar("expected.qf1_loss")],
    );
    assert_close(
        "qf2",
        &values(qf2.clone()).unwrap(),
        &[data.scalar("expected.qf2_loss")],
    );
    let grads = (qf1 + qf2).backward();
    let grad = |t: Tensor<2>| values(t.grad(&grads).unwrap()).unwrap();
    let grad1 = |t: Tensor<1>| values(t.grad(&grads).unwrap()).unwrap();
    compare_layers(
        &data,
        "expected.critic_grad",
        critic_layers(&mut sac),
        |l| (grad(l.weight.val()), grad1(l.bias.as_ref().unwrap().val())),
    );
}

#[test]
fn actor_loss_and_gradients_match_pytorch() {
    let data = Data::load();
    let mut sac = sac();
    let obs = data.matrix("obs", &train_device());
    let loss = actor_loss(&sac, obs, data.matrix("noise_actor_0", &train_device())).unwrap();
    assert_close(
        "actor loss",
        &[loss.value],
        &[data.scalar("expected.initial_actor_loss")],
    );
    let grads = loss.surrogate.backward();
    let grad = |t: Tensor<2>| values(t.grad(&grads).unwrap()).unwrap();
    let grad1 = |t: Tensor<1>| values(t.grad(&grads).unwrap()).unwrap();
    let actor = sac.actor_mut();
    let mut named = layers("trunk", &actor.trunk);
    named.extend(layers("mean", &actor.mean));
    named.extend(layers("log_std", &actor.log_std));
    compare_layers(&data, "expected.initial_actor_grad", named, |l| {
        (grad(l.weight.val()), grad1(l.bias.as_ref().unwrap().val()))
    });
}

#[test]
fn one_full_update_matches_pytorch() {
    let data = Data::load();
    let mut sac = sac();
    let noise = Noise {
        next: data.matrix("noise_next", &plain_device()),
        actor_steps: (0..2)
            .map(|i| {
                (
                    data.matrix(&format!("noise_actor_{i}"), &train_device()),
                    data.matrix(&format!("noise_alpha_{i}"), &plain_device()),
                )
            })
            .collect(),
    };
    let losses = update_on(&mut sac, data.batch(), noise).unwrap();
    assert_close("qf1", &[losses.qf1], &[data.scalar("expected.qf1_loss")]);
    assert_close(
        "actor",
        &[losses.actor.unwrap()],
        &[data.scalar("expected.actor_loss")],
    );
    assert_close(
        "alpha loss",
        &[losses.alpha.unwrap()],
        &[data.scalar("expected.alpha_loss")],
    );
    assert_close(
        "log alpha",
        &[sac.alpha().ln() as f32],
        &[data.scalar("expected.log_alpha")],
    );
    let read = |l: &burn::nn::Linear| {
        (
            values(l.weight.val()).unwrap(),
            values(l.bias.as_ref().unwrap().val()).unwrap(),
        )
    };
    compare_layers(
        &data,
        "expected.critic_after",
        critic_layers(&mut sac),
        read,
    );
    let actor = sac.actor_mut();
    let mut named = layers("trunk", &actor.trunk);
    named.extend(layers("mean", &actor.mean));
    named.extend(layers("log_std", &actor.log_std));
    compare_layers(&data, "expected.actor_after", named, read);

    // The actor step used a frozen copy of the critics: the critics themselves must still
    // learn (burn can freeze the original along with a copy).
    let (qf1, qf2) = critic_losses(
        &sac,
        &data.batch(),
        data.matrix("noise_next", &plain_device()),
    );
    let grads = (qf1 + qf2).backward();
    for (name, layer) in critic_layers(&mut sac) {
        assert!(
            layer.weight.val().grad(&grads).is_some(),
            "{name}.weight has no gradient"
        );
    }
}
