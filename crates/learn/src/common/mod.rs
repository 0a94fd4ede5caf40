//! What every method of this crate (ELAST, CPC-BC, Visual-BC, HTM) shares:
//! the stage runner, named random streams, metrics, the networks' layers,
//! the dataset helpers and the checkpoint container with its one metadata
//! schema.

pub(crate) mod checkpoint;
pub mod config;
pub mod data;
pub(crate) mod inference;
pub mod io;
pub mod memory;
pub(crate) mod meta;
pub mod metrics;
pub mod nets;
pub(crate) mod seed;
pub mod stage;
