//! `Agent`: a trained method of a run folder (or Random / the Oracle),
//! acting from images, in any world its model was trained in, including
//! external envs elast cannot simulate.

use std::collections::HashMap;
use std::path::PathBuf;

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;

use elast_control::{Decision, EpisodeSetup, Observation};
use elast_runner::{Method, RunLayout};
use elast_sim::World;

use crate::error::err;
use crate::images::from_numpy;

/// What a checkpoint says about itself (`elast.*` metadata).
fn checkpoint_meta(bytes: &[u8]) -> PyResult<HashMap<String, String>> {
    let (_, header) = safetensors::SafeTensors::read_metadata(bytes)
        .map_err(|e| err(format!("not a readable checkpoint: {e}")))?;
    Ok(header.metadata().clone().unwrap_or_default())
}

#[pyclass(unsendable, module = "elast._elast")]
pub struct Agent {
    agent: Box<dyn elast_control::Agent>,
    method: Method,
    world: World,
    /// From the checkpoint, or the world's env; `None`: asked at reset.
    action_dim: Option<usize>,
    max_steps: Option<usize>,
    episode: Option<Episode>,
    last: Option<Decision>,
}

struct Episode {
    resolution: usize,
    step: usize,
}

#[pymethods]
impl Agent {
    /// The agent of `method` (elast, elast-paper, elast-rt, cpc-cem,
    /// cpc-cem-ensemble, cpc-bc, htm, visual-bc, random, oracle) trained in `run_dir` (a folder of
    /// `elast reproduce`, or one with `model/model.safetensors` from
    /// `elast train --out RUN/model`). Random and the oracle need no model:
    /// name their world with `env` / `layout`.
    #[staticmethod]
    #[pyo3(signature = (run_dir=None, method="elast", env=None, layout=None))]
    fn load(
        run_dir: Option<PathBuf>,
        method: &str,
        env: Option<String>,
        layout: Option<PathBuf>,
    ) -> PyResult<Self> {
        let method: Method = method.parse().map_err(err)?;
        let named = match (&env, &layout) {
            (None, None) => None,
            (e, l) => Some(World::resolve(e.as_deref(), l.as_deref()).map_err(err)?),
        };
        let model = match (method.needs_model(), &run_dir) {
            (false, _) => None,
            (true, None) => return Err(err(format!("method {method} needs run_dir"))),
            (true, Some(dir)) => {
                let path = method
                    .model_file(&RunLayout::new(dir))
                    .ok_or_else(|| err(format!("method {method} has no model file")))?;
                let bytes =
                    std::fs::read(&path).map_err(|e| err(format!("{}: {e}", path.display())))?;
                Some((path, bytes))
            }
        };
        let (world, meta) = match &model {
            Some((path, bytes)) => {
                let trained = elast_learn::trained_world(bytes)
                    .map_err(|e| err(format!("{}: {e}", path.display())))?;
                if let Some(n) = named.as_ref().filter(|n| **n != trained) {
                    return Err(err(format!(
                        "{}: the {method} model was trained on {trained}, not on {n}",
                        path.display()
                    )));
                }
                (trained, checkpoint_meta(bytes)?)
            }
            None => (
                named.ok_or_else(|| {
                    err(format!(
                        "method {method} has no model: name its world with env= or layout="
                    ))
                })?,
                HashMap::new(),
            ),
        };
        let probe = world.make(8).ok();
        let action_dim = meta
            .get("elast.action_dim")
            .and_then(|v| v.parse().ok())
            .or_else(|| probe.as_ref().map(|e| e.action_dim()));
        let max_steps = probe.as_ref().map(|e| e.max_steps());
        let agent = method
            .agent(&world, model.as_ref().map(|(_, b)| b.as_slice()))
            .map_err(err)?;
        Ok(Agent {
            agent,
            method,
            world,
            action_dim,
            max_steps,
            episode: None,
            last: None,
        })
    }

