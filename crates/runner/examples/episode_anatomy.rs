//! Where ELAST-MPC episodes fail, case by case: the planner (no exact plan),
//! the local policy (slow or blocked actions) or the route (the wrong way
//! round). For each case it runs ELAST on the learned model and the true-state
//! oracle, and prints per episode: success, steps (ELAST / oracle / witness),
//! the share of decisions holding an exact plan, mean |a| and the share of
//! saturated action components (ELAST / oracle), the share of blocked steps,
//! whether the net base motion had the witness's sign (planar-robot), and the
//! closest approach to the goal, the distance left at the end, and the share
//! of the last 10 decisions whose plan was the root alone (the latent
//! already in the goal region).
//!
//! `cargo run --release -p elast-runner --example episode_anatomy -- ENV
//! MODEL SUITE [N] [--train-contexts DATA] [--full-speed] [--no-keep] [--deep K]
//! [--goal-radius K] [--no-oracle] [--discard F]`
//! (`--full-speed`: actions stretched to the bound, `ElastAgent::full_speed`;
//! `--no-keep`: follow every replan; `--deep K`: K x `n_iter` iterations
//! while no exact plan is held; `--goal-radius K`: the planner's goal region
//! K x `r_neigh`; `--no-oracle`: skip the oracle's episodes; `--discard F`:
//! `r_discard` = F x `r_neigh`, also in the reach probe). Also a per-case witness-following
//! column (the policy on the encoded witness route, no planner), and
//! `... ENV MODEL --limit-probe [N]`: the elbow's joint limit in the latent
//! space (planar-robot); `... ENV MODEL --blocked-probe [N] [--train-contexts
//! DATA]`: the ensemble on N steps the world blocks, beside free ones (on new
//! contexts, or on the dataset's); `... ENV MODEL SUITE N --reach-probe
//! [K]`: whether one query of K x `n_iter` iterations from each case's start
//! reaches its goal, with the model's density and uncertainty tests, without
//! each, and without both (which test cuts the start off from the goal);
//! `... ENV MODEL SUITE N --drift-probe`: the ensemble chained along each
//! witness route against the encoded true latents (how far a tree's
//! predicted path drifts), and the witness's own steps under the density
//! and uncertainty tests.
//!
//! With `--train-contexts DATA`, each case's context is replaced by one of
//! the dataset's training contexts (start and goal kept; cases whose start
//! or goal collide there are skipped): success there and not on new contexts
//! is a generalisation failure.

use std::path::PathBuf;

use rayon::prelude::*;

use elast_control::{Agent, EpisodeStart, Observation};
use elast_runner::evaluate::episode_seed;
use elast_runner::method::{Method, elast};
use elast_sim::testcases::{TestCase, TestSuite};
use elast_sim::{DEFAULT_RESOLUTION, Env, make_env};

#[derive(Default, Clone)]
struct Anatomy {
    success: bool,
    steps: usize,
    exact_share: f32,
    mean_abs_a: f32,
    saturated: f32,
    blocked: f32,
    base_sum: f32,
    closest: f32,
    /// Share of steps with the elbow at its joint limit (planar-robot).
    at_limit: f32,
    /// Distance to the goal at the episode's end (the env's measure).
    last: f32,
    /// Share of the last 10 decisions whose plan was the root alone: the
    /// current latent already in the goal region (a stall there is the
    /// encoder's resolution, not the planner's reach).
    root_in_goal: f32,
}

