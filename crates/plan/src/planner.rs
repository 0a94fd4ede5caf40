//! The ELAST tree planner (paper section "Tree Growth and Rewiring", A.2-A.3.2).

use std::time::{Duration, Instant};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::{ConfigError, EffectiveThresholds, PlannerConfig, Termination};
use crate::fenwick::Fenwick;
use crate::grid::Grid;
use crate::model::{LatentModel, dist, dist2};
use crate::result::{MAX_SAMPLES_PER_ITER, PlanError, PlanResult, PlanStats, StopReason, Tree};

mod reuse;

const NO_PARENT: u32 = u32::MAX;
/// Node ids are `u32` (half the memory of `usize` in the hot arrays); a
/// time-budget query that would outgrow them discards further samples.
const MAX_NODES: usize = u32::MAX as usize - 1;

/// `a >= b`, false when either is NaN: a NaN density or uncertainty never
/// passes a test.
#[inline]
fn at_least(a: f32, b: f32) -> bool {
    a >= b
}

/// The ELAST planner. It holds the configuration and a seeded random stream;
/// every query grows a new tree. Two planners with the same seed given the
/// same queries on the same model return the same trees.
#[derive(Clone, Debug)]
pub struct Planner {
    config: PlannerConfig,
    rng: ChaCha8Rng,
}

impl Planner {
    /// A planner with a validated configuration, seeded from `config.seed`.
    pub fn new(config: PlannerConfig) -> Result<Planner, ConfigError> {
        config.validate()?;
        let rng = ChaCha8Rng::seed_from_u64(config.seed);
        Ok(Planner { config, rng })
    }

    /// The configuration.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// Restarts the random stream from `seed`.
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }

    /// Plans from `start` to `goal` with `config.n_iter` iterations.
    pub fn solve_default<M: LatentModel + ?Sized>(
        &mut self,
        model: &mut M,
        start: &[f32],
        goal: &[f32],
    ) -> Result<PlanResult, PlanError> {
        let t = Termination::from_config(&self.config);
        self.solve(model, start, goal, t)
    }

    /// Grows a new tree from `start` until `termination`, and returns the
    /// cheapest path to a node within the goal radius of `goal`, or, if none,
    /// the path to the node nearest `goal` marked approximate.
    pub fn solve<M: LatentModel + ?Sized>(
        &mut self,
        model: &mut M,
        start: &[f32],
        goal: &[f32],
        termination: Termination,
    ) -> Result<PlanResult, PlanError> {
        self.query(model, None, start, goal, termination)
    }

    /// Real-time replanning (beyond the paper, which grows a new tree every
    /// step; OMPL's planners likewise keep their data between `solve`
    /// calls): re-roots `previous`, the tree of an earlier query toward the
    /// same `goal` on the same model, at `start`, and grows it until
    /// `termination`.
    ///
    /// The new root reaches, in one step, the old nodes within `r_neigh` of
    /// it whose transition from `start` passes the density test; their
    /// subtrees are kept with their edges (every one passed the tests when
    /// it was made, and the model has not changed), the rest of the old tree
    /// (behind the agent) is dropped, and every cost is recomputed from the
    /// new root. So after a step along an exact plan the re-rooted tree
    /// still holds the rest of the plan, and a few hundred iterations only
    /// have to improve it. [`PlanStats::reused_nodes`] counts what was kept.
    pub fn solve_reusing<M: LatentModel + ?Sized>(
        &mut self,
        model: &mut M,
        previous: &Tree,
        start: &[f32],
        goal: &[f32],
        termination: Termination,
    ) -> Result<PlanResult, PlanError> {
        self.query(model, Some(previous), start, goal, termination)
    }

    fn query<M: LatentModel + ?Sized>(
        &mut self,
        model: &mut M,
        previous: Option<&Tree>,
        start: &[f32],
        goal: &[f32],
        termination: Termination,
    ) -> Result<PlanResult, PlanError> {
        let t0 = Instant::now();
        check_query(model, start, goal, termination)?;
        if let Some(t) = previous {
            reuse::check_tree(t, model.latent_dim())?;
        }
        let thresholds = self.config.effective(model.thresholds())?;
        let mut search = Search::new(&self.config, thresholds, model, start, goal);
        if let Some(t) = previous {
            search.graft(t, t0)?;
        }
        // Only a graft can hold a goal node before the first iteration.
        let stop_reason = if self.config.stop_at_goal && search.goal_reached {
            StopReason::Goal
        } else {
            search.run(&mut self.rng, termination, t0)?
        };
        Ok(search.finish(thresholds, stop_reason, t0))
    }
}

