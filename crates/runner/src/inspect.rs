//! The model health report (`elast inspect`): which learned piece of an
//! ELAST checkpoint works and which does not, in numbers a researcher can
//! compare across envs and runs.
//!
//! Every number is measured twice: on a sample of the run's own (training)
//! data, and on a fresh held-out dataset of the quick size collected with
//! another seed (new contexts on the context envs, as the test cases have).
//! A gap between the two is a generalisation failure; a bad number on both
//! is a learning failure.
//!
//! - **probe R²**: how much of the agent's true workspace position a linear
//!   map from `z` recovers, fitted and scored within each context (half the
//!   samples each), averaged over contexts. Near 1: the encoder represents
//!   the agent.
//!   The same probe of every component of the true state, averaged, tells
//!   whether `z` holds the rest of the state too (the cable's body).
//! - **context variance share**: the part of the latents' variance that the
//!   context alone explains (between-context over total). Near 1: the
//!   encoder encodes the scene, not the agent.
//! - **density AUCs**: how well `psi(z, z')` ranks real transitions above
//!   shuffled successors (another sample of the same context), reversed ones
//!   (`z' -> z`) and Gaussian steps of the mean step length; 0.5 is chance.
//!   The pass rate is the share of real transitions at or above `tau_t`.
//! - **ensemble / forward MSE** against the mean squared latent step (the
//!   MSE of predicting "no change"): a ratio near 1 predicts nothing.
//! - **policy MSE** of `pi(z_t, z_{t+k})` (k in 1..=3) against `a_t`, beside
//!   the zero-action MSE `E[a^2]` of the data; and the mean |a| of both.
//! - **goal region**: over pairs of sampled states of one context, the share
//!   of latent pairs within `r_neigh` (the planner's default goal region)
//!   that fail the env's success test ("false arrivals": the planner counts
//!   the goal reached where the world does not), and the share of
//!   successful pairs whose latents lie beyond `r_neigh` ("missed
//!   arrivals").
//! - **witness following**: on test cases, the encoded states of the case's
//!   witness route are handed to the local policy as the path (ELAST-MPC's
//!   control half without the planner): the share that reaches the goal.
//!   Low here means the encoder and policy fail, whatever the planner does.
//! - **side probe** (the cable): on its strict cases, whether the state a
//!   straight walk at the goal ends in (the gripper at the goal's, the cable
//!   round the pole the other way) lies inside the planner's goal region:
//!   an arrival the planner accepts and no policy can finish.

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::rc::Rc;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use elast_control::agents::PathFollowerAgent;
use elast_control::{Encoder, EpisodeStart, run_episode};
use elast_learn::LearnedModel;
use elast_plan::LatentModel;
use elast_sim::dataset::{CollectSize, CollectSpec, Dataset, collect};
use elast_sim::testcases::TestSuite;

use crate::io::write_json;
use crate::method::Method;
use crate::method::elast::Shared;
use crate::{Result, RunError};

mod blocked_steps;
mod context_probe;
mod goal_region;
mod linear_probe;
mod side_probe;
pub use blocked_steps::MIN_BLOCKED;
use blocked_steps::{BlockedSteps, replay_blocked};
pub use context_probe::{CONTEXT_PROBE_NEIGHBOURS, ContextProbe, context_probe, knn_r2};
pub use goal_region::GoalRegion;
use goal_region::goal_region;
pub use linear_probe::probe_r2;
pub use side_probe::{SideProbe, side_probe, side_probe_level};

/// The health report's file, beside the checkpoint.
pub const HEALTH_FILE: &str = "health.json";

/// Transitions sampled per dataset.
const SAMPLES: usize = 2000;

