//! The Visual-BC baseline of paper Table 1 (A.4.3): goal-conditioned
//! behavioural cloning end to end from images.
//!
//! A fresh convolutional encoder of `phi`'s architecture (paper Table 3,
//! [`Encoder`], without a context input) maps the observation and the goal
//! image to feature vectors; they and the context code `c` (context envs)
//! are concatenated into an MLP (`mlp_layers x mlp_width`, paper 4 x 64,
//! LeakyReLU, tanh out) that outputs the action. Encoder and MLP are trained
//! jointly by action regression on hindsight goals: for transition `t` the
//! goal is the frame of a step drawn uniformly from `t+1..=last` of the same
//! trajectory, redrawn every epoch. Nothing of the CPC model is used, except
//! (optionally) its context autoencoder for `c`.
//!
//! # Checkpoint
//!
//! Its own safetensors file (f32): `input_mean` `[1, 3, H, W]` (the mean
//! training frame in `[-1, 1]`, subtracted from every image before the
//! encoder), `encoder.*` (as in the ELAST checkpoint),
//! `head.{i}.weight` / `.bias` (normalisation folded in) with
//! `head.activations`, and for context envs `context_ae.*` and
//! `context_codes`. Metadata `elast.kind = elast-visual-bc`, format version,
//! elast version, env, layout, action / context / feature dims, image size
//! and the [`VisualBcConfig`] (JSON); all checked on load.

use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use elast_plan::mlp::{Mlp, MlpScratch};
use elast_sim::dataset::Dataset;
use serde::{Deserialize, Serialize};
use tch::nn::VarStore;
use tch::{Device, Tensor};

use crate::checkpoint;
use crate::config::{ContextConfig, Precision, StageConfig, TrainConfig};
use crate::data;
use crate::error::{LearnError, Result};
use crate::model::{LearnedModel, write_atomic};
use crate::nets::{ContextAe, Encoder, MlpNet, OutAct, images_to_tensor, tensor_to_vec};
use crate::progress::Progress;
use crate::train::{StageReport, peak_rss_mib};

/// `elast.kind` of a Visual-BC checkpoint.
pub const VISUAL_BC_KIND: &str = "elast-visual-bc";
/// `elast.format_version` this crate writes and reads for it.
pub const VISUAL_BC_VERSION: u32 = 1;

/// Training configuration of the Visual-BC baseline.
///
/// | preset | epochs / patience / batch | step cap | on block-s |
/// |---|---|---|---|
/// | full | 30 / 4 / 128 | 3000 (like `phi`'s) | 18 epochs of the paper's 1000 x 25 frames |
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
            stage: StageConfig {
                max_epochs: 30,
                patience: 4,
                batch_size: 128,
                lr: 1e-3,
                max_steps: Some(3000),
            },
            precision: Precision::Fp32,
            context: t.context,
        }
    }

    /// The quick preset: well under a minute on a `CollectSize::quick` block-s dataset.
    pub fn quick() -> Self {
        let mut c = VisualBcConfig::full();
        c.preset = "quick".into();
        c.stage.max_epochs = 3;
        c.stage.patience = 2;
        c.stage.batch_size = 64;
        c.stage.max_steps = None;
        c.context = TrainConfig::quick().context;
        c
    }

    /// A preset by name (`quick` | `full`).
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "quick" => Ok(VisualBcConfig::quick()),
            "full" => Ok(VisualBcConfig::full()),
            _ => Err(LearnError::Config(format!(
                "preset `{name}`: expected quick or full"
            ))),
        }
    }

    /// Checks every value for range.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(LearnError::Config(format!("visual-bc: {m}")));
        let s = &self.stage;
        if !(self.val_fraction > 0.0 && self.val_fraction < 1.0) {
            return bad(format!(
                "val_fraction {} must be in (0, 1)",
                self.val_fraction
            ));
        }
        if self.mlp_layers == 0 || self.mlp_width == 0 {
            return bad("the MLP needs at least one hidden layer of width > 0".into());
        }
        if matches!(self.feature_dim, Some(0)) {
            return bad("feature_dim must be positive".into());
        }
        if s.max_epochs == 0 || s.batch_size < 2 || !(s.lr > 0.0 && s.lr.is_finite()) {
            return bad(format!(
                "needs max_epochs >= 1, batch_size >= 2, a positive lr (got {s:?})"
            ));
        }
        let c = &self.context.stage;
        if self.context.dim == 0
            || c.max_epochs == 0
            || c.batch_size < 2
            || !(c.lr > 0.0 && c.lr.is_finite())
        {
            return bad(format!(
                "context autoencoder: bad settings {:?}",
                self.context
            ));
        }
        if self.threads == Some(0) {
            return bad("threads must be positive".into());
        }
        Ok(())
    }
}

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

