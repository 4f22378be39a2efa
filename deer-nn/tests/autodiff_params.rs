//! The autodiff path's helpers for plugin authors: a seeded initialisation of any burn
//! layer (`params::draw_uniform`, here on burn's own `Conv1d`, whose `init` draws from
//! burn's global generator) and the check that every parameter receives a gradient
//! (`params::without_gradient`).

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use burn::nn::conv::Conv1dConfig;
use deer_nn::autodiff::{TwinQ, matrix, params, plain_device, train_device, values};
use deer_nn::burn;
use deer_nn::init::linear_bound;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[test]
fn any_burn_layer_is_drawn_from_a_seed() {
    let device = plain_device();
    let (channels_in, kernel) = (2, 4);
    let conv = || Conv1dConfig::new(channels_in, 3, kernel).init(&device);
    let seeded = |seed: u64| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // PyTorch's default for a convolution: uniform in ±1/sqrt(in · kernel).
        let mut bound = |_: &str, _: &[usize]| linear_bound(channels_in * kernel);
        params::named(&params::draw_uniform(conv(), &mut rng, &mut bound).unwrap()).unwrap()
    };
    let (a, b, c) = (seeded(5), seeded(5), seeded(6));
    assert_eq!(a, b, "one seed, one layer");
    assert_ne!(a, c, "another seed, another layer");
    let names: Vec<&str> = a.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names, ["weight", "bias"]);
    let most = linear_bound(channels_in * kernel);
    assert!(a.iter().all(|t| t.values.iter().all(|v| v.abs() <= most)));
}

#[test]
fn a_parameter_the_loss_does_not_reach_is_named() {
    let device = train_device();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let q = TwinQ::init(3, &[4], 1, &mut rng, &device);
    let x = matrix(vec![0.5, -1.0, 0.2, 0.1, 0.3, -0.7], 2, 3, &device);
    let a = matrix(vec![0.4, -0.2], 2, 1, &device);
    let (q1, _) = q.both(x.clone(), a.clone());
    // Only Q_1 in the loss: Q_2's weights and biases get no gradient.
    let grads = q1.clone().sum().backward();
    let missing = params::without_gradient(&q, &grads).unwrap();
    assert!(!missing.is_empty());
    assert!(
        missing.iter().all(|name| name.starts_with("q2.")),
        "{missing:?}"
    );
    // burn keeps no graph after a backward pass: the forward pass again, both in the loss.
    let (q1, q2) = q.both(x.clone(), a.clone());
    let grads = (q1 + q2).sum().backward();
    assert_eq!(
        params::without_gradient(&q, &grads).unwrap(),
        Vec::<String>::new()
    );
    assert!(values(q.min(x, a)).unwrap().iter().all(|v| v.is_finite()));
}
