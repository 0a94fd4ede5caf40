//! The runner's error: every failure keeps its typed source, and says which
//! file, method or flag it concerns.

use std::path::PathBuf;

use elast_control::AgentError;
use elast_learn::LearnError;
use elast_plan::{ConfigError, PlanError};
use elast_sim::SimError;

use crate::method::id::{Method, UnknownMethod};

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Learn(#[from] LearnError),
    #[error("planner settings: {0}")]
    PlannerConfig(#[from] ConfigError),
    #[error("planner: {0}")]
    Plan(#[from] PlanError),
    #[error("{method} on case {case}: {source}")]
    Episode {
        method: Method,
        case: usize,
        #[source]
        source: AgentError,
    },
    #[error("{method}: {source}")]
    Agent {
        method: Method,
        #[source]
        source: AgentError,
    },
    #[error("{}: {source}", path.display())]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("{}: holds {found}; expected {expected} (delete it to regenerate)", path.display())]
    SuiteMismatch {
        path: PathBuf,
        found: String,
        expected: String,
    },
    #[error("method {method} needs its trained model")]
    MissingModel { method: Method },
    #[error("{method} with {}: {source}", path.display())]
    Load {
        method: Method,
        path: PathBuf,
        #[source]
        source: Box<RunError>,
    },
    #[error("latent model: {0}")]
    LatentModel(elast_plan::ModelError),
    #[error(transparent)]
    UnknownMethod(#[from] UnknownMethod),
    /// plotters' error (generic over its backend; kept as its text).
    #[error("plot: {0}")]
    Plot(String),
    #[error("isomap: {0}")]
    Isomap(#[from] crate::report::isomap::IsomapError),
    #[error("an evaluation worker failed to start (its error was reported first)")]
    WorkerFailed,
    /// A request the runner refuses (bad shard, empty dataset size, ...).
    #[error("{0}")]
    Invalid(String),
}

pub type Result<T> = std::result::Result<T, RunError>;
