//! Plans along block-s's middle lane on a trained checkpoint and prints how
//! close the tree gets: `cargo run --release -p elast-learn --example plan_probe -- MODEL`.

use elast_learn::LearnedModel;
use elast_sim::make_env;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).ok_or("usage: plan_probe MODEL")?;
    let mut model = LearnedModel::load_for(&path, "block-s", 64)?;
    let mut env = make_env("block-s", None, 64)?;
    let mut frames = vec![0u8; 3 * 64 * 64 * 3];
    for (s, f) in [[-0.7f32, 0.0], [-0.3, 0.0], [0.7, 0.0]]
        .iter()
        .zip(frames.chunks_exact_mut(64 * 64 * 3))
    {
        env.set_state(s)?;
        env.render(f)?;
    }
    let z = model.encode(&frames)?;
    let d = model.meta().latent_dim;
    for (name, goal) in [("near", &z[d..2 * d]), ("far", &z[2 * d..])] {
        for n_iter in [3000, 5000] {
            let mut planner = elast_plan::Planner::new(elast_plan::PlannerConfig {
                n_iter,
                ..Default::default()
            })?;
            let r = planner.solve_default(&mut model, &z[..d], goal)?;
            println!(
                "{name} n_iter {n_iter}: exact {} goal distance {:.2} of {:.2} (r_neigh {:.2}), {} nodes, {:?}",
                r.exact,
                r.goal_distance,
                elast_plan::dist(&z[..d], goal),
                model.meta().thresholds.r_neigh,
                r.tree.len(),
                r.stats.elapsed
            );
        }
    }
    Ok(())
}
