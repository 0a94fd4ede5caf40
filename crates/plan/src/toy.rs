//! Analytic 2-D models for tests, benches and sanity checks.
//!
//! A point moves in `[-1, 1]^2` by `step * a` per step (plus a stream's drift
//! inside a one-way strip). The density is the true model's: 0 where the
//! straight segment `z -> z'` is a possible step (inside the box, clear of
//! every wall, not longer than `max_step`, and, inside a strip, not against
//! its flow), [`ToyModel::IMPOSSIBLE`] elsewhere. Expansion does not stop at
//! walls: a step through a wall is predicted and then fails the density test,
//! which is exactly what the planner's density test is for.

use crate::model::{LatentModel, ModelResult, ModelThresholds};

/// Axis-aligned rectangle `[x0, x1] x [y0, y1]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    /// Left.
    pub x0: f32,
    /// Right.
    pub x1: f32,
    /// Bottom.
    pub y0: f32,
    /// Top.
    pub y1: f32,
}

impl Rect {
    /// The rectangle `[x0, x1] x [y0, y1]`.
    pub const fn new(x0: f32, x1: f32, y0: f32, y1: f32) -> Self {
        Self { x0, x1, y0, y1 }
    }

    /// Whether `p` is inside (closed).
    pub fn contains(&self, p: [f32; 2]) -> bool {
        (self.x0..=self.x1).contains(&p[0]) && (self.y0..=self.y1).contains(&p[1])
    }

    /// Whether the segment `a -> b` touches the rectangle (Liang-Barsky).
    pub fn hits_segment(&self, a: [f32; 2], b: [f32; 2]) -> bool {
        let d = [b[0] - a[0], b[1] - a[1]];
        let (mut t0, mut t1) = (0.0f32, 1.0f32);
        for (p, q) in [
            (-d[0], a[0] - self.x0),
            (d[0], self.x1 - a[0]),
            (-d[1], a[1] - self.y0),
            (d[1], self.y1 - a[1]),
        ] {
            if p == 0.0 {
                if q < 0.0 {
                    return false;
                }
            } else {
                let t = q / p;
                if p < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
                if t0 > t1 {
                    return false;
                }
            }
        }
        true
    }
}

/// A region where every step is carried by `drift`, and no step may move
/// against it (block-asym's stream).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stream {
    /// Where the stream flows.
    pub region: Rect,
    /// Displacement added to every step that starts inside.
    pub drift: [f32; 2],
}

/// A smooth, deterministic "uncertainty" `0.5 + 0.5 sin(f x) sin(f y)` of
/// the predicted state, to exercise the uncertainty test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UncertaintyField {
    /// Spatial frequency `f`.
    pub frequency: f32,
}

/// Analytic 2-D model; see the module docs.
#[derive(Clone, Debug, PartialEq)]
pub struct ToyModel {
    /// Wall rectangles.
    pub walls: Vec<Rect>,
    /// One-way regions.
    pub streams: Vec<Stream>,
    /// Displacement per unit action.
    pub step: f32,
    /// Longest possible step (measured from the drift inside a stream).
    pub max_step: f32,
    /// Optional uncertainty field (otherwise 0).
    pub uncertainty: Option<UncertaintyField>,
    /// Thresholds the planner gets.
    pub thresholds: ModelThresholds,
}

impl ToyModel {
    /// The log density of an impossible transition.
    pub const IMPOSSIBLE: f32 = -1e9;

    /// An empty box: step 0.1, max step 0.15, `tau_t = -1`, `tau_e = 0.5`,
    /// `r_neigh = 0.1`, `r_discard = 0.025`.
    pub fn open() -> Self {
        ToyModel {
            walls: Vec::new(),
            streams: Vec::new(),
            step: 0.1,
            max_step: 0.15,
            uncertainty: None,
            thresholds: ModelThresholds::new(-1.0, 0.5, 0.1),
        }
    }

    /// The S corridor of block-s: walls of thickness 0.1 at `y = -1/3` for
    /// `x in [-1, 0.55]` and at `y = +1/3` for `x in [-0.55, 1]`.
    pub fn s_corridor() -> Self {
        let h = 0.05;
        let y = 1.0 / 3.0;
        ToyModel {
            walls: vec![
                Rect::new(-1.0, 0.55, -y - h, -y + h),
                Rect::new(-0.55, 1.0, y - h, y + h),
            ],
            ..ToyModel::open()
        }
    }

