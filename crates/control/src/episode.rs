//! Running one episode of an agent on a test case in the simulator.

use serde::{Deserialize, Serialize};

use elast_sim::testcases::TestCase;
use elast_sim::{Env, SimError};

use crate::agent::{Agent, AgentError, EpisodeSetup, Observation};

/// What the runner keeps of one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    pub case: usize,
    pub method: String,
    pub seed: u64,
    pub success: bool,
    /// Steps taken (the step of success, or max steps).
    pub steps: usize,
    /// Planning time of every decision that planned, seconds.
    pub planning_seconds: Vec<f64>,
    /// Length of the agent's route in the workspace.
    pub path_length: f32,
    /// Env distance between the final state and the goal.
    pub final_distance: f32,
}

/// The states, plans and latents of an episode, for animations.
#[derive(Debug, Clone, Default)]
pub struct EpisodeTrace {
    pub states: Vec<Vec<f32>>,
    pub plans: Vec<Option<Vec<Vec<f32>>>>,
    pub latents: Vec<Option<Vec<f32>>>,
}

/// What an episode starts from: the scene without the agent and the goal
/// observation, rendered by the episode's env.
pub struct EpisodeStart {
    pub scene: Vec<u8>,
    pub goal_image: Vec<u8>,
}

impl EpisodeStart {
    /// Renders the case's scene and goal, and leaves `env` in the case's
    /// context at its start state.
    pub fn prepare(env: &mut dyn Env, case: &TestCase) -> Result<EpisodeStart, SimError> {
        let d = &case.draft;
        let res = env.resolution();
        env.set_context(&d.context)?;
        let mut scene = vec![0u8; res * res * 3];
        env.render_scene(&mut scene)?;
        let mut goal_image = vec![0u8; res * res * 3];
        env.set_state(&d.goal)?;
        env.render(&mut goal_image)?;
        env.set_state(&d.start)?;
        Ok(EpisodeStart { scene, goal_image })
    }

    /// What the agent learns before the episode (`name`: the env's name).
    pub fn setup<'a>(
        &'a self,
        name: &'a str,
        env: &dyn Env,
        case: &'a TestCase,
        seed: u64,
    ) -> EpisodeSetup<'a> {
        EpisodeSetup {
            env: name,
            context: &case.draft.context,
            scene_image: &self.scene,
            goal_image: &self.goal_image,
            goal_state: &case.draft.goal,
            resolution: env.resolution(),
            action_dim: env.action_dim(),
            max_steps: env.max_steps(),
            seed,
        }
    }
}

/// Run `agent` on `case` until success or the env's max steps. Success is
/// judged on the true state after every step.
pub fn run_episode(
    env: &mut dyn Env,
    agent: &mut dyn Agent,
    case: &TestCase,
    seed: u64,
    mut trace: Option<&mut EpisodeTrace>,
) -> Result<EpisodeRecord, AgentError> {
    let d = &case.draft;
    let bytes = env.resolution() * env.resolution() * 3;
    let start = EpisodeStart::prepare(env, case)?;
    let name = env.name().to_string();
    agent.begin(&start.setup(&name, env, case, seed))?;
    let mut record = EpisodeRecord {
        case: case.id,
        method: agent.name().to_string(),
        seed,
        success: false,
        steps: 0,
        planning_seconds: Vec::new(),
        path_length: 0.0,
        final_distance: 0.0,
    };
    let mut image = vec![0u8; bytes];
    let mut state = env.state();
    if let Some(t) = trace.as_deref_mut() {
        t.states.push(state.clone());
    }
    let max_steps = env.max_steps();
    while record.steps < max_steps && !env.is_success(&state, &d.goal) {
        env.render(&mut image)?;
        let decision = agent.act(&Observation {
            image: &image,
            state: &state,
            step: record.steps,
        })?;
        if let Some(s) = decision.planning_seconds {
            record.planning_seconds.push(s);
        }
        let before = env.agent_position(&state);
        env.step(&decision.action)?;
        state = env.state();
        let after = env.agent_position(&state);
        record.path_length +=
            ((after[0] - before[0]).powi(2) + (after[1] - before[1]).powi(2)).sqrt();
        record.steps += 1;
        if let Some(t) = trace.as_deref_mut() {
            t.states.push(state.clone());
            t.plans.push(decision.plan);
            t.latents.push(decision.latent);
        }
    }
    record.success = env.is_success(&state, &d.goal);
    record.final_distance = env.distance(&state, &d.goal);
    Ok(record)
}
