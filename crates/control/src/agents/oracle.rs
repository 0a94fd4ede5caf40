//! The oracle agent: A* on the true state and dynamics (privileged).

use elast_sim::Env;
use elast_sim::oracle::{Replanner, SearchConfig};

use crate::agent::{Agent, AgentError, Decision, EpisodeSetup, Observation};

/// The oracle: A* on the true state with the true dynamics (privileged), in
/// the closed loop of [`Replanner`] (replanned whenever the state leaves the
/// plan; approximate plans are followed and searched on; when no step makes
/// progress it stands still).
pub struct OracleAgent {
    model: Box<dyn Env>,
    search: SearchConfig,
    replanner: Replanner,
    steps_left: usize,
}

impl OracleAgent {
    /// `model` is a second instance of the episode's env, used for search.
    pub fn new(model: Box<dyn Env>) -> Self {
        let search = SearchConfig::for_env(model.name());
        OracleAgent {
            model,
            replanner: Replanner::new(search.clone(), &[]),
            search,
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
        self.replanner = Replanner::new(self.search.clone(), setup.goal_state);
        self.steps_left = setup.max_steps;
        Ok(())
    }
    fn act(&mut self, obs: &Observation) -> Result<Decision, AgentError> {
        let left = self.steps_left.saturating_sub(obs.step).max(1);
        let decision = self.replanner.act(self.model.as_mut(), obs.state, left)?;
        Ok(Decision {
            // No route found: stand still rather than wander.
            action: decision
                .action
                .unwrap_or_else(|| vec![0.0; self.model.action_dim()]),
            planning_seconds: decision.planning.map(|d| d.as_secs_f64()),
            plan: self.replanner.remaining_states().map(<[_]>::to_vec),
            latent: Some(obs.state.to_vec()),
        })
    }
}
