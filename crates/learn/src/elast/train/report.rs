//! What ELAST's training reports (`metrics.json`).

use elast_plan::ModelThresholds;
use serde::{Deserialize, Serialize};

use crate::common::data::SplitCounts;
use crate::common::stage::StageReport;
use crate::elast::config::TrainConfig;
use crate::elast::model::LearnedModel;

/// Validation numbers of the final models.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct FinalMetrics {
    /// InfoNCE top-1 accuracy on validation batches (chance: `chance_top1`).
    pub val_infonce_top1: f64,
    /// `1 / batch` of those batches.
    pub chance_top1: f64,
    /// InfoNCE loss on validation batches (collapse: `ln(batch)`).
    pub val_infonce_loss: f64,
    /// NCE accuracy of the density on validation data vs noise.
    pub val_density_nce_accuracy: f64,
    /// AUC of `psi` for validation transitions against shuffled pairs.
    pub val_density_auc_shuffled: f64,
    /// MSE (squared latent distance) of the ensemble mean on validation.
    pub val_ensemble_mse: f64,
    /// Mean uncertainty on validation transitions.
    pub val_ensemble_uncertainty: f64,
    /// MSE of the policy's actions on validation.
    pub val_policy_mse: f64,
    /// MSE of the CPC-BC goal policy's actions on validation (hindsight goals).
    #[serde(default)]
    pub val_bc_policy_mse: f64,
}

/// What `train` did, for `metrics.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainReport {
    /// The env of the dataset.
    pub env: String,
    /// elast version.
    pub elast_version: String,
    /// The configuration used.
    pub config: TrainConfig,
    /// Frames, trajectories and transitions trained and validated on.
    #[serde(flatten)]
    pub data: SplitCounts,
    /// Latent width.
    pub latent_dim: usize,
    /// Context width (0 without context).
    pub context_dim: usize,
    /// Thresholds and radii derived from the data.
    pub thresholds: ModelThresholds,
    /// Per-dimension std of the density's noise.
    pub noise_sigma: f64,
    /// Every network's training.
    pub stages: Vec<StageReport>,
    /// Final validation numbers.
    pub final_metrics: FinalMetrics,
    /// Median encoder training throughput over epochs (image pairs/s).
    pub encoder_pairs_per_second: f64,
    /// Wall time of the whole training.
    pub total_seconds: f64,
    /// Peak resident memory of the process so far (MiB; 0 where unknown).
    pub peak_rss_mib: f64,
}

/// A trained model and how it was made.
#[derive(Debug)]
pub struct Trained {
    /// The model (encoder in libtorch, the rest exported to the kernel).
    pub model: LearnedModel,
    /// The report.
    pub report: TrainReport,
}
