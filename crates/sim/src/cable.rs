//! `cable`: a cable of length 1 gripped at one end, pushed around a fixed pole.
//!
//! The cable is a chain of 16 capsule segments joined by revolute impulse
//! joints in rapier2d, simulated quasi-statically: no gravity, heavy damping,
//! and several physics sub-steps per env step, during which the gripped end
//! (a kinematic body) moves in a straight line by `0.08 * a`.
//!
//! The true state is the 17 node positions and nothing else: every env step
//! rebuilds the physics world from the nodes with zero velocities. That costs a
//! little time (the world is tiny), but it makes a step an exact function of
//! the 34 numbers, so `set_state(state())` changes nothing, a stored test case
//! replays bit for bit, and the oracle's one-step model is the env itself.
//! Inertia that would carry over between env steps is dropped on purpose: a
//! cable dragged over a table stops when the hand stops.
//!
//! The cable does not collide with itself (top-down, a cable lying on a table
//! may cross over itself); it collides with the pole and the workspace walls.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rapier2d::prelude::{
    ColliderBuilder, Group, InteractionGroups, InteractionTestMode, PhysicsWorld, Pose,
    RevoluteJointBuilder, RigidBodyBuilder, RigidBodyHandle, Rotation, Vector,
};

use crate::render::{AGENT, Canvas, GRIPPER, OBSTACLE, WHITE};
use crate::testcases::TestCaseDraft;
use crate::{Env, SimError, StepInfo, sanitize_action};

/// Number of capsule segments.
pub const SEGMENTS: usize = 16;
/// Number of nodes (segment endpoints); node 0 is the gripped end.
pub const NODES: usize = SEGMENTS + 1;
/// Total cable length.
pub const CABLE_LENGTH: f32 = 1.0;
/// Length of one segment.
pub const SEGMENT_LENGTH: f32 = CABLE_LENGTH / SEGMENTS as f32;
/// Capsule radius of the segments (physics and drawing). A little above the
/// spec's "about 0.02" so that the cable is 1.6 px wide at 64x64.
pub const CABLE_RADIUS: f32 = 0.025;
/// Radius of the fixed pole at the origin.
pub const POLE_RADIUS: f32 = 0.2;
/// Gripper displacement per unit action per env step.
pub const STEP_SCALE: f32 = 0.08;
/// Mean node distance below which a state meets its goal.
pub const SUCCESS_DISTANCE: f32 = 0.15;
/// Relative tolerance on consecutive node distances accepted by `set_state`.
pub const LENGTH_TOLERANCE: f32 = 0.2;
/// Physics sub-steps per env step.
pub const SUBSTEPS: usize = 8;
/// Physics time step. Only the ratio to the damping matters (the motion is
/// quasi-static); with it the gripper moves at 0.6 length units per second.
pub const DT: f32 = 1.0 / 60.0;
/// Linear velocity damping of the segments (1/s): a quarter of the velocity
/// goes per sub-step, so segments move only while they are pulled.
pub const LINEAR_DAMPING: f32 = 20.0;
/// Angular velocity damping of the segments (1/s).
pub const ANGULAR_DAMPING: f32 = 20.0;
/// Solver iterations per physics sub-step: with them the worst joint error seen
/// in random walks at full speed is about 0.004 (6 % of a segment).
pub const SOLVER_ITERATIONS: usize = 4;
/// Radius of the disk drawn at the gripper.
pub const GRIPPER_DRAW_RADIUS: f32 = 0.035;

/// The gripper (a point) is kept this far from the pole centre, so that the
/// first segment's capsule can touch the pole but never be forced into it.
const GRIPPER_POLE_CLEARANCE: f32 = POLE_RADIUS + CABLE_RADIUS;
/// The gripper is kept inside `[-GRIPPER_BOUND, GRIPPER_BOUND]^2` for the same
/// reason with the walls.
const GRIPPER_BOUND: f32 = 1.0 - CABLE_RADIUS;
/// Segment density: only mass ratios matter; this gives segments a mass of
/// order 0.1 so that solver tolerances (tuned for human-sized bodies) apply.
const SEGMENT_DENSITY: f32 = 50.0;
/// Zero-action steps that let a configuration relax after a random walk.
const SETTLE_STEPS: usize = 3;
/// Standard deviation of the action random walk of the data-collection process.
const ACTION_NOISE: f32 = 0.3;

type Nodes = [[f32; 2]; NODES];

const SEGMENT_GROUP: Group = Group::GROUP_1;
const STATIC_GROUP: Group = Group::GROUP_2;

pub struct CableEnv {
    nodes: Nodes,
    background: Canvas,
    frame: Canvas,
}

