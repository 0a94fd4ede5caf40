//! `--manifold` (planar-robot): do ELAST's plans lie where real arm poses
//! encode? Every collision-free pose of a grid over the two joints (base
//! every 5 degrees, elbow every 0.1 rad) is rendered in the case's context
//! and encoded; a latent's distance to the nearest of them, in `r_neigh`,
//! is its distance from the arm's manifold. The grid's spacing is about half
//! a real step, so an encoded real state lies a few tenths of `r_neigh` off
//! (the `floor` column, from the episode's own latents). A plan node much
//! farther off is a chain of the ensemble's predictions no pose matches: a
//! plan the arm cannot follow, whatever the policy does.

use std::sync::OnceLock;

use elast_control::Encoder as _;
use elast_plan::LatentModel as _;
use elast_sim::testcases::TestCase;

use crate::encoded_case;

/// Set once from the command line (`--manifold`).
pub static ON: OnceLock<bool> = OnceLock::new();

pub fn on() -> bool {
    ON.get().copied().unwrap_or(false)
}

/// One decision as the probe needs it: the latent, the subgoal handed to
/// the policy, the plan and whether it was exact.
#[derive(Clone)]
pub struct Decision {
    /// The true joint angles when the decision was made.
    pub state: Vec<f32>,
    pub z: Vec<f32>,
    pub subgoal: Vec<f32>,
    pub plan: Vec<Vec<f32>>,
    pub exact: bool,
}

/// The encoded pose grid of one case's context.
pub struct Manifold {
    latents: Vec<Vec<f32>>,
    poses: Vec<[f32; 2]>,
    r_neigh: f32,
}

const BASE_STEPS: usize = 72;
const ELBOW_STEP: f32 = 0.1;
const ENCODE_BATCH: usize = 128;

impl Manifold {
    pub fn of_case(bytes: &[u8], case: &TestCase) -> Manifold {
        let (mut env, mut m, _, _) = encoded_case("planar-robot", bytes, case);
        let r_neigh = m.thresholds().r_neigh;
        let res = env.resolution();
        let mut poses = Vec::new();
        let limit = 2.6f32;
        let n_elbow = (2.0 * limit / ELBOW_STEP).round() as usize + 1;
        for i in 0..BASE_STEPS {
            let base = -std::f32::consts::PI + i as f32 * std::f32::consts::TAU / BASE_STEPS as f32;
            for j in 0..n_elbow {
                let elbow = (-limit + j as f32 * ELBOW_STEP).clamp(-limit, limit);
                if env.set_state(&[base, elbow]).is_ok() {
                    poses.push([base, elbow]);
                }
            }
        }
        let mut latents = Vec::with_capacity(poses.len());
        let mut images = vec![0u8; ENCODE_BATCH * res * res * 3];
        for chunk in poses.chunks(ENCODE_BATCH) {
            for (k, q) in chunk.iter().enumerate() {
                env.set_state(q).expect("a pose that was set before");
                env.render(&mut images[k * res * res * 3..(k + 1) * res * res * 3])
                    .expect("render");
            }
            let z = m
                .encode(&images[..chunk.len() * res * res * 3], chunk.len())
                .expect("encode");
            let d = z.len() / chunk.len();
            latents.extend(z.chunks(d).map(<[f32]>::to_vec));
        }
        Manifold {
            latents,
            poses,
            r_neigh,
        }
    }

    /// The distance from `z` to the nearest encoded pose, in `r_neigh`, and
    /// that pose.
    pub fn nearest(&self, z: &[f32]) -> (f32, [f32; 2]) {
        let (mut best, mut pose) = (f32::INFINITY, [f32::NAN; 2]);
        for (l, q) in self.latents.iter().zip(&self.poses) {
            let d = elast_plan::dist(l, z);
            if d < best {
                best = d;
                pose = *q;
            }
        }
        (best / self.r_neigh, pose)
    }
}

