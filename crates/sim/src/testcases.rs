//! Fixed test cases: start, goal, context and a witness action sequence that
//! proves each case solvable within the env's max steps.

use serde::{Deserialize, Serialize};

pub use crate::EnvKind;
use crate::draft::TestCaseDraft;

use std::path::Path;

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use crate::arm::{ELBOW_LIMIT, PlanarRobotEnv, wrap_angle};
use crate::block::BlockEnv;
use crate::cable::CableEnv;
use crate::dataset::derived_rng;
use crate::layout::Aabb;
use crate::npz::write_atomic;
use crate::oracle::{SearchConfig, replay, search};
use crate::{Env, SimError, make_env};

/// The fixed seed every method is evaluated with.
pub const TEST_SEED: u64 = 0x7E57_CA5E;
pub const FORMAT_VERSION: u32 = 1;
/// The most test cases one suite may hold (the paper's suites have 100; an
/// oracle search each, a hundred thousand would take days).
pub const MAX_CASES: usize = 100_000;

/// A test suite: an env and, for block-s, a level.
pub const SUITES: [(&str, Option<&str>); 6] = [
    ("block-s", Some("medium")),
    ("block-s", Some("hard")),
    ("block-asym", None),
    ("block-param", None),
    ("planar-robot", None),
    ("cable", None),
];

/// Levels an env accepts (`None` for a single suite).
pub fn levels(env: &str) -> &'static [&'static str] {
    if EnvKind::from_name(env) == Some(EnvKind::BlockS) {
        &["medium", "hard"]
    } else {
        &[]
    }
}

pub fn suite_name(env: &str, level: Option<&str>) -> String {
    match level {
        Some(l) => format!("{env}-{l}"),
        None => env.to_string(),
    }
}

