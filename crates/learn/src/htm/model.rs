//! The trained HTM model: checkpoint format and inference.
//!
//! # Checkpoint
//!
//! One safetensors file of f32 tensors, named as the networks' `VarStore`s
//! name them: `cvae.encoder.*`, `cvae.prior.*` (context envs only),
//! `cvae.decoder.*`, `energy.encoder.*`, `energy.w`, `actor.{i}.weight`
//! (`[1, out, in]`) / `.bias`; batch-norm layers store `weight`, `bias`,
//! `running_mean` and `running_var`. Metadata (`elast.*`): kind
//! (`elast-htm-model`), format version, elast version, env, layout, image
//! size, action and latent widths, whether it conditions on a context image,
//! and the training config (JSON). On load the metadata is checked, every
//! tensor the networks need must be present with its shape and finite
//! values, and no other tensor may be.

use std::collections::HashMap;
use std::path::Path;

use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use tch::nn::VarStore;
use tch::{Device, Tensor};

use super::config::HtmConfig;
use super::nets::{Cvae, Energy, ImageNetDims, image_bytes, unit_images};
use crate::common::checkpoint;
use crate::common::inference::image_count;
use crate::common::io::write_atomic;
use crate::common::meta::{self, MetaReader, MetaWriter};
use crate::common::nets::{MlpNet, OutAct, mlp_widths, tensor_to_vec};
use crate::error::{LearnError, Result};

/// File name of the HTM checkpoint in a run's `model/` folder.
pub const HTM_MODEL_FILE: &str = "htm.safetensors";
/// Its training report.
pub const HTM_METRICS_FILE: &str = "htm-metrics.json";
/// `elast.kind` of an HTM checkpoint.
pub const HTM_KIND: &str = "elast-htm-model";
/// `elast.format_version` this crate writes and reads.
pub const HTM_FORMAT: u32 = 1;

/// Images per libtorch call at inference (bounds the activations' memory).
const CHUNK: usize = 250;

/// What an HTM checkpoint says about itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HtmMeta {
    /// Env the training data came from.
    pub env: String,
    /// Block layout (TOML text) of that env, if a block env.
    pub layout: Option<String>,
    /// Image side in pixels.
    pub image_size: usize,
    /// Action width.
    pub action_dim: usize,
    /// Latent width of the CVAE and the energy model.
    pub latent_dim: usize,
    /// Conditions on a context image (the scene without the agent).
    pub context: bool,
    /// Training configuration (architecture included).
    pub config: HtmConfig,
    /// elast version that trained it.
    pub elast_version: String,
}

meta::impl_header!(HtmMeta, HTM_KIND, HTM_FORMAT);

impl HtmMeta {
    fn to_metadata(&self) -> Result<HashMap<String, String>> {
        let mut w = MetaWriter::new(&self.header(), &self.config)?;
        w.put(meta::IMAGE_SIZE, self.image_size)
            .put(meta::ACTION_DIM, self.action_dim)
            .put(meta::LATENT_DIM, self.latent_dim)
            .put(meta::CONTEXT_IMAGE, self.context);
        Ok(w.finish())
    }

    fn from_metadata(m: &HashMap<String, String>) -> Result<Self> {
        let r = MetaReader::open(m, HTM_KIND, HTM_FORMAT, "an HTM checkpoint")?;
        let context = r.boolean(meta::CONTEXT_IMAGE)?;
        let config: HtmConfig = r.config()?;
        config.validate().map_err(config_problem)?;
        let meta = HtmMeta {
            env: r.env()?,
            layout: r.layout(),
            image_size: r.count(meta::IMAGE_SIZE)?,
            action_dim: r.count(meta::ACTION_DIM)?,
            latent_dim: r.count(meta::LATENT_DIM)?,
            context,
            config,
            elast_version: r.elast_version()?,
        };
        // Upper bounds too: the networks are allocated from these numbers
        // before any tensor is compared.
        if !(16..=1024).contains(&meta.image_size)
            || !(1..=64).contains(&meta.action_dim)
            || meta.latent_dim != meta.config.latent_dim
            || meta.config.actor_layers > 64
            || meta.config.actor_width > 4096
        {
            return Err(checkpoint::problem(format!(
                "implausible dims: image {}, action {}, latent {} (config {}), actor {} x {}",
                meta.image_size,
                meta.action_dim,
                meta.latent_dim,
                meta.config.latent_dim,
                meta.config.actor_layers,
                meta.config.actor_width
            )));
        }
        meta.config
            .check_image_size(meta.image_size)
            .map_err(config_problem)?;
        Ok(meta)
    }
}