/// The checks every query makes before it starts.
fn check_query<M: LatentModel + ?Sized>(
    model: &M,
    start: &[f32],
    goal: &[f32],
    termination: Termination,
) -> Result<(), PlanError> {
    if termination.max_iterations.is_none() && termination.time_budget.is_none() {
        return Err(PlanError::NoTermination);
    }
    let dim = model.latent_dim();
    if dim == 0 {
        return Err(PlanError::ZeroLatentDim);
    }
    for (what, v) in [("start", start), ("goal", goal)] {
        if v.len() != dim {
            return Err(PlanError::Dimension {
                what,
                expected: dim,
                got: v.len(),
            });
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(PlanError::NonFinite(what));
        }
    }
    Ok(())
}

/// Per-query state.
struct Search<'a, M: ?Sized> {
    cfg: &'a PlannerConfig,
    model: &'a mut M,
    dim: usize,
    adim: usize,
    tau_t: f32,
    tau_e: f32,
    r_neigh: f32,
    r_discard: f32,
    goal_radius: f32,
    goal: Vec<f32>,

    latents: Vec<f32>,
    parent: Vec<u32>,
    children: Vec<Vec<u32>>,
    cost: Vec<f64>,
    edge_len: Vec<f32>,
    edge_psi: Vec<f32>,
    uncertainty: Vec<f32>,
    count: Vec<u32>,
    weights: Fenwick,
    grid: Grid,
    nearest: usize,
    nearest_d2: f32,
    /// Ancestor marks for the cycle guard: `mark[v] == stamp` iff `v` is an
    /// ancestor of the node being admitted.
    mark: Vec<u32>,
    stamp: u32,
    stats: PlanStats,
    goal_reached: bool,

    // Reused buffers.
    sel: Vec<usize>,
    bz: Vec<f32>,
    ba: Vec<f32>,
    bnext: Vec<f32>,
    bunc: Vec<f32>,
    bpsi: Vec<f32>,
    neigh: Vec<(u32, f32)>,
    pfrom: Vec<f32>,
    pto: Vec<f32>,
    ppsi: Vec<f32>,
    stack: Vec<u32>,
    /// The candidate being considered, out of `bnext` so that `consider` can
    /// borrow `self` mutably.
    cand: Vec<f32>,
}

impl<'a, M: LatentModel + ?Sized> Search<'a, M> {
    fn new(
        cfg: &'a PlannerConfig,
        th: EffectiveThresholds,
        model: &'a mut M,
        start: &[f32],
        goal: &[f32],
    ) -> Self {
        let dim = model.latent_dim();
        let adim = model.action_dim();
        let b = cfg.batch_size;
        let mut s = Search {
            cfg,
            dim,
            adim,
            tau_t: th.model.tau_t,
            tau_e: th.model.tau_e,
            r_neigh: th.model.r_neigh,
            r_discard: th.model.r_discard,
            goal_radius: th.goal_radius,
            goal: goal.to_vec(),
            latents: Vec::new(),
            parent: Vec::new(),
            children: Vec::new(),
            cost: Vec::new(),
            edge_len: Vec::new(),
            edge_psi: Vec::new(),
            uncertainty: Vec::new(),
            count: Vec::new(),
            weights: Fenwick::new(),
            grid: Grid::new(dim, th.model.r_neigh),
            nearest: 0,
            nearest_d2: f32::INFINITY,
            mark: Vec::new(),
            stamp: 0,
            stats: PlanStats {
                iterations: 0,
                samples: 0,
                nodes: 0,
                rejected_density: 0,
                rejected_uncertainty: 0,
                rejected_invalid: 0,
                discarded: 0,
                parent_changes: 0,
                rewirings: 0,
                expand_rows: 0,
                density_rows: 0,
                first_solution_iteration: None,
                first_solution_time: None,
                reused_nodes: 0,
                stop_reason: StopReason::Iterations,
                elapsed: Duration::ZERO,
            },
            goal_reached: false,
            sel: Vec::with_capacity(b),
            bz: vec![0.0; b * dim],
            ba: vec![0.0; b * adim],
            bnext: vec![0.0; b * dim],
            bunc: vec![0.0; b],
            bpsi: vec![0.0; b],
            neigh: Vec::new(),
            pfrom: Vec::new(),
            pto: Vec::new(),
            ppsi: Vec::new(),
            stack: Vec::new(),
            cand: Vec::new(),
            model,
        };
        s.push_node(start, NO_PARENT, 0.0, 0.0, 0.0, 0.0);
        s
    }

