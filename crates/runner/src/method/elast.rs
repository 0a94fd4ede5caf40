//! ELAST-MPC (paper Fig. 1c) on the learned models: the training stage of
//! the ELAST checkpoint, the runner's planner settings and the agent.

use std::cell::RefCell;
use std::rc::Rc;

use elast_control::agents::ElastAgent;
use elast_control::{AgentError, Encoder, TargetPolicy};
use elast_learn::{LearnedModel, TrainConfig, train_to_dir};
use elast_plan::{PlannerConfig, delegate_latent_model};

use super::{Method, Stage, TrainPlan};
use crate::layout::timing_file;
use crate::provenance::{Record, Status};
use crate::{Result, RunError};
use serde_json::Value;

/// The paper's Table 1 row (BlockS medium, hard, BlockAsym, BlockParam,
/// PlanarRobot, CableEnv).
pub const PAPER: [(f64, f64); 6] = [
    (0.97, 0.01),
    (0.91, 0.04),
    (0.99, 0.0),
    (0.81, 0.03),
    (0.76, 0.0),
    (0.93, 0.01),
];

/// `r_discard / r_neigh` of the runner's ELAST on the block worlds (the
/// paper's is 0.25).
pub const ELAST_DISCARD_FACTOR: f32 = 0.75;

/// `r_discard / r_neigh` on planar-robot and the cable: the paper's 0.25.
/// With 0.75 the arm's tree saturates at a few hundred nodes (0.89 of its
/// samples discarded) short of the goal, and the cable solves 38 of 50
/// cases against 46 (README, "Design choices").
pub const ELAST_PAPER_DISCARD_FACTOR: f32 = 0.25;

/// The cable's goal region, in `r_neigh` (the paper's region is 1): with
/// the cable's multi-step encoder term (`CABLE_LAG_WEIGHT`) a wrong-side
/// cable lies 2.6 to 4.3 `r_neigh` from the goal (side probe, median)
/// and 0.90 to 0.92 of the held-out pairs that meet the success test lie
/// farther apart than `r_neigh`, so most queries never count the goal
/// reached; 1.5 `r_neigh` lets them (README, "Design choices").
pub const ELAST_CABLE_GOAL_RADIUS: f32 = 1.5;

/// While ELAST-MPC follows no exact plan, a query may grow its tree up to
/// this many times `n_iter` iterations, stopping at the first node in the
/// goal region (`ElastAgent::unsolved_iterations`).
pub const ELAST_UNSOLVED_ITERATIONS_FACTOR: usize = 4;

/// [`ELAST_UNSOLVED_ITERATIONS_FACTOR`] on planar-robot, for
/// [`Variant::Tuned`]. A third of the arm's paper-literal test cases (34 of
/// 100) flip the elbow, and a tree grown from one bend reaches the
/// other only through the few poses near straight: with the unfolded
/// latent of planar-robot's multi-step encoder term (`PLANAR_ROBOT_LAG_WEIGHT`)
/// queries of 16 x `n_iter` solved 18 and 16 of the 34 flips on seeds 1
/// and 0 against 9 and 8 with 4 x, and on the folded latent of the paper's
/// loss 10 against 9 (the `episode_anatomy` example; README, "Design
/// choices"). [`Variant::RealTime`] keeps 4 x: a new tree it wants while
/// unsolved grows whole in one decision, and up to 40,000 iterations
/// there would defeat its latency, unmeasured with 16 x.
pub const ELAST_PLANAR_ROBOT_UNSOLVED_FACTOR: usize = 16;

/// How many times `n_iter` a query of a variant's agent on `env` may grow
/// while no exact plan is held; `None` ([`Variant::Paper`]): `n_iter`.
pub fn unsolved_factor(env: &str, variant: Variant) -> Option<usize> {
    let arm = elast_sim::EnvKind::from_name(env) == Some(elast_sim::EnvKind::PlanarRobot);
    match variant {
        Variant::Paper => None,
        Variant::Tuned if arm => Some(ELAST_PLANAR_ROBOT_UNSOLVED_FACTOR),
        Variant::Tuned | Variant::RealTime => Some(ELAST_UNSOLVED_ITERATIONS_FACTOR),
    }
}

