//! Building each method's agent from a trained model.

use std::cell::RefCell;
use std::rc::Rc;

use elast_control::agents::{CemAgent, ElastAgent, OracleAgent, RandomAgent};
use elast_control::{Agent, AgentError, Encoder, TargetPolicy};
use elast_learn::LearnedModel;
use elast_plan::{CemConfig, LatentModel, ModelError, ModelThresholds, PlannerConfig};
use elast_sim::make_env;

/// Methods the runner knows, in Table 1's order.
pub const METHODS: [&str; 4] = ["elast", "cpc-cem", "random", "oracle"];

/// Methods that need the trained models.
pub fn needs_model(method: &str) -> bool {
    matches!(method, "elast" | "cpc-cem")
}

/// Paper A.3.2: 2500 iterations for block-param, planar-robot and cable.
pub fn planner_config(env: &str) -> PlannerConfig {
    let n_iter = if matches!(env, "block-param" | "planar-robot" | "cable") {
        2500
    } else {
        5000
    };
    PlannerConfig {
        n_iter,
        ..PlannerConfig::default()
    }
}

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
/// worker thread decodes its own copy).
pub fn make_agent(method: &str, env: &str, model: Option<&[u8]>) -> Result<Box<dyn Agent>, String> {
    let learned = || -> Result<Shared, String> {
        let bytes = model.ok_or_else(|| format!("method {method} needs a trained model"))?;
        let m = LearnedModel::from_bytes(bytes).map_err(|e| e.to_string())?;
        Ok(Shared(Rc::new(RefCell::new(m))))
    };
    Ok(match method {
        "elast" => {
            let m = learned()?;
            Box::new(ElastAgent::new(
                m.clone(),
                m.clone(),
                m,
                planner_config(env),
            ))
        }
        "cpc-cem" => {
            let m = learned()?;
            Box::new(CemAgent::new(
                m.clone(),
                ForwardModel(m),
                CemConfig::default(),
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