fn sub(a: [f32; 2], b: [f32; 2]) -> [f32; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

fn norm(v: [f32; 2]) -> f32 {
    v[0].hypot(v[1])
}

/// Distance from the origin to the segment `a-b`.
fn segment_origin_distance(a: [f32; 2], b: [f32; 2]) -> f32 {
    let d = sub(b, a);
    let len2 = d[0] * d[0] + d[1] * d[1];
    let t = if len2 > 0.0 {
        (-(a[0] * d[0] + a[1] * d[1]) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    norm([a[0] + t * d[0], a[1] + t * d[1]])
}

/// Keep a gripper target inside the workspace and outside the pole; `true`
/// when it had to be moved. Pushing radially out of the pole makes a motion
/// into the pole slide around it rather than stop dead.
fn constrain_gripper(p: [f32; 2]) -> ([f32; 2], bool) {
    let mut q = [
        p[0].clamp(-GRIPPER_BOUND, GRIPPER_BOUND),
        p[1].clamp(-GRIPPER_BOUND, GRIPPER_BOUND),
    ];
    let mut moved = q != p;
    let r = norm(q);
    if r < GRIPPER_POLE_CLEARANCE {
        // The exact centre has no outward direction; any fixed one will do.
        let dir = if r > 1e-6 {
            [q[0] / r, q[1] / r]
        } else {
            [1.0, 0.0]
        };
        q = [
            dir[0] * GRIPPER_POLE_CLEARANCE,
            dir[1] * GRIPPER_POLE_CLEARANCE,
        ];
        moved = true;
    }
    (q, moved)
}

fn nodes_from_slice(state: &[f32]) -> Result<Nodes, SimError> {
    if state.len() != 2 * NODES {
        return Err(SimError::InvalidState(format!(
            "cable state must have {} values (the {NODES} node positions x0, y0, ..., x16, y16), got {}",
            2 * NODES,
            state.len()
        )));
    }
    let mut nodes = [[0.0; 2]; NODES];
    for (k, (node, xy)) in nodes.iter_mut().zip(state.chunks_exact(2)).enumerate() {
        if !xy.iter().all(|v| v.is_finite()) {
            return Err(SimError::InvalidState(format!(
                "cable node {k} is ({}, {}): positions must be finite",
                xy[0], xy[1]
            )));
        }
        if xy[0].abs() > 1.0 || xy[1].abs() > 1.0 {
            return Err(SimError::InvalidState(format!(
                "cable node {k} at ({}, {}) is outside the workspace [-1, 1]^2",
                xy[0], xy[1]
            )));
        }
        *node = [xy[0], xy[1]];
    }
    for k in 0..SEGMENTS {
        let d = norm(sub(nodes[k + 1], nodes[k]));
        if (d - SEGMENT_LENGTH).abs() > LENGTH_TOLERANCE * SEGMENT_LENGTH {
            return Err(SimError::InvalidState(format!(
                "cable nodes {k} and {} are {d} apart; segments are {SEGMENT_LENGTH} long \
                 (tolerance {}%)",
                k + 1,
                LENGTH_TOLERANCE * 100.0
            )));
        }
        let r = segment_origin_distance(nodes[k], nodes[k + 1]);
        if r < POLE_RADIUS {
            return Err(SimError::InvalidState(format!(
                "cable segment {k} (nodes {k}-{}) comes within {r} of the pole centre, \
                 inside the pole of radius {POLE_RADIUS}",
                k + 1
            )));
        }
    }
    Ok(nodes)
}

/// Mean distance between corresponding nodes, or infinity for malformed input.
fn mean_node_distance(a: &[f32], b: &[f32]) -> f32 {
    if a.len() != 2 * NODES || b.len() != 2 * NODES {
        return f32::INFINITY;
    }
    let sum: f32 = a
        .chunks_exact(2)
        .zip(b.chunks_exact(2))
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
        .sum();
    sum / NODES as f32
}

/// The physics world of one env step.
struct World {
    world: PhysicsWorld,
    gripper: RigidBodyHandle,
    segments: Vec<RigidBodyHandle>,
}

impl World {
    /// Build the world at rest from node positions. Always inserting in the
    /// same order keeps handles and solver order, hence results, identical.
    fn new(nodes: &Nodes) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::ZERO;
        let p = &mut world.integration_parameters;
        p.dt = DT;
        p.num_solver_iterations = SOLVER_ITERATIONS;
        // Recycled contacts may be stale by up to 0.05 (rapier's default), twice
        // the cable radius: the cable could sink into the pole.
        p.contact_recycling = false;

        let gripper = world.insert_body(
            RigidBodyBuilder::kinematic_position_based()
                .translation(Vector::new(nodes[0][0], nodes[0][1]))
                .can_sleep(false),
        );
        let segment_groups =
            InteractionGroups::new(SEGMENT_GROUP, STATIC_GROUP, InteractionTestMode::And);
        let mut segments = Vec::with_capacity(SEGMENTS);
        for k in 0..SEGMENTS {
            let (a, b) = (nodes[k], nodes[k + 1]);
            let d = sub(b, a);
            let len = norm(d);
            // set_state guarantees len > 0; the orientation comes straight from
            // the node difference so that no trigonometry rounds it.
            let rotation = Rotation::from_cos_sin_unchecked(d[0] / len, d[1] / len);
            let centre = Vector::new(0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]));
            let (handle, _) = world.insert(
                RigidBodyBuilder::dynamic()
                    .pose(Pose::from_parts(centre, rotation))
                    .linear_damping(LINEAR_DAMPING)
                    .angular_damping(ANGULAR_DAMPING)
                    .can_sleep(false),
                ColliderBuilder::capsule_x(0.5 * SEGMENT_LENGTH, CABLE_RADIUS)
                    .density(SEGMENT_DENSITY)
                    .friction(0.0)
                    .collision_groups(segment_groups),
            );
            segments.push(handle);
        }
        let half = 0.5 * SEGMENT_LENGTH;
        world.insert_impulse_joint(
            gripper,
            segments[0],
            RevoluteJointBuilder::new()
                .local_anchor1(Vector::ZERO)
                .local_anchor2(Vector::new(-half, 0.0))
                .contacts_enabled(false),
        );
        for k in 0..SEGMENTS - 1 {
            world.insert_impulse_joint(
                segments[k],
                segments[k + 1],
                RevoluteJointBuilder::new()
                    .local_anchor1(Vector::new(half, 0.0))
                    .local_anchor2(Vector::new(-half, 0.0))
                    .contacts_enabled(false),
            );
        }

        let static_groups =
            InteractionGroups::new(STATIC_GROUP, SEGMENT_GROUP, InteractionTestMode::And);
        world.insert_collider(
            ColliderBuilder::ball(POLE_RADIUS)
                .friction(0.0)
                .collision_groups(static_groups),
            None,
        );
        // Walls: thick boxes just outside the workspace, so that nothing can
        // tunnel through them within a sub-step.
        let (t, l) = (0.25, 1.5);
        for (c, hx, hy) in [
            ([-1.0 - t, 0.0], t, l),
            ([1.0 + t, 0.0], t, l),
            ([0.0, -1.0 - t], l, t),
            ([0.0, 1.0 + t], l, t),
        ] {
            world.insert_collider(
                ColliderBuilder::cuboid(hx, hy)
                    .translation(Vector::new(c[0], c[1]))
                    .friction(0.0)
                    .collision_groups(static_groups),
                None,
            );
        }
        World {
            world,
            gripper,
            segments,
        }
    }

    /// Node positions: the gripper, then the midpoints of the two anchors of
    /// each joint (they differ by the joint error), then the free end.
    fn nodes(&self, gripper: [f32; 2]) -> Nodes {
        let half = 0.5 * SEGMENT_LENGTH;
        let end = |k: usize, sign: f32| {
            let p = self.world.bodies[self.segments[k]]
                .position()
                .transform_point(Vector::new(sign * half, 0.0));
            [p.x, p.y]
        };
        let mut nodes = [[0.0; 2]; NODES];
        nodes[0] = gripper;
        for (k, node) in nodes.iter_mut().enumerate().take(SEGMENTS).skip(1) {
            let (a, b) = (end(k - 1, 1.0), end(k, -1.0));
            *node = [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])];
        }
        nodes[SEGMENTS] = end(SEGMENTS - 1, 1.0);
        restore_lengths(&mut nodes);
        nodes
    }
}

