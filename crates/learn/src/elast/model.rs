//! The learned model: checkpoint format, inference, and the planner's
//! [`LatentModel`] on the exported networks.
//!
//! # Checkpoint
//!
//! One safetensors file (f32 tensors, PyTorch layout):
//! - `encoder.conv.{i}.*`, `encoder.dense.{i}.*`: `phi`;
//! - `forward.{i}.*`: `h_f` of Eq. 1 (used by the CEM and BC baselines);
//! - `ensemble.{m}.{i}.*`, `density.{i}.*`: `H_f` and `psi`;
//! - `policy.{i}.*`: `pi(z, z_sub, c)`;
//! - `bc_policy.{i}.*`: the CPC-BC baseline's goal policy `pi_bc(z, z_goal, c)`
//!   (optional: checkpoints from before it load without it);
//! - `context_ae.*` and `context_codes` `[C, dc]` (context envs only).
//!
//! Linear layers are `{prefix}.{i}.weight` `[out, in]` / `.bias`, with
//! `{prefix}.activations` in the metadata, i.e. the format of
//! [`elast_plan::mlp`]: the same file loads as an
//! [`elast_plan::MlpLatentModel`] with `MlpLatentModel::load`. Metadata
//! (`elast.*`): kind, format version, elast version, env, layout, latent /
//! action / context dims, image size, frames per observation, ensemble size,
//! forward output (`delta`), `tau_t`, `tau_e`, `r_neigh`, `r_discard`, noise
//! sigma and the training config (JSON). Everything is checked on load.

use std::collections::HashMap;
use std::path::Path;

use elast_plan::mlp::Mlp;
use elast_plan::{ForwardOutput, LatentModel, MlpLatentModel, ModelError, ModelThresholds};
use elast_sim::dataset::DatasetMeta;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::VarStore;
use tch::{Device, Tensor};

use crate::common::checkpoint::{self, problem as bad};
use crate::common::inference::{KernelRows, check_context, encode_images, first_code, scene_code};
use crate::common::meta::{self, MetaReader, MetaWriter};
use crate::common::nets::{ContextAe, Encoder, MlpNet, OutAct, mlp_widths, tensor_to_vec};
use crate::elast::config::{Precision, TrainConfig};
use crate::error::{LearnError, Result};

pub use crate::cpc_bc::model::GOAL_POLICY_PREFIX;
use crate::cpc_bc::model::{GoalDims, GoalPolicy};

/// `elast.kind` of a checkpoint.
pub const CHECKPOINT_KIND: &str = "elast-learned-model";
/// `elast.format_version` this crate writes and reads.
pub const CHECKPOINT_VERSION: u32 = 1;

/// What a checkpoint says about itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelMeta {
    /// Env the training data came from.
    pub env: String,
    /// Block layout (TOML text) of that env, if a block env.
    pub layout: Option<String>,
    /// Latent width.
    pub latent_dim: usize,
    /// Action width.
    pub action_dim: usize,
    /// Width of the learned context vector (0 without context).
    pub context_dim: usize,
    /// Image side in pixels.
    pub image_size: usize,
    /// Frames per observation (1).
    pub frames_per_observation: usize,
    /// Ensemble members.
    pub ensemble_size: usize,
    /// Thresholds and radii from the training data.
    pub thresholds: ModelThresholds,
    /// Per-dimension std of the density's NCE noise.
    pub noise_sigma: f64,
    /// Training configuration.
    pub config: TrainConfig,
    /// elast version that trained it.
    pub elast_version: String,
}

const K_FRAMES: &str = "frames_per_observation";
const K_ENSEMBLE: &str = "ensemble_size";
const K_OUTPUT: &str = "forward_output";
const K_TAU_T: &str = "tau_t";
const K_TAU_E: &str = "tau_e";
const K_R_NEIGH: &str = "r_neigh";
const K_R_DISCARD: &str = "r_discard";
const K_SIGMA: &str = "noise_sigma";

meta::impl_header!(ModelMeta, CHECKPOINT_KIND, CHECKPOINT_VERSION);

