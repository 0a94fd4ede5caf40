//! A growable Fenwick (binary indexed) tree of sampling weights.
//!
//! The biased strategy picks a node with probability proportional to
//! `1 / (1 + #reachable neighbours)`, and every admitted node changes the
//! weights of its neighbours: a Fenwick tree makes both the update and the
//! draw `O(log n)` instead of `O(n)`.

#[derive(Clone, Debug, Default)]
pub(crate) struct Fenwick {
    /// 1-based: `tree[i]` holds the sum of `values[i - lowbit(i) .. i]`.
    tree: Vec<f64>,
    values: Vec<f64>,
}

fn lowbit(i: usize) -> usize {
    i & i.wrapping_neg()
}

impl Fenwick {
    pub(crate) fn new() -> Self {
        Fenwick {
            tree: vec![0.0],
            values: Vec::new(),
        }
    }

    pub(crate) fn len(&self) -> usize {
        self.values.len()
    }

    /// Sum of the first `k` values.
    fn prefix(&self, mut k: usize) -> f64 {
        let mut s = 0.0;
        while k > 0 {
            s += self.tree[k];
            k -= lowbit(k);
        }
        s
    }

    pub(crate) fn total(&self) -> f64 {
        self.prefix(self.len())
    }

    pub(crate) fn push(&mut self, w: f64) {
        let i = self.len() + 1;
        let node = w + self.prefix(i - 1) - self.prefix(i - lowbit(i));
        self.tree.push(node);
        self.values.push(w);
    }

    pub(crate) fn set(&mut self, idx: usize, w: f64) {
        let delta = w - self.values[idx];
        self.values[idx] = w;
        let mut i = idx + 1;
        while i < self.tree.len() {
            self.tree[i] += delta;
            i += lowbit(i);
        }
    }

    /// The index whose cumulative weight interval contains `u` (`0 <= u <
    /// total`); rounding at the top end is clamped to the last index.
    pub(crate) fn find(&self, mut u: f64) -> usize {
        let n = self.len();
        let mut pos = 0;
        let mut step = if n == 0 { 0 } else { 1 << n.ilog2() };
        while step > 0 {
            let next = pos + step;
            if next <= n && self.tree[next] <= u {
                pos = next;
                u -= self.tree[next];
            }
            step >>= 1;
        }
        pos.min(n.saturating_sub(1))
    }

    #[cfg(test)]
    pub(crate) fn value(&self, idx: usize) -> f64 {
        self.values[idx]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefix_sums_and_search_match_a_linear_scan() {
        let mut f = Fenwick::new();
        let mut vals = Vec::new();
        for i in 0..100 {
            let w = 1.0 / (1.0 + (i % 7) as f64);
            f.push(w);
            vals.push(w);
            if i % 3 == 0 {
                let j = (i * 5) % vals.len();
                vals[j] = 0.25;
                f.set(j, 0.25);
            }
        }
        let total: f64 = vals.iter().sum();
        assert!((f.total() - total).abs() < 1e-9);
        for k in 0..400 {
            let u = total * (k as f64 + 0.5) / 400.0;
            let mut acc = 0.0;
            let expected = vals
                .iter()
                .position(|w| {
                    acc += w;
                    acc > u
                })
                .unwrap_or(vals.len() - 1);
            assert_eq!(f.find(u), expected, "u = {u}");
        }
        assert_eq!(f.value(3), vals[3]);
    }
}
