//! Seed streams: one way to derive the seed of a sub-stream (an episode of a
//! run, a planning step of an episode) from a parent seed, so that every
//! crate derives the same seed for the same pair.

/// The seed of stream `stream` of `seed`: `seed * 1_000_003 + stream`, both
/// wrapping. A prime multiplier keeps nearby parent seeds' streams apart
/// (seed 0's stream 1_000_003 is seed 1's stream 0 only for runs that long);
/// changing it would change every recorded episode, so it is fixed.
#[inline]
pub const fn mix(seed: u64, stream: u64) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add(stream)
}

#[cfg(test)]
mod tests {
    use super::mix;

    #[test]
    fn matches_the_recorded_expression() {
        for (seed, stream) in [(0u64, 0u64), (1, 7), (u64::MAX, 3), (12345, u64::MAX)] {
            assert_eq!(
                mix(seed, stream),
                seed.wrapping_mul(1_000_003).wrapping_add(stream)
            );
        }
    }
}
