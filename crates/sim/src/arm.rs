//! `planar-robot`: a two-link arm with its base at the origin and one disk
//! obstacle whose size and place vary per context.
//!
//! Links are capsules; collision checks use parry2d. A joint step that would
//! collide stops at contact (found by bisection on the step fraction).

use std::f32::consts::PI;

use parry2d::math::{Pose, Vector};
use parry2d::query::intersection_test;
use parry2d::shape::{Ball, Capsule};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use crate::render::{ARM, OBSTACLE, SceneCanvas, WALL, WHITE};
use crate::{Env, SimError, StepInfo, sanitize_action};

pub const LINK1: f32 = 0.45;
pub const LINK2: f32 = 0.35;
pub const LINK_RADIUS: f32 = 0.04;
pub const JOINT_STEP: f32 = 0.12;
pub const ELBOW_LIMIT: f32 = 2.6;
pub const OBSTACLE_RADIUS: [f32; 2] = [0.1, 0.2];
pub const OBSTACLE_POLAR_RADIUS: [f32; 2] = [0.45, 0.7];
pub const SUCCESS_JOINT_ERROR: f32 = 0.15;

/// Angle wrapped into `[-pi, pi)`.
pub fn wrap_angle(a: f32) -> f32 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w >= PI { w - 2.0 * PI } else { w }
}

/// Elbow and tip positions for joint angles `q`.
pub fn forward_kinematics(q: [f32; 2]) -> ([f32; 2], [f32; 2]) {
    let elbow = [LINK1 * q[0].cos(), LINK1 * q[0].sin()];
    let t = q[0] + q[1];
    let tip = [elbow[0] + LINK2 * t.cos(), elbow[1] + LINK2 * t.sin()];
    (elbow, tip)
}

pub struct PlanarRobotEnv {
    /// Obstacle `[radius, centre_x, centre_y]`.
    obstacle: [f32; 3],
    q: [f32; 2],
    canvas: SceneCanvas,
}

impl PlanarRobotEnv {
    pub fn new(resolution: usize) -> Result<Self, SimError> {
        let mut env = PlanarRobotEnv {
            obstacle: [0.15, 0.0, 0.575],
            q: [0.0, 0.0],
            canvas: SceneCanvas::new(resolution)?,
        };
        env.redraw_background();
        Ok(env)
    }

    pub fn obstacle(&self) -> [f32; 3] {
        self.obstacle
    }

    fn redraw_background(&mut self) {
        self.canvas.scene.clear(WHITE);
        let [r, x, y] = self.obstacle;
        self.canvas.scene.fill_circle([x, y], r, OBSTACLE);
        self.canvas.scene.fill_circle([0.0, 0.0], 0.05, WALL);
    }

    /// Does the arm at joint angles `q` touch the obstacle?
    pub fn collides(&self, q: [f32; 2]) -> bool {
        let (elbow, tip) = forward_kinematics(q);
        let ball = Ball::new(self.obstacle[0]);
        let ball_pose = Pose::from_translation(Vector::new(self.obstacle[1], self.obstacle[2]));
        let links = [
            Capsule::new(Vector::ZERO, Vector::new(elbow[0], elbow[1]), LINK_RADIUS),
            Capsule::new(
                Vector::new(elbow[0], elbow[1]),
                Vector::new(tip[0], tip[1]),
                LINK_RADIUS,
            ),
        ];
        links.iter().any(|link| {
            // A failed query cannot happen for capsule/ball; count it as a hit.
            intersection_test(&Pose::IDENTITY, link, &ball_pose, &ball)
                .map(|r| r.intersecting)
                .unwrap_or(true)
        })
    }

    fn along(q: [f32; 2], dq: [f32; 2], t: f32) -> [f32; 2] {
        [
            wrap_angle(q[0] + t * dq[0]),
            (q[1] + t * dq[1]).clamp(-ELBOW_LIMIT, ELBOW_LIMIT),
        ]
    }

    /// The joint motion of one step: the full step if free, else the step cut
    /// at first contact; and whether contact cut it. Sampling the path
    /// before bisecting keeps a thin obstacle from being jumped over (the
    /// tip moves at most ~0.14 a step).
    fn move_from(&self, q: [f32; 2], a: [f32; 2]) -> ([f32; 2], bool) {
        let dq = [JOINT_STEP * a[0], JOINT_STEP * a[1]];
        const SAMPLES: usize = 4;
        let mut free_t = 0.0;
        for k in 1..=SAMPLES {
            let t = k as f32 / SAMPLES as f32;
            if self.collides(Self::along(q, dq, t)) {
                let (mut lo, mut hi) = (free_t, t);
                for _ in 0..12 {
                    let mid = 0.5 * (lo + hi);
                    if self.collides(Self::along(q, dq, mid)) {
                        hi = mid
                    } else {
                        lo = mid
                    }
                }
                return (Self::along(q, dq, lo), true);
            }
            free_t = t;
        }
        // The elbow's limit clamps the motion (`along`) but is not contact:
        // `blocked` means the world's geometry, so that the health report's
        // blocked rows show the obstacle alone (README, "Design choices").
        (Self::along(q, dq, 1.0), false)
    }

