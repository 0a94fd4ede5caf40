//! Fixtures shared by the integration tests.

use elast_sim::dataset::{CollectSize, CollectSpec, Dataset, collect};

/// A dataset of `env` collected in memory at 64 px.
pub fn dataset(env: &str, size: CollectSize, seed: u64) -> Dataset {
    collect(
        &CollectSpec {
            env,
            layout: None,
            resolution: 64,
            size,
            seed,
        },
        &|_| {},
    )
    .expect("collect")
}
