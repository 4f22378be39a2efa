//! The `dcac` loss against a PyTorch implementation of the RLRD paper's equations
//! (`scripts/dcac_reference.py`), on the same networks, a batch of sub-trajectories with
//! mixed delays (backup lengths 0, 1 and 2, a drop then a fresh state, a terminal row) and
//! the same resampling noise: the backup lengths, the value target, both losses, the one
//! loss and every parameter's gradient, to 1e-5.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use std::path::{Path, PathBuf};

use deer_algos::dcac::loss::{InputShape, LossSettings, backup_lengths, losses};
use deer_algos::dcac::networks::DcacNets;
use deer_algos::dcac::replay::WindowBatch;
use deer_nn::autodiff::{params, train_device, values};
use deer_nn::burn::module::Module;
use deer_nn::fixture::{Fixture, assert_close};
use deer_nn::weights::WeightsFile;
use rand::SeedableRng;

const SHAPE: InputShape = InputShape {
    state_dim: 2,
    action_dim: 2,
    slots: 3,
};
const TOLERANCE: f32 = 1e-5;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn batch(data: &Fixture) -> WindowBatch {
    let (shape, inputs) = data.get("inputs").unwrap();
    let (rows, l) = (shape[0], shape[1] - 1);
    let ints = |name: &str| -> Vec<usize> {
        data.values(name)
            .unwrap()
            .iter()
            .map(|v| *v as usize)
            .collect()
    };
    WindowBatch {
        rows,
        steps: l,
        inputs,
        rewards: data.values("rewards").unwrap(),
        ages: ints("ages").iter().map(|&a| a as u64).collect(),
        delays: ints("delays"),
        lengths: ints("lengths"),
        terminated: data
            .values("terminated")
            .unwrap()
            .iter()
            .map(|v| *v > 0.5)
            .collect(),
    }
}

#[test]
fn the_dcac_loss_matches_pytorch() {
    let data = Fixture::read(&fixture("dcac_data.safetensors")).unwrap();
    let read = |file: &str| WeightsFile::read_foreign_too(&fixture(file), "pt", "fixture").unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let nets = DcacNets::init(
        SHAPE.width(),
        SHAPE.action_dim,
        &[6, 6],
        &mut rng,
        &train_device(),
    );
    let w = read("dcac_nets.safetensors");
    let nets = params::set_named(nets, &mut |n, s| w.get(n, s)).unwrap();
    let w = read("dcac_targets.safetensors");
    let targets = params::set_named(nets.critics.valid(), &mut |n, s| w.get(n, s)).unwrap();

    let batch = batch(&data);
    let backups = backup_lengths(&batch).unwrap();
    let expected: Vec<usize> = data
        .values("backups")
        .unwrap()
        .iter()
        .map(|v| *v as usize)
        .collect();
    assert_eq!(backups, expected);
    let settings = LossSettings {
        gamma: 0.9,
        reward_scale: 5.0,
        entropy_scale: 1.0,
        actor_weight: 0.2,
    };
    let noise = data.values("noise").unwrap();
    let terms = losses(&nets, &targets, &batch, &backups, &noise, &SHAPE, &settings).unwrap();
    let scalar = |t| values(t).unwrap();
    assert_close(
        "target",
        &scalar(terms.target),
        &data.values("target").unwrap(),
        TOLERANCE,
    );
    assert_close(
        "critic loss",
        &values(terms.critic).unwrap(),
        &data.values("critic_loss").unwrap(),
        TOLERANCE,
    );
    assert_close(
        "actor loss",
        &values(terms.actor).unwrap(),
        &data.values("actor_loss").unwrap(),
        TOLERANCE,
    );
    let total = terms.total;
    assert_close(
        "total loss",
        &values(total.clone()).unwrap(),
        &data.values("total_loss").unwrap(),
        TOLERANCE,
    );
    let named = params::named_gradients(&nets, &total.backward()).unwrap();
    data.assert_named_close("grad", &named, TOLERANCE);
}