/// The joint solver leaves small errors (and under a hard pull against the
/// pole or into a corner, errors of a third of a segment) between the gripper
/// and the chain. Since every step rebuilds the chain from the nodes, such an
/// error would be baked into the state, which `set_state` must accept again.
/// So the read-out walks from the gripper outward and puts each node at
/// exactly one segment length from its predecessor, in the direction the
/// physics left it, turned about the predecessor just as far as needed to
/// stay at `CLEAR` from the pole's centre and inside the workspace: lengths
/// stay exact and, with both ends of a segment at `CLEAR`, its axis stays
/// outside the pole.
fn restore_lengths(nodes: &mut Nodes) {
    const CLEAR: f32 = POLE_RADIUS + 0.01;
    const TURNS: usize = 96;
    let ok = |q: [f32; 2]| norm(q) >= CLEAR && q[0].abs() <= 1.0 && q[1].abs() <= 1.0;
    for i in 1..NODES {
        let p = nodes[i - 1];
        let d = sub(nodes[i], p);
        let theta = if norm(d) > 1e-9 {
            d[1].atan2(d[0])
        } else {
            p[1].atan2(p[0])
        };
        let at = |t: f32| {
            [
                p[0] + SEGMENT_LENGTH * t.cos(),
                p[1] + SEGMENT_LENGTH * t.sin(),
            ]
        };
        // The smallest turn (either way) that satisfies both constraints.
        let turn = (0..=TURNS)
            .flat_map(|k| {
                let dt = k as f32 * std::f32::consts::PI / TURNS as f32;
                [theta + dt, theta - dt]
            })
            .map(at)
            .find(|&q| ok(q));
        nodes[i] = turn.unwrap_or_else(|| at(theta));
    }
}

/// One env step from `nodes` with a clipped action; also says whether the
/// gripper was held back by the pole or the workspace boundary.
fn advance(nodes: &Nodes, a: [f32; 2]) -> (Nodes, bool) {
    let mut w = World::new(nodes);
    let g0 = nodes[0];
    let d = [STEP_SCALE * a[0], STEP_SCALE * a[1]];
    let mut blocked = false;
    let mut gripper = g0;
    for k in 1..=SUBSTEPS {
        let t = k as f32 / SUBSTEPS as f32;
        let (target, moved) = constrain_gripper([g0[0] + t * d[0], g0[1] + t * d[1]]);
        blocked |= moved;
        gripper = target;
        w.world.bodies[w.gripper].set_next_kinematic_translation(Vector::new(target[0], target[1]));
        w.world.step();
    }
    (w.nodes(gripper), blocked)
}

