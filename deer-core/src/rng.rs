//! The run's seed tree: one root seed, an independent stream per named consumer.

/// Derives the seed of the stream `name` from `seed`, stably across platforms and
/// versions (FNV-1a over the name, mixed with SplitMix64), so that adding a consumer
/// never shifts the numbers of another.
pub fn derive_seed(seed: u64, name: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    splitmix64(seed ^ splitmix64(h))
}

/// One step of SplitMix64, a good 64-bit mixer.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_stable_and_distinct() {
        assert_eq!(derive_seed(7, "env"), derive_seed(7, "env"));
        assert_ne!(derive_seed(7, "env"), derive_seed(7, "agent"));
        assert_ne!(derive_seed(7, "env"), derive_seed(8, "env"));
    }
}
