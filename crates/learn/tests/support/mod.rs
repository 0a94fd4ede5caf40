//! Fixtures shared by the integration tests.

// Each test crate includes this module and uses only part of it.
#![allow(dead_code)]

use elast_sim::Env;
use elast_sim::dataset::{CollectSize, CollectSpec, Dataset, collect};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// A dataset of `env` collected in memory at 64 px.
pub fn dataset(env: &str, size: CollectSize, seed: u64) -> Dataset {
    collect(
        &CollectSpec {
            world: &elast_sim::World::builtin(env).unwrap(),
            resolution: 64,
            size,
            seed,
        },
        &|_| {},
    )
    .expect("collect")
}

/// Distance of the agent positions (the first two state entries).
pub fn dist(a: &[f32], b: &[f32]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// How often one step brings the agent closer to a target: with a model's
/// action, and from the same state with a uniformly random one (the level
/// the model has to beat).
#[derive(Default)]
pub struct Closer {
    /// Steps with the model's action that got closer.
    pub closer: usize,
    /// Steps with the random action that got closer.
    pub random: usize,
    /// Steps tried.
    pub total: usize,
}

impl Closer {
    /// Steps `env` from `s` with `a`, then from `s` again with an action
    /// drawn from `rng` (two draws), and counts which got closer to `target`.
    pub fn add(
        &mut self,
        env: &mut dyn Env,
        rng: &mut ChaCha8Rng,
        s: &[f32],
        target: &[f32],
        a: &[f32],
    ) {
        env.set_state(s).expect("state");
        env.step(a).expect("step");
        self.closer += usize::from(dist(&env.state(), target) < dist(s, target));
        let r = [
            rng.random_range(-1.0f32..1.0),
            rng.random_range(-1.0f32..1.0),
        ];
        env.set_state(s).expect("state");
        env.step(&r).expect("step");
        self.random += usize::from(dist(&env.state(), target) < dist(s, target));
        self.total += 1;
    }

    /// The fractions of closer steps: (model, random).
    pub fn fractions(&self) -> (f64, f64) {
        let n = self.total as f64;
        (self.closer as f64 / n, self.random as f64 / n)
    }
}
