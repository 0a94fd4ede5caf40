//! Random actions (the Random baseline).

use elast_sim::dataset::{derived_rng, random_actions};

use crate::agent::{Agent, AgentError, Decision, EpisodeSetup, Observation};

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
