//! The CPC-BC baseline's goal-conditioned policy `pi_bc(z, z_goal, c)`: an
//! MLP on ELAST's latents, stored in the ELAST checkpoint under the tensor
//! prefix `bc_policy` and run through the planner's MLP kernel (the
//! [`LearnedModel`](crate::LearnedModel) holds it and exposes it as
//! `act_goal`).
//!
//! Checkpoints written before this policy existed have no `bc_policy.*`
//! tensors: they load without it, and `act_goal` on them is an error that
//! says so.

use std::collections::HashMap;

use elast_plan::mlp::Mlp;
use tch::Tensor;
use tch::nn::VarStore;

use crate::common::inference::KernelRows;
use crate::common::nets::{MlpNet, OutAct, mlp_widths};
use crate::error::{LearnError, Result};

/// Tensor prefix (and training stage name) of the goal-conditioned policy.
pub const GOAL_POLICY_PREFIX: &str = "bc_policy";

/// Widths of a goal policy: latent, context, action, hidden layers.
#[derive(Clone, Copy, Debug)]
pub(crate) struct GoalDims {
    pub latent: usize,
    pub context: usize,
    pub action: usize,
    pub mlp_layers: usize,
    pub mlp_width: usize,
}

/// The goal policy in libtorch (for inspection and export) and in the kernel.
#[derive(Debug)]
pub(crate) struct GoalPolicy {
    net: MlpNet,
    kernel: Mlp,
    dims: GoalDims,
    rows: KernelRows,
}

impl GoalPolicy {
    /// A trained policy (`[z, z_goal, c] -> a`, tanh out), checked against
    /// `dims`; its normalisation is folded in.
    pub(crate) fn new(mut net: MlpNet, dims: GoalDims) -> Result<Self> {
        let din = 2 * dims.latent + dims.context;
        if net.members() != 1
            || net.input_dim() != din
            || net.output_dim() != dims.action
            || net.out_act() != OutAct::Tanh
        {
            return Err(LearnError::Input(format!(
                "a goal policy for this model maps {din} inputs to {} tanh actions; got {} -> {} \
                 ({} members, {:?})",
                dims.action,
                net.input_dim(),
                net.output_dim(),
                net.members(),
                net.out_act()
            )));
        }
        net.fold();
        let kernel = net.to_kernel(0)?;
        Ok(GoalPolicy {
            net,
            kernel,
            dims,
            rows: KernelRows::new(),
        })
    }

    /// In the kernel.
    pub(crate) fn kernel(&self) -> &Mlp {
        &self.kernel
    }

    /// In libtorch (normalisation folded in).
    pub(crate) fn torch(&self) -> &MlpNet {
        &self.net
    }

    /// Actions for rows of `z` and goals `z_goal` (each `n x latent`) under
    /// the context `c`, into `actions` (`n x action`).
    pub(crate) fn act(
        &mut self,
        z: &[f32],
        z_goal: &[f32],
        c: &[f32],
        actions: &mut [f32],
    ) -> Result<()> {
        if z.iter().chain(z_goal).any(|v| !v.is_finite()) {
            return Err(LearnError::Input(
                "act_goal: latent contains NaN or inf".into(),
            ));
        }
        let (d, a) = (self.dims.latent, self.dims.action);
        self.rows
            .run(&self.kernel, "act_goal", (z, d), (z_goal, d), c, actions, a)
    }

    /// Checkpoint tensors.
    pub(crate) fn tensors(&self) -> Vec<(String, Tensor)> {
        self.net.named_tensors(GOAL_POLICY_PREFIX)
    }

    /// Its `{prefix}.activations` metadata entry.
    pub(crate) fn activations(&self) -> (String, String) {
        let n = self.net.named_tensors("x").len() / 2;
        let mut v = vec!["leaky_relu:0.01".to_string(); n - 1];
        v.push("tanh".into());
        (format!("{GOAL_POLICY_PREFIX}.activations"), v.join(","))
    }

    /// Reads the goal policy from checkpoint tensors if they hold one
    /// (`bc_policy.*` present); a partial or misshapen one is an error.
    pub(crate) fn load(tensors: &HashMap<String, Tensor>, dims: GoalDims) -> Result<Option<Self>> {
        let prefix = format!("{GOAL_POLICY_PREFIX}.");
        if !tensors.keys().any(|k| k.starts_with(&prefix)) {
            return Ok(None);
        }
        let widths = mlp_widths(
            2 * dims.latent + dims.context,
            dims.mlp_layers,
            dims.mlp_width,
            dims.action,
        );
        let vs = VarStore::new(tch::Device::Cpu);
        let mut net = MlpNet::new(&(vs.root() / GOAL_POLICY_PREFIX), 1, &widths, OutAct::Tanh);
        net.load(GOAL_POLICY_PREFIX, tensors)?;
        GoalPolicy::new(net, dims).map(Some)
    }
}
