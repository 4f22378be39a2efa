//! Memory a spec implies, estimated before anything is allocated, and refused with the
//! figure when the machine does not have it (instead of an abort in the allocator).
//!
//! Plugins add their large parts (replay buffers, networks with their optimizer state,
//! batches) through [`crate::AgentSpec::memory`] and [`crate::EncoderSpec::memory`]; the
//! run adds them up and compares them with [`available_bytes`] when it builds its
//! components, so `deer check` and `deer run` refuse the same specs.

use crate::error::{Error, Result};

/// A sum of named parts, in bytes.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct MemoryEstimate {
    parts: Vec<(String, u64)>,
}

impl MemoryEstimate {
    /// An empty estimate.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds `bytes` for `what`.
    pub fn bytes(mut self, what: impl Into<String>, bytes: u64) -> Self {
        self.parts.push((what.into(), bytes));
        self
    }

    /// Adds `count` values of `f32` (4 bytes each) for `what`, at most `u64::MAX` bytes.
    pub fn floats(self, what: impl Into<String>, count: u128) -> Self {
        let bytes = count.saturating_mul(4).min(u128::from(u64::MAX)) as u64;
        self.bytes(what, bytes)
    }

    /// Adds every part of `other`.
    pub fn merge(mut self, other: MemoryEstimate) -> Self {
        self.parts.extend(other.parts);
        self
    }

    /// The total, in bytes (saturating: an estimate never wraps around).
    pub fn total(&self) -> u64 {
        self.parts
            .iter()
            .fold(0u64, |sum, (_, b)| sum.saturating_add(*b))
    }

    /// The parts, largest first.
    pub fn parts(&self) -> Vec<(String, u64)> {
        let mut parts = self.parts.clone();
        parts.sort_by_key(|p| std::cmp::Reverse(p.1));
        parts
    }

    /// Fails with the figure and the largest parts when the total exceeds `available`
    /// bytes; `what` names the spec in the message.
    pub fn check_fits(&self, what: &str, available: u64) -> Result<()> {
        let total = self.total();
        if total <= available {
            return Ok(());
        }
        let parts: Vec<String> = self
            .parts()
            .into_iter()
            .take(3)
            .map(|(name, b)| format!("{name} {}", human(b)))
            .collect();
        Err(Error::spec(format!(
            "{what} needs about {} of memory ({}), more than the {} this machine has \
             available; make the largest part smaller",
            human(total),
            parts.join(", "),
            human(available)
        )))
    }
}

/// `rows × width` zeros for a buffer of `owner` (named with `what` in the error), or an
/// error, not an abort, when they do not fit in memory.
///
/// The zeros come from the allocator's zeroed pages (`vec![0; n]` is `calloc`), so a large
/// replay buffer is not written at creation: `deer check` builds hundreds of agents in
/// seconds, and a run's resident memory grows as its buffer fills.
pub fn zeros<T: Clone + Default>(
    owner: &str,
    rows: usize,
    width: usize,
    what: &str,
) -> Result<Vec<T>> {
    let refuse = || {
        Error::Other(format!(
            "{owner} of {rows} transitions cannot hold its {what} ({rows} x {width} values): \
             not enough memory"
        ))
    };
    let len = rows.checked_mul(width).ok_or_else(refuse)?;
    // A fallible probe of the address space first: `vec!` itself aborts when it fails.
    Vec::<T>::new()
        .try_reserve_exact(len)
        .map_err(|_| refuse())?;
    Ok(vec![T::default(); len])
}

/// `bytes` as a short human figure, e.g. `1.5 GiB`.
pub fn human(bytes: u64) -> String {
    const UNITS: [&str; 6] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} B")
    } else {
        format!("{value:.1} {}", UNITS[unit])
    }
}

/// The memory this process may still allocate: the kernel's `MemAvailable`, or the cgroup
/// limit minus its usage when that is smaller; `u64::MAX` where neither can be read (not
/// Linux), so that nothing is refused on a guess.
pub fn available_bytes() -> u64 {
    let meminfo = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find_map(|line| line.strip_prefix("MemAvailable:"))
                .and_then(|rest| {
                    rest.trim()
                        .trim_end_matches("kB")
                        .trim()
                        .parse::<u64>()
                        .ok()
                })
        })
        .map_or(u64::MAX, |kib| kib.saturating_mul(1024));
    let read = |path: &str| {
        std::fs::read_to_string(path)
            .ok()
            .and_then(|t| t.trim().parse::<u64>().ok())
    };
    let cgroup = match (
        read("/sys/fs/cgroup/memory.max"),
        read("/sys/fs/cgroup/memory.current"),
    ) {
        (Some(max), Some(used)) => max.saturating_sub(used),
        _ => u64::MAX,
    };
    meminfo.min(cgroup)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_estimate_sums_its_parts_and_refuses_with_the_largest() {
        let estimate = MemoryEstimate::new()
            .floats("replay buffer", 1 << 30)
            .bytes("networks", 1 << 20)
            .merge(MemoryEstimate::new().floats("batch", 10));
        assert_eq!(estimate.total(), (1 << 32) + (1 << 20) + 40);
        assert!(estimate.check_fits("sac", u64::MAX).is_ok());
        let e = estimate.check_fits("sac", 1 << 30).unwrap_err().to_string();
        assert!(
            e.starts_with("sac needs about 4.0 GiB of memory (replay buffer 4.0 GiB, networks 1.0 MiB, batch 40 B), more than the 1.0 GiB"),
            "{e}"
        );
        let huge = MemoryEstimate::new()
            .floats("x", u128::MAX)
            .bytes("y", u64::MAX);
        assert_eq!(huge.total(), u64::MAX);
    }

    #[test]
    fn this_machine_reports_some_memory() {
        assert!(available_bytes() > 0);
    }
}
