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
use crate::world::World;
use crate::{Env, SimError};

/// The fixed seed every method is evaluated with.
pub const TEST_SEED: u64 = 0x7E57_CA5E;
/// 2: suites record their family, definition and a hash of their cases
/// (version 1's `block-s-medium`, `block-asym`, `block-param` and
/// `planar-robot` were what the strict family draws now).
pub const FORMAT_VERSION: u32 = 2;
/// The most test cases one suite may hold (the paper's suites have 100; an
/// oracle search each, a hundred thousand would take days).
pub const MAX_CASES: usize = 100_000;

/// Which reading of the paper's A.1 a suite follows (SPEC §2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// The paper's text read literally: Table 1's columns, the default.
    Paper,
    /// Harder than the paper's text (every greedy route blocked): a second
    /// table.
    Strict,
}

/// A suite: an env, a level (block-s's wall count, `-strict` for the strict
/// family) and the rule its cases are drawn by, recorded in every suite
/// file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SuiteDef {
    pub env: &'static str,
    pub level: Option<&'static str>,
    pub family: Family,
    pub definition: &'static str,
}

const fn def(
    env: &'static str,
    level: Option<&'static str>,
    family: Family,
    definition: &'static str,
) -> SuiteDef {
    SuiteDef {
        env,
        level,
        family,
        definition,
    }
}

/// Start and goal of a paper-literal block-s medium case are at least this
/// far apart ("far distant", A.1).
pub const FAR_APART: f32 = 0.8;

/// A custom world's test cases are far apart by the oracle's route: its
/// witness takes at least `1 / CUSTOM_MIN_WITNESS_SHARE` of the step budget.
pub const CUSTOM_MIN_WITNESS_SHARE: usize = 4;

/// The definition a custom world's suite records.
pub const CUSTOM_DEFINITION: &str = "start and goal anywhere in the free space of the custom layout, \
     the oracle's route at least a quarter of max_steps long";

/// Every suite: the paper-literal ones first, in Table 1's column order,
/// then the strict ones.
pub const SUITES: [SuiteDef; 11] = [
    def(
        "block-s",
        Some("medium"),
        Family::Paper,
        "start and goal in adjacent lanes (one wall between), anywhere along them, at least 0.8 apart",
    ),
    def(
        "block-s",
        Some("hard"),
        Family::Paper,
        "start and goal in the bottom and the top lane (two walls between), anywhere along them",
    ),
    def(
        "block-asym",
        None,
        Family::Paper,
        "start in the bottom corridor, goal in the top corridor, anywhere along them: the stream only pushes down, so it cannot be used",
    ),
    def(
        "block-param",
        None,
        Family::Paper,
        "a new wall; start and goal on opposite sides of it (left and right), any height",
    ),
    def(
        "planar-robot",
        None,
        Family::Paper,
        "a new obstacle anywhere; base angles at least pi/2 apart, elbows uniform",
    ),
    def(
        "cable",
        None,
        Family::Paper,
        "start and goal on opposite sides of the pole; the goal is the end of a scripted drag of at most 25 moves",
    ),
    def(
        "block-s",
        Some("medium-strict"),
        Family::Strict,
        "start and goal in adjacent lanes, both on the side away from the gap joining them",
    ),
    def(
        "block-asym",
        Some("strict"),
        Family::Strict,
        "bottom corridor to top corridor, both with x < 0: the short way is up the stream (impossible)",
    ),
    def(
        "block-param",
        Some("strict"),
        Family::Strict,
        "a new wall; start and goal on opposite sides of it, within its vertical extent (the straight line is blocked)",
    ),
    def(
        "planar-robot",
        Some("strict"),
        Family::Strict,
        "a new obstacle; base angles at least pi/2 apart with the obstacle on the short arc between them",
    ),
    def(
        "cable",
        Some("strict"),
        Family::Strict,
        "start and goal on opposite sides of the pole, the goal the end of a scripted drag of at most 25 moves, \
         which the gripper walked straight at the goal's does not meet within the budget (the goal's cable passes the pole on the other side)",
    ),
];

