//! Uniform hash grid for radius queries in the latent space.
//!
//! Cells are cubes of side `cell` (the planner uses `r_neigh`) over the first
//! `min(dim, 3)` coordinates; a query visits the cells its ball touches in
//! those coordinates and checks the exact full-dimensional distance. With a
//! radius of one cell that is at most 27 cells, whatever the tree's size. The
//! grid only prunes: it is exact for any data, and merely slower when the
//! latent points barely vary in the first coordinates.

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

#[derive(Debug)]
pub(crate) struct Grid {
    dim: usize,
    gdims: usize,
    inv_cell: f32,
    cells: HashMap<Key, Vec<u32>, BuildHasherDefault<CellHasher>>,
}

impl Grid {
    pub(crate) fn new(dim: usize, cell: f32) -> Self {
        Grid {
            dim,
            gdims: dim.min(3),
            inv_cell: 1.0 / cell,
            cells: HashMap::default(),
        }
    }

    fn coord(&self, v: f32) -> i32 {
        // Saturating float-to-int casts keep absurd latents in the edge cells.
        (v * self.inv_cell).floor() as i32
    }

    fn key(&self, z: &[f32]) -> Key {
        let c = |k: usize| if k < self.gdims { self.coord(z[k]) } else { 0 };
        (c(0), c(1), c(2))
    }

    pub(crate) fn insert(&mut self, z: &[f32], id: u32) {
        let k = self.key(z);
        self.cells.entry(k).or_default().push(id);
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
        let r2 = radius * radius;
        let mut lo = [0i32; 3];
        let mut hi = [0i32; 3];
        for k in 0..self.gdims {
            lo[k] = self.coord(z[k] - radius);
            hi[k] = self.coord(z[k] + radius);
        }
        let span = |k: usize| i64::from(hi[k]) - i64::from(lo[k]) + 1;
        let cells_to_visit: i64 = (0..self.gdims).map(span).product();
        let n = latents.len() / self.dim;
        if cells_to_visit > n as i64 {
            // A huge radius would visit more empty cells than there are points.
            for id in 0..n {
                let d2 = dist2(z, &latents[id * self.dim..][..self.dim]);
                if d2 <= r2 && f(id as u32, d2) {
                    return true;
                }
            }
            return false;
        }
        for a in lo[0]..=hi[0] {
            for b in lo[1]..=hi[1] {
                for c in lo[2]..=hi[2] {
                    let Some(ids) = self.cells.get(&(a, b, c)) else {
                        continue;
                    };
                    for &id in ids {
                        let p = &latents[id as usize * self.dim..][..self.dim];
                        let d2 = dist2(z, p);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_exactly_the_points_a_scan_finds() {
        let dim = 5;
        let mut latents = Vec::new();
        let mut grid = Grid::new(dim, 0.3);
        let mut s = 1u64;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        };
        for id in 0..500u32 {
            let p: Vec<f32> = (0..dim).map(|_| next()).collect();
            grid.insert(&p, id);
            latents.extend(p);
        }
        for radius in [0.05, 0.3, 0.7, 5.0] {
            for _ in 0..20 {
                let q: Vec<f32> = (0..dim).map(|_| next()).collect();
                let mut got = Vec::new();
                grid.visit_within(&q, radius, &latents, |id, _| {
                    got.push(id);
                    false
                });
                got.sort_unstable();
                let want: Vec<u32> = (0..500u32)
                    .filter(|&i| dist2(&q, &latents[i as usize * dim..][..dim]) <= radius * radius)
                    .collect();
                assert_eq!(got, want);
            }
        }
    }
}