/// Paper A.3.2: 2500 iterations for the context envs (block-param,
/// planar-robot) and the cable, 5000 otherwise. `r_discard` is 0.75
/// `r_neigh` instead of Table 4's 0.25: on the learned block-s latents the
/// paper's value fills the lanes with nodes that differ only off the data
/// manifold, and the tree rarely reaches a goal past a wall (README,
/// "Design choices", has the measurements). planar-robot and the cable keep
/// the paper's 0.25 ([`ELAST_PAPER_DISCARD_FACTOR`]). The cable's goal
/// region is [`ELAST_CABLE_GOAL_RADIUS`] `r_neigh`.
pub fn planner_config(env: &str) -> PlannerConfig {
    use elast_sim::EnvKind::{BlockParam, Cable, PlanarRobot};
    let kind = elast_sim::EnvKind::from_name(env);
    let short = matches!(kind, Some(BlockParam | PlanarRobot | Cable));
    let discard = if matches!(kind, Some(PlanarRobot | Cable)) {
        ELAST_PAPER_DISCARD_FACTOR
    } else {
        ELAST_DISCARD_FACTOR
    };
    PlannerConfig {
        n_iter: if short { 2500 } else { 5000 },
        r_discard_factor: Some(discard),
        goal_radius_factor: (kind == Some(Cable)).then_some(ELAST_CABLE_GOAL_RADIUS),
        ..PlannerConfig::default()
    }
}

/// Stage: the run's ELAST checkpoint (quick or full preset as it trains the
/// env, [`TrainConfig::for_env`]; the run seed).
pub fn ensure_model(plan: &TrainPlan) -> Result<(std::path::PathBuf, Status)> {
    let (path, record) = model_record(plan)?;
    let dir = plan.run.elast_dir();
    let cfg = train_config(plan);
    let status = plan.ensure(&path, &timing_file(&dir), &record, |ds| {
        train_to_dir(&ds, &cfg, &dir, plan.progress)?;
        Ok(())
    })?;
    Ok((path, status))
}

/// The run's ELAST checkpoint and the record its training writes.
pub fn model_record(plan: &TrainPlan) -> Result<(std::path::PathBuf, Record)> {
    let record = plan.record(Stage::Elast, &train_config(plan))?;
    Ok((plan.run.elast_model(), record))
}

/// The config the run's ELAST checkpoint trains with: the plan's preset
/// and seed, with the env's own settings ([`TrainConfig::for_env`]).
fn train_config(plan: &TrainPlan) -> TrainConfig {
    plan.config::<TrainConfig>().for_env(plan.env)
}

/// One trained model shared by an agent's encoder, latent model and policy
/// (they are one object in three roles; an agent lives on one thread).
#[derive(Clone)]
pub struct Shared(pub Rc<RefCell<LearnedModel>>);

/// Decodes an ELAST checkpoint for one agent.
pub fn shared(bytes: &[u8]) -> Result<Shared> {
    Ok(Shared(Rc::new(RefCell::new(LearnedModel::from_bytes(
        bytes,
    )?))))
}

impl Encoder for Shared {
    fn latent_dim(&self) -> usize {
        self.0.borrow().meta().latent_dim
    }
    fn set_scene(&mut self, scene: &[u8]) -> std::result::Result<(), AgentError> {
        let mut m = self.0.borrow_mut();
        if m.meta().context_dim > 0 {
            m.set_scene(scene).map_err(AgentError::model)?;
        }
        Ok(())
    }
    fn encode(&mut self, images: &[u8], _n: usize) -> std::result::Result<Vec<f32>, AgentError> {
        self.0.borrow().encode(images).map_err(AgentError::model)
    }
}

/// One of the learned model's policies: `(model, z, target, action out)`.
pub type PolicyFn = fn(&mut LearnedModel, &[f32], &[f32], &mut [f32]) -> elast_learn::Result<()>;

impl Shared {
    /// An action from one of the model's policies (`policy`: the local
    /// policy or the CPC-BC goal policy).
    pub fn act_with(
        &self,
        z: &[f32],
        target: &[f32],
        policy: PolicyFn,
    ) -> std::result::Result<Vec<f32>, AgentError> {
        let mut m = self.0.borrow_mut();
        let mut a = vec![0.0; m.meta().action_dim];
        policy(&mut m, z, target, &mut a).map_err(AgentError::model)?;
        Ok(a)
    }
}

impl TargetPolicy for Shared {
    fn act(&mut self, z: &[f32], target: &[f32]) -> std::result::Result<Vec<f32>, AgentError> {
        self.act_with(z, target, LearnedModel::act)
    }
}

// The learned model's own `LatentModel`, through the shared cell.
delegate_latent_model!(impl for Shared => |s| *s.0.borrow_mut());

