//! Encoder training throughput (SPEC §8): full Eq. 1 steps at batch 128 on
//! 64x64 images, image pairs per second, median over timed steps.
//!
//! `cargo bench -p elast-learn --bench train_step [-- fp32|bf16|both] [--steps N] [--no-tune-malloc] [--json] [--htm]`
//!
//! `--htm` times HTM's CVAE step instead (batch 64, its full preset, f32).

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let tuned = !args.iter().any(|a| a == "--no-tune-malloc");
    if tuned {
        elast_learn::tune_malloc();
    }
    let steps = args
        .iter()
        .position(|a| a == "--steps")
        .and_then(|i| args.get(i + 1)?.parse().ok())
        .unwrap_or(20);
    if steps == 0 {
        return Err("--steps: need at least 1 timed step".into());
    }
    let which: Vec<elast_learn::Precision> = match args
        .iter()
        .find(|a| !a.starts_with("--") && a.parse::<usize>().is_err())
        .map(String::as_str)
    {
        Some("fp32") => vec![elast_learn::Precision::Fp32],
        Some("bf16") => vec![elast_learn::Precision::Bf16],
        _ => vec![elast_learn::Precision::Fp32, elast_learn::Precision::Bf16],
    };
    if args.iter().any(|a| a == "--htm") {
        let r = elast_learn::bench::htm_cvae_step(64, 3, steps)?;
        if args.iter().any(|a| a == "--json") {
            println!("{}", serde_json::to_string(&r)?);
        }
        let mut s = r.step_seconds.clone();
        s.sort_by(f64::total_cmp);
        println!(
            "htm cvae step fp32 batch 64, {} threads, malloc {}: median {:.0} images/s ({:.1} ms/step; min {:.1}, max {:.1} ms, {} steps)",
            r.threads,
            if tuned { "tuned" } else { "default" },
            r.pairs_per_second_median,
            1e3 * 64.0 / r.pairs_per_second_median,
            1e3 * s[0],
            1e3 * s[s.len() - 1],
            s.len()
        );
        return Ok(());
    }
    for p in which {
        let cl = match std::env::var("ELAST_CHANNELS_LAST").as_deref() {
            Ok("1") => true,
            Ok("0") => false,
            _ => true,
        };
        let r = elast_learn::bench::encoder_step_layout(p, cl, 128, 8, 3, steps)?;
        if args.iter().any(|a| a == "--json") {
            println!("{}", serde_json::to_string(&r)?);
        }
        let mut s = r.step_seconds.clone();
        s.sort_by(f64::total_cmp);
        println!(
            "encoder step {:>4} batch 128 latent 8, {} threads, malloc {}: median {:.0} pairs/s ({:.1} ms/step; min {:.1}, max {:.1} ms, {} steps)",
            p.to_string(),
            r.threads,
            if tuned { "tuned" } else { "default" },
            r.pairs_per_second_median,
            1e3 * 128.0 / r.pairs_per_second_median,
            1e3 * s[0],
            1e3 * s[s.len() - 1],
            s.len()
        );
    }
    Ok(())
}
