//! Separates planner and policy failures of ELAST-MPC on a trained checkpoint.
//! `cargo run --release -p elast-runner --example diagnose -- MODEL ENV LEVEL FIRST N MODE [VERBOSE]`
//! MODE `plan`: the learned planner's path; `witness`: the encoded states of the
//! test case's witness route as the path (isolates the policy).
//! `geometry`: latent distance and density across a wall versus along a lane,
//! and where random expansions pass the tests; `rollout` / `rollout-data`:
//! open-loop ensemble error along witness routes / dataset episodes; `pair`:
//! one query between the states in `PAIR=x0,y0,x1,y1`, with a coverage map.
//! Env vars: REACH (reach radius / r_neigh), NITER, TAU_E (factor), TAU_T
//! (shift), RNEIGH and RDISC (factors of the model's r_neigh and r_discard),
//! REPLAN (period), KEEP_EXACT (keep an exact plan over approximate replans),
//! HF (roll out h_f instead of the ensemble), ALLPATHS (print every plan).
//! Reads results/testcases/ENV-LEVEL.json and results/runs/ENV/seed0/data.npz.

use elast_learn::LearnedModel;
use elast_plan::{LatentModel, Planner, PlannerConfig, dist};
use elast_runner::methods::planner_config;
use elast_sim::make_env;
use elast_sim::testcases::TestSuite;

type Res<T> = Result<T, Box<dyn std::error::Error + Send + Sync>>;

