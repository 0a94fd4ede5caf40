//! HTM learns and plans (not just runs): one quick-preset training on a
//! small block-s dataset made in-process, shared by the tests, each of which
//! checks a property on held-out data against a bound that an untrained or
//! broken model misses.

use std::sync::{LazyLock, Mutex, MutexGuard};

use elast_learn::Progress;
use elast_learn::htm::graph::best_node;
use elast_learn::htm::{HtmConfig, HtmModel, HtmTrained, MemoryGraph, PLAN_SAMPLES, plan_path};
use elast_sim::dataset::{CollectSize, Dataset};
use elast_sim::{Env, make_env};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const PX: usize = 64 * 64 * 3;

mod support;

/// A 1-context block-s dataset of `episodes` episodes of 25 steps.
fn dataset(episodes: usize, seed: u64) -> Dataset {
    let size = CollectSize {
        contexts: 1,
        episodes_per_context: episodes,
        episode_len: 25,
    };
    support::dataset("block-s", size, seed)
}

static TRAINED: LazyLock<Mutex<HtmTrained>> = LazyLock::new(|| {
    elast_learn::tune_malloc();
    let ds = dataset(CollectSize::quick(false).episodes_per_context, 1);
    let t = std::time::Instant::now();
    let trained =
        elast_learn::htm::train_htm(&ds, &HtmConfig::quick(), Progress::Lines).expect("training");
    let r = &trained.report;
    eprintln!(
        "htm quick on block-s ({} frames): {:.1} s; val BCE {:.1} -> {:.1} (floor {:.1}), KL {:.1}; \
         energy top-1 {:.3} (chance {:.3}), pairwise {:.3}; actor MSE {:.4}",
        r.frames,
        t.elapsed().as_secs_f64(),
        r.cvae_val_bce_initial,
        r.cvae_val_bce,
        r.cvae_val_bce_floor,
        r.cvae_val_kl,
        r.energy_val_top1,
        r.energy_chance_top1,
        r.energy_val_pairwise,
        r.actor_val_mse
    );
    Mutex::new(trained)
});

fn trained() -> MutexGuard<'static, HtmTrained> {
    TRAINED.lock().unwrap_or_else(|e| e.into_inner())
}

fn render(env: &mut dyn Env, state: &[f32]) -> Vec<u8> {
    let mut img = vec![0u8; PX];
    env.set_state(state).expect("valid state");
    env.render(&mut img).expect("render");
    img
}

fn sq_dist(a: &[u8], b: &[u8]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
        .sum()
}

#[test]
fn cvae_reconstruction_falls_and_draws_the_agent() {
    let t = trained();
    let r = &t.report;
    // The BCE cannot go below the images' binary entropy (pixels are not
    // binary): compare what is above that floor.
    let excess = |b: f64| b - r.cvae_val_bce_floor;
    eprintln!(
        "val BCE {:.1} -> {:.1}, floor {:.1}: excess {:.1} -> {:.1}",
        r.cvae_val_bce_initial,
        r.cvae_val_bce,
        r.cvae_val_bce_floor,
        excess(r.cvae_val_bce_initial),
        excess(r.cvae_val_bce)
    );
    // The decoder's per-pixel bias starts at the mean image, so the initial
    // BCE is already near the floor plus the agent's share; what falls is
    // the share above the floor. The same quick training falls 369 -> 159
    // on one 2-core VM and 367 -> 274 on an AVX-512 EPYC one (libtorch's
    // kernels differ by CPU): the bound asks for a clear fall on both, and
    // the held-out own-frame check below is the sharper test.
    assert!(r.cvae_val_bce < r.cvae_val_bce_initial);
    assert!(
        excess(r.cvae_val_bce) < 0.85 * excess(r.cvae_val_bce_initial),
        "the CVAE did not learn much beyond the static scene"
    );
    // Held-out frames: a reconstruction is nearer its own frame than another
    // frame (a CVAE that ignores its latent draws every frame alike: 0.5).
    let ds = dataset(8, 99);
    let recon = t.model.reconstruct(&ds.frames).expect("reconstruct");
    let n = ds.len();
    let own = (0..n)
        .filter(|&i| {
            let j = (i + 37) % n;
            let ri = &recon[i * PX..(i + 1) * PX];
            sq_dist(ri, ds.frame(i)) < sq_dist(ri, ds.frame(j))
        })
        .count() as f64
        / n as f64;
    eprintln!("reconstruction nearer its own frame: {own:.3} of {n}");
    assert!(own > 0.9, "own-frame match {own}");
}

