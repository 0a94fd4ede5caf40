//! Tree invariants under random configurations, models and queries.

mod common;

use common::*;
use elast_plan::toy::ToyModel;
use elast_plan::{
    LatentModel, MlpLatentModel, ModelThresholds, PlanResult, Planner, PlannerConfig, Termination,
    dist,
};
use proptest::prelude::*;

fn toy(kind: u8) -> ToyModel {
    match kind % 3 {
        0 => ToyModel::s_corridor().with_uncertainty(9.0, 0.85),
        1 => ToyModel::asym_ring().with_uncertainty(5.0, 0.9),
        _ => ToyModel::open(),
    }
}

fn config(
    seed: u64,
    batch_size: usize,
    rewire: bool,
    choose_parent: bool,
    r_discard: f32,
) -> PlannerConfig {
    PlannerConfig {
        seed,
        batch_size,
        rewire,
        choose_parent,
        r_discard: Some(r_discard),
        ..PlannerConfig::default()
    }
}

/// Every structural invariant of a returned tree.
fn check_tree<M: LatentModel>(model: &mut M, r: &PlanResult, iterations: usize) {
    let t = r.thresholds.model;
    assert_is_tree(&r.tree);
    assert_costs_consistent(&r.tree);
    assert_edges_pass_density(model, &r.tree, t.tau_t);
    assert!(
        r.tree
            .edge_log_density
            .iter()
            .skip(1)
            .all(|&p| p >= t.tau_t)
    );
    assert!(r.tree.uncertainty.iter().all(|&u| u <= t.tau_e));
    assert_sparse(&r.tree, t.r_discard);
    assert_path_in_tree(r);
    // n_iter counted iterations, unless a saturated tree hit the sample cap.
    assert!(
        r.stats.iterations == iterations
            || r.stats.samples >= iterations * elast_plan::MAX_SAMPLES_PER_ITER,
        "{:?}",
        r.stats
    );
    assert_eq!(r.stats.nodes, r.tree.len());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn toy_trees_keep_their_invariants(
        seed in any::<u64>(),
        kind in 0u8..3,
        n_iter in 1usize..1500,
        batch_size in 1usize..40,
        rewire in any::<bool>(),
        choose_parent in any::<bool>(),
        // Larger discard radii thin the tree; 0 allows nodes at any distance.
        r_discard in prop_oneof![Just(0.0f32), 0.005f32..0.06],
        start in (-0.95f32..0.95, -0.95f32..0.95),
        goal in (-0.95f32..0.95, -0.95f32..0.95),
    ) {
        let mut model = toy(kind);
        let start = [start.0, start.1];
        prop_assume!(free_point(&model, start));
        let mut p = Planner::new(config(seed, batch_size, rewire, choose_parent, r_discard))
            .expect("valid config");
        let r = p
            .solve(&mut model, &start, &[goal.0, goal.1], Termination::iterations(n_iter))
            .expect("plans");
        check_tree(&mut model, &r, n_iter);
        // The uncertainty the planner recorded is the model's at that node.
        for i in 1..r.tree.len() {
            let z = r.tree.latent(i);
            prop_assert!(model.uncertainty_at([z[0], z[1]]) <= r.thresholds.model.tau_e);
        }
        // Neighbour counts are up to date: each sampled node counts the nodes
        // within r_neigh that it reaches.
        let th = r.thresholds.model;
        for i in (0..r.tree.len()).step_by((r.tree.len() / 40).max(1)) {
            let zi = r.tree.latent(i);
            let reach = (0..r.tree.len())
                .filter(|&j| j != i && dist(zi, r.tree.latent(j)) <= th.r_neigh)
                .filter(|&j| {
                    let mut p = [0.0];
                    model.log_density(zi, r.tree.latent(j), &mut p).expect("model works");
                    p[0] >= th.tau_t
                })
                .count();
            prop_assert_eq!(r.tree.reachable_neighbours[i] as usize, reach, "node {}", i);
        }
        // The returned end is the cheapest node in the goal region, if any.
        let gr = r.thresholds.goal_radius;
        let in_goal: Vec<usize> = (0..r.tree.len())
            .filter(|&i| dist(r.tree.latent(i), &[goal.0, goal.1]) <= gr)
            .collect();
        prop_assert_eq!(r.exact, !in_goal.is_empty());
        if r.exact {
            let cheapest = in_goal.iter().map(|&i| r.tree.costs[i]).fold(f64::INFINITY, f64::min);
            prop_assert_eq!(r.cost, cheapest);
        }
    }
}

/// A random 8-D network model: the general path (no axis-aligned structure,
/// real densities and uncertainties).
fn mlp_model(seed: u64) -> MlpLatentModel {
    let mut m = MlpLatentModel::random(
        8,
        2,
        3,
        2,
        32,
        2.0,
        ModelThresholds::new(0.0, 1.0, 1.0),
        seed,
    )
    .expect("valid sizes");
    // Thresholds from the model's own outputs, so that both tests bite.
    let n = 512;
    let z: Vec<f32> = (0..n * 8)
        .map(|i| ((i * 7919 % 1000) as f32 / 500.0) - 1.0)
        .collect();
    let a: Vec<f32> = (0..n * 2)
        .map(|i| ((i * 104_729 % 1000) as f32 / 500.0) - 1.0)
        .collect();
    let mut next = vec![0.0; n * 8];
    let mut unc = vec![0.0; n];
    m.expand(&z, &a, &mut next, &mut unc).expect("sizes match");
    let t = elast_plan::calibrate_thresholds(&mut m, &z, &a, &next, 20.0, 80.0).expect("finite");
    m.set_thresholds(t);
    m
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]

    #[test]
    fn mlp_trees_keep_their_invariants(
        seed in any::<u64>(),
        model_seed in 0u64..4,
        n_iter in 1usize..600,
        batch_size in 1usize..24,
        rewire in any::<bool>(),
    ) {
        let mut model = mlp_model(model_seed);
        let r_discard = model.thresholds().r_discard;
        let mut p = Planner::new(config(seed, batch_size, rewire, true, r_discard)).expect("valid config");
        let start = vec![0.0; 8];
        let goal = vec![0.5; 8];
        let r = p.solve(&mut model, &start, &goal, Termination::iterations(n_iter)).expect("plans");
        check_tree(&mut model, &r, n_iter);
    }
}