/// Numbers measured on one dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HealthMetrics {
    pub transitions: usize,
    pub contexts: usize,
    /// R² of a linear probe `z -> (x, y)` of the agent, within each context.
    pub probe_r2: [f64; 2],
    /// The same probe of every component of the env's true state (the
    /// cable's every node; the arm's elbow and its base angle as cos and
    /// sin, so that the base counts twice), averaged over the components:
    /// how much of the whole state, not only the agent, `z` holds. `None`
    /// in reports written before it was measured.
    #[serde(default)]
    pub state_probe_r2: Option<f64>,
    /// Between-context share of the latent variance (`None`: one context).
    pub context_variance_share: Option<f64>,
    pub density_auc_shuffled: f64,
    pub density_auc_reversed: f64,
    pub density_auc_noise: f64,
    /// Share of real transitions with `psi >= tau_t`.
    pub density_pass_rate: f64,
    /// Mean squared latent step `E ||z' - z||^2`: the "no change" MSE.
    pub mean_sq_step: f64,
    /// `E ||H_f(z, a) - z'||^2` of the ensemble mean.
    pub ensemble_mse: f64,
    /// The same of the forward model `h_f` of Eq. 1.
    pub forward_mse: f64,
    /// Per action dimension, `E (pi(z_t, z_{t+k}) - a_t)^2`.
    pub policy_mse: f64,
    /// Per action dimension, `E a_t^2`.
    pub zero_action_mse: f64,
    pub policy_mean_abs_action: f64,
    pub data_mean_abs_action: f64,
    /// Share of the sampled transitions the world cut short (a wall, the
    /// arm's obstacle, the pole; not the elbow's joint limit), found by
    /// replaying each in the simulator. `None` in reports written before it
    /// was measured.
    #[serde(default)]
    pub blocked_share: Option<f64>,
    /// The ensemble's MSE on the blocked transitions alone (`None`: fewer
    /// than [`MIN_BLOCKED`]). Well above their own mean squared step (what
    /// predicting "no change" scores), towards the free steps' size: the
    /// ensemble predicts the free move and the tree leaks through obstacles.
    #[serde(default)]
    pub ensemble_mse_blocked: Option<f64>,
    /// The mean squared latent step of the blocked transitions.
    #[serde(default)]
    pub mean_sq_step_blocked: Option<f64>,
    /// Share of the blocked transitions whose ensemble prediction
    /// `z -> H_f(z, a)` the planner would grow as an edge: the density
    /// passes it (`>= tau_t`) and the members agree (`<= tau_e`). Where
    /// the ensemble predicts the free move through an obstacle, this says
    /// whether the density and the disagreement test catch it; near
    /// [`HealthMetrics::accepted_free`], they do not. `None`: fewer than
    /// [`MIN_BLOCKED`], or a report written before it was measured.
    #[serde(default)]
    pub accepted_blocked: Option<f64>,
    /// The same share on the free (not blocked) transitions.
    #[serde(default)]
    pub accepted_free: Option<f64>,
    /// The planner's goal region, seen on pairs of sampled states of one
    /// context ([`GoalRegion`]). `None` in reports written before it was
    /// measured.
    #[serde(default)]
    pub goal_region: Option<GoalRegion>,
}

/// The report of one checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HealthReport {
    pub env: String,
    pub model: PathBuf,
    pub latent_dim: usize,
    /// On a sample of the run's own dataset.
    pub training: HealthMetrics,
    /// On a fresh quick-size dataset (seed [`HealthReport::held_out_seed`]).
    pub held_out: HealthMetrics,
    pub held_out_seed: u64,
    /// The policy following encoded witness routes, if test cases were given.
    pub witness: Option<WitnessFollowing>,
    /// How well the context code `c` tells each true context parameter, on
    /// freshly drawn scenes (`None`: no context). Low: the
    /// context-conditioned networks cannot know where the obstacle is.
    #[serde(default)]
    pub context_probe: Option<ContextProbe>,
    /// Wrap confusers against the goal region, if a side-probe suite was
    /// given ([`side_probe_level`]: the cable's strict cases).
    #[serde(default)]
    pub side_probe: Option<SideProbe>,
}

/// The local policy on encoded witness routes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WitnessFollowing {
    pub suite: String,
    pub cases: usize,
    pub successes: usize,
    /// Mean env distance to the goal at the end of the episodes.
    pub mean_final_distance: f64,
}

/// Cases of a suite the witness following runs on (at most).
pub const WITNESS_CASES: usize = 20;

/// The seed of the held-out dataset of a run whose data has seed `seed`:
/// far from every training seed a grid uses.
pub fn held_out_seed(seed: u64) -> u64 {
    elast_sim::seed::mix(seed, 0x4845_414c_5448)
}