impl ModelMeta {
    fn to_metadata(&self) -> Result<HashMap<String, String>> {
        let t = self.thresholds;
        let mut w = MetaWriter::new(&self.header(), &self.config)?;
        w.put(meta::LATENT_DIM, self.latent_dim)
            .put(meta::ACTION_DIM, self.action_dim)
            .put(meta::CONTEXT_DIM, self.context_dim)
            .put(meta::IMAGE_SIZE, self.image_size)
            .put(K_FRAMES, self.frames_per_observation)
            .put(K_ENSEMBLE, self.ensemble_size)
            .put(K_OUTPUT, "delta")
            .put(K_TAU_T, t.tau_t)
            .put(K_TAU_E, t.tau_e)
            .put(K_R_NEIGH, t.r_neigh)
            .put(K_R_DISCARD, t.r_discard)
            .put(K_SIGMA, self.noise_sigma);
        Ok(w.finish())
    }

    fn from_metadata(m: &HashMap<String, String>) -> Result<Self> {
        let r = MetaReader::open(m, CHECKPOINT_KIND, CHECKPOINT_VERSION, "an ELAST model")?;
        if r.text(K_OUTPUT)? != "delta" {
            return Err(bad(format!("metadata `elast.{K_OUTPUT}` must be `delta`")));
        }
        let meta = ModelMeta {
            env: r.env()?,
            layout: r.layout(),
            latent_dim: r.count(meta::LATENT_DIM)?,
            action_dim: r.count(meta::ACTION_DIM)?,
            context_dim: r.count(meta::CONTEXT_DIM)?,
            image_size: r.count(meta::IMAGE_SIZE)?,
            frames_per_observation: r.count(K_FRAMES)?,
            ensemble_size: r.count(K_ENSEMBLE)?,
            thresholds: ModelThresholds {
                tau_t: r.number(K_TAU_T)?,
                tau_e: r.number(K_TAU_E)?,
                r_neigh: r.number(K_R_NEIGH)?,
                r_discard: r.number(K_R_DISCARD)?,
            },
            noise_sigma: Some(r.number::<f64>(K_SIGMA)?)
                .filter(|v| v.is_finite() && *v > 0.0)
                .ok_or_else(|| {
                    bad(format!(
                        "metadata `elast.{K_SIGMA}` is not a positive number"
                    ))
                })?,
            config: r.config()?,
            elast_version: r.elast_version()?,
        };
        // Upper bounds too: the networks are allocated from these numbers
        // before any tensor is compared, and a corrupt header must not make
        // that allocation take the machine's memory.
        let c = &meta.config;
        let ok = (1..=4096).contains(&meta.latent_dim)
            && (1..=4096).contains(&meta.action_dim)
            && meta.context_dim <= 4096
            && (2..=1024).contains(&meta.ensemble_size)
            && meta.frames_per_observation == 1
            && (16..=1024).contains(&meta.image_size)
            && meta.image_size.is_multiple_of(16)
            && (1..=64).contains(&c.mlp_layers)
            && (1..=4096).contains(&c.mlp_width)
            && [c.ensemble.width, c.density.width]
                .iter()
                .flatten()
                .all(|w| (1..=4096).contains(w));
        if !ok {
            return Err(bad(format!(
                "implausible dims: latent {}, action {}, context {}, ensemble {}, frames {}, \
                 image {}, MLPs {} x {} (ensemble width {:?}, density width {:?})",
                meta.latent_dim,
                meta.action_dim,
                meta.context_dim,
                meta.ensemble_size,
                meta.frames_per_observation,
                meta.image_size,
                c.mlp_layers,
                c.mlp_width,
                c.ensemble.width,
                c.density.width
            )));
        }
        Ok(meta)
    }

    /// A lower bound on the parameters the networks of `self` hold: the
    /// hidden layers of the ensemble's members, `h_f`, the density and the
    /// policy, and a weight per latent dimension in the encoder. The caps
    /// above bound each number; this bounds their product, against what a
    /// file holds.
    fn min_parameters(&self) -> u64 {
        let c = &self.config;
        let nets = self.ensemble_size as u64 + 3;
        let hidden = (c.mlp_layers as u64).saturating_sub(1) * (c.min_width() as u64).pow(2);
        nets * hidden + self.latent_dim as u64
    }
}

pub use crate::common::data::env_for;

