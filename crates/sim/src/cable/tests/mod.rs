//! Unit tests of the cable env: physics invariants and symmetry,
//! determinism, state round trips and the test-case sampler; the rendering
//! tests are in `render`.

use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::env::*;
use super::physics::*;
use super::testcase::{WITNESS_BUDGET, on_side};
use super::*;
use crate::render::{AGENT, GRIPPER, OBSTACLE, WHITE, world_to_pixel};
use crate::{DEFAULT_RESOLUTION as RES, Env, SimError, StepInfo};

mod render;

fn env() -> CableEnv {
    match CableEnv::new(RES) {
        Ok(e) => e,
        Err(e) => panic!("{e}"),
    }
}

fn seeded(seed: u64) -> (CableEnv, ChaCha8Rng) {
    let mut e = env();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    e.reset(&mut rng);
    (e, rng)
}

fn image(e: &mut CableEnv) -> Vec<u8> {
    let mut out = vec![0; RES * RES * 3];
    if let Err(err) = e.render(&mut out) {
        panic!("{err}");
    }
    out
}

/// Largest joint error and smallest distance from the pole centre to a
/// segment axis.
fn joint_and_pole(n: &Nodes) -> (f32, f32) {
    (0..SEGMENTS).fold((0.0f32, f32::INFINITY), |(j, p), k| {
        let err = (norm(sub(n[k + 1], n[k])) - SEGMENT_LENGTH).abs();
        (j.max(err), p.min(segment_origin_distance(n[k], n[k + 1])))
    })
}

/// Checks every step of a run must pass; returns a description of the
/// first violation.
fn check_invariants(e: &CableEnv) -> Result<(), String> {
    let (joint, pole) = joint_and_pole(&e.nodes);
    if joint >= 0.02 {
        return Err(format!("joint error {joint}"));
    }
    // The capsule surface may dip into the pole by the contact tolerance,
    // far less than the cable radius; the axis must stay outside it.
    if pole < POLE_RADIUS {
        return Err(format!("segment axis {pole} from the pole centre"));
    }
    if norm(e.nodes[0]) < GRIPPER_POLE_CLEARANCE - 1e-5 {
        return Err(format!(
            "gripper {:?} inside the pole clearance",
            e.nodes[0]
        ));
    }
    nodes_from_slice(&e.state())
        .map(|_| ())
        .map_err(|err| err.to_string())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]

    /// Random action sequences, clipped ones included, never tear the
    /// cable, push it into the pole or out of the workspace. Half of the
    /// moves aim the gripper at the pole centre (plus noise), so that the
    /// cable is dragged round and pressed onto the pole, not only moved
    /// about in free space.
    #[test]
    fn cable_stays_joined_and_outside_the_pole(
        seed in any::<u64>(),
        actions in prop::collection::vec((any::<bool>(), -1.5f32..1.5, -1.5f32..1.5), 30),
    ) {
        let (mut e, _) = seeded(seed);
        prop_assert!(check_invariants(&e).is_ok(), "after reset: {:?}", check_invariants(&e));
        for (t, (at_pole, x, y)) in actions.into_iter().enumerate() {
            let a = if at_pole {
                let g = e.nodes[0];
                let to = action_toward(g, [0.0, 0.0]);
                [to[0] + 0.5 * x, to[1] + 0.5 * y]
            } else {
                [x, y]
            };
            let info = e.step(&a);
            prop_assert!(info.is_ok());
            let res = check_invariants(&e);
            prop_assert!(res.is_ok(), "step {}: {:?}", t, res);
        }
    }
}

#[test]
fn pressing_into_the_pole_and_walls_is_held_back() {
    // A vertical cable left of the pole; push the gripper at the pole centre.
    let Some(nodes) = straight_cable([-0.3, 0.4], -std::f32::consts::FRAC_PI_2) else {
        panic!("test cable invalid")
    };
    let mut e = env();
    e.nodes = nodes;
    let mut blocked = false;
    for _ in 0..15 {
        blocked |= e.step(&[0.75, -1.0]).map(|i| i.blocked).unwrap_or(false);
        assert_eq!(check_invariants(&e), Ok(()));
    }
    assert!(blocked, "the pole must stop the gripper");
    // Now the far corner: the gripper stops at the wall, the cable inside.
    let mut blocked = false;
    for _ in 0..30 {
        blocked |= e.step(&[1.0, 1.0]).map(|i| i.blocked).unwrap_or(false);
        assert_eq!(check_invariants(&e), Ok(()));
    }
    assert!(blocked);
    assert_eq!(e.nodes[0], [GRIPPER_BOUND, GRIPPER_BOUND]);
}

