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
//! MODEL SUITE [N] [--train-contexts DATA] [--full-speed] [--no-keep]
//! [--keep-stall K] [--deep K]
//! [--goal-radius K] [--no-oracle] [--discard F] [--p-goal P] [--recover]
//! [--shoot K] [--saturated-expansions] [--experience] [--real-time]`
//! (`--full-speed`: actions stretched to the bound, `ElastAgent::full_speed`;
//! `--no-keep`: follow every replan; `--keep-stall K`: follow an approximate
//! replan after K kept ones that did not shorten the kept plan
//! (`ElastAgent::keep_stall`; 0: never, the default outside the cable's
//! preset); `--deep K`: K x `n_iter` iterations
//! while no exact plan is held; `--goal-radius K`: the planner's goal region
//! K x `r_neigh`; `--no-oracle`: skip the oracle's episodes; `--discard F`:
//! `r_discard` = F x `r_neigh`, also in the reach probes; `--p-goal P`: the
//! planner's `p_goal` (its `p_bias` takes up the difference), also in the
//! reach probes; `--shoot K`: the policy's action replaced by the best of
//! it and a K x K grid of actions by the ensemble's predicted distance to
//! the subgoal (`shoot.rs`: the policy or the plan, when the agent stalls);
//! `--saturated-expansions`: the tree's random actions stretched to the
//! action bound, in episodes and reach probes (`saturate.rs`); `--experience`:
//! the ensemble's predictions corrected by the episode's own steps
//! (`experience.rs`: a step the world blocked stays blocked); `--real-time`:
//! the `elast-rt` agent (`Variant::RealTime`); `--recover`: after
//! each ELAST failure, the oracle from the state it ended in, with a whole
//! budget, and the cable's gripper and centroid errors at the end: whether
//! the goal is still reachable from where the planner's route left it).
//! Also a per-case witness-following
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
//! and uncertainty tests; `... ENV MODEL SUITE N --true-reach-probe [K]`:
//! the same query on the simulator's own dynamics, encoded (whether the
//! ensemble or the latent space keeps the tree from the goal,
//! `true_reach.rs`); `... ENV MODEL SUITE N --descent-probe`: whether the
//! latent distance to the goal falls along each witness route (`descent.rs`:
//! the climb an approximate plan would have to make); `... cable MODEL
//! SUITE N --straight-walk`: the
//! gripper walked straight at the goal's (no model); `... cable MODEL
//! SUITE N --side-probe`: whether the encoder tells which way round the
//! pole the cable goes (`probes::side_probe`); `... planar-robot MODEL
//! SUITE N --manifold`: the episodes as usual, then how far their latents,
//! subgoals and exact plans lie from the encoded poses of the arm
//! (`manifold.rs`: whether a plan is one the arm can follow); `...
//! planar-robot MODEL SUITE N --mirror-probe`: the latent distance between
//! poses with the same end effector and the elbow bent either way; `...
//! planar-robot MODEL SUITE N --fold-probe`: whether poses far apart in
//! joint space lie close in the latent.
//!
//! With `--train-contexts DATA`, each case's context is replaced by one of
//! the dataset's training contexts (start and goal kept; cases whose start
//! or goal collide there are skipped): success there and not on new contexts
//! is a generalisation failure.

mod descent;
mod experience;
mod manifold;
mod probes;
mod recovery;
mod saturate;
mod shoot;
mod true_reach;

use std::path::PathBuf;

use rayon::prelude::*;

use elast_control::{Agent, EpisodeStart, Observation};
use elast_runner::evaluate::episode_seed;
use elast_runner::method::{Method, elast};
use elast_sim::testcases::{TestCase, TestSuite};
use elast_sim::{DEFAULT_RESOLUTION, Env, make_env};

use probes::{blocked_probe, drift_probe, limit_probe, reach_probe, side_probe, straight_walk};
use recovery::{Recovery, print_recoveries, recovery};