/// The small networks in libtorch (what training produced; the kernel
/// versions are exported from these).
#[derive(Debug)]
pub struct TorchNets {
    /// `h_f` of Eq. 1: `[z, a, c] -> delta`.
    pub forward: MlpNet,
    /// `H_f`: `k` members `[z, a, c] -> delta`.
    pub ensemble: MlpNet,
    /// `psi`: `[z, z', c] -> log p(z' | z)`.
    pub density: MlpNet,
    /// `pi`: `[z, z_sub, c] -> a` (tanh).
    pub policy: MlpNet,
}

impl TorchNets {
    fn new(meta: &ModelMeta, vs: &VarStore) -> Self {
        let cfg = &meta.config;
        let (d, a, c) = (meta.latent_dim, meta.action_dim, meta.context_dim);
        let dims = |i: usize, o: usize| mlp_widths(i, cfg.mlp_layers, cfg.mlp_width, o);
        let root = vs.root();
        TorchNets {
            forward: MlpNet::new(
                &(&root / "forward"),
                1,
                &dims(d + a + c, d),
                OutAct::Identity,
            ),
            ensemble: MlpNet::new(
                &(&root / "ensemble"),
                meta.ensemble_size,
                &cfg.ensemble_dims(d + a + c, d),
                OutAct::Identity,
            ),
            density: MlpNet::new(
                &(&root / "density"),
                1,
                &cfg.density_dims(2 * d + c, 1),
                OutAct::Identity,
            ),
            policy: MlpNet::new(&(&root / "policy"), 1, &dims(2 * d + c, a), OutAct::Tanh),
        }
    }

    /// The ensemble and density as the planner's model.
    pub fn latent_model(&self, thresholds: ModelThresholds) -> Result<MlpLatentModel> {
        let members = (0..self.ensemble.members())
            .map(|m| self.ensemble.to_kernel(m))
            .collect::<Result<Vec<_>>>()?;
        Ok(MlpLatentModel::new(
            members,
            self.density.to_kernel(0)?,
            thresholds,
            ForwardOutput::Delta,
        )?)
    }

    fn named_tensors(&self) -> Vec<(String, Tensor)> {
        let mut v = self.forward.named_tensors("forward");
        v.extend(self.ensemble.named_tensors("ensemble"));
        v.extend(self.density.named_tensors("density"));
        v.extend(self.policy.named_tensors("policy"));
        v
    }

    fn activations(&self) -> Vec<(String, String)> {
        let acts = |net: &MlpNet| {
            let n = net_layers(net);
            let mut v = vec!["leaky_relu:0.01".to_string(); n - 1];
            v.push(match net.out_act() {
                OutAct::Identity => "identity".into(),
                OutAct::Tanh => "tanh".into(),
            });
            v.join(",")
        };
        let mut out = vec![
            ("forward.activations".to_string(), acts(&self.forward)),
            ("density.activations".to_string(), acts(&self.density)),
            ("policy.activations".to_string(), acts(&self.policy)),
        ];
        for m in 0..self.ensemble.members() {
            out.push((format!("ensemble.{m}.activations"), acts(&self.ensemble)));
        }
        out
    }
}

fn net_layers(net: &MlpNet) -> usize {
    net.named_tensors("x").len() / 2 / net.members()
}

/// A trained ELAST model: the encoder (and context autoencoder) run in
/// libtorch; the ensemble, density, policy and forward model run in the
/// planner's framework-free kernel. Implements [`LatentModel`].
pub struct LearnedModel {
    meta: ModelMeta,
    encoder: Encoder,
    context_ae: Option<ContextAe>,
    nets: TorchNets,
    latent: MlpLatentModel,
    policy: Mlp,
    forward: Mlp,
    context_codes: Vec<f32>,
    context: Vec<f32>,
    rows: KernelRows,
    /// The CPC-BC goal policy (see `cpc_bc/model.rs`), if trained.
    goal_policy: Option<GoalPolicy>,
}

meta::debug_by_meta!(LearnedModel);

