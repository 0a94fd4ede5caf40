//! The trained Visual-BC policy and its checkpoint (see the module's
//! documentation for the format).

use std::collections::HashMap;
use std::path::Path;

use elast_plan::mlp::Mlp;
use serde::{Deserialize, Serialize};
use tch::nn::VarStore;
use tch::{Device, Tensor};

use super::config::VisualBcConfig;
use crate::common::checkpoint;
use crate::common::inference::{KernelRows, check_context, encode_images, first_code, scene_code};
use crate::common::io::write_atomic;
use crate::common::meta::{self, MetaReader, MetaWriter};
use crate::common::nets::{ContextAe, Encoder, MlpNet, OutAct, mlp_widths};
use crate::elast::config::Precision;
use crate::error::{LearnError, Result};

/// `elast.kind` of a Visual-BC checkpoint.
pub const VISUAL_BC_KIND: &str = "elast-visual-bc";
/// `elast.format_version` this crate writes and reads for it.
pub const VISUAL_BC_VERSION: u32 = 1;

/// What a Visual-BC checkpoint says about itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VisualBcMeta {
    /// Env of the training data.
    pub env: String,
    /// Block layout (TOML text), if a block env.
    pub layout: Option<String>,
    /// Action width.
    pub action_dim: usize,
    /// Context code width (0 without context).
    pub context_dim: usize,
    /// Image side in pixels.
    pub image_size: usize,
    /// Encoder output width per image.
    pub feature_dim: usize,
    /// Training configuration.
    pub config: VisualBcConfig,
    /// elast version that trained it.
    pub elast_version: String,
}

const K_FEATURE: &str = "feature_dim";
const HEAD: &str = "head";
const INPUT_MEAN: &str = "input_mean";

meta::impl_header!(VisualBcMeta, VISUAL_BC_KIND, VISUAL_BC_VERSION);

impl VisualBcMeta {
    fn to_metadata(&self) -> Result<HashMap<String, String>> {
        let mut w = MetaWriter::new(&self.header(), &self.config)?;
        w.put(meta::ACTION_DIM, self.action_dim)
            .put(meta::CONTEXT_DIM, self.context_dim)
            .put(meta::IMAGE_SIZE, self.image_size)
            .put(K_FEATURE, self.feature_dim);
        Ok(w.finish())
    }

    fn from_metadata(m: &HashMap<String, String>) -> Result<Self> {
        let r = MetaReader::open(m, VISUAL_BC_KIND, VISUAL_BC_VERSION, "a Visual-BC model")?;
        let meta = VisualBcMeta {
            env: r.env()?,
            layout: r.layout(),
            action_dim: r.count(meta::ACTION_DIM)?,
            context_dim: r.count(meta::CONTEXT_DIM)?,
            image_size: r.count(meta::IMAGE_SIZE)?,
            feature_dim: r.count(K_FEATURE)?,
            config: r.config()?,
            elast_version: r.elast_version()?,
        };
        // Bounds before anything is allocated from these numbers.
        let c = &meta.config;
        let ok = (1..=4096).contains(&meta.action_dim)
            && meta.context_dim <= 4096
            && (1..=4096).contains(&meta.feature_dim)
            && (16..=1024).contains(&meta.image_size)
            && meta.image_size.is_multiple_of(16)
            && (1..=64).contains(&c.mlp_layers)
            && (1..=4096).contains(&c.mlp_width);
        if !ok {
            return Err(bad(format!(
                "implausible dims: action {}, context {}, features {}, image {}, MLP {} x {}",
                meta.action_dim,
                meta.context_dim,
                meta.feature_dim,
                meta.image_size,
                c.mlp_layers,
                c.mlp_width
            )));
        }
        Ok(meta)
    }
}

fn bad(problem: String) -> LearnError {
    checkpoint::problem(problem)
}

/// A trained Visual-BC policy: encoder in libtorch, head in the planner's
/// MLP kernel.
pub struct VisualBcModel {
    meta: VisualBcMeta,
    /// `[1, 3, H, W]` mean training frame, subtracted before the encoder.
    input_mean: Tensor,
    encoder: Encoder,
    head: MlpNet,
    head_kernel: Mlp,
    context_ae: Option<ContextAe>,
    context_codes: Vec<f32>,
    context: Vec<f32>,
    rows: KernelRows,
}

meta::debug_by_meta!(VisualBcModel);

impl VisualBcModel {
    pub(super) fn from_parts(
        meta: VisualBcMeta,
        input_mean: Tensor,
        encoder: Encoder,
        mut head: MlpNet,
        context_ae: Option<ContextAe>,
        context_codes: Vec<f32>,
    ) -> Result<Self> {
        head.fold();
        let head_kernel = head.to_kernel(0)?;
        let context = first_code(&context_codes, meta.context_dim);
        Ok(VisualBcModel {
            meta,
            input_mean,
            encoder,
            head,
            head_kernel,
            context_ae,
            context_codes,
            context,
            rows: KernelRows::new(),
        })
    }

    /// What the model is and where it came from.
    pub fn meta(&self) -> &VisualBcMeta {
        &self.meta
    }

    /// The libtorch image encoder.
    pub fn encoder(&self) -> &Encoder {
        &self.encoder
    }

    /// The head in libtorch (`[f_obs, f_goal, c] -> a`, normalisation folded in).
    pub fn head_torch(&self) -> &MlpNet {
        &self.head
    }

