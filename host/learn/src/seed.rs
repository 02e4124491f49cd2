//! Seeds: every random draw of a run comes from its one seed through [`derive_seed`], so a
//! run is reproducible from that seed whatever the thread count (an episode, an environment
//! or a player gets the seed of its index, not of the order it was scheduled in).

/// A seed for item `i` of a run seeded with `seed` (SplitMix64 of both).
pub fn derive_seed(seed: u64, i: u64) -> u64 {
    let mut z = seed
        ^ i.wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(0x632B_E59B_D9B4_E019);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
