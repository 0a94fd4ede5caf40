//! Agents in closed loop in the simulator: ELAST-MPC with a perfect encoder
//! and the true model reaches goals; the oracle always does; random rarely.

use elast_control::agents::{ElastAgent, OracleAgent, RandomAgent};
use elast_control::{AgentError, Encoder, EpisodeTrace, TargetPolicy, TrueModel, run_episode};
use elast_plan::{ModelResult, PlannerConfig};
use elast_sim::make_env;
use elast_sim::render::world_to_pixel;
use elast_sim::testcases::generate;

/// Reads the block's position off the image: the centroid of green pixels,
/// mapped back to world coordinates. A perfect encoder for block worlds.
struct CentroidEncoder {
    resolution: usize,
}

impl Encoder for CentroidEncoder {
    fn latent_dim(&self) -> usize {
        2
    }
    fn set_scene(&mut self, _scene: &[u8]) -> Result<(), AgentError> {
        Ok(())
    }
    fn encode(&mut self, images: &[u8], n: usize) -> Result<Vec<f32>, AgentError> {
        let r = self.resolution;
        let mut out = Vec::new();
        for img in images.chunks_exact(r * r * 3).take(n) {
            let (mut sx, mut sy, mut sw) = (0.0f32, 0.0f32, 0.0f32);
            for (i, px) in img.chunks_exact(3).enumerate() {
                let w = (px[1] as f32 - px[0] as f32).max(0.0);
                sx += w * ((i % r) as f32 + 0.5);
                sy += w * ((i / r) as f32 + 0.5);
                sw += w;
            }
            if sw == 0.0 {
                return Err(AgentError::model("no agent in the image"));
            }
            let s = r as f32 / 2.0;
            out.extend([sx / sw / s - 1.0, 1.0 - sy / sw / s]);
        }
        Ok(out)
    }
}

/// Moves straight at the target (a perfect local policy in free space).
struct StraightPolicy;

impl TargetPolicy for StraightPolicy {
    fn act(&mut self, z: &[f32], target: &[f32]) -> Result<Vec<f32>, AgentError> {
        Ok(z.iter()
            .zip(target)
            .map(|(a, b)| ((b - a) / 0.1).clamp(-1.0, 1.0))
            .collect())
    }
}

#[test]
fn centroid_encoder_is_accurate() {
    let mut env = make_env("block-s", None, 64).unwrap();
    let mut enc = CentroidEncoder { resolution: 64 };
    let mut img = vec![0u8; 64 * 64 * 3];
    for p in [[0.0f32, 0.0], [-0.8, -0.8], [0.7, 0.6]] {
        env.set_state(&p).unwrap();
        env.render(&mut img).unwrap();
        let z = enc.encode(&img, 1).unwrap();
        let px = world_to_pixel(p, 64);
        assert!(
            (z[0] - p[0]).abs() < 0.01 && (z[1] - p[1]).abs() < 0.01,
            "{p:?} -> {z:?} ({px:?})"
        );
    }
}

#[test]
fn elast_mpc_with_a_perfect_encoder_and_the_true_model_reaches_goals() {
    let suite = generate("block-s", Some("medium"), None, 4, 77, &|_| {}).unwrap();
    let model = TrueModel::new(make_env("block-s", None, 32).unwrap(), 0).unwrap();
    let planner = PlannerConfig {
        n_iter: 20_000,
        seed: 9,
        ..PlannerConfig::default()
    };
    let mut agent = ElastAgent::new(
        CentroidEncoder { resolution: 64 },
        model,
        StraightPolicy,
        planner,
    );
    agent.replan_every = 5;
    let mut env = make_env("block-s", None, 64).unwrap();
    let mut successes = 0;
    for case in &suite.cases {
        let mut trace = EpisodeTrace::default();
        let rec = run_episode(env.as_mut(), &mut agent, case, 1, Some(&mut trace)).unwrap();
        assert_eq!(trace.states.len(), rec.steps + 1);
        assert!(!rec.planning_seconds.is_empty());
        successes += rec.success as usize;
        assert!(rec.success || rec.final_distance > 0.1);
    }
    assert!(
        successes >= 3,
        "ELAST-MPC solved only {successes} of 4 medium cases"
    );
}

