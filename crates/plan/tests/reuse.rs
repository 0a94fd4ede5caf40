//! Real-time replanning: a previous tree re-rooted at a new start
//! (`Planner::solve_reusing`), on analytic models whose answers are known.

mod common;

use common::*;
use elast_plan::toy::ToyModel;
use elast_plan::{PlanError, PlanResult, Planner, PlannerConfig, StopReason, Termination, Tree};

const BOTTOM_LEFT: [f32; 2] = [-0.8, -0.8];
/// Block-s medium: the next lane up, through the gap at the right.
const MIDDLE_LEFT: [f32; 2] = [-0.8, 0.0];

fn exact_plan(model: &mut ToyModel, seed: u64) -> PlanResult {
    let r = planner(seed, 20_000)
        .solve_default(model, &BOTTOM_LEFT, &MIDDLE_LEFT)
        .expect("plans");
    assert!(r.exact, "seed {seed}: the first query reaches the goal");
    r
}

/// The re-rooted tree is a tree rooted at the new start, with costs from
/// it and every edge passing the density test.
fn assert_valid(model: &mut ToyModel, r: &PlanResult, start: &[f32]) {
    assert_eq!(r.tree.latent(0), start, "node 0 is the new start");
    assert_is_tree(&r.tree);
    assert_costs_consistent(&r.tree);
    assert_edges_pass_density(model, &r.tree, -1.0);
    assert_path_in_tree(r);
}

/// After a step along an exact plan, the re-rooted tree still reaches the
/// goal with 100 iterations, through the gap, for less than the old plan's
/// cost; a new tree of 100 iterations does not get there.
#[test]
fn a_step_along_an_exact_plan_keeps_the_rest_of_it() {
    let mut model = ToyModel::s_corridor();
    for seed in 0..3 {
        let first = exact_plan(&mut model, seed);
        let start = first.path[1].clone();
        let mut p = planner(seed + 10, 100);
        let t = Termination::iterations(100);
        let r = p
            .solve_reusing(&mut model, &first.tree, &start, &MIDDLE_LEFT, t)
            .expect("plans");
        assert_valid(&mut model, &r, &start);
        assert!(r.exact, "seed {seed}: {:?}", r.stats);
        assert!(r.stats.reused_nodes > 0);
        assert!(r.path.iter().any(|z| z[0] > 0.55), "through the right gap");
        assert!(
            r.cost < first.cost,
            "seed {seed}: {} not below the first plan's {}",
            r.cost,
            first.cost
        );
        let fresh = p.solve(&mut model, &start, &MIDDLE_LEFT, t).expect("plans");
        assert!(!fresh.exact, "seed {seed}: 100 iterations suffice alone");
    }
}

/// Nodes the new root cannot reach through kept subtrees are dropped: far
/// along the plan, the old root and its other branches are gone.
#[test]
fn the_tree_behind_the_agent_is_dropped() {
    let mut model = ToyModel::s_corridor();
    let first = exact_plan(&mut model, 3);
    let k = first.path.len() / 2;
    let start = first.path[k].clone();
    let r = planner(4, 50)
        .solve_reusing(
            &mut model,
            &first.tree,
            &start,
            &MIDDLE_LEFT,
            Termination::iterations(50),
        )
        .expect("plans");
    assert_valid(&mut model, &r, &start);
    assert!(r.exact);
    assert!(r.stats.reused_nodes > 0);
    assert!(
        r.stats.reused_nodes < first.tree.len(),
        "kept {} of {}",
        r.stats.reused_nodes,
        first.tree.len()
    );
    assert!(
        (0..r.tree.len()).all(|i| r.tree.latent(i) != BOTTOM_LEFT),
        "the old root was kept"
    );
}

