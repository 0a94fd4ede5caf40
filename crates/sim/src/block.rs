//! Block agents in walled 2-D worlds: `block-s`, `block-asym`, `block-param`.
//!
//! The agent is a square moved by `step_scale * a` per step (plus any stream it
//! is in). It slides along walls instead of stopping at them: a kinematic
//! collide-and-slide, exact for its axis-aligned boxes (`slide.rs`).

use crate::layout::{Aabb, BlockLayout};
use crate::render::{AGENT, SceneCanvas, WALL, WHITE};
use crate::slide::slide;
use crate::{Env, SimError, StepInfo, sanitize_action};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

pub struct BlockEnv {
    layout: BlockLayout,
    /// Context of `block-param`: wall `[height, centre_x, centre_y]`.
    context: Vec<f32>,
    /// Interior walls now in force (layout walls plus the context wall).
    walls: Vec<Aabb>,
    /// What the agent slides along: `walls` and the workspace boundary.
    obstacles: Vec<Aabb>,
    pos: [f32; 2],
    canvas: SceneCanvas,
}

impl BlockEnv {
    pub fn new(layout: BlockLayout, resolution: usize) -> Result<Self, SimError> {
        let mut env = BlockEnv {
            context: Vec::new(),
            walls: Vec::new(),
            obstacles: Vec::new(),
            pos: [0.0, 0.0],
            canvas: SceneCanvas::new(resolution)?,
            layout,
        };
        if let Some(p) = env.layout.param_wall {
            // Until a context is drawn, the wall sits at the centre of its ranges.
            let mid = |r: [f32; 2]| 0.5 * (r[0] + r[1]);
            env.context = vec![mid(p.height), mid(p.center_x), mid(p.center_y)];
        }
        env.rebuild();
        let start = env.free_point_near([0.0, 0.0]);
        env.pos = start;
        Ok(env)
    }

    pub fn layout(&self) -> &BlockLayout {
        &self.layout
    }

    /// Interior walls now in force, context wall included.
    pub fn walls(&self) -> &[Aabb] {
        &self.walls
    }

    pub fn half_size(&self) -> f32 {
        self.layout.agent_size / 2.0
    }

    fn context_wall(&self) -> Option<Aabb> {
        let p = self.layout.param_wall?;
        let (h, cx, cy) = (self.context[0], self.context[1], self.context[2]);
        Some(Aabb {
            min: [cx - p.width / 2.0, cy - h / 2.0],
            max: [cx + p.width / 2.0, cy + h / 2.0],
        })
    }

    /// Rebuild the obstacles and the cached background after the walls changed.
    fn rebuild(&mut self) {
        self.walls = self.layout.walls.clone();
        if let Some(w) = self.context_wall() {
            self.walls.push(w);
        }
        // The workspace boundary as four thick walls just outside [-1, 1]^2.
        let boundary = [
            Aabb {
                min: [-2.0, -2.0],
                max: [-1.0, 2.0],
            },
            Aabb {
                min: [1.0, -2.0],
                max: [2.0, 2.0],
            },
            Aabb {
                min: [-2.0, -2.0],
                max: [2.0, -1.0],
            },
            Aabb {
                min: [-2.0, 1.0],
                max: [2.0, 2.0],
            },
        ];
        self.obstacles = boundary.iter().chain(&self.walls).copied().collect();
        self.canvas.scene.clear(WHITE);
        for w in &self.walls {
            self.canvas.scene.fill_box(w.min, w.max, WALL);
        }
    }

    /// Does an agent centred at `p` overlap a wall or leave the workspace?
    pub fn collides(&self, p: [f32; 2]) -> bool {
        let h = self.half_size();
        if p[0] - h < -1.0 || p[0] + h > 1.0 || p[1] - h < -1.0 || p[1] + h > 1.0 {
            return true;
        }
        let b = Aabb {
            min: [p[0] - h, p[1] - h],
            max: [p[0] + h, p[1] + h],
        };
        self.walls.iter().any(|w| w.overlaps(&b))
    }

    /// Sum of the displacements of the streams whose region holds `p`.
    pub fn stream_at(&self, p: [f32; 2]) -> [f32; 2] {
        let mut d = [0.0, 0.0];
        for s in &self.layout.streams {
            if s.region().contains(p) {
                d[0] += s.displacement[0];
                d[1] += s.displacement[1];
            }
        }
        d
    }

    /// Sample a uniformly random free agent centre within `region`.
    pub fn sample_free_in(&self, rng: &mut ChaCha8Rng, region: Aabb) -> Option<[f32; 2]> {
        for _ in 0..10_000 {
            let p = [
                rng.random_range(region.min[0]..=region.max[0]),
                rng.random_range(region.min[1]..=region.max[1]),
            ];
            if !self.collides(p) {
                return Some(p);
            }
        }
        None
    }

    fn free_point_near(&self, target: [f32; 2]) -> [f32; 2] {
        let mut best = [0.0, 0.0];
        let mut best_d = f32::INFINITY;
        for i in 0..81 * 81 {
            let p = [
                -0.9 + 1.8 * (i % 81) as f32 / 80.0,
                -0.9 + 1.8 * (i / 81) as f32 / 80.0,
            ];
            let d = (p[0] - target[0]).powi(2) + (p[1] - target[1]).powi(2);
            if d < best_d && !self.collides(p) {
                best_d = d;
                best = p;
            }
        }
        best
    }