/// One episode's distances from the manifold, in `r_neigh`: the floor
/// (mean over decisions of the latent's own), the subgoal's (mean), the
/// farthest node of each exact plan (mean over decisions holding one) and
/// of the first exact plan.
#[derive(Debug, Clone, Copy, Default)]
pub struct OffManifold {
    pub floor: f32,
    pub subgoal: f32,
    pub exact_plan_max: f32,
    pub first_exact_max: f32,
    /// Mean joint-space distance, in full steps (0.12 rad), from the arm's
    /// pose to the pose nearest its subgoal: where the policy would have to
    /// go to approach it. Near 0, the subgoal sits off the manifold right
    /// above the pose the arm already has, and no move brings it closer.
    pub gap_steps: f32,
    /// Share of decisions with that gap under one step.
    pub gap_under_one: f32,
    /// Share of the decisions holding an exact plan whose path has an edge
    /// between nodes whose nearest poses lie more than 8 full steps apart
    /// in joint space: a jump across a fold (`--fold-probe`), which no
    /// move of the arm makes. NaN without exact plans.
    pub fold_cross: f32,
}

/// A full step of either joint (`0.12 * a` rad at |a| = 1).
const STEP_RAD: f32 = 0.12;

/// Poses farther apart than this many full steps are "far" (the fold
/// probe's twins, and a plan edge's jump across a fold).
const FOLD_STEPS: f32 = 8.0;

fn joint_steps(a: &[f32], b: [f32; 2]) -> f32 {
    let db = elast_sim::arm::wrap_angle(a[0] - b[0]);
    let de = a[1] - b[1];
    (db * db + de * de).sqrt() / STEP_RAD
}

pub fn measure(manifold: &Manifold, trace: &[Decision]) -> OffManifold {
    let n = trace.len().max(1) as f32;
    let floor = trace.iter().map(|d| manifold.nearest(&d.z).0).sum::<f32>() / n;
    let subgoal = trace
        .iter()
        .map(|d| manifold.nearest(&d.subgoal).0)
        .sum::<f32>()
        / n;
    let plan_max = |d: &Decision| {
        d.plan
            .iter()
            .map(|node| manifold.nearest(node).0)
            .fold(0.0f32, f32::max)
    };
    let exact: Vec<&Decision> = trace.iter().filter(|d| d.exact).collect();
    let exact_plan_max = if exact.is_empty() {
        f32::NAN
    } else {
        exact.iter().map(|d| plan_max(d)).sum::<f32>() / exact.len() as f32
    };
    let first_exact_max = exact.first().map_or(f32::NAN, |d| plan_max(d));
    let crosses = |d: &Decision| {
        let poses: Vec<[f32; 2]> = d.plan.iter().map(|node| manifold.nearest(node).1).collect();
        poses
            .windows(2)
            .any(|w| joint_steps(&w[0], w[1]) > FOLD_STEPS)
    };
    let fold_cross = if exact.is_empty() {
        f32::NAN
    } else {
        exact.iter().filter(|d| crosses(d)).count() as f32 / exact.len() as f32
    };
    let gaps: Vec<f32> = trace
        .iter()
        .map(|d| joint_steps(&d.state, manifold.nearest(&d.subgoal).1))
        .collect();
    let gap_steps = gaps.iter().sum::<f32>() / n;
    let gap_under_one = gaps.iter().filter(|&&g| g < 1.0).count() as f32 / n;
    OffManifold {
        gap_steps,
        gap_under_one,
        floor,
        subgoal,
        exact_plan_max,
        first_exact_max,
        fold_cross,
    }
}

/// One episode's row of the summary: case, success, kept share, distances.
pub type Row = (usize, bool, f32, OffManifold);