/// With `stop_at_goal`, a re-rooted tree that already reaches the goal
/// region returns at once, and reaching it counts as iteration 0.
#[test]
fn a_kept_solution_stops_a_stop_at_goal_query_at_once() {
    let mut model = ToyModel::s_corridor();
    let first = exact_plan(&mut model, 5);
    let mut p = Planner::new(PlannerConfig {
        stop_at_goal: true,
        ..PlannerConfig::default()
    })
    .expect("valid");
    let start = first.path[1].clone();
    let r = p
        .solve_reusing(
            &mut model,
            &first.tree,
            &start,
            &MIDDLE_LEFT,
            Termination::iterations(1000),
        )
        .expect("plans");
    assert!(r.exact);
    assert_eq!(r.stats.stop_reason, StopReason::Goal);
    assert_eq!(r.stats.iterations, 0);
    assert_eq!(r.stats.first_solution_iteration, Some(0));
}

/// A start the old tree does not come near keeps nothing: the query is a
/// new tree from it.
#[test]
fn a_start_far_from_the_old_tree_grows_a_new_one() {
    let mut model = ToyModel::s_corridor();
    let first = planner(6, 300)
        .solve_default(&mut model, &BOTTOM_LEFT, &MIDDLE_LEFT)
        .expect("plans");
    let start = [0.8, 0.8];
    let r = planner(7, 300)
        .solve_reusing(
            &mut model,
            &first.tree,
            &start,
            &MIDDLE_LEFT,
            Termination::iterations(300),
        )
        .expect("plans");
    assert_valid(&mut model, &r, &start);
    assert_eq!(r.stats.reused_nodes, 0);
}

/// What is not a tree of this model is refused with an error that names the
/// problem, never a panic.
#[test]
fn a_bad_previous_tree_is_an_error() {
    let mut model = ToyModel::s_corridor();
    let first = planner(8, 200)
        .solve_default(&mut model, &BOTTOM_LEFT, &MIDDLE_LEFT)
        .expect("plans");
    let mut wide = first.tree.clone();
    wide.dim = 3;
    let mut parent_out = first.tree.clone();
    parent_out.parents[1] = Some(first.tree.len() + 5);
    let mut short = first.tree.clone();
    short.costs.pop();
    let mut nan = first.tree.clone();
    nan.latents[3] = f32::NAN;
    let mut nan_unc = first.tree.clone();
    nan_unc.uncertainty[1] = f32::NAN;
    let mut cyclic = first.tree.clone();
    // Nodes 1 and 2 point at each other: no root reaches them, and the
    // graft must not loop.
    cyclic.parents[1] = Some(2);
    cyclic.parents[2] = Some(1);
    for (tree, want) in [
        (&wide, "latent dimension"),
        (&parent_out, "out of range"),
        (&short, "costs"),
        (&nan, "latent is not finite"),
        (&nan_unc, "uncertainty is not finite"),
    ] {
        let e = planner(9, 10)
            .solve_reusing(
                &mut model,
                tree,
                &BOTTOM_LEFT,
                &MIDDLE_LEFT,
                Termination::iterations(10),
            )
            .expect_err("refused");
        assert!(matches!(e, PlanError::BadTree(_)), "{e}");
        assert!(e.to_string().contains(want), "{e}");
    }
    let r = planner(9, 10)
        .solve_reusing(
            &mut model,
            &cyclic,
            &BOTTOM_LEFT,
            &MIDDLE_LEFT,
            Termination::iterations(10),
        )
        .expect("a cycle is left out, not followed");
    assert_valid(&mut model, &r, &BOTTOM_LEFT);
    let empty = Tree {
        dim: 2,
        latents: vec![],
        parents: vec![],
        costs: vec![],
        edge_log_density: vec![],
        uncertainty: vec![],
        reachable_neighbours: vec![],
    };
    let r = planner(9, 10)
        .solve_reusing(
            &mut model,
            &empty,
            &BOTTOM_LEFT,
            &MIDDLE_LEFT,
            Termination::iterations(10),
        )
        .expect("an empty tree keeps nothing");
    assert_eq!(r.stats.reused_nodes, 0);
}
