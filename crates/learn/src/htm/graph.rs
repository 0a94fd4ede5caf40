//! HTM's planning graph: every ordered pair of hallucinated observations is
//! an edge, weighted by the inverse softmax of the energy model's scores,
//! and Dijkstra finds the path (framework-free; `O(n^2)` on the dense graph).

use crate::error::{LearnError, Result};

/// The dense directed graph over `n` sampled observations.
///
/// Edge `i -> j` (`i != j`) weighs `sum_k exp(S[i,k] - S[i,j])`, i.e. `1 /
/// softmax_j(S[i, .])`: at least 1, and large where `o_j` is an unlikely
/// successor of `o_i` among all samples. The sum runs over every `k`
/// (including `i`), as in the authors' code.
#[derive(Clone, Debug)]
pub struct MemoryGraph {
    n: usize,
    /// Row-major `n x n`; the diagonal is `+inf` (no self-loops).
    weights: Vec<f64>,
}

impl MemoryGraph {
    /// From the score matrix `S[i, j] = f(o_i, o_j)` (row-major, `n x n`).
    pub fn from_scores(scores: &[f32], n: usize) -> Result<Self> {
        if n == 0 || scores.len() != n * n {
            return Err(LearnError::Input(format!(
                "a graph over {n} samples needs {} scores, got {}",
                n * n,
                scores.len()
            )));
        }
        if let Some(i) = scores.iter().position(|s| !s.is_finite()) {
            return Err(LearnError::Input(format!(
                "score {i} (pair {} -> {}) is not finite",
                i / n,
                i % n
            )));
        }
        let mut weights = vec![f64::INFINITY; n * n];
        for i in 0..n {
            let row = &scores[i * n..(i + 1) * n];
            let max = row
                .iter()
                .fold(f64::NEG_INFINITY, |m, &s| m.max(f64::from(s)));
            let lse = max
                + row
                    .iter()
                    .map(|&s| (f64::from(s) - max).exp())
                    .sum::<f64>()
                    .ln();
            for (j, &s) in row.iter().enumerate() {
                if j != i {
                    // exp overflows to +inf beyond ~709: such an edge is unusable.
                    weights[i * n + j] = (lse - f64::from(s)).exp();
                }
            }
        }
        Ok(MemoryGraph { n, weights })
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.n
    }

    /// `true` for a graph without nodes (never: construction needs one).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Weight of edge `i -> j` (`+inf` for `i == j`).
    pub fn weight(&self, i: usize, j: usize) -> f64 {
        self.weights[i * self.n + j]
    }

    /// The cheapest out-edge of every node: `(j, weight)` (for pictures).
    pub fn best_successors(&self) -> Vec<(usize, f64)> {
        (0..self.n)
            .map(|i| {
                let row = &self.weights[i * self.n..(i + 1) * self.n];
                row.iter().enumerate().fold(
                    (i, f64::INFINITY),
                    |b, (j, &w)| if w < b.1 { (j, w) } else { b },
                )
            })
            .collect()
    }

    /// Dijkstra from `from` to `to` on the dense graph: the node sequence
    /// (both ends included) and its total weight; `None` if `to` is only
    /// reachable through infinite weights.
    pub fn shortest_path(&self, from: usize, to: usize) -> Result<Option<(Vec<usize>, f64)>> {
        let n = self.n;
        if from >= n || to >= n {
            return Err(LearnError::Input(format!(
                "nodes {from} -> {to}: the graph has {n}"
            )));
        }
        let mut dist = vec![f64::INFINITY; n];
        let mut prev = vec![usize::MAX; n];
        let mut done = vec![false; n];
        dist[from] = 0.0;
        for _ in 0..n {
            let mut u = usize::MAX;
            let mut best = f64::INFINITY;
            for v in 0..n {
                if !done[v] && dist[v] < best {
                    best = dist[v];
                    u = v;
                }
            }
            if u == usize::MAX || u == to {
                break;
            }
            done[u] = true;
            let row = &self.weights[u * n..(u + 1) * n];
            for (v, &w) in row.iter().enumerate() {
                let d = best + w;
                if !done[v] && d < dist[v] {
                    dist[v] = d;
                    prev[v] = u;
                }
            }
        }
        if !dist[to].is_finite() {
            return Ok(None);
        }
        let mut path = vec![to];
        let mut v = to;
        while v != from {
            v = prev[v];
            path.push(v);
        }
        path.reverse();
        Ok(Some((path, dist[to])))
    }
}

/// A planned route through the samples.
#[derive(Clone, Debug, PartialEq)]
pub struct HtmPlan {
    /// The sample the start observation was localised at.
    pub start_node: usize,
    /// The sample the goal was localised at.
    pub goal_node: usize,
    /// Sample indices from `start_node` to `goal_node` (both included).
    pub nodes: Vec<usize>,
    /// Total edge weight.
    pub cost: f64,
}

