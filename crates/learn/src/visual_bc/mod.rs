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

mod config;
mod model;
mod train;

pub use config::VisualBcConfig;
pub use model::{VISUAL_BC_KIND, VISUAL_BC_VERSION, VisualBcMeta, VisualBcModel};
pub use train::{VisualBcReport, VisualBcTrained, train_visual_bc, train_visual_bc_to_dir};