/// Measures a checkpoint on its training data and on a fresh held-out
/// dataset of the quick size with seed `held_out_seed` (and, given a suite,
/// the witness following; given the cases of [`side_probe_level`], the side
/// probe), and writes the report as [`HEALTH_FILE`] beside the checkpoint.
pub fn inspect(
    model_path: &Path,
    data: &Dataset,
    held_out_seed: u64,
    suite: Option<&TestSuite>,
    side_suite: Option<&TestSuite>,
) -> Result<HealthReport> {
    // The held-out data comes from the dataset's world (its recorded layout).
    let world = elast_sim::World::from_record(&data.meta.env, data.meta.layout.as_deref())?;
    let mut model = LearnedModel::load(model_path)?;
    model.check_fits(&data.meta)?;
    let env = data.meta.env.clone();
    let context_env = data.meta.context_dim > 0;
    let fresh = collect(
        &CollectSpec {
            world: &world,
            resolution: data.meta.image_size,
            size: CollectSize::quick(context_env),
            seed: held_out_seed,
        },
        &|_| {},
    )?;
    let training = measure(&mut model, data, 1)?;
    let held_out = measure(&mut model, &fresh, 2)?;
    let latent_dim = model.meta().latent_dim;
    let context_probe = if context_env {
        Some(context_probe(
            &model,
            &world,
            data.meta.image_size,
            held_out_seed,
        )?)
    } else {
        None
    };
    let side_probe = match side_suite {
        Some(s) => {
            crate::evaluate::check_suite_world(s, &world)?;
            let want = side_probe_level(&env);
            if s.level.as_deref() != want {
                return Err(RunError::Invalid(format!(
                    "side probe: suite {} is not {env}'s side-probe suite (level {})",
                    s.name(),
                    want.unwrap_or("none")
                )));
            }
            let mut env = world.make(data.meta.image_size)?;
            let mut image = vec![0u8; data.meta.image_size * data.meta.image_size * 3];
            let r_neigh = model.thresholds().r_neigh;
            let mut encode = |state: &[f32]| -> Result<Vec<f32>> {
                env.set_state(state)?;
                env.render(&mut image)?;
                Ok(model.encode(&image)?)
            };
            Some(side_probe(s, &mut encode, r_neigh)?)
        }
        None => None,
    };
    let witness = match suite {
        Some(s) => Some(follow_witnesses(model, s, &world, data.meta.image_size)?),
        None => None,
    };
    let report = HealthReport {
        env,
        model: model_path.to_path_buf(),
        latent_dim,
        training,
        held_out,
        held_out_seed,
        witness,
        context_probe,
        side_probe,
    };
    write_json(&model_path.with_file_name(HEALTH_FILE), &report)?;
    Ok(report)
}

/// The local policy following the encoded witness route of the first
/// [`WITNESS_CASES`] cases of `suite`, in closed loop in the simulator.
pub fn follow_witnesses(
    model: LearnedModel,
    suite: &TestSuite,
    world: &elast_sim::World,
    resolution: usize,
) -> Result<WitnessFollowing> {
    crate::evaluate::check_suite_world(suite, world)?;
    let shared = Shared(Rc::new(RefCell::new(model)));
    let reach = shared.thresholds().r_neigh;
    let mut agent = PathFollowerAgent::new(shared.clone(), shared.clone(), reach);
    let mut env = world.make(resolution)?;
    let mut image = vec![0u8; resolution * resolution * 3];
    let (mut successes, mut distance) = (0, 0.0);
    let cases = &suite.cases[..suite.cases.len().min(WITNESS_CASES)];
    for case in cases {
        let d = &case.draft;
        let start = EpisodeStart::prepare(env.as_mut(), case)?;
        let mut encoder = shared.clone();
        encoder
            .set_scene(&start.scene)
            .map_err(|source| agent_error(case.id, source))?;
        // The witness route's states, encoded: the path to follow.
        let mut path = Vec::new();
        for a in std::iter::once(None).chain(d.witness.iter().take(case.witness_steps).map(Some)) {
            if let Some(a) = a {
                env.step(a)?;
            }
            env.render(&mut image)?;
            path.push(
                encoder
                    .encode(&image, 1)
                    .map_err(|source| agent_error(case.id, source))?,
            );
        }
        agent.path = path;
        let rec = run_episode(env.as_mut(), &mut agent, case, 0, None)
            .map_err(|source| agent_error(case.id, source))?;
        successes += usize::from(rec.success);
        distance += f64::from(rec.final_distance);
    }
    Ok(WitnessFollowing {
        suite: suite.name(),
        cases: cases.len(),
        successes,
        mean_final_distance: distance / cases.len().max(1) as f64,
    })
}

fn agent_error(case: usize, source: elast_control::AgentError) -> RunError {
    RunError::Episode {
        method: Method::Elast,
        case,
        source,
    }
}

/// One sampled transition `t -> t + 1` and a later frame `t + k` of its episode.
struct Sample {
    t: usize,
    later: usize,
    context: usize,
}