    fn joint_errors(a: &[f32], b: &[f32]) -> [f32; 2] {
        [wrap_angle(a[0] - b[0]).abs(), (a[1] - b[1]).abs()]
    }
}

impl Env for PlanarRobotEnv {
    fn name(&self) -> &str {
        "planar-robot"
    }
    fn action_dim(&self) -> usize {
        2
    }
    fn state_dim(&self) -> usize {
        2
    }
    fn context_dim(&self) -> usize {
        3
    }
    fn max_steps(&self) -> usize {
        75
    }
    fn latent_dim(&self) -> usize {
        16
    }

    fn sample_context(&mut self, rng: &mut ChaCha8Rng) {
        let r = rng.random_range(OBSTACLE_RADIUS[0]..=OBSTACLE_RADIUS[1]);
        let d = rng.random_range(OBSTACLE_POLAR_RADIUS[0]..=OBSTACLE_POLAR_RADIUS[1]);
        let th = rng.random_range(-PI..PI);
        self.obstacle = [r, d * th.cos(), d * th.sin()];
        self.redraw_background();
    }

    fn set_context(&mut self, params: &[f32]) -> Result<(), SimError> {
        if params.len() != 3 || !params.iter().all(|v| v.is_finite()) || params[0] <= 0.0 {
            return Err(SimError::InvalidState(format!(
                "planar-robot context must be [radius > 0, centre_x, centre_y], got {params:?}"
            )));
        }
        self.obstacle = [params[0], params[1], params[2]];
        self.redraw_background();
        Ok(())
    }

    fn context(&self) -> Vec<f32> {
        self.obstacle.to_vec()
    }

    fn reset(&mut self, rng: &mut ChaCha8Rng) {
        for _ in 0..10_000 {
            let q = [
                rng.random_range(-PI..PI),
                rng.random_range(-ELBOW_LIMIT..=ELBOW_LIMIT),
            ];
            if !self.collides(q) {
                self.q = q;
                return;
            }
        }
    }

    fn set_state(&mut self, state: &[f32]) -> Result<(), SimError> {
        if state.len() != 2 || !state.iter().all(|v| v.is_finite()) {
            return Err(SimError::InvalidState(format!(
                "planar-robot state must be 2 finite joint angles, got {state:?}"
            )));
        }
        if state[1].abs() > ELBOW_LIMIT + 1e-5 {
            return Err(SimError::InvalidState(format!(
                "planar-robot elbow angle {} outside [-{ELBOW_LIMIT}, {ELBOW_LIMIT}]",
                state[1]
            )));
        }
        let q = [
            wrap_angle(state[0]),
            state[1].clamp(-ELBOW_LIMIT, ELBOW_LIMIT),
        ];
        if self.collides(q) {
            return Err(SimError::InvalidState(format!(
                "planar-robot joint angles {q:?} intersect the obstacle"
            )));
        }
        self.q = q;
        Ok(())
    }

    fn state(&self) -> Vec<f32> {
        self.q.to_vec()
    }

    fn step(&mut self, action: &[f32]) -> Result<StepInfo, SimError> {
        let (a, clipped) = sanitize_action::<2>(action)?;
        let (q, blocked) = self.move_from(self.q, a);
        self.q = q;
        Ok(StepInfo { clipped, blocked })
    }

    fn resolution(&self) -> usize {
        self.canvas.size()
    }

    fn render(&mut self, out: &mut [u8]) -> Result<(), SimError> {
        let (elbow, tip) = forward_kinematics(self.q);
        self.canvas.render(out, |frame| {
            frame.capsule([0.0, 0.0], elbow, LINK_RADIUS, ARM);
            frame.capsule(elbow, tip, LINK_RADIUS, ARM);
        })
    }

    fn render_scene(&mut self, out: &mut [u8]) -> Result<(), SimError> {
        self.canvas.render_scene(out)
    }

    fn is_success(&self, state: &[f32], goal: &[f32]) -> bool {
        let e = Self::joint_errors(state, goal);
        e[0] < SUCCESS_JOINT_ERROR && e[1] < SUCCESS_JOINT_ERROR
    }

    fn distance(&self, a: &[f32], b: &[f32]) -> f32 {
        let e = Self::joint_errors(a, b);
        e[0].max(e[1])
    }

    fn reachable(&mut self, from: &[f32], to: &[f32], tol: f32) -> bool {
        if from.len() != 2 || to.len() != 2 {
            return false;
        }
        let q = [wrap_angle(from[0]), from[1]];
        if self.collides(q) {
            return false;
        }
        let a = [
            (wrap_angle(to[0] - q[0]) / JOINT_STEP).clamp(-1.0, 1.0),
            ((to[1] - q[1]) / JOINT_STEP).clamp(-1.0, 1.0),
        ];
        let (next, _) = self.move_from(q, a);
        self.distance(&next, to) <= tol
    }

    fn agent_position(&self, state: &[f32]) -> [f32; 2] {
        forward_kinematics([state[0], state[1]]).1
    }
}
