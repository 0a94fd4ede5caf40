//! The probes of `episode_anatomy` that measure the learned model on its
//! own rather than running episodes: the elbow's joint limit, blocked
//! steps, one deep query's reach and chained-prediction drift (usage in
//! `main.rs`).

use rayon::prelude::*;

use elast_runner::evaluate::episode_seed;
use elast_runner::method::elast;
use elast_sim::testcases::TestSuite;
use elast_sim::{DEFAULT_RESOLUTION, Env as _, make_env};

use crate::encoded_case;
/// The elbow's joint limit in the learned latent space: for `n` random
/// contexts and base angles, the latent distance between the arm folded to
/// -2.55 and to +2.55 (a pair the arm can only join by unfolding through 0,
/// about 43 steps), in units of `r_neigh`, and the density's verdict on that
/// pair against `tau_t`; beside them one real 0.12 rad elbow step.
pub fn limit_probe(model_bytes: &[u8], n: usize) {
    use elast_plan::LatentModel;
    use rand::SeedableRng;
    let mut m = elast_learn::LearnedModel::from_bytes(model_bytes).expect("model");
    let th = m.thresholds();
    let mut env = make_env("planar-robot", None, DEFAULT_RESOLUTION).expect("env");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let res = env.resolution();
    let mut scene = vec![0u8; res * res * 3];
    let mut img = vec![0u8; res * res * 3];
    let (mut far_pass, mut step_pass, mut tried) = (0, 0, 0);
    let (mut far_d, mut step_d) = (0.0f32, 0.0f32);
    while tried < n {
        env.sample_context(&mut rng);
        env.reset(&mut rng);
        let q1: f32 = env.state()[0];
        let states = [[q1, -2.55], [q1, 2.55], [q1, -2.43]];
        let mut zs = Vec::new();
        for s in &states {
            if env.set_state(s).is_err() || !env.reachable(s, s, 1e-3) {
                break;
            }
            env.render(&mut img).expect("render");
            zs.push(img.clone());
        }
        if zs.len() < 3 {
            continue;
        }
        tried += 1;
        env.render_scene(&mut scene).expect("scene");
        m.set_scene(&scene).expect("scene");
        let z: Vec<Vec<f32>> = zs.iter().map(|i| m.encode(i).expect("encode")).collect();
        let mut psi = [0.0f32; 1];
        m.log_density(&z[0], &z[1], &mut psi).expect("density");
        far_pass += usize::from(psi[0] >= th.tau_t);
        far_d += elast_plan::dist(&z[0], &z[1]) / th.r_neigh;
        m.log_density(&z[0], &z[2], &mut psi).expect("density");
        step_pass += usize::from(psi[0] >= th.tau_t);
        step_d += elast_plan::dist(&z[0], &z[2]) / th.r_neigh;
    }
    let k = n as f32;
    println!(
        "limit probe over {n} contexts: folded -2.55 vs +2.55: {:.2} r_neigh apart, density passes {far_pass}/{n}; one real step (-2.55 -> -2.43): {:.2} r_neigh, passes {step_pass}/{n}",
        far_d / k,
        step_d / k
    );
}

/// Does the learned model know what blocks a move? On random contexts,
/// walks of saturated random actions; for steps the simulator blocks (a
/// wall, the obstacle, the joint limit cut the motion) and for free steps:
/// the true latent step, the ensemble's predicted step and its error (in
/// `r_neigh`), and the share of predictions the planner would admit
/// (density >= `tau_t` and uncertainty <= `tau_e`). A model that predicts a
/// full step where the world blocks it lets the tree through the obstacle.
pub fn blocked_probe(
    env_name: &str,
    model_bytes: &[u8],
    n: usize,
    train_contexts: Option<Vec<Vec<f32>>>,
) {
    use elast_plan::LatentModel;
    use rand::{RngExt, SeedableRng};
    let mut m = elast_learn::LearnedModel::from_bytes(model_bytes).expect("model");
    let th = m.thresholds();
    let mut env = make_env(env_name, None, DEFAULT_RESOLUTION).expect("env");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let res = env.resolution();
    let (mut scene, mut img) = (vec![0u8; res * res * 3], vec![0u8; res * res * 3]);
    // [count, true step, predicted step, error, admitted] for blocked, free.
    let mut acc = [[0.0f64; 5]; 2];
    let dim = env.action_dim();
    let mut episode = 0;
    while acc[0][0] < n as f64 {
        match &train_contexts {
            Some(c) if !c.is_empty() => {
                env.set_context(&c[episode % c.len()]).expect("context");
            }
            _ => env.sample_context(&mut rng),
        }
        episode += 1;
        env.reset(&mut rng);
        env.render_scene(&mut scene).expect("scene");
        m.set_scene(&scene).expect("scene");
        for _ in 0..40 {
            let a: Vec<f32> = (0..dim)
                .map(|_| if rng.random::<bool>() { 1.0 } else { -1.0 })
                .collect();
            env.render(&mut img).expect("render");
            let z = m.encode(&img).expect("encode");
            let info = env.step(&a).expect("step");
            env.render(&mut img).expect("render");
            let z_next = m.encode(&img).expect("encode");
            let k = usize::from(!info.blocked);
            if k == 1 && acc[1][0] >= acc[0][0].max(1.0) {
                continue;
            }
            let (mut pred, mut unc, mut psi) = (vec![0.0; z.len()], [0.0f32], [0.0f32]);
            m.expand(&z, &a, &mut pred, &mut unc).expect("expand");
            m.log_density(&z, &pred, &mut psi).expect("density");
            let r = f64::from(th.r_neigh);
            let row = &mut acc[k];
            row[0] += 1.0;
            row[1] += f64::from(elast_plan::dist(&z, &z_next)) / r;
            row[2] += f64::from(elast_plan::dist(&z, &pred)) / r;
            row[3] += f64::from(elast_plan::dist(&z_next, &pred)) / r;
            row[4] += f64::from(u8::from(psi[0] >= th.tau_t && unc[0] <= th.tau_e));
        }
    }
    for (name, row) in ["blocked", "free"].iter().zip(acc) {
        let c = row[0].max(1.0);
        println!(
            "{name:8} steps {:5}: true step {:.2} r_neigh, predicted {:.2}, error {:.2}, admitted {:.2}",
            row[0],
            row[1] / c,
            row[2] / c,
            row[3] / c,
            row[4] / c
        );
    }
}

