//! ELAST-MPC: the ELAST planner in a model-predictive loop (paper Fig. 1c).

use std::time::Instant;

use elast_plan::{LatentModel, PlanResult, Planner, PlannerConfig, Termination, Tree, dist};

use super::path_follower::{act_toward, subgoal};

use crate::agent::{
    Agent, AgentError, Decision, Encoder, EpisodeSetup, Observation, TargetPolicy, encode_goal,
};

/// ELAST in model-predictive control (paper Fig. 1c): every step encode the
/// observation; every `replan_every` steps grow a new tree from the current
/// latent to the goal's; hand the first path node not yet within reach to the
/// local policy.
pub struct ElastAgent<E, M, P> {
    pub encoder: E,
    pub model: M,
    pub policy: P,
    pub planner: PlannerConfig,
    pub termination: Termination,
    /// Replan period `R` (SPEC §5: 1).
    pub replan_every: usize,
    /// A path node closer than this to the current latent counts as reached
    /// (default: the model's `r_neigh`).
    pub reach_radius: Option<f32>,
    /// When a replan only finds an approximate path (no node reached the
    /// goal region) but the plan being followed reached it, keep following
    /// the old plan. Not in the paper, which is silent on it; the nearest
    /// node of an approximate tree often lies across a wall from the goal,
    /// and switching to it strands the agent there (measured in the README).
    pub keep_exact_plan: bool,
    /// With `keep_exact_plan`: after this many kept replans in a row that
    /// did not shorten the kept plan's remaining length (from the current
    /// latent along the nodes not yet reached) by half a reach radius below
    /// its best, the next approximate replan is followed instead. `None`
    /// (the default): a kept plan is kept for as long as replans stay
    /// approximate. A kept plan was grown from an earlier latent; where the
    /// world does not allow its next move (the cable's gripper held at a
    /// subgoal no action nears) it strands the agent for the rest of the
    /// episode (README, "Design choices").
    pub keep_stall: Option<usize>,
    /// Iteration budget of a query made while the agent follows no exact
    /// plan (the first query, and after approximate ones): the tree grows
    /// until a node reaches the goal region or this many iterations pass.
    /// `None`: `n_iter`, like every query. Not in the paper; far goals need
    /// deeper trees than 5000 iterations grow on learned latents (README).
    pub unsolved_iterations: Option<usize>,
    /// Stretch the policy's action to the action bound (its largest
    /// component at +-1, direction kept) while the subgoal is farther than
    /// the reach radius. Off by default, as in the paper: the policy
    /// regresses on a random walk's actions and moves at about half the
    /// speed the env allows; stretched, planar-robot successes take 41.6
    /// steps instead of 57.7, at the same success rate (README, "Design
    /// choices").
    pub full_speed: bool,
    /// Real-time replanning (beyond the paper; `None`, the paper's, grows
    /// a new tree every replan): while an exact plan is held, a replan
    /// re-roots the tree that plan came from at the current latent
    /// (`Planner::solve_reusing`) and grows it by this many iterations
    /// only. When the re-rooted tree holds no exact plan, the agent queries
    /// afresh as without it.
    pub reuse_tree: Option<usize>,
    /// With `reuse_tree`: when this many re-rooted replans in a row have
    /// not shortened the plan's remaining cost by half a reach radius below
    /// its best since the last new tree, the next replan grows a new tree.
    /// A re-rooted tree keeps its routes, so an agent the world stops short
    /// of a subgoal (a move the model allows and the world does not) would
    /// follow the same plan for the rest of the episode; a new tree, as
    /// every replan of the paper's, draws other routes (README, "Design
    /// choices").
    pub reuse_stall: usize,
    /// With `reuse_tree`: a new tree wanted while an exact plan is held
    /// (after its re-rooted tree lost the goal region or stalled) grows
    /// `reuse_tree` iterations per replan, re-rooted at each new latent,
    /// while the agent goes on following the held plan; it replaces that
    /// plan as soon as it reaches the goal region (later re-rooted replans
    /// go on shortening it), or once it has grown the query's whole
    /// iteration budget. Re-rooting drops what lies behind the agent, so
    /// a tree adopted on its budget may hold fewer nodes than a whole one.
    /// While no exact plan is held, under a time-only termination, and
    /// after a tree grown in slices failed (it used its whole budget without
    /// reaching the goal region, or the held plan's remaining length did not
    /// fall by half a reach radius in `reuse_stall` slices) until a new tree
    /// reaches the goal region, new trees are grown whole.
    /// Off by default (every new tree grown whole).
    pub grow_in_slices: bool,
    name: String,
    /// The kept plan's remaining length since it was last adopted, over
    /// kept replans (`keep_stall`).
    kept: Shortening,
    /// Replans of this episode whose approximate path was passed over for
    /// the held exact plan (`keep_exact_plan`).
    kept_replans: usize,
    /// The planners of this episode, set up once in `begin` (OMPL style)
    /// and reseeded per query: the regular one, and the deeper one used
    /// while no exact plan is held (`unsolved_iterations`).
    planners: Option<Planners>,
    goal: Vec<f32>,
    path: Vec<Vec<f32>>,
    path_exact: bool,
    /// The tree the followed path came from (kept only with `reuse_tree`).
    tree: Option<Tree>,
    /// The remaining plan cost since the last new tree, over re-rooted
    /// replans (`reuse_stall`).
    progress: Shortening,
    /// Replans of this episode that grew a new tree.
    new_trees: usize,
    /// A new tree growing in slices (`grow_in_slices`) and the iterations
    /// it has grown.
    growing: Option<(Tree, usize)>,
    /// Whether the last tree grown in slices failed (its budget spent short
    /// of the goal region, or the held plan stalled while it grew): new
    /// trees are then grown whole until one reaches the goal region.
    slices_failed: bool,
    /// While a tree grows in slices: the held plan's remaining length
    /// since the growth began, over slices (`reuse_stall` of them without
    /// a fall fail the growth).
    sliced: Shortening,
    /// The most iterations one replan of this episode grew, the first
    /// query left out.
    largest_replan: usize,
    /// Iterations grown by the current decision's queries (a re-rooting
    /// that lost the goal region, then a new tree).
    decision_iterations: usize,
    /// Index of the path node being pursued.
    cursor: usize,
    since_plan: usize,
    episode_seed: u64,
}

