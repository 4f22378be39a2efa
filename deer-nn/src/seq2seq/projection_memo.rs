//! [`ProjectionMemo`]: the encoder's input projections `W_i MLP_A(a) + b_i` of the actions
//! the online steps pushed last, so an information state whose actions were seen before
//! costs no projection.
//!
//! That is every step of a delayed env's stream: when a state arrives, the actions sent
//! since it were all in the information state before (one, the newest, aside). Each
//! projection is a pure function of the action's values and the weights, so a memo keyed
//! by the action's bits, the weights' version ([`super::Seq2Seq::weights_version`]) and
//! their precision returns exactly what projecting it again would, whatever came before.

/// The fewest projections kept.
const MIN_CAPACITY: usize = 16;

/// Projections of recent actions (`[len, width]`), keyed by the actions' bits, the oldest
/// replaced first once full.
#[derive(Clone, Debug, Default)]
pub(super) struct ProjectionMemo {
    weights_version: u64,
    half_precision: bool,
    action_dim: usize,
    width: usize,
    capacity: usize,
    /// `[len, action_dim]`: each action's `f32` bits.
    keys: Vec<u32>,
    /// `[len, width]`: each action's projection.
    rows: Vec<f32>,
    /// The slot replaced next once full.
    next: usize,
}

impl ProjectionMemo {
    /// Readies the memo for `count` actions of `action_dim` values projected to `width`
    /// values by the weights of `weights_version` (their half-precision copy when
    /// `half_precision`): emptied when any of these changed, and large enough for twice
    /// `count` (the actions of this information state and of the next one).
    pub(super) fn prepare(
        &mut self,
        weights_version: u64,
        half_precision: bool,
        action_dim: usize,
        width: usize,
        count: usize,
    ) {
        let key = (weights_version, half_precision, action_dim, width);
        if (
            self.weights_version,
            self.half_precision,
            self.action_dim,
            self.width,
        ) != key
        {
            *self = Self {
                weights_version,
                half_precision,
                action_dim,
                width,
                ..Self::default()
            };
        }
        let capacity = self.capacity.max(MIN_CAPACITY).max(count.saturating_mul(2));
        if capacity > self.capacity && self.next > 0 {
            // Full and wrapped: the oldest first again, so the new slots fill after the
            // newest and the oldest are still replaced first.
            self.keys.rotate_left(self.next * self.action_dim);
            self.rows.rotate_left(self.next * self.width);
            self.next = 0;
        }
        self.capacity = capacity;
    }

    fn len(&self) -> usize {
        self.keys.len().checked_div(self.action_dim).unwrap_or(0)
    }

    /// The slot holding `action`'s projection, if it is kept.
    pub(super) fn find(&self, action: &[f32]) -> Option<usize> {
        let a = self.action_dim;
        (0..self.len()).find(|&slot| {
            self.keys[slot * a..(slot + 1) * a]
                .iter()
                .zip(action)
                .all(|(&k, v)| k == v.to_bits())
        })
    }

    /// Keeps `projection` as `action`'s, in a free slot or the oldest one; returns it.
    pub(super) fn insert(&mut self, action: &[f32], projection: &[f32]) -> usize {
        let (a, w) = (self.action_dim, self.width);
        debug_assert_eq!(action.len(), a, "ProjectionMemo::insert: action length");
        debug_assert_eq!(
            projection.len(),
            w,
            "ProjectionMemo::insert: projection length"
        );
        let bits = action.iter().map(|v| v.to_bits());
        if self.len() < self.capacity {
            self.keys.extend(bits);
            self.rows.extend_from_slice(projection);
            self.len() - 1
        } else {
            let slot = self.next;
            self.next = (slot + 1) % self.capacity;
            for (k, b) in self.keys[slot * a..(slot + 1) * a].iter_mut().zip(bits) {
                *k = b;
            }
            self.rows[slot * w..(slot + 1) * w].copy_from_slice(projection);
            slot
        }
    }

    /// The projection in `slot`.
    pub(super) fn row(&self, slot: usize) -> &[f32] {
        &self.rows[slot * self.width..(slot + 1) * self.width]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kept_projections_are_found_by_bits_and_the_oldest_goes_first() {
        let mut memo = ProjectionMemo::default();
        memo.prepare(7, false, 1, 2, 1);
        for i in 0..MIN_CAPACITY {
            let v = i as f32;
            assert_eq!(memo.find(&[v]), None);
            assert_eq!(memo.insert(&[v], &[v, -v]), i);
        }
        assert_eq!(memo.row(memo.find(&[3.0]).unwrap()), &[3.0, -3.0]);
        // -0.0 is not 0.0's bits: a miss, which replaces the oldest (0.0).
        assert_eq!(memo.find(&[-0.0]), None);
        assert_eq!(memo.insert(&[-0.0], &[9.0, 9.0]), 0);
        assert_eq!(memo.find(&[0.0]), None);
        assert_eq!(memo.row(memo.find(&[-0.0]).unwrap()), &[9.0, 9.0]);
        // Other weights, or their half-precision copy: nothing kept.
        memo.prepare(7, true, 1, 2, 1);
        assert_eq!(memo.find(&[3.0]), None);
        memo.insert(&[3.0], &[1.0, 1.0]);
        memo.prepare(8, true, 1, 2, 1);
        assert_eq!(memo.find(&[3.0]), None);
        // More actions at once: room for twice as many.
        memo.prepare(8, true, 1, 2, 20);
        for i in 0..40 {
            memo.insert(&[i as f32], &[0.0, 0.0]);
        }
        assert!(memo.find(&[0.0]).is_some() && memo.find(&[39.0]).is_some());
        // Full and wrapped, then grown: the oldest still go first.
        for i in 40..45 {
            memo.insert(&[i as f32], &[0.0, 0.0]);
        }
        assert_eq!(memo.find(&[4.0]), None);
        memo.prepare(8, true, 1, 2, 21);
        for i in 45..47 {
            memo.insert(&[i as f32], &[0.0, 0.0]);
        }
        assert!(
            memo.find(&[5.0]).is_some(),
            "two new slots, nothing replaced"
        );
        memo.insert(&[47.0], &[0.0, 0.0]);
        assert_eq!(memo.find(&[5.0]), None, "the oldest (5) replaced first");
        assert!(memo.find(&[6.0]).is_some() && memo.find(&[47.0]).is_some());
    }
}