    /// The ring of block-asym: obstacle `[-0.45, 0.45] x [-0.5, 0.5]` and a
    /// downward stream `(0, -0.15)` in the left corridor (`x < -0.45`,
    /// `|y| < 0.5`).
    pub fn asym_ring() -> Self {
        ToyModel {
            walls: vec![Rect::new(-0.45, 0.45, -0.5, 0.5)],
            streams: vec![Stream {
                region: Rect::new(-1.0, -0.45, -0.5, 0.5),
                drift: [0.0, -0.15],
            }],
            ..ToyModel::open()
        }
    }

    /// Adds a wall.
    pub fn with_wall(mut self, r: Rect) -> Self {
        self.walls.push(r);
        self
    }

    /// Sets the uncertainty field.
    pub fn with_uncertainty(mut self, frequency: f32, tau_e: f32) -> Self {
        self.uncertainty = Some(UncertaintyField { frequency });
        self.thresholds.tau_e = tau_e;
        self
    }

    /// The stream a point is in, if any.
    pub fn stream_at(&self, p: [f32; 2]) -> Option<&Stream> {
        self.streams.iter().find(|s| s.region.contains(p))
    }

    /// Uncertainty reported for a predicted state.
    pub fn uncertainty_at(&self, p: [f32; 2]) -> f32 {
        match self.uncertainty {
            Some(f) => 0.5 + 0.5 * (f.frequency * p[0]).sin() * (f.frequency * p[1]).sin(),
            None => 0.0,
        }
    }

    /// The successor of `p` under action `a` (not checked against walls).
    pub fn step_from(&self, p: [f32; 2], a: [f32; 2]) -> [f32; 2] {
        let drift = self.stream_at(p).map_or([0.0, 0.0], |s| s.drift);
        let a = [a[0].clamp(-1.0, 1.0), a[1].clamp(-1.0, 1.0)];
        [
            (p[0] + self.step * a[0] + drift[0]).clamp(-1.0, 1.0),
            (p[1] + self.step * a[1] + drift[1]).clamp(-1.0, 1.0),
        ]
    }

    /// Whether `a -> b` is a possible step.
    pub fn feasible(&self, a: [f32; 2], b: [f32; 2]) -> bool {
        let inside = |p: [f32; 2]| p.iter().all(|v| (-1.0..=1.0).contains(v));
        if !inside(a) || !inside(b) {
            return false;
        }
        let mut d = [b[0] - a[0], b[1] - a[1]];
        if let Some(s) = self.stream_at(a) {
            // Moving against the flow is impossible, whatever the action.
            if d[0] * s.drift[0] + d[1] * s.drift[1] < 0.0 {
                return false;
            }
            d = [d[0] - s.drift[0], d[1] - s.drift[1]];
        }
        if (d[0] * d[0] + d[1] * d[1]).sqrt() > self.max_step {
            return false;
        }
        !self.walls.iter().any(|w| w.hits_segment(a, b))
    }
}

fn pt(z: &[f32], i: usize) -> [f32; 2] {
    [z[2 * i], z[2 * i + 1]]
}

impl LatentModel for ToyModel {
    fn latent_dim(&self) -> usize {
        2
    }

    fn action_dim(&self) -> usize {
        2
    }

    fn thresholds(&self) -> ModelThresholds {
        self.thresholds
    }

    fn expand(&mut self, z: &[f32], a: &[f32], next: &mut [f32], unc: &mut [f32]) -> ModelResult {
        for (i, u) in unc.iter_mut().enumerate() {
            let q = self.step_from(pt(z, i), pt(a, i));
            next[2 * i] = q[0];
            next[2 * i + 1] = q[1];
            *u = self.uncertainty_at(q);
        }
        Ok(())
    }

    fn log_density(&mut self, z: &[f32], z_next: &[f32], out: &mut [f32]) -> ModelResult {
        for (i, o) in out.iter_mut().enumerate() {
            *o = if self.feasible(pt(z, i), pt(z_next, i)) {
                0.0
            } else {
                Self::IMPOSSIBLE
            };
        }
        Ok(())
    }
}
