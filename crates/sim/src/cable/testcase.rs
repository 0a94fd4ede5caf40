//! The cable test-case sampler: a settled start on one side of the pole and
//! the end of a witness route over or under it as the goal; the strict suite
//! keeps only the cases a straight walk at the goal does not solve.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::env::{action_toward, random_action, walk_action};
use super::physics::{norm, sub};
use super::*;
use crate::Env;
use crate::draft::TestCaseDraft;

/// The most actions a witness may take, settling included: half of the
/// 50-step budget (the rest is the planner's slack, as on the block envs).
pub const WITNESS_BUDGET: usize = 25;
/// At most this many random moves at the end of a witness route.
const WANDER_MOVES: usize = 3;

/// Whether a cable lies on the `s` side of the pole (`s = 1`: right): its
/// gripper and its centre of mass beyond the pole's edge. Asking every node
/// to be across costs a witness 18 to 35 moves (mean 24 over 24 starts on the
/// best route found, `short_route_sweep`), more than half of the budget; the
/// centre of mass crosses in 13 to 27 (mean 17).
pub fn on_side(nodes: &[[f32; 2]], s: f32) -> bool {
    let Some(gripper) = nodes.first() else {
        return false;
    };
    let centroid = nodes.iter().map(|p| p[0]).sum::<f32>() / nodes.len() as f32;
    s * gripper[0] > POLE_RADIUS && s * centroid > POLE_RADIUS
}

/// Whether the simplest greedy route meets `goal` from the env's current
/// state within `max_steps`: the gripper walked straight at the goal's
/// gripper position at full speed (the direction kept), then held there.
/// It meets 97 of the 100 paper-literal cases (the pole lies across its line
/// in 41; the cable slides round it); what it cannot meet is a goal whose
/// cable passes the pole on the other side.
pub fn straight_walk_meets(env: &mut CableEnv, goal: &[f32], max_steps: usize) -> bool {
    let Some(target) = goal.get(..2).map(|g| [g[0], g[1]]) else {
        return false;
    };
    for _ in 0..max_steps {
        if env.is_success(&env.state(), goal) {
            return true;
        }
        let a = action_toward(env.nodes[0], target);
        env.step_clipped(a);
    }
    env.is_success(&env.state(), goal)
}

/// How near the goal's gripper a straight walk must end for its state to
/// be a wrap confuser ([`wrap_confuser`]): a third of the success test's
/// mean node distance.
pub const CONFUSER_GRIPPER_DISTANCE: f32 = 0.05;

/// A state that an agent-only view cannot tell from `goal`: the end of the
/// straight walk at the goal from `start` ([`straight_walk_meets`], the
/// env's whole step budget) when it does not meet the goal yet ends with
/// the gripper within [`CONFUSER_GRIPPER_DISTANCE`] of the goal's, i.e.
/// the gripper at the goal and, in 80 of the 100 strict cases, the cable
/// crossing the pole's vertical line on the other side from the goal's
/// (`side_of_pole`; the health report's `SideProbe::other_side`). `None` when the walk meets the goal or stops elsewhere. A latent that
/// puts this state inside the planner's goal region makes an arrival that
/// no policy can finish.
pub fn wrap_confuser(
    env: &mut CableEnv,
    start: &[f32],
    goal: &[f32],
) -> Result<Option<Vec<f32>>, crate::SimError> {
    if goal.len() < 2 {
        return Ok(None);
    }
    env.set_state(start)?;
    let budget = env.max_steps();
    if straight_walk_meets(env, goal, budget) {
        return Ok(None);
    }
    let end = env.state();
    let near = (end[0] - goal[0]).hypot(end[1] - goal[1]) <= CONFUSER_GRIPPER_DISTANCE;
    Ok(near.then_some(end))
}

/// A test case (paper A.1: "start and goal on opposite sides of the
/// obstacle"): the whole cable on one side of the pole at the start; at the
/// goal its gripper and centre of mass on the other side (see [`on_side`]),
/// both settled. The goal is the end of a witness route over or under the
/// pole of at most [`WITNESS_BUDGET`] actions; `None` when the route did not
/// get there in time (the caller draws again). `strict`: also `None` when a
/// straight walk at the goal ([`straight_walk_meets`]) meets it within the
/// episode's budget, as the block envs' strict suites leave out cases a
/// straight line solves.
pub fn sample_test_case(
    env: &mut CableEnv,
    rng: &mut ChaCha8Rng,
    strict: bool,
) -> Option<TestCaseDraft> {
    // `s = 1`: start left of the pole (x < -0.2), goal right of it; `s = -1`: the mirror.
    let s: f32 = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let start = side_start(env, rng, s)?;
    env.nodes = start;

    // Over the pole when the gripper starts above its centre line, else
    // under it (the short way round).
    let v: f32 = if start[0][1] >= 0.0 { 1.0 } else { -1.0 };
    // Rise (or sink) to just above (below) the pole, then head for the far
    // side at about the pole's height, dragging the cable over (under) it;
    // stop as soon as the cable is across. The ranges are those of the
    // shortest routes of `short_route_sweep`.
    let waypoints = [
        [
            s * rng.random_range(-0.1..=0.05),
            v * rng.random_range(0.33..=0.45),
        ],
        [
            s * rng.random_range(0.6..=0.85),
            v * rng.random_range(-0.3..=0.15),
        ],
    ];
    let mut witness: Vec<[f32; 2]> = Vec::new();
    let moves_budget = WITNESS_BUDGET - SETTLE_STEPS;
    'route: for &w in &waypoints {
        while witness.len() < moves_budget && norm(sub(w, env.nodes[0])) > 1e-4 {
            let a = action_toward(env.nodes[0], w);
            env.step_clipped(a);
            witness.push(a);
            if on_side(&env.nodes, s) {
                break 'route;
            }
        }
    }
    if !on_side(&env.nodes, s) {
        return None;
    }
    // A short wander on the goal side, so that goals are not all alike.
    let wander = rng
        .random_range(0..=WANDER_MOVES)
        .min(moves_budget - witness.len());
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
    if !on_side(&env.nodes, s) {
        return None;
    }
    let goal = env.state();
    if strict {
        env.nodes = start;
        let budget = env.max_steps();
        if straight_walk_meets(env, &goal, budget) {
            return None;
        }
    }
    Some(TestCaseDraft {
        context: Vec::new(),
        start: start.iter().flatten().copied().collect(),
        goal,
        witness: witness.iter().map(|a| a.to_vec()).collect(),
    })
}

/// A settled configuration with every node at `s * x < -0.2`: a straight cable
/// there, a short random walk whose gripper is kept at `0.4 <= -s * x <= 0.75`,
/// and settling. `None` after repeated failures.
pub(super) fn side_start(env: &mut CableEnv, rng: &mut ChaCha8Rng, s: f32) -> Option<Nodes> {
    let x_range = if s > 0.0 { [-0.8, -0.3] } else { [0.3, 0.8] };
    for _ in 0..50 {
        env.nodes = CableEnv::random_straight(rng, x_range);
        let steps = rng.random_range(10..=25);
        let mut a = random_action(rng);
        for _ in 0..steps {
            // Turned back before it nears the pole or wanders far from it.
            let x = s * (env.nodes[0][0] + STEP_SCALE * a[0]);
            if x > -0.4 {
                a[0] = -s * a[0].abs();
            } else if x < -0.75 {
                a[0] = s * a[0].abs();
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