    fn len(&self) -> usize {
        self.parent.len()
    }

    fn z(&self, i: usize) -> &[f32] {
        &self.latents[i * self.dim..][..self.dim]
    }

    fn push_node(&mut self, z: &[f32], parent: u32, cost: f64, len: f32, psi: f32, unc: f32) {
        let id = self.len();
        self.latents.extend_from_slice(z);
        self.parent.push(parent);
        self.children.push(Vec::new());
        if parent != NO_PARENT {
            self.children[parent as usize].push(id as u32);
        }
        self.cost.push(cost);
        self.edge_len.push(len);
        self.edge_psi.push(psi);
        self.uncertainty.push(unc);
        self.count.push(0);
        self.weights.push(1.0);
        self.mark.push(0);
        self.grid.insert(&self.latents, id as u32);
        let d2 = dist2(z, &self.goal);
        if d2 < self.nearest_d2 {
            self.nearest_d2 = d2;
            self.nearest = id;
        }
    }

    /// Picks the node to expand (paper A.3.2): uniform, inverse-neighbour
    /// weighted, or the node nearest the goal.
    fn pick(&mut self, rng: &mut ChaCha8Rng) -> usize {
        let u: f64 = rng.random();
        let n = self.len();
        if u < self.cfg.p_uniform {
            rng.random_range(0..n)
        } else if u < self.cfg.p_uniform + self.cfg.p_bias {
            let total = self.weights.total();
            let v: f64 = rng.random::<f64>() * total;
            self.weights.find(v)
        } else {
            self.nearest
        }
    }

    fn run(
        &mut self,
        rng: &mut ChaCha8Rng,
        term: Termination,
        t0: Instant,
    ) -> Result<StopReason, PlanError> {
        let (dim, adim) = (self.dim, self.adim);
        let deadline = term.time_budget.map(|d| t0 + d);
        let max_iter = term.max_iterations.unwrap_or(usize::MAX);
        let max_samples = max_iter.saturating_mul(MAX_SAMPLES_PER_ITER);
        loop {
            if self.stats.iterations >= max_iter || self.stats.samples >= max_samples {
                return Ok(StopReason::Iterations);
            }
            if deadline.is_some_and(|d| Instant::now() >= d) {
                return Ok(StopReason::Time);
            }
            let b = self.cfg.batch_size.min(max_iter - self.stats.iterations);
            // Draw every candidate of the batch from the tree as it is now,
            // then expand and density-check them all in one call each.
            self.sel.clear();
            for j in 0..b {
                let e = self.pick(rng);
                self.sel.push(e);
                let src = e * dim;
                self.bz[j * dim..(j + 1) * dim].copy_from_slice(&self.latents[src..src + dim]);
            }
            self.model.sample_actions(rng, &mut self.ba[..b * adim]);
            self.model
                .expand(
                    &self.bz[..b * dim],
                    &self.ba[..b * adim],
                    &mut self.bnext[..b * dim],
                    &mut self.bunc[..b],
                )
                .map_err(PlanError::Model)?;
            self.model
                .log_density(
                    &self.bz[..b * dim],
                    &self.bnext[..b * dim],
                    &mut self.bpsi[..b],
                )
                .map_err(PlanError::Model)?;
            self.stats.expand_rows += b;
            self.stats.density_rows += b;
            // Admit sequentially: each candidate sees the nodes admitted
            // before it, this batch's included.
            for j in 0..b {
                if j > 0 && deadline.is_some_and(|d| Instant::now() >= d) {
                    return Ok(StopReason::Time);
                }
                if self.stats.iterations >= max_iter {
                    break;
                }
                self.stats.samples += 1;
                self.stats.iterations += 1;
                let discarded_before = self.stats.discarded;
                let mut zn = std::mem::take(&mut self.cand);
                zn.clear();
                zn.extend_from_slice(&self.bnext[j * dim..(j + 1) * dim]);
                let (psi, unc, e) = (self.bpsi[j], self.bunc[j], self.sel[j]);
                self.consider(e, &zn, psi, unc, t0)?;
                self.cand = zn;
                if !self.cfg.count_discarded && self.stats.discarded != discarded_before {
                    self.stats.iterations -= 1;
                }
                if self.cfg.stop_at_goal && self.goal_reached {
                    return Ok(StopReason::Goal);
                }
            }
        }
    }