/// A config the checkpoint holds but this elast rejects, as a checkpoint error.
fn config_problem(e: LearnError) -> LearnError {
    checkpoint::problem(e.to_string())
}

/// The networks of HTM, each in its own `VarStore` (trained separately).
pub(crate) struct HtmNets {
    pub cvae_vs: VarStore,
    pub cvae: Cvae,
    pub energy_vs: VarStore,
    pub energy: Energy,
    pub actor_vs: VarStore,
    pub actor: MlpNet,
}

impl HtmNets {
    /// Fresh (randomly initialised) networks for `meta`.
    pub fn new(meta: &HtmMeta) -> Self {
        let c = &meta.config;
        let dims = ImageNetDims {
            channels: &c.channels,
            image_size: meta.image_size,
            latent: c.latent_dim,
            context: meta.context,
        };
        let cvae_vs = VarStore::new(Device::Cpu);
        let cvae = Cvae::new(&(cvae_vs.root() / "cvae"), dims);
        let energy_vs = VarStore::new(Device::Cpu);
        let energy = Energy::new(&(energy_vs.root() / "energy"), dims);
        let actor_vs = VarStore::new(Device::Cpu);
        let dims = mlp_widths(
            2 * c.latent_dim,
            c.actor_layers,
            c.actor_width,
            meta.action_dim,
        );
        let actor = MlpNet::new(&(actor_vs.root() / "actor"), 1, &dims, OutAct::Tanh);
        HtmNets {
            cvae_vs,
            cvae,
            energy_vs,
            energy,
            actor_vs,
            actor,
        }
    }

    /// Every parameter and statistic by checkpoint name.
    pub fn variables(&self) -> HashMap<String, Tensor> {
        let mut v = self.cvae_vs.variables();
        v.extend(self.energy_vs.variables());
        v.extend(self.actor_vs.variables());
        v
    }
}

/// A trained HTM model: hallucinates observations for a context, embeds
/// observations and samples, scores pairs, and acts towards waypoints.
pub struct HtmModel {
    meta: HtmMeta,
    nets: HtmNets,
    /// The context image in force, `[1, 3, H, W]` in `[0, 1]` (context envs).
    scene: Option<Tensor>,
}

meta::debug_by_meta!(HtmModel);

impl HtmModel {
    pub(crate) fn from_nets(meta: HtmMeta, nets: HtmNets) -> Self {
        HtmModel {
            meta,
            nets,
            scene: None,
        }
    }

    /// What the model is and where it came from.
    pub fn meta(&self) -> &HtmMeta {
        &self.meta
    }

    /// Latent width (of the energy model's embeddings, the actor's inputs).
    pub fn latent_dim(&self) -> usize {
        self.meta.latent_dim
    }

    /// The CVAE (libtorch).
    pub fn cvae(&self) -> &Cvae {
        &self.nets.cvae
    }

    /// The energy model (libtorch).
    pub fn energy(&self) -> &Energy {
        &self.nets.energy
    }

    fn image_count(&self, images: &[u8], what: &str) -> Result<usize> {
        image_count(images, self.meta.image_size).map_err(|e| match e {
            LearnError::Input(m) => LearnError::Input(format!("{what}: {m}")),
            other => other,
        })
    }

