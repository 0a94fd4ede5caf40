//! The oracle: planning on the true state with the true dynamics.
//!
//! A weighted A* over a state lattice: from a state, every action of a fixed
//! set is simulated; states are merged when they fall into the same cell of a
//! grid over (at most three) of the state's points; the cost is the number of
//! steps, the heuristic the env's distance to the goal divided by the largest
//! progress one step makes. The search is complete on the lattice up to its
//! expansion budget, and runs on the simulator itself, so whatever it returns
//! replays exactly from the state it planned from.
//!
//! When the expansion budget runs out before the goal is met, the search can
//! still return the route to the node it found closest to the goal, marked
//! approximate (OMPL's approximate solutions). [`Replanner`] is the closed
//! loop: it follows a plan and searches again whenever the realised state
//! leaves the planned one or the plan runs out, so an approximate plan is a
//! receding-horizon leg towards the goal. Every env here is Markov in its true
//! state (the cable rebuilds its quasi-static chain from the node positions
//! each step), so in practice a plan found is a plan executed; the check
//! guards user envs that are not. [`run_closed_loop`] runs a whole episode
//! with it; the oracle agent of Table 1 wraps the same [`Replanner`].

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::{Env, SimError};

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SearchConfig {
    /// Lattice cell side, as a fraction of the largest one-step progress.
    pub cell_fraction: f32,
    /// Heuristic weight (1 = A*, larger = greedier, faster).
    pub weight: f32,
    /// Node expansions before giving up.
    pub max_expansions: usize,
    /// Wall-clock budget of one search, if any. `None` by default: test
    /// cases and oracle results must not depend on how loaded the machine
    /// is, so searches stop on `max_expansions` alone.
    pub time_budget: Option<Duration>,
    /// Candidate action magnitudes per axis (a grid over these values).
    pub action_levels: Vec<f32>,
}

impl Default for SearchConfig {
    fn default() -> Self {
        SearchConfig {
            cell_fraction: 0.25,
            weight: 1.5,
            max_expansions: 200_000,
            time_budget: None,
            action_levels: vec![-1.0, -0.5, 0.0, 0.5, 1.0],
        }
    }
}

impl SearchConfig {
    /// A cheaper configuration for expensive simulators (the cable).
    pub fn coarse() -> Self {
        SearchConfig {
            cell_fraction: 0.5,
            weight: 1.5,
            max_expansions: 3_000,
            time_budget: None,
            action_levels: vec![-1.0, 0.0, 1.0],
        }
    }
    pub fn for_env(env: &str) -> Self {
        if crate::EnvKind::from_name(env) == Some(crate::EnvKind::Cable) {
            Self::coarse()
        } else {
            Self::default()
        }
    }
}

/// The candidate actions: a grid over `levels` in every dimension, minus zero.
pub fn action_set(dim: usize, levels: &[f32]) -> Vec<Vec<f32>> {
    let mut out = vec![Vec::new()];
    for _ in 0..dim {
        out = out
            .into_iter()
            .flat_map(|p| levels.iter().map(move |&l| [p.clone(), vec![l]].concat()))
            .collect();
    }
    out.retain(|a| a.iter().any(|&v| v != 0.0));
    out
}

/// A found plan: the actions and the states the simulator passes through.
#[derive(Debug, Clone)]
pub struct Plan {
    pub actions: Vec<Vec<f32>>,
    pub states: Vec<Vec<f32>>,
    pub expansions: usize,
    /// Whether the last state meets the goal; `false` for the route to the
    /// node closest to the goal that a search out of budget returns.
    pub exact: bool,
}

#[derive(PartialEq)]
struct Open {
    f: f32,
    g: u32,
    node: usize,
}
impl Eq for Open {}
impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Open {
    // Min-heap on f, ties broken towards deeper nodes, then by insertion order
    // so that the search is deterministic.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .f
            .total_cmp(&self.f)
            .then(self.g.cmp(&other.g))
            .then(other.node.cmp(&self.node))
    }
}

struct Node {
    state: Vec<f32>,
    parent: usize,
    action: usize,
}

/// Grid key over at most three of the state's 2-D points, evenly spaced (all
/// of a 2-D state; first, middle and last node of a cable). Five cable nodes
/// (a finer lattice) solved no more cable cases (0.90 against 0.92).
fn lattice_key(state: &[f32], cell: f32) -> Vec<i32> {
    const MAX_POINTS: usize = 3;
    let points = state.len() / 2;
    let picks: Vec<usize> = if points <= MAX_POINTS {
        (0..points).collect()
    } else {
        (0..MAX_POINTS)
            .map(|i| i * (points - 1) / (MAX_POINTS - 1))
            .collect()
    };
    let mut key: Vec<i32> = picks
        .iter()
        .flat_map(|&p| [state[2 * p], state[2 * p + 1]])
        .map(|v| (v / cell).floor() as i32)
        .collect();
    if state.len() % 2 == 1 {
        key.push((state[state.len() - 1] / cell).floor() as i32);
    }
    key
}