fn var(name: &str, default: f32) -> f32 {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// An ASCII map of where the tree's nodes are (nearest data state of each).
/// Maps a latent to the nearest data state's position and the distance to it.
type WhereIs<'a> = dyn Fn(&[f32]) -> (f32, f32, f32) + 'a;

fn print_coverage(tree: &elast_plan::Tree, where_is: &WhereIs) {
    let mut grid = vec![[0usize; 24]; 24];
    for i in 0..tree.len() {
        let (x, y, _) = where_is(tree.latent(i));
        let gx = (((x + 1.0) / 2.0 * 24.0) as usize).min(23);
        let gy = (((y + 1.0) / 2.0 * 24.0) as usize).min(23);
        grid[23 - gy][gx] += 1;
    }
    for row in &grid {
        let line: String = row
            .iter()
            .map(|&c| match c {
                0 => '.',
                1..=3 => ':',
                4..=15 => 'o',
                _ => '#',
            })
            .collect();
        println!("  |{line}|");
    }
}

fn th_dim(m: &LearnedModel) -> usize {
    m.meta().latent_dim
}

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 7 {
        return Err(
            "usage: diagnose MODEL ENV LEVEL FIRST N MODE [VERBOSE] (MODE: plan, witness, \
             geometry, rollout, rollout-data, pair); run from the repository root after \
             `elast reproduce`, which writes results/testcases and results/runs"
                .into(),
        );
    }
    let (model_path, env_name, level) = (&args[1], &args[2], &args[3]);
    let first: usize = args[4].parse()?;
    let n: usize = args[5].parse()?;
    let mode = args[6].as_str();
    let verbose = args.len() > 7;
    let suite = TestSuite::load(std::path::Path::new(&format!(
        "results/testcases/{env_name}-{level}.json"
    )))?;
    let mut model = LearnedModel::load_for(model_path, env_name, 64)?;
    let th = model.thresholds();
    let reach = var("REACH", 1.0) * th.r_neigh;
    let mut cfg = planner_config(env_name);
    cfg.n_iter = var("NITER", cfg.n_iter as f32) as usize;
    cfg.tau_e = Some(th.tau_e * var("TAU_E", 1.0));
    cfg.tau_t = Some(th.tau_t + var("TAU_T", 0.0));
    cfg.r_neigh = Some(th.r_neigh * var("RNEIGH", 1.0));
    cfg.r_discard = Some(th.r_discard * var("RDISC", 1.0));
    println!("{cfg:?}");
    println!("thresholds {th:?} reach {reach}");
    let mut env = make_env(env_name, None, 64)?;
    // Data latents and states, to read plans back as workspace positions.
    let data = elast_sim::dataset::Dataset::load(std::path::Path::new(&format!(
        "results/runs/{env_name}/seed0/data.npz"
    )))?;
    let frame = 64 * 64 * 3;
    let mut data_z = Vec::new();
    for chunk in data.frames.chunks(frame * 500) {
        data_z.extend(model.encode(chunk)?);
    }
    let sd = data.meta.state_dim;
    let d = th_dim(&model);
    let where_is = |z: &[f32]| -> (f32, f32, f32) {
        let mut best = (f32::MAX, 0);
        for (i, dz) in data_z.chunks(d).enumerate() {
            let e = dist(dz, z);
            if e < best.0 {
                best = (e, i);
            }
        }
        (
            data.states[best.1 * sd],
            data.states[best.1 * sd + 1],
            best.0,
        )
    };
    if mode == "geometry" {
        // Latent distance and density across the lower wall versus along the lane.
        fn enc(env: &mut dyn elast_sim::Env, model: &LearnedModel, s: [f32; 2]) -> Res<Vec<f32>> {
            let mut img = vec![0u8; 64 * 64 * 3];
            env.set_state(&s)?;
            env.render(&mut img)?;
            Ok(model.encode(&img)?)
        }
        for x in [-0.8f32, -0.4, 0.0, 0.3] {
            let above = enc(env.as_mut(), &model, [x, -0.20])?;
            let below = enc(env.as_mut(), &model, [x, -0.47])?;
            let side = enc(env.as_mut(), &model, [x + 0.27, -0.20])?;
            let mut psi = [0.0f32; 4];
            let zs = [above.clone(), below.clone(), above.clone(), side.clone()].concat();
            let zn = [below.clone(), above.clone(), side.clone(), above.clone()].concat();
            model.log_density(&zs[..], &zn[..], &mut psi)?;
            println!(
                "x={x:+.2}: across wall |dz|={:.2} psi {:.1}/{:.1}; along lane |dz|={:.2} psi {:.1}/{:.1}",
                dist(&above, &below),
                psi[0],
                psi[1],
                dist(&above, &side),
                psi[2],
                psi[3]
            );
        }
        // Acceptance of random expansions from real states, per position.
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let d = th_dim(&model);
        for gy in (0..12).rev() {
            let mut line = String::new();
            for gx in 0..12 {
                let s = [-0.92 + gx as f32 * 0.167, -0.92 + gy as f32 * 0.167];
                if env.set_state(&s).is_err() {
                    line.push_str("  ## ");
                    continue;
                }
                let z = enc(env.as_mut(), &model, s)?;
                let k = 64;
                let zs: Vec<f32> = (0..k).flat_map(|_| z.iter().copied()).collect();
                let a: Vec<f32> = (0..2 * k).map(|_| rng.random_range(-1.0f32..1.0)).collect();
                let mut next = vec![0.0; k * d];
                let mut u = vec![0.0; k];
                model.expand(&zs, &a, &mut next, &mut u)?;
                let mut psi = vec![0.0; k];
                model.log_density(&zs, &next, &mut psi)?;
                let dens_ok = psi.iter().filter(|&&p| p >= th.tau_t).count();
                let unc_ok = u.iter().filter(|&&x| x <= th.tau_e).count();
                line.push_str(&format!(
                    " {:>2}{:>2}",
                    dens_ok * 99 / k / 10,
                    unc_ok * 99 / k / 10
                ));
            }
            println!("y={:+.2} {line}", -0.92 + gy as f32 * 0.167);
        }
        return Ok(());
    }
    if mode == "pair" {
        // Plan between two given states: PAIR=x0,y0,x1,y1.
        let v: Vec<f32> = std::env::var("PAIR")?
            .split(',')
            .map(|t| t.parse::<f32>())
            .collect::<Result<_, _>>()?;
        let mut img = vec![0u8; 64 * 64 * 3];
        env.set_state(&v[0..2])?;
        env.render(&mut img)?;
        let z0 = model.encode(&img)?;
        env.set_state(&v[2..4])?;
        env.render(&mut img)?;
        let z1 = model.encode(&img)?;
        let mut planner = Planner::new(cfg.clone())?;
        let r = planner.solve_default(&mut model, &z0, &z1)?;
        print_coverage(&r.tree, &where_is);
        println!(
            "|z0-z1| {:.2} exact {} goal_d {:.2} stats {:?}",
            dist(&z0, &z1),
            r.exact,
            r.goal_distance,
            r.stats
        );
        let pts: Vec<String> = r
            .path
            .iter()
            .map(|p| {
                let (x, y, e) = where_is(p);
                format!("({x:+.2},{y:+.2}|{e:.2})")
            })
            .collect();
        println!("path {}", pts.join(" "));
        return Ok(());
    }
    if mode == "rollout-data" {
        // Open-loop ensemble rollouts along dataset episodes.
        let d = th_dim(&model);
        let len = data.meta.size.episode_len;
        let mut err = vec![(0.0f64, 0usize); len];
        let episodes = data.meta.size.episodes();
        for e in episodes - n..episodes {
            let t0 = data.episode_starts[e] as usize;
            let mut z = data_z[t0 * d..(t0 + 1) * d].to_vec();
            for (k, slot) in err.iter_mut().enumerate().take(len - 1) {
                let t = t0 + k;
                let a = &data.actions[t * 2..t * 2 + 2];
                let mut next = vec![0.0; d];
                let mut u = vec![0.0; 1];
                model.expand(&z, a, &mut next, &mut u)?;
                z = next;
                slot.0 += dist(&z, &data_z[(t + 1) * d..(t + 2) * d]) as f64;
                slot.1 += 1;
            }
        }
        for (k, (e, m)) in err.iter().enumerate() {
            if *m > 0 {
                println!("step {:2}: mean |pred - enc| {:.2}", k + 1, e / *m as f64);
            }
        }
        return Ok(());
    }
    if mode == "rollout" {
        // Open-loop ensemble rollouts along witness routes against the encodings.
        let d = th_dim(&model);
        let mut err = vec![(0.0f64, 0usize, 0.0f64); 40];
        for case in first..first + n {
            let c = &suite.cases[case];
            let mut img = vec![0u8; 64 * 64 * 3];
            env.set_state(&c.draft.start)?;
            env.render(&mut img)?;
            let mut z = model.encode(&img)?;
            let use_hf = std::env::var("HF").is_ok();
            for (k, a) in c.draft.witness.iter().enumerate().take(40) {
                env.step(a)?;
                env.render(&mut img)?;
                let truth = model.encode(&img)?;
                let mut next = vec![0.0; d];
                let mut u = vec![0.0; 1];
                if use_hf {
                    model.predict_forward(&z, a, &mut next)?;
                } else {
                    model.expand(&z, a, &mut next, &mut u)?;
                }
                z = next;
                err[k].0 += dist(&z, &truth) as f64;
                err[k].1 += 1;
                err[k].2 += u[0] as f64;
            }
        }
        for (k, (e, m, u)) in err.iter().enumerate() {
            if *m > 0 {
                println!(
                    "step {:2}: mean |pred - enc| {:.2} (r_neigh {:.2}) mean u {:.4} (tau_e {:.4}) n={m}",
                    k + 1,
                    e / *m as f64,
                    th.r_neigh,
                    u / *m as f64,
                    th.tau_e
                );
            }
        }
        return Ok(());
    }
    let (mut wins, mut exact_total, mut plans) = (0, 0, 0);
    for case in first..first + n {
        let c = &suite.cases[case];
        env.set_context(&c.draft.context)?;
        let mut img = vec![0u8; 64 * 64 * 3];
        env.set_state(&c.draft.goal)?;
        env.render(&mut img)?;
        let goal = model.encode(&img)?;
        // The witness route's latents.
        env.set_state(&c.draft.start)?;
        let mut witness = Vec::new();
        for a in &c.draft.witness {
            env.step(a)?;
            env.render(&mut img)?;
            witness.push(model.encode(&img)?);
        }
        env.set_state(&c.draft.start)?;
        let mut cursor = 0;
        let mut held: Option<(Vec<Vec<f32>>, bool, f32)> = None;
        let mut success = false;
        let mut steps = 0;
        for step in 0..env.max_steps() {
            let s = env.state();
            if env.is_success(&s, &c.draft.goal) {
                success = true;
                break;
            }
            steps = step + 1;
            env.render(&mut img)?;
            let z = model.encode(&img)?;
            let replan_every = var("REPLAN", 1.0) as usize;
            let keep_exact = std::env::var("KEEP_EXACT").is_ok();
            let replan = mode != "witness" && (held.is_none() || step % replan_every == 0);
            let (path, exact, gd) = if !replan {
                held.clone().unwrap_or_else(|| (witness.clone(), true, 0.0))
            } else {
                let mut planner = Planner::new(PlannerConfig {
                    seed: case as u64 * 1000 + step as u64,
                    ..cfg.clone()
                })?;
                let r = planner.solve_default(&mut model, &z, &goal)?;
                if verbose && step == 0 {
                    // ASCII coverage map of the tree (nearest data state of each node).
                    print_coverage(&r.tree, &where_is);
                    println!("  stats {:?}", r.stats);
                }
                let keep = keep_exact && !r.exact && held.as_ref().is_some_and(|h| h.1);
                if keep {
                    held.clone().unwrap_or_default()
                } else {
                    cursor = 1.min(r.path.len() - 1);
                    held = Some((r.path.clone(), r.exact, r.goal_distance));
                    (r.path, r.exact, r.goal_distance)
                }
            };
            plans += 1;
            exact_total += exact as usize;
            while cursor + 1 < path.len() && dist(&path[cursor], &z) <= reach {
                cursor += 1;
            }
            let target = path[cursor].clone();
            if verbose && (step == 0 || std::env::var("ALLPATHS").is_ok()) {
                let pts: Vec<String> = path
                    .iter()
                    .map(|p| {
                        let (x, y, e) = where_is(p);
                        format!("({x:+.2},{y:+.2}|{e:.2})")
                    })
                    .collect();
                println!("  path: {}", pts.join(" "));
            }
            let mut a = vec![0.0; env.action_dim()];
            model.act(&z, &target, &mut a)?;
            if verbose {
                println!(
                    "  {step:3} s=({:+.2},{:+.2}) |z-g|={:.2} exact={exact} goal_d={gd:.2} path={} cursor={cursor} |z-sub|={:.2} a=({:+.2},{:+.2})",
                    s[0],
                    s[1],
                    dist(&z, &goal),
                    path.len(),
                    dist(&z, &target),
                    a[0],
                    a[1]
                );
            }
            env.step(&a)?;
        }
        wins += success as usize;
        println!(
            "case {case}: success {success} steps {steps} final distance {:.3} start ({:+.2},{:+.2}) goal ({:+.2},{:+.2})",
            env.distance(&env.state(), &c.draft.goal),
            c.draft.start[0],
            c.draft.start[1],
            c.draft.goal[0],
            c.draft.goal[1]
        );
    }
    println!(
        "{wins}/{n} successes; exact plans {:.2}",
        exact_total as f64 / plans.max(1) as f64
    );
    let _ = LatentModel::latent_dim(&model);
    Ok(())
}