/// Which ELAST-MPC settings an agent uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// The runner's: `r_discard` = [`ELAST_DISCARD_FACTOR`] `r_neigh` on the
    /// block worlds ([`ELAST_PAPER_DISCARD_FACTOR`] on planar-robot and the
    /// cable, [`planner_config`]), deeper
    /// queries while no exact plan is held
    /// ([`ELAST_UNSOLVED_ITERATIONS_FACTOR`], on planar-robot
    /// [`ELAST_PLANAR_ROBOT_UNSOLVED_FACTOR`]), an exact plan kept over an
    /// approximate replan, on the cable only while it progresses
    /// ([`keep_stall`]), and on the cable a goal region of
    /// [`ELAST_CABLE_GOAL_RADIUS`] `r_neigh` (README, "Design choices",
    /// has the measurements).
    Tuned,
    /// Paper Table 4 and Fig. 1c as written: `r_discard = 0.25 r_neigh`,
    /// every query `n_iter` iterations, every replan followed, the goal
    /// region `r_neigh`.
    Paper,
    /// `Tuned` with real-time replanning: while an exact plan is held, each
    /// replan re-roots the previous tree and grows it by `n_iter /`
    /// [`ELAST_REUSE_DIVISOR`] iterations (`ElastAgent::reuse_tree`); a new
    /// tree wanted after the first decision grows as many a decision while
    /// the held plan is followed (`ElastAgent::grow_in_slices`). Unsolved
    /// queries grow up to [`ELAST_UNSOLVED_ITERATIONS_FACTOR`] x `n_iter`
    /// on every env, planar-robot included ([`unsolved_factor`]).
    RealTime,
}

/// A re-rooted tree grows by `n_iter / ELAST_REUSE_DIVISOR` iterations per
/// replan ([`Variant::RealTime`]): 125 on the block worlds, 62 on the
/// context envs and the cable. Each halving from 10 (500 on block-s) to 20
/// and to 40 about halved the block-s replans' p95 (seeds 0 and 1, hard:
/// 16.2 and 21.3 ms at 20, 8.4 and 8.6 at 40) for the same successes
/// (README, "Design choices").
pub const ELAST_REUSE_DIVISOR: usize = 40;

/// Whether [`Variant::RealTime`] grows a new tree wanted while an exact
/// plan is held in slices of its replans (`ElastAgent::grow_in_slices`):
/// on block-s seed 0 the hard suite's p95 per decision falls from 133.5 to
/// 25.7 ms with it. A sliced growth that fails (its budget spent short of
/// the goal region, or the held plan stalled for `ELAST_REUSE_STALL`
/// slices) makes the next new trees whole: without that, 6 block-s cases of
/// 900 failed that ELAST solves, with it 2 (README, "Design choices").
pub const ELAST_GROW_IN_SLICES: bool = true;

/// [`Variant::RealTime`] grows a new tree after this many re-rooted
/// replans in a row that did not shorten the plan by half a reach radius
/// below its best (`ElastAgent::reuse_stall`): without it a re-rooted plan
/// the world does not allow is followed to the end of the episode (block-s
/// seed 0: 0.95 of the hard cases against 1.00 with new trees, README).
pub const ELAST_REUSE_STALL: usize = 8;

/// On the cable, [`Variant::Tuned`] follows an approximate replan after
/// this many kept replans in a row that did not shorten the kept exact
/// plan by half a reach radius below its best (`ElastAgent::keep_stall`).
/// Without it a kept plan whose next node the cable's shape no longer lets
/// the gripper near strands the agent: over 300 paired episodes of the
/// grid's three cable models it solves 11 failures and breaks none, and
/// the seed-1 cell goes from 0.85 to 0.94 (README, "Design choices"). On
/// planar-robot it solves 3 more of 100, within the noise, so it is off
/// there.
pub const ELAST_CABLE_KEEP_STALL: usize = 8;

/// The kept-plan release of [`Variant::Tuned`] on `env`
/// ([`ELAST_CABLE_KEEP_STALL`] on the cable, none elsewhere).
pub fn keep_stall(env: &str, variant: Variant) -> Option<usize> {
    let cable = elast_sim::EnvKind::from_name(env) == Some(elast_sim::EnvKind::Cable);
    (variant == Variant::Tuned && cable).then_some(ELAST_CABLE_KEEP_STALL)
}

/// The runner's ELAST-MPC agent on a shared learned model: the env's
/// planner settings, searching longer while it holds no exact plan.
pub fn agent(m: Shared, env: &str) -> ElastAgent<Shared, Shared, Shared> {
    agent_with(m, env, Variant::Tuned)
}

