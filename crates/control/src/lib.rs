//! Control (paper Fig. 1c): the [`Agent`] interface every method acts
//! through, the agents built on the planners ([`agents`]), the episode loop
//! ([`run_episode`]), and the true model.
//!
//! [`TrueModel`] presents an environment's true dynamics as a planner
//! [`elast_plan::LatentModel`]: the "latent" is (an embedding of) the true
//! state, the expansion is a simulator step, the uncertainty is zero and the
//! transition density is the env's one-step reachability test. The same
//! planner code then runs on the learned models and on the truth.

pub mod agent;
pub mod agents;
pub mod episode;
pub mod true_model;

pub use agent::{Agent, AgentError, Decision, Encoder, EpisodeSetup, Observation, TargetPolicy};
pub use episode::{EpisodeRecord, EpisodeStart, EpisodeTrace, run_episode};
pub use true_model::{StateEmbedding, TrueModel};