#[test]
fn same_seed_and_actions_give_identical_states_and_images() {
    let run = || {
        let (mut e, mut rng) = seeded(42);
        let mut a = random_action(&mut rng);
        let mut states = Vec::new();
        let mut images = Vec::new();
        for _ in 0..10 {
            assert!(e.step(&a).is_ok());
            a = walk_action(&mut rng, a);
            states.push(e.state());
            images.push(image(&mut e));
        }
        (states, images)
    };
    let (s1, i1) = run();
    let (s2, i2) = run();
    assert_eq!(s1, s2);
    assert!(i1 == i2, "images differ");
    let (other, _) = seeded(43);
    assert_ne!(other.state(), s1[0]);
}

/// The state is the whole state: restoring it and continuing is
/// bit-identical to not restoring (no tolerance).
#[test]
fn set_state_round_trips_exactly() {
    let (mut a, mut rng) = seeded(5);
    let snapshot = a.state();
    let mut b = env();
    assert!(b.set_state(&snapshot).is_ok());
    assert_eq!(b.state(), snapshot);
    let mut act = random_action(&mut rng);
    for _ in 0..12 {
        assert!(a.step(&act).is_ok());
        assert!(b.step(&act).is_ok());
        assert_eq!(a.state(), b.state());
        // Restoring mid-run must not change anything either.
        assert!(b.set_state(&a.state()).is_ok());
        act = walk_action(&mut rng, act);
    }
    assert!(image(&mut a) == image(&mut b));
}

#[test]
fn invalid_actions_error_and_leave_the_state_unchanged() {
    let (mut e, _) = seeded(1);
    let before = e.state();
    for bad in [
        [f32::NAN, 0.0],
        [0.0, f32::INFINITY],
        [f32::NEG_INFINITY, 1.0],
    ] {
        assert!(matches!(e.step(&bad), Err(SimError::InvalidAction(_))));
        assert_eq!(e.state(), before);
    }
    assert!(matches!(e.step(&[0.1]), Err(SimError::InvalidAction(_))));
    assert!(matches!(
        e.step(&[0.1, 0.2, 0.3]),
        Err(SimError::InvalidAction(_))
    ));
    assert_eq!(e.state(), before);
}

#[test]
fn invalid_states_are_refused_with_clear_messages() {
    let (mut e, _) = seeded(2);
    let good = e.state();
    let message = |e: &mut CableEnv, s: &[f32]| match e.set_state(s) {
        Err(SimError::InvalidState(m)) => m,
        other => panic!("expected InvalidState, got {other:?}"),
    };
    let m = message(&mut e, &good[..33]);
    assert!(m.contains("34") && m.contains("33"), "{m}");

    let mut s = good.clone();
    s[7] = f32::NAN;
    assert!(message(&mut e, &s).contains("node 3"));

    let mut s = good.clone();
    s[0] = 1.5;
    assert!(message(&mut e, &s).contains("outside the workspace"));

    // Node 16 pulled away: segment 15 is stretched.
    let mut s = good.clone();
    s[32] += 0.03;
    let m = message(&mut e, &s);
    assert!(m.contains("nodes 15 and 16"), "{m}");

    // A straight cable through the pole centre.
    let through: Vec<f32> = (0..NODES)
        .flat_map(|k| [-0.5 + k as f32 * SEGMENT_LENGTH, 0.0])
        .collect();
    assert!(message(&mut e, &through).contains("pole"));

    // Nothing changed by the refusals.
    assert_eq!(e.state(), good);
}