impl LearnedModel {
    pub(crate) fn from_parts(
        meta: ModelMeta,
        encoder: Encoder,
        context_ae: Option<ContextAe>,
        nets: TorchNets,
        latent: MlpLatentModel,
        context_codes: Vec<f32>,
    ) -> Result<Self> {
        let policy = nets.policy.to_kernel(0)?;
        let forward = nets.forward.to_kernel(0)?;
        let context = first_code(&context_codes, meta.context_dim);
        let mut m = LearnedModel {
            meta,
            encoder,
            context_ae,
            nets,
            latent,
            policy,
            forward,
            context_codes,
            context,
            rows: KernelRows::new(),
            goal_policy: None,
        };
        let c = m.context.clone();
        m.set_context(&c)?;
        Ok(m)
    }

    /// The parts a retraining of the small networks starts from: metadata,
    /// encoder, context autoencoder, the networks, the context codes.
    pub(crate) fn into_parts(self) -> (ModelMeta, Encoder, Option<ContextAe>, TorchNets, Vec<f32>) {
        (
            self.meta,
            self.encoder,
            self.context_ae,
            self.nets,
            self.context_codes,
        )
    }

    /// What the model is and where it came from.
    pub fn meta(&self) -> &ModelMeta {
        &self.meta
    }

    /// The libtorch networks (for inspection and for checking the export).
    pub fn torch_nets(&self) -> &TorchNets {
        &self.nets
    }

    /// The libtorch encoder.
    pub fn encoder(&self) -> &Encoder {
        &self.encoder
    }

    /// The context autoencoder (context envs only).
    pub fn context_autoencoder(&self) -> Option<&ContextAe> {
        self.context_ae.as_ref()
    }

    /// The planner's model (ensemble and density in the kernel).
    pub fn latent_model(&self) -> &MlpLatentModel {
        &self.latent
    }

    /// As [`LearnedModel::latent_model`], mutable.
    pub fn latent_model_mut(&mut self) -> &mut MlpLatentModel {
        &mut self.latent
    }

    /// The policy in the kernel (`[z, z_sub, c] -> a`).
    pub fn policy_net(&self) -> &Mlp {
        &self.policy
    }

    /// `h_f` in the kernel (`[z, a, c] -> delta`), for the CEM and BC baselines.
    pub fn forward_net(&self) -> &Mlp {
        &self.forward
    }

    /// The context codes of the training contexts, `[C, dc]` row-major.
    pub fn context_codes(&self) -> &[f32] {
        &self.context_codes
    }

    /// The context vector in force (empty without context).
    pub fn context(&self) -> &[f32] {
        &self.context
    }

    /// Sets the context vector fed to every network.
    pub fn set_context(&mut self, c: &[f32]) -> Result<()> {
        check_context(c, self.meta.context_dim, "model")?;
        self.latent.set_context(c)?;
        self.context.copy_from_slice(c);
        Ok(())
    }

    /// The context code of a scene image (`H * W * 3` bytes, the scene
    /// without the agent) from the context autoencoder.
    pub fn scene_code(&self, scene: &[u8]) -> Result<Vec<f32>> {
        let ae = self.context_ae.as_ref().ok_or_else(|| {
            LearnError::Input(format!(
                "{} has no context; there is no scene code",
                self.meta.env
            ))
        })?;
        scene_code(ae, scene, self.meta.image_size)
    }

    /// The context autoencoder's reconstruction of a scene image (what the
    /// code `c` retains of it), as `H * W * 3` RGB bytes.
    pub fn reconstruct_scene(&self, scene: &[u8]) -> Result<Vec<u8>> {
        let ae = self.context_ae.as_ref().ok_or_else(|| {
            LearnError::Input(format!("{} has no context autoencoder", self.meta.env))
        })?;
        let c = Tensor::from_slice(&self.scene_code(scene)?).unsqueeze(0);
        let img = tch::no_grad(|| ae.decode(&c));
        Ok(tensor_to_vec(&img.squeeze_dim(0).permute([1, 2, 0]))?
            .iter()
            .map(|v| ((v + 1.0) * 127.5).round().clamp(0.0, 255.0) as u8)
            .collect())
    }

    /// Sets the context from a scene image (see [`LearnedModel::scene_code`]).
    pub fn set_scene(&mut self, scene: &[u8]) -> Result<()> {
        let c = self.scene_code(scene)?;
        self.set_context(&c)
    }

