//! Step + render throughput of the environments, and dataset collection.
//!
//! `cargo bench -p elast-sim --bench envs`

use elast_sim::dataset::{CollectSize, CollectSpec, collect, random_actions};
use elast_sim::{DEFAULT_RESOLUTION as RES, make_env};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() {
    divan::main();
}

const STEPS: usize = 1000;

/// 1000 steps, each followed by a 64x64 render; throughput in steps.
#[divan::bench(args = ["block-s", "block-asym", "block-param", "planar-robot"])]
fn step_and_render(bencher: divan::Bencher, env: &str) {
    let mut e = make_env(env, None, RES).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    e.sample_context(&mut rng);
    let actions = random_actions(&mut rng, 2, STEPS);
    let mut img = vec![0u8; RES * RES * 3];
    bencher
        .counter(divan::counter::ItemsCount::new(STEPS))
        .bench_local(|| {
            e.reset(&mut rng);
            for a in &actions {
                e.step(a).unwrap();
                e.render(&mut img).unwrap();
            }
            divan::black_box(&img);
        });
}

/// The full block-s dataset (1000 x 25 frames), all cores, in memory.
#[divan::bench(sample_count = 5)]
fn collect_full_block_s() {
    let spec = CollectSpec {
        world: &elast_sim::World::builtin("block-s").unwrap(),
        resolution: RES,
        size: CollectSize::paper(false),
        seed: 0,
    };
    divan::black_box(collect(&spec, &|_| {}).unwrap());
}