impl<E: Encoder, M: LatentModel, P: TargetPolicy> ElastAgent<E, M, P> {
    pub fn new(encoder: E, model: M, policy: P, planner: PlannerConfig) -> Self {
        let termination = Termination::from_config(&planner);
        ElastAgent {
            encoder,
            model,
            policy,
            planner,
            termination,
            replan_every: 1,
            reach_radius: None,
            keep_exact_plan: true,
            keep_stall: None,
            unsolved_iterations: None,
            full_speed: false,
            reuse_tree: None,
            reuse_stall: 8,
            grow_in_slices: false,
            name: "elast".into(),
            kept: Shortening::NEW,
            kept_replans: 0,
            planners: None,
            goal: Vec::new(),
            path: Vec::new(),
            path_exact: false,
            tree: None,
            progress: Shortening::NEW,
            new_trees: 0,
            growing: None,
            slices_failed: false,
            sliced: Shortening::NEW,
            largest_replan: 0,
            decision_iterations: 0,
            cursor: 0,
            since_plan: 0,
            episode_seed: 0,
        }
    }
    /// Renames the agent (its records carry the name).
    pub fn named(mut self, name: &str) -> Self {
        self.name = name.to_string();
        self
    }

    /// How many replans of this episode grew a new tree (all of them
    /// without `reuse_tree`; with it, the first, those after a re-rooted
    /// tree lost the goal region, and those after `reuse_stall`).
    pub fn new_trees(&self) -> usize {
        self.new_trees
    }

