//! An environment's true model as a planner latent model.

use elast_plan::{LatentModel, ModelResult, ModelThresholds};
use elast_sim::dataset::{CollectSize, derived_rng, random_actions};
use elast_sim::{Env, EnvKind, SimError};

/// Log density of a transition the simulator can make in one step, and of one
/// it cannot. With `tau_t = -1` the density test is exactly reachability.
pub const REACHABLE: f32 = 0.0;
pub const UNREACHABLE: f32 = -1e9;

/// How true states map to planner latents. The arm's base angle wraps, so it is
/// embedded as `(cos q1, sin q1, q2)`: Euclidean latent distance then agrees
/// with joint distance near the wrap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateEmbedding {
    Identity,
    WrappedFirstAngle,
}

impl StateEmbedding {
    pub fn for_env(env: &str) -> Self {
        if EnvKind::from_name(env) == Some(EnvKind::PlanarRobot) {
            StateEmbedding::WrappedFirstAngle
        } else {
            StateEmbedding::Identity
        }
    }
    pub fn latent_dim(self, state_dim: usize) -> usize {
        match self {
            StateEmbedding::Identity => state_dim,
            StateEmbedding::WrappedFirstAngle => state_dim + 1,
        }
    }
    pub fn to_latent(self, state: &[f32], out: &mut Vec<f32>) {
        out.clear();
        match self {
            StateEmbedding::Identity => out.extend_from_slice(state),
            StateEmbedding::WrappedFirstAngle => {
                out.push(state[0].cos());
                out.push(state[0].sin());
                out.extend_from_slice(&state[1..]);
            }
        }
    }
    pub fn to_state(self, z: &[f32], out: &mut Vec<f32>) {
        out.clear();
        match self {
            StateEmbedding::Identity => out.extend_from_slice(z),
            StateEmbedding::WrappedFirstAngle => {
                out.push(z[1].atan2(z[0]));
                out.extend_from_slice(&z[2..]);
            }
        }
    }
}

/// The env's true model behind the planner's trait.
pub struct TrueModel {
    env: Box<dyn Env>,
    embedding: StateEmbedding,
    thresholds: ModelThresholds,
    /// Distance (in the env's state metric) within which a one-step target
    /// counts as reached by the reachability test.
    reach_tolerance: f32,
    state: Vec<f32>,
    scratch: Vec<f32>,
}

/// Random episodes `TrueModel::new` measures `r_neigh` on.
const R_NEIGH_EPISODES: usize = 200;

impl TrueModel {
    /// Wrap an env whose context is already set. `r_neigh` is measured as in
    /// SPEC §3, the mean latent step length of random-action transitions
    /// (drawn with `seed`), so the true model's radii mean what the learned
    /// model's do.
    pub fn new(mut env: Box<dyn Env>, seed: u64) -> Result<Self, SimError> {
        let embedding = StateEmbedding::for_env(env.name());
        let mut rng = derived_rng(seed, 17, 0);
        let (mut sum, mut n) = (0.0f64, 0usize);
        let (mut z0, mut z1) = (Vec::new(), Vec::new());
        // The paper's episode length and 200 episodes: 20 episodes of 10
        // steps gave 0.062 on block-s, 200 of 24 give 0.055, its 25,000
        // dataset steps 0.053.
        let episode_len = CollectSize::paper(env.context_dim() > 0).episode_len;
        for _ in 0..R_NEIGH_EPISODES {
            env.reset(&mut rng);
            for a in random_actions(&mut rng, env.action_dim(), episode_len - 1) {
                embedding.to_latent(&env.state(), &mut z0);
                env.step(&a)?;
                embedding.to_latent(&env.state(), &mut z1);
                sum += dist(&z0, &z1) as f64;
                n += 1;
            }
        }
        let r_neigh = (sum / n.max(1) as f64) as f32;
        if r_neigh.is_nan() || r_neigh <= 0.0 {
            return Err(SimError::Invalid(format!(
                "{}: random steps do not move the state",
                env.name()
            )));
        }
        Ok(TrueModel {
            embedding,
            thresholds: ModelThresholds::new(-1.0, 0.5, r_neigh),
            reach_tolerance: 0.1 * r_neigh,
            env,
            state: Vec::new(),
            scratch: Vec::new(),
        })
    }

    pub fn env(&mut self) -> &mut dyn Env {
        self.env.as_mut()
    }
    pub fn embedding(&self) -> StateEmbedding {
        self.embedding
    }
    pub fn reach_tolerance(&self) -> f32 {
        self.reach_tolerance
    }
    pub fn latent_of(&self, state: &[f32]) -> Vec<f32> {
        let mut z = Vec::new();
        self.embedding.to_latent(state, &mut z);
        z
    }
    pub fn state_of(&self, z: &[f32]) -> Vec<f32> {
        let mut s = Vec::new();
        self.embedding.to_state(z, &mut s);
        s
    }
}

fn dist(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f32>()
        .sqrt()
}

impl LatentModel for TrueModel {
    fn latent_dim(&self) -> usize {
        self.embedding.latent_dim(self.env.state_dim())
    }
    fn action_dim(&self) -> usize {
        self.env.action_dim()
    }
    fn thresholds(&self) -> ModelThresholds {
        self.thresholds
    }

    fn expand(&mut self, z: &[f32], a: &[f32], next: &mut [f32], unc: &mut [f32]) -> ModelResult {
        let (dz, da) = (self.latent_dim(), self.action_dim());
        for (i, u) in unc.iter_mut().enumerate() {
            self.embedding
                .to_state(&z[i * dz..(i + 1) * dz], &mut self.state);
            // A state the env stopped at contact can, decoded from its
            // latent (the arm's cos/sin round trip), overlap the obstacle by
            // rounding. It cannot move: its successor is itself, which the
            // planner discards as a duplicate.
            if self.env.set_state(&self.state).is_err() {
                next[i * dz..(i + 1) * dz].copy_from_slice(&z[i * dz..(i + 1) * dz]);
                *u = 0.0;
                continue;
            }
            self.env.step(&a[i * da..(i + 1) * da])?;
            self.embedding
                .to_latent(&self.env.state(), &mut self.scratch);
            next[i * dz..(i + 1) * dz].copy_from_slice(&self.scratch);
            *u = 0.0;
        }
        Ok(())
    }

    fn log_density(&mut self, z: &[f32], z_next: &[f32], out: &mut [f32]) -> ModelResult {
        let dz = self.latent_dim();
        let mut to = Vec::new();
        for (i, o) in out.iter_mut().enumerate() {
            self.embedding
                .to_state(&z[i * dz..(i + 1) * dz], &mut self.state);
            self.embedding
                .to_state(&z_next[i * dz..(i + 1) * dz], &mut to);
            let ok = self.env.reachable(&self.state, &to, self.reach_tolerance);
            *o = if ok { REACHABLE } else { UNREACHABLE };
        }
        Ok(())
    }
}