    fn consider(
        &mut self,
        e: usize,
        zn: &[f32],
        psi: f32,
        unc: f32,
        t0: Instant,
    ) -> Result<(), PlanError> {
        if zn.iter().any(|v| !v.is_finite()) || unc.is_nan() {
            self.stats.rejected_invalid += 1;
            return Ok(());
        }
        if !at_least(psi, self.tau_t) {
            self.stats.rejected_density += 1;
            return Ok(());
        }
        if !at_least(self.tau_e, unc) {
            self.stats.rejected_uncertainty += 1;
            return Ok(());
        }
        if self.len() >= MAX_NODES {
            self.stats.discarded += 1;
            return Ok(());
        }
        let rd2 = self.r_discard * self.r_discard;
        let too_close = self
            .grid
            .visit_within(zn, self.r_discard, &self.latents, |_, d2| d2 < rd2);
        if too_close {
            self.stats.discarded += 1;
            return Ok(());
        }
        self.admit(e, zn, psi, unc, t0)
    }

    fn admit(
        &mut self,
        e: usize,
        zn: &[f32],
        psi_e: f32,
        unc: f32,
        t0: Instant,
    ) -> Result<(), PlanError> {
        let dim = self.dim;
        // Neighbours within r_neigh; both directions of every pair are scored
        // in one density call, so that `ppsi` holds rows 0..k: neighbour ->
        // new, k..2k: new -> neighbour. expand -> new is not scored again: it
        // takes the candidate check's score, so that the two tests agree even
        // for a model whose outputs depend on the batch a row is in.
        self.neigh.clear();
        let neigh = &mut self.neigh;
        self.grid
            .visit_within(zn, self.r_neigh, &self.latents, |id, d2| {
                neigh.push((id, d2.sqrt()));
                false
            });
        let k = self.neigh.len();
        let expand_at = self.neigh.iter().position(|&(id, _)| id as usize == e);
        self.pfrom.clear();
        let mut pto = std::mem::take(&mut self.pto);
        pto.clear();
        for (i, &(id, _)) in self.neigh.iter().enumerate() {
            if Some(i) != expand_at {
                self.pfrom
                    .extend_from_slice(&self.latents[id as usize * dim..][..dim]);
                pto.extend_from_slice(zn);
            }
        }
        for &(id, _) in &self.neigh {
            self.pfrom.extend_from_slice(zn);
            pto.extend_from_slice(&self.latents[id as usize * dim..][..dim]);
        }
        let rows = 2 * k - usize::from(expand_at.is_some());
        self.ppsi.clear();
        self.ppsi.resize(rows, 0.0);
        if rows > 0 {
            self.model
                .log_density(&self.pfrom, &pto, &mut self.ppsi)
                .map_err(PlanError::Model)?;
            self.stats.density_rows += rows;
        }
        if let Some(i) = expand_at {
            self.ppsi.insert(i, psi_e);
        }

        // Parent: the cheapest of z_expand and the neighbours that reach z_new.
        let d_e = dist(self.z(e), zn);
        let mut best = (e, self.cost[e] + f64::from(d_e), d_e, psi_e);
        if self.cfg.choose_parent {
            for (i, &(id, d)) in self.neigh.iter().enumerate() {
                let c = self.cost[id as usize] + f64::from(d);
                if self.ppsi[i] >= self.tau_t && c < best.1 {
                    best = (id as usize, c, d, self.ppsi[i]);
                }
            }
        }
        let (parent, cost_new, len_new, psi_new) = best;
        if parent != e {
            self.stats.parent_changes += 1;
        }
        let new = self.len();
        self.push_node(zn, parent as u32, cost_new, len_new, psi_new, unc);

        // Reachable-neighbour counts: a node counts the neighbours it can
        // reach in one step (the direction the tree grows in).
        let mut out_count = 0;
        for i in 0..k {
            let id = self.neigh[i].0 as usize;
            if self.ppsi[i] >= self.tau_t {
                self.count[id] += 1;
                self.weights
                    .set(id, 1.0 / (1.0 + f64::from(self.count[id])));
            }
            if self.ppsi[k + i] >= self.tau_t {
                out_count += 1;
            }
        }
        self.count[new] = out_count;
        self.weights.set(new, 1.0 / (1.0 + f64::from(out_count)));

        if self.cfg.rewire {
            self.rewire(new, k);
        }

        let d2 = dist2(zn, &self.goal);
        if d2 <= self.goal_radius * self.goal_radius && !self.goal_reached {
            self.goal_reached = true;
            self.stats.first_solution_iteration = Some(self.stats.iterations);
            self.stats.first_solution_time = Some(t0.elapsed());
        }
        self.pto = pto;
        Ok(())
    }

