//! A world: a built-in env, or a block world of the user's own layout. It is
//! what every artifact (dataset, suite, checkpoint, run folder, cell) is
//! keyed by, so that a custom world's results never pass for a built-in
//! env's: a custom layout carries a name of its own (a built-in name only
//! for that env's own layout, [`BlockLayout::from_file`]) and its hash.

use std::path::Path;

use crate::layout::BlockLayout;
use crate::registry::{EnvKind, make_env};
use crate::{Env, SimError};

#[derive(Debug, Clone, PartialEq)]
pub struct World {
    name: String,
    /// A custom layout; `None` for a built-in env (even when its embedded
    /// layout was read from a file) and for an external one.
    layout: Option<BlockLayout>,
    /// An env elast has no simulator for (a dataset collected from Python,
    /// `elast.collect`): named [`EXTERNAL_PREFIX`]`<id>`.
    external: bool,
}

/// The name prefix of an external env's datasets and models, e.g.
/// `gym:gym_pusht/PushT-v0`: data elast can train on but not simulate.
pub const EXTERNAL_PREFIX: &str = "gym:";

impl World {
    /// A built-in env by name.
    pub fn builtin(name: &str) -> Result<World, SimError> {
        if EnvKind::from_name(name).is_none() {
            return Err(SimError::UnknownEnv {
                name: name.to_string(),
                known: crate::ENV_NAMES.join(", "),
            });
        }
        Ok(World {
            name: name.to_string(),
            layout: None,
            external: false,
        })
    }

    /// An env elast cannot simulate, by its id (e.g. a Gymnasium id); its
    /// name is the id behind [`EXTERNAL_PREFIX`].
    pub fn external(id: &str) -> Result<World, SimError> {
        let id = id.strip_prefix(EXTERNAL_PREFIX).unwrap_or(id);
        if id.is_empty() || id.chars().any(|c| c.is_control()) {
            return Err(SimError::Invalid(format!(
                "external env id '{id}': must be non-empty printable text"
            )));
        }
        Ok(World {
            name: format!("{EXTERNAL_PREFIX}{id}"),
            layout: None,
            external: true,
        })
    }

    /// The world a command names: `env` (a built-in name) or, with a layout
    /// file, the layout's world, named by the layout. `env` may then be left
    /// out or must be that name.
    pub fn resolve(env: Option<&str>, layout: Option<&Path>) -> Result<World, SimError> {
        let Some(path) = layout else {
            return match env {
                Some(e) if e.starts_with(EXTERNAL_PREFIX) => World::external(e),
                e => World::builtin(e.unwrap_or("block-s")),
            };
        };
        let parsed = BlockLayout::from_file(path)?;
        if let Some(e) = env.filter(|e| *e != parsed.name) {
            return Err(SimError::Invalid(format!(
                "--env {e} --layout {}: the layout's world is named '{}' (field 'name'); \
                 with --layout the env is the layout's name: leave --env out or pass --env {}",
                path.display(),
                parsed.name,
                parsed.name
            )));
        }
        Ok(World::of_layout(parsed))
    }

    /// The world of a layout: a built-in env when it is that env's own
    /// embedded layout, a custom world otherwise.
    pub fn of_layout(layout: BlockLayout) -> World {
        let name = layout.name.clone();
        let layout = match BlockLayout::builtin(&name) {
            Some(b) if b == layout => None,
            _ => Some(layout),
        };
        World {
            name,
            layout,
            external: false,
        }
    }

