//! Is the block world's motion the same whichever way its walls face?
//! Block-s against block-s turned by 90 degrees (x and y swapped): mean
//! along-wall step of the dataset's random-action process, and how often
//! ELAST on the true model finds a path from one corner to the other.
//! `cargo run --release -p elast-control --example turned_corridor -- 40`
//! (planner seeds).

use elast_control::TrueModel;
use elast_plan::{Planner, PlannerConfig, Termination};
use elast_sim::block::BlockEnv;
use elast_sim::dataset::{derived_rng, random_actions};
use elast_sim::layout::BlockLayout;
use elast_sim::{Env, EnvKind};

fn swap(p: [f32; 2]) -> [f32; 2] {
    [p[1], p[0]]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seeds: u64 = match std::env::args().nth(1) {
        Some(s) => s.parse()?,
        None => 40,
    };
    let layout = BlockLayout::builtin(EnvKind::BlockS.name()).ok_or("no block-s layout")?;
    let mut turned_layout = layout.clone();
    for w in &mut turned_layout.walls {
        (w.min, w.max) = (swap(w.min), swap(w.max));
    }
    for (name, l, start, goal) in [
        ("block-s", &layout, [-0.8, -0.8], [0.8, 0.8]),
        (
            "turned",
            &turned_layout,
            swap([-0.8, -0.8]),
            swap([0.8, 0.8]),
        ),
    ] {
        // The along-wall axis is x on block-s, y once turned.
        let axis = if name == "turned" { 1 } else { 0 };
        let mut env = BlockEnv::new(l.clone(), 32)?;
        let mut rng = derived_rng(0, 1, 0);
        let (mut along, mut n) = (0.0f64, 0usize);
        for _ in 0..1000 {
            env.reset(&mut rng);
            for a in random_actions(&mut rng, 2, 24) {
                let a = if axis == 1 { vec![a[1], a[0]] } else { a };
                let before = env.state()[axis];
                env.step(&a)?;
                along += (env.state()[axis] - before).abs() as f64;
                n += 1;
            }
        }
        let mut model = TrueModel::new(Box::new(BlockEnv::new(l.clone(), 32)?), 0)?;
        let (z0, zg) = (model.latent_of(&start), model.latent_of(&goal));
        let mut solved = 0;
        for seed in 0..seeds {
            let cfg = PlannerConfig {
                n_iter: 5000,
                seed,
                // The runner's r_discard (0.75 r_neigh, README).
                r_discard_factor: Some(0.75),
                ..PlannerConfig::default()
            };
            let mut planner = Planner::new(cfg.clone())?;
            let r = planner.solve(&mut model, &z0, &zg, Termination::from_config(&cfg))?;
            solved += r.exact as usize;
        }
        println!(
            "{name}: mean along-wall step {:.4} over {n} steps; r_neigh {:.4}; exact paths {solved}/{seeds}",
            along / n as f64,
            model_r_neigh(&model)
        );
    }
    Ok(())
}

fn model_r_neigh(m: &TrueModel) -> f32 {
    use elast_plan::LatentModel;
    m.thresholds().r_neigh
}
