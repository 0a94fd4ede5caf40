//! Trains the two behavioural-cloning baselines of Table 1 on one env and
//! prints their validation numbers and training times: CPC-BC (as the
//! `bc_policy` stage of the ELAST training) and Visual-BC (its own model).
//!
//! `cargo run --release -p elast-learn --example bc_baselines -- [env] [quick|full] [episodes] [visual-only]`
//!
//! `quick` collects `CollectSize::quick` data, `full` the paper's; `episodes`
//! overrides the episodes per context.

use elast_learn::{Progress, TrainConfig, VisualBcConfig};
use elast_sim::dataset::{CollectSize, CollectSpec, collect};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    elast_learn::tune_malloc();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let env = args.first().map_or("block-s", String::as_str);
    let preset = args.get(1).map_or("quick", String::as_str);
    let context = matches!(env, "block-param" | "planar-robot");
    let mut size = if preset == "full" {
        CollectSize::paper(context)
    } else {
        CollectSize::quick(context)
    };
    if let Some(n) = args.get(2).and_then(|s| s.parse().ok()) {
        size.episodes_per_context = n;
    }
    let visual_only = args.get(3).map(String::as_str) == Some("visual-only");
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
    let elast = if visual_only {
        None
    } else {
        let t = std::time::Instant::now();
        let trained = elast_learn::train(&ds, &TrainConfig::preset(preset)?, Progress::Lines)?;
        let bc = trained
            .report
            .stages
            .iter()
            .find(|s| s.name == "bc_policy")
            .ok_or("no bc_policy stage")?;
        eprintln!(
            "ELAST + CPC-BC ({preset}): {:.1} s in all, bc_policy stage {:.1} s ({} epochs, best {}): {:?}",
            t.elapsed().as_secs_f64(),
            bc.seconds,
            bc.epochs.len(),
            bc.best_epoch,
            bc.best()
        );
        Some(trained.model)
    };
    let t = std::time::Instant::now();
    let mut vcfg = VisualBcConfig::preset(preset)?;
    if let Some(lr) = std::env::var("VBC_LR").ok().and_then(|s| s.parse().ok()) {
        vcfg.stage.lr = lr;
    }
    if let Some(e) = std::env::var("VBC_EPOCHS")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        vcfg.stage.max_epochs = e;
    }
    let v = elast_learn::train_visual_bc(&ds, &vcfg, elast.as_ref(), Progress::Lines)?;
    let r = &v.report;
    eprintln!(
        "Visual-BC ({preset}): {:.1} s; val MSE {:.4} (zero actions {:.4}), cos {:.3}, {:.0} images/s, context {}, peak {:.0} MiB",
        t.elapsed().as_secs_f64(),
        r.val_mse,
        r.val_zero_action_mse,
        r.val_cos,
        r.images_per_second,
        r.context_source,
        r.peak_rss_mib
    );
    Ok(())
}