    /// The head in the kernel.
    pub fn head_net(&self) -> &Mlp {
        &self.head_kernel
    }

    /// The context codes of the training contexts, `[C, dc]` row-major.
    pub fn context_codes(&self) -> &[f32] {
        &self.context_codes
    }

    /// The context vector in force (empty without context).
    pub fn context(&self) -> &[f32] {
        &self.context
    }

    /// Sets the context vector fed to the head.
    pub fn set_context(&mut self, c: &[f32]) -> Result<()> {
        check_context(c, self.meta.context_dim, "Visual-BC model")?;
        self.context.copy_from_slice(c);
        Ok(())
    }

    /// Sets the context from a scene image (the scene without the agent,
    /// `H * W * 3` bytes) through the context autoencoder. An error for
    /// models without context.
    pub fn set_scene(&mut self, scene: &[u8]) -> Result<()> {
        let ae = self.context_ae.as_ref().ok_or_else(|| {
            LearnError::Input(format!(
                "the {} Visual-BC model has no context; there is no scene code",
                self.meta.env
            ))
        })?;
        let c = scene_code(ae, scene, self.meta.image_size)?;
        self.set_context(&c)
    }

    /// Encoder features of `n` images (`n * H * W * 3` RGB bytes):
    /// `n * feature_dim` values.
    pub fn features(&self, images: &[u8]) -> Result<Vec<f32>> {
        let (s, f) = (self.meta.image_size, self.meta.feature_dim);
        encode_images(images, s, f, |x| {
            self.encoder
                .forward(&(x - &self.input_mean), None, Precision::Fp32)
        })
    }

    /// Actions for rows of observation features and goal features (each
    /// `n x feature_dim`, from [`VisualBcModel::features`]) under the
    /// context in force, into `actions` (`n x action_dim`).
    pub fn act_features(&mut self, obs: &[f32], goal: &[f32], actions: &mut [f32]) -> Result<()> {
        let (f, a) = (self.meta.feature_dim, self.meta.action_dim);
        let head = &self.head_kernel;
        self.rows.run(
            head,
            "visual-bc",
            (obs, f),
            (goal, f),
            &self.context,
            actions,
            a,
        )
    }

    /// Actions for `n` observation images and `n` goal images.
    pub fn act(&mut self, obs: &[u8], goal: &[u8], actions: &mut [f32]) -> Result<()> {
        if obs.len() != goal.len() {
            return Err(LearnError::Input(format!(
                "visual-bc: {} observation bytes but {} goal bytes",
                obs.len(),
                goal.len()
            )));
        }
        let (fo, fg) = (self.features(obs)?, self.features(goal)?);
        self.act_features(&fo, &fg, actions)
    }

    /// Writes the checkpoint atomically.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        write_atomic(path.as_ref(), &self.to_bytes()?)
    }

    /// The checkpoint as bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let mut tensors = vec![(INPUT_MEAN.to_string(), self.input_mean.shallow_clone())];
        tensors.extend(self.encoder.named_tensors("encoder"));
        tensors.extend(self.head.named_tensors(HEAD));
        if let Some(ae) = &self.context_ae {
            tensors.extend(checkpoint::context_tensors(
                ae,
                &self.context_codes,
                self.meta.context_dim,
            ));
        }
        let mut meta = self.meta.to_metadata()?;
        let layers = self.head_kernel.num_layers();
        let mut acts = vec!["leaky_relu:0.01".to_string(); layers - 1];
        acts.push("tanh".into());
        meta.insert(format!("{HEAD}.activations"), acts.join(","));
        checkpoint::to_bytes(&tensors, meta)
    }

    /// Reads a checkpoint written by [`VisualBcModel::save`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        checkpoint::read_file(path.as_ref(), Self::from_bytes)
    }

    /// As [`VisualBcModel::load`], from bytes in memory.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let checkpoint::Decoded { metadata, tensors } = checkpoint::from_bytes(bytes)?;
        let meta = VisualBcMeta::from_metadata(&metadata)?;
        // The head's hidden layers and a weight per feature, at least.
        let c = &meta.config;
        checkpoint::check_holds(
            bytes.len(),
            (c.mlp_layers as u64).saturating_sub(1) * (c.mlp_width as u64).pow(2)
                + meta.feature_dim as u64,
        )?;
        let in_file = checkpoint::in_checkpoint;
        let vs = VarStore::new(Device::Cpu);
        let root = vs.root();
        let mut encoder = Encoder::new(&(&root / "encoder"), meta.image_size, meta.feature_dim, 0)?;
        encoder.load("encoder", &tensors).map_err(in_file)?;
        let c = &meta.config;
        let dims = mlp_widths(
            2 * meta.feature_dim + meta.context_dim,
            c.mlp_layers,
            c.mlp_width,
            meta.action_dim,
        );
        let mut head = MlpNet::new(&(&root / HEAD), 1, &dims, OutAct::Tanh);
        head.load(HEAD, &tensors).map_err(in_file)?;
        let (context_ae, codes) =
            checkpoint::load_context(&root, meta.image_size, meta.context_dim, &tensors)?;
        let s = meta.image_size as i64;
        let input_mean =
            crate::common::nets::take(&tensors, INPUT_MEAN, &[1, 3, s, s]).map_err(in_file)?;
        VisualBcModel::from_parts(meta, input_mean, encoder, head, context_ae, codes)
    }
}
