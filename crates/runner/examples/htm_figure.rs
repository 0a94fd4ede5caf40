//! The picture of HTM's graph and path for one test case.
//!
//! `cargo run --release -p elast-runner --example htm_figure -- MODEL SUITE.json OUT.png [CASE] [SEED]`

use std::path::Path;

use elast_learn::htm::HtmModel;
use elast_runner::htm::htm_case_figure;
use elast_sim::testcases::TestSuite;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(model), Some(suite), Some(out)) = (args.first(), args.get(1), args.get(2)) else {
        return Err("usage: htm_figure MODEL SUITE.json OUT.png [CASE] [SEED]".into());
    };
    let case: usize = args.get(3).map_or(Ok(0), |s| s.parse())?;
    let seed: u64 = args.get(4).map_or(Ok(0), |s| s.parse())?;
    let suite = TestSuite::load(Path::new(suite))?;
    let case = suite
        .cases
        .get(case)
        .ok_or_else(|| format!("the suite has {} cases", suite.cases.len()))?;
    let fig = htm_case_figure(
        HtmModel::load(model)?,
        &suite.env,
        case,
        seed,
        448,
        Path::new(out),
    )?;
    println!(
        "{}: case {}, {} path nodes {:?}, {} of the samples show no agent, first planning {:.2} s",
        fig.path.display(),
        case.id,
        fig.nodes.len(),
        fig.nodes,
        fig.faint_samples,
        fig.planning_seconds
    );
    Ok(())
}