    /// The motion of one step from `pos` with a clipped action, walls included.
    fn move_from(&self, pos: [f32; 2], a: [f32; 2]) -> [f32; 2] {
        let s = self.layout.step_scale;
        let stream = self.stream_at(pos);
        let desired = [s * a[0] + stream[0], s * a[1] + stream[1]];
        let next = slide(pos, desired, self.half_size(), &self.obstacles);
        // The slide keeps a skin gap; this guard keeps the invariant exact
        // even if rounding lets it creep into a corner.
        if self.collides(next) { pos } else { next }
    }
}

impl Env for BlockEnv {
    fn name(&self) -> &str {
        &self.layout.name
    }
    fn action_dim(&self) -> usize {
        2
    }
    fn state_dim(&self) -> usize {
        2
    }
    fn context_dim(&self) -> usize {
        if self.layout.param_wall.is_some() {
            3
        } else {
            0
        }
    }
    fn max_steps(&self) -> usize {
        self.layout.max_steps
    }
    fn latent_dim(&self) -> usize {
        self.layout.latent_dim
    }

    fn sample_context(&mut self, rng: &mut ChaCha8Rng) {
        if let Some(p) = self.layout.param_wall {
            let draw = |rng: &mut ChaCha8Rng, r: [f32; 2]| {
                if r[0] < r[1] {
                    rng.random_range(r[0]..=r[1])
                } else {
                    r[0]
                }
            };
            self.context = vec![
                draw(rng, p.height),
                draw(rng, p.center_x),
                draw(rng, p.center_y),
            ];
            self.rebuild();
            if self.collides(self.pos) {
                self.pos = self.free_point_near(self.pos);
            }
        }
    }

    fn set_context(&mut self, params: &[f32]) -> Result<(), SimError> {
        let Some(_) = self.layout.param_wall else {
            if params.is_empty() {
                return Ok(());
            }
            return Err(SimError::InvalidState(format!(
                "{} has no context, got {} parameters",
                self.name(),
                params.len()
            )));
        };
        if params.len() != 3 || !params.iter().all(|v| v.is_finite()) || params[0] <= 0.0 {
            return Err(SimError::InvalidState(format!(
                "{} context must be [height > 0, centre_x, centre_y], got {params:?}",
                self.name()
            )));
        }
        self.context = params.to_vec();
        self.rebuild();
        if self.collides(self.pos) {
            self.pos = self.free_point_near(self.pos);
        }
        Ok(())
    }

    fn context(&self) -> Vec<f32> {
        if self.layout.param_wall.is_some() {
            self.context.clone()
        } else {
            Vec::new()
        }
    }

    fn reset(&mut self, rng: &mut ChaCha8Rng) {
        let h = self.half_size();
        let region = Aabb {
            min: [-1.0 + h, -1.0 + h],
            max: [1.0 - h, 1.0 - h],
        };
        if let Some(p) = self.sample_free_in(rng, region) {
            self.pos = p;
        }
    }

    fn set_state(&mut self, state: &[f32]) -> Result<(), SimError> {
        if state.len() != 2 || !state.iter().all(|v| v.is_finite()) {
            return Err(SimError::InvalidState(format!(
                "{} state must be 2 finite numbers [x, y], got {state:?}",
                self.name()
            )));
        }
        let p = [state[0], state[1]];
        if self.collides(p) {
            return Err(SimError::InvalidState(format!(
                "{}: agent at {p:?} overlaps a wall or leaves the workspace",
                self.name()
            )));
        }
        self.pos = p;
        Ok(())
    }

    fn state(&self) -> Vec<f32> {
        self.pos.to_vec()
    }

    fn step(&mut self, action: &[f32]) -> Result<StepInfo, SimError> {
        let (a, clipped) = sanitize_action::<2>(action)?;
        let s = self.layout.step_scale;
        let stream = self.stream_at(self.pos);
        let next = self.move_from(self.pos, a);
        let wanted = [
            self.pos[0] + s * a[0] + stream[0],
            self.pos[1] + s * a[1] + stream[1],
        ];
        let blocked = (next[0] - wanted[0]).abs() > 1e-4 || (next[1] - wanted[1]).abs() > 1e-4;
        self.pos = next;
        Ok(StepInfo { clipped, blocked })
    }

    fn resolution(&self) -> usize {
        self.canvas.size()
    }

    fn render(&mut self, out: &mut [u8]) -> Result<(), SimError> {
        let (h, p) = (self.half_size(), self.pos);
        self.canvas.render(out, |frame| {
            frame.fill_box([p[0] - h, p[1] - h], [p[0] + h, p[1] + h], AGENT);
        })
    }

    fn render_scene(&mut self, out: &mut [u8]) -> Result<(), SimError> {
        self.canvas.render_scene(out)
    }

    fn is_success(&self, state: &[f32], goal: &[f32]) -> bool {
        self.distance(state, goal) < 0.1
    }

    fn distance(&self, a: &[f32], b: &[f32]) -> f32 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
    }

    fn reachable(&mut self, from: &[f32], to: &[f32], tol: f32) -> bool {
        if from.len() != 2 || to.len() != 2 {
            return false;
        }
        let p = [from[0], from[1]];
        if self.collides(p) {
            return false;
        }
        let s = self.layout.step_scale;
        let stream = self.stream_at(p);
        let a = [
            ((to[0] - p[0] - stream[0]) / s).clamp(-1.0, 1.0),
            ((to[1] - p[1] - stream[1]) / s).clamp(-1.0, 1.0),
        ];
        let next = self.move_from(p, a);
        self.distance(&next, to) <= tol
    }

    fn agent_position(&self, state: &[f32]) -> [f32; 2] {
        [state[0], state[1]]
    }
}
