//! The delayed process against the paper: its appendix example, the RDDMDP's
//! invariants as properties, and the law of the delay.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use std::collections::VecDeque;

use deer_core::delay::{ConstantDelay, RandomDropping};
use deer_core::index_env::IndexEnv;
use deer_core::trace::{InfoComposition, TraceRow, delay_trace};
use deer_core::{DelayEvent, DelayModel, DelayedEnv, FillPolicy, InfoState};
use proptest::prelude::*;
use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Random dropping with the drop draws `omega_t` scripted, one per step after the reset.
struct ScriptedDrops {
    model: RandomDropping,
    drops: VecDeque<bool>,
}

impl DelayModel for ScriptedDrops {
    fn max_delay(&self) -> usize {
        self.model.max_delay()
    }
    fn reset(&mut self, rng: &mut dyn RngCore) -> usize {
        self.model.reset(rng)
    }
    fn next(&mut self, _z: usize, _rng: &mut dyn RngCore) -> DelayEvent {
        let dropped = self.drops.pop_front().expect("enough scripted draws");
        self.model.event(dropped)
    }
}

fn scripted(d_i: usize, d_m: usize, drops: &[bool]) -> Box<dyn DelayModel> {
    Box::new(ScriptedDrops {
        model: RandomDropping::new(d_i, d_m, 0.5).unwrap(),
        drops: drops.iter().copied().collect(),
    })
}

fn row(t: u64, z: usize, received: Option<u64>, info: Option<(u64, &[u64])>) -> TraceRow {
    TraceRow {
        t,
        z,
        received,
        info: info.map(|(state, actions)| InfoComposition {
            state,
            actions: actions.to_vec(),
        }),
        fill: info.is_none(),
    }
}

/// The appendix table "Process of decision-making in delayed environment"
/// (d_I = 1, d_M = 1): observations None, s_0, None, None, s_3; z = 1, 1, 2, 2, 1;
/// information states None, (s_0, a_0), (s_0, a_0, a_1), (s_0, a_1, a_2), (s_3, a_3).
#[test]
fn reproduces_the_appendix_example_table() {
    let rows = delay_trace(
        scripted(1, 1, &[true, true, false, false]),
        FillPolicy::Random,
        5,
        0,
    )
    .unwrap();
    let expected = vec![
        row(0, 1, None, None),
        row(1, 1, Some(0), Some((0, &[0]))),
        row(2, 2, None, Some((0, &[0, 1]))),
        row(3, 2, None, Some((0, &[1, 2]))),
        row(4, 1, Some(3), Some((3, &[3]))),
    ];
    assert_eq!(rows, expected);
}

/// The same example seen by an agent: the states and actions themselves, and the
/// delayed rewards (`r_{t-d_I}` when received, the previous one repeated on a drop).
#[test]
fn appendix_example_states_actions_and_rewards() {
    let mut env = DelayedEnv::new(
        Box::new(IndexEnv::new(1)),
        scripted(1, 1, &[true, true, false]),
        FillPolicy::Zeros,
        0,
    );
    let i1 = env.reset(None).unwrap();
    assert_eq!(
        (i1.state.clone(), i1.actions.clone()),
        (vec![0.0], vec![0.0])
    );
    let mut seen = Vec::new();
    for t in 1..=3u64 {
        let out = env.step(&[t as f32 * 10.0]).unwrap();
        seen.push((out.info.state.clone(), out.info.actions.clone(), out.reward));
    }
    assert_eq!(
        seen,
        vec![
            (vec![0.0], vec![0.0, 10.0], 0.0), // t=2: (s_0, a_0, a_1), nothing arrived yet
            (vec![0.0], vec![10.0, 20.0], 0.0), // t=3: (s_0, a_1, a_2), the window slid
            (vec![3.0], vec![30.0], 2.0),      // t=4: (s_3, a_3) with r_2
        ]
    );
}

/// Runs `steps` agent steps of random actions; returns every info state with the
/// delayed reward and received index of the step that produced it, and the actions taken
/// (by env time, fill included).
type Rollout = (Vec<(InfoState, f64, Option<u64>)>, Vec<Vec<f32>>);