    #[getter]
    fn method(&self) -> String {
        self.method.name().to_string()
    }
    /// The world the agent acts in (its model's).
    #[getter]
    fn env(&self) -> String {
        self.world.name().to_string()
    }
    #[getter]
    fn action_dim(&self) -> Option<usize> {
        self.action_dim
    }

    /// Starts an episode towards `goal_image` (`[H, W, 3]` uint8). Context
    /// envs need the `scene_image`; the oracle needs `goal_state` and
    /// `context`. `max_steps` defaults to the world's (external envs: 100);
    /// `seed` seeds the planner.
    #[pyo3(signature = (goal_image, scene_image=None, goal_state=None, context=None, max_steps=None, action_dim=None, seed=0))]
    #[allow(clippy::too_many_arguments)]
    fn reset(
        &mut self,
        goal_image: PyReadonlyArray3<u8>,
        scene_image: Option<PyReadonlyArray3<u8>>,
        goal_state: Option<Vec<f32>>,
        context: Option<Vec<f32>>,
        max_steps: Option<usize>,
        action_dim: Option<usize>,
        seed: u64,
    ) -> PyResult<()> {
        let r = goal_image.shape()[0];
        let goal = from_numpy(&goal_image, r, "goal_image")?;
        let scene = match &scene_image {
            Some(s) => from_numpy(s, r, "scene_image")?,
            None => vec![0u8; r * r * 3],
        };
        let action_dim = action_dim
            .or(self.action_dim)
            .ok_or_else(|| err("the agent's action width is unknown: pass action_dim="))?;
        if self.action_dim.is_some_and(|d| d != action_dim) {
            return Err(err(format!(
                "action_dim={action_dim}, the model acts in {} dimensions",
                self.action_dim.unwrap_or_default()
            )));
        }
        self.action_dim = Some(action_dim);
        let (goal_state, context) = (goal_state.unwrap_or_default(), context.unwrap_or_default());
        let setup = EpisodeSetup {
            env: self.world.name(),
            context: &context,
            scene_image: &scene,
            goal_image: &goal,
            goal_state: &goal_state,
            resolution: r,
            action_dim,
            max_steps: max_steps.or(self.max_steps).unwrap_or(100),
            seed,
        };
        self.agent.begin(&setup).map_err(err)?;
        self.episode = Some(Episode {
            resolution: r,
            step: 0,
        });
        self.last = None;
        Ok(())
    }

    /// The action for the current frame `image` (and true `state`, for the
    /// oracle), in [-1, 1].
    #[pyo3(signature = (image, state=None))]
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        image: PyReadonlyArray3<u8>,
        state: Option<Vec<f32>>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let ep = self
            .episode
            .as_mut()
            .ok_or_else(|| err("call reset(goal_image) before act"))?;
        let img = from_numpy(&image, ep.resolution, "image")?;
        let state = state.unwrap_or_default();
        let d = self
            .agent
            .act(&Observation {
                image: &img,
                state: &state,
                step: ep.step,
            })
            .map_err(err)?;
        ep.step += 1;
        let action = d.action.clone();
        self.last = Some(d);
        Ok(action.into_pyarray(py))
    }

    /// The last decision's plan: its latent path `[n, d_z]` (ELAST, CPC-CEM's
    /// rollout), or None.
    fn last_plan<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f32>>>> {
        let Some(plan) = self.last.as_ref().and_then(|d| d.plan.as_ref()) else {
            return Ok(None);
        };
        let dz = plan.first().map_or(0, Vec::len);
        let flat: Vec<f32> = plan.iter().flatten().copied().collect();
        Ok(Some(
            Array2::from_shape_vec((plan.len(), dz), flat)
                .map_err(err)?
                .into_pyarray(py),
        ))
    }

    /// The last observation's latent, or None (methods without one).
    fn last_latent<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f32>>> {
        self.last
            .as_ref()
            .and_then(|d| d.latent.clone())
            .map(|z| z.into_pyarray(py))
    }

    /// Seconds the last decision spent planning, or None.
    fn last_planning_seconds(&self) -> Option<f64> {
        self.last.as_ref().and_then(|d| d.planning_seconds)
    }
}
