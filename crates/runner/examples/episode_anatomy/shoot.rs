//! `--shoot K`: the local policy's action checked against the ensemble.
//!
//! A stalled ELAST episode holds a plan whose subgoal lies 1-2 reach radii
//! away, yet the policy's action toward it is near zero. Either no action
//! moves the latent toward the subgoal (the plan is wrong), or one does and
//! the MSE-trained policy does not find it (the policy is wrong). This
//! policy tells them apart in closed loop: it scores the policy's action and
//! a `K^action_dim` grid of actions over `[-1, 1]^action_dim` by the
//! ensemble's predicted distance to the subgoal, and acts with the best.

use elast_control::{AgentError, TargetPolicy};
use elast_plan::{LatentModel, dist};
use elast_runner::method::elast::Shared;

/// The agent's policy: the learned one, or the learned one refined by
/// one-step shooting on the ensemble.
pub enum Policy {
    Learned(Shared),
    Shooting { model: Shared, grid: usize },
}

impl TargetPolicy for Policy {
    fn act(&mut self, z: &[f32], target: &[f32]) -> Result<Vec<f32>, AgentError> {
        match self {
            Policy::Learned(p) => p.act(z, target),
            Policy::Shooting { model, grid } => {
                let learned = model.act(z, target)?;
                let candidates = candidates(&learned, *grid);
                let n = candidates.len() / learned.len();
                let d = z.len();
                let zs: Vec<f32> = (0..n).flat_map(|_| z.iter().copied()).collect();
                let mut next = vec![0.0f32; n * d];
                let mut unc = vec![0.0f32; n];
                model
                    .expand(&zs, &candidates, &mut next, &mut unc)
                    .map_err(AgentError::model)?;
                // The learned action is candidate 0: it wins ties.
                let best = (0..n)
                    .min_by(|&i, &j| {
                        let di = dist(&next[i * d..(i + 1) * d], target);
                        let dj = dist(&next[j * d..(j + 1) * d], target);
                        di.total_cmp(&dj)
                    })
                    .unwrap_or(0);
                let m = learned.len();
                Ok(candidates[best * m..(best + 1) * m].to_vec())
            }
        }
    }
}

/// The learned action, then every point of a `grid^m` lattice over
/// `[-1, 1]^m`, flattened.
fn candidates(learned: &[f32], grid: usize) -> Vec<f32> {
    let m = learned.len();
    let mut out: Vec<f32> = learned.iter().map(|a| a.clamp(-1.0, 1.0)).collect();
    let g = grid.max(2);
    let total = g.pow(m as u32);
    for k in 0..total {
        let mut rest = k;
        for _ in 0..m {
            let i = rest % g;
            rest /= g;
            out.push(-1.0 + 2.0 * i as f32 / (g - 1) as f32);
        }
    }
    out
}
