//! Training configuration of the Visual-BC baseline and its two presets.

use serde::{Deserialize, Serialize};

use crate::elast::config::{
    BLOCK_S_ENCODER_STEPS, ContextConfig, Precision, StageConfig, TrainConfig,
};
use crate::error::{LearnError, Result};

/// Training configuration of the Visual-BC baseline.
///
/// | preset | epochs / patience / batch | step cap | on block-s |
/// |---|---|---|---|
/// | full | 30 / 4 / 128 | 3000, `phi`'s full-preset cap; 1500 on block-s, as `phi` ([`VisualBcConfig::for_env`]) | 9 epochs of the paper's 1000 x 25 frames |
/// | quick | 3 / 2 / 64 | none | 3 x 33 steps of `CollectSize::quick` data (100 x 25 frames) |
///
/// Adam at lr 1e-3, early stopping on the validation action MSE (the best
/// epoch's weights are kept). Quick on block-s, 2-core development VM:
/// validation MSE 0.19 against 0.41 for zero actions (CPC-BC quick: 0.21),
/// about 52 s of CPU time (roughly half that in wall time on an idle machine).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VisualBcConfig {
    /// Preset name this config started from.
    pub preset: String,
    /// Seed of every random choice (split, batches, goals, initialisation).
    pub seed: u64,
    /// Fraction of trajectories held out for validation.
    pub val_fraction: f64,
    /// Width of the encoder's output per image; `None`: the env's latent
    /// width (8 or 16), i.e. exactly `phi`'s architecture.
    pub feature_dim: Option<usize>,
    /// Hidden layers of the MLP (paper: 4).
    pub mlp_layers: usize,
    /// Their width (paper: 64).
    pub mlp_width: usize,
    /// libtorch intra-op threads; `None`: libtorch's default.
    pub threads: Option<usize>,
    /// Optimisation (Adam, early stopping on the validation action MSE).
    pub stage: StageConfig,
    /// Convolution arithmetic.
    pub precision: Precision,
    /// Context autoencoder, trained only for context envs when no trained
    /// ELAST model lends its own (see [`train_visual_bc`]).
    pub context: ContextConfig,
}

impl VisualBcConfig {
    /// The full preset (Table 1): about the encoder's step budget.
    pub fn full() -> Self {
        let t = TrainConfig::full();
        VisualBcConfig {
            preset: "full".into(),
            seed: 0,
            val_fraction: t.val_fraction,
            feature_dim: None,
            mlp_layers: t.mlp_layers,
            mlp_width: t.mlp_width,
            threads: None,
            stage: StageConfig::adam(30, 4, 128).capped(3000),
            precision: Precision::Fp32,
            context: t.context,
        }
    }

    /// The quick preset: well under a minute on a `CollectSize::quick` block-s dataset.
    pub fn quick() -> Self {
        let mut c = VisualBcConfig::full();
        c.preset = "quick".into();
        c.stage = StageConfig::adam(3, 2, 64);
        c.context = TrainConfig::quick().context;
        c
    }

    /// A preset by name (`quick` | `full`).
    pub fn preset(name: &str) -> Result<Self> {
        crate::common::config::preset_by_name("", name, VisualBcConfig::quick, VisualBcConfig::full)
    }

    /// The preset as it trains `env` (a dataset's env name): Visual-BC's
    /// encoder is `phi`'s architecture and its step cap follows `phi`'s, so
    /// on block-s it stops at [`BLOCK_S_ENCODER_STEPS`] where the preset
    /// caps it (the full one). Over seeds 0, 1 and 2 its success on the
    /// three block-s suites stayed within noise of the 3000-step cap
    /// (README, "Design choices"). Every other env keeps the preset.
    pub fn for_env(mut self, env: &str) -> Self {
        if elast_sim::EnvKind::from_name(env) == Some(elast_sim::EnvKind::BlockS) {
            let cap = &mut self.stage.max_steps;
            *cap = cap.map(|c| c.min(BLOCK_S_ENCODER_STEPS));
        }
        self
    }

    /// Checks every value for range.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(LearnError::Config(format!("visual-bc: {m}")));
        crate::common::config::check_val_fraction(self.val_fraction).or_else(bad)?;
        let s = &self.stage;
        if self.mlp_layers == 0 || self.mlp_width == 0 {
            return bad("the MLP needs at least one hidden layer of width > 0".into());
        }
        if matches!(self.feature_dim, Some(0)) {
            return bad("feature_dim must be positive".into());
        }
        s.check("visual-bc")?;
        self.context.check()?;
        crate::common::config::check_threads(self.threads)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// block-s: the full preset's cap becomes the encoder's block-s cap and
    /// nothing else changes; the quick preset (no cap) and every other env
    /// keep the preset.
    #[test]
    fn block_s_caps_the_steps_as_the_encoder() {
        let full = VisualBcConfig::full();
        let mut block_s = full.clone().for_env("block-s");
        assert_eq!(block_s.stage.max_steps, Some(BLOCK_S_ENCODER_STEPS));
        assert_eq!(
            block_s.stage.max_steps,
            TrainConfig::full()
                .for_env("block-s")
                .encoder
                .stage
                .max_steps
        );
        block_s.stage.max_steps = full.stage.max_steps;
        assert_eq!(block_s, full, "nothing else changes on block-s");
        for env in [
            "block-asym",
            "block-param",
            "planar-robot",
            "cable",
            "my-maze",
        ] {
            assert_eq!(full.clone().for_env(env), full, "{env}");
        }
        let quick = VisualBcConfig::quick();
        assert_eq!(quick.clone().for_env("block-s"), quick);
    }
}
