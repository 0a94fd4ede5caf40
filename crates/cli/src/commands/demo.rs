//! `elast demo`: the main job on block-s with the quick preset, collect to
//! report, in a few minutes.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;

use elast_runner::report::inputs::{MONTAGE_FRAMES, dataset_montage, testcase_panels};
use elast_runner::report::write_report;
use elast_runner::{Grid, Method, Results};
use elast_sim::World;
use elast_sim::dataset::Dataset;

use super::reproduce::run_grid;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Test cases per block-s level.
    #[arg(long, default_value_t = 4)]
    cases: usize,
    /// Run the demo on a custom block world (layout TOML) instead of block-s.
    #[arg(long)]
    layout: Option<PathBuf>,
}

/// Episodes of the demo's dataset. The quick preset's 100 leave ELAST's
/// latents too coarse to cross the S (0 of 4 medium cases); 400 solve 12 of
/// the first 20 medium cases with quick training, in under 2 minutes of it.
const DEMO_EPISODES: usize = 400;

pub fn run(a: &Args) -> Result<()> {
    let began = Instant::now();
    let world = World::resolve(None, a.layout.as_deref())?;
    let env = world.name();
    println!(
        "elast demo: {world}, quick training preset on {DEMO_EPISODES} random episodes, output in {}",
        a.out.display()
    );
    let grid = Grid {
        envs: vec![env.into()],
        seeds: vec![a.seed],
        methods: Method::TABLE1.to_vec(),
        quick: true,
        episodes: Some(DEMO_EPISODES),
        contexts: None,
        cases: a.cases,
        precision: None,
        out: Results::new(&a.out),
        shard: (0, 1),
        layout: a.layout.clone(),
    };
    run_grid(&grid)?;
    // Pictures of the inputs: the dataset's frames and the test cases.
    let figs = grid.out.figures();
    let data = Dataset::load(&grid.run(env, a.seed)?.data())?;
    dataset_montage(
        &data,
        MONTAGE_FRAMES,
        &figs.join(format!("{}-dataset-frames.png", world.key())),
    )?;
    for k in 0.. {
        let Some(suite) = grid.suite(env, k)? else {
            break;
        };
        let name = suite.name();
        testcase_panels(
            &suite,
            a.layout.as_deref(),
            16,
            160,
            &figs.join(format!("{name}-testcases.png")),
        )?;
    }
    let report = write_report(&grid.out)?.dir;
    print!("{}", std::fs::read_to_string(report.join("TABLE1.md"))?);
    println!(
        "\ndone in {:.0} s. Open {}/index.html (table, training curves, Isomap with planned trees, episode GIFs).",
        began.elapsed().as_secs_f64(),
        report.display()
    );
    Ok(())
}
