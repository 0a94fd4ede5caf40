//! The CPC-BC baseline (paper Table 1, A.4.3): a goal-conditioned policy on
//! ELAST's frozen latents, trained after ELAST's networks and stored in the
//! ELAST checkpoint. Its configuration is `TrainConfig::bc_policy`.

pub mod model;
pub mod train;
