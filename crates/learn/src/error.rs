//! Errors of the learning crate.

/// Everything that can go wrong while training, saving, loading or running a
/// learned model. File and data problems are errors, never panics.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    /// libtorch refused an operation (shapes, kinds, out of memory).
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A checkpoint is unreadable, incomplete or does not fit what it is loaded for.
    #[error("checkpoint{}: {problem}", located(path))]
    Checkpoint {
        /// The file (or `<memory>`).
        path: String,
        /// What is wrong.
        problem: String,
    },
    /// The dataset cannot be trained on (too small, inconsistent).
    #[error("dataset: {0}")]
    Data(String),
    /// A configuration value is out of range.
    #[error("config: {0}")]
    Config(String),
    /// The encoder converged to the collapsed solution (all latents alike).
    #[error("the encoder collapsed: {0}")]
    Collapsed(String),
    /// An input to a learned model had the wrong size or values.
    #[error("input: {0}")]
    Input(String),
    /// Simulation crate (making scenes for the context autoencoder).
    #[error(transparent)]
    Sim(#[from] elast_sim::SimError),
    /// The planner's MLP kernel refused the exported weights.
    #[error(transparent)]
    Mlp(#[from] elast_plan::mlp::MlpError),
    /// The planner's latent model refused the exported networks.
    #[error(transparent)]
    MlpModel(#[from] elast_plan::MlpModelError),
}

impl LearnError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        LearnError::Io {
            path: path.display().to_string(),
            source,
        }
    }
}

/// Result alias of this crate.
pub type Result<T, E = LearnError> = std::result::Result<T, E>;

/// " PATH" for a checkpoint read from a file; nothing for one decoded
/// from memory, whose caller names the file.
fn located(path: &str) -> String {
    if path == crate::common::checkpoint::IN_MEMORY {
        String::new()
    } else {
        format!(" {path}")
    }
}