fn rollout(model: Box<dyn DelayModel>, seed: u64, steps: usize) -> Rollout {
    let mut env = DelayedEnv::new(Box::new(IndexEnv::new(2)), model, FillPolicy::Random, seed);
    let first = env.reset(Some(seed)).unwrap();
    let mut taken: Vec<Vec<f32>> = first.actions().map(<[f32]>::to_vec).collect();
    let mut out = vec![(first, 0.0, Some(0))];
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xabc);
    for _ in 0..steps {
        let a = vec![rng.random::<f32>(), rng.random::<f32>()];
        let step = env.step(&a).unwrap();
        taken.push(a);
        out.push((step.info, step.reward, step.received));
    }
    (out, taken)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// z stays in [d_I, d_I + d_M]; a received state is always s_{t-d_I}; the held
    /// state is the one received; the actions are exactly the last z taken; the reward
    /// is r_{j-1} on receipt of s_j and repeated otherwise.
    #[test]
    fn random_dropping_invariants(
        d_i in 0usize..5, d_m in 1usize..5, mu in 0.05f64..0.95, seed in any::<u64>()
    ) {
        let model = Box::new(RandomDropping::new(d_i, d_m, mu).unwrap());
        let (infos, taken) = rollout(model, seed, 300);
        let mut prev_reward = 0.0;
        for (info, reward, received) in &infos {
            let (t, z) = (info.time, info.delay());
            prop_assert!(d_i <= z && z <= d_i + d_m, "z = {} at t = {}", z, t);
            if let Some(j) = received {
                prop_assert_eq!(*j, t - d_i as u64);
                prop_assert_eq!(info.state_time, *j);
                if *j > 0 {
                    prop_assert_eq!(*reward, (*j - 1) as f64);
                }
            } else {
                prop_assert_eq!(*reward, prev_reward);
            }
            prop_assert_eq!(&info.state, &vec![info.state_time as f32]);
            if z < d_i + d_m {
                prop_assert_eq!(info.state_time, t - z as u64, "contiguous below the cap");
            }
            let expected: Vec<f32> = taken[(t as usize - z)..t as usize].concat();
            prop_assert_eq!(&info.actions, &expected);
            prev_reward = *reward;
        }
    }

    /// With mu = 0 random dropping is the constant delay d_I, draw for draw.
    #[test]
    fn mu_zero_equals_constant_delay(d in 0usize..8, seed in any::<u64>()) {
        let dropping = rollout(Box::new(RandomDropping::new(d, 0, 0.0).unwrap()), seed, 200);
        let constant = rollout(Box::new(ConstantDelay { delay: d }), seed, 200);
        prop_assert_eq!(dropping, constant);
    }
}

/// Over a long run the empirical law of z matches the Markov chain's stationary law
/// (1-mu) mu^k below the cap and mu^{d_M} at it, and a drop below the cap has
/// probability mu.
#[test]
fn empirical_law_of_z_matches_the_markov_chain() {
    for (d_i, d_m, mu) in [(1, 1, 0.2), (2, 4, 0.4), (1, 3, 0.6), (0, 2, 0.5)] {
        let model = RandomDropping::new(d_i, d_m, mu).unwrap();
        let expected = model.stationary_distribution();
        let n = 200_000;
        let (infos, _) = rollout(Box::new(model), 7, n);
        let mut counts = vec![0usize; d_m + 1];
        let (mut below_cap, mut grew) = (0usize, 0usize);
        for pair in infos.windows(2) {
            let (z0, z1) = (pair[0].0.delay(), pair[1].0.delay());
            counts[z1 - d_i] += 1;
            if z0 < d_i + d_m {
                below_cap += 1;
                grew += usize::from(z1 == z0 + 1);
            }
        }
        for (k, (&c, &p)) in counts.iter().zip(&expected).enumerate() {
            let freq = c as f64 / n as f64;
            // 5 standard errors of a binomial proportion.
            let tol = 5.0 * (p * (1.0 - p) / n as f64).sqrt();
            assert!(
                (freq - p).abs() <= tol,
                "d_I={d_i} d_M={d_m} mu={mu}: P(z={}) = {freq:.4}, chain says {p:.4}",
                d_i + k
            );
        }
        let p_grow = grew as f64 / below_cap as f64;
        let tol = 5.0 * (mu * (1.0 - mu) / below_cap as f64).sqrt();
        assert!((p_grow - mu).abs() <= tol, "P(drop) = {p_grow}, mu = {mu}");
    }
}

/// The episode ends on the env's own step; the info state is the one emitted at that
/// step; the true return counts every env reward, the fill's included.
#[test]
fn episode_end_is_not_delayed() {
    let env = IndexEnv::new(1).terminating_at(10);
    let mut env = DelayedEnv::new(
        Box::new(env),
        Box::new(ConstantDelay { delay: 3 }),
        FillPolicy::Zeros,
        0,
    );
    let mut info = env.reset(None).unwrap();
    assert_eq!(info.time, 3);
    let mut steps = 0;
    let last = loop {
        let out = env.step(&[info.time as f32]).unwrap();
        steps += 1;
        if out.done() {
            break out;
        }
        info = out.info;
    };
    assert_eq!(steps, 7, "agent acts at t = 3..=9");
    assert!(last.terminated && !last.truncated);
    assert_eq!(last.info.state_time, 7);
    assert_eq!(last.info.actions, vec![7.0, 8.0, 9.0]);
    assert_eq!(env.episode_return(), (0..10).sum::<u64>() as f64);
    assert_eq!(env.episode_env_steps(), 10);
    let err = env.step(&[0.0]).unwrap_err();
    assert!(err.to_string().contains("call reset"), "{err}");
    assert_eq!(env.reset(None).unwrap().time, 3);
}

#[test]
fn an_env_that_ends_during_every_fill_is_an_error_not_a_hang() {
    let env = IndexEnv::new(1).terminating_at(2);
    let mut env = DelayedEnv::new(
        Box::new(env),
        Box::new(ConstantDelay { delay: 3 }),
        FillPolicy::Zeros,
        0,
    );
    let err = env.reset(None).unwrap_err();
    assert!(err.to_string().contains("initial action fill"), "{err}");
}

#[test]
fn wrong_action_length_is_an_error() {
    let mut env = DelayedEnv::new(
        Box::new(IndexEnv::new(2)),
        Box::new(ConstantDelay { delay: 1 }),
        FillPolicy::Zeros,
        0,
    );
    env.reset(None).unwrap();
    let err = env.step(&[0.0]).unwrap_err();
    assert!(
        err.to_string()
            .contains("action has 1 elements but its space has 2"),
        "{err}"
    );
    assert!(
        env.step(&[0.0, 0.0]).is_ok(),
        "a bad action does not end the episode"
    );
}
