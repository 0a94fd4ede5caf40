//! Cost of one cable env step (8 physics sub-steps) and one 64x64 frame.
//!
//! `cargo bench -p elast-sim --bench cable`; the target is under 500 us for
//! `step_render` (2,000 steps/s on one core).

use elast_sim::cable::CableEnv;
use elast_sim::{DEFAULT_RESOLUTION as RES, Env};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() {
    divan::main();
}

/// A settled random configuration and a cycle of actions that keeps the cable
/// moving (and now and then pressing on the pole or a wall).
fn setup() -> (CableEnv, Vec<[f32; 2]>, Vec<u8>) {
    let mut env = match CableEnv::new(RES) {
        Ok(env) => env,
        Err(e) => panic!("{e}"),
    };
    env.reset(&mut ChaCha8Rng::seed_from_u64(7));
    let actions = (0..64).map(|i| {
        let t = i as f32 * 0.3;
        [t.cos(), (1.7 * t).sin()]
    });
    (env, actions.collect(), vec![0; RES * RES * 3])
}

#[divan::bench]
fn step_render(bencher: divan::Bencher) {
    let (mut env, actions, mut image) = setup();
    let mut i = 0;
    bencher.bench_local(|| {
        i = (i + 1) % actions.len();
        let info = env.step(&actions[i]);
        let drawn = env.render(&mut image);
        divan::black_box((info.is_ok(), drawn.is_ok()));
    });
}

#[divan::bench]
fn step(bencher: divan::Bencher) {
    let (mut env, actions, _) = setup();
    let mut i = 0;
    bencher.bench_local(|| {
        i = (i + 1) % actions.len();
        divan::black_box(env.step(&actions[i]).is_ok());
    });
}

#[divan::bench]
fn render(bencher: divan::Bencher) {
    let (mut env, _, mut image) = setup();
    bencher.bench_local(|| divan::black_box(env.render(&mut image).is_ok()));
}