#[derive(Default, Clone)]
struct Anatomy {
    success: bool,
    steps: usize,
    exact_share: f32,
    /// Share of decisions whose replan was passed over for the held exact
    /// plan (`ElastAgent::kept_replans`).
    kept_share: f32,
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
    /// The state at the episode's end (for `--recover`).
    end: Vec<f32>,
    /// Mean distance from the latent to the subgoal the policy is handed,
    /// in reach radii, and the share of decisions where it lies beyond
    /// `FAR_SUBGOAL` radii: farther than the policy's training targets
    /// (at most `max_horizon` steps ahead), where it regresses to the
    /// random walk's mean action, zero.
    subgoal_dist: f32,
    far_subgoal: f32,
    /// The decisions, kept for `--manifold` (empty without it).
    trace: Vec<manifold::Decision>,
    /// `--manifold`: how far the episode's latents, subgoals and exact
    /// plans lie from the arm's encoded poses.
    off: manifold::OffManifold,
}

/// A subgoal beyond this many reach radii counts as far (`Anatomy`).
const FAR_SUBGOAL: f32 = 3.0;

/// The subgoal the agent hands its policy, replayed from its decisions
/// (`elast_control::agents::path_follower::subgoal` with the agent's
/// cursor: reset to node 1 when a new plan is adopted, kept while the
/// same plan is followed).
#[derive(Default)]
struct SubgoalReplay {
    plan: Vec<Vec<f32>>,
    cursor: usize,
}

impl SubgoalReplay {
    fn target(&mut self, plan: &[Vec<f32>], z: &[f32], reach: f32, goal: &[f32]) -> Vec<f32> {
        if plan != self.plan.as_slice() {
            self.plan = plan.to_vec();
            self.cursor = 1.min(plan.len().saturating_sub(1));
        }
        elast_control::agents::subgoal(&self.plan, &mut self.cursor, z, reach, goal)
    }
}