/// A suite's name with the custom layout it was drawn in, if any: the
/// layout's hash (its first 8 digits) is part of the name, so that its test
/// cases and results never pass for a built-in env's.
pub fn keyed_suite_name(env: &str, level: Option<&str>, layout_hash: Option<&str>) -> String {
    let name = suite_name(env, level);
    match layout_hash {
        Some(h) => format!("{name}-layout-{}", &h[..h.len().min(8)]),
        None => name,
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TestCase {
    pub id: usize,
    #[serde(flatten)]
    pub draft: TestCaseDraft,
    /// Steps the witness needs to meet the success test.
    pub witness_steps: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TestSuite {
    pub format_version: u32,
    pub env: String,
    pub level: Option<String>,
    pub seed: u64,
    pub max_steps: usize,
    pub elast_version: String,
    /// Hash of the custom block layout the cases were drawn in
    /// ([`crate::layout::BlockLayout::hash`]); `None` for a built-in env.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layout_hash: Option<String>,
    pub cases: Vec<TestCase>,
}

/// Sample one draft for a block env; the witness is found by the oracle search.
fn sample_block(
    env: &mut BlockEnv,
    level: Option<&str>,
    rng: &mut ChaCha8Rng,
) -> Result<Option<TestCaseDraft>, SimError> {
    let h = env.half_size();
    let lo = -1.0 + h;
    let hi = 1.0 - h;
    let region = |x: [f32; 2], y: [f32; 2]| Aabb {
        min: [x[0], y[0]],
        max: [x[1], y[1]],
    };
    // Lanes of the S corridor between the outer walls and the interior walls.
    let (w1, w2) = (-1.0 / 3.0, 1.0 / 3.0);
    let (bottom, middle, top) = (
        [lo, w1 - 0.05 - h],
        [w1 + 0.05 + h, w2 - 0.05 - h],
        [w2 + 0.05 + h, hi],
    );
    let (a, b) = match (EnvKind::from_name(&env.layout().name), level) {
        (Some(EnvKind::BlockS), Some("hard")) => (region([lo, hi], bottom), region([lo, hi], top)),
        (Some(EnvKind::BlockS), _) => {
            // Adjacent lanes, both on the side away from the gap joining them:
            // bottom-middle are joined on the right, middle-top on the left.
            if rng.random_bool(0.5) {
                (region([lo, 0.0], bottom), region([lo, 0.0], middle))
            } else {
                (region([0.0, hi], middle), region([0.0, hi], top))
            }
        }
        (Some(EnvKind::BlockAsym), _) => {
            // Bottom to top with x < 0: straight up is against the stream.
            let s = env.sample_free_in(rng, region([lo, 0.0], [lo, -0.5 - h]));
            let g = env.sample_free_in(rng, region([lo, 0.0], [0.5 + h, hi]));
            return finish_block(env, s, g, rng);
        }
        (Some(EnvKind::BlockParam), _) => {
            env.sample_context(rng);
            let [height, cx, cy] = [env.context()[0], env.context()[1], env.context()[2]];
            let half_w = env
                .layout()
                .param_wall
                .map(|p| p.width / 2.0)
                .unwrap_or(0.075);
            // Within the wall's vertical extent, so the straight line is blocked.
            let ys = [cy - height / 2.0 + h, cy + height / 2.0 - h];
            if ys[0] >= ys[1] {
                return Ok(None);
            }
            let left = region([lo, cx - half_w - h], ys);
            let right = region([cx + half_w + h, hi], ys);
            if left.min[0] >= left.max[0] || right.min[0] >= right.max[0] {
                return Ok(None);
            }
            (left, right)
        }
        _ => {
            let all = region([lo, hi], [lo, hi]);
            (all, all)
        }
    };
    let (a, b) = if rng.random_bool(0.5) { (a, b) } else { (b, a) };
    let s = env.sample_free_in(rng, a);
    let g = env.sample_free_in(rng, b);
    finish_block(env, s, g, rng)
}

fn finish_block(
    env: &mut dyn Env,
    start: Option<[f32; 2]>,
    goal: Option<[f32; 2]>,
    _rng: &mut ChaCha8Rng,
) -> Result<Option<TestCaseDraft>, SimError> {
    let (Some(s), Some(g)) = (start, goal) else {
        return Ok(None);
    };
    with_search_witness(env, s.to_vec(), g.to_vec())
}

fn with_search_witness(
    env: &mut dyn Env,
    start: Vec<f32>,
    goal: Vec<f32>,
) -> Result<Option<TestCaseDraft>, SimError> {
    let context = env.context();
    let max_steps = env.max_steps();
    let cfg = SearchConfig::for_env(env.name());
    let Some(plan) = search(env, &start, &goal, max_steps, &cfg)? else {
        return Ok(None);
    };
    Ok(Some(TestCaseDraft {
        context,
        start,
        goal,
        witness: plan.actions,
    }))
}

fn sample_arm(
    env: &mut PlanarRobotEnv,
    rng: &mut ChaCha8Rng,
) -> Result<Option<TestCaseDraft>, SimError> {
    use std::f32::consts::PI;
    env.sample_context(rng);
    let [_, ox, oy] = env.obstacle();
    let obstacle_angle = oy.atan2(ox);
    // Base angles at least pi/2 apart with the obstacle on the short arc
    // between them: the obstacle angle plus/minus offsets on either side.
    let sep = rng.random_range(PI / 2.0..PI * 0.95);
    let before = rng.random_range(0.1 * sep..0.9 * sep);
    let q1s = wrap_angle(obstacle_angle - before);
    let q1g = wrap_angle(obstacle_angle + sep - before);
    let (q1s, q1g) = if rng.random_bool(0.5) {
        (q1s, q1g)
    } else {
        (q1g, q1s)
    };
    let s = vec![q1s, rng.random_range(-ELBOW_LIMIT..=ELBOW_LIMIT)];
    let g = vec![q1g, rng.random_range(-ELBOW_LIMIT..=ELBOW_LIMIT)];
    if env.collides([s[0], s[1]]) || env.collides([g[0], g[1]]) {
        return Ok(None);
    }
    with_search_witness(env, s, g)
}

/// Checks that `level` names a suite of `env`: one of its levels, or none
/// for an env without levels.
pub fn check_level(env: &str, level: Option<&str>) -> Result<(), SimError> {
    let allowed = levels(env);
    match level {
        Some(l) if !allowed.contains(&l) => Err(SimError::Invalid(format!(
            "level '{l}' is not a level of {env} (levels: {})",
            if allowed.is_empty() {
                "none".to_string()
            } else {
                allowed.join(", ")
            }
        ))),
        None if !allowed.is_empty() => Err(SimError::Invalid(format!(
            "{env} needs a level: {}",
            allowed.join(", ")
        ))),
        _ => Ok(()),
    }
}

/// Generate `n` test cases for a suite. Every case is checked: its witness
/// replays to success within max steps, or the case is rejected and redrawn.
pub fn generate(
    env_name: &str,
    level: Option<&str>,
    layout: Option<&Path>,
    n: usize,
    seed: u64,
    progress: &dyn Fn(usize),
) -> Result<TestSuite, SimError> {
    check_level(env_name, level)?;
    if n > MAX_CASES {
        return Err(SimError::Invalid(format!(
            "{n} test cases asked for; a suite holds at most {MAX_CASES} (each is searched by the oracle)"
        )));
    }
    let mut env = make_env(env_name, layout, crate::DEFAULT_RESOLUTION)?;
    let layout_hash = match layout {
        Some(path) => Some(crate::layout::BlockLayout::from_file(path)?.hash()),
        None => None,
    };
    let max_steps = env.max_steps();
    let mut cases = Vec::with_capacity(n);
    let mut attempt = 0u64;
    while cases.len() < n {
        if attempt > 200 * n as u64 + 1000 {
            return Err(SimError::Invalid(format!(
                "could only build {} of {n} solvable test cases for {env_name} in {attempt} attempts",
                cases.len()
            )));
        }
        let mut rng = derived_rng(seed, 3, attempt);
        attempt += 1;
        let draft = sample_draft(env.as_mut(), env_name, level, layout, &mut rng)?;
        let Some(draft) = draft else { continue };
        env.set_context(&draft.context)?;
        if draft.witness.len() > max_steps {
            continue;
        }
        let Some(steps) = replay(env.as_mut(), &draft.start, &draft.goal, &draft.witness)? else {
            continue;
        };
        cases.push(TestCase {
            id: cases.len(),
            draft,
            witness_steps: steps,
        });
        progress(cases.len());
    }
    Ok(TestSuite {
        format_version: FORMAT_VERSION,
        env: env_name.to_string(),
        level: level.map(str::to_string),
        seed,
        max_steps,
        elast_version: crate::VERSION.to_string(),
        layout_hash,
        cases,
    })
}

fn sample_draft(
    env: &mut dyn Env,
    env_name: &str,
    level: Option<&str>,
    layout: Option<&Path>,
    rng: &mut ChaCha8Rng,
) -> Result<Option<TestCaseDraft>, SimError> {
    // The samplers need the concrete env; rebuild one of the right type (cheap).
    match EnvKind::from_name(env_name) {
        Some(EnvKind::PlanarRobot) => {
            let mut arm = PlanarRobotEnv::new(env.resolution())?;
            sample_arm(&mut arm, rng)
        }
        Some(EnvKind::Cable) => {
            let mut cable = CableEnv::new(env.resolution())?;
            Ok(crate::cable::sample_test_case(&mut cable, rng))
        }
        _ => {
            let layout = match layout {
                Some(path) => crate::layout::BlockLayout::from_file(path)?,
                None => crate::layout::BlockLayout::builtin(env_name).ok_or_else(|| {
                    SimError::UnknownEnv {
                        name: env_name.to_string(),
                        known: crate::ENV_NAMES.join(", "),
                    }
                })?,
            };
            let mut block = BlockEnv::new(layout, env.resolution())?;
            sample_block(&mut block, level, rng)
        }
    }
}

impl TestSuite {
    pub fn save(&self, path: &Path) -> Result<(), SimError> {
        let text =
            serde_json::to_string_pretty(self).map_err(|e| SimError::Invalid(e.to_string()))?;
        write_atomic(path, |f| std::io::Write::write_all(f, text.as_bytes()))
    }

    pub fn load(path: &Path) -> Result<TestSuite, SimError> {
        let text = std::fs::read_to_string(path).map_err(|e| SimError::io(path, e))?;
        let suite: TestSuite = serde_json::from_str(&text)
            .map_err(|e| SimError::file(path, format!("not a test-case file: {e}")))?;
        if suite.format_version != FORMAT_VERSION {
            return Err(SimError::file(
                path,
                format!(
                    "format_version {} is not {FORMAT_VERSION}",
                    suite.format_version
                ),
            ));
        }
        Ok(suite)
    }

    /// The suite's name, keyed by its custom layout if it has one
    /// ([`keyed_suite_name`]).
    pub fn name(&self) -> String {
        keyed_suite_name(
            &self.env,
            self.level.as_deref(),
            self.layout_hash.as_deref(),
        )
    }

    pub fn mean_witness_steps(&self) -> f64 {
        if self.cases.is_empty() {
            return 0.0;
        }
        self.cases
            .iter()
            .map(|c| c.witness_steps as f64)
            .sum::<f64>()
            / self.cases.len() as f64
    }
}
