//! ELAST on analytic 2-D models whose answers are known.

mod common;

use std::time::Duration;

use common::*;
use elast_plan::toy::{Rect, ToyModel};
use elast_plan::{
    ConfigError, LatentModel, ModelResult, ModelThresholds, PlanError, Planner, PlannerConfig,
    StopReason, Termination, dist,
};

const BOTTOM_LEFT: [f32; 2] = [-0.8, -0.8];
const TOP_RIGHT: [f32; 2] = [0.8, 0.8];
const Y_WALL: f32 = 1.0 / 3.0;

/// Bottom lane to top lane of the S: the tree must find the gap at the right
/// end of the lower wall and the gap at the left end of the upper wall. With
/// the paper's radii the tree fills the lanes densely and needs about 23 000
/// iterations to get there (SPEC's 5000 is per MPC step, which replans from
/// wherever the agent is), so this query gets 40 000.
#[test]
fn s_corridor_path_goes_through_both_gaps() {
    let mut model = ToyModel::s_corridor();
    for seed in 0..3 {
        let r = planner(seed, 40_000)
            .solve_default(&mut model, &BOTTOM_LEFT, &TOP_RIGHT)
            .expect("plans");
        assert!(r.exact, "seed {seed}: goal not reached, {:?}", r.stats);
        assert!(r.goal_distance <= r.thresholds.goal_radius);
        assert_path_in_tree(&r);
        assert_edges_pass_density(&mut model, &r.tree, -1.0);
        let (mut low_crossings, mut high_crossings) = (0, 0);
        for w in r.path.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            assert!(
                !segment_hits(&model.walls, a, b),
                "edge {a:?} -> {b:?} crosses a wall"
            );
            assert!(dist(a, b) <= 0.15 + 1e-6);
            if (a[1] + Y_WALL) * (b[1] + Y_WALL) <= 0.0 {
                low_crossings += 1;
                assert!(
                    a[0] > 0.55 && b[0] > 0.55,
                    "lower wall crossed at {a:?} -> {b:?}"
                );
            }
            if (a[1] - Y_WALL) * (b[1] - Y_WALL) <= 0.0 {
                high_crossings += 1;
                assert!(
                    a[0] < -0.55 && b[0] < -0.55,
                    "upper wall crossed at {a:?} -> {b:?}"
                );
            }
        }
        assert!(low_crossings >= 1 && high_crossings >= 1);
        // Through both gaps the path is far longer than the straight line.
        assert!(r.cost > 4.0, "cost {}", r.cost);
    }
}

/// Adjacent lanes, both ends away from the gap (SPEC's block-s medium):
/// about 11 000 iterations with the paper's radii, so 20 000 here.
#[test]
fn s_corridor_medium() {
    let mut model = ToyModel::s_corridor();
    for seed in 0..4 {
        let r = planner(seed, 20_000)
            .solve_default(&mut model, &BOTTOM_LEFT, &[-0.8, 0.0])
            .expect("plans");
        assert!(r.exact, "seed {seed}: {:?}", r.stats);
        assert!(r.path.iter().any(|z| z[0] > 0.55), "through the right gap");
        assert_edges_pass_density(&mut model, &r.tree, -1.0);
    }
}

/// A goal enclosed by walls cannot be reached: the path is approximate and
/// ends at the node nearest the goal.
#[test]
fn walled_off_goal_gives_approximate_path() {
    let t = 0.05;
    let mut model = ToyModel::s_corridor()
        .with_wall(Rect::new(0.6, 1.0, 0.6 - t, 0.6 + t))
        .with_wall(Rect::new(0.6 - t, 0.6 + t, 0.6, 1.0));
    let goal = [0.85, 0.85];
    for seed in 0..2 {
        let r = planner(seed, 20_000)
            .solve(
                &mut model,
                &[-0.8, 0.8],
                &goal,
                Termination::iterations(20_000),
            )
            .expect("plans");
        assert!(!r.exact && r.approximate());
        assert!(r.goal_distance > r.thresholds.goal_radius);
        assert_path_in_tree(&r);
        assert_edges_pass_density(&mut model, &r.tree, -1.0);
        let nearest = (0..r.tree.len())
            .map(|i| dist(r.tree.latent(i), &goal))
            .fold(f32::INFINITY, f32::min);
        assert_eq!(r.goal_distance, nearest);
        // The tree got to the enclosure's wall, not just anywhere.
        assert!(r.goal_distance < 0.45, "nearest node {}", r.goal_distance);
    }
}