fn run<A: Agent + ?Sized>(
    env: &mut dyn Env,
    agent: &mut A,
    case: &TestCase,
    seed: u64,
    exact: impl Fn(&A) -> Option<bool>,
) -> Anatomy {
    let d = &case.draft;
    let start = EpisodeStart::prepare(env, case).expect("prepare");
    let name = env.name().to_string();
    agent
        .begin(&start.setup(&name, env, case, seed))
        .expect("begin");
    let res = env.resolution();
    let mut image = vec![0u8; res * res * 3];
    let mut state = env.state();
    let mut a = Anatomy {
        closest: env.distance(&state, &d.goal),
        ..Anatomy::default()
    };
    let (mut n_exact, mut n_comp) = (0usize, 0usize);
    let (mut abs, mut sat, mut blocked) = (0.0f32, 0usize, 0usize);
    let verbose: Option<usize> = std::env::var("VERBOSE").ok().and_then(|v| v.parse().ok());
    let mut goal_latent: Option<Vec<f32>> = None;
    let mut root_only = std::collections::VecDeque::with_capacity(10);
    while a.steps < env.max_steps() && !env.is_success(&state, &d.goal) {
        env.render(&mut image).expect("render");
        let dec = agent
            .act(&Observation {
                image: &image,
                state: &state,
                step: a.steps,
            })
            .expect("act");
        if exact(agent) == Some(true) {
            n_exact += 1;
        }
        for x in &dec.action {
            let c = x.clamp(-1.0, 1.0);
            abs += c.abs();
            sat += usize::from(c.abs() > 0.95);
            n_comp += 1;
        }
        a.base_sum += dec.action[0].clamp(-1.0, 1.0);
        if let Some(plan) = &dec.plan {
            if root_only.len() == 10 {
                root_only.pop_front();
            }
            root_only.push_back(plan.len() == 1);
        }
        if verbose == Some(case.id) {
            let zg = goal_latent.get_or_insert_with(|| {
                dec.plan
                    .as_ref()
                    .and_then(|p| p.last().cloned())
                    .unwrap_or_default()
            });
            let z = dec.latent.clone().unwrap_or_default();
            let plan = dec.plan.as_ref().map_or(0, Vec::len);
            eprintln!(
                "step {:2} q [{:+.2} {:+.2}] goal [{:+.2} {:+.2}] a [{:+.2} {:+.2}] exact {:?} plan {plan:3} |z-plan_end| {:.2} end->now {:.2}",
                a.steps,
                state[0],
                state[1],
                d.goal[0],
                d.goal[1],
                dec.action[0],
                dec.action[1],
                exact(agent),
                dec.plan
                    .as_ref()
                    .and_then(|p| p.last())
                    .map_or(-1.0, |e| elast_plan::dist(e, &z)),
                elast_plan::dist(zg, &z),
            );
        }
        let info = env.step(&dec.action).expect("step");
        blocked += usize::from(info.blocked);
        state = env.state();
        a.closest = a.closest.min(env.distance(&state, &d.goal));
        if env.name() == "planar-robot" && state[1].abs() > 2.59 {
            a.at_limit += 1.0;
        }
        a.steps += 1;
    }
    let steps = a.steps.max(1) as f32;
    a.success = env.is_success(&state, &d.goal);
    a.exact_share = n_exact as f32 / steps;
    a.mean_abs_a = abs / n_comp.max(1) as f32;
    a.saturated = sat as f32 / n_comp.max(1) as f32;
    a.blocked = blocked as f32 / steps;
    a.at_limit /= steps;
    a.last = env.distance(&state, &d.goal);
    a.root_in_goal =
        root_only.iter().filter(|&&r| r).count() as f32 / root_only.len().max(1) as f32;
    a
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        eprintln!(
            "usage: episode_anatomy ENV MODEL SUITE [N] [--train-contexts DATA] [--full-speed] [--no-keep] [--deep K]"
        );
        std::process::exit(2);
    }
    let env_name = args[1].clone();
    let bytes = std::fs::read(&args[2]).expect("read model");
    if args[3] == "--blocked-probe" {
        let train_contexts = args
            .iter()
            .position(|a| a == "--train-contexts")
            .and_then(|i| args.get(i + 1))
            .map(|path| {
                let data = elast_sim::dataset::Dataset::load(&PathBuf::from(path)).expect("data");
                let d = data.meta.context_dim.max(1);
                data.contexts.chunks(d).map(<[f32]>::to_vec).collect()
            });
        blocked_probe(
            &env_name,
            &bytes,
            args.get(4).and_then(|s| s.parse().ok()).unwrap_or(300),
            train_contexts,
        );
        return;
    }
    if args[3] == "--limit-probe" {
        limit_probe(
            &bytes,
            args.get(4).and_then(|s| s.parse().ok()).unwrap_or(50),
        );
        return;
    }
    let mut suite = TestSuite::load(&PathBuf::from(&args[3])).expect("load suite");
    let n = args
        .get(4)
        .and_then(|s| s.parse().ok())
        .unwrap_or(suite.cases.len());
    suite.cases.truncate(n);
    if args.iter().any(|a| a == "--drift-probe") {
        drift_probe(&env_name, &bytes, &suite);
        return;
    }
    if let Some(i) = args.iter().position(|a| a == "--reach-probe") {
        let depth = args.get(i + 1).and_then(|s| s.parse().ok()).unwrap_or(16);
        reach_probe(&env_name, &bytes, &suite, depth, discard_factor(&args));
        return;
    }
    if let Some(i) = args.iter().position(|a| a == "--train-contexts") {
        let data = elast_sim::dataset::Dataset::load(&PathBuf::from(&args[i + 1])).expect("data");
        let ctx_dim = data.meta.context_dim;
        let contexts: Vec<Vec<f32>> = data.contexts.chunks(ctx_dim).map(<[f32]>::to_vec).collect();
        let mut env = make_env(&env_name, None, DEFAULT_RESOLUTION).expect("env");
        let mut kept = Vec::new();
        for (k, mut case) in suite.cases.into_iter().enumerate() {
            let c = &contexts[k % contexts.len()];
            assert_eq!(c.len(), ctx_dim);
            env.set_context(c).expect("context");
            let free = |env: &mut Box<dyn Env>, s: &[f32]| {
                env.set_state(s).is_ok() && env.reachable(s, s, 1e-3)
            };
            if free(&mut env, &case.draft.start) && free(&mut env, &case.draft.goal) {
                case.draft.context = c.clone();
                kept.push(case);
            }
        }
        eprintln!("{} cases on training contexts", kept.len());
        suite.cases = kept;
    }
    let full_speed = args.iter().any(|a| a == "--full-speed");
    let no_keep = args.iter().any(|a| a == "--no-keep");
    let deep: Option<usize> = args
        .iter()
        .position(|a| a == "--deep")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok());
    let goal_radius: Option<f32> = args
        .iter()
        .position(|a| a == "--goal-radius")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok());
    let skip_oracle = args.iter().any(|a| a == "--no-oracle");
    let discard = discard_factor(&args);
    tch::set_num_threads(1);
    let rows: Vec<(usize, usize, Anatomy, Anatomy, bool)> = suite
        .cases
        .par_iter()
        .map(|case| {
            let mut world = make_env(&env_name, None, DEFAULT_RESOLUTION).expect("env");
            let seed = episode_seed(0, case.id);
            let mut agent = elast::agent(elast::shared(&bytes).expect("model"), &env_name);
            agent.full_speed = full_speed;
            agent.keep_exact_plan = !no_keep;
            if let Some(k) = deep {
                agent.unsolved_iterations = Some(k * agent.planner.n_iter);
            }
            if let Some(f) = discard {
                agent.planner.r_discard_factor = Some(f);
            }
            if let Some(k) = goal_radius {
                let r = elast_plan::LatentModel::thresholds(&agent.model).r_neigh;
                agent.planner.goal_radius = Some(k * r);
            }
            let e = run(world.as_mut(), &mut agent, case, seed, |a| {
                Some(a.holds_exact_plan())
            });
            let w = follow_witness(world.as_mut(), &bytes, case, seed, full_speed);
            let mut oracle = Method::Oracle
                .agent(&elast_sim::World::builtin(&env_name).expect("env"), None)
                .expect("oracle");
            let o = if skip_oracle {
                Anatomy::default()
            } else {
                run(world.as_mut(), oracle.as_mut(), case, seed, |_| None)
            };
            (case.id, case.witness_steps, e, o, w)
        })
        .collect();
    println!(
        "case ok follow steps(e/o/w) exact  |a|(e/o)  sat(e/o)  blocked(e/o) base(e/w) closest at-limit last root-in-goal"
    );
    let mut sum = [0.0f32; 8];
    let mut split = [[0usize; 2]; 2];
    for (id, w, e, o, followed) in &rows {
        split[usize::from(e.success)][usize::from(*followed)] += 1;
        let case = suite.cases.iter().find(|c| c.id == *id).expect("case");
        let wbase: f32 = case.draft.witness.iter().map(|a| a[0]).sum();
        println!(
            "{id:4} {} {} {:3}/{:3}/{w:3}  {:.2}  {:.2}/{:.2}  {:.2}/{:.2}  {:.2}/{:.2}  {:+6.1}/{:+6.1} {:.2} {:.2} {:.2} {:.2}",
            u8::from(e.success),
            u8::from(*followed),
            e.steps,
            o.steps,
            e.exact_share,
            e.mean_abs_a,
            o.mean_abs_a,
            e.saturated,
            o.saturated,
            e.blocked,
            o.blocked,
            e.base_sum,
            wbase,
            e.closest,
            e.at_limit,
            e.last,
            e.root_in_goal
        );
        for (s, v) in sum.iter_mut().zip([
            f32::from(u8::from(e.success)),
            e.exact_share,
            e.mean_abs_a,
            o.mean_abs_a,
            e.saturated,
            o.saturated,
            e.blocked,
            f32::from(u8::from(e.base_sum.signum() == wbase.signum())),
        ]) {
            *s += v;
        }
    }
    let k = rows.len().max(1) as f32;
    println!(
        "ELAST x witness following: both {} / ELAST only {} / following only {} / neither {}",
        split[1][1], split[1][0], split[0][1], split[0][0]
    );
    println!(
        "mean: success {:.2} exact {:.2} |a| {:.2}/{:.2} saturated {:.2}/{:.2} blocked {:.2} base-sign-as-witness {:.2}",
        sum[0] / k,
        sum[1] / k,
        sum[2] / k,
        sum[3] / k,
        sum[4] / k,
        sum[5] / k,
        sum[6] / k,
        sum[7] / k
    );
}

