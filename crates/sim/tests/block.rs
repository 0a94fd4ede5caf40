//! Block worlds: walls, sliding, the stream, contexts, rendering, success.

use elast_sim::block::BlockEnv;
use elast_sim::layout::BlockLayout;
use elast_sim::render::world_to_pixel;
use elast_sim::{Env, SimError, make_env};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn block(name: &str) -> BlockEnv {
    BlockEnv::new(BlockLayout::builtin(name).unwrap(), 64).unwrap()
}

fn actions_strategy(len: usize) -> impl Strategy<Value = Vec<(f32, f32)>> {
    prop::collection::vec((-1.5f32..1.5, -1.5f32..1.5), len)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn block_never_overlaps_a_wall(seed in 0u64..1000, actions in actions_strategy(60), which in 0usize..3) {
        let name = ["block-s", "block-asym", "block-param"][which];
        let mut env = block(name);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        env.sample_context(&mut rng);
        env.reset(&mut rng);
        prop_assert!(!env.collides([env.state()[0], env.state()[1]]));
        for (ax, ay) in actions {
            env.step(&[ax, ay]).unwrap();
            let s = env.state();
            prop_assert!(!env.collides([s[0], s[1]]), "{name}: agent at {s:?} overlaps a wall");
        }
    }

    #[test]
    fn asym_agent_never_gains_height_in_the_stream(seed in 0u64..1000, actions in actions_strategy(60)) {
        let mut env = block("block-asym");
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        env.reset(&mut rng);
        for (ax, ay) in actions {
            let before = env.state();
            let in_stream = env.stream_at([before[0], before[1]])[1] < 0.0;
            env.step(&[ax, ay]).unwrap();
            let after = env.state();
            if in_stream {
                prop_assert!(after[1] <= before[1] + 1e-6, "gained height in the stream: {before:?} -> {after:?}");
            }
        }
    }
}

#[test]
fn stream_is_one_way() {
    let mut env = block("block-asym");
    // Full throttle up inside the stream still goes down by 0.15 - 0.1.
    env.set_state(&[-0.72, 0.0]).unwrap();
    env.step(&[0.0, 1.0]).unwrap();
    let y_up = env.state()[1];
    assert!(
        (y_up - (-0.05)).abs() < 1e-4,
        "up in the stream gave y = {y_up}"
    );
    env.set_state(&[-0.72, 0.0]).unwrap();
    env.step(&[0.0, -1.0]).unwrap();
    let y_down = env.state()[1];
    assert!(
        (y_down - (-0.25)).abs() < 1e-4,
        "down in the stream gave y = {y_down}"
    );
    // Outside the stream, up is up.
    env.set_state(&[0.72, 0.0]).unwrap();
    env.step(&[0.0, 1.0]).unwrap();
    assert!((env.state()[1] - 0.1).abs() < 1e-4);
}

#[test]
fn free_motion_is_a_tenth_of_the_action_and_walls_make_it_slide() {
    let mut env = block("block-s");
    env.set_state(&[0.0, 0.0]).unwrap();
    let info = env.step(&[0.5, -0.3]).unwrap();
    let s = env.state();
    assert!(
        (s[0] - 0.05).abs() < 1e-5 && (s[1] + 0.03).abs() < 1e-5,
        "{s:?}"
    );
    assert!(!info.blocked && !info.clipped);
    // Pressing diagonally into the wall below keeps the sideways motion.
    let y_touch = -1.0 / 3.0 + 0.05 + 0.08 + 0.01;
    env.set_state(&[0.0, y_touch]).unwrap();
    let info = env.step(&[1.0, -1.0]).unwrap();
    let s = env.state();
    assert!(info.blocked);
    assert!((s[0] - 0.1).abs() < 2e-3, "slid only to x = {}", s[0]);
    assert!(
        s[1] >= -1.0 / 3.0 + 0.05 + 0.08 && s[1] < y_touch,
        "y = {}",
        s[1]
    );
    // Clipping.
    let info = env.step(&[3.0, 0.0]).unwrap();
    assert!(info.clipped);
}