#[test]
fn gripper_moves_by_the_scaled_action_when_unobstructed() {
    let Some(nodes) = straight_cable([-0.45, 0.55], 0.0) else {
        panic!("test cable invalid")
    };
    let mut e = env();
    e.nodes = nodes;
    for a in [[0.5f32, -0.25], [1.0, 1.0], [-0.3, 0.0]] {
        let before = e.nodes[0];
        let info = e.step(&a).unwrap_or_default();
        assert_eq!(
            info,
            StepInfo {
                clipped: false,
                blocked: false
            }
        );
        for i in 0..2 {
            assert!((e.nodes[0][i] - before[i] - STEP_SCALE * a[i]).abs() < 1e-6);
        }
    }
    let before = e.nodes[0];
    let info = e.step(&[3.0, -0.5]).unwrap_or_default();
    assert!(info.clipped && !info.blocked);
    assert!((e.nodes[0][0] - before[0] - STEP_SCALE).abs() < 1e-6);
    // The rest of the cable follows the pull: the free end moved too.
    assert!(norm(sub(e.nodes[SEGMENTS], nodes[SEGMENTS])) > 0.01);
}

#[test]
fn test_cases_cross_the_pole_and_their_witnesses_replay() {
    let mut e = env();
    let mut rng = ChaCha8Rng::seed_from_u64(0x7E57);
    let mut found = 0;
    let mut sides = Vec::new();
    for _ in 0..15 {
        let Some(tc) = sample_test_case(&mut e, &mut rng, false) else {
            continue;
        };
        found += 1;
        let s = if tc.start[0] < 0.0 { 1.0 } else { -1.0 };
        sides.push(s);
        assert!(
            tc.start.chunks(2).all(|p| s * p[0] < -POLE_RADIUS),
            "start {:?}",
            tc.start
        );
        let goal = nodes_from_slice(&tc.goal).unwrap_or_else(|e| panic!("{e}"));
        assert!(on_side(&goal, s), "goal {:?}", tc.goal);
        assert!(!on_side(&goal, -s), "goal {:?}", tc.goal);
        assert!(tc.context.is_empty());
        assert!(
            tc.witness.len() <= WITNESS_BUDGET && 2 * WITNESS_BUDGET <= e.max_steps(),
            "witness of {}",
            tc.witness.len()
        );
        // Replay through the public interface on a fresh env.
        let mut replay = env();
        assert!(replay.set_state(&tc.start).is_ok());
        assert!(!replay.is_success(&tc.start, &tc.goal));
        for a in &tc.witness {
            assert!(replay.step(a).is_ok());
        }
        assert!(replay.is_success(&replay.state(), &tc.goal));
        assert_eq!(replay.state(), tc.goal);
        if found == 6 {
            break;
        }
    }
    assert_eq!(found, 6, "too many rejected test cases");
    assert!(
        sides.contains(&1.0) && sides.contains(&-1.0),
        "one side only: {sides:?}"
    );
}

/// Pinning the gripper into corners and against the pole strains the
/// chain hardest; every state it passes through must still be accepted
/// by `set_state` (search and planning restore states all the time).
#[test]
fn states_driven_into_corners_and_the_pole_restore() {
    let pushes = [
        [1.0, 1.0],
        [-1.0, 1.0],
        [1.0, -1.0],
        [-1.0, -1.0],
        [0.0, 0.0],
    ];
    for (seed, target) in pushes.iter().enumerate() {
        let (mut e, _) = seeded(300 + seed as u64);
        for t in 0..60 {
            let g = e.nodes[0];
            // Into the corner, or (last case) straight at the pole centre.
            let a = [(target[0] - g[0]).signum(), (target[1] - g[1]).signum()];
            let a = if t % 7 == 6 { [-a[1], a[0]] } else { a };
            assert!(e.step(&a).is_ok());
            let s = e.state();
            if let Err(err) = e.set_state(&s) {
                panic!("seed {seed} step {t}: own state refused: {err}");
            }
            for k in 0..SEGMENTS {
                let l = norm(sub(e.nodes[k + 1], e.nodes[k]));
                assert!((l - SEGMENT_LENGTH).abs() < 1e-4, "segment {k} length {l}");
            }
        }
    }
}