/// Whether the local policy, handed the encoded states of the case's
/// witness route as its path, reaches the goal (the planner left out).
fn follow_witness(
    env: &mut dyn Env,
    bytes: &[u8],
    case: &TestCase,
    seed: u64,
    full_speed: bool,
) -> bool {
    use elast_control::Encoder;
    use elast_plan::LatentModel;
    let shared = elast::shared(bytes).expect("model");
    let start = EpisodeStart::prepare(env, case).expect("prepare");
    let mut encoder = shared.clone();
    encoder.set_scene(&start.scene).expect("scene");
    let res = env.resolution();
    let mut image = vec![0u8; res * res * 3];
    let mut path = Vec::new();
    let d = &case.draft;
    env.render(&mut image).expect("render");
    path.push(encoder.encode(&image, 1).expect("encode"));
    for a in d.witness.iter().take(case.witness_steps) {
        env.step(a).expect("step");
        env.render(&mut image).expect("render");
        path.push(encoder.encode(&image, 1).expect("encode"));
    }
    let reach = shared.thresholds().r_neigh;
    let mut agent = elast_control::agents::PathFollowerAgent::new(shared.clone(), shared, reach);
    agent.full_speed = full_speed;
    agent.path = path;
    let _ = run(env, &mut agent, case, seed, |_| None);
    env.is_success(&env.state(), &d.goal)
}

