//! The planner on the environments' true models.

use elast_control::TrueModel;
use elast_plan::{LatentModel, Planner, PlannerConfig};
use elast_sim::make_env;
use elast_sim::testcases::generate;

fn model(env: &str) -> TrueModel {
    TrueModel::new(make_env(env, None, 32).unwrap(), 0).unwrap()
}

#[test]
fn r_neigh_is_the_mean_random_step() {
    // Block steps are 0.1 a with a uniform-ish in [-1,1]^2: mean length ~0.076
    // in free space, a little less with wall contact.
    let r = model("block-s").thresholds().r_neigh;
    assert!((0.05..0.09).contains(&r), "r_neigh {r}");
}

#[test]
fn plans_on_the_true_block_s_model_pass_the_density_test_and_replay() {
    let suite = generate("block-s", Some("hard"), None, 3, 99, &|_| {}).unwrap();
    let mut m = model("block-s");
    let cfg = PlannerConfig {
        seed: 3,
        n_iter: 20_000,
        ..PlannerConfig::default()
    };
    let mut planner = Planner::new(cfg).unwrap();
    for case in &suite.cases {
        let (s, g) = (&case.draft.start, &case.draft.goal);
        let r = planner.solve_default(&mut m, s, g).unwrap();
        assert!(
            r.exact,
            "no exact path for case {}: goal distance {}",
            case.id, r.goal_distance
        );
        // Every edge of the path is a one-step move of the simulator.
        for w in r.path.windows(2) {
            let mut out = [0.0f32];
            m.log_density(&w[0], &w[1], &mut out).unwrap();
            assert!(
                out[0] >= m.thresholds().tau_t,
                "edge {:?} -> {:?} fails the density test",
                w[0],
                w[1]
            );
        }
        // The path ends near the goal and crosses both walls: it visits the
        // right gap (x > 0.55) and the left gap (x < -0.55).
        let last = r.path.last().unwrap();
        let env = make_env("block-s", None, 32).unwrap();
        assert!(env.distance(last, g) <= m.thresholds().r_neigh + 1e-6);
        assert!(r.path.iter().any(|z| z[0] > 0.55) && r.path.iter().any(|z| z[0] < -0.55));
    }
}

#[test]
fn asym_true_model_never_plans_up_the_stream() {
    let suite = generate("block-asym", None, None, 3, 5, &|_| {}).unwrap();
    let mut m = model("block-asym");
    let mut planner = Planner::new(PlannerConfig {
        seed: 1,
        n_iter: 20_000,
        ..PlannerConfig::default()
    })
    .unwrap();
    for case in &suite.cases {
        let r = planner
            .solve_default(&mut m, &case.draft.start, &case.draft.goal)
            .unwrap();
        assert!(r.exact);
        for w in r.path.windows(2) {
            let in_stream = w[0][0] < -0.45 && w[0][1].abs() < 0.5;
            assert!(
                !(in_stream && w[1][1] > w[0][1] + 1e-6),
                "up the stream: {:?} -> {:?}",
                w[0],
                w[1]
            );
        }
        // It goes round the right.
        assert!(r.path.iter().any(|z| z[0] > 0.45));
    }
}

#[test]
fn arm_embedding_round_trips_across_the_wrap() {
    let m = model("planar-robot");
    for q in [[3.1f32, 0.5], [-3.1, -2.0], [0.0, 0.0]] {
        let z = m.latent_of(&q);
        assert_eq!(z.len(), 3);
        let back = m.state_of(&z);
        assert!(
            (back[0] - q[0]).abs() < 1e-5 && (back[1] - q[1]).abs() < 1e-6,
            "{q:?} -> {back:?}"
        );
    }
    // Neighbours across the wrap are close in the latent.
    let (a, b) = (m.latent_of(&[3.1, 0.0]), m.latent_of(&[-3.1, 0.0]));
    assert!(elast_plan::dist(&a, &b) < 0.1);
}