#[test]
fn distance_success_reachability_and_agent_position() {
    let (mut e, mut rng) = seeded(9);
    let s = e.state();
    assert_eq!(e.distance(&s, &s), 0.0);
    assert!(e.is_success(&s, &s));
    let shifted: Vec<f32> = s.iter().map(|v| v + 0.1).collect();
    assert!((e.distance(&s, &shifted) - 0.1 * 2f32.sqrt()).abs() < 1e-5);
    assert!(e.is_success(&s, &shifted));
    let far: Vec<f32> = s.iter().map(|v| v + 0.11).collect();
    assert!(!e.is_success(&s, &far));
    assert_eq!(e.distance(&s, &s[..4]), f32::INFINITY);
    assert!(!e.is_success(&s, &[]));
    assert_eq!(e.agent_position(&s), [s[0], s[1]]);

    // A state one step away is reachable, and reachable leaves the env alone.
    let a = random_action(&mut rng);
    assert!(e.step(&a).is_ok());
    let next = e.state();
    let mut probe = env();
    assert!(probe.set_state(&s).is_ok());
    assert!(probe.reachable(&s, &next, 1e-3));
    assert_eq!(probe.state(), s);
    // Five steps of the same action are not.
    for _ in 0..4 {
        assert!(e.step(&a).is_ok());
    }
    let mut moved = e.state();
    if e.distance(&s, &moved) < 0.05 {
        moved = far.clone();
    }
    assert!(!probe.reachable(&s, &moved, 1e-3));
    assert!(!probe.reachable(&s[..3], &next, 1.0));
}

#[test]
fn distance_around_the_pole_goes_round_it() {
    let r = 0.5;
    // Opposite sides: two tangents of sqrt(1 - r^2) and an arc of pi/3.
    let round = distance_around_disk([-1.0, 0.0], [1.0, 0.0], r);
    let want = 2.0 * (1.0f32 - r * r).sqrt() + r * std::f32::consts::FRAC_PI_3;
    assert!((round - want).abs() < 1e-5, "{round} vs {want}");
    // A segment that misses the disk is straight.
    assert!((distance_around_disk([-1.0, 0.8], [1.0, 0.8], r) - 2.0).abs() < 1e-6);
    // For cables: zero to itself, the straight distance where the pole is
    // not between, more where it is.
    let (mut e, _) = seeded(3);
    let s = e.state();
    assert_eq!(e.search_distance(&s, &s), 0.0);
    let left = straight_cable([-0.3, -0.5], std::f32::consts::FRAC_PI_2)
        .unwrap_or_else(|| panic!("left cable"));
    let right = straight_cable([0.3, -0.5], std::f32::consts::FRAC_PI_2)
        .unwrap_or_else(|| panic!("right cable"));
    e.nodes = left;
    let a = e.state();
    e.nodes = right;
    let b = e.state();
    assert!(e.search_distance(&a, &b) > e.distance(&a, &b) + 0.02);
    let shifted: Vec<f32> = a
        .iter()
        .enumerate()
        .map(|(i, v)| if i % 2 == 0 { v - 0.1 } else { *v })
        .collect();
    assert!((e.search_distance(&a, &shifted) - e.distance(&a, &shifted)).abs() < 1e-5);
}

#[test]
fn a_node_goes_round_the_pole_on_the_target_cables_side() {
    let r = 0.5;
    // Above the disk: straight when the side is "over", round the bottom
    // rim point when it must go under.
    let (p, q) = ([-1.0, 0.8], [1.0, 0.8]);
    assert!((distance_around_disk_on_side(p, q, r, 1.0) - 2.0).abs() < 1e-6);
    let under = distance_around_disk_on_side(p, q, r, -1.0);
    let via = 2.0 * distance_around_disk(p, [0.0, -r], r);
    assert!((under - via).abs() < 1e-5 && under > 2.5, "{under}");
    // A node that stays on its side of the pole is not constrained.
    let (p, q) = ([-1.0, 0.8], [-0.6, -0.9]);
    assert_eq!(
        distance_around_disk_on_side(p, q, r, 1.0),
        distance_around_disk(p, q, r)
    );
    // The side of a cable: where it crosses the pole's vertical line
    // nearest the pole; none when it does not cross.
    let cable = |y: f32| -> Vec<f32> {
        (0..NODES)
            .flat_map(|i| [-0.8 + 1.6 * i as f32 / (NODES - 1) as f32, y])
            .collect()
    };
    assert_eq!(side_of_pole(&cable(-0.3)), Some(-1.0));
    assert_eq!(side_of_pole(&cable(0.3)), Some(1.0));
    let upright: Vec<f32> = (0..NODES)
        .flat_map(|i| [0.5, -0.8 + 0.1 * i as f32])
        .collect();
    assert_eq!(side_of_pole(&upright), None);
}

