//! `elast oracle`: the true-state oracle in closed loop on test cases (the
//! runner's oracle method, as Table 1 evaluates it).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;

use elast_runner::io::write_json;
use elast_runner::{CellSpec, Method, evaluate};

use super::testcases::load_or_build;
use crate::common::{SuiteArgs, bar, default_testcases};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    suites: SuiteArgs,
    /// Folder of test-case files; missing suites are generated into it first.
    #[arg(long, default_value_os_t = default_testcases())]
    cases: PathBuf,
    /// Number of test cases when they must be generated.
    #[arg(long, default_value_t = 100)]
    n: usize,
    /// Write the evaluated cells (every episode) as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

pub fn run(a: &Args) -> Result<()> {
    let mut cells = Vec::new();
    println!(
        "{:<22} {:>7} {:>8} {:>10} {:>10} {:>9}",
        "suite", "cases", "success", "steps", "witness", "plan s"
    );
    let named = a.suites.env.world()?;
    for id in a.suites.suites()? {
        // `--all` runs every built-in env's suites.
        let world = if id.env == named.name() {
            named.clone()
        } else {
            elast_sim::World::builtin(&id.env)?
        };
        let suite = load_or_build(&id, a.suites.env.layout(), &a.cases, a.n)?;
        let began = Instant::now();
        let pb = bar(suite.cases.len(), "oracle");
        let spec = CellSpec {
            suite: &suite,
            method: Method::Oracle,
            model: None,
            seed: 0,
            world: &world,
        };
        let cell = evaluate(&spec, &|k| pb.set_position(k as u64))?;
        pb.finish_and_clear();
        let eps = &cell.episodes;
        let ok: Vec<_> = eps.iter().filter(|e| e.success).collect();
        let per_episode = |f: &dyn Fn(&elast_control::EpisodeRecord) -> f64| {
            eps.iter().map(f).sum::<f64>() / eps.len().max(1) as f64
        };
        println!(
            "{:<22} {:>7} {:>8.2} {:>10.1} {:>10.1} {:>9.3}   ({:.1} s)",
            id.name(),
            eps.len(),
            cell.success_rate(),
            ok.iter().map(|e| e.steps as f64).sum::<f64>() / ok.len().max(1) as f64,
            suite.mean_witness_steps(),
            per_episode(&|e| e.planning_seconds.iter().sum()),
            began.elapsed().as_secs_f64()
        );
        cells.push(cell);
    }
    if let Some(path) = &a.json {
        write_json(path, &cells)?;
        println!("per-episode results: {}", path.display());
    }
    Ok(())
}