fn in_stream(model: &ToyModel, z: &[f32]) -> bool {
    model.stream_at([z[0], z[1]]).is_some()
}

/// block-asym: the short way from the bottom corridor to the top one is up
/// the left stream, which is impossible; the path must go round the right,
/// and no edge may move up inside the stream.
#[test]
fn asymmetric_stream_is_never_climbed() {
    let mut model = ToyModel::asym_ring();
    for seed in 0..3 {
        let r = planner(seed, 20_000)
            .solve_default(&mut model, &[-0.8, -0.75], &[-0.8, 0.75])
            .expect("plans");
        assert!(r.exact, "seed {seed}: {:?}", r.stats);
        assert_edges_pass_density(&mut model, &r.tree, -1.0);
        for i in 1..r.tree.len() {
            let p = r.tree.latent(r.tree.parents[i].expect("non-root"));
            let c = r.tree.latent(i);
            if in_stream(&model, p) {
                assert!(c[1] <= p[1], "tree edge {p:?} -> {c:?} climbs the stream");
            }
        }
        for w in r.path.windows(2) {
            if in_stream(&model, &w[0]) {
                assert!(
                    w[1][1] <= w[0][1],
                    "path edge {:?} -> {:?} climbs",
                    w[0],
                    w[1]
                );
            }
            assert!(!segment_hits(&model.walls, &w[0], &w[1]));
        }
        assert!(
            r.path.iter().any(|z| z[0] > 0.45),
            "the path must go round the right"
        );
    }
}

/// Same seed, same tree; another seed, another tree.
#[test]
fn same_seed_same_tree() {
    let mut model = ToyModel::s_corridor().with_uncertainty(9.0, 0.9);
    let a = planner(42, 3000)
        .solve_default(&mut model, &BOTTOM_LEFT, &TOP_RIGHT)
        .expect("plans");
    let b = planner(42, 3000)
        .solve_default(&mut model, &BOTTOM_LEFT, &TOP_RIGHT)
        .expect("plans");
    assert_eq!(a.tree, b.tree);
    assert_eq!(a.path, b.path);
    let c = planner(43, 3000)
        .solve_default(&mut model, &BOTTOM_LEFT, &TOP_RIGHT)
        .expect("plans");
    assert_ne!(a.tree, c.tree);
    // Successive queries continue one stream, reproducibly.
    let mut p = planner(7, 500);
    let mut q = planner(7, 500);
    for _ in 0..3 {
        let x = p
            .solve_default(&mut model, &BOTTOM_LEFT, &TOP_RIGHT)
            .expect("plans");
        let y = q
            .solve_default(&mut model, &BOTTOM_LEFT, &TOP_RIGHT)
            .expect("plans");
        assert_eq!(x.tree, y.tree);
    }
    // A planner kept alive and reseeded (as ELAST-MPC keeps one per episode)
    // grows the tree a new planner with that seed grows.
    let mut kept = planner(0, 3000);
    kept.solve_default(&mut model, &TOP_RIGHT, &BOTTOM_LEFT)
        .expect("plans");
    kept.reseed(42);
    let again = kept
        .solve_default(&mut model, &BOTTOM_LEFT, &TOP_RIGHT)
        .expect("plans");
    assert_eq!(again.tree, a.tree);
    assert_eq!(again.path, a.path);
}