#[test]
fn oracle_agent_solves_and_random_agent_mostly_fails() {
    let suite = generate("block-s", Some("hard"), None, 5, 3, &|_| {}).unwrap();
    let mut env = make_env("block-s", None, 32).unwrap();
    let mut oracle = OracleAgent::new(make_env("block-s", None, 32).unwrap());
    let mut random = RandomAgent::default();
    let (mut o, mut r) = (0, 0);
    for case in &suite.cases {
        let rec = run_episode(env.as_mut(), &mut oracle, case, 0, None).unwrap();
        assert!(rec.steps <= 100);
        o += rec.success as usize;
        r += run_episode(env.as_mut(), &mut random, case, 0, None)
            .unwrap()
            .success as usize;
    }
    assert_eq!(o, 5);
    assert!(r <= 1, "random solved {r} of 5 hard cases");
}

/// A latent model whose transitions can all be switched off between steps.
struct Switchable {
    inner: elast_plan::toy::ToyModel,
    open: std::rc::Rc<std::cell::Cell<bool>>,
}

impl elast_plan::LatentModel for Switchable {
    fn latent_dim(&self) -> usize {
        self.inner.latent_dim()
    }
    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }
    fn thresholds(&self) -> elast_plan::ModelThresholds {
        self.inner.thresholds()
    }
    fn expand(&mut self, z: &[f32], a: &[f32], next: &mut [f32], u: &mut [f32]) -> ModelResult {
        self.inner.expand(z, a, next, u)
    }
    fn log_density(&mut self, z: &[f32], z_next: &[f32], out: &mut [f32]) -> ModelResult {
        self.inner.log_density(z, z_next, out)?;
        if !self.open.get() {
            out.fill(elast_plan::toy::ToyModel::IMPOSSIBLE);
        }
        Ok(())
    }
}

/// Reads the latent from the first two little-endian f32s of the "image".
struct BytesEncoder;

impl Encoder for BytesEncoder {
    fn latent_dim(&self) -> usize {
        2
    }
    fn set_scene(&mut self, _scene: &[u8]) -> Result<(), AgentError> {
        Ok(())
    }
    fn encode(&mut self, images: &[u8], _n: usize) -> Result<Vec<f32>, AgentError> {
        Ok(images[..8]
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect())
    }
}

/// ELAST-MPC on a latent-only toy model with `n_iter` iterations per query.
fn toy_agent<M: elast_plan::LatentModel>(
    model: M,
    n_iter: usize,
) -> ElastAgent<BytesEncoder, M, StraightPolicy> {
    let cfg = PlannerConfig {
        n_iter,
        ..PlannerConfig::default()
    };
    ElastAgent::new(BytesEncoder, model, StraightPolicy, cfg)
}

/// One decision of a toy agent at latent `z`.
fn act_at(
    agent: &mut dyn elast_control::Agent,
    z: [f32; 2],
    step: usize,
) -> elast_control::Decision {
    let image = latent_image(z);
    let obs = elast_control::Observation {
        image: &image,
        state: &[],
        step,
    };
    agent.act(&obs).unwrap()
}

/// Starts an episode of a latent-only toy task with goal latent `goal`.
fn begin_toy(agent: &mut dyn elast_control::Agent, goal: &[u8], goal_state: [f32; 2], seed: u64) {
    agent
        .begin(&elast_control::EpisodeSetup {
            env: "toy",
            context: &[],
            scene_image: &[],
            goal_image: goal,
            goal_state: &goal_state,
            resolution: 0,
            action_dim: 2,
            max_steps: 10,
            seed,
        })
        .unwrap();
}