/// The elbow's joint limit in the learned latent space: for `n` random
/// contexts and base angles, the latent distance between the arm folded to
/// -2.55 and to +2.55 (a pair the arm can only join by unfolding through 0,
/// about 43 steps), in units of `r_neigh`, and the density's verdict on that
/// pair against `tau_t`; beside them one real 0.12 rad elbow step.
#[allow(dead_code)]
pub fn limit_probe(model_bytes: &[u8], n: usize) {
    use elast_plan::LatentModel;
    use rand::SeedableRng;
    let mut m = elast_learn::LearnedModel::from_bytes(model_bytes).expect("model");
    let th = m.thresholds();
    let mut env = make_env("planar-robot", None, DEFAULT_RESOLUTION).expect("env");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let res = env.resolution();
    let mut scene = vec![0u8; res * res * 3];
    let mut img = vec![0u8; res * res * 3];
    let (mut far_pass, mut step_pass, mut tried) = (0, 0, 0);
    let (mut far_d, mut step_d) = (0.0f32, 0.0f32);
    while tried < n {
        env.sample_context(&mut rng);
        env.reset(&mut rng);
        let q1: f32 = env.state()[0];
        let states = [[q1, -2.55], [q1, 2.55], [q1, -2.43]];
        let mut zs = Vec::new();
        for s in &states {
            if env.set_state(s).is_err() || !env.reachable(s, s, 1e-3) {
                break;
            }
            env.render(&mut img).expect("render");
            zs.push(img.clone());
        }
        if zs.len() < 3 {
            continue;
        }
        tried += 1;
        env.render_scene(&mut scene).expect("scene");
        m.set_scene(&scene).expect("scene");
        let z: Vec<Vec<f32>> = zs.iter().map(|i| m.encode(i).expect("encode")).collect();
        let mut psi = [0.0f32; 1];
        m.log_density(&z[0], &z[1], &mut psi).expect("density");
        far_pass += usize::from(psi[0] >= th.tau_t);
        far_d += elast_plan::dist(&z[0], &z[1]) / th.r_neigh;
        m.log_density(&z[0], &z[2], &mut psi).expect("density");
        step_pass += usize::from(psi[0] >= th.tau_t);
        step_d += elast_plan::dist(&z[0], &z[2]) / th.r_neigh;
    }
    let k = n as f32;
    println!(
        "limit probe over {n} contexts: folded -2.55 vs +2.55: {:.2} r_neigh apart, density passes {far_pass}/{n}; one real step (-2.55 -> -2.43): {:.2} r_neigh, passes {step_pass}/{n}",
        far_d / k,
        step_d / k
    );
}