/// An ELAST-MPC agent with the given settings.
pub fn agent_with(m: Shared, env: &str, variant: Variant) -> ElastAgent<Shared, Shared, Shared> {
    let cfg = variant_planner(env, variant);
    let mut agent = ElastAgent::new(m.clone(), m.clone(), m, cfg.clone());
    agent.unsolved_iterations = unsolved_factor(env, variant).map(|k| k * cfg.n_iter);
    match variant {
        Variant::Tuned => {
            agent.keep_stall = keep_stall(env, variant);
        }
        Variant::RealTime => {
            agent.reuse_tree = Some(reuse_iterations(&cfg));
            agent.reuse_stall = ELAST_REUSE_STALL;
            agent.grow_in_slices = ELAST_GROW_IN_SLICES;
            agent = agent.named(Method::ElastRt.name());
        }
        Variant::Paper => {
            agent.keep_exact_plan = false;
            agent = agent.named(Method::ElastPaper.name());
        }
    }
    agent
}

/// The agent's settings an evaluated cell of `variant` on `env` records
/// beside its method, so that a change of them evaluates the cell again.
pub fn cell_settings(env: &str, variant: Variant) -> Result<serde_json::Map<String, Value>> {
    let planner = variant_planner(env, variant);
    let mut settings = serde_json::Map::new();
    let json = serde_json::to_value(&planner)
        .map_err(|source| RunError::Invalid(format!("planner settings: {source}")))?;
    settings.insert("planner".into(), json);
    if variant == Variant::RealTime {
        settings.insert("reuse_iterations".into(), reuse_iterations(&planner).into());
        settings.insert("reuse_stall".into(), ELAST_REUSE_STALL.into());
        settings.insert("grow_in_slices".into(), ELAST_GROW_IN_SLICES.into());
        // Since a failed sliced growth (its budget spent, or the held plan
        // stalled) makes the next new trees whole; older cells lack the key
        // and are evaluated again.
        settings.insert("whole_after_failed_slices".into(), true.into());
    }
    // Recorded only where it is set, so that the other envs' cells keep the
    // records they were evaluated under.
    if let Some(k) = keep_stall(env, variant) {
        settings.insert("keep_stall".into(), k.into());
    }
    // Likewise the deeper search, recorded only where it is not the
    // runner's usual factor.
    let deeper = unsolved_factor(env, variant).filter(|&k| k != ELAST_UNSOLVED_ITERATIONS_FACTOR);
    if let Some(k) = deeper {
        settings.insert("unsolved_factor".into(), k.into());
    }
    Ok(settings)
}

/// The iterations a re-rooted tree grows by per replan ([`Variant::RealTime`]).
pub fn reuse_iterations(cfg: &PlannerConfig) -> usize {
    (cfg.n_iter / ELAST_REUSE_DIVISOR).max(1)
}

