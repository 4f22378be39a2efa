//! The paper's random dropping delay (RDDMDP, §3.2).

use rand::{Rng, RngCore};
use serde::{Deserialize, Serialize};

use super::{DelayEvent, DelayModel, MAX_DELAY};
use crate::error::{Error, Result};
use crate::spec::DelaySpec;

/// Intrinsic delay `d_I`, plus up to `d_M` extra steps from states dropped with
/// probability `mu` (the paper's RDDMDP, Definition 1):
///
/// `z_t = d_I` with probability `1 - mu`; `z_{t-1} + 1` with probability `mu` while
/// `z_{t-1} < d_I + d_M`; `d_I + d_M` otherwise (the held state stays and the action
/// window slides). The initial state is always received, after `d_I` fill actions.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomDroppingSpec {
    /// The intrinsic delay `d_I`.
    pub d_i: usize,
    /// The most extra consecutive dropped steps, `d_M` (>= 1 when `mu > 0`).
    pub d_m: usize,
    /// The drop probability `mu`, in `[0, 1)`; 0 gives the constant delay `d_I`.
    pub mu: f64,
}

#[typetag::serde(name = "random_dropping")]
impl DelaySpec for RandomDroppingSpec {
    fn validate(&self) -> Result<()> {
        if self
            .d_i
            .checked_add(self.d_m)
            .is_none_or(|max| max > MAX_DELAY)
        {
            return Err(Error::spec(format!(
                "random_dropping: d_i + d_m = {} + {} exceeds the largest supported delay {MAX_DELAY}",
                self.d_i, self.d_m
            )));
        }
        if !(0.0..1.0).contains(&self.mu) {
            return Err(Error::spec(format!(
                "random_dropping: mu = {} must be in [0, 1) (the drop probability)",
                self.mu
            )));
        }
        if self.mu == 0.0 && self.d_m > 0 {
            return Err(Error::spec(format!(
                "random_dropping: d_m = {} without drops (mu = 0) can never happen; \
                 set mu > 0, or use `constant` with delay = {}",
                self.d_m, self.d_i
            )));
        }
        if self.mu > 0.0 && self.d_m == 0 {
            return Err(Error::spec(format!(
                "random_dropping: mu = {} with d_m = 0 leaves no room for a drop to add delay; \
                 set d_m >= 1 (the most consecutive extra drops)",
                self.mu
            )));
        }
        Ok(())
    }

    fn build(&self) -> Result<Box<dyn DelayModel>> {
        Ok(Box::new(RandomDropping::new(self.d_i, self.d_m, self.mu)?))
    }

    fn label(&self) -> String {
        // `{:?}` keeps odd values short (1e-320, not 320 digits); 0.4 stays "0.4".
        format!("rd{}-{}-{:?}", self.d_i, self.d_m, self.mu)
    }
}

crate::register_plugin!(
    Delay,
    "random_dropping",
    "the paper's RDDMDP: intrinsic delay `d_i`, up to `d_m` extra drops, drop probability `mu`"
);

/// The model built by [`RandomDroppingSpec`].
#[derive(Clone, Debug)]
pub struct RandomDropping {
    d_i: usize,
    d_m: usize,
    mu: f64,
}

impl RandomDropping {
    /// The model with intrinsic delay `d_i`, at most `d_m` extra drops and drop
    /// probability `mu`; inconsistent parameters are spec errors.
    pub fn new(d_i: usize, d_m: usize, mu: f64) -> Result<Self> {
        RandomDroppingSpec { d_i, d_m, mu }.validate()?;
        Ok(Self { d_i, d_m, mu })
    }

    /// The event for a given drop draw `omega_t` (true = the state is dropped):
    /// the deterministic half of the model, separate so that tests can script the draws.
    pub fn event(&self, dropped: bool) -> DelayEvent {
        if dropped {
            DelayEvent::Drop
        } else {
            DelayEvent::Receive { delay: self.d_i }
        }
    }

    /// The stationary law of `z` implied by the model: `P(z = d_I + k)` for
    /// `k = 0..=d_M`, i.e. `(1-mu) mu^k` below the cap and `mu^{d_M}` at it.
    pub fn stationary_distribution(&self) -> Vec<f64> {
        (0..=self.d_m)
            .map(|k| {
                if k < self.d_m {
                    (1.0 - self.mu) * self.mu.powi(k as i32)
                } else {
                    self.mu.powi(k as i32)
                }
            })
            .collect()
    }
}

impl DelayModel for RandomDropping {
    fn max_delay(&self) -> usize {
        self.d_i + self.d_m
    }

    fn reset(&mut self, _rng: &mut dyn RngCore) -> usize {
        self.d_i
    }

    fn next(&mut self, _current_delay: usize, rng: &mut dyn RngCore) -> DelayEvent {
        let dropped = self.mu > 0.0 && rng.random::<f64>() < self.mu;
        self.event(dropped)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(d_i: usize, d_m: usize, mu: f64) -> RandomDroppingSpec {
        RandomDroppingSpec { d_i, d_m, mu }
    }

    #[test]
    fn inconsistent_parameters_are_spec_errors() {
        for (s, needle) in [
            (spec(1, 1, 1.0), "mu = 1 must be in [0, 1)"),
            (spec(1, 1, -0.1), "must be in [0, 1)"),
            (spec(1, 2, 0.0), "d_m = 2 without drops"),
            (spec(1, 0, 0.3), "set d_m >= 1"),
        ] {
            let err = s.build().err().expect("an error");
            assert!(err.is_usage(), "{err}");
            assert!(err.to_string().contains(needle), "{err}");
        }
        assert!(spec(2, 4, 0.4).build().is_ok());
        assert!(spec(3, 0, 0.0).build().is_ok());
    }

    #[test]
    fn stationary_distribution_sums_to_one() {
        let m = RandomDropping::new(2, 4, 0.4).unwrap();
        let p = m.stationary_distribution();
        assert_eq!(p.len(), 5);
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!((p[0] - 0.6).abs() < 1e-12);
    }
}
