use std::path::PathBuf;

/// Everything that can go wrong in the simulation crate. Messages name the
/// offending file, field or value so that a user can fix their input.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("unknown environment '{name}'; known environments: {known}")]
    UnknownEnv { name: String, known: String },
    #[error("invalid action: {0}")]
    InvalidAction(String),
    #[error("invalid state: {0}")]
    InvalidState(String),
    #[error("layout {source_name}: {message}")]
    Layout {
        source_name: String,
        message: String,
    },
    #[error("buffer of {got} bytes, expected {expected} ({what})")]
    Buffer {
        got: usize,
        expected: usize,
        what: &'static str,
    },
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{0}")]
    Invalid(String),
}

impl SimError {
    pub fn file(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        SimError::File {
            path: path.into(),
            message: message.into(),
        }
    }
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        SimError::Io {
            path: path.into(),
            source,
        }
    }
}