proptest! {
    /// A side constraint never makes the way round shorter.
    #[test]
    fn going_round_on_a_side_is_never_shorter(
        p in prop::array::uniform2(-1.0f32..1.0),
        q in prop::array::uniform2(-1.0f32..1.0),
        above in any::<bool>(),
    ) {
        let r = POLE_RADIUS + CABLE_RADIUS;
        prop_assume!(norm(p) >= r && norm(q) >= r);
        let side = if above { 1.0 } else { -1.0 };
        prop_assert!(distance_around_disk_on_side(p, q, r, side) >= distance_around_disk(p, q, r) - 1e-5);
    }

    /// Going round never beats the straight line, and it is symmetric
    /// (for points outside the disk, where cable nodes are).
    #[test]
    fn distance_around_the_pole_is_at_least_straight(
        p in prop::array::uniform2(-1.0f32..1.0),
        q in prop::array::uniform2(-1.0f32..1.0),
    ) {
        let r = POLE_RADIUS + CABLE_RADIUS;
        prop_assume!(norm(p) >= r && norm(q) >= r);
        let d = distance_around_disk(p, q, r);
        prop_assert!(d >= norm(sub(q, p)) - 1e-5);
        prop_assert!((d - distance_around_disk(q, p, r)).abs() < 1e-4);
    }
}

#[test]
fn resets_are_valid_and_varied() {
    let mut e = env();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut states = Vec::new();
    for _ in 0..5 {
        e.reset(&mut rng);
        assert_eq!(check_invariants(&e), Ok(()));
        states.push(e.state());
    }
    for i in 1..states.len() {
        assert!(e.distance(&states[0], &states[i]) > 0.05);
    }
}

/// Sweep of witness routes for short test cases (run by hand): the first
/// step at which every node is right of the pole, per route.
#[test]
#[ignore]
fn short_route_sweep() {
    let mut e = env();
    for xr in [[-0.95f32, -0.3f32], [-0.7, -0.25], [-0.5, -0.25]] {
        let starts: Vec<Nodes> = (0..24u64)
            .filter_map(|seed| {
                let mut r = ChaCha8Rng::seed_from_u64(500 + seed);
                for _ in 0..50 {
                    e.nodes = CableEnv::random_straight(&mut r, xr);
                    e.settle();
                    if e.nodes.iter().all(|p| p[0] < -POLE_RADIUS) {
                        return Some(e.nodes);
                    }
                }
                None
            })
            .collect();
        let routes: Vec<Vec<[f32; 2]>> = vec![
            vec![[-0.1, 0.4], [0.7, 0.35]],
            vec![[0.0, 0.35], [0.7, 0.0]],
            vec![[-0.1, 0.4], [0.7, 0.1], [0.7, -0.5]],
            vec![[-0.1, 0.45], [0.45, 0.2], [0.5, -0.9]],
            vec![[0.0, 0.45], [0.6, 0.0], [0.6, -0.9]],
            vec![[-0.2, 0.5], [0.9, -0.75]],
            vec![[-0.1, 0.4], [0.5, 0.35], [0.35, -0.9]],
            vec![[0.05, 0.35], [0.4, -0.9]],
        ];
        for route in &routes {
            let (mut lens, mut cen) = (Vec::new(), Vec::new());
            for (i, st) in starts.iter().enumerate() {
                let v = if i % 2 == 0 { 1.0 } else { -1.0 };
                e.nodes = *st;
                let (mut t, mut hit, mut hit_c) = (0, None, None);
                for w in route {
                    let w = [w[0], v * w[1]];
                    while t < 60 && norm(sub(w, e.nodes[0])) > 1e-4 {
                        e.step_clipped(action_toward(e.nodes[0], w));
                        t += 1;
                        if hit.is_none() && e.nodes.iter().all(|p| p[0] > POLE_RADIUS) {
                            hit = Some(t);
                        }
                        let cx = e.nodes.iter().map(|p| p[0]).sum::<f32>() / NODES as f32;
                        if hit_c.is_none() && cx > POLE_RADIUS && e.nodes[0][0] > POLE_RADIUS {
                            hit_c = Some(t);
                        }
                    }
                }
                lens.push(hit.unwrap_or(99));
                cen.push(hit_c.unwrap_or(99));
            }
            lens.sort();
            cen.sort();
            let mean = |v: &[usize]| v.iter().sum::<usize>() as f32 / v.len() as f32;
            println!(
                "x {xr:?} route {route:?}\n  strict mean {:.1} {lens:?}\n  centroid mean {:.1} {cen:?}",
                mean(&lens),
                mean(&cen)
            );
        }
    }
}

