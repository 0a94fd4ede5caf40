//! `SimEnv`: one of elast's simulated worlds (a built-in env or a custom
//! block layout), stepped from Python. Each `reset(seed)` draws one test
//! case by the rules of the world's suite (those of `elast testcases`,
//! proven solvable by the oracle): an episode of the suite's kind, though
//! not one of the 100 fixed cases of Table 1 (those come from the test
//! seed), so Python success rates are not Table 1's cells.

use std::path::PathBuf;

use numpy::{PyArray3, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::prelude::*;

use elast_control::EpisodeStart;
use elast_sim::testcases::{TestCase, check_level, generate_in, suites_of_env};
use elast_sim::{Env, World};

use crate::error::err;
use crate::images::to_numpy;

#[pyclass(unsendable, module = "elast._elast")]
pub struct SimEnv {
    world: World,
    level: Option<String>,
    env: Box<dyn Env>,
    case: Option<TestCase>,
    scene: Vec<u8>,
    goal_image: Vec<u8>,
}

impl SimEnv {
    fn case(&self) -> PyResult<&TestCase> {
        self.case
            .as_ref()
            .ok_or_else(|| err("the env has no episode yet: call reset(seed) first"))
    }
    fn frame(&mut self) -> PyResult<Vec<u8>> {
        let r = self.env.resolution();
        let mut rgb = vec![0u8; r * r * 3];
        self.env.render(&mut rgb).map_err(err)?;
        Ok(rgb)
    }
}

#[pymethods]
impl SimEnv {
    /// `env`: a built-in env's name (default block-s); `layout`: a block
    /// layout TOML file (the env is then the layout's name); `level`: the
    /// suite the episodes are drawn from (default: the env's paper-literal
    /// suite; e.g. block-s `hard`, `medium-strict`, others `strict`).
    #[new]
    #[pyo3(signature = (env=None, layout=None, level=None, resolution=64))]
    fn new(
        env: Option<String>,
        layout: Option<PathBuf>,
        level: Option<String>,
        resolution: usize,
    ) -> PyResult<Self> {
        let world = World::resolve(env.as_deref(), layout.as_deref()).map_err(err)?;
        if !(16..=1024).contains(&resolution) {
            return Err(err(format!(
                "resolution {resolution}: must be 16 to 1024 pixels"
            )));
        }
        let level = match (level, world.is_custom()) {
            (Some(l), true) => {
                return Err(err(format!(
                    "level '{l}': a custom layout ({world}) has one suite; levels belong to the built-in envs"
                )));
            }
            (None, true) => None,
            (Some(l), false) => Some(l),
            // The paper-literal suite comes first.
            (None, false) => suites_of_env(world.name())
                .first()
                .and_then(|d| d.level)
                .map(str::to_string),
        };
        check_level(world.name(), level.as_deref()).map_err(err)?;
        let env = world.make(resolution).map_err(err)?;
        Ok(SimEnv {
            world,
            level,
            env,
            case: None,
            scene: Vec::new(),
            goal_image: Vec::new(),
        })
    }

    /// The env's name (a custom layout's `name`).
    #[getter]
    fn name(&self) -> String {
        self.world.name().to_string()
    }
    /// The name its files go under (`<name>-layout-<hash>` for a custom layout).
    #[getter]
    fn key(&self) -> String {
        self.world.key()
    }
    #[getter]
    fn level(&self) -> Option<String> {
        self.level.clone()
    }
    #[getter]
    fn max_steps(&self) -> usize {
        self.env.max_steps()
    }
    #[getter]
    fn action_dim(&self) -> usize {
        self.env.action_dim()
    }
    #[getter]
    fn state_dim(&self) -> usize {
        self.env.state_dim()
    }
    #[getter]
    fn context_dim(&self) -> usize {
        self.env.context_dim()
    }
    #[getter]
    fn resolution(&self) -> usize {
        self.env.resolution()
    }

    /// Draws the test case of seed `seed` and starts its episode: returns
    /// the start frame and the goal frame.
    #[allow(clippy::type_complexity)]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
    ) -> PyResult<(Bound<'py, PyArray3<u8>>, Bound<'py, PyArray3<u8>>)> {
        let suite =
            generate_in(&self.world, self.level.as_deref(), 1, seed, &|_| {}).map_err(err)?;
        let case = suite
            .cases
            .into_iter()
            .next()
            .ok_or_else(|| err("the suite generator returned no case"))?;
        let start = EpisodeStart::prepare(self.env.as_mut(), &case).map_err(err)?;
        self.scene = start.scene;
        self.goal_image = start.goal_image;
        self.case = Some(case);
        let r = self.env.resolution();
        let obs = self.frame()?;
        Ok((
            to_numpy(py, obs, r)?,
            to_numpy(py, self.goal_image.clone(), r)?,
        ))
    }

    /// One step with `action` (clipped to [-1, 1]): the new frame, whether
    /// the goal is reached (SPEC's success test), the distance to it, and
    /// whether the motion was blocked or the action clipped.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<f32>,
    ) -> PyResult<(Bound<'py, PyArray3<u8>>, bool, f32, bool, bool)> {
        let goal = self.case()?.draft.goal.clone();
        let da = self.env.action_dim();
        if action.len() != da {
            return Err(err(format!(
                "action of {} values, the env takes {da}",
                action.len()
            )));
        }
        let a: Vec<f32> = action.as_array().iter().copied().collect();
        if let Some(i) = a.iter().position(|v| !v.is_finite()) {
            return Err(err(format!("action[{i}] = {} is not finite", a[i])));
        }
        let info = self.env.step(&a).map_err(err)?;
        let state = self.env.state();
        let success = self.env.is_success(&state, &goal);
        let distance = self.env.distance(&state, &goal);
        let r = self.env.resolution();
        let obs = self.frame()?;
        Ok((
            to_numpy(py, obs, r)?,
            success,
            distance,
            info.blocked,
            info.clipped,
        ))
    }

    /// The current frame.
    fn render<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let r = self.env.resolution();
        let rgb = self.frame()?;
        to_numpy(py, rgb, r)
    }

    /// The episode's goal frame.
    fn goal_image<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        self.case()?;
        to_numpy(py, self.goal_image.clone(), self.env.resolution())
    }

    /// The episode's scene image (the context without the agent).
    fn scene_image<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        self.case()?;
        to_numpy(py, self.scene.clone(), self.env.resolution())
    }

    /// The true state.
    fn state(&self) -> Vec<f32> {
        self.env.state()
    }

    /// The episode's goal state, context and oracle route length.
    fn goal_state(&self) -> PyResult<Vec<f32>> {
        Ok(self.case()?.draft.goal.clone())
    }
    fn context(&self) -> PyResult<Vec<f32>> {
        Ok(self.case()?.draft.context.clone())
    }
    /// The distance to the goal (the env's, as in the success test).
    fn distance(&self) -> PyResult<f32> {
        let goal = &self.case()?.draft.goal;
        Ok(self.env.distance(&self.env.state(), goal))
    }
    fn witness_steps(&self) -> PyResult<usize> {
        Ok(self.case()?.witness_steps)
    }
}