/// Search for an action sequence from `start` that meets the env's success test
/// for `goal` within `max_steps`. The env's context must already be set.
pub fn search(
    env: &mut dyn Env,
    start: &[f32],
    goal: &[f32],
    max_steps: usize,
    cfg: &SearchConfig,
) -> Result<Option<Plan>, SimError> {
    Ok(search_best(env, start, goal, max_steps, cfg)?.filter(|p| p.exact))
}

/// [`search`], but when no exact plan is found within the budget, the route
/// to the node closest to the goal (by [`Env::search_distance`]), marked
/// approximate; `None` only when no step makes progress at all.
pub fn search_best(
    env: &mut dyn Env,
    start: &[f32],
    goal: &[f32],
    max_steps: usize,
    cfg: &SearchConfig,
) -> Result<Option<Plan>, SimError> {
    let began = Instant::now();
    let actions = action_set(env.action_dim(), &cfg.action_levels);
    env.set_state(start)?;
    let start_state = env.state();
    if env.is_success(&start_state, goal) {
        return Ok(Some(Plan {
            actions: Vec::new(),
            states: vec![start_state],
            expansions: 0,
            exact: true,
        }));
    }
    // The largest progress of one step from the start sets the heuristic scale.
    let mut step_len = 0.0f32;
    for a in &actions {
        env.set_state(&start_state)?;
        env.step(a)?;
        step_len = step_len.max(env.distance(&env.state(), &start_state));
    }
    if step_len <= 0.0 {
        return Ok(None);
    }
    let cell = step_len * cfg.cell_fraction;
    let mut nodes = vec![Node {
        state: start_state.clone(),
        parent: usize::MAX,
        action: usize::MAX,
    }];
    let mut seen: HashMap<Vec<i32>, u32> = HashMap::new();
    seen.insert(lattice_key(&start_state, cell), 0);
    let mut open = BinaryHeap::new();
    let start_h = env.search_distance(&start_state, goal) / step_len;
    open.push(Open {
        f: cfg.weight * start_h,
        g: 0,
        node: 0,
    });
    // The node closest to the goal so far (ties: the one found first).
    let mut best = (start_h, 0usize);
    let mut expansions = 0;
    while let Some(Open { node, g, .. }) = open.pop() {
        if expansions >= cfg.max_expansions || cfg.time_budget.is_some_and(|t| began.elapsed() > t)
        {
            break;
        }
        expansions += 1;
        if g as usize >= max_steps {
            continue;
        }
        let state = nodes[node].state.clone();
        for (ai, a) in actions.iter().enumerate() {
            env.set_state(&state)?;
            env.step(a)?;
            let next = env.state();
            let ng = g + 1;
            if env.is_success(&next, goal) {
                nodes.push(Node {
                    state: next,
                    parent: node,
                    action: ai,
                });
                return Ok(Some(backtrack(
                    &nodes,
                    nodes.len() - 1,
                    &actions,
                    expansions,
                    true,
                )));
            }
            let key = lattice_key(&next, cell);
            if seen.get(&key).is_some_and(|&best| best <= ng) {
                continue;
            }
            seen.insert(key, ng);
            let h = env.search_distance(&next, goal) / step_len;
            nodes.push(Node {
                state: next,
                parent: node,
                action: ai,
            });
            if h < best.0 {
                best = (h, nodes.len() - 1);
            }
            open.push(Open {
                f: ng as f32 + cfg.weight * h,
                g: ng,
                node: nodes.len() - 1,
            });
        }
    }
    if best.1 == 0 {
        return Ok(None);
    }
    Ok(Some(backtrack(&nodes, best.1, &actions, expansions, false)))
}

fn backtrack(
    nodes: &[Node],
    mut i: usize,
    actions: &[Vec<f32>],
    expansions: usize,
    exact: bool,
) -> Plan {
    let mut acts = Vec::new();
    let mut states = Vec::new();
    while nodes[i].parent != usize::MAX {
        acts.push(actions[nodes[i].action].clone());
        states.push(nodes[i].state.clone());
        i = nodes[i].parent;
    }
    states.push(nodes[i].state.clone());
    acts.reverse();
    states.reverse();
    Plan {
        actions: acts,
        states,
        expansions,
        exact,
    }
}

