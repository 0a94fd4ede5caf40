//! Collide-and-slide of an axis-aligned square among axis-aligned boxes: how
//! the block agents move.
//!
//! Why not rapier's `KinematicCharacterController`: it has an `up` axis and
//! classifies contacts by their angle to it (ground, slope, ceiling), so a
//! block slid along vertical walls less than along horizontal ones (measured
//! on block-s turned by 90 degrees: 1.8% less per uniform random step,
//! 11% less under the dataset's correlated actions; README, "Design
//! choices"). A top-down world has no up. Every shape here is an
//! axis-aligned box, so slab tests make the sweep exact, and the arithmetic
//! below treats both axes and both signs alike: turning or mirroring the
//! world turns or mirrors the motion bit for bit (`tests/block.rs`).

use crate::layout::Aabb;

/// Gap left between the block and a wall it touched. Small against a pixel
/// (1/32 world units at 64x64), so it does not show; large against rounding,
/// so a block resting on a wall slides along it freely.
pub const SKIN: f32 = 1e-3;

/// Where a square of half side `half` at `pos` ends up when moved by
/// `motion` among `obstacles`: it moves until it touches one, the part of
/// the remaining motion into that face is dropped, and it goes on with the
/// rest. Each axis can be stopped once, so three passes always finish.
pub fn slide(pos: [f32; 2], motion: [f32; 2], half: f32, obstacles: &[Aabb]) -> [f32; 2] {
    let mut p = pos;
    let mut d = motion;
    for _ in 0..3 {
        if d == [0.0, 0.0] {
            break;
        }
        let Some(hit) = first_contact(p, d, half, obstacles) else {
            return [p[0] + d[0], p[1] + d[1]];
        };
        for k in 0..2 {
            match hit.rest[k] {
                Some(rest) => {
                    p[k] = rest;
                    d[k] = 0.0;
                }
                None => {
                    p[k] += hit.t * d[k];
                    d[k] *= 1.0 - hit.t;
                }
            }
        }
    }
    p
}

/// The first contact along a motion.
struct Contact {
    /// Fraction of the motion done when it happens.
    t: f32,
    /// Per axis: stopped there, at this coordinate (`SKIN` off the face).
    rest: [Option<f32>; 2],
}

/// The earliest face the square meets moving by `d` from `p`, if it meets
/// one within the motion. Contacts are detected `SKIN / 2` early, so a
/// square resting `SKIN` off a face is not touching it, and one that
/// rounding pushed closer is put back at `SKIN`.
fn first_contact(p: [f32; 2], d: [f32; 2], half: f32, obstacles: &[Aabb]) -> Option<Contact> {
    let reach = half + 0.5 * SKIN;
    let mut best: Option<Contact> = None;
    for b in obstacles {
        let mut enter = [f32::NEG_INFINITY; 2];
        let mut exit = [f32::INFINITY; 2];
        let mut rest = [0.0; 2];
        let mut outside = false;
        for k in 0..2 {
            // The slab of centres that overlap the box along axis k.
            let (lo, hi) = (b.min[k] - reach, b.max[k] + reach);
            if d[k] > 0.0 {
                enter[k] = (lo - p[k]) / d[k];
                exit[k] = (hi - p[k]) / d[k];
                rest[k] = b.min[k] - half - SKIN;
            } else if d[k] < 0.0 {
                enter[k] = (hi - p[k]) / d[k];
                exit[k] = (lo - p[k]) / d[k];
                rest[k] = b.max[k] + half + SKIN;
            } else if p[k] <= lo || p[k] >= hi {
                outside = true;
            }
        }
        let first = enter[0].max(enter[1]);
        let t = first.max(0.0);
        if outside || t >= 1.0 || exit[0].min(exit[1]) <= t {
            continue;
        }
        let stopped = if first >= 0.0 {
            [0, 1].map(|k| (enter[k] == first).then_some(rest[k]))
        } else {
            // Already inside the detection band (rounding, or a start drawn
            // closer than SKIN / 2): only the face it is that close to can
            // stop it, and only if it moves into that face. Anything else
            // (moving away, sliding along) passes this box.
            [0, 1].map(|k| {
                let (lo, hi) = (b.min[k] - reach, b.max[k] + reach);
                let near = if d[k] > 0.0 {
                    p[k] - lo <= SKIN
                } else {
                    d[k] < 0.0 && hi - p[k] <= SKIN
                };
                near.then_some(rest[k])
            })
        };
        if stopped == [None, None] {
            continue;
        }
        let contact = Contact { t, rest: stopped };
        best = match best {
            Some(c) if c.t < t => Some(c),
            // Two faces met at once (an inner corner): stop on both.
            Some(c) if c.t == t => Some(Contact {
                t,
                rest: [c.rest[0].or(contact.rest[0]), c.rest[1].or(contact.rest[1])],
            }),
            _ => Some(contact),
        };
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    const WALL: Aabb = Aabb {
        min: [0.5, -1.0],
        max: [0.6, 1.0],
    };

    #[test]
    fn free_motion_is_the_motion() {
        assert_eq!(slide([0.0, 0.0], [0.1, -0.05], 0.08, &[WALL]), [0.1, -0.05]);
    }

    #[test]
    fn a_wall_stops_the_normal_part_and_keeps_the_tangential_part() {
        let p = slide([0.3, 0.0], [0.2, 0.1], 0.08, &[WALL]);
        assert!((p[0] - (0.5 - 0.08 - SKIN)).abs() < 1e-6, "{p:?}");
        assert!((p[1] - 0.1).abs() < 1e-6, "{p:?}");
        // Resting on the wall, tangential motion is free.
        let q = slide(p, [0.0, 0.1], 0.08, &[WALL]);
        assert_eq!(q, [p[0], p[1] + 0.1]);
    }

    #[test]
    fn a_square_closer_than_the_skin_neither_jumps_nor_passes_through() {
        let wall = Aabb {
            min: [0.5, -0.5],
            max: [0.6, 0.5],
        };
        // 0.0002 off the wall's left face, inside the detection band.
        let p = [0.5 - 0.08 - 0.0002, 0.0];
        // Sliding along: free, no jump to the wall's end.
        assert_eq!(slide(p, [0.0, 0.1], 0.08, &[wall]), [p[0], 0.1]);
        // Away: free, not through the wall.
        assert_eq!(slide(p, [-0.1, 0.0], 0.08, &[wall]), [p[0] - 0.1, 0.0]);
        // Into it: held at the skin.
        let q = slide(p, [0.1, 0.0], 0.08, &[wall]);
        assert!(
            (q[0] - (0.5 - 0.08 - SKIN)).abs() < 1e-6 && q[1] == 0.0,
            "{q:?}"
        );
    }

    #[test]
    fn a_square_moving_away_from_a_wall_it_touches_is_not_held() {
        let p = [0.5 - 0.08 - SKIN, 0.0];
        assert_eq!(slide(p, [-0.1, 0.0], 0.08, &[WALL]), [p[0] - 0.1, 0.0]);
    }
}