/// Rewiring shortens paths: the same queries and seeds with rewiring off
/// cost measurably more on average.
#[test]
fn rewiring_lowers_mean_path_cost() {
    let mut model = ToyModel::open();
    let queries: [([f32; 2], [f32; 2]); 2] =
        [([-0.8, -0.8], [0.8, 0.8]), ([-0.8, 0.6], [0.7, -0.7])];
    let mut totals = [0.0f64; 2];
    let mut count = 0;
    for seed in 0..10 {
        for (s, g) in &queries {
            let mut costs = [0.0; 2];
            for (k, rewire) in [true, false].into_iter().enumerate() {
                let mut p = Planner::new(PlannerConfig {
                    seed,
                    rewire,
                    ..PlannerConfig::default()
                })
                .expect("valid config");
                let r = p.solve_default(&mut model, s, g).expect("plans");
                assert!(r.exact, "seed {seed} rewire {rewire}");
                if rewire {
                    assert!(r.stats.rewirings > 0);
                } else {
                    assert_eq!(r.stats.rewirings, 0);
                }
                assert_costs_consistent(&r.tree);
                costs[k] = r.cost;
            }
            totals[0] += costs[0];
            totals[1] += costs[1];
            count += 1;
        }
    }
    let (with, without) = (totals[0] / count as f64, totals[1] / count as f64);
    eprintln!("mean path cost: rewiring {with:.3}, without {without:.3}");
    assert!(
        with < 0.93 * without,
        "rewiring {with:.3} vs without {without:.3}"
    );
}

/// Choosing the cheapest parent (Fig. 5d) already beats plain EST.
#[test]
fn choosing_parents_lowers_cost_over_plain_est() {
    let mut model = ToyModel::open();
    let mut totals = [0.0; 2];
    for seed in 0..10 {
        for (k, on) in [true, false].into_iter().enumerate() {
            let mut p = Planner::new(PlannerConfig {
                seed,
                rewire: false,
                choose_parent: on,
                ..PlannerConfig::default()
            })
            .expect("valid config");
            let r = p
                .solve_default(&mut model, &BOTTOM_LEFT, &TOP_RIGHT)
                .expect("plans");
            assert!(r.exact);
            if !on {
                assert_eq!(r.stats.parent_changes, 0);
            }
            totals[k] += r.cost;
        }
    }
    assert!(totals[0] < 0.97 * totals[1], "{totals:?}");
}

#[test]
fn counters_add_up() {
    let mut model = ToyModel::s_corridor().with_uncertainty(9.0, 0.9);
    let r = planner(3, 4000)
        .solve_default(&mut model, &BOTTOM_LEFT, &TOP_RIGHT)
        .expect("plans");
    let s = &r.stats;
    assert_eq!(s.iterations, 4000);
    assert_eq!(s.nodes, r.tree.len());
    // By default discards do not count towards n_iter; every sample is
    // admitted, rejected or discarded.
    assert_eq!(
        s.rejected_density + s.rejected_uncertainty + s.rejected_invalid + s.nodes - 1,
        s.iterations
    );
    assert_eq!(s.iterations + s.discarded, s.samples);
    assert!(s.rejected_density > 0 && s.rejected_uncertainty > 0 && s.discarded > 0);
    assert!(s.expand_rows >= s.samples);
    // Counting discards too: n_iter is then every sample.
    let mut p = Planner::new(PlannerConfig {
        seed: 3,
        n_iter: 4000,
        count_discarded: true,
        ..PlannerConfig::default()
    })
    .expect("valid config");
    let c = p
        .solve_default(&mut model, &BOTTOM_LEFT, &TOP_RIGHT)
        .expect("plans");
    assert_eq!(c.stats.samples, 4000);
    assert_eq!(c.stats.iterations, 4000);
    assert!(c.stats.nodes < s.nodes, "{} vs {}", c.stats.nodes, s.nodes);
    assert_eq!(c.stats.expand_rows, 4000);
    assert_eq!(s.stop_reason, StopReason::Iterations);
    assert!(s.elapsed > Duration::ZERO);
}