#[test]
fn bad_actions_and_states_are_errors_and_change_nothing() {
    let mut env = block("block-s");
    env.set_state(&[0.0, 0.0]).unwrap();
    for bad in [
        [f32::NAN, 0.0],
        [0.0, f32::INFINITY],
        [f32::NEG_INFINITY, 1.0],
    ] {
        assert!(matches!(env.step(&bad), Err(SimError::InvalidAction(_))));
        assert_eq!(env.state(), vec![0.0, 0.0]);
    }
    assert!(env.step(&[0.1]).is_err());
    let e = env.set_state(&[0.0, -1.0 / 3.0]).unwrap_err().to_string();
    assert!(e.contains("overlaps"), "{e}");
    assert!(env.set_state(&[0.0]).is_err());
    let e = make_env("block-z", None, 64).err().unwrap().to_string();
    assert!(e.contains("block-z") && e.contains("block-s"), "{e}");
}

#[test]
fn contexts_move_the_wall() {
    let mut env = block("block-param");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut scenes = Vec::new();
    let mut walls = Vec::new();
    for _ in 0..3 {
        env.sample_context(&mut rng);
        let c = env.context();
        assert_eq!(c.len(), 3);
        assert!(
            (0.6..=1.0).contains(&c[0])
                && (-0.4..=0.4).contains(&c[1])
                && (-0.3..=0.3).contains(&c[2]),
            "{c:?}"
        );
        let mut img = vec![0u8; 64 * 64 * 3];
        env.render_scene(&mut img).unwrap();
        scenes.push(img);
        walls.push(env.walls()[0]);
    }
    assert_ne!(scenes[0], scenes[1]);
    assert_ne!(walls[0], walls[1]);
    // The wall blocks: an agent left of it cannot pass straight through.
    let c = env.context();
    let w = env.walls()[0];
    env.set_state(&[w.min[0] - 0.1, c[2]]).unwrap();
    for _ in 0..10 {
        env.step(&[1.0, 0.0]).unwrap();
    }
    assert!(
        env.state()[0] < w.min[0],
        "went through the wall: {:?}",
        env.state()
    );
    assert!(env.set_context(&[1.0, 0.0]).is_err());
}

#[test]
fn success_matches_the_spec_threshold() {
    let env = block("block-s");
    assert!(env.is_success(&[0.0, 0.0], &[0.099, 0.0]));
    assert!(!env.is_success(&[0.0, 0.0], &[0.101, 0.0]));
    assert!(env.is_success(&[0.0, 0.0], &[0.07, 0.07]));
    assert!(!env.is_success(&[0.0, 0.0], &[0.071, 0.071]));
}

#[test]
fn rendering_puts_the_agent_where_the_state_says() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for name in ["block-s", "block-asym", "block-param"] {
        let mut env = block(name);
        let mut img = vec![0u8; 64 * 64 * 3];
        for _ in 0..20 {
            env.sample_context(&mut rng);
            env.reset(&mut rng);
            env.render(&mut img).unwrap();
            // Greenness g - r is exactly the agent's coverage times its colour's
            // g - r, whatever it is blended with (white or grey, both r = g).
            let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
            for (i, px) in img.chunks_exact(3).enumerate() {
                let w = (px[1] as f32 - px[0] as f32).max(0.0);
                sx += w * ((i % 64) as f32 + 0.5);
                sy += w * ((i / 64) as f32 + 0.5);
                sw += w;
            }
            assert!(sw > 0.0, "{name}: no agent pixels");
            let s = env.state();
            let p = world_to_pixel([s[0], s[1]], 64);
            let (cx, cy) = (sx / sw, sy / sw);
            assert!(
                (cx - p[0]).abs() < 1.0 && (cy - p[1]).abs() < 1.0,
                "{name}: centroid ({cx}, {cy}) vs {p:?}"
            );
        }
    }
}

#[test]
fn reachable_is_true_for_real_steps_and_false_for_jumps() {
    let mut env = block("block-asym");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..50 {
        env.reset(&mut rng);
        let from = env.state();
        env.step(&[0.3, -0.7]).unwrap();
        let to = env.state();
        assert!(env.reachable(&from, &to, 1e-3), "{from:?} -> {to:?}");
        assert!(!env.reachable(&from, &[from[0] + 0.5, from[1]], 0.01));
    }
    // Up the stream is not reachable.
    assert!(!env.reachable(&[-0.72, 0.0], &[-0.72, 0.05], 0.01));
    assert!(env.reachable(&[-0.72, 0.0], &[-0.72, -0.1], 0.01));
}