fn run<A: Agent + ?Sized>(
    env: &mut dyn Env,
    agent: &mut A,
    case: &TestCase,
    seed: u64,
    exact: impl Fn(&A) -> Option<bool>,
    subgoals: Option<(f32, elast::Shared)>,
    memory: Option<&experience::Handle>,
) -> Anatomy {
    let d = &case.draft;
    if let Some(m) = memory {
        m.borrow_mut().clear();
    }
    let start = EpisodeStart::prepare(env, case).expect("prepare");
    let name = env.name().to_string();
    let setup = start.setup(&name, env, case, seed);
    agent.begin(&setup).expect("begin");
    // The subgoal replay's reach and goal latent (as the agent encodes it).
    let subgoals = subgoals.map(|(reach, mut enc)| {
        let goal = elast_control::agent::encode_goal(&mut enc, &setup).expect("goal");
        (reach, goal)
    });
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
    let mut replay = SubgoalReplay::default();
    let (mut sub_sum, mut sub_far, mut sub_n) = (0.0f32, 0usize, 0usize);
    while a.steps < env.max_steps() && !env.is_success(&state, &d.goal) {
        env.render(&mut image).expect("render");
        let dec = agent
            .act(&Observation {
                image: &image,
                state: &state,
                step: a.steps,
            })
            .expect("act");
        if let (Some(m), Some(z)) = (memory, &dec.latent) {
            m.borrow_mut().observe(z, &dec.action);
        }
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
        let mut sub_d = -1.0;
        if let (Some((reach, goal)), Some(plan), Some(z)) = (&subgoals, &dec.plan, &dec.latent) {
            let t = replay.target(plan, z, *reach, goal);
            sub_d = elast_plan::dist(&t, z) / reach;
            if manifold::on() {
                a.trace.push(manifold::Decision {
                    state: state.clone(),
                    z: z.clone(),
                    subgoal: t.clone(),
                    plan: plan.clone(),
                    exact: exact(agent) == Some(true),
                });
            }
            sub_sum += sub_d;
            sub_far += usize::from(sub_d > FAR_SUBGOAL);
            sub_n += 1;
        }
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
                "step {:2} q [{:+.2} {:+.2}] goal [{:+.2} {:+.2}] a [{:+.2} {:+.2}] exact {:?} plan {plan:3} |z-plan_end| {:.2} end->now {:.2} |z-subgoal|/reach {sub_d:.2} |z-goal|/reach {:.2} true {:.3}",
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
                subgoals
                    .as_ref()
                    .map_or(-1.0, |(reach, goal)| elast_plan::dist(goal, &z) / reach),
                env.distance(&state, &d.goal),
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
    a.end = state.clone();
    a.subgoal_dist = sub_sum / sub_n.max(1) as f32;
    a.far_subgoal = sub_far as f32 / sub_n.max(1) as f32;
    a.root_in_goal =
        root_only.iter().filter(|&&r| r).count() as f32 / root_only.len().max(1) as f32;
    a
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let _ = saturate::ON.set(args.iter().any(|a| a == "--saturated-expansions"));
    let _ = manifold::ON.set(args.iter().any(|a| a == "--manifold"));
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
    if args.iter().any(|a| a == "--fold-probe") {
        let mut suite = TestSuite::load(&PathBuf::from(&args[3])).expect("load suite");
        if let Some(i) = args.iter().position(|a| a == "--train-contexts") {
            suite = probes::on_train_contexts(&env_name, suite, &args[i + 1]);
        }
        let n = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(20);
        manifold::fold_probe(&bytes, &suite, n);
        return;
    }
    if args.iter().any(|a| a == "--mirror-probe") {
        let suite = TestSuite::load(&PathBuf::from(&args[3])).expect("load suite");
        let n = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(20);
        manifold::mirror_probe(&bytes, &suite, n);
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
    if args.iter().any(|a| a == "--side-probe") {
        side_probe(&bytes, &suite);
        return;
    }
    if args.iter().any(|a| a == "--straight-walk") {
        straight_walk(&suite);
        return;
    }
    if args.iter().any(|a| a == "--drift-probe") {
        drift_probe(&env_name, &bytes, &suite);
        return;
    }
    if args.iter().any(|a| a == "--descent-probe") {
        let episodes = args
            .iter()
            .position(|a| a == "--episodes")
            .and_then(|i| args.get(i + 1));
        descent::descent_probe(&env_name, &bytes, &suite, episodes.map(String::as_str));
        return;
    }
    if let Some(i) = args.iter().position(|a| a == "--true-reach-probe") {
        let depth = args.get(i + 1).and_then(|s| s.parse().ok()).unwrap_or(1);
        true_reach::true_reach_probe(&env_name, &bytes, &suite, depth, &|c| tune(&args, c));
        return;
    }
    if let Some(i) = args.iter().position(|a| a == "--reach-probe") {
        let depth = args.get(i + 1).and_then(|s| s.parse().ok()).unwrap_or(16);
        reach_probe(&env_name, &bytes, &suite, depth, &|c| tune(&args, c));
        return;
    }
    if let Some(i) = args.iter().position(|a| a == "--train-contexts") {
        suite = probes::on_train_contexts(&env_name, suite, &args[i + 1]);
    }
    let full_speed = args.iter().any(|a| a == "--full-speed");
    let no_keep = args.iter().any(|a| a == "--no-keep");
    let deep: Option<usize> = args
        .iter()
        .position(|a| a == "--deep")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok());
    let skip_oracle = args.iter().any(|a| a == "--no-oracle");
    let shoot_grid: Option<usize> = args
        .iter()
        .position(|a| a == "--shoot")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok());
    let keep_stall: Option<usize> = args
        .iter()
        .position(|a| a == "--keep-stall")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok());
    let recover = args.iter().any(|a| a == "--recover");
    let experience = args.iter().any(|a| a == "--experience");
    let real_time = args.iter().any(|a| a == "--real-time");
    tch::set_num_threads(1);
    let rows: Vec<Row> = suite
        .cases
        .par_iter()
        .map(|case| {
            let mut world = make_env(&env_name, None, DEFAULT_RESOLUTION).expect("env");
            let seed = episode_seed(0, case.id);
            let variant = if real_time {
                elast::Variant::RealTime
            } else {
                elast::Variant::Tuned
            };
            let (mut agent, memory) = with_policy(
                elast::agent_with(elast::shared(&bytes).expect("model"), &env_name, variant),
                shoot_grid,
                experience,
            );
            agent.full_speed = full_speed;
            agent.keep_exact_plan = !no_keep;
            if let Some(k) = keep_stall {
                agent.keep_stall = (k > 0).then_some(k);
            }
            if let Some(k) = deep {
                agent.unsolved_iterations = Some(k * agent.planner.n_iter);
            }
            tune(&args, &mut agent.planner);
            let reach = elast_plan::LatentModel::thresholds(&agent.model).r_neigh;
            let replay = Some((reach, agent.encoder.clone()));
            let mut e = run(
                world.as_mut(),
                &mut agent,
                case,
                seed,
                |a| Some(a.holds_exact_plan()),
                replay,
                Some(&memory),
            );
            e.kept_share = agent.kept_replans() as f32 / e.steps.max(1) as f32;
            if manifold::on() && env_name == "planar-robot" {
                let grid = manifold::Manifold::of_case(&bytes, case);
                e.off = manifold::measure(&grid, &e.trace);
                e.trace.clear();
            }
            let (w, wa) = follow_witness(world.as_mut(), &bytes, case, seed, full_speed);
            let mut oracle = Method::Oracle
                .agent(&elast_sim::World::builtin(&env_name).expect("env"), None)
                .expect("oracle");
            let o = if skip_oracle {
                Anatomy::default()
            } else {
                run(
                    world.as_mut(),
                    oracle.as_mut(),
                    case,
                    seed,
                    |_| None,
                    None,
                    None,
                )
            };
            let r = recover.then(|| recovery(&env_name, &bytes, case, &e.end, !e.success));
            (case.id, case.witness_steps, e, o, (w, wa), r)
        })
        .collect();
    println!(
        "case ok follow steps(e/o/w) exact  |a|(e/o)  sat(e/o)  blocked(e/o) base(e/w) closest at-limit last root-in-goal |z-subgoal|(e/w) far(e/w) kept"
    );
    let mut sum = [0.0f32; 13];
    let mut split = [[0usize; 2]; 2];
    for (id, w, e, o, (followed, fa), _) in &rows {
        split[usize::from(e.success)][usize::from(*followed)] += 1;
        let case = suite.cases.iter().find(|c| c.id == *id).expect("case");
        let wbase: f32 = case.draft.witness.iter().map(|a| a[0]).sum();
        println!(
            "{id:4} {} {} {:3}/{:3}/{w:3}  {:.2}  {:.2}/{:.2}  {:.2}/{:.2}  {:.2}/{:.2}  {:+6.1}/{:+6.1} {:.2} {:.2} {:.2} {:.2} {:.2}/{:.2} {:.2}/{:.2} {:.2}",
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
            e.root_in_goal,
            e.subgoal_dist,
            fa.subgoal_dist,
            e.far_subgoal,
            fa.far_subgoal,
            e.kept_share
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
            e.subgoal_dist,
            fa.subgoal_dist,
            e.far_subgoal,
            fa.far_subgoal,
            e.kept_share,
        ]) {
            *s += v;
        }
    }
    let k = rows.len().max(1) as f32;
    println!(
        "ELAST x witness following: both {} / ELAST only {} / following only {} / neither {}",
        split[1][1], split[1][0], split[0][1], split[0][0]
    );
    if recover {
        print_recoveries(&rows);
    }
    println!(
        "mean: success {:.2} exact {:.2} |a| {:.2}/{:.2} saturated {:.2}/{:.2} blocked {:.2} base-sign-as-witness {:.2} |z-subgoal|/reach {:.2}/{:.2} far {:.2}/{:.2} kept {:.2}",
        sum[0] / k,
        sum[1] / k,
        sum[2] / k,
        sum[3] / k,
        sum[4] / k,
        sum[5] / k,
        sum[6] / k,
        sum[7] / k,
        sum[8] / k,
        sum[9] / k,
        sum[10] / k,
        sum[11] / k,
        sum[12] / k
    );
    if manifold::on() {
        let m: Vec<manifold::Row> = rows
            .iter()
            .map(|(id, _, e, ..)| (*id, e.success, e.kept_share, e.off))
            .collect();
        manifold::print(&m);
    }
}

