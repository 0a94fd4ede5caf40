//! ELAST itself (SPEC §3): its configuration, the learned model with its
//! checkpoint, the frozen latents the small networks train on, and the
//! training pipeline.

pub mod config;
pub(crate) mod latents;
pub mod model;
pub mod train;