    /// Re-parents each neighbour that the new node reaches, when going
    /// through it is cheaper, and propagates the saving to its subtree.
    fn rewire(&mut self, new: usize, k: usize) {
        let cost_new = self.cost[new];
        let mut marked = false;
        for i in 0..k {
            let (id, d) = self.neigh[i];
            let v = id as usize;
            let psi = self.ppsi[k + i];
            let c = cost_new + f64::from(d);
            // A relative margin so rounding noise never flips an edge back and forth.
            if !at_least(psi, self.tau_t) || c >= self.cost[v] - 1e-9 * (1.0 + self.cost[v]) {
                continue;
            }
            if self.parent[v] == NO_PARENT {
                continue;
            }
            // With positive edge lengths a cheaper route can never pass
            // through one of the new node's ancestors; guard anyway, so that
            // zero-length edges (r_discard = 0) cannot create a cycle.
            if !marked {
                self.stamp = self.stamp.wrapping_add(1);
                if self.stamp == 0 {
                    self.mark.fill(0);
                    self.stamp = 1;
                }
                let mut a = new as u32;
                while a != NO_PARENT {
                    self.mark[a as usize] = self.stamp;
                    a = self.parent[a as usize];
                }
                marked = true;
            }
            if self.mark[v] == self.stamp {
                continue;
            }
            let old = self.parent[v] as usize;
            if let Some(pos) = self.children[old].iter().position(|&c| c as usize == v) {
                self.children[old].swap_remove(pos);
            }
            self.parent[v] = new as u32;
            self.children[new].push(id);
            self.edge_len[v] = d;
            self.edge_psi[v] = psi;
            self.cost[v] = c;
            self.propagate(v);
            self.stats.rewirings += 1;
        }
    }

    /// Recomputes the cost of every descendant of `v` from its parent's.
    fn propagate(&mut self, v: usize) {
        self.stack.clear();
        self.stack.push(v as u32);
        while let Some(u) = self.stack.pop() {
            let cu = self.cost[u as usize];
            for &c in &self.children[u as usize] {
                self.cost[c as usize] = cu + f64::from(self.edge_len[c as usize]);
                self.stack.push(c);
            }
        }
    }

    fn finish(
        self,
        thresholds: EffectiveThresholds,
        stop_reason: StopReason,
        t0: Instant,
    ) -> PlanResult {
        let n = self.len();
        let r2 = self.goal_radius * self.goal_radius;
        // The cheapest node in the goal region; ties go to the nearer node.
        let mut end: Option<(usize, f64, f32)> = None;
        for i in 0..n {
            let d2 = dist2(self.z(i), &self.goal);
            if d2 <= r2 {
                let better = match end {
                    None => true,
                    Some((_, c, bd2)) => self.cost[i] < c || (self.cost[i] == c && d2 < bd2),
                };
                if better {
                    end = Some((i, self.cost[i], d2));
                }
            }
        }
        let exact = end.is_some();
        let last = end.map_or(self.nearest, |(i, _, _)| i);
        let tree = Tree {
            dim: self.dim,
            parents: self
                .parent
                .iter()
                .map(|&p| (p != NO_PARENT).then_some(p as usize))
                .collect(),
            latents: self.latents,
            costs: self.cost,
            edge_log_density: self.edge_psi,
            uncertainty: self.uncertainty,
            reachable_neighbours: self.count,
        };
        let path_nodes = tree.path_to(last);
        let path = path_nodes
            .iter()
            .map(|&i| tree.latent(i).to_vec())
            .collect();
        let mut stats = self.stats;
        stats.nodes = n;
        stats.stop_reason = stop_reason;
        stats.elapsed = t0.elapsed();
        PlanResult {
            path,
            path_nodes,
            exact,
            cost: tree.costs[last],
            goal_distance: dist(tree.latent(last), &self.goal),
            tree,
            stats,
            thresholds,
        }
    }
}
