//! The delayed process against the paper: its appendix example, the RDDMDP's
//! invariants as properties, and the law of the delay.

#![allow(clippy::unwrap_used)] // tests fail loudly on purpose

use std::collections::VecDeque;

use deer_core::delay::{ConstantDelay, RandomDropping};
use deer_core::index_env::IndexEnv;
use deer_core::trace::{InfoComposition, TraceRow, delay_trace};
use deer_core::{BoxSpace, DelayEvent, DelayModel, DelayedEnv, Env, FillPolicy, InfoState, Step};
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
    let rows: Vec<TraceRow> = delay_trace(
        scripted(1, 1, &[true, true, false, false]),
        FillPolicy::Random,
        5,
        0,
    )
    .unwrap()
    .collect::<Result<_, _>>()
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

/// IndexEnv with rewards `t + 100`, so that `r_0` is not mistaken for "no reward".
struct RewardOffset(IndexEnv);

impl Env for RewardOffset {
    fn observation_space(&self) -> &BoxSpace {
        self.0.observation_space()
    }
    fn action_space(&self) -> &BoxSpace {
        self.0.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> deer_core::Result<Vec<f64>> {
        self.0.reset(seed)
    }
    fn step(&mut self, action: &[f32]) -> deer_core::Result<Step> {
        let mut step = self.0.step(action)?;
        step.reward += 100.0;
        Ok(step)
    }
}

#[test]
fn traces_stream_in_constant_memory() {
    let model = Box::new(RandomDropping::new(2, 2, 0.4).unwrap());
    let rows = delay_trace(model, FillPolicy::Zeros, u64::MAX, 0).unwrap();
    let first: Vec<TraceRow> = rows.take(4).collect::<Result<_, _>>().unwrap();
    assert_eq!(first.len(), 4);
    assert!(first[0].fill && first[1].fill && !first[2].fill);
}

/// The same example seen by an agent: the states and actions themselves, and the
/// delayed rewards of the paper's equation: `r_t = r_{t-d_I}` when `i_t` brought a new
/// state, the previous `r_{t-1}` repeated otherwise.
#[test]
fn appendix_example_states_actions_and_rewards() {
    let mut env = DelayedEnv::new(
        Box::new(RewardOffset(IndexEnv::new(1))),
        scripted(1, 1, &[true, true, false, false]),
        FillPolicy::Zeros,
        0,
    )
    .unwrap();
    let i1 = env.reset(None).unwrap();
    assert_eq!(
        (i1.state.clone(), i1.actions.clone()),
        (vec![0.0], vec![0.0])
    );
    let mut seen = Vec::new();
    for t in 1..=4u64 {
        let out = env.step(&[t as f32 * 10.0]).unwrap();
        seen.push((out.info.state.clone(), out.info.actions.clone(), out.reward));
    }
    assert_eq!(
        seen,
        vec![
            // a_1 on (s_0, a_0): s_0 arrived at t=1, so r_1 = r_0.
            (vec![0.0], vec![0.0, 10.0], 100.0), // i_2 = (s_0, a_0, a_1)
            // a_2 on i_2: nothing arrived, r_2 = r_1 = r_0.
            (vec![0.0], vec![10.0, 20.0], 100.0), // i_3 = (s_0, a_1, a_2): the window slid
            // a_3 on i_3: nothing arrived, r_3 = r_0 again.
            (vec![3.0], vec![30.0], 100.0), // i_4 = (s_3, a_3)
            // a_4 on i_4: s_3 arrived at t=4, so r_4 = r_3.
            (vec![4.0], vec![40.0], 103.0), // i_5 = (s_4, a_4)
        ]
    );
}

type Rollout = Vec<(InfoState, Option<u64>, f64)>;

/// Runs `steps` agent steps of random actions on an IndexEnv (reward = t); returns each
/// information state `i_t` with the index of the state that arrived with it and the
/// delayed reward of the step taken on it, and every action taken (fill included).
fn rollout(model: Box<dyn DelayModel>, seed: u64, steps: usize) -> (Rollout, Vec<Vec<f32>>) {
    let mut env =
        DelayedEnv::new(Box::new(IndexEnv::new(2)), model, FillPolicy::Random, seed).unwrap();
    let mut info = env.reset(Some(seed)).unwrap();
    let mut taken: Vec<Vec<f32>> = info.actions().map(<[f32]>::to_vec).collect();
    let mut received = Some(0);
    let mut out = Vec::new();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xabc);
    for _ in 0..steps {
        let a = vec![rng.random::<f32>(), rng.random::<f32>()];
        let step = env.step(&a).unwrap();
        taken.push(a);
        out.push((info, received, step.reward));
        info = step.info;
        received = step.received;
    }
    (out, taken)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// z stays in [d_I, d_I + d_M]; a received state is always s_{t-d_I}; the held
    /// state is the one received; the actions are exactly the last z taken; the reward
    /// is r_j on receipt of s_j (the index env rewards step j with j) and repeated
    /// otherwise.
    #[test]
    fn random_dropping_invariants(
        d_i in 0usize..5, d_m in 1usize..5, mu in 0.05f64..0.95, seed in any::<u64>()
    ) {
        let model = Box::new(RandomDropping::new(d_i, d_m, mu).unwrap());
        let (infos, taken) = rollout(model, seed, 300);
        let fills = &taken[..d_i];
        prop_assert!(fills.iter().flatten().all(|a| (-1.0..=1.0).contains(a)), "fills in bounds");
        prop_assert!(d_i == 0 || fills.iter().flatten().any(|a| *a != 0.0), "random fills");
        let mut prev: Option<(&InfoState, f64)> = None;
        for (info, received, reward) in &infos {
            let (t, z) = (info.time, info.delay());
            prop_assert!(d_i <= z && z <= d_i + d_m, "z = {} at t = {}", z, t);
            match received {
                Some(j) => {
                    prop_assert_eq!(*j, t - d_i as u64, "a received state is s_(t-d_I)");
                    prop_assert_eq!(info.state_time, *j);
                    prop_assert_eq!(*reward, *j as f64, "r_t = r_(t-d_I) on receipt");
                }
                None => {
                    let (prev_info, prev_reward) = prev.unwrap();
                    prop_assert_eq!(info.state_time, prev_info.state_time, "a drop keeps the state");
                    prop_assert_eq!(*reward, prev_reward, "a drop repeats the reward");
                }
            }
            prop_assert_eq!(&info.state, &vec![info.state_time as f32]);
            if z < d_i + d_m {
                prop_assert_eq!(info.state_time, t - z as u64, "contiguous below the cap");
            }
            let expected: Vec<f32> = taken[(t as usize - z)..t as usize].concat();
            prop_assert_eq!(&info.actions, &expected, "the actions are exactly those taken");
            prev = Some((info, *reward));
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
    )
    .unwrap();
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
    )
    .unwrap();
    let err = env.reset(None).unwrap_err();
    assert!(
        err.is_usage() && err.to_string().contains("initial fill of 3 actions"),
        "{err}"
    );
}

#[test]
fn wrong_action_length_is_an_error() {
    let mut env = DelayedEnv::new(
        Box::new(IndexEnv::new(2)),
        Box::new(ConstantDelay { delay: 1 }),
        FillPolicy::Zeros,
        0,
    )
    .unwrap();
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
