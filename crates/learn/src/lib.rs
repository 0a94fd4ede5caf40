//! # elast-learn: the learned latent models of ELAST
//!
//! The learning half of SPEC §3, trained with PyTorch's kernels through
//! `tch` (libtorch 2.11, CPU):
//!
//! - encoder `phi` (paper Table 3) with forward model `h_f`, trained with
//!   Eq. 1: InfoNCE with critic `exp(-||h_f(phi(s_t), a_t) - phi(s_{t+1})||^2)`
//!   (the other successors of the batch as negatives) plus the MSE of `h_f`;
//! - dynamics ensemble `H_f` (k = 5, bootstrap, on frozen latents);
//! - transition density `psi(z, z')` by NCE against `N(z_t, sigma^2 I)`;
//! - local policy `pi(z, z_sub)`, regressed on `(z_t, z_{t+k}) -> a_t`;
//! - the CPC-BC baseline's goal policy `pi_bc(z, z_goal)` on hindsight goals
//!   ([`LearnedModel::act_goal`]), and the Visual-BC baseline, the same
//!   end to end from images in a model of its own ([`visual_bc`]);
//! - context autoencoder for the context envs (its code is `c`);
//! - thresholds `tau_t`, `tau_e` and radii `r_neigh`, `r_discard` from data.
//!
//! [`train`] runs it all on an `elast_sim` [`Dataset`](elast_sim::dataset::Dataset)
//! and returns a [`LearnedModel`]: the encoder stays in libtorch, the
//! ensemble, density, policy and forward model are exported to the
//! planner's framework-free kernel ([`elast_plan::mlp`]), and the model
//! implements the planner's [`elast_plan::LatentModel`]. [`train_to_dir`]
//! also writes the checkpoint and `metrics.json` (the runner's report draws
//! the training curves from it).
//!
//! ## Layout
//!
//! One folder per method, each with its configuration, model and training:
//! [`elast`] (ELAST itself), [`cpc_bc`] (the goal policy on ELAST's
//! latents, stored in its checkpoint), [`visual_bc`], [`htm`]. What they
//! share is in [`common`]: the stage runner (`run_stage`, or `run_shuffled`
//! for stages that reshuffle their batches every epoch; one per stage of
//! every method), named random streams, metrics, the networks' layers, the
//! dataset helpers, the checkpoint container with its one metadata schema,
//! and [`write_atomic`].
//!
//! ## libtorch
//!
//! `scripts/provision-libtorch.sh` puts the CPU parts of libtorch 2.11 into
//! `.libtorch/` (from PyPI's `torch` wheel); `.cargo/config.toml` points
//! `LIBTORCH` there. This crate's build script embeds the folder as an rpath
//! in its own test and bench executables and exports it to dependents'
//! build scripts as `DEP_ELAST_TORCH_LIBTORCH_LIB` (see `crates/cli/build.rs`).

pub mod bench;
pub mod common;
pub mod cpc_bc;
pub mod elast;
mod error;
pub mod htm;
mod progress;
pub mod stats;
pub mod visual_bc;

use std::path::Path;

pub use common::checkpoint::{trained_env, trained_world};
pub use common::config::Precision;
pub use common::io::{METRICS_FILE, MODEL_FILE, write_atomic};
pub use common::meta::VERSION;
pub use elast::config::TrainConfig;
pub use elast::model::{LearnedModel, ModelMeta, TorchNets};
pub use elast::train::{TrainReport, Trained, retrain_heads, train};
pub use error::{LearnError, Result};
pub use progress::{Progress, Sink, set_log, set_sink};
pub use visual_bc::{VisualBcConfig, VisualBcModel, train_visual_bc, train_visual_bc_to_dir};

/// Tunes glibc's allocator for training: call once at start-up (before the
/// first large allocation; calling it later is safe, it only helps less).
///
/// Each training step allocates and frees tens of MB of activations. By
/// default glibc serves blocks above its (dynamic) mmap threshold with fresh
/// `mmap`s and returns freed heap tops to the kernel, so every step pays
/// page faults on memory it just gave back; on the 2-core development VM
/// that was most of a small step's time. Keeping large blocks on the heap
/// and never trimming it made the encoder step (batch 128, `cargo bench -p
/// elast-learn --bench train_step`) 1.5x faster there: 624 -> 930 pairs/s
/// (1.9x, 392 -> 748, with NCHW images; PyTorch 2.11 gained the same 1.9x).
/// The cost: the process keeps its peak heap for its lifetime. Returns `false` if glibc refused a setting (or on
/// other C libraries, where it does nothing).
pub fn tune_malloc() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only changes allocator parameters; it takes plain
        // integers, touches no memory of ours and is documented safe to call
        // at any time (glibc takes its own lock), so it cannot race with
        // allocations on other threads.
        unsafe {
            let a = libc::mallopt(libc::M_MMAP_MAX, 0);
            let b = libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
            let c = libc::mallopt(libc::M_TOP_PAD, 64 << 20);
            a == 1 && b == 1 && c == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

/// Trains on `ds` and writes `out_dir/metrics.json` and, last,
/// `model.safetensors` (each atomically). Returns the report. (The training
/// curves are drawn from `metrics.json` by `elast_runner::report::curves`.)
pub fn train_to_dir(
    ds: &elast_sim::dataset::Dataset,
    cfg: &TrainConfig,
    out_dir: &Path,
    progress: Progress,
) -> Result<Trained> {
    in_dir(out_dir, || train(ds, cfg, progress))
}

/// [`retrain_heads`] on `base`, written to `out_dir` like [`train_to_dir`].
pub fn retrain_heads_to_dir(
    base: LearnedModel,
    ds: &elast_sim::dataset::Dataset,
    cfg: &TrainConfig,
    out_dir: &Path,
    progress: Progress,
) -> Result<Trained> {
    in_dir(out_dir, || retrain_heads(base, ds, cfg, progress))
}

/// Creates `out_dir`, runs `train` and writes its model and report there.
fn in_dir(out_dir: &Path, train: impl FnOnce() -> Result<Trained>) -> Result<Trained> {
    common::io::create_dir(out_dir)?;
    let trained = train()?;
    common::io::write_json(&out_dir.join(METRICS_FILE), &trained.report)?;
    // Last: a checkpoint on disk means the training finished.
    trained.model.save(out_dir.join(MODEL_FILE))?;
    Ok(trained)
}
