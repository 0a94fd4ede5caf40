//! CEM-MPC over a latent model (the CPC-CEM baseline).

use std::time::Instant;

use elast_plan::{Cem, CemConfig, LatentModel};

use crate::agent::{Agent, AgentError, Decision, Encoder, EpisodeSetup, Observation, encode_goal};

/// CEM over action sequences with the learned forward model, first action
/// executed, replanned every step (the CPC-CEM baseline).
pub struct CemAgent<E, M> {
    pub encoder: E,
    pub model: M,
    pub config: CemConfig,
    goal: Vec<f32>,
    warm: Option<Vec<f32>>,
    seed: u64,
    name: String,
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
            name: "cpc-cem".to_string(),
        }
    }

    /// The agent under another name (a variant of the baseline, e.g. on
    /// another forward model), as its episode records name it.
    pub fn named(mut self, name: &str) -> Self {
        self.name = name.to_string();
        self
    }
}

impl<E: Encoder, M: LatentModel> Agent for CemAgent<E, M> {
    fn name(&self) -> &str {
        &self.name
    }
    fn begin(&mut self, setup: &EpisodeSetup) -> Result<(), AgentError> {
        self.goal = encode_goal(&mut self.encoder, setup)?;
        self.warm = None;
        self.seed = setup.seed;
        Ok(())
    }
    fn act(&mut self, obs: &Observation) -> Result<Decision, AgentError> {
        let z = self.encoder.encode(obs.image, 1)?;
        let began = Instant::now();
        let cfg = CemConfig {
            seed: elast_sim::seed::mix(self.seed, obs.step as u64),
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
