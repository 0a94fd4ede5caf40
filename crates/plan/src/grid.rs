//! Uniform hash grid for radius queries in the latent space.
//!
//! Points are projected onto (at most) three orthonormal directions and
//! binned in cubes of side `cell` (the planner uses `r_neigh`); a query
//! visits the cells its ball touches in the projection and checks the exact
//! full-dimensional distance. An orthonormal projection never lengthens a
//! distance, so every point within the radius is found, whatever the
//! directions: they only decide how many non-neighbours get checked too.
//!
//! The directions start as the first three axes and are re-fitted to the
//! points' three principal components (subspace iteration on their
//! covariance) whenever the number of points doubles from 64: a
//! learned latent of a 2-D scene is a thin sheet in 8 or 16 dimensions, often
//! oblique to the axes, and projecting it onto axes would squash it and put
//! many far points into near cells. Re-fitting is deterministic and costs
//! `O(n d^2)` a handful of times per query.
//!
//! Each cell stores its points' ids and latents side by side, so the distance
//! checks read contiguous memory.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use crate::model::dist2;

/// FxHash-style hasher: the keys are three small integers, and SipHash would
/// cost more than the distance checks it guards.
#[derive(Default)]
pub(crate) struct CellHasher(u64);

impl Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }
    fn write_i32(&mut self, v: i32) {
        self.write_u64(u64::from(v as u32));
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

type Key = (i32, i32, i32);

#[derive(Debug, Default)]
struct Cell {
    ids: Vec<u32>,
    /// `ids.len() x dim` latents.
    points: Vec<f32>,
}

#[derive(Debug)]
pub(crate) struct Grid {
    dim: usize,
    /// Number of projected coordinates: `min(dim, 3)` at first, then the
    /// number of principal directions with a spread above one cell.
    gdims: usize,
    inv_cell: f32,
    /// `gdims x dim` orthonormal rows.
    basis: Vec<f32>,
    cells: HashMap<Key, Cell, BuildHasherDefault<CellHasher>>,
    len: usize,
    next_refit: usize,
}

const FIRST_REFIT: usize = 64;

impl Grid {
    pub(crate) fn new(dim: usize, cell: f32) -> Self {
        let gdims = dim.min(3);
        let mut basis = vec![0.0; gdims * dim];
        for k in 0..gdims {
            basis[k * dim + k] = 1.0;
        }
        Grid {
            dim,
            gdims,
            inv_cell: 1.0 / cell,
            basis,
            cells: HashMap::default(),
            len: 0,
            // With three or fewer dimensions the axes are already exact.
            next_refit: if dim > 3 { FIRST_REFIT } else { usize::MAX },
        }
    }

    fn project(&self, z: &[f32]) -> [f32; 3] {
        let mut p = [0.0; 3];
        for (k, pk) in p.iter_mut().enumerate().take(self.gdims) {
            let row = &self.basis[k * self.dim..(k + 1) * self.dim];
            *pk = row.iter().zip(z).map(|(a, b)| a * b).sum();
        }
        p
    }

    fn coord(&self, v: f32) -> i32 {
        // Saturating float-to-int casts keep absurd latents in the edge cells.
        (v * self.inv_cell).floor() as i32
    }

    fn key(&self, p: [f32; 3]) -> Key {
        let c = |k: usize| if k < self.gdims { self.coord(p[k]) } else { 0 };
        (c(0), c(1), c(2))
    }

    /// Adds point `id` (ids must be `0, 1, 2, ...` in order; `latents` holds
    /// every point so far, this one included).
    pub(crate) fn insert(&mut self, latents: &[f32], id: u32) {
        let d = self.dim;
        let z = &latents[id as usize * d..][..d];
        let k = self.key(self.project(z));
        let cell = self.cells.entry(k).or_default();
        cell.ids.push(id);
        cell.points.extend_from_slice(z);
        self.len += 1;
        if self.len >= self.next_refit {
            self.next_refit = self.next_refit.saturating_mul(2);
            self.refit(latents);
        }
    }

    /// Re-fits the projection to the points' principal directions and
    /// re-bins every point.
    fn refit(&mut self, latents: &[f32]) {
        let (d, n) = (self.dim, self.len);
        if let Some((basis, spread)) = principal_directions(&latents[..n * d], d, 3) {
            // A direction along which the points spread less than a cell
            // prunes nothing and triples the cells a query visits.
            let cell = 1.0 / self.inv_cell;
            self.gdims = spread.iter().filter(|&&s| s > cell).count().clamp(1, 3);
            self.basis = basis[..self.gdims * d].to_vec();
        }
        self.cells.clear();
        for id in 0..n {
            let z = &latents[id * d..(id + 1) * d];
            let k = self.key(self.project(z));
            let cell = self.cells.entry(k).or_default();
            cell.ids.push(id as u32);
            cell.points.extend_from_slice(z);
        }
    }

    /// Calls `f(id, squared distance)` for every point within `radius` of `z`
    /// (inclusive), in a deterministic order; stops early when `f` returns
    /// `true`, and returns whether it did.
    pub(crate) fn visit_within(
        &self,
        z: &[f32],
        radius: f32,
        latents: &[f32],
        mut f: impl FnMut(u32, f32) -> bool,
    ) -> bool {
        let d = self.dim;
        let r2 = radius * radius;
        let p = self.project(z);
        let mut lo = [0i32; 3];
        let mut hi = [0i32; 3];
        for k in 0..self.gdims {
            lo[k] = self.coord(p[k] - radius);
            hi[k] = self.coord(p[k] + radius);
        }
        let span = |k: usize| i64::from(hi[k]) - i64::from(lo[k]) + 1;
        let cells_to_visit: i64 = (0..self.gdims).map(span).product();
        if cells_to_visit > self.len as i64 {
            // A huge radius would visit more empty cells than there are points.
            for id in 0..self.len {
                let d2 = dist2(z, &latents[id * d..][..d]);
                if d2 <= r2 && f(id as u32, d2) {
                    return true;
                }
            }
            return false;
        }
        for a in lo[0]..=hi[0] {
            for b in lo[1]..=hi[1] {
                for c in lo[2]..=hi[2] {
                    let Some(cell) = self.cells.get(&(a, b, c)) else {
                        continue;
                    };
                    for (&id, q) in cell.ids.iter().zip(cell.points.chunks_exact(d)) {
                        let d2 = dist2(z, q);
                        if d2 <= r2 && f(id, d2) {
                            return true;
                        }
                    }
                }
            }
        }
        false
    }
}

/// The `k` leading principal directions of `n x d` points, as `k x d`
/// orthonormal rows, with the points' standard deviation along each, by
/// subspace iteration on the covariance; `None` for degenerate input (all
/// points equal, or non-finite values).
fn principal_directions(points: &[f32], d: usize, k: usize) -> Option<(Vec<f32>, Vec<f32>)> {
    let n = points.len() / d;
    if n < 2 {
        return None;
    }
    let mut mean = vec![0.0f64; d];
    for z in points.chunks_exact(d) {
        for (m, &v) in mean.iter_mut().zip(z) {
            *m += f64::from(v);
        }
    }
    for m in &mut mean {
        *m /= n as f64;
    }
    let mut cov = vec![0.0f64; d * d];
    for z in points.chunks_exact(d) {
        for i in 0..d {
            let ci = f64::from(z[i]) - mean[i];
            for j in 0..d {
                cov[i * d + j] += ci * (f64::from(z[j]) - mean[j]);
            }
        }
    }
    if !cov.iter().all(|v| v.is_finite()) || cov.iter().all(|&v| v == 0.0) {
        return None;
    }
    // A fixed, generic start: no column is orthogonal to a typical subspace.
    let mut q: Vec<Vec<f64>> = (0..k)
        .map(|c| {
            (0..d)
                .map(|i| (((i * 7 + c * 13 + 1) % 17) as f64 - 8.0) / 8.0 + 0.01 * (i as f64))
                .collect()
        })
        .collect();
    for _ in 0..50 {
        let mut next: Vec<Vec<f64>> = q
            .iter()
            .map(|col| {
                (0..d)
                    .map(|i| (0..d).map(|j| cov[i * d + j] * col[j]).sum())
                    .collect()
            })
            .collect();
        orthonormalise(&mut next);
        q = next;
    }
    let spread = q
        .iter()
        .map(|col| {
            let cq: Vec<f64> = (0..d)
                .map(|i| (0..d).map(|j| cov[i * d + j] * col[j]).sum())
                .collect();
            let var = col.iter().zip(&cq).map(|(a, b)| a * b).sum::<f64>() / n as f64;
            var.max(0.0).sqrt() as f32
        })
        .collect();
    Some((q.into_iter().flatten().map(|v| v as f32).collect(), spread))
}

/// Gram-Schmidt; a column that vanishes is replaced by the first axis that
/// is independent of the columns before it.
fn orthonormalise(cols: &mut [Vec<f64>]) {
    let d = cols.first().map_or(0, Vec::len);
    for c in 0..cols.len() {
        let mut candidates = std::iter::once(cols[c].clone()).chain((0..d).map(|a| {
            let mut e = vec![0.0; d];
            e[a] = 1.0;
            e
        }));
        let fixed = loop {
            let Some(mut v) = candidates.next() else {
                break vec![0.0; d];
            };
            for prev in &cols[..c] {
                let dot: f64 = v.iter().zip(prev).map(|(a, b)| a * b).sum();
                for (x, p) in v.iter_mut().zip(prev) {
                    *x -= dot * p;
                }
            }
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm > 1e-9 {
                break v.into_iter().map(|x| x / norm).collect();
            }
        };
        cols[c] = fixed;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(s: &mut u64) -> f32 {
        *s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }

    fn check(dim: usize, points: impl Fn(&mut u64) -> Vec<f32>) {
        let mut latents = Vec::new();
        let mut grid = Grid::new(dim, 0.3);
        let mut s = 1u64;
        for id in 0..700u32 {
            latents.extend(points(&mut s));
            grid.insert(&latents, id);
        }
        for radius in [0.0, 0.05, 0.3, 0.7, 5.0] {
            for _ in 0..20 {
                let q = points(&mut s);
                let mut got = Vec::new();
                grid.visit_within(&q, radius, &latents, |id, d2| {
                    assert!((d2 - dist2(&q, &latents[id as usize * dim..][..dim])).abs() < 1e-6);
                    got.push(id);
                    false
                });
                got.sort_unstable();
                let want: Vec<u32> = (0..700u32)
                    .filter(|&i| dist2(&q, &latents[i as usize * dim..][..dim]) <= radius * radius)
                    .collect();
                assert_eq!(got, want, "dim {dim} radius {radius}");
            }
        }
    }

    #[test]
    fn finds_exactly_the_points_a_scan_finds() {
        check(2, |s| vec![lcg(s), lcg(s)]);
        check(5, |s| (0..5).map(|_| lcg(s)).collect());
        // A tilted 2-D sheet in 8-D (the learned-latent case), and points
        // that only vary in the last coordinates (axes would be useless).
        check(8, |s| {
            let (u, v) = (lcg(s), lcg(s));
            (0..8)
                .map(|i| u * (i as f32 * 0.3).sin() + v * (i as f32 * 0.7).cos())
                .collect()
        });
        check(8, |s| {
            let mut z = vec![0.25; 8];
            z[6] = lcg(s);
            z[7] = lcg(s);
            z
        });
    }

    #[test]
    fn principal_directions_find_the_sheet() {
        let mut s = 3u64;
        let mut pts = Vec::new();
        for _ in 0..500 {
            let (u, v) = (lcg(&mut s), lcg(&mut s));
            pts.extend([0.0, 0.0, 0.0, 0.0, 0.0, u, v, 0.0]);
        }
        let (b, spread) = principal_directions(&pts, 8, 3).expect("non-degenerate");
        // Uniform on [-1, 1]: standard deviation 1/sqrt(3) in the sheet, 0 off it.
        assert!((spread[0] - 0.577).abs() < 0.05 && (spread[1] - 0.577).abs() < 0.05);
        assert!(spread[2] < 1e-3, "{spread:?}");
        for k in 0..2 {
            let row = &b[k * 8..(k + 1) * 8];
            let in_sheet = row[5] * row[5] + row[6] * row[6];
            assert!((in_sheet - 1.0).abs() < 1e-4, "row {k}: {row:?}");
        }
        for i in 0..3 {
            for j in 0..3 {
                let dot: f32 = (0..8).map(|t| b[i * 8 + t] * b[j * 8 + t]).sum();
                assert!((dot - if i == j { 1.0 } else { 0.0 }).abs() < 1e-4);
            }
        }
    }
}