/// The definition of `env`'s suite at `level`, if there is one.
pub fn suite_def(env: &str, level: Option<&str>) -> Option<&'static SuiteDef> {
    SUITES.iter().find(|d| d.env == env && d.level == level)
}

/// Levels an env accepts (`None`, the paper's suite, is not listed).
pub fn levels(env: &str) -> Vec<&'static str> {
    SUITES
        .iter()
        .filter(|d| d.env == env)
        .filter_map(|d| d.level)
        .collect()
}

/// The suites of `env`: the paper's first, then the strict ones.
pub fn suites_of_env(env: &str) -> Vec<&'static SuiteDef> {
    SUITES.iter().filter(|d| d.env == env).collect()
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
    /// The family and the rule the cases were drawn by ([`SuiteDef`]).
    pub family: Family,
    pub definition: String,
    /// Hash of the cases ([`TestSuite::cases_hash`]): a result records it,
    /// so that it is never joined with another suite of the same name.
    pub hash: String,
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
        (Some(EnvKind::BlockS), Some("medium-strict")) => {
            // Adjacent lanes, both on the side away from the gap joining them:
            // bottom-middle are joined on the right, middle-top on the left.
            if rng.random_bool(0.5) {
                (region([lo, 0.0], bottom), region([lo, 0.0], middle))
            } else {
                (region([0.0, hi], middle), region([0.0, hi], top))
            }
        }
        (Some(EnvKind::BlockS), _) => {
            // Adjacent lanes (one wall between), anywhere along them, far apart.
            let (a, b) = if rng.random_bool(0.5) {
                (region([lo, hi], bottom), region([lo, hi], middle))
            } else {
                (region([lo, hi], middle), region([lo, hi], top))
            };
            let (a, b) = if rng.random_bool(0.5) { (a, b) } else { (b, a) };
            let s = env.sample_free_in(rng, a);
            let g = env.sample_free_in(rng, b);
            if let (Some(s), Some(g)) = (s, g)
                && (s[0] - g[0]).hypot(s[1] - g[1]) < FAR_APART
            {
                return Ok(None);
            }
            return finish_block(env, s, g, rng);
        }
        (Some(EnvKind::BlockAsym), None) => {
            // Bottom corridor to top corridor, anywhere along them: the
            // stream only pushes down, so it cannot help.
            let s = env.sample_free_in(rng, region([lo, hi], [lo, -0.5 - h]));
            let g = env.sample_free_in(rng, region([lo, hi], [0.5 + h, hi]));
            return finish_block(env, s, g, rng);
        }
        (Some(EnvKind::BlockAsym), _) => {
            // Bottom to top with x < 0: straight up is against the stream.
            let s = env.sample_free_in(rng, region([lo, 0.0], [lo, -0.5 - h]));
            let g = env.sample_free_in(rng, region([lo, 0.0], [0.5 + h, hi]));
            return finish_block(env, s, g, rng);
        }
        (Some(EnvKind::BlockParam), None) => {
            env.sample_context(rng);
            let cx = env.context()[1];
            let half_w = env
                .layout()
                .param_wall
                .map(|p| p.width / 2.0)
                .unwrap_or(0.075);
            // Left and right of the wall, any height.
            let left = region([lo, cx - half_w - h], [lo, hi]);
            let right = region([cx + half_w + h, hi], [lo, hi]);
            if left.min[0] >= left.max[0] || right.min[0] >= right.max[0] {
                return Ok(None);
            }
            (left, right)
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
            // A custom layout with a movable wall draws its context per case.
            env.sample_context(rng);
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
    strict: bool,
    rng: &mut ChaCha8Rng,
) -> Result<Option<TestCaseDraft>, SimError> {
    use std::f32::consts::PI;
    env.sample_context(rng);
    if !strict {
        // Base angles at least pi/2 apart, the obstacle wherever it fell.
        let q1s = rng.random_range(-PI..PI);
        let sep = rng.random_range(PI / 2.0..=PI);
        let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let q1g = wrap_angle(q1s + side * sep);
        let s = vec![q1s, rng.random_range(-ELBOW_LIMIT..=ELBOW_LIMIT)];
        let g = vec![q1g, rng.random_range(-ELBOW_LIMIT..=ELBOW_LIMIT)];
        if env.collides([s[0], s[1]]) || env.collides([g[0], g[1]]) {
            return Ok(None);
        }
        return with_search_witness(env, s, g);
    }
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
/// for the paper's suite of an env without wall-count levels.
pub fn check_level(env: &str, level: Option<&str>) -> Result<(), SimError> {
    let defs = suites_of_env(env);
    if defs.is_empty() || defs.iter().any(|d| d.level == level) {
        // An unknown env is refused by whoever builds it, by name.
        return Ok(());
    }
    let names: Vec<&str> = defs.iter().map(|d| d.level.unwrap_or("(none)")).collect();
    Err(SimError::Invalid(match level {
        Some(l) => format!(
            "level '{l}' is not a level of {env} (levels: {})",
            names.join(", ")
        ),
        None => format!("{env} needs a level: {}", names.join(", ")),
    }))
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
    let world = World::resolve(Some(env_name), layout)?;
    generate_in(&world, level, n, seed, progress)
}

/// [`generate`] in a world already resolved (a built-in env, or a custom
/// block world, e.g. the one a dataset records).
pub fn generate_in(
    world: &World,
    level: Option<&str>,
    n: usize,
    seed: u64,
    progress: &dyn Fn(usize),
) -> Result<TestSuite, SimError> {
    let env_name = world.name();
    check_level(env_name, level)?;
    if n > MAX_CASES {
        return Err(SimError::Invalid(format!(
            "{n} test cases asked for; a suite holds at most {MAX_CASES} (each is searched by the oracle)"
        )));
    }
    if world.is_custom() && level.is_some() {
        return Err(SimError::Invalid(format!(
            "--level {}: a custom layout ({world}) has one suite, drawn by the oracle's path \
             length; levels belong to the built-in envs",
            level.unwrap_or_default()
        )));
    }
    let mut env = world.make(crate::DEFAULT_RESOLUTION)?;
    let custom = world.layout().cloned();
    let layout_hash = custom.as_ref().map(|l| l.hash());
    let max_steps = env.max_steps();
    let mut cases = Vec::with_capacity(n);
    let mut attempt = 0u64;
    while cases.len() < n {
        if attempt > 200 * n as u64 + 1000 {
            let rule = if custom.is_some() {
                format!(
                    " whose oracle route takes at least max_steps / {CUSTOM_MIN_WITNESS_SHARE} = {} steps \
                     (raise max_steps or make the routes longer)",
                    max_steps.div_ceil(CUSTOM_MIN_WITNESS_SHARE)
                )
            } else {
                String::new()
            };
            return Err(SimError::Invalid(format!(
                "could only build {} of {n} solvable test cases{rule} for {env_name} in {attempt} attempts",
                cases.len()
            )));
        }
        let mut rng = derived_rng(seed, 3, attempt);
        attempt += 1;
        let draft = sample_draft(env.as_mut(), env_name, level, custom.as_ref(), &mut rng)?;
        let Some(draft) = draft else { continue };
        env.set_context(&draft.context)?;
        if draft.witness.len() > max_steps {
            continue;
        }
        let Some(steps) = replay(env.as_mut(), &draft.start, &draft.goal, &draft.witness)? else {
            continue;
        };
        if custom.is_some() && steps * CUSTOM_MIN_WITNESS_SHARE < max_steps {
            // A custom world has no lanes to say what "far apart" is: the
            // oracle's route must take a quarter of the step budget.
            continue;
        }
        cases.push(TestCase {
            id: cases.len(),
            draft,
            witness_steps: steps,
        });
        progress(cases.len());
    }
    let (family, definition) = match (suite_def(env_name, level), &custom) {
        (_, Some(_)) => (Family::Paper, CUSTOM_DEFINITION),
        (Some(d), None) => (d.family, d.definition),
        (None, None) => {
            return Err(SimError::Invalid(format!(
                "{env_name} has no test suite at level {level:?}"
            )));
        }
    };
    let mut suite = TestSuite {
        format_version: FORMAT_VERSION,
        env: env_name.to_string(),
        level: level.map(str::to_string),
        seed,
        max_steps,
        elast_version: crate::VERSION.to_string(),
        layout_hash,
        family,
        definition: definition.to_string(),
        hash: String::new(),
        cases,
    };
    suite.hash = suite.cases_hash();
    Ok(suite)
}

fn sample_draft(
    env: &mut dyn Env,
    env_name: &str,
    level: Option<&str>,
    custom: Option<&crate::layout::BlockLayout>,
    rng: &mut ChaCha8Rng,
) -> Result<Option<TestCaseDraft>, SimError> {
    // The samplers need the concrete env; rebuild one of the right type (cheap).
    match EnvKind::from_name(env_name) {
        Some(EnvKind::PlanarRobot) => {
            let mut arm = PlanarRobotEnv::new(env.resolution())?;
            sample_arm(&mut arm, level == Some("strict"), rng)
        }
        Some(EnvKind::Cable) => {
            let mut cable = CableEnv::new(env.resolution())?;
            Ok(crate::cable::sample_test_case(
                &mut cable,
                rng,
                level == Some("strict"),
            ))
        }
        _ => {
            let layout = match custom {
                Some(l) => l.clone(),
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
        // The version first: an older file would fail on a missing field.
        let version = serde_json::from_str::<serde_json::Value>(&text)
            .ok()
            .and_then(|v| v.get("format_version").and_then(|v| v.as_u64()));
        if let Some(v) = version
            && v != u64::from(FORMAT_VERSION)
        {
            return Err(SimError::file(
                path,
                format!(
                    "format_version {v} is not {FORMAT_VERSION} (version 1 suites were drawn by the \
                     rules the strict family uses now); delete the file to draw the suite again"
                ),
            ));
        }
        let suite: TestSuite = serde_json::from_str(&text)
            .map_err(|e| SimError::file(path, format!("not a test-case file: {e}")))?;
        if let Some(h) = suite
            .layout_hash
            .as_ref()
            .filter(|h| h.len() != 16 || !h.bytes().all(|b| b.is_ascii_hexdigit()))
        {
            return Err(SimError::file(
                path,
                format!("field layout_hash = {h:?} is not a layout hash (16 hex digits)"),
            ));
        }
        let hash = suite.cases_hash();
        if suite.hash != hash {
            return Err(SimError::file(
                path,
                format!(
                    "field hash = {} is not the hash of the suite's cases ({hash}): the file was edited",
                    suite.hash
                ),
            ));
        }
        if let Some(d) = suite_def(&suite.env, suite.level.as_deref())
            && d.family != suite.family
        {
            return Err(SimError::file(
                path,
                format!(
                    "field family = {:?}, but {} is a {:?} suite",
                    suite.family,
                    suite.name(),
                    d.family
                ),
            ));
        }
        Ok(suite)
    }

    /// The hash of everything a result depends on: env, level, family,
    /// definition, seed, step budget, layout and every case.
    pub fn cases_hash(&self) -> String {
        let key = serde_json::json!({
            "env": self.env,
            "level": self.level,
            "family": self.family,
            "definition": self.definition,
            "seed": self.seed,
            "max_steps": self.max_steps,
            "layout_hash": self.layout_hash,
            "cases": self.cases,
        });
        crate::hash::hash_bytes(key.to_string().as_bytes())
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