#[test]
fn time_budget_stops_the_query() {
    let mut model = ToyModel::s_corridor();
    let budget = Duration::from_millis(30);
    let r = planner(0, 1)
        .solve(
            &mut model,
            &BOTTOM_LEFT,
            &TOP_RIGHT,
            Termination::time(budget),
        )
        .expect("plans");
    assert_eq!(r.stats.stop_reason, StopReason::Time);
    assert!(r.stats.elapsed >= budget);
    assert!(r.stats.elapsed < budget + Duration::from_millis(500));
    assert!(r.stats.iterations > 1000);
    // Iterations first when they run out first.
    let r = planner(0, 1)
        .solve(
            &mut model,
            &BOTTOM_LEFT,
            &TOP_RIGHT,
            Termination::iterations_or_time(100, Duration::from_secs(60)),
        )
        .expect("plans");
    assert_eq!(r.stats.stop_reason, StopReason::Iterations);
    assert_eq!(r.stats.iterations, 100);
}

#[test]
fn stop_at_goal_ends_early() {
    let mut model = ToyModel::open();
    let mut p = Planner::new(PlannerConfig {
        stop_at_goal: true,
        ..PlannerConfig::default()
    })
    .expect("valid config");
    let r = p
        .solve_default(&mut model, &[0.0, 0.0], &[0.5, 0.0])
        .expect("plans");
    assert!(r.exact);
    assert_eq!(r.stats.stop_reason, StopReason::Goal);
    assert_eq!(Some(r.stats.iterations), r.stats.first_solution_iteration);
    assert!(r.stats.iterations < 5000);
}

#[test]
fn start_in_goal_region_is_an_exact_one_node_path() {
    let mut model = ToyModel::open();
    let r = planner(0, 50)
        .solve_default(&mut model, &[0.0, 0.0], &[0.05, 0.0])
        .expect("plans");
    assert!(r.exact);
    assert_eq!(r.path_nodes, vec![0]);
    assert_eq!(r.cost, 0.0);
}

#[test]
fn batch_size_one_is_valid_and_differs_only_by_batching() {
    let mut model = ToyModel::s_corridor();
    for batch_size in [1, 3, 64] {
        let mut p = Planner::new(PlannerConfig {
            batch_size,
            n_iter: 2000,
            ..PlannerConfig::default()
        })
        .expect("valid config");
        let r = p
            .solve_default(&mut model, &BOTTOM_LEFT, &TOP_RIGHT)
            .expect("plans");
        assert_eq!(r.stats.iterations, 2000);
        assert!(r.stats.expand_rows >= r.stats.samples);
        assert_is_tree(&r.tree);
        assert_costs_consistent(&r.tree);
        assert_sparse(&r.tree, r.thresholds.model.r_discard);
    }
}

#[test]
fn bad_queries_are_errors() {
    let mut model = ToyModel::open();
    let mut p = planner(0, 10);
    let t = Termination::iterations(10);
    assert!(matches!(
        p.solve(&mut model, &[0.0], &[0.0, 0.0], t),
        Err(PlanError::Dimension {
            what: "start",
            expected: 2,
            got: 1
        })
    ));
    assert!(matches!(
        p.solve(&mut model, &[0.0, 0.0], &[0.0, 0.0, 1.0], t),
        Err(PlanError::Dimension { what: "goal", .. })
    ));
    assert!(matches!(
        p.solve(&mut model, &[f32::NAN, 0.0], &[0.0, 0.0], t),
        Err(PlanError::NonFinite("start"))
    ));
    assert!(matches!(
        p.solve(&mut model, &[0.0, 0.0], &[0.0, 0.0], Termination::default()),
        Err(PlanError::NoTermination)
    ));
    let mut bad = Planner::new(PlannerConfig {
        r_neigh: Some(0.0),
        ..PlannerConfig::default()
    });
    assert!(matches!(bad, Err(ConfigError::ZeroNeighbourRadius(_))));
    // A model whose own thresholds are unusable is caught at query time.
    let mut m = ToyModel::open();
    m.thresholds.r_neigh = -1.0;
    bad = Planner::new(PlannerConfig::default());
    let err = bad
        .expect("valid config")
        .solve(&mut m, &[0.0, 0.0], &[0.5, 0.5], t)
        .expect_err("bad thresholds");
    assert!(matches!(
        err,
        PlanError::Config(ConfigError::NegativeRadius {
            name: "r_neigh",
            ..
        })
    ));
}

