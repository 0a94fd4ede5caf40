//! Block-world layouts as data: walls, stream regions and the context wall.
//!
//! The built-in layouts are TOML files embedded in the binary; a user can write
//! their own and pass it with `--layout my.toml`. Every validation error names
//! the field and the value.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::SimError;

/// An axis-aligned box, `min` and `max` corners in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Aabb {
    pub min: [f32; 2],
    pub max: [f32; 2],
}

impl Aabb {
    pub fn contains(&self, p: [f32; 2]) -> bool {
        p[0] >= self.min[0] && p[0] <= self.max[0] && p[1] >= self.min[1] && p[1] <= self.max[1]
    }
    /// Do the open interiors of two boxes intersect?
    pub fn overlaps(&self, other: &Aabb) -> bool {
        self.min[0] < other.max[0]
            && other.min[0] < self.max[0]
            && self.min[1] < other.max[1]
            && other.min[1] < self.max[1]
    }
}

/// A region where every step adds a fixed displacement to the agent's motion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stream {
    pub min: [f32; 2],
    pub max: [f32; 2],
    pub displacement: [f32; 2],
}

impl Stream {
    pub fn region(&self) -> Aabb {
        Aabb {
            min: self.min,
            max: self.max,
        }
    }
}

/// The context-dependent vertical wall of `block-param`: its width is fixed,
/// height and centre are drawn per context from these ranges.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamWall {
    pub width: f32,
    pub height: [f32; 2],
    pub center_x: [f32; 2],
    pub center_y: [f32; 2],
}

fn default_agent_size() -> f32 {
    0.16
}
fn default_step_scale() -> f32 {
    0.1
}

/// A block-world layout. The workspace boundary `[-1, 1]^2` is always a wall.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlockLayout {
    pub name: String,
    pub max_steps: usize,
    pub latent_dim: usize,
    #[serde(default = "default_agent_size")]
    pub agent_size: f32,
    #[serde(default = "default_step_scale")]
    pub step_scale: f32,
    #[serde(default)]
    pub walls: Vec<Aabb>,
    #[serde(default)]
    pub streams: Vec<Stream>,
    #[serde(default)]
    pub param_wall: Option<ParamWall>,
}

const BUILTIN: [(&str, &str); 3] = [
    ("block-s", include_str!("../layouts/block-s.toml")),
    ("block-asym", include_str!("../layouts/block-asym.toml")),
    ("block-param", include_str!("../layouts/block-param.toml")),
];

impl BlockLayout {
    /// One of the embedded layouts by env name.
    pub fn builtin(name: &str) -> Option<BlockLayout> {
        let (_, text) = BUILTIN.iter().find(|(n, _)| *n == name)?;
        // The embedded files are checked by a unit test, so this cannot fail
        // in a released binary; still, report rather than panic.
        BlockLayout::parse(text, &format!("<builtin {name}>")).ok()
    }

