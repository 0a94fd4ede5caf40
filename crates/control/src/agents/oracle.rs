//! The oracle agent: A* on the true state and dynamics (privileged).

use std::time::Instant;

use elast_sim::Env;
use elast_sim::oracle::{Plan, SearchConfig, search};

use crate::agent::{Agent, AgentError, Decision, EpisodeSetup, Observation};

/// The oracle: A* on the true state with the true dynamics (privileged),
/// replanned whenever the state leaves the plan. When a search finds no
/// route it stands still for the rest of the episode: the state no longer
/// changes and fewer steps are left, so searching again could only fail
/// again, and on the cable each failed search costs seconds.
pub struct OracleAgent {
    model: Box<dyn Env>,
    search: SearchConfig,
    goal: Vec<f32>,
    plan: Option<(Plan, usize)>,
    steps_left: usize,
    gave_up: bool,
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
            gave_up: false,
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
        self.gave_up = false;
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
        if !on_plan && !self.gave_up {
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
            self.gave_up = self.plan.is_none();
            planning_seconds = Some(began.elapsed().as_secs_f64());
        }
        let action = match self.plan.as_mut() {
            Some((p, k)) => {
                *k += 1;
                p.actions[*k - 1].clone()
            }
            // No route found: stand still rather than wander.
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
