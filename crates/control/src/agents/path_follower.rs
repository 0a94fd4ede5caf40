//! Following a fixed latent path with the local policy: ELAST-MPC's control
//! half alone. Given the encoded states of a known-good route (a test case's
//! witness), it tells whether the encoder and the policy can carry the agent
//! along a path once the planner has found one.

use elast_plan::dist;

use crate::agent::{
    Agent, AgentError, Decision, Encoder, EpisodeSetup, Observation, TargetPolicy, encode_goal,
};

/// The subgoal on `path`: the first node not yet within `reach` of `z`,
/// from `cursor` on, and the goal itself once every node is (SPEC §5 is
/// silent there; a path ends up to `r_neigh` short of the goal, and a root
/// already in the goal region has a path of one node, the agent's own
/// latent). Progress only moves forward, so that a node left behind never
/// pulls the agent back.
pub fn subgoal(
    path: &[Vec<f32>],
    cursor: &mut usize,
    z: &[f32],
    reach: f32,
    goal: &[f32],
) -> Vec<f32> {
    while *cursor < path.len() && dist(&path[*cursor], z) <= reach {
        *cursor += 1;
    }
    path.get(*cursor).cloned().unwrap_or_else(|| goal.to_vec())
}

/// The policy's action from `z` toward `target`; with `full_speed`, stretched
/// to the action bound while the target is beyond `reach`.
pub fn act_toward<P: TargetPolicy>(
    policy: &mut P,
    z: &[f32],
    target: &[f32],
    reach: f32,
    full_speed: bool,
) -> Result<Vec<f32>, AgentError> {
    let mut action = policy.act(z, target)?;
    if full_speed && dist(z, target) > reach {
        stretch_to_bound(&mut action);
    }
    Ok(action)
}

/// Scales `action` so that its largest component is at the bound 1 (a zero
/// action stays zero).
pub fn stretch_to_bound(action: &mut [f32]) {
    let peak = action.iter().fold(0.0f32, |m, a| m.max(a.abs()));
    if peak > 1e-6 {
        for a in action.iter_mut() {
            *a = (*a / peak).clamp(-1.0, 1.0);
        }
    }
}

/// Follows [`PathFollowerAgent::path`] (set before each episode; its first
/// node is the start) with the policy.
pub struct PathFollowerAgent<E, P> {
    pub encoder: E,
    pub policy: P,
    /// The latent path of the next episode.
    pub path: Vec<Vec<f32>>,
    /// A node closer than this to the current latent counts as reached.
    pub reach: f32,
    /// Stretch actions to the action bound, as ELAST-MPC does with
    /// `ElastAgent::full_speed`.
    pub full_speed: bool,
    goal: Vec<f32>,
    cursor: usize,
}

impl<E: Encoder, P: TargetPolicy> PathFollowerAgent<E, P> {
    pub fn new(encoder: E, policy: P, reach: f32) -> Self {
        PathFollowerAgent {
            encoder,
            policy,
            path: Vec::new(),
            reach,
            full_speed: false,
            goal: Vec::new(),
            cursor: 0,
        }
    }
}

impl<E: Encoder, P: TargetPolicy> Agent for PathFollowerAgent<E, P> {
    fn name(&self) -> &str {
        "path-follower"
    }
    fn begin(&mut self, setup: &EpisodeSetup) -> Result<(), AgentError> {
        self.goal = encode_goal(&mut self.encoder, setup)?;
        // Node 0 is the start, where the agent already is.
        self.cursor = 1.min(self.path.len().saturating_sub(1));
        Ok(())
    }
    fn act(&mut self, obs: &Observation) -> Result<Decision, AgentError> {
        let z = self.encoder.encode(obs.image, 1)?;
        let target = subgoal(&self.path, &mut self.cursor, &z, self.reach, &self.goal);
        let action = act_toward(&mut self.policy, &z, &target, self.reach, self.full_speed)?;
        Ok(Decision {
            action,
            plan: Some(self.path.clone()),
            latent: Some(z),
            ..Decision::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::{stretch_to_bound, subgoal};

    #[test]
    fn subgoals_advance_along_the_path_and_end_at_the_goal() {
        let path = vec![vec![0.0], vec![1.0], vec![2.0]];
        let goal = vec![2.5];
        let mut cursor = 1;
        // Not yet at node 1: pursue it.
        assert_eq!(subgoal(&path, &mut cursor, &[0.2], 0.5, &goal), vec![1.0]);
        // Within reach of node 1: the next node.
        assert_eq!(subgoal(&path, &mut cursor, &[0.9], 0.5, &goal), vec![2.0]);
        // Back near the start: progress is kept.
        assert_eq!(subgoal(&path, &mut cursor, &[0.0], 0.5, &goal), vec![2.0]);
        // Every node reached: the goal itself, not the last node again.
        assert_eq!(subgoal(&path, &mut cursor, &[2.1], 0.5, &goal), goal);
    }

    #[test]
    fn a_path_of_only_the_root_pursues_the_goal() {
        let (mut cursor, z) = (0, vec![1.0]);
        assert_eq!(
            subgoal(std::slice::from_ref(&z), &mut cursor, &z, 0.5, &[1.3]),
            vec![1.3]
        );
    }

    #[test]
    fn stretching_keeps_the_direction_and_reaches_the_bound() {
        let mut a = vec![0.2, -0.5];
        stretch_to_bound(&mut a);
        assert_eq!(a, vec![0.4, -1.0]);
        // Already at the bound: unchanged.
        let mut b = vec![1.0, 0.3];
        stretch_to_bound(&mut b);
        assert_eq!(b, vec![1.0, 0.3]);
        // No direction: no motion.
        let mut z = vec![0.0, 0.0];
        stretch_to_bound(&mut z);
        assert_eq!(z, vec![0.0, 0.0]);
    }
}