fn latent_image(z: [f32; 2]) -> Vec<u8> {
    z.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// A toy agent on the open box whose density can be switched off (every
/// later query approximate), and the switch.
fn switchable_toy_agent() -> (
    ElastAgent<BytesEncoder, Switchable, StraightPolicy>,
    std::rc::Rc<std::cell::Cell<bool>>,
) {
    let open = std::rc::Rc::new(std::cell::Cell::new(true));
    let model = Switchable {
        inner: elast_plan::toy::ToyModel::open(),
        open: open.clone(),
    };
    (toy_agent(model, 2000), open)
}

/// After an exact plan, a replan that only finds an approximate path keeps
/// the exact plan (and switching the option off takes the new one).
#[test]
fn elast_agent_keeps_an_exact_plan_over_an_approximate_replan() {
    for keep in [true, false] {
        let (mut agent, open) = switchable_toy_agent();
        agent.keep_exact_plan = keep;
        begin_toy(&mut agent, &latent_image([0.6, 0.6]), [0.6, 0.6], 3);
        let first = act_at(&mut agent, [-0.6, -0.6], 0);
        let first_plan = first.plan.unwrap();
        let end = first_plan.last().unwrap();
        assert!(
            elast_plan::dist(end, &[0.6, 0.6]) <= 0.1,
            "the open box is solved exactly: ends at {end:?}"
        );
        open.set(false);
        let second = act_at(&mut agent, [-0.55, -0.55], 1);
        let second_plan = second.plan.unwrap();
        if keep {
            assert_eq!(second_plan, first_plan, "kept the exact plan");
            assert!(second.action[0] > 0.0 && second.action[1] > 0.0);
        } else {
            assert_eq!(second_plan.len(), 1, "only the root: {second_plan:?}");
        }
    }
}

/// With `keep_stall`, an agent that stays where it is while replans only
/// find approximate paths (the world holds it short of the kept plan's next
/// node) follows an approximate replan after `keep_stall` kept ones; one
/// that moves along the kept plan keeps it. Without the rule the stalled
/// agent keeps the plan to the end.
#[test]
fn elast_agent_releases_a_kept_plan_that_stalls() {
    for (stall, moving) in [(Some(3), false), (Some(3), true), (None, false)] {
        let (mut agent, open) = switchable_toy_agent();
        agent.keep_stall = stall;
        begin_toy(&mut agent, &latent_image([0.6, 0.6]), [0.6, 0.6], 3);
        let plan = act_at(&mut agent, [-0.6, -0.6], 0).plan.unwrap();
        assert!(plan.len() >= 8, "a long exact plan: {} nodes", plan.len());
        open.set(false);
        for step in 1..8 {
            let z = if moving { &plan[step] } else { &plan[0] };
            act_at(&mut agent, [z[0], z[1]], step);
        }
        let released = stall.is_some() && !moving;
        assert_eq!(
            agent.holds_exact_plan(),
            !released,
            "stall {stall:?}, moving {moving}"
        );
        let kept = if released { 3 } else { 7 };
        assert_eq!(
            agent.kept_replans(),
            kept,
            "stall {stall:?}, moving {moving}"
        );
    }
}

/// With a budget too small to cross the box, the first query only reaches
/// the goal when the agent may search longer while it has no exact plan.
#[test]
fn elast_agent_searches_longer_while_it_has_no_exact_plan() {
    for unsolved in [None, Some(20_000)] {
        let mut agent = toy_agent(elast_plan::toy::ToyModel::s_corridor(), 100);
        agent.unsolved_iterations = unsolved;
        let goal = latent_image([0.7, 0.7]);
        begin_toy(&mut agent, &goal, [0.7, 0.7], 5);
        let plan = act_at(&mut agent, [-0.7, -0.7], 0).plan.unwrap();
        let reached = elast_plan::dist(plan.last().unwrap(), &[0.7, 0.7]) <= 0.1;
        assert_eq!(
            reached,
            unsolved.is_some(),
            "unsolved budget {unsolved:?}: path of {} nodes ends at {:?}",
            plan.len(),
            plan.last()
        );
    }
}

/// With `reuse_tree`, a replan after a step along an exact plan re-roots
/// the tree it came from and stays exact on 100 iterations; without it,
/// 100 iterations from the new latent do not reach the goal.
#[test]
fn elast_agent_reusing_its_tree_replans_exactly_on_a_small_budget() {
    for reuse in [None, Some(100)] {
        let mut agent = toy_agent(elast_plan::toy::ToyModel::s_corridor(), 100);
        agent.unsolved_iterations = Some(20_000);
        agent.keep_exact_plan = false;
        agent.reuse_tree = reuse;
        let goal = [0.7, 0.7];
        begin_toy(&mut agent, &latent_image(goal), goal, 5);
        let first = act_at(&mut agent, [-0.7, -0.7], 0).plan.unwrap();
        assert!(elast_plan::dist(first.last().unwrap(), &goal) <= 0.1);
        let next: [f32; 2] = [first[1][0], first[1][1]];
        let second = act_at(&mut agent, next, 1).plan.unwrap();
        assert_eq!(
            second[0],
            next.to_vec(),
            "the replan is rooted at the agent"
        );
        let reached = elast_plan::dist(second.last().unwrap(), &goal) <= 0.1;
        assert_eq!(reached, reuse.is_some(), "reuse {reuse:?}");
    }
}

/// An agent that does not move (the world stops it where the model lets it
/// go) makes no progress on its re-rooted plan: after `reuse_stall`
/// replans it grows a new tree. Without the rule it never does.
#[test]
fn elast_agent_grows_a_new_tree_when_its_reused_plan_stalls() {
    for (stall, want_more) in [(3, true), (usize::MAX, false)] {
        let mut agent = toy_agent(elast_plan::toy::ToyModel::s_corridor(), 100);
        agent.unsolved_iterations = Some(20_000);
        agent.reuse_tree = Some(100);
        agent.reuse_stall = stall;
        let goal = [0.7, 0.7];
        begin_toy(&mut agent, &latent_image(goal), goal, 5);
        for step in 0..10 {
            act_at(&mut agent, [-0.7, -0.7], step);
        }
        assert!(agent.holds_exact_plan());
        assert_eq!(
            agent.new_trees() > 1,
            want_more,
            "stall {stall}: {} new trees",
            agent.new_trees()
        );
    }
}

/// A tree growing in slices while the world holds the agent still (the
/// held plan no longer shortens) fails after `reuse_stall` slices, and the
/// next new tree is grown whole: following a held plan into a wall while
/// slices grow one after another stranded block-s episodes (README,
/// "Design choices").
#[test]
fn elast_agent_grows_whole_trees_after_its_slices_stall() {
    let mut agent = toy_agent(elast_plan::toy::ToyModel::open(), 2000);
    agent.unsolved_iterations = Some(20_000);
    agent.reuse_tree = Some(100);
    agent.reuse_stall = 3;
    agent.grow_in_slices = true;
    let goal = [-0.3, 0.0];
    begin_toy(&mut agent, &latent_image(goal), goal, 5);
    act_at(&mut agent, [-0.6, 0.0], 0);
    assert!(agent.holds_exact_plan());
    for step in 1..4 {
        act_at(&mut agent, [0.9, 0.9], step);
    }
    assert!(
        agent.largest_replan() <= 200,
        "slices before the stall: {}",
        agent.largest_replan()
    );
    for step in 4..8 {
        act_at(&mut agent, [0.9, 0.9], step);
    }
    assert!(
        agent.largest_replan() >= 2000,
        "a whole tree after the stalled slices: {}",
        agent.largest_replan()
    );
}

/// With `grow_in_slices`, the new tree an agent grows after its re-rooted
/// tree lost the goal region (here: the agent is carried far from every
/// node) comes `reuse_tree` iterations a decision while the held plan is
/// followed; grown whole, it costs one decision the query's whole budget.
#[test]
fn elast_agent_grows_new_trees_in_slices_when_asked() {
    for sliced in [false, true] {
        let mut agent = toy_agent(elast_plan::toy::ToyModel::open(), 2000);
        agent.unsolved_iterations = Some(20_000);
        agent.reuse_tree = Some(100);
        agent.grow_in_slices = sliced;
        let goal = [-0.3, 0.0];
        begin_toy(&mut agent, &latent_image(goal), goal, 5);
        let first = act_at(&mut agent, [-0.6, 0.0], 0).plan.unwrap();
        assert!(agent.holds_exact_plan());
        let mut plans = vec![first];
        for step in 1..6 {
            plans.push(act_at(&mut agent, [0.9, 0.9], step).plan.unwrap());
        }
        assert!(agent.new_trees() > 1, "sliced {sliced}: no new tree");
        if sliced {
            assert!(
                agent.largest_replan() <= 200,
                "a replan grew {} iterations",
                agent.largest_replan()
            );
            // While the new tree grows, the held plan is what the agent
            // follows: consecutive decisions hand out the same plan.
            assert!(plans.windows(2).any(|w| w[0] == w[1]));
        } else {
            assert!(
                agent.largest_replan() >= 2000,
                "a new tree grown whole: {}",
                agent.largest_replan()
            );
        }
    }
}
