//! ELAST planner (in progress).
mod config;
mod fenwick;
mod grid;
pub mod mlp;
mod model;
mod planner;

pub use config::{ConfigError, EffectiveThresholds, PlannerConfig, Termination};
pub use model::{LatentModel, ModelError, ModelThresholds, dist, dist2};
pub use planner::{PlanError, PlanResult, PlanStats, Planner, StopReason, Tree};
