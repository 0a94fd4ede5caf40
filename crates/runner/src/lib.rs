//! The experiment runner of SPEC §7 and everything a results folder holds.
//!
//! - [`method`]: the methods of Table 1, one file each (what it trains,
//!   where its model lives, its agent), behind the typed [`Method`].
//! - [`layout`]: every path of a results folder and of a run, in one place.
//! - [`data`], [`suites`]: datasets and test suites, made or found.
//! - [`evaluate`]: one method on one suite, in parallel, as a record.
//! - [`inspect`]: the model health report of an ELAST checkpoint.
//! - [`grid`]: the resumable, shardable (env, seed) grid behind
//!   `elast reproduce`.
//! - [`resume`]: what a resumed pair must make again, from the records.
//! - [`report`]: Table 1 (Markdown, CSV, HTML) and every figure.

pub mod data;
pub mod error;
pub mod evaluate;
pub mod grid;
pub mod inspect;
pub mod io;
pub mod layout;
pub mod method;
pub mod provenance;
pub mod report;
pub mod resume;
pub mod suites;

pub use error::{Result, RunError};
pub use evaluate::{CellSpec, ensure_cell, evaluate};
pub use grid::{Event, Grid, Skipped, load_cells, reproduce};
pub use layout::{Results, RunLayout};
pub use method::Method;