/// The runner's agent with its policy replaced (`--shoot K`: refined by
/// one-step shooting on the ensemble, `shoot.rs`) and its expansions
/// stretched (`--saturated-expansions`) and corrected by the episode's own
/// steps (`--experience`, through the memory handle returned beside it),
/// every other setting kept.
fn with_policy(
    a: elast_control::agents::ElastAgent<elast::Shared, elast::Shared, elast::Shared>,
    shoot_grid: Option<usize>,
    experience: bool,
) -> (
    elast_control::agents::ElastAgent<
        elast::Shared,
        saturate::Saturating<experience::Experienced<elast::Shared>>,
        shoot::Policy,
    >,
    experience::Handle,
) {
    let policy = match shoot_grid {
        Some(grid) => shoot::Policy::Shooting {
            model: a.policy.clone(),
            grid,
        },
        None => shoot::Policy::Learned(a.policy.clone()),
    };
    let memory = experience::Handle::default();
    let model = saturate::Saturating {
        inner: experience::Experienced {
            inner: a.model.clone(),
            memory: memory.clone(),
            on: experience,
        },
        on: saturate::on(),
    };
    let mut b =
        elast_control::agents::ElastAgent::new(a.encoder.clone(), model, policy, a.planner.clone());
    b.termination = a.termination;
    b.replan_every = a.replan_every;
    b.reach_radius = a.reach_radius;
    b.keep_exact_plan = a.keep_exact_plan;
    b.keep_stall = a.keep_stall;
    b.unsolved_iterations = a.unsolved_iterations;
    b.full_speed = a.full_speed;
    b.reuse_tree = a.reuse_tree;
    b.reuse_stall = a.reuse_stall;
    b.grow_in_slices = a.grow_in_slices;
    (b, memory)
}

