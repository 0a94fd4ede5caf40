//! Environments by name.

use std::path::Path;

use crate::arm::PlanarRobotEnv;
use crate::block::BlockEnv;
use crate::cable::CableEnv;
use crate::layout::BlockLayout;
use crate::world::World;
use crate::{Env, SimError};

/// The built-in environments. Their names are parsed here and nowhere else
/// ([`EnvKind::from_name`]); a custom block layout may carry any other name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EnvKind {
    BlockS,
    BlockAsym,
    BlockParam,
    PlanarRobot,
    Cable,
}

impl EnvKind {
    /// Every built-in env, in Table 1's column order.
    pub const ALL: [EnvKind; 5] = [
        EnvKind::BlockS,
        EnvKind::BlockAsym,
        EnvKind::BlockParam,
        EnvKind::PlanarRobot,
        EnvKind::Cable,
    ];

    pub fn name(self) -> &'static str {
        match self {
            EnvKind::BlockS => "block-s",
            EnvKind::BlockAsym => "block-asym",
            EnvKind::BlockParam => "block-param",
            EnvKind::PlanarRobot => "planar-robot",
            EnvKind::Cable => "cable",
        }
    }

    /// The built-in env of this name, if there is one.
    pub fn from_name(name: &str) -> Option<EnvKind> {
        EnvKind::ALL.into_iter().find(|k| k.name() == name)
    }
}

impl std::fmt::Display for EnvKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The names of the built-in envs ([`EnvKind::ALL`]'s).
pub const ENV_NAMES: [&str; 5] = [
    "block-s",
    "block-asym",
    "block-param",
    "planar-robot",
    "cable",
];

/// The image side, in pixels, of every observation the paper uses (64 x 64 RGB).
pub const DEFAULT_RESOLUTION: usize = 64;

/// Build an environment by name. With `layout` (a block-world TOML file)
/// the env is the layout's world and `name` must be the layout's name
/// ([`World::resolve`]).
pub fn make_env(
    name: &str,
    layout: Option<&Path>,
    resolution: usize,
) -> Result<Box<dyn Env>, SimError> {
    if layout.is_some() {
        return World::resolve(Some(name), layout)?.make(resolution);
    }
    let unknown = || SimError::UnknownEnv {
        name: name.to_string(),
        known: ENV_NAMES.join(", "),
    };
    match EnvKind::from_name(name).ok_or_else(unknown)? {
        EnvKind::PlanarRobot => Ok(Box::new(PlanarRobotEnv::new(resolution)?)),
        EnvKind::Cable => Ok(Box::new(CableEnv::new(resolution)?)),
        block => {
            let layout = BlockLayout::builtin(block.name()).ok_or_else(unknown)?;
            Ok(Box::new(BlockEnv::new(layout, resolution)?))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn env_names_are_the_kinds_names() {
        assert_eq!(EnvKind::ALL.map(EnvKind::name), ENV_NAMES);
        for k in EnvKind::ALL {
            assert_eq!(EnvKind::from_name(k.name()), Some(k));
        }
        assert_eq!(EnvKind::from_name("block-x"), None);
    }
}