    /// Encodes `n` images (`n * H * W * 3` bytes, RGB, row-major, as the
    /// environments render them) under the context in force: `n * latent_dim`.
    pub fn encode(&self, images: &[u8]) -> Result<Vec<f32>> {
        let dc = self.meta.context_dim;
        encode_images(images, self.meta.image_size, self.meta.latent_dim, |x| {
            let c = (dc > 0).then(|| {
                Tensor::from_slice(&self.context)
                    .unsqueeze(0)
                    .expand([x.size()[0], dc as i64], false)
            });
            self.encoder.forward(x, c.as_ref(), Precision::Fp32)
        })
    }

    /// The policy's actions for rows of `z` and subgoals `z_sub` (each `n x
    /// latent_dim`) into `actions` (`n x action_dim`).
    pub fn act(&mut self, z: &[f32], z_sub: &[f32], actions: &mut [f32]) -> Result<()> {
        let (d, a) = (self.meta.latent_dim, self.meta.action_dim);
        let rows = (z, d);
        self.rows.run(
            &self.policy,
            "act",
            rows,
            (z_sub, d),
            &self.context,
            actions,
            a,
        )
    }

    /// `h_f(z, a)` of Eq. 1 (not the ensemble) for rows of `z` and `a`.
    pub fn predict_forward(&mut self, z: &[f32], a: &[f32], next: &mut [f32]) -> Result<()> {
        let (d, da) = (self.meta.latent_dim, self.meta.action_dim);
        let what = "predict_forward";
        self.rows
            .run(&self.forward, what, (z, d), (a, da), &self.context, next, d)?;
        for (o, zi) in next.iter_mut().zip(z) {
            *o += zi;
        }
        Ok(())
    }

    fn goal_dims(&self) -> GoalDims {
        let m = &self.meta;
        GoalDims {
            latent: m.latent_dim,
            context: m.context_dim,
            action: m.action_dim,
            mlp_layers: m.config.mlp_layers,
            mlp_width: m.config.mlp_width,
        }
    }

    /// Whether the checkpoint holds the CPC-BC goal policy.
    pub fn has_goal_policy(&self) -> bool {
        self.goal_policy.is_some()
    }

    /// The CPC-BC goal policy in the kernel (`[z, z_goal, c] -> a`, tanh),
    /// if the checkpoint has one.
    pub fn goal_policy_net(&self) -> Option<&Mlp> {
        self.goal_policy.as_ref().map(GoalPolicy::kernel)
    }

    /// The same policy in libtorch (normalisation folded in).
    pub fn goal_policy_torch(&self) -> Option<&MlpNet> {
        self.goal_policy.as_ref().map(GoalPolicy::torch)
    }

    /// Installs a trained goal policy (`[z, z_goal, c] -> a`, tanh out).
    pub(crate) fn set_goal_policy(&mut self, net: MlpNet) -> Result<()> {
        self.goal_policy = Some(GoalPolicy::new(net, self.goal_dims())?);
        Ok(())
    }

    /// The CPC-BC policy's actions for rows of `z` and goals `z_goal` (each
    /// `n x latent_dim`) under the context in force, into `actions`
    /// (`n x action_dim`).
    pub fn act_goal(&mut self, z: &[f32], z_goal: &[f32], actions: &mut [f32]) -> Result<()> {
        let Some(goal) = self.goal_policy.as_mut() else {
            return Err(LearnError::Input(format!(
                "this {} model has no goal-conditioned (CPC-BC) policy: it was trained before \
                 the `{GOAL_POLICY_PREFIX}` stage existed; train it again",
                self.meta.env
            )));
        };
        goal.act(z, z_goal, &self.context, actions)
    }

    /// Checks that this model fits data of `meta` (env, layout, image size,
    /// action width).
    pub fn check_fits(&self, meta: &DatasetMeta) -> Result<()> {
        let m = &self.meta;
        let mut problems = Vec::new();
        if m.env != meta.env {
            problems.push(format!("trained on env `{}`, not `{}`", m.env, meta.env));
        }
        if m.layout.is_some() && meta.layout.is_some() && m.layout != meta.layout {
            problems.push("trained on another block layout".to_string());
        }
        if m.image_size != meta.image_size {
            problems.push(format!(
                "takes {}x{} images, not {}x{}",
                m.image_size, m.image_size, meta.image_size, meta.image_size
            ));
        }
        if m.action_dim != meta.action_dim {
            problems.push(format!(
                "takes {} action dims, not {}",
                m.action_dim, meta.action_dim
            ));
        }
        if (m.context_dim > 0) != (meta.context_dim > 0) {
            problems.push("context / no-context mismatch".to_string());
        }
        if problems.is_empty() {
            Ok(())
        } else {
            Err(LearnError::Checkpoint {
                path: String::new(),
                problem: problems.join("; "),
            })
        }
    }