/// A model that fails (a simulator refusing a state) fails the query.
struct Failing;

impl LatentModel for Failing {
    fn latent_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn thresholds(&self) -> ModelThresholds {
        ModelThresholds::new(-1.0, 0.5, 0.1)
    }
    fn expand(&mut self, _: &[f32], _: &[f32], _: &mut [f32], _: &mut [f32]) -> ModelResult {
        Err("simulator refused the state".into())
    }
    fn log_density(&mut self, _: &[f32], _: &[f32], _: &mut [f32]) -> ModelResult {
        Ok(())
    }
}

#[test]
fn model_errors_propagate() {
    let err = planner(0, 10)
        .solve_default(&mut Failing, &[0.0, 0.0], &[1.0, 1.0])
        .expect_err("model fails");
    assert!(matches!(err, PlanError::Model(_)));
    assert!(err.to_string().contains("simulator refused"));
}

/// A model that predicts NaN now and then: those candidates are rejected,
/// never admitted.
struct Flaky(ToyModel, usize);

impl LatentModel for Flaky {
    fn latent_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        2
    }
    fn thresholds(&self) -> ModelThresholds {
        self.0.thresholds
    }
    fn expand(&mut self, z: &[f32], a: &[f32], next: &mut [f32], u: &mut [f32]) -> ModelResult {
        self.0.expand(z, a, next, u)?;
        for v in next.iter_mut() {
            self.1 += 1;
            if self.1.is_multiple_of(7) {
                *v = f32::NAN;
            }
        }
        Ok(())
    }
    fn log_density(&mut self, z: &[f32], zn: &[f32], out: &mut [f32]) -> ModelResult {
        self.0.log_density(z, zn, out)
    }
}

#[test]
fn non_finite_predictions_are_rejected() {
    let mut model = Flaky(ToyModel::open(), 0);
    let r = planner(0, 2000)
        .solve_default(&mut model, &[0.0, 0.0], &[0.9, 0.9])
        .expect("plans");
    assert!(r.stats.rejected_invalid > 0);
    assert!(r.tree.latents.iter().all(|v| v.is_finite()));
}

#[test]
fn config_serde_round_trip_and_defaults() {
    let c = PlannerConfig::default();
    assert_eq!(
        (c.n_iter, c.p_uniform, c.p_bias, c.p_goal),
        (5000, 0.2, 0.78, 0.02)
    );
    assert!(c.rewire && c.choose_parent && c.goal_radius.is_none());
    let json = serde_json::to_string(&c).expect("serialises");
    let back: PlannerConfig = serde_json::from_str(&json).expect("parses");
    assert_eq!(back, c);
    let partial: PlannerConfig =
        toml::from_str("n_iter = 2500\nrewire = false\nr_neigh = 0.3\n").expect("parses");
    assert_eq!(partial.n_iter, 2500);
    assert!(!partial.rewire);
    assert_eq!(partial.r_neigh, Some(0.3));
    assert_eq!(partial.p_bias, 0.78);
    assert!(
        toml::from_str::<PlannerConfig>("n_itre = 10\n").is_err(),
        "typos are errors"
    );
}