/// Index of the largest finite score (`None` if there is none).
pub fn best_node(scores: &[f32]) -> Option<usize> {
    scores
        .iter()
        .enumerate()
        .filter(|(_, s)| s.is_finite())
        .fold(None, |b: Option<(usize, f32)>, (i, &s)| match b {
            Some((_, bs)) if bs >= s => b,
            _ => Some((i, s)),
        })
        .map(|(i, _)| i)
}

/// Localise start and goal and plan between them: the start at the sample
/// `j` maximising `f(o_start, o_j)` (its most likely successor), the goal at
/// the sample `i` maximising `f(o_i, o_goal)` (the one the goal most likely
/// follows); then Dijkstra. `start_scores[j] = f(o_start, o_j)`,
/// `goal_scores[i] = f(o_i, o_goal)`.
pub fn plan_path(
    graph: &MemoryGraph,
    start_scores: &[f32],
    goal_scores: &[f32],
) -> Result<HtmPlan> {
    let n = graph.len();
    if start_scores.len() != n || goal_scores.len() != n {
        return Err(LearnError::Input(format!(
            "localisation needs {n} start and goal scores, got {} and {}",
            start_scores.len(),
            goal_scores.len()
        )));
    }
    let start_node =
        best_node(start_scores).ok_or_else(|| LearnError::Input("no finite start score".into()))?;
    let goal_node =
        best_node(goal_scores).ok_or_else(|| LearnError::Input("no finite goal score".into()))?;
    let (nodes, cost) = graph.shortest_path(start_node, goal_node)?.ok_or_else(|| {
        LearnError::Input(format!(
            "sample {goal_node} (goal) is unreachable from sample {start_node} (start): \
                 every route has an infinite edge weight"
        ))
    })?;
    Ok(HtmPlan {
        start_node,
        goal_node,
        nodes,
        cost,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Scores of points on a line: high for neighbours, low for far points.
    fn line_scores(n: usize) -> Vec<f32> {
        let mut s = vec![0.0f32; n * n];
        for i in 0..n {
            for j in 0..n {
                s[i * n + j] = -((i as f32 - j as f32).powi(2));
            }
        }
        s
    }

    #[test]
    fn weights_are_inverse_softmax() {
        let s = [0.0f32, 1.0, 2.0, 0.5];
        let g = MemoryGraph::from_scores(&s, 2).unwrap();
        let z0 = 1.0f64 + 1f64.exp();
        assert!((g.weight(0, 1) - z0 / 1f64.exp()).abs() < 1e-9);
        let z1 = 2f64.exp() + 0.5f64.exp();
        assert!((g.weight(1, 0) - z1 / 2f64.exp()).abs() < 1e-9);
        assert!(g.weight(0, 0).is_infinite());
        assert!(MemoryGraph::from_scores(&s, 3).is_err());
        assert!(MemoryGraph::from_scores(&[f32::NAN], 1).is_err());
    }

    #[test]
    fn dijkstra_walks_the_line_in_small_steps() {
        let n = 12;
        let g = MemoryGraph::from_scores(&line_scores(n), n).unwrap();
        let (path, cost) = g.shortest_path(0, n - 1).unwrap().unwrap();
        assert_eq!(path.first(), Some(&0));
        assert_eq!(path.last(), Some(&(n - 1)));
        // Neighbour hops are by far the cheapest: the path visits every point.
        assert_eq!(path, (0..n).collect::<Vec<_>>());
        assert!(cost >= (n - 1) as f64);
        let plan = plan_path(
            &g,
            &line_scores(n)[2 * n..3 * n],
            &(0..n)
                .map(|i| -((i as f32 - 9.0).powi(2)))
                .collect::<Vec<_>>(),
        )
        .unwrap();
        assert_eq!((plan.start_node, plan.goal_node), (2, 9));
        assert_eq!(plan.nodes, (2..=9).collect::<Vec<_>>());
        let same = g.shortest_path(4, 4).unwrap().unwrap();
        assert_eq!(same, (vec![4], 0.0));
    }

    #[test]
    fn unreachable_and_bad_input_are_errors() {
        // Two clusters with astronomically unlikely transitions between them.
        let n = 4;
        let mut s = vec![0.0f32; n * n];
        for i in 0..n {
            for j in 0..n {
                s[i * n + j] = if (i < 2) == (j < 2) { 0.0 } else { -1000.0 };
            }
        }
        let g = MemoryGraph::from_scores(&s, n).unwrap();
        assert!(g.shortest_path(0, 3).unwrap().is_none());
        let e = plan_path(&g, &[1.0, 0.0, 0.0, 0.0], &[0.0, 0.0, 0.0, 1.0]).unwrap_err();
        assert!(e.to_string().contains("unreachable"), "{e}");
        assert!(g.shortest_path(0, 9).is_err());
        assert!(plan_path(&g, &[0.0; 3], &[0.0; 4]).is_err());
        assert_eq!(best_node(&[f32::NAN, 1.0, 3.0, 3.0]), Some(2));
        assert_eq!(best_node(&[f32::NAN]), None);
    }
}
