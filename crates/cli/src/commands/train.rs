//! `elast train`: every learned model of ELAST on a dataset.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};

use elast_learn::elast::config::LagScale;
use elast_learn::{LearnedModel, MODEL_FILE, Precision, Progress, TrainConfig};
use elast_runner::report::curves::{CURVES_FILE, training_curves};
use elast_sim::World;
use elast_sim::dataset::Dataset;

#[derive(clap::Args)]
pub struct Args {
    /// Env the dataset comes from (checked against the dataset; default:
    /// the dataset's).
    #[arg(long)]
    env: Option<String>,
    /// The custom block-world layout the dataset was collected in (checked
    /// against the layout the dataset records, by hash).
    #[arg(long)]
    layout: Option<PathBuf>,
    /// Dataset (.npz) written by `elast collect`.
    #[arg(long)]
    data: PathBuf,
    /// Output folder (model.safetensors, metrics.json, training-curves.png).
    #[arg(long)]
    out: PathBuf,
    /// The quick preset (about a minute on a `collect --quick` dataset).
    #[arg(long)]
    quick: bool,
    /// Training config as JSON (a full elast_learn::TrainConfig; replaces the
    /// preset, with no per-env setting added).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Seed of every random choice (default: the config's, 0).
    #[arg(long)]
    seed: Option<u64>,
    /// Encoder convolutions: fp32 or bf16.
    #[arg(long)]
    precision: Option<Precision>,
    /// Draw InfoNCE batches from all the data, as the paper does, instead of
    /// each batch from one context (the default, on context envs) or from
    /// episode chunks (`--episode-chunk`, the cable's default; README,
    /// "Design choices"); `--centre-weight`, which needs one-context
    /// batches, is then off too. The inverse-dynamics term of the cable and
    /// planar-robot stays: add `--inverse-weight 0` for the paper's loss.
    #[arg(long, conflicts_with = "episode_chunk")]
    paper_batches: bool,
    /// Weight of the encoder's centring penalty (the squared norm of each
    /// one-context InfoNCE batch's context offset; default 0, the paper's
    /// loss; context envs only).
    #[arg(long, value_name = "W")]
    centre_weight: Option<f64>,
    /// Build each InfoNCE batch from chunks of N transitions of one episode
    /// each, so that some negatives are frames of the positive's own
    /// trajectory (envs without contexts; default 0, the paper's batches;
    /// 8 on the cable).
    #[arg(long, value_name = "N")]
    episode_chunk: Option<usize>,
    /// Weight of an inverse-dynamics term in the encoder's loss (predict the
    /// action from the pair of latents; default 0, the paper's loss; 1 on
    /// the cable and planar-robot).
    #[arg(long, value_name = "W")]
    inverse_weight: Option<f64>,
    /// The share of each InfoNCE batch chosen as the nearest, by the
    /// current encoder, to the batch's first chunk (episode chunks) or
    /// transition (one-context batches): hard negatives; default 0.
    #[arg(long, value_name = "S")]
    neighbour_share: Option<f64>,
    /// Weight of a multi-step InfoNCE term in the encoder's loss (each frame
    /// picks out the frame 2..=--lag-steps steps later in its episode, with
    /// a critic widened with the lag; default 0, the paper's loss, but 0.1
    /// on the cable and 0.3 on planar-robot).
    #[arg(long, value_name = "W")]
    lag_weight: Option<f64>,
    /// The longest lag of the multi-step term (default 8).
    #[arg(long, value_name = "K")]
    lag_steps: Option<usize>,
    /// The multi-step critic's width beside the lag k: `unit` (k latent
    /// units squared, the default) or `step` (k mean squared one-step
    /// distances of the batch, so that the term leaves the latent's scale to
    /// Eq. 1).
    #[arg(long, value_name = "SCALE")]
    lag_scale: Option<LagScale>,
    /// libtorch threads (default: the cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Keep this checkpoint's encoder, forward model and context autoencoder
    /// and retrain only the networks on frozen latents (ensemble, density,
    /// policy) and the thresholds: for tuning those in minutes. --data may
    /// be the checkpoint's own dataset or another of its env (e.g. more
    /// contexts, which the kept context autoencoder codes).
    #[arg(long, value_name = "MODEL")]
    reuse_encoder: Option<PathBuf>,
}

pub fn run(a: &Args) -> Result<()> {
    elast_learn::tune_malloc();
    let named = match (&a.env, &a.layout) {
        (None, None) => None,
        (env, layout) => Some(World::resolve(env.as_deref(), layout.as_deref())?),
    };
    let ds = Dataset::load(&a.data)?;
    let recorded = World::from_record(&ds.meta.env, ds.meta.layout.as_deref())
        .with_context(|| a.data.display().to_string())?;
    if let Some(named) = named.filter(|n| *n != recorded) {
        bail!("{}: holds {recorded} data, not {named}", a.data.display());
    }
    let mut cfg = match &a.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            serde_json::from_str::<TrainConfig>(&text)
                .with_context(|| format!("{}: not a training config", path.display()))?
        }
        None if a.quick => TrainConfig::quick().for_env(&ds.meta.env),
        None => TrainConfig::full().for_env(&ds.meta.env),
    };
    if let Some(seed) = a.seed {
        cfg.seed = seed;
    }
    if let Some(p) = a.precision {
        cfg.encoder.precision = p;
    }
    if a.paper_batches {
        cfg.encoder.context_batches = false;
        cfg.encoder.episode_chunk = 0;
    }
    if let Some(w) = a.centre_weight {
        cfg.encoder.centre_weight = w;
    }
    if let Some(n) = a.episode_chunk {
        cfg.encoder.episode_chunk = n;
    }
    if let Some(w) = a.inverse_weight {
        cfg.encoder.inverse_weight = w;
    }
    if let Some(s) = a.neighbour_share {
        cfg.encoder.neighbour_share = s;
    }
    if let Some(w) = a.lag_weight {
        cfg.encoder.lag_weight = w;
    }
    if let Some(k) = a.lag_steps {
        cfg.encoder.lag_steps = k;
    }
    if let Some(s) = a.lag_scale {
        cfg.encoder.lag_scale = s;
    }
    if a.threads.is_some() {
        cfg.threads = a.threads;
    }
    cfg.validate()?;
    let began = Instant::now();
    let t = match &a.reuse_encoder {
        Some(base) => {
            let base = LearnedModel::load(base)?;
            elast_learn::retrain_heads_to_dir(base, &ds, &cfg, &a.out, Progress::Bars)?
        }
        None => elast_learn::train_to_dir(&ds, &cfg, &a.out, Progress::Bars)?,
    };
    let curves = a.out.join(CURVES_FILE);
    training_curves(&t.report, &curves)?;
    let m = &t.report.final_metrics;
    println!(
        "trained {} in {:.0} s: InfoNCE top-1 {:.3} (chance {:.3}), density AUC vs shuffled {:.3}, NCE accuracy {:.3}; \
         tau_t {:.3}, tau_e {:.4}, r_neigh {:.4}\nmodel: {}\ncurves: {}",
        t.report.env,
        began.elapsed().as_secs_f64(),
        m.val_infonce_top1,
        m.chance_top1,
        m.val_density_auc_shuffled,
        m.val_density_nce_accuracy,
        t.report.thresholds.tau_t,
        t.report.thresholds.tau_e,
        t.report.thresholds.r_neigh,
        a.out.join(MODEL_FILE).display(),
        curves.display()
    );
    Ok(())
}
