//! Seeded randomness for agents and encoders: the generator to keep in a checkpoint and
//! Gaussian noise drawn from it (exploration noise, reparameterised samples, target
//! policy smoothing).
//!
//! [`SeededRng`] serialises (serde) its whole state, so an agent that keeps one in its
//! checkpoint (`serde_json::to_vec(&rng)`) draws after `deer resume` exactly what it
//! would have drawn without the interruption.

use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

/// The generator deer's agents use (ChaCha8, serialisable): seed it from the context's
/// `seed`.
pub type SeededRng = rand_chacha::ChaCha8Rng;

/// A [`SeededRng`] from `seed` (e.g. `AgentContext::seed`).
pub fn seeded(seed: u64) -> SeededRng {
    SeededRng::seed_from_u64(seed)
}

/// `n` draws from the standard normal distribution `N(0, 1)`, in order (the ziggurat of
/// `rand_distr`, which SAC's reparameterisation also draws from).
pub fn standard_normal<R: Rng + ?Sized>(rng: &mut R, n: usize) -> Vec<f32> {
    (0..n).map(|_| StandardNormal.sample(rng)).collect()
}

/// `mean + std · N(0, 1)` for each pair of `mean` and `std` (`std` cycled: one value per
/// action dimension serves a whole batch of rows).
///
/// # Panics
/// If `std` is empty while `mean` is not.
pub fn gaussian<R: Rng + ?Sized>(rng: &mut R, mean: &[f32], std: &[f32]) -> Vec<f32> {
    assert!(
        mean.is_empty() || !std.is_empty(),
        "noise::gaussian: no standard deviation"
    );
    mean.iter()
        .zip(std.iter().cycle())
        .map(|(m, s)| {
            let z: f32 = StandardNormal.sample(rng);
            m + s * z
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_standard_normal_and_repeat_from_a_restored_generator() {
        let mut rng = seeded(3);
        let draws = standard_normal(&mut rng, 20_000);
        let mean = draws.iter().map(|&x| f64::from(x)).sum::<f64>() / 20_000.0;
        let var = draws
            .iter()
            .map(|&x| (f64::from(x) - mean).powi(2))
            .sum::<f64>()
            / 20_000.0;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
        // The generator's state round-trips through serde: the next draws are the same.
        let saved = serde_json::to_string(&rng).expect("serialise");
        let ahead = standard_normal(&mut rng, 5);
        let mut restored: SeededRng = serde_json::from_str(&saved).expect("deserialise");
        assert_eq!(standard_normal(&mut restored, 5), ahead);
    }

    #[test]
    fn gaussian_scales_and_shifts_each_dimension() {
        let mut a = seeded(1);
        let mut b = seeded(1);
        let noisy = gaussian(&mut a, &[1.0, -1.0, 1.0, -1.0], &[0.0, 2.0]);
        let z = standard_normal(&mut b, 4);
        assert_eq!(noisy, vec![1.0, -1.0 + 2.0 * z[1], 1.0, -1.0 + 2.0 * z[3]]);
    }
}