/// Does the learned model know what blocks a move? On random contexts,
/// walks of saturated random actions; for steps the simulator blocks (a
/// wall, the obstacle, the joint limit cut the motion) and for free steps:
/// the true latent step, the ensemble's predicted step and its error (in
/// `r_neigh`), and the share of predictions the planner would admit
/// (density >= `tau_t` and uncertainty <= `tau_e`). A model that predicts a
/// full step where the world blocks it lets the tree through the obstacle.
#[allow(dead_code)]
pub fn blocked_probe(
    env_name: &str,
    model_bytes: &[u8],
    n: usize,
    train_contexts: Option<Vec<Vec<f32>>>,
) {
    use elast_plan::LatentModel;
    use rand::{RngExt, SeedableRng};
    let mut m = elast_learn::LearnedModel::from_bytes(model_bytes).expect("model");
    let th = m.thresholds();
    let mut env = make_env(env_name, None, DEFAULT_RESOLUTION).expect("env");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let res = env.resolution();
    let (mut scene, mut img) = (vec![0u8; res * res * 3], vec![0u8; res * res * 3]);
    // [count, true step, predicted step, error, admitted] for blocked, free.
    let mut acc = [[0.0f64; 5]; 2];
    let dim = env.action_dim();
    let mut episode = 0;
    while acc[0][0] < n as f64 {
        match &train_contexts {
            Some(c) if !c.is_empty() => {
                env.set_context(&c[episode % c.len()]).expect("context");
            }
            _ => env.sample_context(&mut rng),
        }
        episode += 1;
        env.reset(&mut rng);
        env.render_scene(&mut scene).expect("scene");
        m.set_scene(&scene).expect("scene");
        for _ in 0..40 {
            let a: Vec<f32> = (0..dim)
                .map(|_| if rng.random::<bool>() { 1.0 } else { -1.0 })
                .collect();
            env.render(&mut img).expect("render");
            let z = m.encode(&img).expect("encode");
            let info = env.step(&a).expect("step");
            env.render(&mut img).expect("render");
            let z_next = m.encode(&img).expect("encode");
            let k = usize::from(!info.blocked);
            if k == 1 && acc[1][0] >= acc[0][0].max(1.0) {
                continue;
            }
            let (mut pred, mut unc, mut psi) = (vec![0.0; z.len()], [0.0f32], [0.0f32]);
            m.expand(&z, &a, &mut pred, &mut unc).expect("expand");
            m.log_density(&z, &pred, &mut psi).expect("density");
            let r = f64::from(th.r_neigh);
            let row = &mut acc[k];
            row[0] += 1.0;
            row[1] += f64::from(elast_plan::dist(&z, &z_next)) / r;
            row[2] += f64::from(elast_plan::dist(&z, &pred)) / r;
            row[3] += f64::from(elast_plan::dist(&z_next, &pred)) / r;
            row[4] += f64::from(u8::from(psi[0] >= th.tau_t && unc[0] <= th.tau_e));
        }
    }
    for (name, row) in ["blocked", "free"].iter().zip(acc) {
        let c = row[0].max(1.0);
        println!(
            "{name:8} steps {:5}: true step {:.2} r_neigh, predicted {:.2}, error {:.2}, admitted {:.2}",
            row[0],
            row[1] / c,
            row[2] / c,
            row[3] / c,
            row[4] / c
        );
    }
}