    /// The most iterations any replan of this episode grew, its first query
    /// left out (with `grow_in_slices` and an iteration budget, at most
    /// twice `reuse_tree` while an exact plan is held: a re-rooting that
    /// lost the goal region, then a new tree's first slice).
    pub fn largest_replan(&self) -> usize {
        self.largest_replan
    }

    /// How many replans of this episode kept the held exact plan over the
    /// approximate path they found (`keep_exact_plan`).
    pub fn kept_replans(&self) -> usize {
        self.kept_replans
    }

    /// Whether the plan being followed reached the goal region (false
    /// before the first query and while only approximate plans are held).
    pub fn holds_exact_plan(&self) -> bool {
        self.path_exact
    }

    fn reach(&self) -> f32 {
        self.reach_radius.unwrap_or(self.model.thresholds().r_neigh)
    }

    /// With `reuse_tree`, while an exact plan is held: the tree it came
    /// from, re-rooted at `z` and grown a little, if it still reaches the
    /// goal region (else `None`: the caller queries afresh).
    fn replan_reusing(&mut self, z: &[f32], seed: u64) -> Result<Option<PlanResult>, AgentError> {
        let (Some(n), Some(tree), true) = (self.reuse_tree, self.tree.as_ref(), self.path_exact)
        else {
            return Ok(None);
        };
        let planners = self
            .planners
            .as_mut()
            .ok_or_else(|| AgentError::model("elast: act before begin"))?;
        let termination = Termination {
            max_iterations: Some(n),
            ..planners.termination
        };
        planners.regular.reseed(seed);
        let r =
            planners
                .regular
                .solve_reusing(&mut self.model, tree, z, &self.goal, termination)?;
        self.decision_iterations += r.stats.iterations;
        if !r.exact {
            // Lost the goal region: a later replan would re-root it in vain.
            self.tree = None;
        }
        Ok(r.exact.then_some(r))
    }

    /// A replan that does not re-root the held plan's tree: a new tree,
    /// grown whole, or with `grow_in_slices` while an exact plan is held, one more
    /// slice of the tree growing in slices, `None` while that tree has
    /// neither reached the goal region nor grown the whole budget.
    fn replan_new(&mut self, z: &[f32], seed: u64) -> Result<Option<PlanResult>, AgentError> {
        let planners = self
            .planners
            .as_mut()
            .ok_or_else(|| AgentError::model("elast: act before begin"))?;
        let (planner, termination) = match planners.deep.as_mut() {
            Some((p, t)) if !self.path_exact => (p, *t),
            _ => (&mut planners.regular, planners.termination),
        };
        planner.reseed(seed);
        let sliced = match (self.reuse_tree, termination.max_iterations) {
            (Some(n), Some(budget))
                if self.grow_in_slices && self.path_exact && !self.slices_failed =>
            {
                Some((n, budget))
            }
            _ => None,
        };
        let Some((n, budget)) = sliced else {
            self.growing = None;
            self.new_trees += 1;
            let r = planner.solve(&mut self.model, z, &self.goal, termination)?;
            self.decision_iterations += r.stats.iterations;
            self.slices_failed &= !r.exact;
            return Ok(Some(r));
        };
        let slice = Termination {
            max_iterations: Some(n),
            ..termination
        };
        if self.growing.is_none() {
            self.sliced = Shortening::NEW;
        }
        let (r, grown) = match self.growing.take() {
            Some((tree, grown)) => (
                planner.solve_reusing(&mut self.model, &tree, z, &self.goal, slice)?,
                grown,
            ),
            None => {
                self.new_trees += 1;
                (planner.solve(&mut self.model, z, &self.goal, slice)?, 0)
            }
        };
        // The iterations the slice grew (a sample cap may end it early).
        let grown = grown + r.stats.iterations;
        self.decision_iterations += r.stats.iterations;
        // A slice that could grow nothing (the node cap) ends the growth.
        if r.exact || grown >= budget || r.stats.iterations == 0 {
            // Sliced trees re-root at each decision and keep only what lies
            // ahead of the agent; one that did not reach the goal region
            // will not do better from where the held plan leaves the agent
            // (block-s: a held plan into a wall, followed while sliced
            // trees ran out one after another; README, "Design choices").
            self.slices_failed = !r.exact;
            return Ok(Some(r));
        }
        // The held plan no longer shortens while the tree grows (the world
        // stops the agent): the growth fails, and the next new tree is
        // grown whole.
        let remaining = remaining_length(&self.path, self.cursor, z);
        let margin = 0.5 * f64::from(self.reach());
        if self.sliced.observe(remaining, margin) >= self.reuse_stall {
            self.slices_failed = true;
            return Ok(Some(r));
        }
        self.growing = Some((r.tree, grown));
        Ok(None)
    }