    /// Writes the checkpoint (atomically: a temporary file, then a rename).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let bytes = self.to_bytes()?;
        write_atomic(path.as_ref(), &bytes)
    }

    /// The checkpoint as bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let mut tensors = self.encoder.named_tensors("encoder");
        tensors.extend(self.nets.named_tensors());
        if let Some(g) = &self.goal_policy {
            tensors.extend(g.tensors());
        }
        if let Some(ae) = &self.context_ae {
            tensors.extend(checkpoint::context_tensors(
                ae,
                &self.context_codes,
                self.meta.context_dim,
            ));
        }
        let mut meta = self.meta.to_metadata()?;
        meta.extend(self.nets.activations());
        meta.extend(self.goal_policy.as_ref().map(GoalPolicy::activations));
        checkpoint::to_bytes(&tensors, meta)
    }

    /// Reads a checkpoint written by [`LearnedModel::save`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        checkpoint::read_file(path.as_ref(), Self::from_bytes)
    }

    /// Reads a checkpoint and checks that it was trained on `env` with
    /// `image_size` images.
    pub fn load_for(path: impl AsRef<Path>, env: &str, image_size: usize) -> Result<Self> {
        let path = path.as_ref();
        let m = Self::load(path)?;
        checkpoint::check_trained_for(path, (&m.meta.env, m.meta.image_size), env, image_size)?;
        Ok(m)
    }

    /// As [`LearnedModel::load`], from bytes in memory.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let checkpoint::Decoded { metadata, tensors } = checkpoint::from_bytes(bytes)?;
        let meta = ModelMeta::from_metadata(&metadata)?;
        checkpoint::check_holds(bytes.len(), meta.min_parameters())?;
        let vs = VarStore::new(Device::Cpu);
        let root = vs.root();
        let in_file = checkpoint::in_checkpoint;
        let mut encoder = Encoder::new(
            &(&root / "encoder"),
            meta.image_size,
            meta.latent_dim,
            meta.context_dim,
        )?;
        encoder.load("encoder", &tensors).map_err(in_file)?;
        let mut nets = TorchNets::new(&meta, &vs);
        nets.forward.load("forward", &tensors).map_err(in_file)?;
        nets.ensemble.load("ensemble", &tensors).map_err(in_file)?;
        nets.density.load("density", &tensors).map_err(in_file)?;
        nets.policy.load("policy", &tensors).map_err(in_file)?;
        let (context_ae, codes) =
            checkpoint::load_context(&root, meta.image_size, meta.context_dim, &tensors)?;
        let latent = nets.latent_model(meta.thresholds)?;
        let mut model = LearnedModel::from_parts(meta, encoder, context_ae, nets, latent, codes)?;
        model.goal_policy = GoalPolicy::load(&tensors, model.goal_dims()).map_err(in_file)?;
        Ok(model)
    }
}

pub use crate::common::io::write_atomic;

impl LatentModel for LearnedModel {
    fn latent_dim(&self) -> usize {
        self.meta.latent_dim
    }
    fn action_dim(&self) -> usize {
        self.meta.action_dim
    }
    fn thresholds(&self) -> ModelThresholds {
        self.latent.thresholds()
    }
    fn sample_actions(&mut self, rng: &mut ChaCha8Rng, actions: &mut [f32]) {
        self.latent.sample_actions(rng, actions)
    }
    fn expand(
        &mut self,
        z: &[f32],
        a: &[f32],
        next: &mut [f32],
        uncertainty: &mut [f32],
    ) -> std::result::Result<(), ModelError> {
        self.latent.expand(z, a, next, uncertainty)
    }
    fn log_density(
        &mut self,
        z: &[f32],
        z_next: &[f32],
        out: &mut [f32],
    ) -> std::result::Result<(), ModelError> {
        self.latent.log_density(z, z_next, out)
    }
}
