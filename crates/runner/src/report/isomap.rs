//! A 2-D Isomap of latent data (paper Fig. 4): a k-nearest-neighbour graph,
//! geodesic distances by Dijkstra, classical MDS of those distances.
//!
//! New points (planned trees and paths) are placed by the inverse-distance
//! weighted average of their `k` nearest landmarks' coordinates — a simple
//! out-of-sample extension that keeps a point on the data's manifold.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use elast_plan::dist2;

use faer::{Mat, Side};

/// Why an Isomap cannot be fitted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IsomapError {
    #[error("needs at least 3 points of dimension > 0, got {values} values for dimension {dim}")]
    TooFewPoints { values: usize, dim: usize },
    /// faer's eigendecomposition error (its Debug text: it has no Display).
    #[error("eigendecomposition failed: {0}")]
    Eigen(String),
}

#[derive(Debug, Clone)]
pub struct Isomap {
    pub dim: usize,
    /// Landmarks, `n x dim`.
    pub points: Vec<f32>,
    /// Their 2-D coordinates.
    pub coords: Vec<[f32; 2]>,
    pub k: usize,
}

/// A Dijkstra queue entry: a non-negative distance as its IEEE bits (which
/// order like the distances themselves) and the node, smallest first.
fn entry(d: f64, node: usize) -> Reverse<(u64, usize)> {
    Reverse((d.to_bits(), node))
}

fn nearest(
    points: &[f32],
    dim: usize,
    q: &[f32],
    k: usize,
    skip: Option<usize>,
) -> Vec<(f32, usize)> {
    let mut best: Vec<(f32, usize)> = Vec::with_capacity(k + 1);
    for (j, p) in points.chunks_exact(dim).enumerate() {
        if Some(j) == skip {
            continue;
        }
        let d = dist2(p, q);
        if best.len() < k || d < best[best.len() - 1].0 {
            let at = best.partition_point(|&(e, _)| e <= d);
            best.insert(at, (d, j));
            best.truncate(k);
        }
    }
    best
}

impl Isomap {
    /// Embed `points` (`n x dim`, n >= 3) with a `k`-NN graph.
    pub fn fit(points: &[f32], dim: usize, k: usize) -> Result<Isomap, IsomapError> {
        let n = points.len() / dim.max(1);
        if dim == 0 || n < 3 || points.len() != n * dim {
            return Err(IsomapError::TooFewPoints {
                values: points.len(),
                dim,
            });
        }
        let k = k.clamp(1, n - 1);
        // Symmetric kNN graph.
        let mut adj: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
        for i in 0..n {
            for (d, j) in nearest(points, dim, &points[i * dim..(i + 1) * dim], k, Some(i)) {
                let w = (d as f64).sqrt();
                adj[i].push((j, w));
                adj[j].push((i, w));
            }
        }
        // All-pairs geodesics.
        let mut geo = vec![f64::INFINITY; n * n];
        for s in 0..n {
            let row = &mut geo[s * n..(s + 1) * n];
            row[s] = 0.0;
            let mut heap = BinaryHeap::new();
            heap.push(entry(0.0, s));
            while let Some(Reverse((bits, u))) = heap.pop() {
                let d = f64::from_bits(bits);
                if d > row[u] {
                    continue;
                }
                for &(v, w) in &adj[u] {
                    let nd = d + w;
                    if nd < row[v] {
                        row[v] = nd;
                        heap.push(entry(nd, v));
                    }
                }
            }
        }
        // Disconnected pieces: place them at the largest finite distance, so
        // that they sit apart instead of breaking the embedding.
        let max = geo
            .iter()
            .copied()
            .filter(|d| d.is_finite())
            .fold(0.0, f64::max);
        for d in geo.iter_mut().filter(|d| !d.is_finite()) {
            *d = max;
        }
        // Classical MDS: B = -1/2 J D^2 J, top two eigenpairs.
        let sq: Vec<f64> = geo.iter().map(|d| d * d).collect();
        let row_mean: Vec<f64> = (0..n)
            .map(|i| sq[i * n..(i + 1) * n].iter().sum::<f64>() / n as f64)
            .collect();
        let all_mean = row_mean.iter().sum::<f64>() / n as f64;
        let b = Mat::<f64>::from_fn(n, n, |i, j| {
            -0.5 * (sq[i * n + j] - row_mean[i] - row_mean[j] + all_mean)
        });
        let eig = b
            .self_adjoint_eigen(Side::Lower)
            .map_err(|e| IsomapError::Eigen(format!("{e:?}")))?;
        let s = eig.S().column_vector();
        let u = eig.U();
        // Eigenvalues come in nondecreasing order: the last two are the largest.
        let top = [n - 1, n - 2];
        let coords = (0..n)
            .map(|i| {
                let c = |t: usize| (u[(i, t)] * s[t].max(0.0).sqrt()) as f32;
                [c(top[0]), c(top[1])]
            })
            .collect();
        Ok(Isomap {
            dim,
            points: points.to_vec(),
            coords,
            k,
        })
    }

    /// Place a new point by its nearest landmarks.
    pub fn project(&self, z: &[f32]) -> [f32; 2] {
        let near = nearest(&self.points, self.dim, z, self.k.min(5), None);
        let (mut acc, mut wsum) = ([0.0f32; 2], 0.0f32);
        for (d, j) in near {
            let w = 1.0 / (d.sqrt() + 1e-6);
            acc[0] += w * self.coords[j][0];
            acc[1] += w * self.coords[j][1];
            wsum += w;
        }
        [acc[0] / wsum, acc[1] / wsum]
    }
}

/// Nearest-neighbour lookup from latents to the true agent positions of the
/// data (to draw a latent plan over the true scene).
pub struct LatentIndex {
    dim: usize,
    latents: Vec<f32>,
    positions: Vec<[f32; 2]>,
}

impl LatentIndex {
    pub fn new(dim: usize, latents: Vec<f32>, positions: Vec<[f32; 2]>) -> Self {
        LatentIndex {
            dim,
            latents,
            positions,
        }
    }
    pub fn position(&self, z: &[f32]) -> [f32; 2] {
        nearest(&self.latents, self.dim, z, 1, None)
            .first()
            .map(|&(_, j)| self.positions[j])
            .unwrap_or([0.0, 0.0])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on a "U" in 3-D: Isomap must unroll it, so that the order of
    /// points along the curve is the order along one embedding axis.
    #[test]
    fn unrolls_a_curve() {
        let n = 60;
        let mut pts = Vec::new();
        for i in 0..n {
            let t = std::f32::consts::PI * i as f32 / (n - 1) as f32;
            pts.extend([t.cos(), t.sin(), 0.1 * (i % 2) as f32]);
        }
        let iso = Isomap::fit(&pts, 3, 4).unwrap();
        let first: Vec<f32> = iso.coords.iter().map(|c| c[0]).collect();
        let increasing = first.windows(2).filter(|w| w[1] > w[0]).count();
        let monotone = increasing.max(first.len() - 1 - increasing);
        assert!(monotone >= first.len() - 4, "not unrolled: {first:?}");
        // End to end the embedding spans about the arc length (pi).
        let span = (first[0] - first[n - 1]).abs();
        assert!((span - std::f32::consts::PI).abs() < 0.4, "span {span}");
        // A projected landmark lands near itself.
        let p = iso.project(&pts[30 * 3..31 * 3]);
        assert!((p[0] - iso.coords[30][0]).abs() < 0.1);
    }
}
