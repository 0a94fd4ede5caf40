//! Simulated 2-D top-down visual control environments for ELAST.
//!
//! Five tasks of the paper (SPEC §2): `block-s`, `block-asym`, `block-param`,
//! `planar-robot` and `cable`, all rendered to anti-aliased RGB images of the
//! workspace `[-1, 1]^2`. Besides the environments this crate makes the
//! random-interaction datasets (`.npz`), the fixed test cases with their
//! solvability witnesses, and an oracle planner on the true state.
//!
//! The crate holds no learning code: it is what training and evaluation stand on.

pub mod arm;
pub mod block;
pub mod cable;
pub mod dataset;
mod draft;
pub mod env;
mod error;
pub mod hash;
pub mod io;
pub mod layout;
pub mod limits;
pub mod npz;
pub mod oracle;
pub mod registry;
pub mod render;
pub mod seed;
mod slide;
pub mod testcases;
pub mod world;

pub use env::{ContextParams, Env, StepInfo, sanitize_action};
pub use error::SimError;
pub use registry::{DEFAULT_RESOLUTION, ENV_NAMES, EnvKind, make_env};
pub use world::World;

/// Crate version, recorded in dataset and test-case metadata.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
