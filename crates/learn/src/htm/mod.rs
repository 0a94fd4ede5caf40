//! # HTM: Hallucinative Topological Memory (Liu et al., 2020), a baseline
//!
//! The HTM row of the paper's Table 1 (A.4.2), reimplemented on our stack
//! after the authors' code (`thanard/hallucinative-topological-memory`):
//!
//! - a **conditional VAE** on images ([`nets::Cvae`]): encoder `q(z | x, c)`
//!   of 4x4 stride-2 convolutions with batch norm and LeakyReLU(0.1) to the
//!   mean and log-variance of a 100-wide latent (the context image joins the
//!   observation as three more input channels); a prior network `p(z | c)` of
//!   the same design on the context image (the unit Gaussian for envs without
//!   context); a decoder of transposed convolutions to a sigmoid image. Loss:
//!   summed binary cross-entropy + `beta` (10) x `KL(q(z|x,c) || p(z|c))`.
//! - a **contrastive energy model** ([`nets::Energy`]): a copy of the
//!   encoder (initialised from the trained CVAE's) and a bilinear score
//!   `f(o, o') = z'^T W z`, trained by InfoNCE with positives one step apart
//!   and negatives of the same context: CVAE samples, and (half of them, the
//!   authors' `use_o_neg` option) reconstructions of random frames, without
//!   which the task is solved by telling samples from real frames
//!   ([`HtmConfig::real_negative_fraction`]). As in the
//!   authors' code, the energy model sees images *through the CVAE*: data
//!   frames as their reconstructions (decoded posterior means) and negatives
//!   as decoded prior samples, so that it cannot tell positives from
//!   negatives by the look of generated images, and at test time the
//!   hallucinated samples and the observations come from the same decoder.
//! - an **actor** `(z, z_waypoint) -> a` (4 x 64 LeakyReLU MLP, tanh out) on
//!   the energy model's latents of consecutive frames `(o_t, o_{t+1}) -> a_t`.
//! - **planning** ([`graph`]): sample 500 observations from the CVAE for the
//!   test context, embed them, connect every ordered pair `(i, j)` with
//!   weight `sum_k exp(f(o_i, o_k) - f(o_i, o_j))` (the inverse softmax),
//!   localise start and goal at their best-scoring samples, Dijkstra.
//!
//! [`train_htm`] trains the three networks on an `elast_sim` dataset and
//! returns an [`HtmModel`] (one safetensors checkpoint, metadata checked on
//! load); [`train_htm_to_dir`] also writes `htm-metrics.json`.
//!
//! ## Our additions
//!
//! Two changes against posterior collapse, which on our images (the agent
//! covers under 1% of the pixels) otherwise wins at `beta` = 10: a KL
//! warm-up ([`HtmConfig::kl_hold_steps`]), and a learned per-pixel output
//! bias starting at the mean training image ([`nets::Decoder`]); the
//! encoders' log-variance heads start at -6. The actor is an MLP on frozen
//! energy latents rather than the authors' fine-tuned encoder copy.
//!
//! ## Compute
//!
//! Channels `[16, 32, 64, 128, 256]` (64 -> 2 x 2 pixels), about as many
//! multiply-adds per image as ELAST's encoder; the authors' `[32 .. 512]`
//! costs 4x more, which the 2-core budget (full preset within ~10 minutes
//! on 25,000 frames) does not allow. See [`HtmConfig`] for the schedules and
//! the measured times.

mod config;
pub mod graph;
pub mod model;
pub mod nets;
pub mod train;

pub use config::HtmConfig;

pub use graph::{HtmPlan, MemoryGraph, plan_path};
pub use model::{HTM_METRICS_FILE, HTM_MODEL_FILE, HtmMeta, HtmModel};
pub use train::{HtmReport, HtmTrained, train_htm, train_htm_to_dir};

/// Observations hallucinated per planning query (the paper's A.4.2: 500).
pub const PLAN_SAMPLES: usize = 500;