/// The planner settings of a variant's agent on `env` (recorded with each
/// evaluated cell, so that a change of them re-evaluates it).
pub fn variant_planner(env: &str, variant: Variant) -> PlannerConfig {
    let mut cfg = planner_config(env);
    if variant == Variant::Paper {
        cfg.r_discard_factor = None;
        cfg.goal_radius_factor = None;
    }
    cfg
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::RunLayout;
    use elast_learn::Progress;

    #[test]
    fn only_the_cables_tuned_agent_releases_stalled_kept_plans() {
        assert_eq!(
            keep_stall("cable", Variant::Tuned),
            Some(ELAST_CABLE_KEEP_STALL)
        );
        for (env, variant) in [
            ("cable", Variant::Paper),
            ("cable", Variant::RealTime),
            ("block-s", Variant::Tuned),
            ("planar-robot", Variant::Tuned),
        ] {
            assert_eq!(keep_stall(env, variant), None, "{env} {variant:?}");
        }
    }

    #[test]
    fn the_runners_agents_search_deepest_on_planar_robot_and_the_papers_not_at_all() {
        assert_eq!(
            unsolved_factor("planar-robot", Variant::Tuned),
            Some(ELAST_PLANAR_ROBOT_UNSOLVED_FACTOR)
        );
        assert_eq!(
            unsolved_factor("planar-robot", Variant::RealTime),
            Some(ELAST_UNSOLVED_ITERATIONS_FACTOR),
            "real-time replanning keeps its latency"
        );
        for variant in [Variant::Tuned, Variant::RealTime] {
            for env in ["block-s", "block-asym", "block-param", "cable", "my-maze"] {
                assert_eq!(
                    unsolved_factor(env, variant),
                    Some(ELAST_UNSOLVED_ITERATIONS_FACTOR),
                    "{env} {variant:?}"
                );
            }
        }
        const { assert!(ELAST_PLANAR_ROBOT_UNSOLVED_FACTOR > ELAST_UNSOLVED_ITERATIONS_FACTOR) };
        for env in ["block-s", "planar-robot", "cable"] {
            assert_eq!(unsolved_factor(env, Variant::Paper), None, "{env}");
        }
    }

    /// The arm's deeper search is in its cells' records (so that they are
    /// evaluated again), and in no other env's (so that theirs stand).
    #[test]
    fn only_the_arms_tuned_cells_record_the_deeper_search() {
        let factor = |env: &str, v: Variant| {
            let settings = cell_settings(env, v).expect("settings");
            assert!(settings.contains_key("planner"), "{env} {v:?}");
            settings.get("unsolved_factor").and_then(Value::as_u64)
        };
        assert_eq!(
            factor("planar-robot", Variant::Tuned),
            Some(ELAST_PLANAR_ROBOT_UNSOLVED_FACTOR as u64)
        );
        for v in [Variant::RealTime, Variant::Paper] {
            assert_eq!(factor("planar-robot", v), None, "{v:?}");
        }
        for env in ["block-s", "block-param", "cable"] {
            for v in [Variant::Tuned, Variant::RealTime, Variant::Paper] {
                assert_eq!(factor(env, v), None, "{env} {v:?}");
            }
        }
    }

    #[test]
    fn only_the_cables_tuned_planner_widens_the_goal_region() {
        for variant in [Variant::Tuned, Variant::RealTime] {
            let cfg = variant_planner("cable", variant);
            assert_eq!(cfg.goal_radius_factor, Some(ELAST_CABLE_GOAL_RADIUS));
            cfg.validate()
                .expect("the cable's planner settings are valid");
        }
        assert_eq!(
            variant_planner("cable", Variant::Paper).goal_radius_factor,
            None
        );
        for env in ["block-s", "block-asym", "block-param", "planar-robot"] {
            assert_eq!(planner_config(env).goal_radius_factor, None, "{env}");
        }
    }

    #[test]
    fn the_cable_and_the_arm_train_with_their_own_encoder_settings_and_the_run_seed() {
        let run = RunLayout::new(std::path::Path::new("unused"));
        use elast_learn::elast::config::{CABLE_LAG_WEIGHT, PLANAR_ROBOT_LAG_WEIGHT};
        for (env, chunk, inverse, lag) in [
            ("cable", 8, 1.0, CABLE_LAG_WEIGHT),
            ("planar-robot", 0, 1.0, PLANAR_ROBOT_LAG_WEIGHT),
            ("block-s", 0, 0.0, 0.0),
        ] {
            for quick in [false, true] {
                let plan = TrainPlan {
                    env,
                    run: &run,
                    data: std::path::Path::new("unused.npz"),
                    data_id: "unused",
                    seed: 7,
                    quick,
                    precision: None,
                    progress: Progress::Quiet,
                };
                let cfg = train_config(&plan);
                assert_eq!(cfg.seed, 7);
                assert_eq!(cfg.encoder.episode_chunk, chunk, "{env}");
                assert_eq!(cfg.encoder.inverse_weight, inverse, "{env}");
                assert_eq!(cfg.encoder.lag_weight, lag, "{env}");
                // The record names the settings, so a run trained before
                // they existed trains again on resume.
                let record = serde_json::to_value(&cfg).expect("json");
                assert_eq!(
                    record["encoder"].get("inverse_weight").is_some(),
                    inverse > 0.0,
                    "{env}"
                );
                assert_eq!(
                    record["encoder"].get("lag_weight").is_some(),
                    lag > 0.0,
                    "{env}"
                );
            }
        }
    }

    #[test]
    fn a_precision_replaces_the_presets_in_the_encoders_and_in_the_record() {
        use elast_learn::{Precision, VisualBcConfig};
        let run = RunLayout::new(std::path::Path::new("unused"));
        let mut plan = TrainPlan {
            env: "block-s",
            run: &run,
            data: std::path::Path::new("unused.npz"),
            data_id: "unused",
            seed: 0,
            quick: false,
            precision: None,
            progress: Progress::Quiet,
        };
        let preset = train_config(&plan).encoder.precision;
        let other = match preset {
            Precision::Fp32 => Precision::Bf16,
            Precision::Bf16 => Precision::Fp32,
        };
        plan.precision = Some(other);
        assert_eq!(train_config(&plan).encoder.precision, other);
        assert_eq!(plan.config::<VisualBcConfig>().precision, other);
        // A run trained with the preset's arithmetic is not taken for one
        // trained with the other: the record differs.
        let with = plan
            .record(Stage::Elast, &train_config(&plan))
            .expect("record");
        plan.precision = None;
        let without = plan
            .record(Stage::Elast, &train_config(&plan))
            .expect("record");
        assert_ne!(with.settings, without.settings);
    }
}