    /// Sets the context image (the scene without the agent, `H * W * 3`
    /// bytes) that conditions every network; ignored by models without
    /// context.
    pub fn set_scene(&mut self, scene: &[u8]) -> Result<()> {
        if !self.meta.context {
            return Ok(());
        }
        if self.image_count(scene, "scene image")? != 1 {
            return Err(LearnError::Input(format!(
                "a scene is one {s}x{s} image, got {} bytes",
                scene.len(),
                s = self.meta.image_size
            )));
        }
        self.scene = Some(unit_images(scene, self.meta.image_size)?);
        Ok(())
    }

    fn scene(&self) -> Result<Option<&Tensor>> {
        match (&self.scene, self.meta.context) {
            (_, false) => Ok(None),
            (Some(s), true) => Ok(Some(s)),
            (None, true) => Err(LearnError::Input(format!(
                "{} conditions on the scene: call set_scene first",
                self.meta.env
            ))),
        }
    }

    /// `n` observations hallucinated by the CVAE for the scene in force
    /// (decoded samples of `p(z | c)`, or of `N(0, I)` without context), as
    /// `n * H * W * 3` bytes. The noise comes from `rng`, so the samples are
    /// reproducible whatever the thread.
    pub fn sample_images(&self, n: usize, rng: &mut ChaCha8Rng) -> Result<Vec<u8>> {
        let c = self.scene()?;
        let d = self.meta.latent_dim;
        let mut out = Vec::with_capacity(n * self.meta.image_size.pow(2) * 3);
        let mut left = n;
        while left > 0 {
            let m = left.min(CHUNK);
            let eps: Vec<f32> = (0..m * d).map(|_| StandardNormal.sample(rng)).collect();
            let eps = Tensor::from_slice(&eps).view([m as i64, d as i64]);
            let x = tch::no_grad(|| self.nets.cvae.sample(c, &eps));
            out.extend(image_bytes(&x)?);
            left -= m;
        }
        Ok(out)
    }

    /// The CVAE's reconstructions (decoded posterior means) of images.
    pub fn reconstruct(&self, images: &[u8]) -> Result<Vec<u8>> {
        self.image_count(images, "reconstruct")?;
        let c = self.scene()?;
        let px = self.meta.image_size.pow(2) * 3;
        let mut out = Vec::with_capacity(images.len());
        for chunk in images.chunks(CHUNK * px) {
            let x = unit_images(chunk, self.meta.image_size)?;
            out.extend(image_bytes(&tch::no_grad(|| {
                self.nets.cvae.reconstruct(&x, c)
            }))?);
        }
        Ok(out)
    }

    /// Embeddings of observations (`n * H * W * 3` bytes): the energy
    /// model's latents of their CVAE reconstructions, as in training.
    pub fn embed_observations(&self, images: &[u8]) -> Result<Vec<f32>> {
        let recon = self.reconstruct(images)?;
        self.embed_samples(&recon)
    }

    /// Embeddings of images that already come from the CVAE (hallucinated
    /// samples, reconstructions): the energy model's latents, `n * latent`.
    pub fn embed_samples(&self, images: &[u8]) -> Result<Vec<f32>> {
        self.image_count(images, "embed")?;
        let c = self.scene()?;
        let px = self.meta.image_size.pow(2) * 3;
        let mut out = Vec::with_capacity(images.len() / px * self.meta.latent_dim);
        for chunk in images.chunks(CHUNK * px) {
            let x = unit_images(chunk, self.meta.image_size)?;
            let z = tch::no_grad(|| self.nets.energy.embed(&x, c, false));
            out.extend(tensor_to_vec(&z)?);
        }
        Ok(out)
    }

    fn rows(&self, z: &[f32], what: &str) -> Result<Tensor> {
        let d = self.meta.latent_dim;
        if z.is_empty() || !z.len().is_multiple_of(d) {
            return Err(LearnError::Input(format!(
                "{what}: {} values is not a whole number of {d}-wide latents",
                z.len()
            )));
        }
        if let Some(i) = z.iter().position(|v| !v.is_finite()) {
            return Err(LearnError::Input(format!(
                "{what}: value {i} is not finite"
            )));
        }
        Ok(Tensor::from_slice(z).view([(z.len() / d) as i64, d as i64]))
    }

