//! Which forward model CPC-CEM's shortfall lies in: the same CEM (paper
//! A.4.1, Table 5's settings) in the same learned latent and episodes, once
//! with the encoder's forward model `h_f` (CPC-CEM, as the grid runs it) and
//! once with the ELAST ensemble's mean prediction. If the ensemble's CEM
//! solves many more cases, CPC-CEM's gap is `h_f`'s rollouts; if not, it is
//! the latent's Euclidean cost (or CEM itself, which `true_elast ... cem`
//! measures on the true model).
//!
//! `cargo run --release -p elast-runner --example cem_models -- ENV MODEL
//! SUITE [N] [RUN_SEED] [OUT_PREFIX]` (`RUN_SEED`: the grid's seed, whose
//! episode seeds `episode_seed(RUN_SEED, case)` the cell used; with
//! `OUT_PREFIX`, each model's episodes go to `OUT_PREFIX-{h_f,ensemble}.json`
//! in the cells' `episodes` layout).

use std::error::Error;
use std::path::PathBuf;

use rayon::prelude::*;

use elast_control::Agent;
use elast_control::agents::CemAgent;
use elast_control::episode::run_episode;
use elast_plan::CemConfig;
use elast_runner::evaluate::episode_seed;
use elast_runner::method::cpc_cem::ForwardModel;
use elast_runner::method::elast;
use elast_sim::testcases::TestSuite;
use elast_sim::{DEFAULT_RESOLUTION, make_env};

type Result<T> = std::result::Result<T, Box<dyn Error + Send + Sync>>;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        eprintln!("usage: cem_models ENV MODEL SUITE [N] [RUN_SEED] [OUT_PREFIX]");
        std::process::exit(2);
    }
    let env_name = args[1].clone();
    let bytes = std::fs::read(&args[2]).map_err(|e| format!("MODEL {}: {e}", args[2]))?;
    let suite =
        TestSuite::load(&PathBuf::from(&args[3])).map_err(|e| format!("SUITE {}: {e}", args[3]))?;
    let n: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(100);
    let run_seed: u64 = args.get(5).and_then(|s| s.parse().ok()).unwrap_or(0);
    let out = args.get(6);
    let cases = &suite.cases[..n.min(suite.cases.len())];
    // One libtorch thread per episode: episodes are the parallelism.
    tch::set_num_threads(1);
    for which in ["h_f", "ensemble"] {
        let episodes = cases
            .par_iter()
            .map(|case| -> Result<_> {
                let mut world = make_env(&env_name, None, DEFAULT_RESOLUTION)?;
                let m = elast::shared(&bytes)?;
                let mut agent: Box<dyn Agent> = if which == "h_f" {
                    Box::new(CemAgent::new(
                        m.clone(),
                        ForwardModel(m),
                        CemConfig::default(),
                    ))
                } else {
                    Box::new(CemAgent::new(m.clone(), m, CemConfig::default()))
                };
                let seed = episode_seed(run_seed, case.id);
                Ok(run_episode(
                    world.as_mut(),
                    agent.as_mut(),
                    case,
                    seed,
                    None,
                )?)
            })
            .collect::<Result<Vec<_>>>()?;
        let solved: Vec<_> = episodes.iter().filter(|e| e.success).collect();
        let steps = match solved.len() {
            0 => "-".to_string(),
            n => format!(
                "{:.1}",
                solved.iter().map(|e| e.steps as f64).sum::<f64>() / n as f64
            ),
        };
        println!(
            "{which}: {} of {} solved, {steps} steps (successes)",
            solved.len(),
            episodes.len()
        );
        if let Some(prefix) = out {
            let path = format!("{prefix}-{which}.json");
            let json = serde_json::json!({ "episodes": episodes });
            std::fs::write(&path, json.to_string()).map_err(|e| format!("{path}: {e}"))?;
        }
    }
    Ok(())
}