/// A layout's image under a map of the plane that permutes or flips the
/// axes: `f` sends a point to its image, boxes go corner by corner.
fn mapped_layout(layout: &BlockLayout, f: impl Fn([f32; 2]) -> [f32; 2]) -> BlockLayout {
    let map_box = |min: [f32; 2], max: [f32; 2]| {
        let (a, b) = (f(min), f(max));
        (
            [a[0].min(b[0]), a[1].min(b[1])],
            [a[0].max(b[0]), a[1].max(b[1])],
        )
    };
    let mut out = layout.clone();
    for w in &mut out.walls {
        (w.min, w.max) = map_box(w.min, w.max);
    }
    out
}

/// The plane maps a top-down world has no reason to tell apart: the swap
/// of x and y and the two mirrors.
const SYMMETRIES: [fn([f32; 2]) -> [f32; 2]; 3] =
    [|p| [p[1], p[0]], |p| [-p[0], p[1]], |p| [p[0], -p[1]]];

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Sliding along a wall does not depend on which way the wall faces: a
    /// random walk in a world turned by a symmetry is the turned walk.
    #[test]
    fn block_motion_is_symmetric_under_swapping_and_mirroring_axes(
        seed in 0u64..1000,
        actions in actions_strategy(40),
        which in 0usize..3,
        sym in 0usize..3,
    ) {
        let f = SYMMETRIES[sym];
        let base = BlockLayout::builtin(["block-s", "block-asym", "block-param"][which]).unwrap();
        // Streams are directional and the param wall is a context: keep the
        // fixed walls only, which is what the symmetry is about.
        let layout = BlockLayout { streams: Vec::new(), param_wall: None, ..base };
        let mut env = BlockEnv::new(layout.clone(), 32).unwrap();
        let mut turned = BlockEnv::new(mapped_layout(&layout, f), 32).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        env.reset(&mut rng);
        let s = env.state();
        turned.set_state(&f([s[0], s[1]])).unwrap();
        for (ax, ay) in actions {
            env.step(&[ax, ay]).unwrap();
            turned.step(&f([ax, ay])).unwrap();
            let (s, t) = (env.state(), turned.state());
            let want = f([s[0], s[1]]);
            prop_assert!(
                (want[0] - t[0]).abs() < 1e-5 && (want[1] - t[1]).abs() < 1e-5,
                "symmetry {sym}: turned walk at {t:?}, turned state {want:?}"
            );
        }
    }
}

/// The measurement behind the symmetry test: random-walk steps move as far
/// along vertical walls as along horizontal ones.
#[test]
fn sliding_along_vertical_and_horizontal_walls_covers_the_same_distance() {
    let layout = BlockLayout {
        streams: Vec::new(),
        param_wall: None,
        ..BlockLayout::builtin("block-s").unwrap()
    };
    let swap = SYMMETRIES[0];
    let mut env = BlockEnv::new(layout.clone(), 32).unwrap();
    let mut turned = BlockEnv::new(mapped_layout(&layout, swap), 32).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut along, mut along_turned) = (0.0f64, 0.0f64);
    for _ in 0..200 {
        env.reset(&mut rng);
        let s = env.state();
        turned.set_state(&swap([s[0], s[1]])).unwrap();
        for _ in 0..25 {
            let a = [
                rng.random_range(-1.0f32..=1.0),
                rng.random_range(-1.0f32..=1.0),
            ];
            let (b, bt) = (env.state(), turned.state());
            env.step(&a).unwrap();
            turned.step(&swap(a)).unwrap();
            along += (env.state()[0] - b[0]).abs() as f64;
            along_turned += (turned.state()[1] - bt[1]).abs() as f64;
        }
    }
    let ratio = along_turned / along;
    assert!(
        (ratio - 1.0).abs() < 1e-3,
        "along vertical walls / along horizontal = {ratio}"
    );
}
