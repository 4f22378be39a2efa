//! The `markov` delay model: the delay jumps between values along a Markov chain.

use deer::{DelayEvent, DelayModel, DelaySpec, Error, Result};
use rand::{Rng, RngCore};
use serde::{Deserialize, Serialize};

/// A delay that follows a Markov chain: from delay `delays[i]` the next step's delay is
/// `delays[k]` with probability `transitions[i][k]`. A delay that would deliver a state
/// older than the one held counts as a drop (deer then keeps the held state).
///
/// ```toml
/// [delay]
/// type = "markov"
/// delays = [1, 2, 4]
/// transitions = [[0.8, 0.2, 0.0], [0.3, 0.5, 0.2], [0.1, 0.4, 0.5]]
/// initial = 0
/// ```
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkovDelaySpec {
    /// The delays the chain moves between.
    pub delays: Vec<usize>,
    /// Row-stochastic transition matrix, one row and column per delay.
    pub transitions: Vec<Vec<f64>>,
    /// Index into `delays` of each episode's initial delay (default 0).
    #[serde(default)]
    pub initial: usize,
}

#[typetag::serde(name = "markov")]
impl DelaySpec for MarkovDelaySpec {
    // Called by `deer check` and every run before anything is built.
    fn validate(&self) -> Result<()> {
        let n = self.delays.len();
        if n == 0 {
            return Err(Error::spec("markov: `delays` must not be empty"));
        }
        if self.transitions.len() != n || self.transitions.iter().any(|row| row.len() != n) {
            return Err(Error::spec(format!(
                "markov: `transitions` must be {n}×{n}, one row and column per delay"
            )));
        }
        for (i, row) in self.transitions.iter().enumerate() {
            let sum: f64 = row.iter().sum();
            if row.iter().any(|p| !(0.0..=1.0).contains(p)) || (sum - 1.0).abs() > 1e-6 {
                return Err(Error::spec(format!(
                    "markov: transitions row {i} must be probabilities summing to 1 (sums to {sum})"
                )));
            }
        }
        if self.initial >= n {
            return Err(Error::spec(format!(
                "markov: initial = {} is not an index into `delays` (0..{n})",
                self.initial
            )));
        }
        Ok(())
    }

    fn build(&self) -> Result<Box<dyn DelayModel>> {
        self.validate()?;
        Ok(Box::new(MarkovDelay {
            spec: self.clone(),
            state: self.initial,
        }))
    }

    fn label(&self) -> String {
        let delays: Vec<String> = self.delays.iter().map(ToString::to_string).collect();
        format!("markov{}", delays.join("-"))
    }
}

deer::register_plugin!(
    Delay,
    "markov",
    "a Markov chain over `delays` with row-stochastic `transitions` (network jitter)"
);

/// The model built by [`MarkovDelaySpec`].
#[derive(Clone, Debug)]
pub struct MarkovDelay {
    spec: MarkovDelaySpec,
    state: usize,
}

impl DelayModel for MarkovDelay {
    fn max_delay(&self) -> usize {
        self.spec.delays.iter().copied().max().unwrap_or(0)
    }

    fn reset(&mut self, _rng: &mut dyn RngCore) -> usize {
        self.state = self.spec.initial;
        self.spec.delays[self.state]
    }

    fn next(&mut self, _current_delay: usize, rng: &mut dyn RngCore) -> DelayEvent {
        let u: f64 = rng.random();
        let row = &self.spec.transitions[self.state];
        let mut acc = 0.0;
        self.state = row
            .iter()
            .position(|p| {
                acc += p;
                u < acc
            })
            .unwrap_or(row.len() - 1);
        DelayEvent::Receive {
            delay: self.spec.delays[self.state],
        }
    }
}