    /// Counts re-rooted replans that did not shorten the plan; after
    /// `reuse_stall` of them the tree is dropped, so that the next replan
    /// grows a new one.
    fn track_progress(&mut self, from_reuse: bool, exact: bool, cost: f64) {
        if !from_reuse {
            self.progress = Shortening {
                best: if exact { cost } else { f64::INFINITY },
                since: 0,
            };
            return;
        }
        let reach = f64::from(self.reach());
        // Within a reach of the goal region the policy aims at its last
        // node or the goal itself, and there is no plan left to shorten.
        let since = if cost <= reach {
            self.progress = Shortening {
                best: self.progress.best.min(cost),
                since: 0,
            };
            0
        } else {
            self.progress.observe(cost, 0.5 * reach)
        };
        if since >= self.reuse_stall {
            self.tree = None;
            self.progress = Shortening::NEW;
        }
    }

    /// Whether to keep the held exact plan over an approximate replan: yes,
    /// unless `keep_stall` kept replans in a row have not shortened its
    /// remaining length by half a reach radius.
    fn keep_held_plan(&mut self, z: &[f32]) -> bool {
        let Some(stall) = self.keep_stall else {
            return true;
        };
        let remaining = remaining_length(&self.path, self.cursor, z);
        let margin = 0.5 * f64::from(self.reach());
        let since = self.kept.observe(remaining, margin);
        if since == 0 || since < stall {
            return true;
        }
        self.kept = Shortening::NEW;
        false
    }

    /// Takes a replan's result: its path, unless `keep_exact_plan` keeps
    /// the held exact plan over an approximate one.
    fn adopt(&mut self, result: PlanResult, z: &[f32], from_reuse: bool) {
        let (exact, cost) = (result.exact, result.cost);
        let keep_old =
            self.keep_exact_plan && self.path_exact && !result.exact && self.keep_held_plan(z);
        if keep_old {
            self.kept_replans += 1;
        } else {
            self.kept = Shortening::NEW;
            self.path = result.path;
            self.path_exact = result.exact;
            if self.reuse_tree.is_some() {
                self.tree = Some(result.tree);
            }
            // The path starts at the tree's root, the current latent.
            self.cursor = 1.min(self.path.len().saturating_sub(1));
        }
        self.track_progress(from_reuse, exact, cost);
    }

    fn subgoal(&mut self, z: &[f32]) -> Vec<f32> {
        let reach = self.reach();
        subgoal(&self.path, &mut self.cursor, z, reach, &self.goal)
    }
}

