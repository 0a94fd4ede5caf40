//! Collects a small dataset of one env in memory and trains every model on
//! it with the quick preset (or the full one), printing the per-epoch log.
//!
//! `cargo run --release -p elast-learn --example train_quick -- block-s [episodes] [full|quick] [bf16] [out_dir]`

use elast_learn::{Precision, Progress, TrainConfig};
use elast_sim::dataset::{CollectSize, CollectSpec, collect};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    elast_learn::tune_malloc();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let env = args.first().map_or("block-s", String::as_str);
    let context = matches!(env, "block-param" | "planar-robot");
    let mut size = CollectSize::quick(context);
    if let Some(n) = args.get(1).and_then(|s| s.parse().ok()) {
        size.episodes_per_context = n;
    }
    let mut cfg = TrainConfig::preset(args.get(2).map_or("quick", String::as_str))?;
    if args.get(3).map(String::as_str) == Some("bf16") {
        cfg.encoder.precision = Precision::Bf16;
    }
    let t = std::time::Instant::now();
    let ds = collect(
        &CollectSpec {
            env,
            layout: None,
            resolution: 64,
            size,
            seed: 1,
        },
        &|_| {},
    )?;
    eprintln!(
        "collected {} frames in {:.1} s",
        ds.len(),
        t.elapsed().as_secs_f64()
    );
    let out =
        std::path::PathBuf::from(args.get(4).map_or("/tmp/elast-train-quick", String::as_str));
    let trained = elast_learn::train_to_dir(&ds, &cfg, &out, Progress::Lines)?;
    let r = &trained.report;
    eprintln!("{}", serde_json::to_string_pretty(&r.final_metrics)?);
    eprintln!("thresholds {:?} sigma {:.4}", r.thresholds, r.noise_sigma);
    eprintln!(
        "total {:.1} s, encoder {:.0} pairs/s, peak {:.0} MiB",
        r.total_seconds, r.encoder_pairs_per_second, r.peak_rss_mib
    );
    Ok(())
}