/// One query per case from the encoded start to the encoded goal, `depth` x
/// `n_iter` iterations stopping at the goal, under four threshold settings:
/// the model's, without the uncertainty test, without the density test, and
/// without both. Prints how many reach the goal region, and the mean closest
/// approach (in `r_neigh`) and rejection shares.
fn reach_probe(
    env_name: &str,
    bytes: &[u8],
    suite: &TestSuite,
    depth: usize,
    discard: Option<f32>,
) {
    const OFF: f32 = 1e30;
    let variants: [(&str, Option<f32>, Option<f32>); 4] = [
        ("model thresholds", None, None),
        ("no uncertainty test", None, Some(OFF)),
        ("no density test", Some(-OFF), None),
        ("neither", Some(-OFF), Some(OFF)),
    ];
    tch::set_num_threads(1);
    type Row = (bool, f32, f32, f32, f32, f32);
    let rows: Vec<Vec<Row>> = suite
        .cases
        .par_iter()
        .map(|case| {
            let (_, mut m, z0, zg) = encoded_case(env_name, bytes, case);
            let mut base = elast::planner_config(env_name);
            if discard.is_some() {
                base.r_discard_factor = discard;
            }
            let r_neigh = elast_plan::LatentModel::thresholds(&m).r_neigh;
            variants
                .iter()
                .map(|&(_, tau_t, tau_e)| {
                    let cfg = elast_plan::PlannerConfig {
                        tau_t,
                        tau_e,
                        stop_at_goal: true,
                        seed: episode_seed(0, case.id),
                        ..base.clone()
                    };
                    let mut p = elast_plan::Planner::new(cfg).expect("planner");
                    let r = p
                        .solve(
                            &mut m,
                            &z0,
                            &zg,
                            elast_plan::Termination::iterations(depth * base.n_iter),
                        )
                        .expect("solve");
                    let tried = r.stats.samples.max(1) as f32;
                    (
                        r.exact,
                        r.goal_distance / r_neigh,
                        r.stats.rejected_density as f32 / tried,
                        r.stats.rejected_uncertainty as f32 / tried,
                        r.stats.discarded as f32 / tried,
                        r.stats.nodes as f32,
                    )
                })
                .collect()
        })
        .collect();
    let n = rows.len().max(1) as f32;
    println!(
        "{} cases, one query of {depth} x n_iter iterations each (stop at the goal)",
        rows.len()
    );
    println!(
        "setting               reached  closest/r_neigh  rej.density  rej.uncertainty  discarded  nodes"
    );
    for (k, (name, _, _)) in variants.iter().enumerate() {
        let reached = rows.iter().filter(|r| r[k].0).count();
        let mean =
            |f: &dyn Fn(&Row) -> f32| -> f32 { rows.iter().map(|r| f(&r[k])).sum::<f32>() / n };
        println!(
            "{name:<21} {reached:>7}  {:>15.2}  {:>11.3}  {:>15.3}  {:>9.3}  {:>5.0}",
            mean(&|x| x.1),
            mean(&|x| x.2),
            mean(&|x| x.3),
            mean(&|x| x.4),
            mean(&|x| x.5)
        );
    }
    println!("per case (reached under each setting):");
    for (case, r) in suite.cases.iter().zip(&rows) {
        let marks: String = r.iter().map(|x| if x.0 { 'y' } else { '.' }).collect();
        println!("  case {:3}: {marks}  closest {:.2}", case.id, r[0].1);
    }
}

