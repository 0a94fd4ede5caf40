//! HTM's training configuration and its two presets.

use serde::{Deserialize, Serialize};

use crate::elast::config::StageConfig;
use crate::error::{LearnError, Result};

/// HTM's training configuration (the schedules are ours; the paper and the
/// authors' code give the architecture, the latent width 100, `beta` 10).
///
/// | stage | full: epochs / patience / batch, step cap | quick |
/// |---|---|---|
/// | CVAE (KL weight 0 until the agent is drawn, at most 1200 steps, then up to 10 over 600) | 30 / 4 / 64, 2500 steps (160k images) | 12 / 3 / 32, 450 steps (hold at most 300, ramp 100) |
/// | energy (64 negatives per batch, half reconstructions, half samples: 64 per anchor, 16 in context envs) | 20 / 4 / 64, 1200 steps | 8 / 3 / 32, 100 steps, 32 negatives |
/// | actor | 100 / 10 / 256 | 60 / 10 / 256 |
///
/// All Adam at lr 1e-3. The step caps bound the time on large datasets:
/// the full preset is about 390k image passes through a conv net (training
/// and backward), the quick one about 24k. On the 2-core development
/// machine, where idle, the CVAE step ran at 700-820 images/s and the
/// energy step at about 1560: about 6 minutes for the full preset on a
/// 25,000-frame dataset and 40 s for the quick one on 2,500 frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HtmConfig {
    /// Preset this config started from (for the record).
    pub preset: String,
    /// Seed of every random choice (split, batches, initialisation, samples).
    pub seed: u64,
    /// Fraction of trajectories held out for validation.
    pub val_fraction: f64,
    /// Width of the CVAE latent (and of the energy model's embedding).
    pub latent_dim: usize,
    /// Output channels of the 4x4 stride-2 convolutions (the decoder mirrors them).
    pub channels: Vec<usize>,
    /// Weight of the KL term (the authors' `vae_b`).
    pub beta: f64,
    /// KL warm-up: the KL weight is 0 until the validation reconstructions
    /// show the agent (each nearer its own frame than another in 90% of
    /// cases, checked after every epoch) but at most `kl_hold_steps` CVAE
    /// steps, then rises linearly to `beta` over `kl_warmup_steps`. Without
    /// it the CVAE collapses on our images: the agent covers under 1% of
    /// the pixels, and at `beta` = 10 from the first step `q` is pushed onto
    /// the prior before the decoder has learnt to draw the agent from `z`
    /// (quick preset on block-s: KL 0.06, BCE 1121 against a floor of 706).
    /// Epochs of the warm-up are not candidates for early stopping.
    pub kl_hold_steps: usize,
    /// See `kl_hold_steps`.
    pub kl_warmup_steps: usize,
    /// CVAE optimisation.
    pub cvae: StageConfig,
    /// Energy model optimisation (`batch_size` anchors per step).
    pub energy: StageConfig,
    /// Negative images per energy batch: CVAE samples of the anchors'
    /// context, shared by the anchors of that context (without context
    /// every anchor is scored against all of them; with context they are
    /// split evenly among the `context_groups` groups).
    pub negatives_per_batch: usize,
    /// Fraction of each anchor's negatives that are reconstructions of
    /// random frames of its context (the authors' `use_o_neg` option), the
    /// rest being CVAE samples. With samples alone the task is too easy:
    /// decoded samples differ from reconstructions of real frames in look,
    /// the energy model separates them from the first epoch (InfoNCE loss
    /// 0.0000, top-1 1.0) and learns nothing about which frames follow
    /// which (validation pairwise accuracy against other frames: 0.48).
    pub real_negative_fraction: f64,
    /// Contexts per energy batch in context envs (anchors are grouped by
    /// context, so that the negatives of a group serve all its anchors).
    pub context_groups: usize,
    /// CVAE samples drawn per context each epoch as the negatives' pool.
    pub pool_per_context: usize,
    /// The pool's size in envs without context (redrawn each epoch too).
    pub pool_without_context: usize,
    /// Actor optimisation.
    pub actor: StageConfig,
    /// Hidden layers of the actor.
    pub actor_layers: usize,
    /// Width of the actor's hidden layers.
    pub actor_width: usize,
    /// libtorch intra-op threads; `None`: libtorch's default.
    pub threads: Option<usize>,
}