    /// The world a dataset or checkpoint records: its env name and its
    /// block layout's text, if any.
    pub fn from_record(env: &str, layout_text: Option<&str>) -> Result<World, SimError> {
        match layout_text {
            Some(text) => {
                let layout = BlockLayout::parse(text, &format!("the recorded layout of '{env}'"))?;
                if layout.name != env {
                    return Err(SimError::Invalid(format!(
                        "the record names env '{env}' but holds the layout of '{}'",
                        layout.name
                    )));
                }
                let world = World::of_layout(layout);
                if world.is_custom() && EnvKind::from_name(env).is_some() {
                    return Err(SimError::Invalid(format!(
                        "the record names the built-in env '{env}' but holds a changed layout of it"
                    )));
                }
                Ok(world)
            }
            None if env.starts_with(EXTERNAL_PREFIX) => World::external(env),
            None => World::builtin(env),
        }
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The custom layout, if any.
    pub fn layout(&self) -> Option<&BlockLayout> {
        self.layout.as_ref()
    }

    /// The custom layout's hash ([`BlockLayout::hash`]); `None` for a
    /// built-in env.
    pub fn layout_hash(&self) -> Option<String> {
        self.layout.as_ref().map(BlockLayout::hash)
    }

    pub fn is_custom(&self) -> bool {
        self.layout.is_some()
    }

    /// An env without a simulator in elast ([`World::external`]).
    pub fn is_external(&self) -> bool {
        self.external
    }

    /// The name its files go under: the env's, for a custom world the
    /// layout's name and the first 8 digits of its hash, for an external
    /// env its name with every character but letters, digits, `-` and `_`
    /// replaced by `-`.
    pub fn key(&self) -> String {
        if self.external {
            return self
                .name
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                        c
                    } else {
                        '-'
                    }
                })
                .collect();
        }
        crate::testcases::keyed_suite_name(&self.name, None, self.layout_hash().as_deref())
    }

    /// A fresh env of this world at `resolution` pixels.
    pub fn make(&self, resolution: usize) -> Result<Box<dyn Env>, SimError> {
        if self.external {
            return Err(SimError::Invalid(format!(
                "{} is an external env: elast has no simulator for it (run it from Python)",
                self.name
            )));
        }
        match &self.layout {
            Some(l) => Ok(Box::new(crate::block::BlockEnv::new(
                l.clone(),
                resolution,
            )?)),
            None => make_env(&self.name, None, resolution),
        }
    }

    /// The layout text a dataset records: the custom layout's, or the
    /// built-in block env's embedded file (`None` for the arm and cable).
    pub fn layout_text(&self) -> Result<Option<String>, SimError> {
        match &self.layout {
            Some(l) => toml::to_string(l).map(Some).map_err(|e| {
                SimError::Invalid(format!("writing the layout of {}: {e}", self.name))
            }),
            None => Ok(BlockLayout::builtin_text(&self.name).map(str::to_string)),
        }
    }
}

impl std::fmt::Display for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.layout_hash() {
            Some(h) => write!(f, "{} (custom layout {})", self.name, &h[..h.len().min(8)]),
            None => f.write_str(&self.name),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_builtin_layout_is_the_builtin_world_and_an_edited_one_is_keyed() {
        let s = BlockLayout::builtin("block-s").unwrap();
        assert_eq!(
            World::of_layout(s.clone()),
            World::builtin("block-s").unwrap()
        );
        let mut edited = s;
        edited.name = "longer-s".into();
        edited.max_steps = 120;
        let w = World::of_layout(edited);
        assert!(w.is_custom());
        assert!(w.key().starts_with("longer-s-layout-"), "{}", w.key());
        let text = w.layout_text().unwrap().unwrap();
        assert_eq!(World::from_record("longer-s", Some(&text)).unwrap(), w);
        let e = World::from_record("block-s", Some(&text))
            .unwrap_err()
            .to_string();
        assert!(e.contains("longer-s"), "{e}");
        assert!(World::builtin("block-x").is_err());
    }

    #[test]
    fn an_external_env_is_named_by_prefix_and_has_no_simulator() {
        let w = World::external("gym_pusht/PushT-v0").unwrap();
        assert_eq!(w.name(), "gym:gym_pusht/PushT-v0");
        assert_eq!(World::from_record(w.name(), None).unwrap(), w);
        assert!(w.is_external() && !w.is_custom());
        assert_eq!(w.key(), "gym-gym_pusht-PushT-v0");
        let e = w.make(64).err().unwrap().to_string();
        assert!(e.contains("no simulator"), "{e}");
        assert!(World::external("").is_err());
    }
}
