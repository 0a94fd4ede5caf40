//! [`CableEnv`]: the [`Env`] implementation, and the random walks of data
//! collection and resets.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::physics::{
    advance, fallback_cable, mean_node_distance, mean_node_distance_around_pole, nodes_from_slice,
    straight_cable,
};
use super::*;
use crate::render::{AGENT, GRIPPER, OBSTACLE, WHITE};
use crate::{Env, SimError, StepInfo, sanitize_action};

/// The action that moves the gripper from `from` straight toward `to`,
/// scaled (not clipped per component) so that the direction is kept.
pub(super) fn action_toward(from: [f32; 2], to: [f32; 2]) -> [f32; 2] {
    let a = [
        (to[0] - from[0]) / STEP_SCALE,
        (to[1] - from[1]) / STEP_SCALE,
    ];
    let m = a[0].abs().max(a[1].abs());
    if m > 1.0 { [a[0] / m, a[1] / m] } else { a }
}

/// Next action of the data-collection random walk: `clip(a + N(0, 0.3^2))`.
pub(super) fn walk_action(rng: &mut ChaCha8Rng, a: [f32; 2]) -> [f32; 2] {
    // A constant, valid standard deviation: construction cannot fail, but a
    // failure must not panic either, so fall back to no noise.
    let noise = Normal::new(0.0, ACTION_NOISE).ok();
    let mut n = || noise.map_or(0.0, |d| d.sample(rng));
    [(a[0] + n()).clamp(-1.0, 1.0), (a[1] + n()).clamp(-1.0, 1.0)]
}

pub(super) fn random_action(rng: &mut ChaCha8Rng) -> [f32; 2] {
    [rng.random_range(-1.0..=1.0), rng.random_range(-1.0..=1.0)]
}

impl CableEnv {
    pub fn new(resolution: usize) -> Result<Self, SimError> {
        let mut env = CableEnv {
            nodes: fallback_cable(),
            canvas: SceneCanvas::new(resolution)?,
        };
        env.canvas.scene.clear(WHITE);
        env.canvas
            .scene
            .fill_circle([0.0, 0.0], POLE_RADIUS, OBSTACLE);
        Ok(env)
    }

    /// The node positions, node 0 first.
    pub fn nodes(&self) -> &[[f32; 2]; NODES] {
        &self.nodes
    }

    /// Step with an already clipped action (internal walks and witnesses).
    pub(super) fn step_clipped(&mut self, a: [f32; 2]) {
        self.nodes = advance(&self.nodes, a).0;
    }

    pub(super) fn settle(&mut self) {
        for _ in 0..SETTLE_STEPS {
            self.step_clipped([0.0, 0.0]);
        }
    }

    /// A random straight cable, rejection-sampled in `x_range`.
    pub(super) fn random_straight(rng: &mut ChaCha8Rng, x_range: [f32; 2]) -> Nodes {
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
        self.canvas.size()
    }

    fn render(&mut self, out: &mut [u8]) -> Result<(), SimError> {
        let nodes = &self.nodes;
        self.canvas.render(out, |frame| {
            for k in 0..SEGMENTS {
                frame.capsule(nodes[k], nodes[k + 1], CABLE_DRAW_RADIUS, AGENT);
            }
            frame.fill_circle(nodes[0], GRIPPER_DRAW_RADIUS, GRIPPER);
        })
    }

    fn render_scene(&mut self, out: &mut [u8]) -> Result<(), SimError> {
        self.canvas.render_scene(out)
    }

    fn is_success(&self, state: &[f32], goal: &[f32]) -> bool {
        mean_node_distance(state, goal) < SUCCESS_DISTANCE
    }

    fn distance(&self, a: &[f32], b: &[f32]) -> f32 {
        mean_node_distance(a, b)
    }

    fn search_distance(&self, a: &[f32], b: &[f32]) -> f32 {
        mean_node_distance_around_pole(a, b)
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