impl<E: Encoder, M: LatentModel, P: TargetPolicy> Agent for ElastAgent<E, M, P> {
    fn name(&self) -> &str {
        &self.name
    }
    fn begin(&mut self, setup: &EpisodeSetup) -> Result<(), AgentError> {
        self.goal = encode_goal(&mut self.encoder, setup)?;
        self.path.clear();
        self.path_exact = false;
        self.tree = None;
        self.progress = Shortening::NEW;
        self.new_trees = 0;
        self.growing = None;
        self.slices_failed = false;
        self.largest_replan = 0;
        self.kept = Shortening::NEW;
        self.kept_replans = 0;
        self.since_plan = 0;
        self.episode_seed = setup.seed;
        // The settings may have changed since the last episode.
        self.planners = Some(Planners::new(
            &self.planner,
            self.termination,
            self.unsolved_iterations,
        )?);
        Ok(())
    }
    fn act(&mut self, obs: &Observation) -> Result<Decision, AgentError> {
        let z = self.encoder.encode(obs.image, 1)?;
        let mut planning_seconds = None;
        if self.path.is_empty() || self.since_plan >= self.replan_every {
            let began = Instant::now();
            let seed = elast_sim::seed::mix(self.episode_seed, obs.step as u64);
            let first = self.path.is_empty();
            self.decision_iterations = 0;
            let reused = self.replan_reusing(&z, seed)?;
            let from_reuse = reused.is_some();
            let result = match reused {
                Some(r) => Some(r),
                None => self.replan_new(&z, seed)?,
            };
            if !first {
                self.largest_replan = self.largest_replan.max(self.decision_iterations);
            }
            // `None`: a tree growing in slices is not ready; the held plan
            // is followed meanwhile.
            if let Some(result) = result {
                self.adopt(result, &z, from_reuse);
            }
            self.since_plan = 0;
            planning_seconds = Some(began.elapsed().as_secs_f64());
        }
        self.since_plan += 1;
        let target = self.subgoal(&z);

        let reach = self.reach();
        let action = act_toward(&mut self.policy, &z, &target, reach, self.full_speed)?;
        Ok(Decision {
            action,
            planning_seconds,
            plan: Some(self.path.clone()),
            latent: Some(z),
        })
    }
}

/// The stall rules' counter: the shortest a length (a plan's cost or
/// remaining length) has been since the last reset, and how many
/// observations since it last fell by more than a margin.
#[derive(Clone, Copy, Debug)]
struct Shortening {
    best: f64,
    since: usize,
}

impl Shortening {
    const NEW: Shortening = Shortening {
        best: f64::INFINITY,
        since: 0,
    };

    /// Takes one observation; returns the observations since the length
    /// last fell below its best by more than `margin` (0 if this one did).
    fn observe(&mut self, value: f64, margin: f64) -> usize {
        if value < self.best - margin {
            self.best = value;
            self.since = 0;
        } else {
            self.since += 1;
        }
        self.since
    }
}

/// The length left of `path` from `z`: to the node at `cursor`, then along
/// the nodes after it.
fn remaining_length(path: &[Vec<f32>], cursor: usize, z: &[f32]) -> f64 {
    let Some(next) = path.get(cursor) else {
        return 0.0;
    };
    let along: f64 = path[cursor..]
        .windows(2)
        .map(|w| f64::from(dist(&w[0], &w[1])))
        .sum();
    f64::from(dist(z, next)) + along
}

/// The planners an episode queries.
struct Planners {
    regular: Planner,
    termination: Termination,
    /// The deeper search while no exact plan is held, stopping at the goal.
    deep: Option<(Planner, Termination)>,
}

impl Planners {
    fn new(
        config: &PlannerConfig,
        termination: Termination,
        unsolved_iterations: Option<usize>,
    ) -> Result<Planners, AgentError> {
        let deep = match unsolved_iterations {
            Some(n) => {
                let cfg = PlannerConfig {
                    n_iter: n,
                    stop_at_goal: true,
                    ..config.clone()
                };
                let mut t = termination;
                t.max_iterations = Some(n);
                Some((Planner::new(cfg).map_err(AgentError::model)?, t))
            }
            None => None,
        };
        Ok(Planners {
            regular: Planner::new(config.clone()).map_err(AgentError::model)?,
            termination,
            deep,
        })
    }
}