/// One query of `depth` x `n_iter` iterations from `z0` to `zg` that stops
/// at the goal region, with density and uncertainty thresholds `tau` (each
/// `None`: the model's), seeded by the case as its episodes are.
pub fn one_query<M: elast_plan::LatentModel + ?Sized>(
    model: &mut M,
    base: &elast_plan::PlannerConfig,
    (tau_t, tau_e): (Option<f32>, Option<f32>),
    case_id: usize,
    (z0, zg): (&[f32], &[f32]),
    depth: usize,
) -> elast_plan::PlanResult {
    let cfg = elast_plan::PlannerConfig {
        tau_t,
        tau_e,
        stop_at_goal: true,
        seed: episode_seed(0, case_id),
        ..base.clone()
    };
    let mut p = elast_plan::Planner::new(cfg).expect("planner");
    let mut model = crate::saturate::Saturating {
        inner: crate::saturate::ByRef(model),
        on: crate::saturate::on(),
    };
    p.solve(
        &mut model,
        z0,
        zg,
        elast_plan::Termination::iterations(depth * base.n_iter),
    )
    .expect("solve")
}

/// One query per case from the encoded start to the encoded goal, `depth` x
/// `n_iter` iterations stopping at the goal, under four threshold settings:
/// the model's, without the uncertainty test, without the density test, and
/// without both. Prints how many reach the goal region, and the mean closest
/// approach (in `r_neigh`) and rejection shares.
pub fn reach_probe(
    env_name: &str,
    bytes: &[u8],
    suite: &TestSuite,
    depth: usize,
    tune: &(dyn Fn(&mut elast_plan::PlannerConfig) + Sync),
) {
    const OFF: f32 = 1e30;
    let variants: [(&str, Option<f32>, Option<f32>); 4] = [
        ("model thresholds", None, None),
        ("no uncertainty test", None, Some(OFF)),
        ("no density test", Some(-OFF), None),
        ("neither", Some(-OFF), Some(OFF)),
    ];
    tch::set_num_threads(1);
    type Row = (bool, f32, f32, f32, f32, f32);
    let rows: Vec<Vec<Row>> = suite
        .cases
        .par_iter()
        .map(|case| {
            let (_, mut m, z0, zg) = encoded_case(env_name, bytes, case);
            let mut base = elast::planner_config(env_name);
            tune(&mut base);
            let r_neigh = elast_plan::LatentModel::thresholds(&m).r_neigh;
            variants
                .iter()
                .map(|&(_, tau_t, tau_e)| {
                    let r = one_query(&mut m, &base, (tau_t, tau_e), case.id, (&z0, &zg), depth);
                    let tried = r.stats.samples.max(1) as f32;
                    (
                        r.exact,
                        r.goal_distance / r_neigh,
                        r.stats.rejected_density as f32 / tried,
                        r.stats.rejected_uncertainty as f32 / tried,
                        r.stats.discarded as f32 / tried,
                        r.stats.nodes as f32,
                    )
                })
                .collect()
        })
        .collect();
    let n = rows.len().max(1) as f32;
    println!(
        "{} cases, one query of {depth} x n_iter iterations each (stop at the goal)",
        rows.len()
    );
    println!(
        "setting               reached  closest/r_neigh  rej.density  rej.uncertainty  discarded  nodes"
    );
    for (k, (name, _, _)) in variants.iter().enumerate() {
        let reached = rows.iter().filter(|r| r[k].0).count();
        let mean =
            |f: &dyn Fn(&Row) -> f32| -> f32 { rows.iter().map(|r| f(&r[k])).sum::<f32>() / n };
        println!(
            "{name:<21} {reached:>7}  {:>15.2}  {:>11.3}  {:>15.3}  {:>9.3}  {:>5.0}",
            mean(&|x| x.1),
            mean(&|x| x.2),
            mean(&|x| x.3),
            mean(&|x| x.4),
            mean(&|x| x.5)
        );
    }
    println!("per case (reached under each setting):");
    for (case, r) in suite.cases.iter().zip(&rows) {
        let marks: String = r.iter().map(|x| if x.0 { 'y' } else { '.' }).collect();
        println!("  case {:3}: {marks}  closest {:.2}", case.id, r[0].1);
    }
}

