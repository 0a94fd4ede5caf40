//! # elast-plan: Expansive Latent Space Trees
//!
//! The planning core of ELAST (SPEC §4; paper "Tree Growth and Rewiring",
//! A.2-A.3.2), a CEM baseline (SPEC §6), and a small MLP inference kernel.
//! The crate knows nothing of any neural-network framework: it plans over the
//! [`LatentModel`] trait, so the same code plans on the learned latent models
//! ([`MlpLatentModel`]) and on an environment's true model.
//!
//! ## Example
//!
//! ```
//! use elast_plan::toy::ToyModel;
//! use elast_plan::{Planner, PlannerConfig, Termination};
//!
//! // The analytic S corridor of block-s; a learned model plans the same way.
//! let mut model = ToyModel::s_corridor();
//! let mut planner = Planner::new(PlannerConfig { seed: 1, ..PlannerConfig::default() })?;
//! let result = planner.solve(&mut model, &[-0.8, -0.8], &[0.8, -0.8], Termination::iterations(5000))?;
//! assert!(result.exact);
//! println!("{} nodes, path of {} steps, cost {:.2}", result.tree.len(), result.path.len(), result.cost);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## The algorithm
//!
//! Every query grows a new tree from `z_start`. One iteration:
//!
//! 1. pick `z_expand`: uniformly with probability `p_uniform` (0.2); with
//!    probability `p_bias` (0.78) with weight `1 / (1 + #reachable
//!    neighbours)`; otherwise (`p_goal`, 0.02) the node nearest `z_goal`;
//! 2. draw an action (uniform in `[-1, 1]^dA` by default) and predict
//!    `z_new` (ensemble mean) with its uncertainty;
//! 3. reject `z_new` if `psi(z_expand, z_new) < tau_t` (density), if the
//!    uncertainty exceeds `tau_e`, and discard it if it lies within
//!    `r_discard` of a node;
//! 4. among `z_expand` and the neighbours within `r_neigh` that reach `z_new`
//!    (`psi(neighbour, z_new) >= tau_t`), make the one with the lowest
//!    cost-to-come the parent (edge cost: Euclidean latent length);
//! 5. rewire: every neighbour that `z_new` reaches (`psi(z_new, neighbour) >=
//!    tau_t`) and that gets cheaper through `z_new` takes `z_new` as its
//!    parent, and the saving propagates to its subtree. `z_new`'s ancestors
//!    are never re-parented under it, so the tree stays a tree even with
//!    zero-length edges.
//!
//! `n_iter` counts every sample, rejected ones included. The query stops on
//! an iteration count or a time budget, whichever comes first
//! ([`Termination`]), and returns the cheapest path to a node within the goal
//! radius (default `r_neigh`) of `z_goal`, or, if there is none, the path to
//! the node nearest the goal marked approximate, along with the whole tree
//! and counters ([`PlanResult`]).
//!
//! "Reachable neighbours" of a node are the nodes within `r_neigh` that it
//! reaches by the density test (the direction the tree grows in); the counts
//! are kept up to date for both ends of every pair the planner scores, and
//! the weights live in a Fenwick tree, so a weighted draw is `O(log n)`.
//!
//! ## Batching
//!
//! Networks are only fast on many rows at once, so the planner works in
//! batches of `batch_size` (16) candidates: it draws all their `z_expand`
//! nodes and actions from the tree as it stands, expands them in one
//! `expand` call and density-checks them in one `log_density` call, and then
//! admits them one by one; each admission re-checks the discard radius and
//! searches neighbours against every node admitted so far, the batch's
//! earlier ones included, and scores both directions of all its neighbour
//! pairs in one more `log_density` call. The one difference from the paper's
//! strictly sequential loop is that a node admitted within a batch cannot be
//! chosen for expansion until the next batch: with thousands of nodes and
//! batches of 16 the sampling distribution is practically the same, and
//! `batch_size = 1` is exactly the sequential loop. Results are deterministic
//! for a seed and a batch size.
//!
//! Neighbour queries use a uniform hash grid of cell `r_neigh` over (at most)
//! three principal directions of the tree's nodes, re-fitted as the tree
//! doubles, with exact full-dimensional distance checks: at most 27 cells
//! per query whatever the tree's size, and exact for any data.
//!
//! ## Choices where the paper is silent
//!
//! - The density test of an expansion scores `psi(z_expand, z_new)`, the
//!   direction of the transition (the paper's text writes the arguments the
//!   other way round; SPEC §4 and the transition semantics fix this order).
//! - Discarded samples count towards `n_iter`, like density and uncertainty
//!   rejections (SPEC §4: "counting rejected samples").
//! - A node's reachable neighbours are the nodes within `r_neigh` that it
//!   reaches (see above).
//! - The uncertainty is the population variance (divide by `k`).
//! - Ties between candidate parents go to the expanded node, then to the
//!   earlier neighbour; rewiring needs a strict improvement (by a relative
//!   `1e-9`), so rounding noise never flips edges.
//! - The query uses every iteration by default (`stop_at_goal = false`), so
//!   rewiring keeps shortening the path after the goal is first reached.
//!
//! ## Other parts
//!
//! - [`cem`]: CEM over action sequences, batched rollouts.
//! - [`mlp`]: batched dense-MLP inference (AVX-512 / AVX2+FMA / portable),
//!   weights in safetensors in PyTorch `nn.Linear` layout.
//! - [`MlpLatentModel`]: the learned model, an ensemble of forward MLPs and a
//!   density MLP, with thresholds.
//! - [`toy`]: analytic 2-D models (S corridor, one-way stream) for tests.

pub mod cem;
mod config;
mod fenwick;
mod grid;
pub mod mlp;
mod mlp_model;
mod model;
mod params;
mod planner;
mod result;
pub mod toy;

/// What the exported macros name; not part of the API.
#[doc(hidden)]
pub mod __private {
    pub use rand_chacha::ChaCha8Rng;
}

pub use cem::{Cem, CemConfig, CemConfigError, CemCost, CemExecute, CemResult};
pub use config::{ConfigError, EffectiveThresholds, PlannerConfig, Termination};
pub use mlp_model::{
    ForwardOutput, MlpLatentModel, MlpModelError, calibrate_thresholds, percentile,
};
pub use model::{LatentModel, ModelError, ModelResult, ModelThresholds, dist, dist2};
pub use planner::Planner;
pub use result::{MAX_SAMPLES_PER_ITER, PlanError, PlanResult, PlanStats, StopReason, Tree};
