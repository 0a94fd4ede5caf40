//! The CPC-BC baseline's goal-conditioned policy `pi_bc(z, z_goal, c)` as
//! part of a [`LearnedModel`]: stored in the same checkpoint under the
//! tensor prefix `bc_policy`, run through the planner's MLP kernel.
//!
//! Checkpoints written before this policy existed have no `bc_policy.*`
//! tensors: they load as before, and [`LearnedModel::act_goal`] on them is
//! an error that says so.

use std::collections::HashMap;

use elast_plan::mlp::Mlp;
use tch::Tensor;
use tch::nn::VarStore;

use super::LearnedModel;
use crate::error::{LearnError, Result};
use crate::nets::{MlpNet, OutAct};

/// Tensor prefix (and training stage name) of the goal-conditioned policy.
pub const GOAL_POLICY_PREFIX: &str = "bc_policy";

/// The goal policy in libtorch (for inspection and export) and in the kernel.
#[derive(Debug)]
pub(crate) struct GoalPolicy {
    net: MlpNet,
    kernel: Mlp,
}

impl LearnedModel {
    /// Whether the checkpoint holds the CPC-BC goal policy.
    pub fn has_goal_policy(&self) -> bool {
        self.goal_policy.is_some()
    }

    /// The CPC-BC goal policy in the kernel (`[z, z_goal, c] -> a`, tanh),
    /// if the checkpoint has one.
    pub fn goal_policy_net(&self) -> Option<&Mlp> {
        self.goal_policy.as_ref().map(|g| &g.kernel)
    }

    /// The same policy in libtorch (normalisation folded in).
    pub fn goal_policy_torch(&self) -> Option<&MlpNet> {
        self.goal_policy.as_ref().map(|g| &g.net)
    }

    /// Installs a trained goal policy (`[z, z_goal, c] -> a`, tanh out).
    pub(crate) fn set_goal_policy(&mut self, mut net: MlpNet) -> Result<()> {
        let m = &self.meta;
        let din = 2 * m.latent_dim + m.context_dim;
        if net.members() != 1
            || net.input_dim() != din
            || net.output_dim() != m.action_dim
            || net.out_act() != OutAct::Tanh
        {
            return Err(LearnError::Input(format!(
                "a goal policy for this model maps {din} inputs to {} tanh actions; got {} -> {} \
                 ({} members, {:?})",
                m.action_dim,
                net.input_dim(),
                net.output_dim(),
                net.members(),
                net.out_act()
            )));
        }
        net.fold();
        let kernel = net.to_kernel(0)?;
        self.goal_policy = Some(GoalPolicy { net, kernel });
        Ok(())
    }

    /// The CPC-BC policy's actions for rows of `z` and goals `z_goal` (each
    /// `n x latent_dim`) under the context in force, into `actions`
    /// (`n x action_dim`).
    pub fn act_goal(&mut self, z: &[f32], z_goal: &[f32], actions: &mut [f32]) -> Result<()> {
        let (d, a) = (self.meta.latent_dim, self.meta.action_dim);
        let Some(goal) = self.goal_policy.as_ref() else {
            return Err(LearnError::Input(format!(
                "this {} model has no goal-conditioned (CPC-BC) policy: it was trained before \
                 the `{GOAL_POLICY_PREFIX}` stage existed; retrain it, or add the policy with \
                 elast_learn::train::add_goal_policy",
                self.meta.env
            )));
        };
        let n = z.len() / d;
        if z.len() != n * d || z_goal.len() != n * d || actions.len() != n * a {
            return Err(LearnError::Input(format!(
                "act_goal: {n} rows need {} goal values and {} actions, got {} and {}",
                n * d,
                n * a,
                z_goal.len(),
                actions.len()
            )));
        }
        if z.iter().chain(z_goal).any(|v| !v.is_finite()) {
            return Err(LearnError::Input(
                "act_goal: latent contains NaN or inf".into(),
            ));
        }
        self.input.clear();
        for i in 0..n {
            self.input.extend_from_slice(&z[i * d..(i + 1) * d]);
            self.input.extend_from_slice(&z_goal[i * d..(i + 1) * d]);
            self.input.extend_from_slice(&self.context);
        }
        goal.kernel
            .forward(&self.input, actions, &mut self.scratch)?;
        Ok(())
    }

    /// Checkpoint tensors of the goal policy (none without one).
    pub(super) fn goal_policy_tensors(&self) -> Vec<(String, Tensor)> {
        self.goal_policy
            .as_ref()
            .map(|g| g.net.named_tensors(GOAL_POLICY_PREFIX))
            .unwrap_or_default()
    }

    /// Its `{prefix}.activations` metadata entry (none without one).
    pub(super) fn goal_policy_activations(&self) -> Vec<(String, String)> {
        self.goal_policy
            .as_ref()
            .map(|g| {
                let n = g.net.named_tensors("x").len() / 2;
                let mut v = vec!["leaky_relu:0.01".to_string(); n - 1];
                v.push("tanh".into());
                vec![(format!("{GOAL_POLICY_PREFIX}.activations"), v.join(","))]
            })
            .unwrap_or_default()
    }

    /// Reads the goal policy from checkpoint tensors if they hold one
    /// (`bc_policy.0.weight` present); a partial or misshapen one is an error.
    pub(super) fn load_goal_policy(&mut self, tensors: &HashMap<String, Tensor>) -> Result<()> {
        let prefix = format!("{GOAL_POLICY_PREFIX}.");
        if !tensors.keys().any(|k| k.starts_with(&prefix)) {
            return Ok(());
        }
        let m = &self.meta;
        let cfg = &m.config;
        let mut dims = vec![2 * m.latent_dim + m.context_dim];
        dims.extend(std::iter::repeat_n(cfg.mlp_width, cfg.mlp_layers));
        dims.push(m.action_dim);
        let vs = VarStore::new(tch::Device::Cpu);
        let mut net = MlpNet::new(&(vs.root() / GOAL_POLICY_PREFIX), 1, &dims, OutAct::Tanh);
        net.load(GOAL_POLICY_PREFIX, tensors)?;
        self.set_goal_policy(net)
    }
}