/// The ensemble's prediction chained along each case's witness actions,
/// against the encoded true latents: the error (in `r_neigh`) after 1, 5,
/// 10 and 20 steps, the one-step error from true latents, the share of the
/// witness's true transitions that pass `tau_t` and `tau_e`, and how far the
/// witness's last latent lies from the encoded goal.
pub fn drift_probe(env_name: &str, bytes: &[u8], suite: &TestSuite) {
    const AT: [usize; 4] = [1, 5, 10, 20];
    tch::set_num_threads(1);
    // Per case: chained error at AT (None past the witness), mean one-step
    // error, passes of tau_t and tau_e, steps, end-to-goal distance.
    type Row = ([Option<f32>; 4], f32, usize, usize, usize, f32);
    let rows: Vec<Row> = suite
        .cases
        .par_iter()
        .map(|case| {
            use elast_control::Encoder as _;
            use elast_plan::LatentModel as _;
            let (mut env, mut m, mut z, zg) = encoded_case(env_name, bytes, case);
            let th = m.thresholds();
            let mut image = vec![0u8; env.resolution() * env.resolution() * 3];
            let mut chained = z.clone();
            let dim = z.len();
            let (mut next, mut unc, mut psi) = (vec![0.0f32; dim], [0.0f32], [0.0f32]);
            let mut at = [None; 4];
            let (mut one_step, mut pass_t, mut pass_e) = (0.0f32, 0usize, 0usize);
            let steps = case.draft.witness.len();
            for (t, a) in case.draft.witness.iter().enumerate() {
                env.step(a).expect("step");
                env.render(&mut image).expect("render");
                let z1 = m.encode(&image, 1).expect("encode");
                m.expand(&z, a, &mut next, &mut unc).expect("expand");
                one_step += elast_plan::dist(&next, &z1) / th.r_neigh;
                pass_e += usize::from(unc[0] <= th.tau_e);
                m.log_density(&z, &z1, &mut psi).expect("density");
                pass_t += usize::from(psi[0] >= th.tau_t);
                let c = chained.clone();
                m.expand(&c, a, &mut chained, &mut unc).expect("expand");
                if let Some(k) = AT.iter().position(|&n| n == t + 1) {
                    at[k] = Some(elast_plan::dist(&chained, &z1) / th.r_neigh);
                }
                z = z1;
            }
            let end = elast_plan::dist(&z, &zg) / th.r_neigh;
            (
                at,
                one_step / steps.max(1) as f32,
                pass_t,
                pass_e,
                steps,
                end,
            )
        })
        .collect();
    let n = rows.len().max(1) as f32;
    println!(
        "{} cases: the ensemble chained along the witness (errors in r_neigh)",
        rows.len()
    );
    for (k, t) in AT.iter().enumerate() {
        let v: Vec<f32> = rows.iter().filter_map(|r| r.0[k]).collect();
        let mut sorted = v.clone();
        sorted.sort_by(f32::total_cmp);
        println!(
            "  after {t:2} steps: mean {:.2}, median {:.2} ({} cases)",
            v.iter().sum::<f32>() / v.len().max(1) as f32,
            sorted.get(sorted.len() / 2).copied().unwrap_or(f32::NAN),
            v.len()
        );
    }
    let total: usize = rows.iter().map(|r| r.4).sum();
    println!(
        "  one-step error from true latents: {:.2}; witness transitions passing tau_t {:.3}, tau_e {:.3}",
        rows.iter().map(|r| r.1).sum::<f32>() / n,
        rows.iter().map(|r| r.2).sum::<usize>() as f32 / total.max(1) as f32,
        rows.iter().map(|r| r.3).sum::<usize>() as f32 / total.max(1) as f32,
    );
    let ends: Vec<f32> = rows.iter().map(|r| r.5).collect();
    println!(
        "  witness end to encoded goal: mean {:.2} r_neigh; within the goal radius (1 r_neigh) in {} of {}",
        ends.iter().sum::<f32>() / n,
        ends.iter().filter(|&&e| e <= 1.0).count(),
        rows.len()
    );
}