/// Replay actions from `start` and report whether (and after how many steps)
/// the success test for `goal` is met.
pub fn replay(
    env: &mut dyn Env,
    start: &[f32],
    goal: &[f32],
    actions: &[Vec<f32>],
) -> Result<Option<usize>, SimError> {
    env.set_state(start)?;
    if env.is_success(&env.state(), goal) {
        return Ok(Some(0));
    }
    for (t, a) in actions.iter().enumerate() {
        env.step(a)?;
        if env.is_success(&env.state(), goal) {
            return Ok(Some(t + 1));
        }
    }
    Ok(None)
}

/// Outcome of one closed-loop oracle episode.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct OracleEpisode {
    pub success: bool,
    pub steps: usize,
    pub replans: usize,
    pub planning_seconds: f64,
}

/// The oracle's closed loop, one decision at a time: follow the current plan
/// while the realised state is the planned one; otherwise (or when the plan
/// ran out) search again from the realised state with the steps left. An
/// approximate plan is followed to its end and searched on from there. When a
/// search makes no progress at all it stands still for the rest of the
/// episode: the state no longer changes, so searching again could only fail
/// again (and on the cable a failed search costs seconds).
#[derive(Debug, Clone)]
pub struct Replanner {
    cfg: SearchConfig,
    goal: Vec<f32>,
    plan: Option<(Plan, usize)>,
    gave_up: bool,
}

/// One decision of a [`Replanner`].
#[derive(Debug, Clone)]
pub struct Decision {
    /// `None`: no route; stand still.
    pub action: Option<Vec<f32>>,
    /// Time spent searching for this decision, if it searched.
    pub planning: Option<Duration>,
}

impl Replanner {
    pub fn new(cfg: SearchConfig, goal: &[f32]) -> Self {
        Replanner {
            cfg,
            goal: goal.to_vec(),
            plan: None,
            gave_up: false,
        }
    }

    /// The states the current plan still passes through, from the current one.
    pub fn remaining_states(&self) -> Option<&[Vec<f32>]> {
        self.plan
            .as_ref()
            .map(|(p, k)| &p.states[k.saturating_sub(1).min(p.states.len())..])
    }

    /// The action for `state` with `steps_left` steps to go; `model` is an env
    /// instance the search may reset at will (its context already set).
    pub fn act(
        &mut self,
        model: &mut dyn Env,
        state: &[f32],
        steps_left: usize,
    ) -> Result<Decision, SimError> {
        let on_plan = self.plan.as_ref().is_some_and(|(p, k)| {
            *k < p.actions.len()
                && p.states[*k]
                    .iter()
                    .zip(state)
                    .all(|(a, b)| (a - b).abs() <= 1e-5)
        });
        let mut planning = None;
        if !on_plan && !self.gave_up {
            let began = Instant::now();
            let found = search_best(model, state, &self.goal, steps_left.max(1), &self.cfg)?;
            planning = Some(began.elapsed());
            self.plan = found.filter(|p| !p.actions.is_empty()).map(|p| (p, 0));
            self.gave_up = self.plan.is_none();
        }
        let action = match self.plan.as_mut() {
            Some((p, k)) if *k < p.actions.len() => {
                *k += 1;
                Some(p.actions[*k - 1].clone())
            }
            _ => None,
        };
        Ok(Decision { action, planning })
    }
}

/// Plan on the true model and execute in the simulator with a [`Replanner`].
/// `world` is the simulator the episode runs in (never reset mid-episode);
/// `model` is a second instance of the same env that the search may reset at
/// will.
pub fn run_closed_loop(
    world: &mut dyn Env,
    model: &mut dyn Env,
    context: &[f32],
    start: &[f32],
    goal: &[f32],
    cfg: &SearchConfig,
) -> Result<OracleEpisode, SimError> {
    world.set_context(context)?;
    model.set_context(context)?;
    let max_steps = world.max_steps();
    world.set_state(start)?;
    let mut replanner = Replanner::new(cfg.clone(), goal);
    let (mut replans, mut planning) = (0, Duration::ZERO);
    let episode = |success, steps, replans, planning: Duration| OracleEpisode {
        success,
        steps,
        replans,
        planning_seconds: planning.as_secs_f64(),
    };
    if world.is_success(&world.state(), goal) {
        return Ok(episode(true, 0, 0, planning));
    }
    for t in 0..max_steps {
        let decision = replanner.act(model, &world.state(), max_steps - t)?;
        if let Some(p) = decision.planning {
            replans += 1;
            planning += p;
        }
        let Some(action) = decision.action else { break };
        world.step(&action)?;
        if world.is_success(&world.state(), goal) {
            return Ok(episode(true, t + 1, replans, planning));
        }
    }
    Ok(episode(false, max_steps, replans, planning))
}