/// The action that moves the gripper from `from` straight toward `to`,
/// scaled (not clipped per component) so that the direction is kept.
fn action_toward(from: [f32; 2], to: [f32; 2]) -> [f32; 2] {
    let a = [
        (to[0] - from[0]) / STEP_SCALE,
        (to[1] - from[1]) / STEP_SCALE,
    ];
    let m = a[0].abs().max(a[1].abs());
    if m > 1.0 { [a[0] / m, a[1] / m] } else { a }
}

/// Next action of the data-collection random walk: `clip(a + N(0, 0.3^2))`.
fn walk_action(rng: &mut ChaCha8Rng, a: [f32; 2]) -> [f32; 2] {
    // A constant, valid standard deviation: construction cannot fail, but a
    // failure must not panic either, so fall back to no noise.
    let noise = Normal::new(0.0, ACTION_NOISE).ok();
    let mut n = || noise.map_or(0.0, |d| d.sample(rng));
    [(a[0] + n()).clamp(-1.0, 1.0), (a[1] + n()).clamp(-1.0, 1.0)]
}

fn random_action(rng: &mut ChaCha8Rng) -> [f32; 2] {
    [rng.random_range(-1.0..=1.0), rng.random_range(-1.0..=1.0)]
}

/// A straight cable from `start` along angle `angle`, if it lies in the free
/// workspace with a margin.
fn straight_cable(start: [f32; 2], angle: f32) -> Option<Nodes> {
    let (s, c) = angle.sin_cos();
    let mut nodes = [[0.0; 2]; NODES];
    for (k, node) in nodes.iter_mut().enumerate() {
        let l = k as f32 * SEGMENT_LENGTH;
        *node = [start[0] + l * c, start[1] + l * s];
    }
    let bound = GRIPPER_BOUND - 0.01;
    let inside = nodes
        .iter()
        .all(|p| p[0].abs() <= bound && p[1].abs() <= bound);
    let clear = (0..SEGMENTS)
        .all(|k| segment_origin_distance(nodes[k], nodes[k + 1]) >= GRIPPER_POLE_CLEARANCE + 0.01);
    (inside && clear).then_some(nodes)
}

/// A known-valid start used only if rejection sampling fails (it cannot in
/// practice: about half of all random straight cables are valid).
fn fallback_cable() -> Nodes {
    let mut nodes = [[0.0; 2]; NODES];
    for (k, node) in nodes.iter_mut().enumerate() {
        *node = [-0.5 + k as f32 * SEGMENT_LENGTH, 0.6];
    }
    nodes
}

impl CableEnv {
    pub fn new(resolution: usize) -> Result<Self, SimError> {
        let mut env = CableEnv {
            nodes: fallback_cable(),
            background: Canvas::new(resolution)?,
            frame: Canvas::new(resolution)?,
        };
        env.background.clear(WHITE);
        env.background
            .fill_circle([0.0, 0.0], POLE_RADIUS, OBSTACLE);
        Ok(env)
    }

    /// The node positions, node 0 first.
    pub fn nodes(&self) -> &[[f32; 2]; NODES] {
        &self.nodes
    }

    /// Step with an already clipped action (internal walks and witnesses).
    fn step_clipped(&mut self, a: [f32; 2]) {
        self.nodes = advance(&self.nodes, a).0;
    }

    fn settle(&mut self) {
        for _ in 0..SETTLE_STEPS {
            self.step_clipped([0.0, 0.0]);
        }
    }

    /// A random straight cable, rejection-sampled in `x_range`.
    fn random_straight(rng: &mut ChaCha8Rng, x_range: [f32; 2]) -> Nodes {
        for _ in 0..1000 {
            let start = [
                rng.random_range(x_range[0]..=x_range[1]),
                rng.random_range(-0.95..=0.95),
            ];
            let angle = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
            if let Some(n) = straight_cable(start, angle)
                .filter(|n| n.iter().all(|p| p[0] >= x_range[0] && p[0] <= x_range[1]))
            {
                return n;
            }
        }
        fallback_cable()
    }
}

impl Env for CableEnv {
    fn name(&self) -> &str {
        "cable"
    }
    fn action_dim(&self) -> usize {
        2
    }
    fn state_dim(&self) -> usize {
        2 * NODES
    }
    fn max_steps(&self) -> usize {
        50
    }
    fn latent_dim(&self) -> usize {
        16
    }

    fn reset(&mut self, rng: &mut ChaCha8Rng) {
        self.nodes = Self::random_straight(rng, [-0.95, 0.95]);
        let steps = rng.random_range(20..=40);
        let mut a = random_action(rng);
        for _ in 0..steps {
            self.step_clipped(a);
            a = walk_action(rng, a);
        }
        self.settle();
    }

    fn set_state(&mut self, state: &[f32]) -> Result<(), SimError> {
        self.nodes = nodes_from_slice(state)?;
        Ok(())
    }

    fn state(&self) -> Vec<f32> {
        self.nodes.iter().flatten().copied().collect()
    }

    fn step(&mut self, action: &[f32]) -> Result<StepInfo, SimError> {
        let (a, clipped) = sanitize_action::<2>(action)?;
        let (nodes, blocked) = advance(&self.nodes, a);
        self.nodes = nodes;
        Ok(StepInfo { clipped, blocked })
    }

