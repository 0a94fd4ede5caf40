//! The cable test-case sampler: a settled start on one side of the pole and
//! the end of a witness route over or under it as the goal.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::env::{action_toward, random_action, walk_action};
use super::physics::{norm, sub};
use super::*;
use crate::Env;
use crate::draft::TestCaseDraft;

/// Actions of a witness route, at most this many before the settling steps
/// (max steps is 50; the rest is slack for the planner).
const WITNESS_MOVES: usize = 40;
/// At most this many random moves at the end of a witness route.
const WANDER_MOVES: usize = 5;

/// A test case: the whole cable on one side of the pole at the start, on the
/// other side at the goal, both settled. The goal is the end of a witness
/// route over or under the pole; `None` when that route did not bring every
/// node across (the caller draws again).
pub fn sample_test_case(env: &mut CableEnv, rng: &mut ChaCha8Rng) -> Option<TestCaseDraft> {
    // `s = 1`: start left of the pole (x < -0.2), goal right of it; `s = -1`: the mirror.
    let s: f32 = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let start = side_start(env, rng, s)?;
    env.nodes = start;

    let v: f32 = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    // Rise (or sink) near the pole, then head for the far lower (upper)
    // corner, sliding round the pole if the line passes it. The cable is
    // dragged over (under) the pole; it drapes over it until the gripper is
    // about 0.6 below (above) the centre line on the far side, then slides off
    // and hangs from the gripper entirely on the far side (see the ignored
    // `route_sweep` test for how the ranges were found).
    let waypoints = [
        [
            s * rng.random_range(-0.35..=0.0),
            v * rng.random_range(0.4..=0.65),
        ],
        [
            s * rng.random_range(0.8..=0.95),
            -v * rng.random_range(0.65..=0.85),
        ],
    ];
    let mut witness: Vec<[f32; 2]> = Vec::new();
    drive(env, &waypoints, WITNESS_MOVES, &mut witness);
    // A short wander on the goal side, so that goals are not all alike.
    let wander = rng
        .random_range(0..=WANDER_MOVES)
        .min(WITNESS_MOVES - witness.len());
    let mut a = random_action(rng);
    for _ in 0..wander {
        if s * (env.nodes[0][0] + STEP_SCALE * a[0]) < 0.45 {
            a[0] = s * a[0].abs();
        }
        env.step_clipped(a);
        witness.push(a);
        a = walk_action(rng, a);
    }
    for _ in 0..SETTLE_STEPS {
        env.step_clipped([0.0, 0.0]);
        witness.push([0.0, 0.0]);
    }
    if !env.nodes.iter().all(|p| s * p[0] > POLE_RADIUS) {
        return None;
    }
    Some(TestCaseDraft {
        context: Vec::new(),
        start: start.iter().flatten().copied().collect(),
        goal: env.state(),
        witness: witness.iter().map(|a| a.to_vec()).collect(),
    })
}

/// Move the gripper straight from waypoint to waypoint, appending the actions
/// to `actions` while it holds fewer than `budget`.
pub(super) fn drive(
    env: &mut CableEnv,
    waypoints: &[[f32; 2]],
    budget: usize,
    actions: &mut Vec<[f32; 2]>,
) {
    for &w in waypoints {
        while actions.len() < budget && norm(sub(w, env.nodes[0])) > 1e-4 {
            let a = action_toward(env.nodes[0], w);
            env.step_clipped(a);
            actions.push(a);
        }
    }
}

/// A settled configuration with every node at `s * x < -0.2`: a straight cable
/// there, a short random walk whose gripper is turned back before it nears the
/// pole, and settling. `None` after repeated failures.
pub(super) fn side_start(env: &mut CableEnv, rng: &mut ChaCha8Rng, s: f32) -> Option<Nodes> {
    let x_range = if s > 0.0 { [-0.95, -0.3] } else { [0.3, 0.95] };
    for _ in 0..50 {
        env.nodes = CableEnv::random_straight(rng, x_range);
        let steps = rng.random_range(10..=25);
        let mut a = random_action(rng);
        for _ in 0..steps {
            if s * (env.nodes[0][0] + STEP_SCALE * a[0]) > -0.4 {
                a[0] = -s * a[0].abs();
            }
            env.step_clipped(a);
            a = walk_action(rng, a);
        }
        env.settle();
        if env.nodes.iter().all(|p| s * p[0] < -POLE_RADIUS) {
            return Some(env.nodes);
        }
    }
    None
}