/// `... cable MODEL SUITE N --straight-walk`: the gripper walked straight at
/// the goal's gripper position at full speed, then held there, for the
/// budget (`elast_sim::cable::straight_walk_meets`): how often the simplest
/// greedy route meets the goal (the cable's suite is a planner's test only if
/// this is rare), and on how many cases the pole lies across that line. The
/// model is not used.
pub fn straight_walk(suite: &TestSuite) {
    use elast_sim::cable::{CableEnv, POLE_RADIUS, straight_walk_meets};
    let rows: Vec<(usize, bool, bool, f32)> = suite
        .cases
        .par_iter()
        .map(|case| {
            let mut env = CableEnv::new(DEFAULT_RESOLUTION).expect("env");
            let d = &case.draft;
            env.set_state(&d.start).expect("start");
            let budget = env.max_steps();
            let met = straight_walk_meets(&mut env, &d.goal, budget);
            let left = env.distance(&env.state(), &d.goal);
            // The line from the start's gripper to the goal's, against the pole.
            let (p, q) = ([d.start[0], d.start[1]], [d.goal[0], d.goal[1]]);
            let v = [q[0] - p[0], q[1] - p[1]];
            let t = (-(p[0] * v[0] + p[1] * v[1]) / (v[0] * v[0] + v[1] * v[1]).max(1e-12))
                .clamp(0.0, 1.0);
            let across = (p[0] + t * v[0]).hypot(p[1] + t * v[1]) < POLE_RADIUS;
            (case.id, met, across, left)
        })
        .collect();
    let ok = rows.iter().filter(|r| r.1).count();
    let across = rows.iter().filter(|r| r.2).count();
    let failed: Vec<String> = rows
        .iter()
        .filter(|r| !r.1)
        .map(|r| format!("{}:{:.2}", r.0, r.3))
        .collect();
    println!(
        "straight walk: {ok} of {} meet the goal; the pole lies across the line in {across}; failures (case:distance left) {}",
        rows.len(),
        failed.join(" ")
    );
}

/// `... cable MODEL SUITE N --side-probe`: whether the encoder tells which
/// side of the pole the cable passes: the health report's side probe
/// (`elast_runner::inspect::side_probe`) on this suite's cases.
pub fn side_probe(bytes: &[u8], suite: &TestSuite) {
    use elast_control::Encoder as _;
    use elast_plan::LatentModel as _;
    let Some(case) = suite.cases.first() else {
        println!("side probe: no cases");
        return;
    };
    let (mut env, mut m, _, _) = encoded_case("cable", bytes, case);
    let r = m.thresholds().r_neigh;
    let mut image = vec![0u8; env.resolution() * env.resolution() * 3];
    let mut encode = |state: &[f32]| -> elast_runner::Result<Vec<f32>> {
        env.set_state(state)?;
        env.render(&mut image)?;
        Ok(m.encode(&image, 1).expect("encode"))
    };
    let p = elast_runner::inspect::side_probe(suite, &mut encode, r).expect("side probe");
    println!(
        "side probe: {} of {} cases have a confuser (gripper at the goal's, the cable round the other way); inside the goal region: {}",
        p.confusers,
        p.cases,
        elast_runner::inspect::SideProbe::summary(Some(&p))
    );
}

/// The suite with each case's context replaced by one of the training data's
/// (`--train-contexts DATA`), keeping the cases whose start and goal are
/// free there.
pub fn on_train_contexts(env_name: &str, mut suite: TestSuite, data: &str) -> TestSuite {
    let data = elast_sim::dataset::Dataset::load(&std::path::PathBuf::from(data)).expect("data");
    let ctx_dim = data.meta.context_dim;
    let contexts: Vec<Vec<f32>> = data.contexts.chunks(ctx_dim).map(<[f32]>::to_vec).collect();
    let mut env = make_env(env_name, None, DEFAULT_RESOLUTION).expect("env");
    let mut kept = Vec::new();
    for (k, mut case) in suite.cases.into_iter().enumerate() {
        let c = &contexts[k % contexts.len()];
        assert_eq!(c.len(), ctx_dim);
        env.set_context(c).expect("context");
        let free = |env: &mut Box<dyn elast_sim::Env>, s: &[f32]| {
            env.set_state(s).is_ok() && env.reachable(s, s, 1e-3)
        };
        if free(&mut env, &case.draft.start) && free(&mut env, &case.draft.goal) {
            case.draft.context = c.clone();
            kept.push(case);
        }
    }
    eprintln!("{} cases on training contexts", kept.len());
    suite.cases = kept;
    suite
}
