//! Rendering tests of the cable env: the gripped end and the cable are
//! visible in one 64x64 frame, and the scene image holds the pole alone.

use super::*;

/// A pixel of the gripper's colour (and of no other colour in the scene).
fn is_gripper(px: &[u8]) -> bool {
    px.iter()
        .zip(GRIPPER)
        .all(|(&a, b)| (i32::from(a) - i32::from(b)).abs() <= 30)
}

/// A pixel of the cable's colour, fully covered (not an anti-aliased rim).
fn is_cable(px: &[u8]) -> bool {
    px.iter()
        .zip(AGENT)
        .all(|(&a, b)| (i32::from(a) - i32::from(b)).abs() <= 30)
}

/// The state is visible in one 64x64 frame: the gripped end is a disk of its
/// own colour centred on node 0, and the cable is at least 2 px wide in every
/// direction it runs (horizontal, vertical, diagonal).
#[test]
fn gripper_and_cable_are_visible_at_64_px() {
    use std::f32::consts::{FRAC_PI_2, FRAC_PI_4};
    for (start, angle) in [
        ([-0.5f32, 0.6f32], 0.0f32),
        ([-0.6, -0.5], FRAC_PI_2),
        ([-0.9, -0.1], FRAC_PI_4),
        ([0.9, -0.9], 2.5),
    ] {
        let mut e = env();
        let Some(nodes) = straight_cable(start, angle) else {
            panic!("no straight cable from {start:?} at angle {angle}");
        };
        e.nodes = nodes;
        let img = image(&mut e);
        let grip = world_to_pixel(e.nodes[0], 64);
        let (mut sum, mut count) = ([0.0f32; 2], 0.0f32);
        for (i, px) in img.chunks_exact(3).enumerate() {
            if is_gripper(px) {
                let c = [(i % 64) as f32 + 0.5, (i / 64) as f32 + 0.5];
                sum = [sum[0] + c[0], sum[1] + c[1]];
                count += 1.0;
            }
        }
        // A disk of radius 2.24 px covers about 16 pixels.
        assert!(count >= 12.0, "angle {angle}: {count} gripper pixels");
        let centre = [sum[0] / count, sum[1] / count];
        assert!(
            norm(sub(centre, grip)) < 0.75,
            "angle {angle}: gripper drawn at {centre:?}, node 0 at {grip:?}"
        );
        // Cross-sections away from both ends: along rows for a mostly
        // vertical cable, along columns otherwise.
        let vertical = angle.sin().abs() > angle.cos().abs();
        for k in 4..SEGMENTS - 2 {
            let p = world_to_pixel(e.nodes[k], 64);
            let (x, y) = (p[0] as usize, p[1] as usize);
            let covered = (0..64)
                .filter(|&j| {
                    let (cx, cy) = if vertical { (j, y) } else { (x, j) };
                    is_cable(&img[3 * (64 * cy + cx)..][..3])
                })
                .count();
            assert!(
                covered >= 2,
                "angle {angle}, node {k}: {covered} cable pixels across"
            );
        }
    }
}

#[test]
fn green_pixels_centre_on_the_cable() {
    for seed in 0..12 {
        let (mut e, _) = seeded(100 + seed);
        let img = image(&mut e);
        let grip = world_to_pixel(e.nodes[0], 64);
        let exclude = GRIPPER_DRAW_RADIUS * 32.0 + 1.5;
        // Green-ish pixels away from the gripper disk.
        let (mut sum, mut count) = ([0.0f32; 2], 0.0f32);
        for (i, px) in img.chunks_exact(3).enumerate() {
            let (r, g, b) = (i32::from(px[0]), i32::from(px[1]), i32::from(px[2]));
            let c = [(i % 64) as f32 + 0.5, (i / 64) as f32 + 0.5];
            if g > r + 40 && g > b + 40 && norm(sub(c, grip)) > exclude {
                sum = [sum[0] + c[0], sum[1] + c[1]];
                count += 1.0;
            }
        }
        assert!(count > 20.0, "only {count} green pixels");
        // Every node is drawn where the state says: a cable-coloured (or,
        // under the gripper disk, gripper-coloured) pixel lies within one
        // pixel of it. (A centroid against the node mean is biased where the
        // cable folds onto itself.)
        for (k, node) in e.nodes.iter().enumerate() {
            let p = world_to_pixel(*node, 64);
            let near = (-1i32..=1).any(|dy| {
                (-1i32..=1).any(|dx| {
                    let (x, y) = (p[0] as i32 + dx, p[1] as i32 + dy);
                    (0..64).contains(&x) && (0..64).contains(&y) && {
                        let px = &img[3 * (64 * y as usize + x as usize)..][..3];
                        let (r, g, b) = (i32::from(px[0]), i32::from(px[1]), i32::from(px[2]));
                        (g > r + 40 && g > b + 40) || is_gripper(px)
                    }
                })
            });
            assert!(near, "seed {seed}: no cable pixel near node {k} at {p:?}");
        }
        // Tighter: without the gripper, the pixels centre on the cable axis.
        let got = [sum[0] / count, sum[1] / count];
        let (mut axis, mut n) = ([0.0f32; 2], 0.0f32);
        for k in 0..SEGMENTS {
            for j in 0..50 {
                let t = (j as f32 + 0.5) / 50.0;
                let (a, b) = (e.nodes[k], e.nodes[k + 1]);
                let p = world_to_pixel([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])], 64);
                if norm(sub(p, grip)) > exclude {
                    axis = [axis[0] + p[0], axis[1] + p[1]];
                    n += 1.0;
                }
            }
        }
        let axis = [axis[0] / n, axis[1] / n];
        assert!(
            norm(sub(got, axis)) < 0.75,
            "seed {seed}: centroid {got:?}, axis centroid {axis:?}"
        );
    }
}

#[test]
fn scene_has_the_pole_and_no_cable() {
    let (mut e, _) = seeded(3);
    let mut scene = vec![0; RES * RES * 3];
    assert!(e.render_scene(&mut scene).is_ok());
    let px = |x: usize, y: usize| &scene[3 * (64 * y + x)..3 * (64 * y + x) + 3];
    assert_eq!(px(32, 32), OBSTACLE);
    assert_eq!(px(1, 1), WHITE);
    assert!(
        scene
            .chunks_exact(3)
            .all(|p| i32::from(p[1]) <= i32::from(p[0]) + 40)
    );
    assert!(matches!(
        e.render(&mut [0u8; 10]),
        Err(SimError::Buffer { .. })
    ));
}