/// Contexts sampled per dataset at the most: the held-out quick dataset's
/// 10, so that both splits give each context's probe the same ~200 samples.
const MAX_CONTEXTS: i64 = 10;

fn sample(data: &Dataset, rng: &mut ChaCha8Rng) -> Vec<Sample> {
    let transitions: Vec<usize> = data
        .transitions()
        .filter(|&t| data.context_id[t] < MAX_CONTEXTS)
        .collect();
    let n = transitions.len().min(SAMPLES);
    let mut picked: Vec<Sample> = (0..n)
        .map(|_| {
            let t = transitions[rng.random_range(0..transitions.len())];
            let mut later = t + 1;
            for _ in 0..rng.random_range(0..3usize) {
                if later + 1 < data.len() && data.episode[later + 1] == data.episode[t] {
                    later += 1;
                }
            }
            Sample {
                t,
                later,
                context: data.context_id[t].max(0) as usize,
            }
        })
        .collect();
    picked.sort_by_key(|s| s.context);
    picked
}

/// Encodes frames `ts` (all of one context, already set).
fn encode(model: &LearnedModel, data: &Dataset, ts: &[usize]) -> Result<Vec<f32>> {
    let mut images = Vec::with_capacity(ts.len() * data.frame(0).len());
    for &t in ts {
        images.extend_from_slice(data.frame(t));
    }
    Ok(model.encode(&images)?)
}

/// Everything measured on one context's samples (the context-conditioned
/// networks see that context's code).
#[derive(Default)]
struct Measured {
    z: Vec<f32>,
    real: Vec<f32>,
    shuffled: Vec<f32>,
    reversed: Vec<f32>,
    noise: Vec<f32>,
    /// Per sample, `||z' - z||^2`.
    sq_step: Vec<f64>,
    /// Per sample, the ensemble mean's squared error.
    sq_ensemble: Vec<f64>,
    /// Per sample, whether the planner would grow the ensemble's
    /// prediction as an edge (density `>= tau_t`, disagreement `<= tau_e`).
    accepted: Vec<bool>,
    sq_forward: f64,
    policy: Vec<f32>,
}

fn density(m: &mut LearnedModel, from: &[f32], to: &[f32]) -> Result<Vec<f32>> {
    let mut out = vec![0.0f32; from.len() / m.meta().latent_dim];
    m.log_density(from, to, &mut out)
        .map_err(RunError::LatentModel)?;
    Ok(out)
}

pub(crate) fn sum_sq_dist(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| f64::from(x - y).powi(2)).sum()
}

/// Squared distance per row of `dim` values.
fn row_sq_dists(a: &[f32], b: &[f32], dim: usize) -> Vec<f64> {
    a.chunks(dim)
        .zip(b.chunks(dim))
        .map(|(x, y)| sum_sq_dist(x, y))
        .collect()
}

/// Measures one context's samples into `acc`.
fn measure_group(
    model: &mut LearnedModel,
    data: &Dataset,
    group: &[Sample],
    rng: &mut ChaCha8Rng,
    acc: &mut Measured,
) -> Result<()> {
    let dz = model.meta().latent_dim;
    let n = group.len();
    let frames = |f: fn(&Sample) -> usize| group.iter().map(f).collect::<Vec<_>>();
    let z = encode(model, data, &frames(|s| s.t))?;
    let z1 = encode(model, data, &frames(|s| s.t + 1))?;
    let zk = encode(model, data, &frames(|s| s.later))?;
    let actions: Vec<f32> = group
        .iter()
        .flat_map(|s| data.action(s.t).to_vec())
        .collect();
    acc.real.extend(density(model, &z, &z1)?);
    let mut shuffled = vec![0.0f32; n * dz];
    for row in shuffled.chunks_mut(dz) {
        let j = rng.random_range(0..n);
        row.copy_from_slice(&z1[j * dz..(j + 1) * dz]);
    }
    acc.shuffled.extend(density(model, &z, &shuffled)?);
    acc.reversed.extend(density(model, &z1, &z)?);
    let steps = row_sq_dists(&z, &z1, dz);
    let step: f64 = steps.iter().sum();
    acc.sq_step.extend(steps);
    // Gaussian steps of the group's mean step length, in a random direction.
    let sd = (step / (n * dz) as f64).sqrt() as f32;
    let noisy: Vec<f32> = z.iter().map(|v| v + sd * gaussian(rng)).collect();
    acc.noise.extend(density(model, &z, &noisy)?);
    let mut pred = vec![0.0f32; n * dz];
    let mut unc = vec![0.0f32; n];
    model
        .expand(&z, &actions, &mut pred, &mut unc)
        .map_err(RunError::LatentModel)?;
    acc.sq_ensemble.extend(row_sq_dists(&pred, &z1, dz));
    let th = model.thresholds();
    let psi = density(model, &z, &pred)?;
    acc.accepted.extend(
        psi.iter()
            .zip(&unc)
            .map(|(&p, &u)| p >= th.tau_t && u <= th.tau_e),
    );
    model.predict_forward(&z, &actions, &mut pred)?;
    acc.sq_forward += sum_sq_dist(&pred, &z1);
    let mut policy = vec![0.0f32; actions.len()];
    model.act(&z, &zk, &mut policy)?;
    acc.policy.extend(policy);
    acc.z.extend(z);
    Ok(())
}