    fn resolution(&self) -> usize {
        self.frame.size()
    }

    fn render(&mut self, out: &mut [u8]) -> Result<(), SimError> {
        self.frame.copy_from(&self.background);
        for k in 0..SEGMENTS {
            self.frame
                .capsule(self.nodes[k], self.nodes[k + 1], CABLE_RADIUS, AGENT);
        }
        self.frame
            .fill_circle(self.nodes[0], GRIPPER_DRAW_RADIUS, GRIPPER);
        self.frame.write_rgb(out)
    }

    fn render_scene(&mut self, out: &mut [u8]) -> Result<(), SimError> {
        self.background.write_rgb(out)
    }

    fn is_success(&self, state: &[f32], goal: &[f32]) -> bool {
        mean_node_distance(state, goal) < SUCCESS_DISTANCE
    }

    fn distance(&self, a: &[f32], b: &[f32]) -> f32 {
        mean_node_distance(a, b)
    }

    fn reachable(&mut self, from: &[f32], to: &[f32], tol: f32) -> bool {
        let (Ok(start), true) = (nodes_from_slice(from), to.len() == 2 * NODES) else {
            return false;
        };
        let direct = action_toward(start[0], [to[0], to[1]]);
        // The direct action first; the per-component clip of the same move
        // goes further along the dominant axis and sometimes fits better.
        let raw = [
            (to[0] - start[0][0]) / STEP_SCALE,
            (to[1] - start[0][1]) / STEP_SCALE,
        ];
        let clipped = [raw[0].clamp(-1.0, 1.0), raw[1].clamp(-1.0, 1.0)];
        let mut tried = Vec::with_capacity(2);
        for a in [direct, clipped] {
            if tried.contains(&a) {
                continue;
            }
            tried.push(a);
            let (next, _) = advance(&start, a);
            let flat: Vec<f32> = next.iter().flatten().copied().collect();
            if mean_node_distance(&flat, to) <= tol {
                return true;
            }
        }
        false
    }

