//! Building each method's agent from a trained model.

use std::cell::RefCell;
use std::rc::Rc;

use elast_control::agents::{CemAgent, ElastAgent, GoalPolicyAgent, OracleAgent, RandomAgent};
use elast_control::{Agent, AgentError, Encoder, TargetPolicy};
use elast_learn::{LearnedModel, VisualBcModel};
use elast_plan::{CemConfig, LatentModel, ModelError, ModelThresholds, PlannerConfig};
use elast_sim::make_env;

/// Methods the runner knows, in Table 1's order.
pub const METHODS: [&str; 7] = [
    "elast",
    "cpc-cem",
    "cpc-bc",
    "htm",
    "visual-bc",
    "random",
    "oracle",
];

/// Methods that need a trained model (which file: [`crate::bc::model_file`]).
pub fn needs_model(method: &str) -> bool {
    uses_elast_model(method) || method == "visual-bc" || method == "htm"
}

/// Methods that run on the ELAST checkpoint (encoder `phi` and its heads).
pub fn uses_elast_model(method: &str) -> bool {
    matches!(method, "elast" | "cpc-cem" | "cpc-bc")
}

/// Paper A.3.2: 2500 iterations for block-param, planar-robot and cable.
/// `r_discard` is 0.75 `r_neigh` instead of Table 4's 0.25: on the learned
/// block-s latents the paper's value fills the lanes with nodes that differ
/// only off the data manifold, and the tree rarely reaches a goal past a wall
/// (README, "Design choices", has the measurements).
pub fn planner_config(env: &str) -> PlannerConfig {
    let n_iter = if matches!(env, "block-param" | "planar-robot" | "cable") {
        2500
    } else {
        5000
    };
    PlannerConfig {
        n_iter,
        r_discard_factor: Some(ELAST_DISCARD_FACTOR),
        ..PlannerConfig::default()
    }
}

/// `r_discard / r_neigh` of the runner's ELAST (the paper's is 0.25).
pub const ELAST_DISCARD_FACTOR: f32 = 0.75;

/// While ELAST-MPC follows no exact plan, a query may grow its tree up to
/// this many times `n_iter` iterations, stopping at the first node in the
/// goal region (`ElastAgent::unsolved_iterations`).
pub const ELAST_UNSOLVED_ITERATIONS_FACTOR: usize = 4;

/// One trained model shared by an agent's encoder, latent model and policy
/// (they are one object in three roles; an agent lives on one thread).
#[derive(Clone)]
pub struct Shared(pub Rc<RefCell<LearnedModel>>);

impl Encoder for Shared {
    fn latent_dim(&self) -> usize {
        self.0.borrow().meta().latent_dim
    }
    fn set_scene(&mut self, scene: &[u8]) -> Result<(), AgentError> {
        let mut m = self.0.borrow_mut();
        if m.meta().context_dim > 0 {
            m.set_scene(scene).map_err(AgentError::model)?;
        }
        Ok(())
    }
    fn encode(&mut self, images: &[u8], _n: usize) -> Result<Vec<f32>, AgentError> {
        self.0.borrow().encode(images).map_err(AgentError::model)
    }
}

impl TargetPolicy for Shared {
    fn act(&mut self, z: &[f32], target: &[f32]) -> Result<Vec<f32>, AgentError> {
        let mut m = self.0.borrow_mut();
        let mut a = vec![0.0; m.meta().action_dim];
        m.act(z, target, &mut a).map_err(AgentError::model)?;
        Ok(a)
    }
}

impl LatentModel for Shared {
    fn latent_dim(&self) -> usize {
        self.0.borrow().meta().latent_dim
    }
    fn action_dim(&self) -> usize {
        self.0.borrow().meta().action_dim
    }
    fn thresholds(&self) -> ModelThresholds {
        self.0.borrow().thresholds()
    }
    fn expand(
        &mut self,
        z: &[f32],
        a: &[f32],
        next: &mut [f32],
        u: &mut [f32],
    ) -> Result<(), ModelError> {
        self.0.borrow_mut().expand(z, a, next, u)
    }
    fn log_density(
        &mut self,
        z: &[f32],
        z_next: &[f32],
        out: &mut [f32],
    ) -> Result<(), ModelError> {
        self.0.borrow_mut().log_density(z, z_next, out)
    }
}

