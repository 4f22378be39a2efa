//! What the off-policy agents share, as functions and small types they call (each agent's
//! spec stays one flat table: serde's `flatten` does not combine with
//! `deny_unknown_fields`): the checks of the fields they all have, each error worded once.
//! `sac`, `dcac`, `iql` and plugins such as `td3` use it; the one replay-memory estimate is
//! `deer_core::replay::ReplayBuffer::bytes_for`, the networks' size
//! `deer_nn::MlpConfig::parameter_count`, the checkpoint's JSON `deer_core::state_file`.

use deer_core::{Error, Result, bounds};
use deer_nn::AdamSettings;

/// The fields every off-policy agent has, borrowed from its spec for [`Self::validate`].
#[derive(Clone, Copy, Debug)]
pub struct OffPolicyFields<'a> {
    /// The agent's name, which every error starts with (`sac: batch_size ...`).
    pub agent: &'a str,
    /// Hidden layer widths.
    pub hidden: &'a [usize],
    /// Replay capacity in transitions.
    pub buffer_size: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Transitions stored before the first update.
    pub learning_starts: usize,
    /// Whether updates wait for *more* than `learning_starts` transitions (IQL, as PEX's
    /// code), rather than for as many.
    pub starts_after_more: bool,
    /// Discount γ.
    pub gamma: f64,
    /// The Polyak coefficient of the target networks, `tau`.
    pub tau: f64,
    /// Adam's β₁, β₂, ε.
    pub adam: AdamSettings,
}

impl OffPolicyFields<'_> {
    /// Checks the fields, each error naming `<agent>: <field>`.
    pub fn validate(&self) -> Result<()> {
        let field = |name: &str| format!("{}: {name}", self.agent);
        bounds::widths(&field("hidden"), self.hidden)?;
        bounds::size(
            &field("buffer_size"),
            self.buffer_size,
            1,
            bounds::MAX_CAPACITY,
        )?;
        bounds::size(&field("batch_size"), self.batch_size, 1, bounds::MAX_BATCH)?;
        bounds::size(
            &field("learning_starts"),
            self.learning_starts,
            0,
            bounds::MAX_CAPACITY,
        )?;
        let limit = if self.starts_after_more {
            self.buffer_size.saturating_sub(1)
        } else {
            self.buffer_size
        };
        if self.learning_starts > limit {
            return Err(Error::spec(format!(
                "{}: learning_starts = {} {} buffer_size = {}: the buffer never holds more \
                 than buffer_size transitions, so no update would ever run",
                self.agent,
                self.learning_starts,
                if self.starts_after_more {
                    "is not below"
                } else {
                    "exceeds"
                },
                self.buffer_size
            )));
        }
        bounds::probability(&field("gamma"), self.gamma)?;
        bounds::probability(&field("tau"), self.tau)?;
        self.adam.validate(&field("adam"))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests fail loudly on purpose

    use super::*;

    fn fields() -> OffPolicyFields<'static> {
        OffPolicyFields {
            agent: "x",
            hidden: &[8],
            buffer_size: 100,
            batch_size: 10,
            learning_starts: 100,
            starts_after_more: false,
            gamma: 0.99,
            tau: 0.005,
            adam: AdamSettings::default(),
        }
    }

    #[test]
    fn learning_starts_may_reach_the_buffer_unless_updates_wait_for_more() {
        fields().validate().unwrap();
        let err = OffPolicyFields {
            learning_starts: 101,
            ..fields()
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("x: learning_starts = 101 exceeds buffer_size = 100"),
            "{err}"
        );
        let err = OffPolicyFields {
            starts_after_more: true,
            ..fields()
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(err.contains("is not below buffer_size = 100"), "{err}");
    }

    #[test]
    fn each_field_is_named_in_its_error() {
        for (bad, name) in [
            (
                OffPolicyFields {
                    hidden: &[],
                    ..fields()
                },
                "x: hidden",
            ),
            (
                OffPolicyFields {
                    buffer_size: 0,
                    ..fields()
                },
                "x: buffer_size",
            ),
            (
                OffPolicyFields {
                    batch_size: 0,
                    ..fields()
                },
                "x: batch_size",
            ),
            (
                OffPolicyFields {
                    gamma: 1.5,
                    ..fields()
                },
                "x: gamma",
            ),
            (
                OffPolicyFields {
                    tau: -1.0,
                    ..fields()
                },
                "x: tau",
            ),
        ] {
            let err = bad.validate().unwrap_err().to_string();
            assert!(err.contains(name), "{name}: {err}");
        }
    }
}
