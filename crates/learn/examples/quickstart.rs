//! The library in a few lines: collect a small dataset of one env in
//! memory, train every ELAST network on it with the quick preset, write the
//! checkpoint and its training report, and print the validation numbers.
//! (`elast train` is the command that does this for real runs.)
//!
//! `cargo run --release -p elast-learn --example quickstart -- [env] [out_dir]`

use elast_learn::{Progress, TrainConfig};
use elast_sim::dataset::{CollectSize, CollectSpec, collect};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    elast_learn::tune_malloc();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let env = args.first().map_or("block-s", String::as_str);
    let context = matches!(env, "block-param" | "planar-robot");
    let ds = collect(
        &CollectSpec {
            world: &elast_sim::World::builtin(env).unwrap(),
            resolution: 64,
            size: CollectSize::quick(context),
            seed: 1,
        },
        &|_| {},
    )?;
    let out = std::path::PathBuf::from(args.get(1).map_or("/tmp/elast-quickstart", String::as_str));
    let trained = elast_learn::train_to_dir(
        &ds,
        &TrainConfig::quick().for_env(env),
        &out,
        Progress::Lines,
    )?;
    let r = &trained.report;
    println!("{}", serde_json::to_string_pretty(&r.final_metrics)?);
    println!(
        "{} frames, {:.1} s, written to {}",
        r.data.frames,
        r.total_seconds,
        out.display()
    );
    Ok(())
}