    fn agent_position(&self, state: &[f32]) -> [f32; 2] {
        match state {
            [x, y, ..] => [*x, *y],
            _ => [f32::NAN, f32::NAN],
        }
    }
}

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
fn drive(env: &mut CableEnv, waypoints: &[[f32; 2]], budget: usize, actions: &mut Vec<[f32; 2]>) {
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
fn side_start(env: &mut CableEnv, rng: &mut ChaCha8Rng, s: f32) -> Option<Nodes> {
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

#[cfg(test)]
mod tests {
    use proptest::prelude::*;
    use rand::SeedableRng;

    use super::*;
    use crate::render::world_to_pixel;

    fn env() -> CableEnv {
        match CableEnv::new(64) {
            Ok(e) => e,
            Err(e) => panic!("{e}"),
        }
    }

    fn seeded(seed: u64) -> (CableEnv, ChaCha8Rng) {
        let mut e = env();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        e.reset(&mut rng);
        (e, rng)
    }

    fn image(e: &mut CableEnv) -> Vec<u8> {
        let mut out = vec![0; 64 * 64 * 3];
        if let Err(err) = e.render(&mut out) {
            panic!("{err}");
        }
        out
    }

    /// Largest joint error and smallest distance from the pole centre to a
    /// segment axis.
    fn joint_and_pole(n: &Nodes) -> (f32, f32) {
        (0..SEGMENTS).fold((0.0f32, f32::INFINITY), |(j, p), k| {
            let err = (norm(sub(n[k + 1], n[k])) - SEGMENT_LENGTH).abs();
            (j.max(err), p.min(segment_origin_distance(n[k], n[k + 1])))
        })
    }

    /// Checks every step of a run must pass; returns a description of the
    /// first violation.
    fn check_invariants(e: &CableEnv) -> Result<(), String> {
        let (joint, pole) = joint_and_pole(&e.nodes);
        if joint >= 0.02 {
            return Err(format!("joint error {joint}"));
        }
        // The capsule surface may dip into the pole by the contact tolerance,
        // far less than the cable radius; the axis must stay outside it.
        if pole < POLE_RADIUS {
            return Err(format!("segment axis {pole} from the pole centre"));
        }
        if norm(e.nodes[0]) < GRIPPER_POLE_CLEARANCE - 1e-5 {
            return Err(format!(
                "gripper {:?} inside the pole clearance",
                e.nodes[0]
            ));
        }
        nodes_from_slice(&e.state())
            .map(|_| ())
            .map_err(|err| err.to_string())
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]

        /// Random action sequences, clipped ones included, never tear the
        /// cable, push it into the pole or out of the workspace. Half of the
        /// moves aim the gripper at the pole centre (plus noise), so that the
        /// cable is dragged round and pressed onto the pole, not only moved
        /// about in free space.
        #[test]
        fn cable_stays_joined_and_outside_the_pole(
            seed in any::<u64>(),
            actions in prop::collection::vec((any::<bool>(), -1.5f32..1.5, -1.5f32..1.5), 30),
        ) {
            let (mut e, _) = seeded(seed);
            prop_assert!(check_invariants(&e).is_ok(), "after reset: {:?}", check_invariants(&e));
            for (t, (at_pole, x, y)) in actions.into_iter().enumerate() {
                let a = if at_pole {
                    let g = e.nodes[0];
                    let to = action_toward(g, [0.0, 0.0]);
                    [to[0] + 0.5 * x, to[1] + 0.5 * y]
                } else {
                    [x, y]
                };
                let info = e.step(&a);
                prop_assert!(info.is_ok());
                let res = check_invariants(&e);
                prop_assert!(res.is_ok(), "step {}: {:?}", t, res);
            }
        }
    }

    #[test]
    fn pressing_into_the_pole_and_walls_is_held_back() {
        // A vertical cable left of the pole; push the gripper at the pole centre.
        let Some(nodes) = straight_cable([-0.3, 0.4], -std::f32::consts::FRAC_PI_2) else {
            panic!("test cable invalid")
        };
        let mut e = env();
        e.nodes = nodes;
        let mut blocked = false;
        for _ in 0..15 {
            blocked |= e.step(&[0.75, -1.0]).map(|i| i.blocked).unwrap_or(false);
            assert_eq!(check_invariants(&e), Ok(()));
        }
        assert!(blocked, "the pole must stop the gripper");
        // Now the far corner: the gripper stops at the wall, the cable inside.
        let mut blocked = false;
        for _ in 0..30 {
            blocked |= e.step(&[1.0, 1.0]).map(|i| i.blocked).unwrap_or(false);
            assert_eq!(check_invariants(&e), Ok(()));
        }
        assert!(blocked);
        assert_eq!(e.nodes[0], [GRIPPER_BOUND, GRIPPER_BOUND]);
    }

    #[test]
    fn same_seed_and_actions_give_identical_states_and_images() {
        let run = || {
            let (mut e, mut rng) = seeded(42);
            let mut a = random_action(&mut rng);
            let mut states = Vec::new();
            let mut images = Vec::new();
            for _ in 0..10 {
                assert!(e.step(&a).is_ok());
                a = walk_action(&mut rng, a);
                states.push(e.state());
                images.push(image(&mut e));
            }
            (states, images)
        };
        let (s1, i1) = run();
        let (s2, i2) = run();
        assert_eq!(s1, s2);
        assert!(i1 == i2, "images differ");
        let (other, _) = seeded(43);
        assert_ne!(other.state(), s1[0]);
    }

    /// The state is the whole state: restoring it and continuing is
    /// bit-identical to not restoring (no tolerance).
    #[test]
    fn set_state_round_trips_exactly() {
        let (mut a, mut rng) = seeded(5);
        let snapshot = a.state();
        let mut b = env();
        assert!(b.set_state(&snapshot).is_ok());
        assert_eq!(b.state(), snapshot);
        let mut act = random_action(&mut rng);
        for _ in 0..12 {
            assert!(a.step(&act).is_ok());
            assert!(b.step(&act).is_ok());
            assert_eq!(a.state(), b.state());
            // Restoring mid-run must not change anything either.
            assert!(b.set_state(&a.state()).is_ok());
            act = walk_action(&mut rng, act);
        }
        assert!(image(&mut a) == image(&mut b));
    }

    #[test]
    fn invalid_actions_error_and_leave_the_state_unchanged() {
        let (mut e, _) = seeded(1);
        let before = e.state();
        for bad in [
            [f32::NAN, 0.0],
            [0.0, f32::INFINITY],
            [f32::NEG_INFINITY, 1.0],
        ] {
            assert!(matches!(e.step(&bad), Err(SimError::InvalidAction(_))));
            assert_eq!(e.state(), before);
        }
        assert!(matches!(e.step(&[0.1]), Err(SimError::InvalidAction(_))));
        assert!(matches!(
            e.step(&[0.1, 0.2, 0.3]),
            Err(SimError::InvalidAction(_))
        ));
        assert_eq!(e.state(), before);
    }

    #[test]
    fn invalid_states_are_refused_with_clear_messages() {
        let (mut e, _) = seeded(2);
        let good = e.state();
        let message = |e: &mut CableEnv, s: &[f32]| match e.set_state(s) {
            Err(SimError::InvalidState(m)) => m,
            other => panic!("expected InvalidState, got {other:?}"),
        };
        let m = message(&mut e, &good[..33]);
        assert!(m.contains("34") && m.contains("33"), "{m}");

        let mut s = good.clone();
        s[7] = f32::NAN;
        assert!(message(&mut e, &s).contains("node 3"));

        let mut s = good.clone();
        s[0] = 1.5;
        assert!(message(&mut e, &s).contains("outside the workspace"));

        // Node 16 pulled away: segment 15 is stretched.
        let mut s = good.clone();
        s[32] += 0.03;
        let m = message(&mut e, &s);
        assert!(m.contains("nodes 15 and 16"), "{m}");

        // A straight cable through the pole centre.
        let through: Vec<f32> = (0..NODES)
            .flat_map(|k| [-0.5 + k as f32 * SEGMENT_LENGTH, 0.0])
            .collect();
        assert!(message(&mut e, &through).contains("pole"));

        // Nothing changed by the refusals.
        assert_eq!(e.state(), good);
    }

    #[test]
    fn gripper_moves_by_the_scaled_action_when_unobstructed() {
        let Some(nodes) = straight_cable([-0.45, 0.55], 0.0) else {
            panic!("test cable invalid")
        };
        let mut e = env();
        e.nodes = nodes;
        for a in [[0.5f32, -0.25], [1.0, 1.0], [-0.3, 0.0]] {
            let before = e.nodes[0];
            let info = e.step(&a).unwrap_or_default();
            assert_eq!(
                info,
                StepInfo {
                    clipped: false,
                    blocked: false
                }
            );
            for i in 0..2 {
                assert!((e.nodes[0][i] - before[i] - STEP_SCALE * a[i]).abs() < 1e-6);
            }
        }
        let before = e.nodes[0];
        let info = e.step(&[3.0, -0.5]).unwrap_or_default();
        assert!(info.clipped && !info.blocked);
        assert!((e.nodes[0][0] - before[0] - STEP_SCALE).abs() < 1e-6);
        // The rest of the cable follows the pull: the free end moved too.
        assert!(norm(sub(e.nodes[SEGMENTS], nodes[SEGMENTS])) > 0.01);
    }

    #[test]
    fn test_cases_cross_the_pole_and_their_witnesses_replay() {
        let mut e = env();
        let mut rng = ChaCha8Rng::seed_from_u64(0x7E57);
        let mut found = 0;
        let mut sides = Vec::new();
        for _ in 0..15 {
            let Some(tc) = sample_test_case(&mut e, &mut rng) else {
                continue;
            };
            found += 1;
            let s = if tc.start[0] < 0.0 { 1.0 } else { -1.0 };
            sides.push(s);
            assert!(
                tc.start.chunks(2).all(|p| s * p[0] < -POLE_RADIUS),
                "start {:?}",
                tc.start
            );
            assert!(
                tc.goal.chunks(2).all(|p| s * p[0] > POLE_RADIUS),
                "goal {:?}",
                tc.goal
            );
            assert!(tc.context.is_empty());
            assert!(
                tc.witness.len() <= e.max_steps(),
                "witness of {}",
                tc.witness.len()
            );
            // Replay through the public interface on a fresh env.
            let mut replay = env();
            assert!(replay.set_state(&tc.start).is_ok());
            assert!(!replay.is_success(&tc.start, &tc.goal));
            for a in &tc.witness {
                assert!(replay.step(a).is_ok());
            }
            assert!(replay.is_success(&replay.state(), &tc.goal));
            assert_eq!(replay.state(), tc.goal);
            if found == 6 {
                break;
            }
        }
        assert_eq!(found, 6, "too many rejected test cases");
        assert!(
            sides.contains(&1.0) && sides.contains(&-1.0),
            "one side only: {sides:?}"
        );
    }

    #[test]
    fn green_pixels_centre_on_the_cable() {
        for seed in 0..12 {
            let (mut e, _) = seeded(100 + seed);
            let img = image(&mut e);
            let grip = world_to_pixel(e.nodes[0], 64);
            let exclude = GRIPPER_DRAW_RADIUS * 32.0 + 1.5;
            // Green-ish pixels away from the gripper disk.
            let (mut sum, mut count) = ([0.0f32; 2], 0.0f32);
            for (i, px) in img.chunks_exact(3).enumerate() {
                let (r, g, b) = (i32::from(px[0]), i32::from(px[1]), i32::from(px[2]));
                let c = [(i % 64) as f32 + 0.5, (i / 64) as f32 + 0.5];
                if g > r + 40 && g > b + 40 && norm(sub(c, grip)) > exclude {
                    sum = [sum[0] + c[0], sum[1] + c[1]];
                    count += 1.0;
                }
            }
            assert!(count > 20.0, "only {count} green pixels");
            // Every node is drawn where the state says: a cable-coloured pixel
            // lies within one pixel of it. (A centroid against the node mean
            // is biased where the cable folds onto itself.)
            for (k, node) in e.nodes.iter().enumerate() {
                let p = world_to_pixel(*node, 64);
                let near = (-1i32..=1).any(|dy| {
                    (-1i32..=1).any(|dx| {
                        let (x, y) = (p[0] as i32 + dx, p[1] as i32 + dy);
                        (0..64).contains(&x) && (0..64).contains(&y) && {
                            let px = &img[3 * (64 * y as usize + x as usize)..][..3];
                            let (r, g, b) = (i32::from(px[0]), i32::from(px[1]), i32::from(px[2]));
                            g > r + 40 && g > b + 40
                        }
                    })
                });
                assert!(near, "seed {seed}: no cable pixel near node {k} at {p:?}");
            }
            // Tighter: without the gripper, the pixels centre on the cable axis.
            let got = [sum[0] / count, sum[1] / count];
            let (mut axis, mut n) = ([0.0f32; 2], 0.0f32);
            for k in 0..SEGMENTS {
                for j in 0..50 {
                    let t = (j as f32 + 0.5) / 50.0;
                    let (a, b) = (e.nodes[k], e.nodes[k + 1]);
                    let p =
                        world_to_pixel([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])], 64);
                    if norm(sub(p, grip)) > exclude {
                        axis = [axis[0] + p[0], axis[1] + p[1]];
                        n += 1.0;
                    }
                }
            }
            let axis = [axis[0] / n, axis[1] / n];
            assert!(
                norm(sub(got, axis)) < 0.75,
                "seed {seed}: centroid {got:?}, axis centroid {axis:?}"
            );
        }
    }

    /// Pinning the gripper into corners and against the pole strains the
    /// chain hardest; every state it passes through must still be accepted
    /// by `set_state` (search and planning restore states all the time).
    #[test]
    fn states_driven_into_corners_and_the_pole_restore() {
        let pushes = [
            [1.0, 1.0],
            [-1.0, 1.0],
            [1.0, -1.0],
            [-1.0, -1.0],
            [0.0, 0.0],
        ];
        for (seed, target) in pushes.iter().enumerate() {
            let (mut e, _) = seeded(300 + seed as u64);
            for t in 0..60 {
                let g = e.nodes[0];
                // Into the corner, or (last case) straight at the pole centre.
                let a = [(target[0] - g[0]).signum(), (target[1] - g[1]).signum()];
                let a = if t % 7 == 6 { [-a[1], a[0]] } else { a };
                assert!(e.step(&a).is_ok());
                let s = e.state();
                if let Err(err) = e.set_state(&s) {
                    panic!("seed {seed} step {t}: own state refused: {err}");
                }
                for k in 0..SEGMENTS {
                    let l = norm(sub(e.nodes[k + 1], e.nodes[k]));
                    assert!((l - SEGMENT_LENGTH).abs() < 1e-4, "segment {k} length {l}");
                }
            }
        }
    }

    #[test]
    fn scene_has_the_pole_and_no_cable() {
        let (mut e, _) = seeded(3);
        let mut scene = vec![0; 64 * 64 * 3];
        assert!(e.render_scene(&mut scene).is_ok());
        let px = |x: usize, y: usize| &scene[3 * (64 * y + x)..3 * (64 * y + x) + 3];
        assert_eq!(px(32, 32), OBSTACLE);
        assert_eq!(px(1, 1), WHITE);
        assert!(
            scene
                .chunks_exact(3)
                .all(|p| i32::from(p[1]) <= i32::from(p[0]) + 40)
        );
        assert!(matches!(
            e.render(&mut [0u8; 10]),
            Err(SimError::Buffer { .. })
        ));
    }

    #[test]
    fn distance_success_reachability_and_agent_position() {
        let (mut e, mut rng) = seeded(9);
        let s = e.state();
        assert_eq!(e.distance(&s, &s), 0.0);
        assert!(e.is_success(&s, &s));
        let shifted: Vec<f32> = s.iter().map(|v| v + 0.1).collect();
        assert!((e.distance(&s, &shifted) - 0.1 * 2f32.sqrt()).abs() < 1e-5);
        assert!(e.is_success(&s, &shifted));
        let far: Vec<f32> = s.iter().map(|v| v + 0.11).collect();
        assert!(!e.is_success(&s, &far));
        assert_eq!(e.distance(&s, &s[..4]), f32::INFINITY);
        assert!(!e.is_success(&s, &[]));
        assert_eq!(e.agent_position(&s), [s[0], s[1]]);

        // A state one step away is reachable, and reachable leaves the env alone.
        let a = random_action(&mut rng);
        assert!(e.step(&a).is_ok());
        let next = e.state();
        let mut probe = env();
        assert!(probe.set_state(&s).is_ok());
        assert!(probe.reachable(&s, &next, 1e-3));
        assert_eq!(probe.state(), s);
        // Five steps of the same action are not.
        for _ in 0..4 {
            assert!(e.step(&a).is_ok());
        }
        let mut moved = e.state();
        if e.distance(&s, &moved) < 0.05 {
            moved = far.clone();
        }
        assert!(!probe.reachable(&s, &moved, 1e-3));
        assert!(!probe.reachable(&s[..3], &next, 1.0));
    }

    #[test]
    fn resets_are_valid_and_varied() {
        let mut e = env();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut states = Vec::new();
        for _ in 0..5 {
            e.reset(&mut rng);
            assert_eq!(check_invariants(&e), Ok(()));
            states.push(e.state());
        }
        for i in 1..states.len() {
            assert!(e.distance(&states[0], &states[i]) > 0.05);
        }
    }

    /// Sweep of the last witness waypoint (run by hand after changing the
    /// physics constants): how often the route brings the whole cable across.
    #[test]
    #[ignore]
    fn route_sweep() {
        let mut e = env();
        let starts: Vec<Nodes> = (0..24u64)
            .filter_map(|seed| side_start(&mut e, &mut ChaCha8Rng::seed_from_u64(500 + seed), 1.0))
            .collect();
        for x in [0.7f32, 0.8, 0.9, 0.95] {
            for y in [-0.4f32, -0.5, -0.6, -0.7, -0.8] {
                let mut lens = Vec::new();
                for (i, st) in starts.iter().enumerate() {
                    let v = if i % 2 == 0 { 1.0 } else { -1.0 };
                    e.nodes = *st;
                    let mut acts = Vec::new();
                    drive(&mut e, &[[-0.2, v * 0.5], [x, v * y]], 200, &mut acts);
                    e.settle();
                    if e.nodes.iter().all(|p| p[0] > POLE_RADIUS) {
                        lens.push(acts.len());
                    }
                }
                println!(
                    "last waypoint ({x}, {y}): {}/{} across, moves {lens:?}",
                    lens.len(),
                    starts.len()
                );
            }
        }
    }
}