impl HtmConfig {
    /// What Table 1 is made with.
    pub fn full() -> Self {
        HtmConfig {
            preset: "full".into(),
            seed: 0,
            val_fraction: 0.1,
            latent_dim: 100,
            channels: vec![16, 32, 64, 128, 256],
            beta: 10.0,
            kl_hold_steps: 1200,
            kl_warmup_steps: 600,
            cvae: StageConfig::adam(30, 4, 64).capped(2500),
            energy: StageConfig::adam(20, 4, 64).capped(1200),
            negatives_per_batch: 64,
            real_negative_fraction: 0.5,
            context_groups: 4,
            pool_per_context: 64,
            pool_without_context: 2048,
            actor: StageConfig::adam(100, 10, 256),
            actor_layers: 4,
            actor_width: 64,
            threads: None,
        }
    }

    /// Small and fast: tests and demos on a `CollectSize::quick` dataset.
    pub fn quick() -> Self {
        let mut c = HtmConfig::full();
        c.preset = "quick".into();
        c.cvae = StageConfig::adam(12, 3, 32).capped(450);
        c.kl_hold_steps = 300;
        c.kl_warmup_steps = 100;
        c.energy = StageConfig::adam(8, 3, 32).capped(100);
        c.negatives_per_batch = 32;
        c.pool_without_context = 512;
        c.pool_per_context = 32;
        c.actor.max_epochs = 60;
        c
    }

    /// A preset by name (`quick` | `full`).
    pub fn preset(name: &str) -> Result<Self> {
        crate::common::config::preset_by_name("HTM ", name, HtmConfig::quick, HtmConfig::full)
    }

    /// Checks every value for range.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(LearnError::Config(format!("htm: {m}")));
        crate::common::config::check_val_fraction(self.val_fraction).or_else(bad)?;
        if !(1..=4096).contains(&self.latent_dim) {
            return bad(format!(
                "latent_dim {} must be in 1..=4096",
                self.latent_dim
            ));
        }
        if self.channels.is_empty()
            || self.channels.len() > 6
            || self.channels.iter().any(|&c| !(1..=2048).contains(&c))
        {
            return bad(format!(
                "channels {:?}: 1 to 6 layers of 1..=2048 channels",
                self.channels
            ));
        }
        if !(self.beta >= 0.0 && self.beta.is_finite()) {
            return bad(format!("beta {} must be finite and >= 0", self.beta));
        }
        for (name, s) in [
            ("cvae", &self.cvae),
            ("energy", &self.energy),
            ("actor", &self.actor),
        ] {
            s.check(&format!("htm {name}"))?;
        }
        if !(0.0..=1.0).contains(&self.real_negative_fraction) {
            return bad(format!(
                "real_negative_fraction {} must be in [0, 1]",
                self.real_negative_fraction
            ));
        }
        if self.context_groups == 0
            || self.negatives_per_batch < self.context_groups
            || self.pool_per_context == 0
            || self.pool_without_context == 0
            || !self.energy.batch_size.is_multiple_of(self.context_groups)
        {
            return bad(format!(
                "energy batches: need context_groups >= 1 dividing batch_size {}, at least one \
                 negative per group ({} for {} groups) and non-empty pools",
                self.energy.batch_size, self.negatives_per_batch, self.context_groups
            ));
        }
        if self.actor_layers == 0 || self.actor_width == 0 {
            return bad("the actor needs at least one hidden layer of width > 0".into());
        }
        crate::common::config::check_threads(self.threads)
    }

    /// Checks that `image_size` suits the convolutions (halved once per layer).
    pub fn check_image_size(&self, image_size: usize) -> Result<()> {
        let f = 1usize << self.channels.len();
        if image_size < f || !image_size.is_multiple_of(f) {
            return Err(LearnError::Config(format!(
                "htm: {} stride-2 layers need an image size that is a multiple of {f}, got {image_size}",
                self.channels.len()
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Validation and round trip of the presets: `common::config`'s tests.
    #[test]
    fn presets_suit_64_px_images() {
        for name in ["quick", "full"] {
            let c = HtmConfig::preset(name).expect("preset");
            c.check_image_size(64).expect("64 px");
            assert!(c.check_image_size(48).is_err());
        }
    }
}
