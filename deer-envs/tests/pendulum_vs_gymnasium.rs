//! Native Pendulum against gymnasium's own Pendulum-v1, bit for bit: the fixture holds
//! gymnasium's observations and rewards from set states under random (partly
//! out-of-bounds) actions; `scripts/pendulum_fixture.py` regenerates it.
//!
//! NumPy's scalar `x**2` goes through the C library's `pow`, and so does the port: the
//! fixture was made with glibc on x86-64, and a libm that rounds `pow` differently (musl,
//! another OS) may differ in the last bit of a reward.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use deer_core::Env;
use deer_envs::Pendulum;

const FIXTURE: &str = include_str!("fixtures/pendulum_gymnasium.txt");

#[test]
fn matches_gymnasium_bit_for_bit() {
    let mut env = Pendulum::new(10.0);
    let mut steps = 0;
    for (n, line) in FIXTURE
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.starts_with('#'))
    {
        let fields: Vec<u64> = line[2..].split(' ').map(|f| f.parse().unwrap()).collect();
        if line.starts_with('S') {
            env.set_state(f64::from_bits(fields[0]), f64::from_bits(fields[1]));
            continue;
        }
        let action = f32::from_bits(fields[0] as u32);
        let want_obs: Vec<f64> = fields[1..4]
            .iter()
            .map(|&b| f64::from(f32::from_bits(b as u32)))
            .collect();
        let step = env.step(&[action]).unwrap();
        assert_eq!(step.obs, want_obs, "observation, fixture line {}", n + 1);
        assert_eq!(
            step.reward.to_bits(),
            fields[4],
            "reward {} vs gymnasium {}, fixture line {}",
            step.reward,
            f64::from_bits(fields[4]),
            n + 1
        );
        steps += 1;
    }
    assert_eq!(steps, 2000);
}