#[test]
fn energy_scores_true_successors_above_random_frames() {
    let t = trained();
    let ds = dataset(20, 99);
    let z = t.model.embed_observations(&ds.frames).expect("embed");
    let d = t.model.latent_dim();
    let n = ds.len();
    let scores = t.model.score_matrix(&z, &z).expect("scores");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (mut wins, mut pairs) = (0usize, 0usize);
    for tr in ds.transitions() {
        let r = rng.random_range(0..n);
        if r == tr || r == tr + 1 {
            continue;
        }
        wins += usize::from(scores[tr * n + tr + 1] > scores[tr * n + r]);
        pairs += 1;
    }
    let acc = wins as f64 / pairs as f64;
    eprintln!(
        "held-out f(o_t, o_t+1) > f(o_t, random): {acc:.3} of {pairs} (latent {d}); validation {:.3}",
        t.report.energy_val_pairwise
    );
    assert!(acc > 0.8, "pairwise {acc}");
}

/// Agent positions of random renderings, to tell where an image has its agent.
fn place_index(env: &mut dyn Env, n: usize) -> (Vec<Vec<u8>>, Vec<[f32; 2]>) {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut imgs, mut pos) = (Vec::new(), Vec::new());
    for _ in 0..n {
        env.reset(&mut rng);
        let s = env.state();
        imgs.push(render(env, &s));
        pos.push(env.agent_position(&s));
    }
    (imgs, pos)
}

fn place(index: &(Vec<Vec<u8>>, Vec<[f32; 2]>), img: &[u8]) -> [f32; 2] {
    let k = (0..index.0.len())
        .min_by(|&a, &b| sq_dist(&index.0[a], img).total_cmp(&sq_dist(&index.0[b], img)))
        .expect("non-empty index");
    index.1[k]
}

#[test]
fn planning_connects_start_and_goal_through_hallucinated_observations() {
    let t = trained();
    let model: &HtmModel = &t.model;
    let mut env = make_env("block-s", None, 64).expect("env");
    // block-s medium-like: bottom lane to middle lane, both on the left
    // (the gap between them is on the right).
    let (start, goal) = ([-0.6f32, -0.7], [-0.6f32, 0.0]);
    let (so, go) = (render(env.as_mut(), &start), render(env.as_mut(), &goal));
    let began = std::time::Instant::now();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let samples = model.sample_images(PLAN_SAMPLES, &mut rng).expect("sample");
    let zs = model.embed_samples(&samples).expect("embed samples");
    let graph =
        MemoryGraph::from_scores(&model.score_matrix(&zs, &zs).expect("scores"), PLAN_SAMPLES)
            .expect("graph");
    let built = began.elapsed().as_secs_f64();
    let z_start = model.embed_observations(&so).expect("embed");
    let z_goal = model.embed_observations(&go).expect("embed");
    let t1 = std::time::Instant::now();
    let plan = plan_path(
        &graph,
        &model.score_matrix(&z_start, &zs).expect("start scores"),
        &model.score_matrix(&zs, &z_goal).expect("goal scores"),
    )
    .expect("a path");
    let replan = t1.elapsed().as_secs_f64();
    eprintln!(
        "graph of {PLAN_SAMPLES} samples in {built:.2} s, localisation + Dijkstra in {:.1} ms: \
         {} nodes, cost {:.1}",
        1e3 * replan,
        plan.nodes.len(),
        plan.cost
    );
    assert_eq!(plan.nodes.first(), Some(&plan.start_node));
    assert_eq!(plan.nodes.last(), Some(&plan.goal_node));
    assert!(plan.nodes.iter().all(|&i| i < PLAN_SAMPLES));
    assert!(plan.nodes.windows(2).all(|w| w[0] != w[1]));
    assert!(plan.cost.is_finite() && plan.cost >= (plan.nodes.len() - 1) as f64);
    // Where the start and goal were localised (printed only: one query can
    // land on a faint sample, see below).
    let index = place_index(env.as_mut(), 1500);
    let at = |i: usize| place(&index, &samples[i * PX..(i + 1) * PX]);
    let dist = |p: [f32; 2], q: [f32; 2]| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
    let (ps, pg) = (at(plan.start_node), at(plan.goal_node));
    eprintln!("start sample at {ps:?} (true {start:?}), goal sample at {pg:?} (true {goal:?})");
    // Localising random states: on average the best-scoring sample shows
    // the agent far nearer than a random sample does. (Many quick-preset
    // samples show no clear agent and some of those score high against
    // everything, so single localisations can be far off.)
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let (mut err_best, mut err_random) = (0.0f32, 0.0f32);
    for _ in 0..20 {
        env.reset(&mut rng);
        let s = env.state();
        let p = env.agent_position(&s);
        let z = model
            .embed_observations(&render(env.as_mut(), &s))
            .expect("embed");
        let k = best_node(&model.score_matrix(&z, &zs).expect("scores")).expect("a node");
        err_best += dist(at(k), p) / 20.0;
        err_random += dist(at(rng.random_range(0..PLAN_SAMPLES)), p) / 20.0;
    }
    eprintln!(
        "localisation error: best-scoring sample {err_best:.2}, random sample {err_random:.2}"
    );
    assert!(err_best < 0.5 * err_random, "{err_best} vs {err_random}");
}