    /// `S[i, j] = f(from_i, to_j) = to_j^T W from_i` for latents `from`
    /// (`n * latent`) and `to` (`m * latent`): `n * m`, row-major.
    pub fn score_matrix(&self, from: &[f32], to: &[f32]) -> Result<Vec<f32>> {
        let (a, b) = (
            self.rows(from, "scores (from)")?,
            self.rows(to, "scores (to)")?,
        );
        tensor_to_vec(&tch::no_grad(|| self.nets.energy.score_matrix(&a, &b)))
    }

    /// The actor's action from latent `z` towards the waypoint latent `target`.
    pub fn act(&self, z: &[f32], target: &[f32]) -> Result<Vec<f32>> {
        let d = self.meta.latent_dim;
        if z.len() != d || target.len() != d {
            return Err(LearnError::Input(format!(
                "act: latents of {d} values, got {} and {}",
                z.len(),
                target.len()
            )));
        }
        let mut both = z.to_vec();
        both.extend_from_slice(target);
        let x = self.rows(&both, "act")?.view([1, 2 * d as i64]);
        let a = tensor_to_vec(&tch::no_grad(|| self.nets.actor.forward1(&x)))?;
        if let Some(i) = a.iter().position(|v| !v.is_finite()) {
            return Err(LearnError::Input(format!(
                "the actor produced a non-finite action (component {i})"
            )));
        }
        Ok(a)
    }

    /// Writes the checkpoint (atomically: a temporary file, then a rename).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        write_atomic(path.as_ref(), &self.to_bytes()?)
    }

    /// The checkpoint as bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let mut vars: Vec<(String, Tensor)> = self.nets.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        checkpoint::to_bytes(&vars, self.meta.to_metadata()?)
    }

    /// Reads a checkpoint written by [`HtmModel::save`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        checkpoint::read_file(path.as_ref(), Self::from_bytes)
    }

    /// As [`HtmModel::load`], from bytes in memory.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let bad = checkpoint::problem;
        let checkpoint::Decoded { metadata, tensors } = checkpoint::from_bytes(bytes)?;
        let meta = HtmMeta::from_metadata(&metadata)?;
        // The 4x4 convolutions between consecutive channel counts (encoder
        // and decoder) and the actor's hidden layers, at least.
        let c = &meta.config;
        let convs: u64 = c
            .channels
            .windows(2)
            .map(|w| 2 * 16 * w[0] as u64 * w[1] as u64)
            .sum();
        let actor = (c.actor_layers as u64).saturating_sub(1) * (c.actor_width as u64).pow(2);
        checkpoint::check_holds(bytes.len(), convs + actor)?;
        let nets = HtmNets::new(&meta);
        let wanted = nets.variables();
        for (name, src) in &tensors {
            let Some(dst) = wanted.get(name) else {
                return Err(bad(format!(
                    "unexpected tensor `{name}` (not part of an HTM model with this config)"
                )));
            };
            if src.size() != dst.size() {
                return Err(bad(format!(
                    "tensor `{name}` has shape {:?}, this model needs {:?}",
                    src.size(),
                    dst.size()
                )));
            }
            tch::no_grad(|| dst.shallow_clone().copy_(src));
        }
        if tensors.len() != wanted.len() {
            let mut missing: Vec<&String> = wanted
                .keys()
                .filter(|k| !tensors.contains_key(*k))
                .collect();
            missing.sort();
            return Err(bad(format!("missing tensors: {missing:?}")));
        }
        Ok(HtmModel::from_nets(meta, nets))
    }

    /// Reads a checkpoint and checks that it was trained on `env` with
    /// `image_size` images.
    pub fn load_for(path: impl AsRef<Path>, env: &str, image_size: usize) -> Result<Self> {
        let path = path.as_ref();
        let m = Self::load(path)?;
        checkpoint::check_trained_for(path, (&m.meta.env, m.meta.image_size), env, image_size)?;
        Ok(m)
    }
}