#[test]
fn config_validation() {
    let ok = PlannerConfig::default();
    assert_eq!(ok.validate(), Ok(()));
    let with = |f: &dyn Fn(&mut PlannerConfig)| {
        let mut c = PlannerConfig::default();
        f(&mut c);
        c.validate()
    };
    assert_eq!(with(&|c| c.n_iter = 0), Err(ConfigError::ZeroIterations));
    assert_eq!(with(&|c| c.batch_size = 0), Err(ConfigError::ZeroBatch));
    assert!(matches!(
        with(&|c| c.p_uniform = 1.2),
        Err(ConfigError::Probability {
            name: "p_uniform",
            ..
        })
    ));
    assert!(matches!(
        with(&|c| c.p_goal = -0.1),
        Err(ConfigError::Probability { name: "p_goal", .. })
    ));
    assert!(matches!(
        with(&|c| c.p_bias = f64::NAN),
        Err(ConfigError::Probability { name: "p_bias", .. })
    ));
    assert!(matches!(
        with(&|c| c.p_bias = 0.5),
        Err(ConfigError::MixtureSum { .. })
    ));
    assert!(matches!(
        with(&|c| c.r_discard = Some(-0.1)),
        Err(ConfigError::NegativeRadius {
            name: "r_discard",
            ..
        })
    ));
    assert!(matches!(
        with(&|c| c.goal_radius = Some(f32::INFINITY)),
        Err(ConfigError::NegativeRadius {
            name: "goal_radius",
            ..
        })
    ));
    assert_eq!(
        with(&|c| c.tau_t = Some(f32::NAN)),
        Err(ConfigError::NanThreshold("tau_t"))
    );
    let msg = with(&|c| c.p_bias = 0.5).expect_err("invalid").to_string();
    assert!(msg.contains("must be 1"), "{msg}");
    // Overrides replace the model's values.
    let c = PlannerConfig {
        r_neigh: Some(0.2),
        tau_e: Some(3.0),
        ..PlannerConfig::default()
    };
    let e = c
        .effective(ModelThresholds::new(-1.0, 0.5, 0.1))
        .expect("valid");
    assert_eq!(e.model.r_neigh, 0.2);
    assert_eq!(e.model.tau_e, 3.0);
    assert_eq!(e.model.tau_t, -1.0);
    assert_eq!(e.goal_radius, 0.2, "goal radius defaults to r_neigh");
    // r_discard_factor scales the effective r_neigh; an absolute r_discard wins.
    let model = ModelThresholds::new(-1.0, 0.5, 0.1);
    assert_eq!(model.r_discard, 0.025, "the model's own is 0.25 r_neigh");
    let c = PlannerConfig {
        r_neigh: Some(0.2),
        r_discard_factor: Some(0.75),
        ..PlannerConfig::default()
    };
    let e = c.effective(model).expect("valid");
    assert!(
        (e.model.r_discard - 0.15).abs() < 1e-6,
        "{}",
        e.model.r_discard
    );
    let c = PlannerConfig {
        r_discard: Some(0.01),
        ..c
    };
    assert_eq!(c.effective(model).expect("valid").model.r_discard, 0.01);
    assert!(matches!(
        with(&|c| c.r_discard_factor = Some(-1.0)),
        Err(ConfigError::NegativeRadius { .. })
    ));
    // goal_radius_factor scales the effective r_neigh too; an absolute
    // goal_radius wins, and an unset factor stays out of the serialised
    // config (records written before it existed still match).
    let c = PlannerConfig {
        r_neigh: Some(0.2),
        goal_radius_factor: Some(0.6),
        ..PlannerConfig::default()
    };
    let e = c.effective(model).expect("valid");
    assert!((e.goal_radius - 0.12).abs() < 1e-6, "{}", e.goal_radius);
    let c = PlannerConfig {
        goal_radius: Some(0.05),
        ..c
    };
    assert_eq!(c.effective(model).expect("valid").goal_radius, 0.05);
    assert!(matches!(
        with(&|c| c.goal_radius_factor = Some(-1.0)),
        Err(ConfigError::NegativeRadius { .. })
    ));
    let plain = serde_json::to_value(PlannerConfig::default()).expect("serialises");
    assert!(plain.get("goal_radius_factor").is_none(), "{plain}");
    assert!(plain.get("goal_radius").is_some(), "{plain}");
}
