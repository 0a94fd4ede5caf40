//! Datasets: the size a run or a user asks for, and the run's collection stage.

use std::path::Path;

use elast_sim::dataset::{CollectSize, CollectSpec, Dataset, collect};
use elast_sim::{DEFAULT_RESOLUTION, World};

use crate::provenance::{self, Record, Status};
use crate::{Result, RunError};

/// Contexts of planar-robot's full-preset dataset, twice the paper's 100
/// (A.1): ELAST on the grid's seeds 0-2 solved 0.58 +- 0.05 of the
/// paper-literal suite with 100, seeds 0 and 1 0.72 and 0.68 with 200
/// (the other methods alike train on it). With the arm's multi-step encoder
/// term and deeper search seeds 0 and 1 solve 0.76 and 0.79 against the
/// old grid pairs' 0.62 and 0.61 (README, "Design choices" and Table 1).
/// `--contexts 100` is the paper's dataset.
pub const PLANAR_ROBOT_CONTEXTS: usize = 200;

/// A dataset size: a preset, with any of its numbers replaced.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SizeRequest {
    /// The quick preset (100 x 25, or 10 x 10 x 20) instead of the paper's.
    pub quick: bool,
    /// Episodes (per context on context envs).
    pub episodes: Option<usize>,
    /// Contexts (context envs only).
    pub contexts: Option<usize>,
    /// Frames per episode.
    pub episode_len: Option<usize>,
}

impl SizeRequest {
    /// The size for `world`.
    pub fn resolve(&self, world: &World) -> Result<CollectSize> {
        let probe = world.make(DEFAULT_RESOLUTION)?;
        let env = world.name();
        let context_env = probe.context_dim() > 0;
        let mut size = if self.quick {
            CollectSize::quick(context_env)
        } else {
            CollectSize::paper(context_env)
        };
        let arm = elast_sim::EnvKind::from_name(env) == Some(elast_sim::EnvKind::PlanarRobot);
        if !self.quick && arm {
            size.contexts = PLANAR_ROBOT_CONTEXTS;
        }
        let positive = |flag: &str, v: usize| {
            if v == 0 {
                Err(RunError::Invalid(format!("--{flag} 0: must be positive")))
            } else {
                Ok(v)
            }
        };
        if let Some(n) = self.episodes {
            size.episodes_per_context = positive("episodes", n)?;
        }
        if let Some(c) = self.contexts {
            if !context_env {
                return Err(RunError::Invalid(format!(
                    "--contexts is only for context envs (block-param, planar-robot); {env} has none"
                )));
            }
            size.contexts = positive("contexts", c)?;
        }
        if let Some(l) = self.episode_len {
            size.episode_len = positive("episode-len", l)?;
        }
        Ok(size)
    }
}

/// Collects a dataset and writes it atomically to `out`.
pub fn collect_to(
    spec: &CollectSpec,
    out: &Path,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Dataset> {
    let data = collect(spec, progress)?;
    data.save(out)?;
    Ok(data)
}

/// Stage: the run's dataset at `path`, of the requested size, unless one
/// collected with the same settings is there; returns how it stood.
pub fn ensure_data(path: &Path, world: &World, seed: u64, size: &SizeRequest) -> Result<Status> {
    let (spec, record) = collect_plan(world, seed, size)?;
    provenance::ensure(path, &record, || {
        collect_to(&spec, path, &|_| {})?;
        Ok(())
    })
}

/// What the collection stage collects and the record it writes.
pub fn collect_plan<'w>(
    world: &'w World,
    seed: u64,
    size: &SizeRequest,
) -> Result<(CollectSpec<'w>, Record)> {
    let spec = CollectSpec {
        world,
        resolution: DEFAULT_RESOLUTION,
        size: size.resolve(world)?,
        seed,
    };
    let mut settings = serde_json::json!({
        "env": world.name(),
        "seed": seed,
        "size": spec.size,
        "resolution": spec.resolution,
    });
    // A built-in env's record stays as it was before custom worlds.
    if let Some(hash) = world.layout_hash() {
        settings["layout"] = hash.into();
    }
    Ok((spec, Record::new("collect", settings)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn resolve(env: &str, quick: bool, contexts: Option<usize>) -> CollectSize {
        let world = World::builtin(env).expect("a built-in env");
        SizeRequest {
            quick,
            contexts,
            ..SizeRequest::default()
        }
        .resolve(&world)
        .expect("a valid size")
    }

    /// planar-robot's full dataset has PLANAR_ROBOT_CONTEXTS contexts unless
    /// `--contexts` says otherwise; the other envs and the quick preset keep
    /// theirs.
    #[test]
    fn only_planar_robots_full_dataset_has_more_contexts_than_the_papers() {
        let paper = CollectSize::paper(true);
        assert_eq!(paper.contexts, 100, "the paper's A.1");
        let arm = resolve("planar-robot", false, None);
        assert_eq!(arm.contexts, PLANAR_ROBOT_CONTEXTS);
        assert_eq!(
            CollectSize {
                contexts: paper.contexts,
                ..arm
            },
            paper,
            "only the contexts change"
        );
        assert_eq!(resolve("planar-robot", false, Some(100)), paper);
        assert_eq!(resolve("block-param", false, None), paper);
        assert_eq!(resolve("block-s", false, None), CollectSize::paper(false));
        assert_eq!(
            resolve("planar-robot", true, None),
            CollectSize::quick(true)
        );
    }
}
