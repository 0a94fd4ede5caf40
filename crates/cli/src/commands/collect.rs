//! `elast collect`: a random-interaction dataset and a montage of its frames.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};

use elast_runner::data::{SizeRequest, collect_to};
use elast_runner::report::inputs::{MONTAGE_FRAMES, dataset_montage};
use elast_sim::DEFAULT_RESOLUTION;
use elast_sim::dataset::CollectSpec;

use crate::common::{EnvArgs, bar};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    env: EnvArgs,
    /// Small dataset for tests and demos instead of the paper's size.
    #[arg(long)]
    quick: bool,
    /// Override the number of episodes (per context for context envs).
    #[arg(long)]
    episodes: Option<usize>,
    /// Override the number of contexts (context envs only; the full preset
    /// has the paper's 100, but 200 on planar-robot).
    #[arg(long)]
    contexts: Option<usize>,
    /// Override the frames per episode.
    #[arg(long)]
    episode_len: Option<usize>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Image side in pixels.
    #[arg(long, default_value_t = DEFAULT_RESOLUTION)]
    resolution: usize,
    /// Output file (default data/<env>-seed<seed>.npz); the montage goes beside it.
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(a: &Args) -> Result<()> {
    let world = a.env.world()?;
    let size = SizeRequest {
        quick: a.quick,
        episodes: a.episodes,
        contexts: a.contexts,
        episode_len: a.episode_len,
    }
    .resolve(&world)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| elast_sim::dataset::default_path(&world.key(), a.seed));
    // The montage goes beside the dataset as .png: any other name could be
    // the montage's (or another tool's) and be written over.
    if out.extension().is_none_or(|e| e != "npz") {
        bail!(
            "--out {}: a dataset file must end in .npz (its montage is written beside it as .png)",
            out.display()
        );
    }
    let pb = bar(size.episodes(), "episodes");
    let began = Instant::now();
    let spec = CollectSpec {
        world: &world,
        resolution: a.resolution,
        size,
        seed: a.seed,
    };
    let data = collect_to(&spec, &out, &|done| pb.set_position(done as u64))
        .with_context(|| format!("collecting into {}", out.display()))?;
    pb.finish_and_clear();
    let montage = out.with_extension("png");
    dataset_montage(&data, MONTAGE_FRAMES, &montage)?;
    println!(
        "collected {} frames ({} episodes) of {world} in {:.2} s: {}\nmontage: {}",
        data.len(),
        size.episodes(),
        began.elapsed().as_secs_f64(),
        out.display(),
        montage.display()
    );
    Ok(())
}