fn measure(model: &mut LearnedModel, data: &Dataset, stream: u64) -> Result<HealthMetrics> {
    if data.transitions().next().is_none() {
        return Err(RunError::Invalid(format!(
            "{}: no transitions to measure on",
            data.meta.env
        )));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(elast_sim::seed::mix(data.meta.seed, stream));
    let samples = sample(data, &mut rng);
    let dz = model.meta().latent_dim;
    let px = data.meta.image_size * data.meta.image_size * 3;
    let mut acc = Measured::default();
    let mut groups: Vec<(usize, usize)> = Vec::new();
    let mut start = 0;
    while start < samples.len() {
        let c = samples[start].context;
        let end = start
            + samples[start..]
                .iter()
                .take_while(|s| s.context == c)
                .count();
        if data.meta.context_dim > 0 {
            model.set_scene(&data.context_images[c * px..(c + 1) * px])?;
        }
        measure_group(model, data, &samples[start..end], &mut rng, &mut acc)?;
        groups.push((start, end));
        start = end;
    }
    let n = samples.len() as f64;
    let mut probe_env =
        elast_sim::World::from_record(&data.meta.env, data.meta.layout.as_deref())?.make(8)?;
    let dctx = data.meta.context_dim;
    let mut blocked = Vec::with_capacity(samples.len());
    for s in &samples {
        if dctx > 0 {
            probe_env.set_context(&data.contexts[s.context * dctx..(s.context + 1) * dctx])?;
        }
        blocked.push(replay_blocked(probe_env.as_mut(), data, s.t)?);
    }
    let steps = BlockedSteps::measure(&blocked, &acc.sq_ensemble, &acc.sq_step, &acc.accepted);
    let positions: Vec<[f32; 2]> = samples
        .iter()
        .map(|s| probe_env.agent_position(data.state(s.t)))
        .collect();
    let actions: Vec<f32> = samples
        .iter()
        .flat_map(|s| data.action(s.t).to_vec())
        .collect();
    // The probe, within each context large enough to fit it.
    let mut r2 = [0.0f64; 2];
    let (mut state_r2, mut state_weight) = (0.0f64, 0.0f64);
    // The arm's base angle wraps, which no linear map follows: it is probed
    // as (cos, sin), as the true model embeds it.
    let embedding = elast_control::StateEmbedding::for_env(&data.meta.env);
    let embedded: Vec<Vec<f32>> = samples
        .iter()
        .map(|s| {
            let mut e = Vec::new();
            if data.meta.state_dim > 0 {
                embedding.to_latent(data.state(s.t), &mut e);
            }
            e
        })
        .collect();
    let state_dim = embedded.first().map_or(0, Vec::len);
    let mut weight = 0.0;
    for &(a, b) in &groups {
        if b - a < 2 * (dz + 2) {
            continue;
        }
        for (k, r) in r2.iter_mut().enumerate() {
            let y: Vec<f64> = positions[a..b].iter().map(|p| f64::from(p[k])).collect();
            *r += probe_r2(&acc.z[a * dz..b * dz], dz, &y) * (b - a) as f64;
        }
        // A component constant within the context (no variance to explain)
        // has no R² and is left out of the mean.
        let per_component: Vec<f64> = (0..state_dim)
            .map(|k| {
                let y: Vec<f64> = embedded[a..b].iter().map(|e| f64::from(e[k])).collect();
                probe_r2(&acc.z[a * dz..b * dz], dz, &y)
            })
            .filter(|r| r.is_finite())
            .collect();
        if !per_component.is_empty() {
            let mean_r2 = per_component.iter().sum::<f64>() / per_component.len() as f64;
            state_r2 += mean_r2 * (b - a) as f64;
            state_weight += (b - a) as f64;
        }
        weight += (b - a) as f64;
    }
    let goal_region = Some(goal_region(
        probe_env.as_mut(),
        data,
        &samples,
        &groups,
        &acc.z,
        dz,
        model.thresholds().r_neigh,
    )?);
    let tau_t = model.thresholds().tau_t;
    let mean = |v: &[f32], f: &dyn Fn(f32) -> f32| {
        v.iter().map(|&x| f64::from(f(x))).sum::<f64>() / v.len().max(1) as f64
    };
    let policy_err: Vec<f32> = acc
        .policy
        .iter()
        .zip(&actions)
        .map(|(p, a)| p - a)
        .collect();
    Ok(HealthMetrics {
        transitions: samples.len(),
        contexts: groups.len(),
        probe_r2: r2.map(|r| if weight > 0.0 { r / weight } else { f64::NAN }),
        state_probe_r2: (state_weight > 0.0).then_some(state_r2 / state_weight),
        context_variance_share: (groups.len() > 1).then(|| between_share(&acc.z, dz, &groups)),
        density_auc_shuffled: auc(&acc.real, &acc.shuffled),
        density_auc_reversed: auc(&acc.real, &acc.reversed),
        density_auc_noise: auc(&acc.real, &acc.noise),
        density_pass_rate: acc.real.iter().filter(|&&r| r >= tau_t).count() as f64 / n,
        mean_sq_step: acc.sq_step.iter().sum::<f64>() / n,
        ensemble_mse: acc.sq_ensemble.iter().sum::<f64>() / n,
        forward_mse: acc.sq_forward / n,
        policy_mse: mean(&policy_err, &|x| x * x),
        zero_action_mse: mean(&actions, &|x| x * x),
        policy_mean_abs_action: mean(&acc.policy, &f32::abs),
        data_mean_abs_action: mean(&actions, &f32::abs),
        blocked_share: Some(steps.share),
        ensemble_mse_blocked: steps.ensemble_mse,
        mean_sq_step_blocked: steps.mean_sq_step,
        accepted_blocked: steps.accepted_blocked,
        accepted_free: steps.accepted_free,
        goal_region,
    })
}

/// A standard normal draw (Box-Muller).
fn gaussian(rng: &mut ChaCha8Rng) -> f32 {
    let u1: f32 = rng.random_range(f32::EPSILON..1.0);
    let u2: f32 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// The probability that a positive scores above a negative (ties half).
pub fn auc(positives: &[f32], negatives: &[f32]) -> f64 {
    let mut all: Vec<(f32, bool)> = positives
        .iter()
        .map(|&p| (p, true))
        .chain(negatives.iter().map(|&q| (q, false)))
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Mann-Whitney U from average ranks.
    let mut rank_sum = 0.0;
    let mut i = 0;
    while i < all.len() {
        let j = i + all[i..].iter().take_while(|x| x.0 == all[i].0).count();
        let avg = (i + j + 1) as f64 / 2.0;
        rank_sum += avg * all[i..j].iter().filter(|x| x.1).count() as f64;
        i = j;
    }
    let (np, nn) = (positives.len() as f64, negatives.len() as f64);
    if np == 0.0 || nn == 0.0 {
        return f64::NAN;
    }
    (rank_sum - np * (np + 1.0) / 2.0) / (np * nn)
}

/// Between-group share of the total variance of the rows of `z`.
fn between_share(z: &[f32], dim: usize, groups: &[(usize, usize)]) -> f64 {
    let n = z.len() / dim;
    let mut total_mean = vec![0.0f64; dim];
    for i in 0..n {
        for d in 0..dim {
            total_mean[d] += f64::from(z[i * dim + d]) / n as f64;
        }
    }
    let total: f64 = (0..n)
        .map(|i| {
            (0..dim)
                .map(|d| (f64::from(z[i * dim + d]) - total_mean[d]).powi(2))
                .sum::<f64>()
        })
        .sum();
    let mut between = 0.0;
    for &(a, b) in groups {
        let m = (b - a) as f64;
        for d in 0..dim {
            let gm = (a..b).map(|i| f64::from(z[i * dim + d])).sum::<f64>() / m;
            between += m * (gm - total_mean[d]).powi(2);
        }
    }
    if total > 0.0 {
        between / total
    } else {
        f64::NAN
    }
}

#[cfg(test)]
mod tests;
