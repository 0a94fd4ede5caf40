//! Re-rooting a previous query's tree at a new start (real-time
//! replanning, [`super::Planner::solve_reusing`]).

use std::collections::VecDeque;
use std::time::Instant;

use super::{NO_PARENT, Search, at_least};
use crate::model::{LatentModel, dist, dist2};
use crate::result::{PlanError, Tree};

/// Refuses a "tree" that is not one: mismatched lengths, another latent
/// width, parents out of range, non-finite latents. (Cycles need no check:
/// the graft walks down from the roots and never reaches them.)
pub(super) fn check_tree(t: &Tree, dim: usize) -> Result<(), PlanError> {
    let n = t.parents.len();
    if t.dim != dim {
        return Err(PlanError::BadTree(format!(
            "latent dimension {}, the model's is {dim}",
            t.dim
        )));
    }
    let lens = [
        ("latents / dim", t.latents.len() / dim.max(1)),
        ("costs", t.costs.len()),
        ("edge_log_density", t.edge_log_density.len()),
        ("uncertainty", t.uncertainty.len()),
        ("reachable_neighbours", t.reachable_neighbours.len()),
    ];
    if !t.latents.len().is_multiple_of(dim.max(1)) {
        return Err(PlanError::BadTree(format!(
            "{} latent values are not a whole number of rows of {dim}",
            t.latents.len()
        )));
    }
    for (what, len) in lens {
        if len != n {
            return Err(PlanError::BadTree(format!(
                "{what} has {len} entries for {n} nodes"
            )));
        }
    }
    if let Some(v) = t.parents.iter().position(|p| p.is_some_and(|p| p >= n)) {
        return Err(PlanError::BadTree(format!(
            "node {v}'s parent is out of range ({n} nodes)"
        )));
    }
    if t.latents.iter().any(|x| !x.is_finite()) {
        return Err(PlanError::BadTree("a latent is not finite".into()));
    }
    if t.uncertainty.iter().any(|x| !x.is_finite()) {
        return Err(PlanError::BadTree("an uncertainty is not finite".into()));
    }
    Ok(())
}

impl<M: LatentModel + ?Sized> Search<'_, M> {
    /// Adds to the new root (node 0) the subtrees of `old` hanging from the
    /// old nodes the root reaches in one step (within `r_neigh`, density
    /// test passed), parents before children, with their edges, weights and
    /// counts; costs come from the new root. An anchor whose old parent is
    /// kept too hangs from whichever of the two is cheaper.
    pub(super) fn graft(&mut self, old: &Tree, t0: Instant) -> Result<(), PlanError> {
        let dim = self.dim;
        let n = old.len();
        if n == 0 || n >= super::MAX_NODES {
            return Ok(());
        }
        let root = self.latents[..dim].to_vec();
        let r2 = self.r_neigh * self.r_neigh;
        let near: Vec<usize> = (0..n)
            .filter(|&i| dist2(old.latent(i), &root) <= r2)
            .collect();
        if near.is_empty() {
            return Ok(());
        }
        self.pfrom.clear();
        self.pto.clear();
        for &i in &near {
            self.pfrom.extend_from_slice(&root);
            self.pto.extend_from_slice(old.latent(i));
        }
        self.ppsi.clear();
        self.ppsi.resize(near.len(), 0.0);
        self.model
            .log_density(&self.pfrom, &self.pto, &mut self.ppsi)
            .map_err(PlanError::Model)?;
        self.stats.density_rows += near.len();
        // psi(root -> i) of the anchors; NaN elsewhere.
        let mut root_psi = vec![f32::NAN; n];
        for (j, &i) in near.iter().enumerate() {
            if at_least(self.ppsi[j], self.tau_t) {
                root_psi[i] = self.ppsi[j];
            }
        }
        let mut children = vec![Vec::new(); n];
        for (v, p) in old.parents.iter().enumerate() {
            if let Some(p) = *p {
                children[p].push(v);
            }
        }
        // Kept: every descendant of an anchor.
        let mut kept = vec![false; n];
        let mut stack: Vec<usize> = (0..n).filter(|&i| !root_psi[i].is_nan()).collect();
        while let Some(v) = stack.pop() {
            if !kept[v] {
                kept[v] = true;
                stack.extend(children[v].iter().copied());
            }
        }
        // Breadth first from the old roots: a parent is always added before
        // its children.
        let mut new_id = vec![NO_PARENT; n];
        let mut queue: VecDeque<usize> = (0..n).filter(|&v| old.parents[v].is_none()).collect();
        let mut anchors_below_kept = Vec::new();
        while let Some(v) = queue.pop_front() {
            queue.extend(children[v].iter().copied());
            if !kept[v] {
                continue;
            }
            let z = old.latent(v);
            let (parent, len, psi) = match old.parents[v].filter(|&p| kept[p]) {
                Some(p) => {
                    if !root_psi[v].is_nan() {
                        anchors_below_kept.push(v);
                    }
                    (new_id[p], dist(old.latent(p), z), old.edge_log_density[v])
                }
                None => (0, dist(&root, z), root_psi[v]),
            };
            let cost = self.cost[parent as usize] + f64::from(len);
            let id = self.len();
            self.push_node(z, parent, cost, len, psi, old.uncertainty[v]);
            self.count[id] = old.reachable_neighbours[v];
            self.weights
                .set(id, 1.0 / (1.0 + f64::from(self.count[id])));
            new_id[v] = id as u32;
            self.stats.reused_nodes += 1;
        }
        for v in anchors_below_kept {
            let id = new_id[v] as usize;
            let d = dist(&root, old.latent(v));
            if f64::from(d) < self.cost[id] - 1e-9 * (1.0 + self.cost[id]) {
                let p = self.parent[id] as usize;
                if let Some(pos) = self.children[p].iter().position(|&c| c as usize == id) {
                    self.children[p].swap_remove(pos);
                }
                self.parent[id] = 0;
                self.children[0].push(id as u32);
                self.edge_len[id] = d;
                self.edge_psi[id] = root_psi[v];
                self.cost[id] = f64::from(d);
                self.propagate(id);
            }
        }
        let g2 = self.goal_radius * self.goal_radius;
        if (0..self.len()).any(|i| dist2(self.z(i), &self.goal) <= g2) {
            self.goal_reached = true;
            self.stats.first_solution_iteration = Some(0);
            self.stats.first_solution_time = Some(t0.elapsed());
        }
        Ok(())
    }
}