#[test]
fn actor_moves_towards_waypoints_more_often_than_random() {
    let t = trained();
    let mut env = make_env("block-s", None, 64).expect("env");
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let dist = |p: [f32; 2], q: [f32; 2]| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
    let (mut actor_ok, mut random_ok, mut n) = (0, 0, 0);
    for _ in 0..60 {
        env.reset(&mut rng);
        let s = env.state();
        // A waypoint two steps of one random action away.
        let a: Vec<f32> = (0..2).map(|_| rng.random_range(-1.0f32..=1.0)).collect();
        env.step(&a).expect("step");
        env.step(&a).expect("step");
        let w = env.state();
        let (ps, pw) = (env.agent_position(&s), env.agent_position(&w));
        if dist(ps, pw) < 0.08 {
            continue; // blocked by a wall: no direction to judge
        }
        let zs = t
            .model
            .embed_observations(&render(env.as_mut(), &s))
            .expect("embed");
        let zw = t
            .model
            .embed_observations(&render(env.as_mut(), &w))
            .expect("embed");
        let act = t.model.act(&zs, &zw).expect("act");
        let mut after = |action: &[f32]| {
            env.set_state(&s).expect("state");
            env.step(action).expect("step");
            dist(env.agent_position(&env.state()), pw)
        };
        let d0 = dist(ps, pw);
        actor_ok += usize::from(after(&act) < d0);
        let r: Vec<f32> = (0..2).map(|_| rng.random_range(-1.0f32..=1.0)).collect();
        random_ok += usize::from(after(&r) < d0);
        n += 1;
    }
    let (fa, fr) = (actor_ok as f64 / n as f64, random_ok as f64 / n as f64);
    eprintln!("closer to the waypoint after one step: actor {fa:.2}, random {fr:.2} ({n} cases)");
    assert!(n >= 30);
    // Measured: actor 0.70 and 0.89 in two quick trainings, random 0.37.
    assert!(fa > 0.6 && fa > fr + 0.2, "actor {fa}, random {fr}");
}

#[test]
fn checkpoint_round_trips_and_rejects_corruption() {
    let t = trained();
    let bytes = t.model.to_bytes().expect("bytes");
    let back = HtmModel::from_bytes(&bytes).expect("load");
    assert_eq!(back.meta(), t.model.meta());
    let mut env = make_env("block-s", None, 64).expect("env");
    let img = render(env.as_mut(), &[0.3, 0.0]);
    assert_eq!(
        back.embed_observations(&img).expect("embed"),
        t.model.embed_observations(&img).expect("embed")
    );
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut rng2 = ChaCha8Rng::seed_from_u64(1);
    assert_eq!(
        back.sample_images(3, &mut rng).expect("sample"),
        t.model.sample_images(3, &mut rng2).expect("sample")
    );
    // Truncated file, another kind of checkpoint, wrong input sizes.
    let e = HtmModel::from_bytes(&bytes[..bytes.len() / 2]).expect_err("truncated");
    assert!(e.to_string().contains("truncated"), "{e}");
    let path = std::env::temp_dir().join(format!("htm-ckpt-{}.safetensors", std::process::id()));
    std::fs::write(&path, b"not a checkpoint").expect("write");
    let e = HtmModel::load(&path).expect_err("garbage");
    assert!(e.to_string().contains(&path.display().to_string()), "{e}");
    let _ = std::fs::remove_file(&path);
    assert!(t.model.embed_observations(&img[..100]).is_err());
    assert!(t.model.act(&[0.0; 3], &[0.0; 3]).is_err());
    assert!(t.model.score_matrix(&[f32::NAN; 100], &[0.0; 100]).is_err());
}