/// Whether the local policy, handed the encoded states of the case's
/// witness route as its path, reaches the goal (the planner left out).
fn follow_witness(
    env: &mut dyn Env,
    bytes: &[u8],
    case: &TestCase,
    seed: u64,
    full_speed: bool,
) -> (bool, Anatomy) {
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
    let replay = Some((reach, agent.encoder.clone()));
    let a = run(env, &mut agent, case, seed, |_| None, replay, None);
    (env.is_success(&env.state(), &d.goal), a)
}

pub(crate) type Row = (
    usize,
    usize,
    Anatomy,
    Anatomy,
    (bool, Anatomy),
    Option<Recovery>,
);

/// The planner settings the command line overrides, in episodes and in the
/// reach probes: `--discard F` (`r_discard` = F x `r_neigh`), `--p-goal P`
/// (the share of picks of the node nearest the goal, taken from the
/// inverse-neighbour share so that the three still sum to 1) and
/// `--goal-radius K` (the goal region's radius, K x `r_neigh`).
fn tune(args: &[String], cfg: &mut elast_plan::PlannerConfig) {
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
    };
    if let Some(f) = value("--discard").and_then(|s| s.parse().ok()) {
        cfg.r_discard_factor = Some(f);
    }
    if let Some(p) = value("--p-goal").and_then(|s| s.parse::<f64>().ok()) {
        cfg.p_bias += cfg.p_goal - p;
        cfg.p_goal = p;
    }
    if let Some(k) = value("--goal-radius").and_then(|s| s.parse::<f32>().ok()) {
        cfg.goal_radius_factor = Some(k);
    }
}

/// A case's env (at its start state, in its context) and the model with
/// the case's scene set, with the encoded start and goal.
pub(crate) fn encoded_case(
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
