//! SAC's spec as a user meets it: every field checked with its name, the memory it implies
//! estimated, spaces it cannot learn on refused instead of panicking.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use deer_algos::sac::SacSpec;
use deer_core::{AgentContext, AgentSpec, BoxSpace};

fn context(obs_dim: usize, action_dim: usize) -> AgentContext {
    AgentContext::new(
        obs_dim,
        BoxSpace::uniform(-1.0, 1.0, action_dim).unwrap(),
        0,
        0,
    )
}

#[test]
fn bad_fields_are_named_and_the_defaults_pass() {
    SacSpec::default().validate().unwrap();
    for (spec, expected) in [
        (
            SacSpec {
                buffer_size: usize::MAX,
                ..SacSpec::default()
            },
            "sac: buffer_size = 18446744073709551615 must be between 1 and 4294967296",
        ),
        (
            SacSpec {
                hidden: vec![256, 0],
                ..SacSpec::default()
            },
            "sac: hidden width = 0 must be between 1 and 65536",
        ),
        (
            SacSpec {
                tau: f64::NAN,
                ..SacSpec::default()
            },
            "sac: tau = NaN must be a finite number in [0, 1]",
        ),
        (
            SacSpec {
                q_lr: 1e39,
                ..SacSpec::default()
            },
            "sac: q_lr = 1e39 must be a finite number in [0, 1]",
        ),
    ] {
        assert_eq!(spec.validate().unwrap_err().to_string(), expected);
    }
    let mut spec = SacSpec::default();
    spec.adam.beta2 = 1.0;
    let e = spec.validate().unwrap_err().to_string();
    assert_eq!(e, "sac: adam.beta2 = 1.0 must be a finite number in [0, 1)");
}

#[test]
fn the_memory_estimate_is_dominated_by_the_replay_buffer() {
    // HalfCheetah with CleanRL's defaults: 1e6 × (2·17 + 6 + 1) f32 + 2 flag bytes.
    let estimate = SacSpec::default().memory(&context(17, 6));
    let buffer = 1_000_000 * ((2 * 17 + 6 + 1) * 4 + 2);
    assert!(estimate.total() > buffer && estimate.total() < buffer + 20_000_000);
    assert_eq!(estimate.parts()[0].1, buffer);
}

#[test]
fn an_empty_observation_or_action_space_is_a_spec_error() {
    for (obs, act) in [(0, 1), (3, 0)] {
        let e = SacSpec::default().build(&context(obs, act)).err().unwrap();
        assert!(e.is_usage(), "{e}");
        assert!(
            e.to_string()
                .contains("needs at least one input and one action"),
            "{e}"
        );
    }
}
