//! Trains the HTM baseline on a dataset and writes its checkpoint and report.
//!
//! `cargo run --release -p elast-learn --example htm_train -- DATA.npz OUT_DIR [quick|full] [SEED]`

use std::path::PathBuf;

use elast_learn::Progress;
use elast_learn::htm::{HtmConfig, train_htm_to_dir};
use elast_sim::dataset::Dataset;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(data), Some(out)) = (args.first(), args.get(1)) else {
        return Err("usage: htm_train DATA.npz OUT_DIR [quick|full] [SEED]".into());
    };
    let mut cfg = HtmConfig::preset(args.get(2).map_or("quick", String::as_str))?;
    if let Some(s) = args.get(3) {
        cfg.seed = s
            .parse()
            .map_err(|_| format!("SEED `{s}` is not a number"))?;
    }
    // Development overrides.
    let env_f = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    if let Some(v) = env_f("HTM_BETA") {
        cfg.beta = v;
    }
    if let Some(v) = env_f("HTM_WARMUP") {
        cfg.kl_warmup_steps = v as usize;
    }
    if let Some(v) = env_f("HTM_HOLD") {
        cfg.kl_hold_steps = v as usize;
    }
    if let Some(v) = env_f("HTM_BATCH") {
        cfg.cvae.batch_size = v as usize;
    }
    if let Some(v) = env_f("HTM_REAL_NEG") {
        cfg.real_negative_fraction = v;
    }
    if let Some(v) = env_f("HTM_LR") {
        cfg.cvae.lr = v;
    }
    if let Some(v) = env_f("HTM_CVAE_STEPS") {
        cfg.cvae.max_steps = Some(v as usize);
        cfg.cvae.max_epochs = 1000;
    }
    if let Some(v) = env_f("HTM_ENERGY_STEPS") {
        cfg.energy.max_steps = Some(v as usize);
        cfg.energy.max_epochs = 1000;
    }
    elast_learn::tune_malloc();
    let ds = Dataset::load(&PathBuf::from(data))?;
    let t = std::time::Instant::now();
    let trained = train_htm_to_dir(&ds, &cfg, &PathBuf::from(out), Progress::Lines)?;
    let r = &trained.report;
    println!(
        "{}: {} frames, trained in {:.1} s (cvae {:.0} images/s): val BCE {:.1} -> {:.1} \
         (floor {:.1}), KL {:.1}; energy top-1 {:.3} (chance {:.3}), pairwise {:.3}; actor MSE {:.4}; \
         peak RSS {:.0} MiB",
        r.env,
        r.frames,
        t.elapsed().as_secs_f64(),
        r.cvae_images_per_second,
        r.cvae_val_bce_initial,
        r.cvae_val_bce,
        r.cvae_val_bce_floor,
        r.cvae_val_kl,
        r.energy_val_top1,
        r.energy_chance_top1,
        r.energy_val_pairwise,
        r.actor_val_mse,
        r.peak_rss_mib
    );
    for s in &r.stages {
        println!(
            "  {:>10}: {} epochs (best {}), {:.1} s",
            s.name,
            s.epochs.len(),
            s.best_epoch,
            s.seconds
        );
    }
    Ok(())
}
