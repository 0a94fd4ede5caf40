//! The methods: ELAST-MPC, CEM-MPC, goal-conditioned policies, random, oracle.

use std::time::Instant;

use elast_plan::{Cem, CemConfig, LatentModel, Planner, PlannerConfig, Termination, dist};
use elast_sim::Env;
use elast_sim::dataset::{derived_rng, random_actions};
use elast_sim::oracle::{Plan, SearchConfig, search};

use crate::agent::{Agent, AgentError, Decision, Encoder, EpisodeSetup, Observation, TargetPolicy};

/// ELAST in model-predictive control (paper Fig. 1c): every step encode the
/// observation; every `replan_every` steps grow a new tree from the current
/// latent to the goal's; hand the first path node not yet within reach to the
/// local policy.
pub struct ElastAgent<E, M, P> {
    pub encoder: E,
    pub model: M,
    pub policy: P,
    pub planner: PlannerConfig,
    pub termination: Termination,
    /// Replan period `R` (SPEC §5: 1).
    pub replan_every: usize,
    /// A path node closer than this to the current latent counts as reached
    /// (default: the model's `r_neigh`).
    pub reach_radius: Option<f32>,
    /// When a replan only finds an approximate path (no node reached the
    /// goal region) but the plan being followed reached it, keep following
    /// the old plan. Not in the paper, which is silent on it; the nearest
    /// node of an approximate tree often lies across a wall from the goal,
    /// and switching to it strands the agent there (measured in the README).
    pub keep_exact_plan: bool,
    /// Iteration budget of a query made while the agent follows no exact
    /// plan (the first query, and after approximate ones): the tree grows
    /// until a node reaches the goal region or this many iterations pass.
    /// `None`: `n_iter`, like every query. Not in the paper; far goals need
    /// deeper trees than 5000 iterations grow on learned latents (README).
    pub unsolved_iterations: Option<usize>,
    name: String,
    goal: Vec<f32>,
    path: Vec<Vec<f32>>,
    path_exact: bool,
    /// Index of the path node being pursued.
    cursor: usize,
    since_plan: usize,
    episode_seed: u64,
}

impl<E: Encoder, M: LatentModel, P: TargetPolicy> ElastAgent<E, M, P> {
    pub fn new(encoder: E, model: M, policy: P, planner: PlannerConfig) -> Self {
        let termination = Termination::from_config(&planner);
        ElastAgent {
            encoder,
            model,
            policy,
            planner,
            termination,
            replan_every: 1,
            reach_radius: None,
            keep_exact_plan: true,
            unsolved_iterations: None,
            name: "elast".into(),
            goal: Vec::new(),
            path: Vec::new(),
            path_exact: false,
            cursor: 0,
            since_plan: 0,
            episode_seed: 0,
        }
    }
    pub fn named(mut self, name: &str) -> Self {
        self.name = name.to_string();
        self
    }

    /// The subgoal: the first path node not yet reached. Progress along the
    /// path only moves forward, so that a node left behind between replans
    /// never pulls the agent back.
    fn subgoal(&mut self, z: &[f32]) -> Vec<f32> {
        let reach = self.reach_radius.unwrap_or(self.model.thresholds().r_neigh);
        while self.cursor + 1 < self.path.len() && dist(&self.path[self.cursor], z) <= reach {
            self.cursor += 1;
        }
        self.path
            .get(self.cursor)
            .cloned()
            .unwrap_or_else(|| self.goal.clone())
    }
}