    pub fn builtin_text(name: &str) -> Option<&'static str> {
        BUILTIN.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
    }

    /// A user's layout file. It may not take a built-in env's name unless
    /// it is that env's layout: test cases and results are filed by name,
    /// and a built-in run would pick up the custom world's.
    /// The layout's identity: a hash of its parsed content (so comments and
    /// formatting do not count), the key of its test cases and results.
    pub fn hash(&self) -> String {
        crate::hash::hash_bytes(serde_json::to_string(self).unwrap_or_default().as_bytes())
    }

    pub fn from_file(path: &Path) -> Result<BlockLayout, SimError> {
        let text = std::fs::read_to_string(path).map_err(|e| SimError::io(path, e))?;
        let layout = BlockLayout::parse(&text, &path.display().to_string())?;
        if crate::ENV_NAMES.contains(&layout.name.as_str())
            && BlockLayout::builtin(&layout.name).as_ref() != Some(&layout)
        {
            return Err(SimError::Layout {
                source_name: path.display().to_string(),
                message: format!(
                    "field 'name' = '{}' is a built-in env's name; give a changed world a name of its own",
                    layout.name
                ),
            });
        }
        Ok(layout)
    }

    /// Parse and validate; `source_name` appears in error messages.
    pub fn parse(text: &str, source_name: &str) -> Result<BlockLayout, SimError> {
        let err = |message: String| SimError::Layout {
            source_name: source_name.to_string(),
            message,
        };
        let layout: BlockLayout = toml::from_str(text).map_err(|e| err(e.to_string()))?;
        layout.validate().map_err(err)?;
        Ok(layout)
    }

    fn validate(&self) -> Result<(), String> {
        // The name becomes a folder and file name: keep it to a safe alphabet.
        let name_ok = !self.name.is_empty()
            && self.name.len() <= 64
            && !self.name.starts_with('.')
            && self
                .name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_' || b == b'.');
        if !name_ok {
            return Err(format!(
                "field 'name' = {:?}: a world's name is 1 to 64 letters, digits, '-', '_' or '.', \
                 not starting with '.' (it names folders and files)",
                self.name
            ));
        }
        let finite = |v: f32| v.is_finite();
        if !(finite(self.agent_size) && self.agent_size > 0.0 && self.agent_size < 1.0) {
            return Err(format!(
                "field 'agent_size' = {} must be in (0, 1)",
                self.agent_size
            ));
        }
        if !(finite(self.step_scale) && self.step_scale > 0.0 && self.step_scale < 1.0) {
            return Err(format!(
                "field 'step_scale' = {} must be in (0, 1)",
                self.step_scale
            ));
        }
        if self.max_steps == 0 {
            return Err("field 'max_steps' = 0 must be positive".into());
        }
        if self.latent_dim == 0 {
            return Err("field 'latent_dim' = 0 must be positive".into());
        }
        let check_box = |field: String, min: [f32; 2], max: [f32; 2]| -> Result<(), String> {
            for k in 0..2 {
                if !(finite(min[k]) && finite(max[k])) {
                    return Err(format!(
                        "{field}: non-finite coordinate in min {min:?} / max {max:?}"
                    ));
                }
                if min[k] >= max[k] {
                    return Err(format!(
                        "{field}: min {min:?} must be below max {max:?} on every axis"
                    ));
                }
                if min[k] < -1.0 || max[k] > 1.0 {
                    return Err(format!(
                        "{field}: min {min:?} / max {max:?} leave the workspace [-1, 1]^2"
                    ));
                }
            }
            Ok(())
        };
        for (i, w) in self.walls.iter().enumerate() {
            check_box(format!("walls[{i}]"), w.min, w.max)?;
        }
        for (i, s) in self.streams.iter().enumerate() {
            check_box(format!("streams[{i}]"), s.min, s.max)?;
            if !s.displacement.iter().all(|v| v.is_finite()) {
                return Err(format!(
                    "streams[{i}].displacement = {:?} must be finite",
                    s.displacement
                ));
            }
        }
        if let Some(p) = &self.param_wall {
            if !(finite(p.width) && p.width > 0.0 && p.width < 2.0) {
                return Err(format!("param_wall.width = {} must be in (0, 2)", p.width));
            }
            for (field, r) in [
                ("height", p.height),
                ("center_x", p.center_x),
                ("center_y", p.center_y),
            ] {
                if !(finite(r[0]) && finite(r[1]) && r[0] <= r[1]) {
                    return Err(format!(
                        "param_wall.{field} = {r:?} must be a finite range [low, high]"
                    ));
                }
            }
            if p.height[0] <= 0.0 || p.height[1] > 2.0 {
                return Err(format!(
                    "param_wall.height = {:?} must lie in (0, 2]",
                    p.height
                ));
            }
            // The wall, at every extreme of its ranges, inside the workspace.
            let (hw, hh) = (p.width / 2.0, p.height[1] / 2.0);
            if p.center_x[0] - hw < -1.0 || p.center_x[1] + hw > 1.0 {
                return Err(format!(
                    "param_wall.center_x = {:?} with width {} puts the wall outside [-1, 1]",
                    p.center_x, p.width
                ));
            }
            if p.center_y[0] - hh < -1.0 || p.center_y[1] + hh > 1.0 {
                return Err(format!(
                    "param_wall.center_y = {:?} with height up to {} puts the wall outside [-1, 1]",
                    p.center_y, p.height[1]
                ));
            }
        }
        // A layout must leave room for the agent, whatever the context.
        if !self.has_free_space(&self.walls) {
            return Err("the walls leave no free space for the agent".into());
        }
        if let Some(p) = &self.param_wall {
            for (h, cx, cy) in corners(p) {
                let mut walls = self.walls.clone();
                walls.push(Aabb {
                    min: [cx - p.width / 2.0, cy - h / 2.0],
                    max: [cx + p.width / 2.0, cy + h / 2.0],
                });
                if !self.has_free_space(&walls) {
                    return Err(format!(
                        "with the param wall of height {h} at ({cx}, {cy}) the walls leave no free space for the agent"
                    ));
                }
            }
        }
        Ok(())
    }

    /// Is there a free agent position on a 41x41 grid among `walls`?
    fn has_free_space(&self, walls: &[Aabb]) -> bool {
        let half = self.agent_size / 2.0;
        (0..41 * 41).any(|i| {
            let p = [
                -1.0 + half + (2.0 - 2.0 * half) * (i % 41) as f32 / 40.0,
                -1.0 + half + (2.0 - 2.0 * half) * (i / 41) as f32 / 40.0,
            ];
            let b = Aabb {
                min: [p[0] - half, p[1] - half],
                max: [p[0] + half, p[1] + half],
            };
            !walls.iter().any(|w| w.overlaps(&b))
        })
    }
}

