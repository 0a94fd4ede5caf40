//! One interface for every method that acts in an episode, so that a user can
//! add their own: ELAST-MPC, CPC-CEM, goal-conditioned policies, random, the
//! oracle.

use elast_plan::PlanError;
use elast_sim::SimError;

/// What an agent learns about the episode before it starts.
#[derive(Debug, Clone, Copy)]
pub struct EpisodeSetup<'a> {
    pub env: &'a str,
    /// True context parameters (privileged; learned agents use `scene_image`).
    pub context: &'a [f32],
    /// The scene without the agent (input of the context autoencoder).
    pub scene_image: &'a [u8],
    /// The goal observation.
    pub goal_image: &'a [u8],
    /// The goal's true state (privileged: only the oracle may use it).
    pub goal_state: &'a [f32],
    pub resolution: usize,
    pub action_dim: usize,
    pub max_steps: usize,
    /// Seed of this episode (for agents that draw random numbers).
    pub seed: u64,
}

/// One observation.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// The rendered frame, `resolution^2 * 3` bytes RGB.
    pub image: &'a [u8],
    /// The true state (privileged: only the oracle may use it).
    pub state: &'a [f32],
    pub step: usize,
}

/// What an agent decided, with what the runner records and draws.
#[derive(Debug, Clone, Default)]
pub struct Decision {
    pub action: Vec<f32>,
    /// Seconds spent planning for this decision, if the agent planned.
    pub planning_seconds: Option<f64>,
    /// The current plan as latents (drawn over the scene by the runner).
    pub plan: Option<Vec<Vec<f32>>>,
    /// The current latent (encoded observation), if the agent has one.
    pub latent: Option<Vec<f32>>,
}

#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    #[error("simulator: {0}")]
    Sim(#[from] SimError),
    #[error("planner: {0}")]
    Plan(#[from] PlanError),
    /// A learned model (or any other component an agent holds) failed.
    #[error("model: {0}")]
    Model(#[source] Box<dyn std::error::Error + Send + Sync>),
}

impl AgentError {
    /// Wraps a model's error (or a message) keeping it typed.
    pub fn model(e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> Self {
        AgentError::Model(e.into())
    }
}

/// A method that acts from observations.
pub trait Agent {
    fn name(&self) -> &str;
    /// Called once per episode, before the first observation.
    fn begin(&mut self, setup: &EpisodeSetup) -> Result<(), AgentError>;
    /// Choose the next action.
    fn act(&mut self, obs: &Observation) -> Result<Decision, AgentError>;
}

/// Maps observations to latents (the learned encoder `phi`, with the learned
/// context vector of the scene folded in).
pub trait Encoder {
    fn latent_dim(&self) -> usize;
    /// Called once per episode with the scene image (context envs compute
    /// their context vector here; others may ignore it).
    fn set_scene(&mut self, scene_image: &[u8]) -> Result<(), AgentError>;
    /// Encode `n` frames (`n * resolution^2 * 3` bytes) into `n * latent_dim`.
    fn encode(&mut self, images: &[u8], n: usize) -> Result<Vec<f32>, AgentError>;
}

/// The goal latent of an episode: the encoder told the episode's scene
/// (context envs compute their context code from it), then the goal
/// observation encoded.
pub fn encode_goal<E: Encoder + ?Sized>(
    encoder: &mut E,
    setup: &EpisodeSetup,
) -> Result<Vec<f32>, AgentError> {
    encoder.set_scene(setup.scene_image)?;
    encoder.encode(setup.goal_image, 1)
}

/// A policy from the current latent and a target latent to an action (the
/// local policy `pi(z, z_sub)`, or a goal-conditioned BC policy).
pub trait TargetPolicy {
    fn act(&mut self, z: &[f32], target: &[f32]) -> Result<Vec<f32>, AgentError>;
}