impl<E: Encoder, M: LatentModel, P: TargetPolicy> Agent for ElastAgent<E, M, P> {
    fn name(&self) -> &str {
        &self.name
    }
    fn begin(&mut self, setup: &EpisodeSetup) -> Result<(), AgentError> {
        self.encoder.set_scene(setup.scene_image)?;
        self.goal = self.encoder.encode(setup.goal_image, 1)?;
        self.path.clear();
        self.path_exact = false;
        self.since_plan = 0;
        self.episode_seed = setup.seed;
        Ok(())
    }
    fn act(&mut self, obs: &Observation) -> Result<Decision, AgentError> {
        let z = self.encoder.encode(obs.image, 1)?;
        let mut planning_seconds = None;
        if self.path.is_empty() || self.since_plan >= self.replan_every {
            let began = Instant::now();
            let mut cfg = PlannerConfig {
                seed: self
                    .episode_seed
                    .wrapping_mul(1_000_003)
                    .wrapping_add(obs.step as u64),
                ..self.planner.clone()
            };
            let mut termination = self.termination;
            if let Some(n) = self.unsolved_iterations.filter(|_| !self.path_exact) {
                cfg.n_iter = n;
                cfg.stop_at_goal = true;
                termination.max_iterations = Some(n);
            }
            let mut planner = Planner::new(cfg).map_err(AgentError::model)?;
            let result = planner.solve(&mut self.model, &z, &self.goal, termination)?;
            let keep_old = self.keep_exact_plan && self.path_exact && !result.exact;
            if !keep_old {
                self.path = result.path;
                self.path_exact = result.exact;
                // The path starts at the tree's root, the current latent.
                self.cursor = 1.min(self.path.len().saturating_sub(1));
            }
            self.since_plan = 0;
            planning_seconds = Some(began.elapsed().as_secs_f64());
        }
        self.since_plan += 1;
        let target = self.subgoal(&z);
        let action = self.policy.act(&z, &target)?;
        Ok(Decision {
            action,
            planning_seconds,
            plan: Some(self.path.clone()),
            latent: Some(z),
        })
    }
}

/// CEM over action sequences with the learned forward model, first action
/// executed, replanned every step (the CPC-CEM baseline).
pub struct CemAgent<E, M> {
    pub encoder: E,
    pub model: M,
    pub config: CemConfig,
    goal: Vec<f32>,
    warm: Option<Vec<f32>>,
    seed: u64,
}

impl<E: Encoder, M: LatentModel> CemAgent<E, M> {
    pub fn new(encoder: E, model: M, config: CemConfig) -> Self {
        CemAgent {
            encoder,
            model,
            config,
            goal: Vec::new(),
            warm: None,
            seed: 0,
        }
    }
}

impl<E: Encoder, M: LatentModel> Agent for CemAgent<E, M> {
    fn name(&self) -> &str {
        "cpc-cem"
    }
    fn begin(&mut self, setup: &EpisodeSetup) -> Result<(), AgentError> {
        self.encoder.set_scene(setup.scene_image)?;
        self.goal = self.encoder.encode(setup.goal_image, 1)?;
        self.warm = None;
        self.seed = setup.seed;
        Ok(())
    }
    fn act(&mut self, obs: &Observation) -> Result<Decision, AgentError> {
        let z = self.encoder.encode(obs.image, 1)?;
        let began = Instant::now();
        let cfg = CemConfig {
            seed: self
                .seed
                .wrapping_mul(1_000_003)
                .wrapping_add(obs.step as u64),
            ..self.config.clone()
        };
        let mut cem = Cem::new(cfg).map_err(AgentError::model)?;
        let result = cem.plan(&mut self.model, &z, &self.goal, self.warm.as_deref())?;
        self.warm = Some(result.shifted_mean());
        let dz = z.len();
        let plan: Vec<Vec<f32>> = result.predicted.chunks(dz).map(<[f32]>::to_vec).collect();
        Ok(Decision {
            action: result.first_action().to_vec(),
            planning_seconds: Some(began.elapsed().as_secs_f64()),
            plan: Some(plan),
            latent: Some(z),
        })
    }
}

/// A goal-conditioned policy on latents, `pi(z, z_goal)` (the CPC-BC baseline).
pub struct GoalPolicyAgent<E, P> {
    pub encoder: E,
    pub policy: P,
    name: String,
    goal: Vec<f32>,
}

impl<E: Encoder, P: TargetPolicy> GoalPolicyAgent<E, P> {
    pub fn new(encoder: E, policy: P, name: &str) -> Self {
        GoalPolicyAgent {
            encoder,
            policy,
            name: name.to_string(),
            goal: Vec::new(),
        }
    }
}