/// The ensemble's prediction chained along each case's witness actions,
/// against the encoded true latents: the error (in `r_neigh`) after 1, 5,
/// 10 and 20 steps, the one-step error from true latents, the share of the
/// witness's true transitions that pass `tau_t` and `tau_e`, and how far the
/// witness's last latent lies from the encoded goal.
fn drift_probe(env_name: &str, bytes: &[u8], suite: &TestSuite) {
    const AT: [usize; 4] = [1, 5, 10, 20];
    tch::set_num_threads(1);
    // Per case: chained error at AT (None past the witness), mean one-step
    // error, passes of tau_t and tau_e, steps, end-to-goal distance.
    type Row = ([Option<f32>; 4], f32, usize, usize, usize, f32);
    let rows: Vec<Row> = suite
        .cases
        .par_iter()
        .map(|case| {
            use elast_control::Encoder as _;
            use elast_plan::LatentModel as _;
            let (mut env, mut m, mut z, zg) = encoded_case(env_name, bytes, case);
            let th = m.thresholds();
            let mut image = vec![0u8; env.resolution() * env.resolution() * 3];
            let mut chained = z.clone();
            let dim = z.len();
            let (mut next, mut unc, mut psi) = (vec![0.0f32; dim], [0.0f32], [0.0f32]);
            let mut at = [None; 4];
            let (mut one_step, mut pass_t, mut pass_e) = (0.0f32, 0usize, 0usize);
            let steps = case.draft.witness.len();
            for (t, a) in case.draft.witness.iter().enumerate() {
                env.step(a).expect("step");
                env.render(&mut image).expect("render");
                let z1 = m.encode(&image, 1).expect("encode");
                m.expand(&z, a, &mut next, &mut unc).expect("expand");
                one_step += elast_plan::dist(&next, &z1) / th.r_neigh;
                pass_e += usize::from(unc[0] <= th.tau_e);
                m.log_density(&z, &z1, &mut psi).expect("density");
                pass_t += usize::from(psi[0] >= th.tau_t);
                let c = chained.clone();
                m.expand(&c, a, &mut chained, &mut unc).expect("expand");
                if let Some(k) = AT.iter().position(|&n| n == t + 1) {
                    at[k] = Some(elast_plan::dist(&chained, &z1) / th.r_neigh);
                }
                z = z1;
            }
            let end = elast_plan::dist(&z, &zg) / th.r_neigh;
            (
                at,
                one_step / steps.max(1) as f32,
                pass_t,
                pass_e,
                steps,
                end,
            )
        })
        .collect();
    let n = rows.len().max(1) as f32;
    println!(
        "{} cases: the ensemble chained along the witness (errors in r_neigh)",
        rows.len()
    );
    for (k, t) in AT.iter().enumerate() {
        let v: Vec<f32> = rows.iter().filter_map(|r| r.0[k]).collect();
        let mut sorted = v.clone();
        sorted.sort_by(f32::total_cmp);
        println!(
            "  after {t:2} steps: mean {:.2}, median {:.2} ({} cases)",
            v.iter().sum::<f32>() / v.len().max(1) as f32,
            sorted.get(sorted.len() / 2).copied().unwrap_or(f32::NAN),
            v.len()
        );
    }
    let total: usize = rows.iter().map(|r| r.4).sum();
    println!(
        "  one-step error from true latents: {:.2}; witness transitions passing tau_t {:.3}, tau_e {:.3}",
        rows.iter().map(|r| r.1).sum::<f32>() / n,
        rows.iter().map(|r| r.2).sum::<usize>() as f32 / total.max(1) as f32,
        rows.iter().map(|r| r.3).sum::<usize>() as f32 / total.max(1) as f32,
    );
    let ends: Vec<f32> = rows.iter().map(|r| r.5).collect();
    println!(
        "  witness end to encoded goal: mean {:.2} r_neigh; within the goal radius (1 r_neigh) in {} of {}",
        ends.iter().sum::<f32>() / n,
        ends.iter().filter(|&&e| e <= 1.0).count(),
        rows.len()
    );
}

/// `--discard F`: the planner's `r_discard` as F x `r_neigh`.
fn discard_factor(args: &[String]) -> Option<f32> {
    args.iter()
        .position(|a| a == "--discard")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
}

/// A case's env (at its start state, in its context) and the model with
/// the case's scene set, with the encoded start and goal.
fn encoded_case(
    env_name: &str,
    bytes: &[u8],
    case: &TestCase,
) -> (Box<dyn Env>, elast::Shared, Vec<f32>, Vec<f32>) {
    use elast_control::Encoder as _;
    let mut env = make_env(env_name, None, DEFAULT_RESOLUTION).expect("env");
    let start = EpisodeStart::prepare(env.as_mut(), case).expect("prepare");
    let mut m = elast::shared(bytes).expect("model");
    m.set_scene(&start.scene).expect("scene");
    let zg = m.encode(&start.goal_image, 1).expect("goal");
    let mut image = vec![0u8; env.resolution() * env.resolution() * 3];
    env.render(&mut image).expect("render");
    let z0 = m.encode(&image, 1).expect("start");
    (env, m, z0, zg)
}
