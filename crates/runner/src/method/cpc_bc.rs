//! CPC-BC (paper A.4.3): the goal-conditioned latent policy
//! `pi_bc(z, z_goal)` (4 x 64 LeakyReLU, hindsight goals), trained with the
//! ELAST checkpoint (its stage `bc_policy`, on the frozen latents) and
//! stored in it.

use elast_control::agents::GoalPolicyAgent;
use elast_control::{Agent, AgentError, TargetPolicy};
use elast_learn::LearnedModel;

use super::Method;
use super::elast::{Shared, shared};
use crate::{Result, RunError};

/// The paper's Table 1 row.
pub const PAPER: [(f64, f64); 6] = [
    (0.18, 0.02),
    (0.0, 0.0),
    (0.0, 0.0),
    (0.42, 0.03),
    (0.03, 0.02),
    (0.03, 0.0),
];

/// The CPC-BC goal policy of a shared ELAST model as a [`TargetPolicy`]
/// (`target` is the goal latent).
pub struct GoalPolicy(pub Shared);

impl TargetPolicy for GoalPolicy {
    fn act(&mut self, z: &[f32], target: &[f32]) -> std::result::Result<Vec<f32>, AgentError> {
        self.0.act_with(z, target, LearnedModel::act_goal)
    }
}

/// The agent on an ELAST checkpoint's bytes.
pub fn agent(bytes: &[u8]) -> Result<Box<dyn Agent>> {
    let m = shared(bytes)?;
    if !m.0.borrow().has_goal_policy() {
        return Err(RunError::Agent {
            method: Method::CpcBc,
            source: AgentError::model(
                "the checkpoint has no goal-conditioned policy (written by an \
                 older elast); train it again with `elast train`",
            ),
        });
    }
    Ok(Box::new(GoalPolicyAgent::new(
        m.clone(),
        GoalPolicy(m),
        Method::CpcBc.name(),
    )))
}
