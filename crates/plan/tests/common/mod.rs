//! Checks shared by the planner tests.

#![allow(dead_code)]

use elast_plan::toy::{Rect, ToyModel};
use elast_plan::{LatentModel, PlanResult, Planner, PlannerConfig, Tree, dist};

/// A planner with the paper's defaults, `seed` and `n_iter`.
pub fn planner(seed: u64, n_iter: usize) -> Planner {
    Planner::new(PlannerConfig {
        seed,
        n_iter,
        ..PlannerConfig::default()
    })
    .expect("valid config")
}

/// Tree structure: one root (node 0), every node reaches it, no cycles.
pub fn assert_is_tree(tree: &Tree) {
    let n = tree.len();
    assert!(n >= 1);
    assert_eq!(tree.parents[0], None, "node 0 is the root");
    for (i, p) in tree.parents.iter().enumerate().skip(1) {
        let p = p.unwrap_or_else(|| panic!("node {i} has no parent: two roots"));
        assert!(p < n, "node {i}: parent {p} out of range");
    }
    // Walking up from any node reaches the root in fewer than n steps.
    let mut depth = vec![usize::MAX; n];
    depth[0] = 0;
    for i in 0..n {
        let mut chain = vec![];
        let mut v = i;
        while depth[v] == usize::MAX {
            chain.push(v);
            v = tree.parents[v].expect("non-root nodes have parents");
            assert!(chain.len() <= n, "cycle through node {i}");
        }
        let mut d = depth[v];
        for &u in chain.iter().rev() {
            d += 1;
            depth[u] = d;
        }
    }
}

/// Every node's cost is its parent's plus the edge length.
pub fn assert_costs_consistent(tree: &Tree) {
    assert_eq!(tree.costs[0], 0.0);
    for i in 1..tree.len() {
        let p = tree.parents[i].expect("non-root");
        let want = tree.costs[p] + f64::from(dist(tree.latent(p), tree.latent(i)));
        assert!(
            (tree.costs[i] - want).abs() <= 1e-4,
            "node {i}: cost {} but parent cost + edge = {want}",
            tree.costs[i]
        );
    }
}

/// Every edge passes the density test, re-scored by the model itself.
pub fn assert_edges_pass_density<M: LatentModel>(model: &mut M, tree: &Tree, tau_t: f32) {
    let d = tree.dim;
    let mut from = vec![];
    let mut to = vec![];
    for i in 1..tree.len() {
        let p = tree.parents[i].expect("non-root");
        from.extend_from_slice(tree.latent(p));
        to.extend_from_slice(tree.latent(i));
    }
    let mut psi = vec![0.0; from.len() / d];
    model
        .log_density(&from, &to, &mut psi)
        .expect("model works");
    for (k, &v) in psi.iter().enumerate() {
        assert!(
            v >= tau_t,
            "edge into node {} has log density {v} < {tau_t}",
            k + 1
        );
    }
}

/// No two nodes closer than `r`.
pub fn assert_sparse(tree: &Tree, r: f32) {
    for i in 0..tree.len() {
        for j in 0..i {
            let d = dist(tree.latent(i), tree.latent(j));
            assert!(d >= r, "nodes {i} and {j} are {d} apart, r_discard = {r}");
        }
    }
}

/// Every consecutive pair of the path is a tree edge.
pub fn assert_path_in_tree(r: &PlanResult) {
    assert_eq!(r.path.len(), r.path_nodes.len());
    assert_eq!(r.path_nodes[0], 0);
    for w in r.path_nodes.windows(2) {
        assert_eq!(r.tree.parents[w[1]], Some(w[0]));
    }
    for (z, &i) in r.path.iter().zip(&r.path_nodes) {
        assert_eq!(z.as_slice(), r.tree.latent(i));
    }
    let last = *r.path_nodes.last().expect("non-empty path");
    assert!((r.cost - r.tree.costs[last]).abs() < 1e-9);
}

/// Whether the segment passes through a wall, checked independently of the
/// model by sampling points along it.
pub fn segment_hits(walls: &[Rect], a: &[f32], b: &[f32]) -> bool {
    (0..=200).any(|k| {
        let t = k as f32 / 200.0;
        let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
        walls.iter().any(|w| w.contains(p))
    })
}

/// Free starting points of the S corridor and ring models.
pub fn free_point(model: &ToyModel, p: [f32; 2]) -> bool {
    !model.walls.iter().any(|w| {
        let grown = Rect::new(w.x0 - 0.01, w.x1 + 0.01, w.y0 - 0.01, w.y1 + 0.01);
        grown.contains(p)
    })
}