/// The forward model `h_f` of Eq. 1 alone, as CPC-CEM plans with it.
pub struct ForwardModel(pub Shared);

impl LatentModel for ForwardModel {
    fn latent_dim(&self) -> usize {
        LatentModel::latent_dim(&self.0)
    }
    fn action_dim(&self) -> usize {
        self.0.action_dim()
    }
    fn thresholds(&self) -> ModelThresholds {
        self.0.thresholds()
    }
    fn expand(
        &mut self,
        z: &[f32],
        a: &[f32],
        next: &mut [f32],
        u: &mut [f32],
    ) -> Result<(), ModelError> {
        self.0
            .0
            .borrow_mut()
            .predict_forward(z, a, next)
            .map_err(|e| Box::new(e) as ModelError)?;
        u.fill(0.0);
        Ok(())
    }
    fn log_density(
        &mut self,
        _z: &[f32],
        _z_next: &[f32],
        out: &mut [f32],
    ) -> Result<(), ModelError> {
        out.fill(0.0);
        Ok(())
    }
}

/// Build a method's agent. `model` is the trained checkpoint's bytes (each
/// worker thread decodes its own copy): the ELAST checkpoint, or for
/// `visual-bc` its own model.
/// The runner's ELAST-MPC agent on a shared learned model: the env's
/// planner settings, searching longer while it holds no exact plan.
pub fn elast_agent(m: Shared, env: &str) -> ElastAgent<Shared, Shared, Shared> {
    let cfg = planner_config(env);
    let mut agent = ElastAgent::new(m.clone(), m.clone(), m, cfg.clone());
    agent.unsolved_iterations = Some(ELAST_UNSOLVED_ITERATIONS_FACTOR * cfg.n_iter);
    agent
}

pub fn make_agent(method: &str, env: &str, model: Option<&[u8]>) -> Result<Box<dyn Agent>, String> {
    let learned = || -> Result<Shared, String> {
        let bytes = model.ok_or_else(|| format!("method {method} needs a trained model"))?;
        let m = LearnedModel::from_bytes(bytes).map_err(|e| e.to_string())?;
        Ok(Shared(Rc::new(RefCell::new(m))))
    };
    Ok(match method {
        "elast" => Box::new(elast_agent(learned()?, env)),
        "cpc-cem" => {
            let m = learned()?;
            Box::new(CemAgent::new(
                m.clone(),
                ForwardModel(m),
                CemConfig::default(),
            ))
        }
        "cpc-bc" => {
            let m = learned()?;
            if !m.0.borrow().has_goal_policy() {
                return Err(
                    "method cpc-bc: the checkpoint has no goal-conditioned policy \
                            (trained before the bc_policy stage); `elast reproduce --methods \
                            cpc-bc` adds it"
                        .into(),
                );
            }
            Box::new(GoalPolicyAgent::new(
                m.clone(),
                crate::bc::GoalPolicy(m),
                "cpc-bc",
            ))
        }
        "visual-bc" => {
            let bytes = model.ok_or("method visual-bc needs its trained model")?;
            let m = VisualBcModel::from_bytes(bytes).map_err(|e| e.to_string())?;
            Box::new(crate::bc::VisualBcAgent::new(m))
        }
        "htm" => {
            let bytes = model.ok_or("method htm needs its trained model")?;
            let m = elast_learn::htm::HtmModel::from_bytes(bytes).map_err(|e| e.to_string())?;
            Box::new(crate::htm::HtmAgent::new(
                m,
                crate::htm::HtmAgentConfig::default(),
            ))
        }
        "random" => Box::new(RandomAgent::default()),
        "oracle" => Box::new(OracleAgent::new(
            make_env(env, None, 32).map_err(|e| e.to_string())?,
        )),
        other => {
            return Err(format!(
                "unknown method '{other}'; known: {}",
                METHODS.join(", ")
            ));
        }
    })
}