impl<E: Encoder, P: TargetPolicy> Agent for GoalPolicyAgent<E, P> {
    fn name(&self) -> &str {
        &self.name
    }
    fn begin(&mut self, setup: &EpisodeSetup) -> Result<(), AgentError> {
        self.encoder.set_scene(setup.scene_image)?;
        self.goal = self.encoder.encode(setup.goal_image, 1)?;
        Ok(())
    }
    fn act(&mut self, obs: &Observation) -> Result<Decision, AgentError> {
        let z = self.encoder.encode(obs.image, 1)?;
        let action = self.policy.act(&z, &self.goal)?;
        Ok(Decision {
            action,
            latent: Some(z),
            ..Decision::default()
        })
    }
}

/// Random actions from the data-collection process (the Random baseline).
#[derive(Default)]
pub struct RandomAgent {
    actions: Vec<Vec<f32>>,
}

impl Agent for RandomAgent {
    fn name(&self) -> &str {
        "random"
    }
    fn begin(&mut self, setup: &EpisodeSetup) -> Result<(), AgentError> {
        let mut rng = derived_rng(setup.seed, 41, 0);
        self.actions = random_actions(&mut rng, setup.action_dim, setup.max_steps);
        Ok(())
    }
    fn act(&mut self, obs: &Observation) -> Result<Decision, AgentError> {
        let action = self
            .actions
            .get(obs.step)
            .cloned()
            .unwrap_or_else(|| vec![0.0; self.actions[0].len()]);
        Ok(Decision {
            action,
            ..Decision::default()
        })
    }
}

/// The oracle: A* on the true state with the true dynamics (privileged),
/// replanned whenever the state leaves the plan.
pub struct OracleAgent {
    model: Box<dyn Env>,
    search: SearchConfig,
    goal: Vec<f32>,
    plan: Option<(Plan, usize)>,
    steps_left: usize,
}

impl OracleAgent {
    /// `model` is a second instance of the episode's env, used for search.
    pub fn new(model: Box<dyn Env>) -> Self {
        let search = SearchConfig::for_env(model.name());
        OracleAgent {
            model,
            search,
            goal: Vec::new(),
            plan: None,
            steps_left: 0,
        }
    }
}

impl Agent for OracleAgent {
    fn name(&self) -> &str {
        "oracle"
    }
    fn begin(&mut self, setup: &EpisodeSetup) -> Result<(), AgentError> {
        self.model.set_context(setup.context)?;
        self.goal = setup.goal_state.to_vec();
        self.plan = None;
        self.steps_left = setup.max_steps;
        Ok(())
    }
    fn act(&mut self, obs: &Observation) -> Result<Decision, AgentError> {
        let on_plan = self.plan.as_ref().is_some_and(|(p, k)| {
            *k < p.actions.len()
                && p.states[*k]
                    .iter()
                    .zip(obs.state)
                    .all(|(a, b)| (a - b).abs() <= 1e-5)
        });
        let mut planning_seconds = None;
        if !on_plan {
            let began = Instant::now();
            let left = self.steps_left.saturating_sub(obs.step).max(1);
            self.plan = search(
                self.model.as_mut(),
                obs.state,
                &self.goal,
                left,
                &self.search,
            )?
            .map(|p| (p, 0));
            planning_seconds = Some(began.elapsed().as_secs_f64());
        }
        let action = match self.plan.as_mut() {
            Some((p, k)) => {
                *k += 1;
                p.actions[*k - 1].clone()
            }
            // No plan found: stand still rather than wander.
            None => vec![0.0; self.model.action_dim()],
        };
        let plan = self
            .plan
            .as_ref()
            .map(|(p, k)| p.states[k.saturating_sub(1)..].to_vec());
        Ok(Decision {
            action,
            planning_seconds,
            plan,
            latent: Some(obs.state.to_vec()),
        })
    }
}
