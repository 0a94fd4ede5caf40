//! A goal-conditioned latent policy acting alone (the CPC-BC baseline).

use crate::agent::{
    Agent, AgentError, Decision, Encoder, EpisodeSetup, Observation, TargetPolicy, encode_goal,
};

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
        self.goal = encode_goal(&mut self.encoder, setup)?;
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