const K_KIND: &str = "elast.kind";
const K_FORMAT: &str = "elast.format_version";
const K_VERSION: &str = "elast.version";
const K_ENV: &str = "elast.env";
const K_LAYOUT: &str = "elast.layout";
const K_ACTION: &str = "elast.action_dim";
const K_CONTEXT: &str = "elast.context_dim";
const K_IMAGE: &str = "elast.image_size";
const K_FEATURE: &str = "elast.feature_dim";
const K_CONFIG: &str = "elast.config";
const HEAD: &str = "head";
const INPUT_MEAN: &str = "input_mean";

impl VisualBcMeta {
    fn to_metadata(&self) -> Result<HashMap<String, String>> {
        let mut m: HashMap<String, String> = [
            (K_KIND, VISUAL_BC_KIND.to_string()),
            (K_FORMAT, VISUAL_BC_VERSION.to_string()),
            (K_VERSION, self.elast_version.clone()),
            (K_ENV, self.env.clone()),
            (K_ACTION, self.action_dim.to_string()),
            (K_CONTEXT, self.context_dim.to_string()),
            (K_IMAGE, self.image_size.to_string()),
            (K_FEATURE, self.feature_dim.to_string()),
            (
                K_CONFIG,
                serde_json::to_string(&self.config)
                    .map_err(|e| LearnError::Config(e.to_string()))?,
            ),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        if let Some(l) = &self.layout {
            m.insert(K_LAYOUT.into(), l.clone());
        }
        Ok(m)
    }

    fn from_metadata(m: &HashMap<String, String>) -> Result<Self> {
        let get = |k: &str| {
            m.get(k)
                .ok_or_else(|| bad(format!("metadata `{k}` is missing")))
        };
        let kind = get(K_KIND)?;
        if kind != VISUAL_BC_KIND {
            return Err(bad(format!(
                "metadata `{K_KIND}` is `{kind}`, not `{VISUAL_BC_KIND}` (not a Visual-BC model)"
            )));
        }
        let format: u32 = get(K_FORMAT)?
            .parse()
            .map_err(|_| bad(format!("metadata `{K_FORMAT}` is not a number")))?;
        if format != VISUAL_BC_VERSION {
            return Err(bad(format!(
                "Visual-BC format {format}; this elast reads format {VISUAL_BC_VERSION}"
            )));
        }
        let count = |k: &str| -> Result<usize> {
            get(k)?
                .parse()
                .map_err(|_| bad(format!("metadata `{k}` is not a count")))
        };
        let config: VisualBcConfig = serde_json::from_str(get(K_CONFIG)?)
            .map_err(|e| bad(format!("metadata `{K_CONFIG}`: {e}")))?;
        let meta = VisualBcMeta {
            env: get(K_ENV)?.clone(),
            layout: m.get(K_LAYOUT).cloned(),
            action_dim: count(K_ACTION)?,
            context_dim: count(K_CONTEXT)?,
            image_size: count(K_IMAGE)?,
            feature_dim: count(K_FEATURE)?,
            config,
            elast_version: get(K_VERSION)?.clone(),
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
    input: Vec<f32>,
    scratch: MlpScratch,
}

impl std::fmt::Debug for VisualBcModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VisualBcModel")
            .field("meta", &self.meta)
            .finish_non_exhaustive()
    }
}

impl VisualBcModel {
    fn from_parts(
        meta: VisualBcMeta,
        input_mean: Tensor,
        encoder: Encoder,
        mut head: MlpNet,
        context_ae: Option<ContextAe>,
        context_codes: Vec<f32>,
    ) -> Result<Self> {
        head.fold();
        let head_kernel = head.to_kernel(0)?;
        let mut context = vec![0.0; meta.context_dim];
        if meta.context_dim > 0 && context_codes.len() >= meta.context_dim {
            context.copy_from_slice(&context_codes[..meta.context_dim]);
        }
        Ok(VisualBcModel {
            meta,
            input_mean,
            encoder,
            head,
            head_kernel,
            context_ae,
            context_codes,
            context,
            input: Vec::new(),
            scratch: MlpScratch::new(),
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
        if c.len() != self.meta.context_dim {
            return Err(LearnError::Input(format!(
                "context has {} values, the Visual-BC model takes {}",
                c.len(),
                self.meta.context_dim
            )));
        }
        if c.iter().any(|v| !v.is_finite()) {
            return Err(LearnError::Input("context contains NaN or inf".into()));
        }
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
        let px = self.meta.image_size * self.meta.image_size * 3;
        if scene.len() != px {
            return Err(LearnError::Input(format!(
                "a scene image has {px} bytes, got {}",
                scene.len()
            )));
        }
        let x = images_to_tensor(scene, self.meta.image_size, true)?;
        let c = tensor_to_vec(&tch::no_grad(|| ae.encode(&x)))?;
        self.set_context(&c)
    }

    /// Encoder features of `n` images (`n * H * W * 3` RGB bytes):
    /// `n * feature_dim` values.
    pub fn features(&self, images: &[u8]) -> Result<Vec<f32>> {
        let s = self.meta.image_size;
        let px = s * s * 3;
        if images.is_empty() || !images.len().is_multiple_of(px) {
            return Err(LearnError::Input(format!(
                "{} bytes is not a whole number of {s}x{s} RGB images",
                images.len()
            )));
        }
        let mut out = Vec::with_capacity(images.len() / px * self.meta.feature_dim);
        for chunk in images.chunks(256 * px) {
            let x = images_to_tensor(chunk, s, true)? - &self.input_mean;
            let f = tch::no_grad(|| self.encoder.forward(&x, None, Precision::Fp32));
            out.extend(tensor_to_vec(&f)?);
        }
        Ok(out)
    }

    /// Actions for rows of observation features and goal features (each
    /// `n x feature_dim`, from [`VisualBcModel::features`]) under the
    /// context in force, into `actions` (`n x action_dim`).
    pub fn act_features(&mut self, obs: &[f32], goal: &[f32], actions: &mut [f32]) -> Result<()> {
        let (f, a) = (self.meta.feature_dim, self.meta.action_dim);
        let n = obs.len() / f;
        if obs.len() != n * f || goal.len() != n * f || actions.len() != n * a {
            return Err(LearnError::Input(format!(
                "visual-bc: {n} rows need {} goal features and {} actions, got {} and {}",
                n * f,
                n * a,
                goal.len(),
                actions.len()
            )));
        }
        self.input.clear();
        for i in 0..n {
            self.input.extend_from_slice(&obs[i * f..(i + 1) * f]);
            self.input.extend_from_slice(&goal[i * f..(i + 1) * f]);
            self.input.extend_from_slice(&self.context);
        }
        self.head_kernel
            .forward(&self.input, actions, &mut self.scratch)?;
        Ok(())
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
        let in_file = checkpoint::in_checkpoint;
        let vs = VarStore::new(Device::Cpu);
        let root = vs.root();
        let mut encoder = Encoder::new(&(&root / "encoder"), meta.image_size, meta.feature_dim, 0)?;
        encoder.load("encoder", &tensors).map_err(in_file)?;
        let c = &meta.config;
        let mut dims = vec![2 * meta.feature_dim + meta.context_dim];
        dims.extend(std::iter::repeat_n(c.mlp_width, c.mlp_layers));
        dims.push(meta.action_dim);
        let mut head = MlpNet::new(&(&root / HEAD), 1, &dims, OutAct::Tanh);
        head.load(HEAD, &tensors).map_err(in_file)?;
        let (context_ae, codes) =
            checkpoint::load_context(&root, meta.image_size, meta.context_dim, &tensors)?;
        let s = meta.image_size as i64;
        let input_mean = crate::nets::take(&tensors, INPUT_MEAN, &[1, 3, s, s]).map_err(in_file)?;
        VisualBcModel::from_parts(meta, input_mean, encoder, head, context_ae, codes)
    }
}

/// What training the Visual-BC baseline did (its `metrics.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct VisualBcReport {
    /// Env of the dataset.
    pub env: String,
    /// elast version.
    pub elast_version: String,
    /// The configuration used.
    pub config: VisualBcConfig,
    /// Frames in the dataset.
    pub frames: usize,
    /// Training / validation trajectories.
    pub episodes_train: usize,
    /// Validation trajectories.
    pub episodes_val: usize,
    /// Training transitions.
    pub transitions_train: usize,
    /// Validation transitions.
    pub transitions_val: usize,
    /// Encoder output width per image.
    pub feature_dim: usize,
    /// Context width (0 without context).
    pub context_dim: usize,
    /// Where `c` came from: `none`, `trained` (its own autoencoder) or
    /// `elast-model` (the ELAST model's autoencoder).
    pub context_source: String,
    /// The stages run (`context_ae` if trained, `visual_bc`).
    pub stages: Vec<StageReport>,
    /// Validation action MSE of the kept epoch (hindsight goals).
    pub val_mse: f64,
    /// Validation MSE of predicting zero actions (the floor to beat).
    pub val_zero_action_mse: f64,
    /// Mean cosine between predicted and true validation actions.
    pub val_cos: f64,
    /// Median training throughput (images per second; two per sample).
    pub images_per_second: f64,
    /// Wall time of the whole training.
    pub total_seconds: f64,
    /// Peak resident memory of the process so far (MiB).
    pub peak_rss_mib: f64,
}

/// A trained Visual-BC model and how it was made.
#[derive(Debug)]
pub struct VisualBcTrained {
    /// The model.
    pub model: VisualBcModel,
    /// The report.
    pub report: VisualBcReport,
}

/// A copy of `ae` (own tensors).
fn copy_context_ae(ae: &ContextAe) -> Result<ContextAe> {
    let vs = VarStore::new(Device::Cpu);
    let mut copy = ContextAe::new(&(vs.root() / "context_ae"), ae.image_size(), ae.dim())?;
    let tensors: HashMap<String, Tensor> = ae
        .named_tensors("context_ae")
        .into_iter()
        .map(|(n, t)| (n, t.detach().copy()))
        .collect();
    copy.load("context_ae", &tensors)?;
    Ok(copy)
}

/// Trains the Visual-BC baseline on `ds`.
///
/// Context envs need the code `c` of each scene: with `context_from` (the
/// ELAST model trained on the same dataset) its context autoencoder is
/// copied into this model, so both methods see the same `c`; without it an
/// autoencoder is trained here as ELAST's training does
/// (`cfg.context`). `context_from` is ignored for envs without context.
pub fn train_visual_bc(
    ds: &Dataset,
    cfg: &VisualBcConfig,
    context_from: Option<&LearnedModel>,
    progress: Progress,
) -> Result<VisualBcTrained> {
    cfg.validate()?;
    data::check_dataset(ds)?;
    if let Some(n) = cfg.threads {
        tch::set_num_threads(n as i32);
    }
    let t0 = Instant::now();
    let meta = &ds.meta;
    let feature_dim = match cfg.feature_dim {
        Some(d) => d,
        None => crate::model::env_for(meta)?.latent_dim(),
    };
    let mut stages = Vec::new();
    let (context_ae, codes, context_source) = if meta.context_dim > 0 {
        match context_from.and_then(|m| m.context_autoencoder().map(|ae| (m, ae))) {
            Some((m, ae)) => {
                m.check_fits(meta)?;
                let ae = copy_context_ae(ae)?;
                let x = images_to_tensor(&ds.context_images, meta.image_size, true)?;
                let codes = tch::no_grad(|| ae.encode(&x)).detach();
                (Some(ae), Some(codes), "elast-model")
            }
            None => {
                let tc = TrainConfig {
                    seed: cfg.seed,
                    context: cfg.context.clone(),
                    ..TrainConfig::full()
                };
                let (ae, codes, report) = crate::train::train_context(ds, &tc, progress)?;
                stages.push(report);
                (Some(ae), Some(codes), "trained")
            }
        }
    } else {
        (None, None, "none")
    };
    let dc = codes.as_ref().map_or(0, |c| c.size()[1] as usize);
    let frame_c = codes
        .as_ref()
        .map(|c| c.index_select(0, &data::context_ids(ds)));
    let split = data::split(
        ds,
        cfg.val_fraction,
        &mut crate::train::visual_split_rng(cfg.seed),
    )?;
    let crate::train::VisualOutcome {
        input_mean,
        encoder,
        head,
        report,
        images_per_second,
    } = crate::train::train_visual(ds, cfg, &split, feature_dim, frame_c.as_ref(), progress)?;
    let best = report.best().cloned().unwrap_or_default();
    stages.push(report);
    let context_codes = codes
        .as_ref()
        .map(tensor_to_vec)
        .transpose()?
        .unwrap_or_default();
    let vmeta = VisualBcMeta {
        env: meta.env.clone(),
        layout: meta.layout.clone(),
        action_dim: meta.action_dim,
        context_dim: dc,
        image_size: meta.image_size,
        feature_dim,
        config: cfg.clone(),
        elast_version: crate::VERSION.to_string(),
    };
    let model =
        VisualBcModel::from_parts(vmeta, input_mean, encoder, head, context_ae, context_codes)?;
    let get = |k: &str| best.get(k).copied().unwrap_or(f64::NAN);
    let report = VisualBcReport {
        env: meta.env.clone(),
        elast_version: crate::VERSION.to_string(),
        config: cfg.clone(),
        frames: ds.len(),
        episodes_train: split.train_episodes.len(),
        episodes_val: split.val_episodes.len(),
        transitions_train: split.train.len(),
        transitions_val: split.val.len(),
        feature_dim,
        context_dim: dc,
        context_source: context_source.into(),
        stages,
        val_mse: get("loss"),
        val_zero_action_mse: get("zero_action_mse"),
        val_cos: get("cos"),
        images_per_second,
        total_seconds: t0.elapsed().as_secs_f64(),
        peak_rss_mib: peak_rss_mib(),
    };
    Ok(VisualBcTrained { model, report })
}

/// [`train_visual_bc`], then writes `out_dir/model.safetensors` and
/// `out_dir/metrics.json` (each atomically).
pub fn train_visual_bc_to_dir(
    ds: &Dataset,
    cfg: &VisualBcConfig,
    context_from: Option<&LearnedModel>,
    out_dir: &Path,
    progress: Progress,
) -> Result<VisualBcTrained> {
    std::fs::create_dir_all(out_dir).map_err(|e| LearnError::io(out_dir, e))?;
    let trained = train_visual_bc(ds, cfg, context_from, progress)?;
    trained.model.save(out_dir.join(crate::MODEL_FILE))?;
    let json = serde_json::to_vec_pretty(&trained.report)
        .map_err(|e| LearnError::Config(e.to_string()))?;
    write_atomic(&out_dir.join(crate::METRICS_FILE), &json)?;
    Ok(trained)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_round_trip_as_json() {
        for name in ["quick", "full"] {
            let c = VisualBcConfig::preset(name).expect("preset");
            c.validate().expect("valid");
            let back: VisualBcConfig =
                serde_json::from_str(&serde_json::to_string(&c).expect("json")).expect("parse");
            assert_eq!(back, c);
        }
        assert!(VisualBcConfig::preset("medium").is_err());
        let mut c = VisualBcConfig::quick();
        c.feature_dim = Some(0);
        assert!(c.validate().is_err());
        // The full preset spends about the encoder's step budget.
        assert_eq!(
            VisualBcConfig::full().stage.max_steps,
            TrainConfig::full().encoder.stage.max_steps
        );
    }
}
