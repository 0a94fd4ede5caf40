//! The planar robot: joint limits, wrapping, obstacle contact, contexts.

use elast_sim::Env;
use elast_sim::arm::{ELBOW_LIMIT, JOINT_STEP, PlanarRobotEnv, forward_kinematics, wrap_angle};
use elast_sim::render::world_to_pixel;
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn arm_never_intersects_the_obstacle(seed in 0u64..1000, actions in prop::collection::vec((-1.5f32..1.5, -1.5f32..1.5), 60)) {
        let mut env = PlanarRobotEnv::new(64).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        env.sample_context(&mut rng);
        env.reset(&mut rng);
        for (a, b) in actions {
            env.step(&[a, b]).unwrap();
            let q = env.state();
            prop_assert!(!env.collides([q[0], q[1]]), "arm at {q:?} intersects {:?}", env.obstacle());
            prop_assert!(q[1].abs() <= ELBOW_LIMIT + 1e-6);
            prop_assert!((-std::f32::consts::PI..std::f32::consts::PI).contains(&q[0]));
        }
    }
}

#[test]
fn free_joint_steps_scale_with_the_action_and_the_base_wraps() {
    let mut env = PlanarRobotEnv::new(64).unwrap();
    env.set_context(&[0.1, 0.0, -0.6]).unwrap();
    env.set_state(&[3.1, 0.0]).unwrap();
    let info = env.step(&[1.0, 0.5]).unwrap();
    let q = env.state();
    assert!(!info.blocked);
    assert!(
        (q[0] - wrap_angle(3.1 + JOINT_STEP)).abs() < 1e-5 && q[0] < 0.0,
        "base did not wrap: {q:?}"
    );
    assert!((q[1] - 0.5 * JOINT_STEP).abs() < 1e-5);
    env.set_state(&[0.0, 2.55]).unwrap();
    env.step(&[0.0, 1.0]).unwrap();
    assert_eq!(env.state()[1], ELBOW_LIMIT);
}

#[test]
fn a_colliding_step_stops_at_contact() {
    let mut env = PlanarRobotEnv::new(64).unwrap();
    // Obstacle straight ahead of the stretched arm's sweep.
    env.set_context(&[0.15, 0.0, 0.6]).unwrap();
    env.set_state(&[0.6, 0.0]).unwrap();
    let mut blocked = false;
    for _ in 0..20 {
        blocked |= env.step(&[1.0, 0.0]).unwrap().blocked;
    }
    assert!(blocked);
    let q = env.state();
    assert!(!env.collides([q[0], q[1]]));
    // At contact: a tiny further rotation would collide.
    assert!(
        env.collides([q[0] + 0.01, q[1]]),
        "stopped short of contact at {q:?}"
    );
}

#[test]
fn success_is_both_joint_errors_below_0_15() {
    let env = PlanarRobotEnv::new(64).unwrap();
    assert!(env.is_success(&[0.0, 0.0], &[0.149, -0.149]));
    assert!(!env.is_success(&[0.0, 0.0], &[0.151, 0.0]));
    assert!(!env.is_success(&[0.0, 0.0], &[0.0, 0.151]));
    // Across the wrap.
    assert!(env.is_success(&[3.1, 0.0], &[-3.1, 0.0]));
}

#[test]
fn contexts_move_the_obstacle_within_the_spec_ranges() {
    let mut env = PlanarRobotEnv::new(64).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut scenes = Vec::new();
    for _ in 0..20 {
        env.sample_context(&mut rng);
        let [r, x, y] = env.obstacle();
        let d = (x * x + y * y).sqrt();
        assert!(
            (0.1..=0.2).contains(&r) && (0.45..=0.7).contains(&d),
            "r {r} d {d}"
        );
        let mut img = vec![0u8; 64 * 64 * 3];
        env.render_scene(&mut img).unwrap();
        scenes.push(img);
    }
    assert_ne!(scenes[0], scenes[1]);
}

#[test]
fn rendering_draws_the_tip_where_the_state_says() {
    let mut env = PlanarRobotEnv::new(64).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut img = vec![0u8; 64 * 64 * 3];
    for _ in 0..20 {
        env.sample_context(&mut rng);
        env.reset(&mut rng);
        env.render(&mut img).unwrap();
        let q = env.state();
        let (_, tip) = forward_kinematics([q[0], q[1]]);
        // The tip end of the link, pulled in by its radius, is solid blue.
        let p = world_to_pixel(tip, 64);
        let (c, r) = (
            p[0].clamp(0.0, 63.0) as usize,
            p[1].clamp(0.0, 63.0) as usize,
        );
        let px = &img[(r * 64 + c) * 3..(r * 64 + c) * 3 + 3];
        assert!(
            px[2] > 150 && px[0] < 150,
            "tip pixel {px:?} at {p:?} is not blue"
        );
    }
}

#[test]
fn the_elbow_limit_clamps_a_step_without_counting_as_contact() {
    let mut env = PlanarRobotEnv::new(64).unwrap();
    env.set_context(&[0.1, 0.0, -0.6]).unwrap();
    env.set_state(&[0.0, ELBOW_LIMIT - 0.05]).unwrap();
    let info = env.step(&[0.0, 1.0]).unwrap();
    // Clamped at the limit, 0.05 of the 0.12 commanded...
    assert!((env.state()[1] - ELBOW_LIMIT).abs() < 1e-6);
    // ...but `blocked` is the obstacle's alone (the health report's rows;
    // contact is tested above).
    assert!(!info.blocked);
}