/// The param wall's `(height, centre_x, centre_y)` at the ends of its
/// ranges: the largest walls and their extreme places.
fn corners(p: &ParamWall) -> impl Iterator<Item = (f32, f32, f32)> + '_ {
    (0..4).map(move |i| (p.height[1], p.center_x[i & 1], p.center_y[(i >> 1) & 1]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_parse() {
        for (name, _) in BUILTIN {
            let l = BlockLayout::builtin(name).expect(name);
            assert_eq!(l.name, name);
        }
    }

    #[test]
    fn the_hash_is_the_content_not_the_formatting() {
        let text = BlockLayout::builtin_text("block-s").expect("block-s");
        let a = BlockLayout::parse(text, "a.toml").expect("parse");
        let commented = format!("# my copy\n\n{text}\n# end\n");
        let b = BlockLayout::parse(&commented, "b.toml").expect("parse");
        assert_eq!(a.hash(), b.hash());
        let longer = text.replacen("max_steps = 100", "max_steps = 101", 1);
        let c = BlockLayout::parse(&longer, "c.toml").expect("parse");
        assert_ne!(a.hash(), c.hash());
        assert_eq!(a.hash().len(), 16);
    }

    #[test]
    fn errors_name_field_and_value() {
        let bad = "name='x'\nmax_steps=10\nlatent_dim=8\n[[walls]]\nmin=[0.5,0.0]\nmax=[0.2,0.1]\n";
        let e = BlockLayout::parse(bad, "my.toml").unwrap_err().to_string();
        assert!(
            e.contains("my.toml") && e.contains("walls[0]") && e.contains("0.5"),
            "{e}"
        );
        let unknown = "name='x'\nmax_steps=10\nlatent_dim=8\nwal=1\n";
        let e = BlockLayout::parse(unknown, "u.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("wal"), "{e}");
        let neg = "name='x'\nmax_steps=10\nlatent_dim=8\nagent_size=-0.1\n";
        let e = BlockLayout::parse(neg, "n.toml").unwrap_err().to_string();
        assert!(e.contains("agent_size") && e.contains("-0.1"), "{e}");
        let full =
            "name='x'\nmax_steps=10\nlatent_dim=8\n[[walls]]\nmin=[-1.0,-1.0]\nmax=[1.0,1.0]\n";
        let e = BlockLayout::parse(full, "f.toml").unwrap_err().to_string();
        assert!(e.contains("no free space"), "{e}");
    }
}
