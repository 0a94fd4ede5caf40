//! What every training stage and every encoder is configured with.

use serde::{Deserialize, Serialize};

use crate::error::{LearnError, Result};

/// Arithmetic of the encoder's convolutions during training.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    /// Everything in f32.
    #[default]
    Fp32,
    /// Convolutions in bf16 on channels-last tensors; master weights, dense
    /// layers, forward model and losses in f32.
    Bf16,
}

impl std::str::FromStr for Precision {
    type Err = LearnError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "fp32" | "f32" => Ok(Precision::Fp32),
            "bf16" => Ok(Precision::Bf16),
            _ => Err(LearnError::Config(format!(
                "precision `{s}`: expected fp32 or bf16"
            ))),
        }
    }
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Precision::Fp32 => "fp32",
            Precision::Bf16 => "bf16",
        })
    }
}

/// Optimisation of one network: Adam, mini-batches, early stopping.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageConfig {
    /// Upper bound on epochs (passes over the training split).
    pub max_epochs: usize,
    /// Stop when the validation loss has not improved for this many epochs;
    /// the best epoch's weights are kept.
    pub patience: usize,
    /// Mini-batch size.
    pub batch_size: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// Optional cap on optimiser steps: the epochs are cut to
    /// `ceil(max_steps / steps per epoch)` where that is fewer, so that a
    /// large dataset costs a bounded time.
    #[serde(default)]
    pub max_steps: Option<usize>,
}

impl StageConfig {
    /// Adam at lr 1e-3 without a step cap.
    pub fn adam(max_epochs: usize, patience: usize, batch_size: usize) -> Self {
        StageConfig {
            max_epochs,
            patience,
            batch_size,
            lr: 1e-3,
            max_steps: None,
        }
    }

    /// The same with at most `max_steps` optimiser steps.
    pub fn capped(mut self, max_steps: usize) -> Self {
        self.max_steps = Some(max_steps);
        self
    }

    /// The error (for the stage `name`) unless it can run: at least one
    /// epoch, batches of two or more, a positive learning rate.
    pub fn check(&self, name: &str) -> Result<()> {
        if self.max_epochs == 0 || self.batch_size < 2 || !(self.lr > 0.0 && self.lr.is_finite()) {
            return Err(LearnError::Config(format!(
                "{name}: needs max_epochs >= 1, batch_size >= 2, a positive lr (got {self:?})"
            )));
        }
        Ok(())
    }

    /// Epochs to run at `steps_per_epoch` steps each.
    pub fn epochs(&self, steps_per_epoch: usize) -> usize {
        match self.max_steps {
            Some(cap) if steps_per_epoch > 0 => {
                self.max_epochs.min(cap.div_ceil(steps_per_epoch).max(1))
            }
            _ => self.max_epochs,
        }
    }
}

/// The most libtorch threads a config may ask for (it takes an `i32`).
pub const MAX_THREADS: usize = 1024;

/// The error unless `threads` (libtorch's intra-op threads; `None`: its
/// default) is in `1..=MAX_THREADS`.
pub fn check_threads(threads: Option<usize>) -> Result<()> {
    if let Some(t) = threads.filter(|t| !(1..=MAX_THREADS).contains(t)) {
        return Err(LearnError::Config(format!(
            "threads = {t}: must be in 1..={MAX_THREADS}"
        )));
    }
    Ok(())
}

/// The `quick` or `full` preset by `name`; every method's configs offer
/// the same two. `what` starts the error (e.g. `"HTM "`).
pub(crate) fn preset_by_name<T>(
    what: &str,
    name: &str,
    quick: fn() -> T,
    full: fn() -> T,
) -> Result<T> {
    match name {
        "quick" => Ok(quick()),
        "full" => Ok(full()),
        _ => Err(LearnError::Config(format!(
            "{what}preset `{name}`: expected quick or full"
        ))),
    }
}

/// The complaint unless the held-out fraction `v` is in (0, 1): a split
/// needs both a training and a validation side.
pub(crate) fn check_val_fraction(v: f64) -> std::result::Result<(), String> {
    if v > 0.0 && v < 1.0 {
        Ok(())
    } else {
        Err(format!("val_fraction {v} must be in (0, 1)"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::elast::config::TrainConfig;
    use crate::htm::HtmConfig;
    use crate::visual_bc::VisualBcConfig;

    /// Every preset validates and survives a JSON round trip; a name that
    /// is no preset is refused.
    fn assert_presets<T>(preset: impl Fn(&str) -> Result<T>, validate: impl Fn(&T) -> Result<()>)
    where
        T: Serialize + serde::de::DeserializeOwned + PartialEq + std::fmt::Debug,
    {
        for name in ["quick", "full"] {
            let c = preset(name).expect("preset");
            validate(&c).expect("valid");
            let json = serde_json::to_string(&c).expect("json");
            let back: T = serde_json::from_str(&json).expect("parse");
            assert_eq!(back, c);
        }
        assert!(preset("medium").is_err());
    }

    /// `validate` refuses `base` once `change` has been made to it.
    fn assert_rejects<T>(
        mut base: T,
        validate: impl Fn(&T) -> Result<()>,
        change: impl FnOnce(&mut T),
    ) {
        change(&mut base);
        assert!(validate(&base).is_err());
    }

    // One test for the three methods' configs: they are checked alike.
    #[test]
    fn presets_are_valid_and_round_trip_as_json() {
        let elast = TrainConfig::validate;
        assert_presets(TrainConfig::preset, elast);
        assert_rejects(TrainConfig::quick(), elast, |c| c.ensemble.members = 1);
        assert_rejects(TrainConfig::quick(), elast, |c| {
            c.density.noise_scale = f64::NAN;
        });
        let vbc = VisualBcConfig::validate;
        assert_presets(VisualBcConfig::preset, vbc);
        assert_rejects(VisualBcConfig::quick(), vbc, |c| c.feature_dim = Some(0));
        // The full preset spends about the encoder's step budget.
        assert_eq!(
            VisualBcConfig::full().stage.max_steps,
            TrainConfig::full().encoder.stage.max_steps
        );
        let htm = HtmConfig::validate;
        assert_presets(HtmConfig::preset, htm);
        assert_rejects(HtmConfig::quick(), htm, |c| c.beta = f64::NAN);
        assert_rejects(HtmConfig::quick(), htm, |c| c.channels.clear());
    }

    #[test]
    fn precision_parses() {
        assert_eq!("bf16".parse::<Precision>().ok(), Some(Precision::Bf16));
        assert!("fp16".parse::<Precision>().is_err());
    }
}
