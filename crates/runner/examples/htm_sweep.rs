//! HTM's waypoint and replanning periods on a few test cases (how the
//! defaults were chosen).
//!
//! `cargo run --release -p elast-runner --example htm_sweep -- MODEL SUITE.json N [K:R ...]`
//! (K: steps per waypoint, R: steps between replans; default 1:5 2:10 5:20 2:100).

use std::path::Path;

use elast_control::run_episode;
use elast_learn::htm::HtmModel;
use elast_runner::htm::{HtmAgent, HtmAgentConfig};
use elast_sim::make_env;
use elast_sim::testcases::TestSuite;
use rayon::prelude::*;

type Res<T> = Result<T, Box<dyn std::error::Error + Send + Sync>>;

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(model), Some(suite), Some(n)) = (args.first(), args.get(1), args.get(2)) else {
        return Err("usage: htm_sweep MODEL SUITE.json N [K:R ...]".into());
    };
    let n: usize = n.parse()?;
    let suite = TestSuite::load(Path::new(suite))?;
    let bytes = std::fs::read(model)?;
    let settings: Vec<(usize, usize)> = if args.len() > 3 {
        args[3..]
            .iter()
            .map(|s| -> Res<(usize, usize)> {
                let (k, r) = s.split_once(':').ok_or("settings are K:R")?;
                Ok((k.parse()?, r.parse()?))
            })
            .collect::<Res<_>>()?
    } else {
        vec![(1, 5), (2, 10), (5, 20), (2, 100)]
    };
    tch::set_num_threads(1);
    for (k, r) in settings {
        let t = std::time::Instant::now();
        let results: Vec<(bool, usize, f32)> = suite
            .cases
            .par_iter()
            .take(n)
            .map(|case| -> Res<(bool, usize, f32)> {
                let m = HtmModel::from_bytes(&bytes)?;
                let mut agent = HtmAgent::new(
                    m,
                    HtmAgentConfig {
                        waypoint_every: k,
                        replan_every: r,
                        ..HtmAgentConfig::default()
                    },
                );
                let mut env = make_env(&suite.env, None, 64)?;
                let rec = run_episode(env.as_mut(), &mut agent, case, case.id as u64, None)?;
                Ok((rec.success, rec.steps, rec.final_distance))
            })
            .collect::<Res<_>>()?;
        let ok = results.iter().filter(|r| r.0).count();
        let mean_d = results.iter().map(|r| r.2).sum::<f32>() / results.len().max(1) as f32;
        println!(
            "K {k:>3} R {r:>3}: success {ok}/{} , mean final distance {mean_d:.3} ({:.0} s)",
            results.len(),
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
