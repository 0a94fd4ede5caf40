//! The physics of one env step: a rapier world rebuilt from the nodes, the
//! gripper driven through the sub-steps, and the nodes read back with exact
//! segment lengths; plus the geometry the env and the sampler share.

use rapier2d::prelude::{
    ColliderBuilder, InteractionGroups, InteractionTestMode, PhysicsWorld, Pose,
    RevoluteJointBuilder, RigidBodyBuilder, RigidBodyHandle, Rotation, Vector,
};

use super::*;
use crate::SimError;

pub(super) fn sub(a: [f32; 2], b: [f32; 2]) -> [f32; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

pub(super) fn norm(v: [f32; 2]) -> f32 {
    v[0].hypot(v[1])
}

/// Distance from the origin to the segment `a-b`.
pub(super) fn segment_origin_distance(a: [f32; 2], b: [f32; 2]) -> f32 {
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
pub(super) fn constrain_gripper(p: [f32; 2]) -> ([f32; 2], bool) {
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

pub(super) fn nodes_from_slice(state: &[f32]) -> Result<Nodes, SimError> {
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
pub(super) fn mean_node_distance(a: &[f32], b: &[f32]) -> f32 {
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

/// Mean over corresponding nodes of the shortest distance that goes around
/// the pole (a disk of the pole's radius plus the cable's, which node centres
/// cannot enter): the oracle's heuristic, which the straight-line
/// [`mean_node_distance`] misleads by measuring through the pole. A node
/// that must cross the pole's vertical line goes round on the side where the
/// target cable `b` passes the pole ([`side_of_pole`]): a cable dragged over
/// the pole cannot take the shape of one wrapped under it, however close the
/// nodes are in the plane.
pub(super) fn mean_node_distance_around_pole(a: &[f32], b: &[f32]) -> f32 {
    if a.len() != 2 * NODES || b.len() != 2 * NODES {
        return f32::INFINITY;
    }
    let r = POLE_RADIUS + CABLE_RADIUS;
    let side = side_of_pole(b);
    let sum: f32 = a
        .chunks_exact(2)
        .zip(b.chunks_exact(2))
        .map(|(p, q)| {
            let (p, q) = ([p[0], p[1]], [q[0], q[1]]);
            match side {
                Some(side) => distance_around_disk_on_side(p, q, r, side),
                None => distance_around_disk(p, q, r),
            }
        })
        .sum();
    sum / NODES as f32
}

/// Where the segment from `p` to `q` crosses the pole's vertical line
/// (`x = 0`), if it does.
fn crossing_height(p: [f32; 2], q: [f32; 2]) -> Option<f32> {
    if (p[0] < 0.0) == (q[0] < 0.0) || p[0] == q[0] {
        return None;
    }
    Some(p[1] + (q[1] - p[1]) * (-p[0]) / (q[0] - p[0]))
}

/// The side (+1 above, -1 below) on which the cable `nodes` passes the
/// pole: the sign of its crossing of the pole's vertical line nearest the
/// pole; `None` when the cable lies on one side of that line.
pub fn side_of_pole(nodes: &[f32]) -> Option<f32> {
    let points: Vec<[f32; 2]> = nodes.chunks_exact(2).map(|p| [p[0], p[1]]).collect();
    points
        .windows(2)
        .filter_map(|w| crossing_height(w[0], w[1]))
        .min_by(|a, b| a.abs().total_cmp(&b.abs()))
        .map(|y| if y < 0.0 { -1.0 } else { 1.0 })
}

/// [`distance_around_disk`] for a path that must pass the disk on `side`
/// (+1 above, -1 below) when it crosses the disk's vertical line: through
/// the rim's top or bottom point when the straight segment crosses that line
/// on the other side or through the disk.
pub(super) fn distance_around_disk_on_side(p: [f32; 2], q: [f32; 2], r: f32, side: f32) -> f32 {
    match crossing_height(p, q) {
        Some(y) if y * side < r => {
            let w = [0.0, side * r];
            distance_around_disk(p, w, r) + distance_around_disk(w, q, r)
        }
        _ => distance_around_disk(p, q, r),
    }
}

/// Shortest path length from `p` to `q` that avoids the open disk of radius
/// `r` at the origin: straight when the segment misses the disk, else along
/// the tangents and the shorter arc between them. Points inside the disk are
/// taken from its rim.
pub(super) fn distance_around_disk(p: [f32; 2], q: [f32; 2], r: f32) -> f32 {
    if segment_origin_distance(p, q) >= r {
        return norm(sub(q, p));
    }
    let (dp, dq) = (norm(p).max(r), norm(q).max(r));
    let tangent = |d: f32| (d * d - r * r).max(0.0).sqrt();
    // The angle between p and q as seen from the centre: atan2(cross, dot).
    let angle = (p[0] * q[1] - p[1] * q[0])
        .atan2(p[0] * q[0] + p[1] * q[1])
        .abs();
    let arc = (angle - (r / dp).acos() - (r / dq).acos()).max(0.0);
    tangent(dp) + tangent(dq) + r * arc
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
pub(super) fn restore_lengths(nodes: &mut Nodes) {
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
pub(super) fn advance(nodes: &Nodes, a: [f32; 2]) -> (Nodes, bool) {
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

/// A straight cable from `start` along angle `angle`, if it lies in the free
/// workspace with a margin.
pub(super) fn straight_cable(start: [f32; 2], angle: f32) -> Option<Nodes> {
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
pub(super) fn fallback_cable() -> Nodes {
    let mut nodes = [[0.0; 2]; NODES];
    for (k, node) in nodes.iter_mut().enumerate() {
        *node = [-0.5 + k as f32 * SEGMENT_LENGTH, 0.6];
    }
    nodes
}
