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
//!
//! The module is split by concept: `physics` (the rapier world of one env
//! step and the node read-out), `env` (the [`Env`](crate::Env)
//! implementation and the random walks of data collection) and `testcase`
//! (the test-case sampler with its witness route).

mod env;
mod physics;
mod testcase;
#[cfg(test)]
mod tests;

use rapier2d::prelude::Group;

use crate::render::SceneCanvas;

pub use physics::side_of_pole;
pub use testcase::{
    CONFUSER_GRIPPER_DISTANCE, sample_test_case, straight_walk_meets, wrap_confuser,
};

/// Number of capsule segments.
pub const SEGMENTS: usize = 16;
/// Number of nodes (segment endpoints); node 0 is the gripped end.
pub const NODES: usize = SEGMENTS + 1;
/// Total cable length.
pub const CABLE_LENGTH: f32 = 1.0;
/// Length of one segment.
pub const SEGMENT_LENGTH: f32 = CABLE_LENGTH / SEGMENTS as f32;
/// Capsule radius of the segments in the physics (a little above the spec's
/// "about 0.02").
pub const CABLE_RADIUS: f32 = 0.025;
/// Radius the segments are drawn with: 2.2 px wide at 64x64, so that every
/// segment covers whole pixels (with the physics radius the cable was 1.6 px
/// wide and faded to anti-aliased grey where it ran diagonally).
pub const CABLE_DRAW_RADIUS: f32 = 0.035;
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
/// Radius of the disk drawn at the gripper, in its own colour
/// ([`crate::render::GRIPPER`]): 4.5 px across at 64x64, twice the cable's
/// width, so that one frame tells which end is held.
pub const GRIPPER_DRAW_RADIUS: f32 = 0.07;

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
    canvas: SceneCanvas,
}