/// The cable's dynamics have no preferred side: mirroring a state and the
/// actions in x (or in y) mirrors the run. A learned model that solves one
/// side's test cases and not the other's has learned the asymmetry itself.
#[test]
fn mirrored_runs_stay_mirrored() {
    let mirror = |n: &Nodes, m: [f32; 2]| -> Nodes {
        let mut out = *n;
        for p in out.iter_mut() {
            *p = [m[0] * p[0], m[1] * p[1]];
        }
        out
    };
    let mut worst = 0.0f32;
    for (seed, m) in [(3u64, [-1.0f32, 1.0]), (4, [1.0, -1.0]), (5, [-1.0, -1.0])] {
        let (mut a, mut rng) = seeded(seed);
        let mut b = env();
        b.nodes = mirror(&a.nodes, m);
        let mut act = random_action(&mut rng);
        for _ in 0..40 {
            a.step_clipped(act);
            b.step_clipped([m[0] * act[0], m[1] * act[1]]);
            let want = mirror(&a.nodes, m);
            let d = want
                .iter()
                .zip(&b.nodes)
                .map(|(p, q)| norm(sub(*p, *q)))
                .fold(0.0f32, f32::max);
            worst = worst.max(d);
            act = walk_action(&mut rng, act);
        }
    }
    // A node is a segment length (0.0625) long; a thousandth of it is
    // round-off, a visible asymmetry is far more.
    assert!(worst < 1e-3, "mirrored runs drift apart by {worst}");
}

#[test]
fn strict_cases_defeat_the_straight_walk_and_their_witnesses_replay() {
    let mut e = env();
    let mut rng = ChaCha8Rng::seed_from_u64(0x57);
    let mut found = 0;
    // About one draw in thirteen is strict (the walk meets most goals).
    for _ in 0..120 {
        let Some(tc) = sample_test_case(&mut e, &mut rng, true) else {
            continue;
        };
        found += 1;
        let mut walk = env();
        let budget = walk.max_steps();
        assert!(walk.set_state(&tc.start).is_ok());
        assert!(
            !straight_walk_meets(&mut walk, &tc.goal, budget),
            "a straight walk solves {:?}",
            tc.goal
        );
        let mut replay = env();
        assert!(replay.set_state(&tc.start).is_ok());
        for a in &tc.witness {
            assert!(replay.step(a).is_ok());
        }
        assert!(replay.is_success(&replay.state(), &tc.goal));
        // The walk's end is a wrap confuser: the gripper at the goal's, the
        // goal not met.
        let confuser = wrap_confuser(&mut walk, &tc.start, &tc.goal);
        let Ok(Some(confuser)) = confuser else {
            panic!("no confuser for a strict case: {confuser:?}");
        };
        let gap = (confuser[0] - tc.goal[0]).hypot(confuser[1] - tc.goal[1]);
        assert!(gap <= CONFUSER_GRIPPER_DISTANCE, "gripper {gap} off");
        assert!(!walk.is_success(&confuser, &tc.goal));
        if found == 3 {
            break;
        }
    }
    assert_eq!(found, 3, "too many rejected strict cases");
}

#[test]
fn a_straight_walk_meets_a_goal_it_can_slide_to() {
    // A goal straight to the right of a start in open space, off the pole:
    // the walk drags the cable there.
    let mut e = env();
    let start: Vec<f32> = (0..NODES)
        .flat_map(|i| [0.4 - SEGMENT_LENGTH * i as f32, 0.7])
        .collect();
    assert!(e.set_state(&start).is_ok());
    let mut mover = env();
    assert!(mover.set_state(&start).is_ok());
    for _ in 0..5 {
        assert!(mover.step(&[1.0, 0.0]).is_ok());
    }
    let goal = mover.state();
    assert!(straight_walk_meets(&mut e, &goal, 50));
    // A goal the walk meets has no wrap confuser.
    assert_eq!(wrap_confuser(&mut e, &start, &goal).ok(), Some(None));
    // Nor can it meet a goal beyond its budget of steps.
    assert!(e.set_state(&start).is_ok());
    assert!(!straight_walk_meets(&mut e, &goal, 2));
}
