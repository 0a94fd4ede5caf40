//! Environments by name.

use std::path::Path;

use crate::arm::PlanarRobotEnv;
use crate::block::BlockEnv;
use crate::cable::CableEnv;
use crate::layout::BlockLayout;
use crate::{Env, SimError};

pub const ENV_NAMES: [&str; 5] = [
    "block-s",
    "block-asym",
    "block-param",
    "planar-robot",
    "cable",
];

/// The image side, in pixels, of every observation the paper uses (64 x 64 RGB).
pub const DEFAULT_RESOLUTION: usize = 64;

/// Build an environment by name. `layout` replaces the built-in layout of a
/// block env (any name then works, the layout file's `name` is used).
pub fn make_env(
    name: &str,
    layout: Option<&Path>,
    resolution: usize,
) -> Result<Box<dyn Env>, SimError> {
    if let Some(path) = layout {
        let layout = BlockLayout::from_file(path)?;
        if !(name.starts_with("block") || name == layout.name) {
            return Err(SimError::Invalid(format!(
                "--layout describes a block world; env '{name}' is not a block env"
            )));
        }
        return Ok(Box::new(BlockEnv::new(layout, resolution)?));
    }
    match name {
        "planar-robot" => Ok(Box::new(PlanarRobotEnv::new(resolution)?)),
        "cable" => Ok(Box::new(CableEnv::new(resolution)?)),
        _ => match BlockLayout::builtin(name) {
            Some(layout) => Ok(Box::new(BlockEnv::new(layout, resolution)?)),
            None => Err(SimError::UnknownEnv {
                name: name.to_string(),
                known: ENV_NAMES.join(", "),
            }),
        },
    }
}
