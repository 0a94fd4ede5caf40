//! The environment interface shared by every simulated task.
//!
//! Gymnasium-like, but Rust-native: states, actions and images live in caller
//! buffers, randomness comes from a caller's seeded generator, and every failure
//! is a [`SimError`] rather than a panic.

use rand_chacha::ChaCha8Rng;

use crate::SimError;

/// Parameters of a scene that vary between episodes of a context-conditioned
/// environment (`block-param`: the wall; `planar-robot`: the disk obstacle).
///
/// These are the *true* scene parameters; the learned context vector `c` of the
/// paper is computed from [`Env::render_scene`] images by the learning crate.
pub type ContextParams = Vec<f32>;

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepInfo {
    /// The action was outside `[-1, 1]` in some component and was clipped.
    pub clipped: bool,
    /// The motion was cut short by a wall, obstacle or the pole (contact
    /// with the world's geometry; a joint limit's clamp is not contact).
    pub blocked: bool,
}

/// A 2-D top-down control task rendered to RGB images.
pub trait Env: Send {
    /// Registry name, e.g. `"block-s"`.
    fn name(&self) -> &str;
    /// Dimension of the action space `[-1, 1]^dA`.
    fn action_dim(&self) -> usize;
    /// Dimension of the true low-dimensional state.
    fn state_dim(&self) -> usize;
    /// Dimension of the true context parameters (0 for envs without context).
    fn context_dim(&self) -> usize {
        0
    }
    /// Episode length limit at test time (paper Table 2).
    fn max_steps(&self) -> usize;
    /// Latent dimension the paper uses for this env.
    fn latent_dim(&self) -> usize;

    /// Draw a new context (no-op without one).
    fn sample_context(&mut self, _rng: &mut ChaCha8Rng) {}
    /// Set the context parameters; errors on a wrong length or invalid value.
    fn set_context(&mut self, params: &[f32]) -> Result<(), SimError> {
        if params.is_empty() {
            Ok(())
        } else {
            Err(SimError::InvalidState(format!(
                "{} has no context, got {} parameters",
                self.name(),
                params.len()
            )))
        }
    }
    /// Current context parameters (empty without one).
    fn context(&self) -> ContextParams {
        Vec::new()
    }

    /// Reset to a random valid start state (uniform in free space).
    fn reset(&mut self, rng: &mut ChaCha8Rng);
    /// Reset to a given true state; errors on a wrong length or an invalid state
    /// (inside a wall, out of bounds).
    fn set_state(&mut self, state: &[f32]) -> Result<(), SimError>;
    /// The current true state.
    fn state(&self) -> Vec<f32>;

    /// Advance one step. A NaN or infinite action is an error and leaves the
    /// state unchanged; components outside `[-1, 1]` are clipped.
    fn step(&mut self, action: &[f32]) -> Result<StepInfo, SimError>;

    /// Image side in pixels (images are square).
    fn resolution(&self) -> usize;
    /// Render the current scene into `out` (`H * W * 3` bytes, RGB, row-major,
    /// top row first).
    fn render(&mut self, out: &mut [u8]) -> Result<(), SimError>;
    /// Render the scene without the agent (the input of the context autoencoder).
    fn render_scene(&mut self, out: &mut [u8]) -> Result<(), SimError>;

    /// The paper's success test between two true states.
    fn is_success(&self, state: &[f32], goal: &[f32]) -> bool;
    /// A scalar distance between true states consistent with [`Env::is_success`]
    /// (used for heuristics and plots).
    fn distance(&self, a: &[f32], b: &[f32]) -> f32;
    /// The distance the oracle's search steers by (its heuristic): by default
    /// [`Env::distance`]; an env whose obstacles make straight-line distance
    /// misleading may measure around them instead (the cable: around the pole).
    fn search_distance(&self, a: &[f32], b: &[f32]) -> f32 {
        self.distance(a, b)
    }
    /// One-step reachability on true states: is there an action that takes
    /// `from` to within `tol` of `to` in one step? Used by the oracle model of the
    /// planner as its transition test.
    fn reachable(&mut self, from: &[f32], to: &[f32], tol: f32) -> bool;
    /// Planar position of the agent's reference point (block centre, arm tip,
    /// cable gripper), for drawing trails and plans over the scene.
    fn agent_position(&self, state: &[f32]) -> [f32; 2];
}

/// Check an action for finiteness and length and clip it to `[-1, 1]`.
pub fn sanitize_action<const N: usize>(action: &[f32]) -> Result<([f32; N], bool), SimError> {
    if action.len() != N {
        return Err(SimError::InvalidAction(format!(
            "expected {N} components, got {}",
            action.len()
        )));
    }
    let mut out = [0.0; N];
    let mut clipped = false;
    for (i, (&a, o)) in action.iter().zip(out.iter_mut()).enumerate() {
        if !a.is_finite() {
            return Err(SimError::InvalidAction(format!("component {i} is {a}")));
        }
        let c = a.clamp(-1.0, 1.0);
        clipped |= c != a;
        *o = c;
    }
    Ok((out, clipped))
}
