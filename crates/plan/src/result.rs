//! What a query returns: the plan, the tree it was found in, counters, and
//! the errors that stop a query before it starts.

use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, EffectiveThresholds};
use crate::model::ModelError;

/// Why a query could not be planned.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The configuration or the effective thresholds are invalid.
    #[error("invalid planner configuration: {0}")]
    Config(#[from] ConfigError),
    /// A vector had the wrong length.
    #[error("{what} has {got} values, the model's latent dimension is {expected}")]
    Dimension {
        /// Which vector.
        what: &'static str,
        /// The model's dimension.
        expected: usize,
        /// Its length.
        got: usize,
    },
    /// A start or goal with NaN or infinite values.
    #[error("{0} contains a non-finite value")]
    NonFinite(&'static str),
    /// Neither an iteration count nor a time budget was given.
    #[error("termination needs an iteration count, a time budget or both")]
    NoTermination,
    /// The model failed.
    #[error("latent model failed: {0}")]
    Model(#[source] ModelError),
    /// A model with latent dimension 0.
    #[error("the model's latent dimension is 0")]
    ZeroLatentDim,
    /// A previous tree handed to `solve_reusing` that is not a tree.
    #[error("previous tree: {0}")]
    BadTree(String),
}

/// Why a query stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum StopReason {
    /// The iteration count was used up.
    Iterations,
    /// The time budget ran out.
    Time,
    /// A node reached the goal region and `stop_at_goal` was set.
    Goal,
}

/// With `count_discarded` off, the most samples a query draws per counted
/// iteration (a tree that fills its space discards almost everything).
pub const MAX_SAMPLES_PER_ITER: usize = 10;

/// Counters of one query.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanStats {
    /// Iterations counted towards `n_iter`: candidates sampled, rejected
    /// ones included, discarded ones only with `count_discarded`.
    pub iterations: usize,
    /// Every candidate sampled, discarded ones included.
    #[serde(default)]
    pub samples: usize,
    /// Nodes in the tree, the root included.
    pub nodes: usize,
    /// Candidates rejected by the density test `psi(z_expand, z_new) < tau_t`.
    pub rejected_density: usize,
    /// Candidates rejected by the uncertainty test `uncertainty > tau_e`.
    pub rejected_uncertainty: usize,
    /// Candidates whose prediction was NaN or infinite.
    pub rejected_invalid: usize,
    /// Candidates discarded for lying within `r_discard` of a node.
    pub discarded: usize,
    /// New nodes whose cheapest reachable parent was not the expanded node.
    pub parent_changes: usize,
    /// Existing nodes re-parented through a new node.
    pub rewirings: usize,
    /// Rows sent to `LatentModel::expand`.
    pub expand_rows: usize,
    /// Rows sent to `LatentModel::log_density`.
    pub density_rows: usize,
    /// Iterations when a node first reached the goal region.
    pub first_solution_iteration: Option<usize>,
    /// Time when a node first reached the goal region.
    pub first_solution_time: Option<Duration>,
    /// Nodes kept from the previous tree by [`crate::Planner::solve_reusing`]
    /// (0 for a new tree).
    #[serde(default)]
    pub reused_nodes: usize,
    /// Why the query stopped.
    pub stop_reason: StopReason,
    /// Wall-clock time of the query.
    pub elapsed: Duration,
}

/// The search tree, for pictures and analysis. Node 0 is the root (`z_start`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tree {
    /// Latent dimension.
    pub dim: usize,
    /// `len() x dim` latents, row-major.
    pub latents: Vec<f32>,
    /// Parent of each node; `None` for the root.
    pub parents: Vec<Option<usize>>,
    /// Cost-to-come: sum of Euclidean edge lengths from the root.
    pub costs: Vec<f64>,
    /// `log_density(parent, node)` of each node's current edge (root: 0).
    pub edge_log_density: Vec<f32>,
    /// Uncertainty of the expansion that created each node (root: 0).
    pub uncertainty: Vec<f32>,
    /// Reachable neighbours counted for the biased sampling weight.
    pub reachable_neighbours: Vec<u32>,
}

impl Tree {
    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.parents.len()
    }

    /// Whether the tree is empty (never true for a planner's tree).
    pub fn is_empty(&self) -> bool {
        self.parents.is_empty()
    }

    /// Latent of node `i`.
    pub fn latent(&self, i: usize) -> &[f32] {
        &self.latents[i * self.dim..][..self.dim]
    }

    /// Node indices from the root to `i`.
    pub fn path_to(&self, i: usize) -> Vec<usize> {
        let mut path = vec![i];
        let mut v = i;
        while let Some(p) = self.parents[v] {
            path.push(p);
            v = p;
            if path.len() > self.len() {
                break;
            }
        }
        path.reverse();
        path
    }
}

/// The answer to one query.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanResult {
    /// Latent path from `z_start` to its last node.
    pub path: Vec<Vec<f32>>,
    /// Tree indices of the path's nodes.
    pub path_nodes: Vec<usize>,
    /// Whether the path ends within the goal radius. When `false` the path
    /// is approximate: it ends at the node nearest the goal.
    pub exact: bool,
    /// Cost (Euclidean latent length) of the path.
    pub cost: f64,
    /// Distance from the path's last node to the goal.
    pub goal_distance: f32,
    /// The whole tree.
    pub tree: Tree,
    /// Counters.
    pub stats: PlanStats,
    /// Thresholds and radii the query ran with.
    pub thresholds: EffectiveThresholds,
}

impl PlanResult {
    /// Whether the path is approximate (no node reached the goal region).
    pub fn approximate(&self) -> bool {
        !self.exact
    }
}