/// A named subset of the rows, for the summary lines.
type Group = (&'static str, fn(&Row) -> bool);

/// Per case, then means over the successes, the failures that held a kept
/// plan in most decisions (kept share >= 0.7: the stalls) and the other
/// failures.
pub fn print(rows: &[Row]) {
    println!(
        "case ok kept | off the manifold (r_neigh): floor subgoal exact-plan-max first-exact-max | gap to the subgoal's pose (steps): mean, share < 1 | exact plans across a fold"
    );
    for (id, ok, kept, o) in rows {
        println!(
            "{id:4} {} {kept:.2} | {:.2} {:.2} {:.2} {:.2} | {:.2} {:.2} | {:.2}",
            u8::from(*ok),
            o.floor,
            o.subgoal,
            o.exact_plan_max,
            o.first_exact_max,
            o.gap_steps,
            o.gap_under_one,
            o.fold_cross
        );
    }
    let groups: [Group; 3] = [
        ("successes", |r| r.1),
        ("stalled failures (kept >= 0.7)", |r| !r.1 && r.2 >= 0.7),
        ("other failures", |r| !r.1 && r.2 < 0.7),
    ];
    for (name, pick) in groups {
        let g: Vec<&Row> = rows.iter().filter(|r| pick(r)).collect();
        let mean = |f: fn(&OffManifold) -> f32| {
            let v: Vec<f32> = g
                .iter()
                .map(|r| f(&r.3))
                .filter(|x| x.is_finite())
                .collect();
            (v.iter().sum::<f32>() / v.len().max(1) as f32, v.len())
        };
        let (floor, _) = mean(|o| o.floor);
        let (sub, _) = mean(|o| o.subgoal);
        let (plan, n_plan) = mean(|o| o.exact_plan_max);
        let (first, _) = mean(|o| o.first_exact_max);
        let (gap, _) = mean(|o| o.gap_steps);
        let (under, _) = mean(|o| o.gap_under_one);
        let (cross, _) = mean(|o| o.fold_cross);
        let any_cross = g.iter().filter(|r| r.3.fold_cross > 0.0).count();
        println!(
            "{name}: {} episodes; floor {floor:.2} subgoal {sub:.2} exact-plan-max {plan:.2} ({n_plan} with an exact plan) first-exact-max {first:.2}; gap {gap:.2} steps, under one step {under:.2}; exact plans across a fold {cross:.2} (episodes with any: {any_cross})",
            g.len()
        );
    }
}

/// `... planar-robot MODEL SUITE N --mirror-probe`: does the encoder tell
/// the arm's two elbow branches apart? For random collision-free poses in
/// the first N cases' contexts, the pose with the same end effector and the
/// elbow bent the other way (base `2 theta - b`, elbow `-e`, `theta` the
/// end effector's polar angle) lies far away in joint space; if its latent
/// lies within a few `r_neigh`, the latent space has a shortcut between the
/// branches that no move of the arm takes.
pub fn mirror_probe(bytes: &[u8], suite: &elast_sim::testcases::TestSuite, n: usize) {
    use rand::{RngExt, SeedableRng};
    use rayon::prelude::*;
    const POSES: usize = 20;
    tch::set_num_threads(1);
    let rows: Vec<(f32, f32, f32)> = suite
        .cases
        .par_iter()
        .take(n)
        .flat_map_iter(|case| {
            let (mut env, mut m, _, _) = encoded_case("planar-robot", bytes, case);
            let r = m.thresholds().r_neigh;
            let res = env.resolution();
            let mut image = vec![0u8; res * res * 3];
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(case.id as u64);
            let mut out = Vec::new();
            let mut tries = 0;
            while out.len() < POSES && tries < 50 * POSES {
                tries += 1;
                let q = [
                    rng.random_range(-std::f32::consts::PI..std::f32::consts::PI),
                    rng.random_range(-2.6f32..2.6),
                ];
                let (_, tip) = elast_sim::arm::forward_kinematics(q);
                let theta = tip[1].atan2(tip[0]);
                let mirror = [elast_sim::arm::wrap_angle(2.0 * theta - q[0]), -q[1]];
                if env.set_state(&mirror).is_err() || env.set_state(&q).is_err() {
                    continue;
                }
                env.render(&mut image).expect("render");
                let z = m.encode(&image, 1).expect("encode");
                env.set_state(&mirror).expect("checked above");
                env.render(&mut image).expect("render");
                let zm = m.encode(&image, 1).expect("encode");
                out.push((
                    q[1].abs(),
                    joint_steps(&q, mirror),
                    elast_plan::dist(&z, &zm) / r,
                ));
            }
            out
        })
        .collect();
    println!("mirror pairs (same end effector, elbow the other way), latent distance in r_neigh:");
    for (lo, hi) in [
        (0.0f32, 0.5f32),
        (0.5, 1.0),
        (1.0, 1.5),
        (1.5, 2.0),
        (2.0, 2.6),
    ] {
        let g: Vec<&(f32, f32, f32)> = rows.iter().filter(|r| r.0 >= lo && r.0 < hi).collect();
        if g.is_empty() {
            continue;
        }
        let mut d: Vec<f32> = g.iter().map(|r| r.2).collect();
        d.sort_by(f32::total_cmp);
        let joint = g.iter().map(|r| r.1).sum::<f32>() / g.len() as f32;
        let within2 = d.iter().filter(|&&x| x < 2.0).count();
        println!(
            "  |elbow| {lo:.1}-{hi:.1}: {} pairs, {joint:.1} steps apart in joint space; latent median {:.2}, 10th percentile {:.2}, within 2 r_neigh {within2}",
            g.len(),
            d[d.len() / 2],
            d[d.len() / 10],
        );
    }
}

/// A pose's nearest far pose in the latent: the latent distance in
/// `r_neigh`, the joint-space distance in steps, the pose and the far pose.
type Fold = (f32, f32, [f32; 2], [f32; 2]);

/// How the learned density treats folds: of the poses with a far pose
/// within 1.5 `r_neigh`, how often it passes the jump to that pose, and
/// the move to a pose one real step away.
#[derive(Default)]
struct Gate {
    folds: usize,
    fold_pass: usize,
    step_pass: usize,
}

/// `... planar-robot MODEL SUITE N --fold-probe`: does the encoded pose
/// surface fold back onto itself? For every pose of the grid in the first
/// N cases' contexts, the nearest other pose in the latent among those more
/// than `FAR_STEPS` full steps away in joint space. Where that lies within
/// a step or two of `r_neigh`, one predicted step can jump between poses
/// the arm needs many steps to join.
pub fn fold_probe(bytes: &[u8], suite: &elast_sim::testcases::TestSuite, n: usize) {
    use rayon::prelude::*;
    const FAR_STEPS: f32 = FOLD_STEPS;
    tch::set_num_threads(1);
    let per_case: Vec<(Vec<Fold>, Gate)> = suite
        .cases
        .par_iter()
        .take(n)
        .map(|case| {
            let g = Manifold::of_case(bytes, case);
            let (_, mut m, _, _) = encoded_case("planar-robot", bytes, case);
            let tau_t = m.thresholds().tau_t;
            let mut psi = [0.0f32; 1];
            let mut pass = |a: usize, b: usize| -> bool {
                m.log_density(&g.latents[a], &g.latents[b], &mut psi)
                    .expect("density");
                psi[0] >= tau_t
            };
            let mut gate = Gate::default();
            let folds = (0..g.poses.len())
                .map(|i| {
                    let mut best = (f32::INFINITY, 0.0f32, 0usize);
                    // The nearest pose in the latent among those one full
                    // step away or less: a move the arm can make.
                    let mut step = (f32::INFINITY, usize::MAX);
                    for j in 0..g.poses.len() {
                        let steps = joint_steps(&g.poses[i], g.poses[j]);
                        let d = elast_plan::dist(&g.latents[i], &g.latents[j]) / g.r_neigh;
                        if steps <= FAR_STEPS {
                            if j != i && steps <= 1.0 && d < step.0 {
                                step = (d, j);
                            }
                            continue;
                        }
                        if d < best.0 {
                            best = (d, steps, j);
                        }
                    }
                    if best.0 < 1.5 && step.1 != usize::MAX {
                        gate.folds += 1;
                        gate.fold_pass += usize::from(pass(i, best.2));
                        gate.step_pass += usize::from(pass(i, step.1));
                    }
                    (best.0, best.1, g.poses[i], g.poses[best.2])
                })
                .collect();
            (folds, gate)
        })
        .collect();
    let gate = per_case.iter().fold(Gate::default(), |a, (_, g)| Gate {
        folds: a.folds + g.folds,
        fold_pass: a.fold_pass + g.fold_pass,
        step_pass: a.step_pass + g.step_pass,
    });
    let per_case: Vec<Vec<Fold>> = per_case.into_iter().map(|(f, _)| f).collect();
    println!(
        "density gate on the {} poses with a far pose within 1.5 r_neigh: passes the move to that far pose {:.3} of the time, the move to a pose one step away {:.3}",
        gate.folds,
        gate.fold_pass as f32 / gate.folds.max(1) as f32,
        gate.step_pass as f32 / gate.folds.max(1) as f32
    );
    let mut closest: Vec<&Fold> = per_case[0].iter().collect();
    closest.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Pixel evidence: how much the two frames differ, against a move of
    // one full elbow step from the first pose.
    let (mut env, _, _, _) = encoded_case("planar-robot", bytes, &suite.cases[0]);
    let res = env.resolution();
    let mut frame = |q: [f32; 2]| -> Option<Vec<u8>> {
        env.set_state(&q).ok()?;
        let mut image = vec![0u8; res * res * 3];
        env.render(&mut image).ok()?;
        Some(image)
    };
    let diff = |a: &[u8], b: &[u8]| -> f32 {
        a.iter()
            .zip(b)
            .map(|(x, y)| f32::from(x.abs_diff(*y)))
            .sum::<f32>()
            / 255.0
    };
    println!(
        "closest folds of the first case (latent r_neigh, joint steps, pose, far pose, pixel L1 of the pair / of one elbow step):"
    );
    for f in closest.iter().step_by(7).take(12) {
        let step = [
            f.2[0],
            (f.2[1] - STEP_RAD * f.2[1].signum()).clamp(-2.6, 2.6),
        ];
        let pixels = match (frame(f.2), frame(f.3), frame(step)) {
            (Some(a), Some(b), Some(c)) => format!("{:.0} / {:.0}", diff(&a, &b), diff(&a, &c)),
            _ => "-".into(),
        };
        println!(
            "  {:.2} {:.1} [{:+.2} {:+.2}] [{:+.2} {:+.2}] {pixels}",
            f.0, f.1, f.2[0], f.2[1], f.3[0], f.3[1]
        );
    }
    let mut d: Vec<f32> = per_case.iter().flatten().map(|r| r.0).collect();
    d.sort_by(f32::total_cmp);
    let share = |x: f32| d.iter().filter(|&&v| v < x).count() as f32 / d.len().max(1) as f32;
    println!(
        "fold probe: {} poses in {} contexts; nearest pose more than {FAR_STEPS} steps away in joint space lies, in the latent: median {:.2} r_neigh, 10th percentile {:.2}, 1st {:.2}; share within 1 r_neigh {:.3}, within 1.5 {:.3}, within 2 {:.3}",
        d.len(),
        per_case.len(),
        d[d.len() / 2],
        d[d.len() / 10],
        d[d.len() / 100],
        share(1.0),
        share(1.5),
        share(2.0)
    );
    for (k, rows) in per_case.iter().enumerate() {
        let close: Vec<_> = rows.iter().filter(|r| r.0 < 1.5).collect();
        let apart = if close.is_empty() {
            String::new()
        } else {
            let steps = close.iter().map(|r| r.1).sum::<f32>() / close.len() as f32;
            format!(" (those {steps:.1} steps apart on average)")
        };
        println!(
            "  case {:3}: {} of {} poses within 1.5 r_neigh of a far pose{apart}",
            suite.cases[k].id,
            close.len(),
            rows.len()
        );
    }
}
