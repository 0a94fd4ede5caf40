//! Tests that the models learn (not just run): each trains on a small
//! dataset made in-process with the quick preset and checks a property on
//! held-out data against a bound that an untrained or broken model misses.
//!
//! The block-s and block-asym models are trained once each and shared;
//! trainings are serialised because libtorch already uses every core.

mod support;

use std::sync::{LazyLock, Mutex, MutexGuard};

use elast_learn::{LearnedModel, Progress, TrainConfig, Trained};
use elast_plan::LatentModel;
use elast_sim::dataset::{CollectSize, Dataset};
use elast_sim::{Env, make_env};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use support::{Closer, dataset, dist};

static TRAINING: Mutex<()> = Mutex::new(());

fn train_quick(env: &str) -> Trained {
    let _guard = TRAINING.lock().unwrap_or_else(|e| e.into_inner());
    elast_learn::tune_malloc();
    let ds = dataset(env, CollectSize::quick(false), 1);
    let cfg = TrainConfig::quick();
    let t = std::time::Instant::now();
    let trained = elast_learn::train(&ds, &cfg, Progress::Lines).expect("training");
    eprintln!(
        "{env}: trained in {:.1} s; final {:?}",
        t.elapsed().as_secs_f64(),
        trained.report.final_metrics
    );
    trained
}

static BLOCK_S: LazyLock<Mutex<Trained>> = LazyLock::new(|| Mutex::new(train_quick("block-s")));
static BLOCK_ASYM: LazyLock<Mutex<Trained>> =
    LazyLock::new(|| Mutex::new(train_quick("block-asym")));

fn lock(m: &'static LazyLock<Mutex<Trained>>) -> MutexGuard<'static, Trained> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Renders the env at each state and encodes the frames.
fn encode_states(model: &LearnedModel, env: &mut dyn Env, states: &[[f32; 2]]) -> Vec<f32> {
    let px = 64 * 64 * 3;
    let mut frames = vec![0u8; states.len() * px];
    for (s, f) in states.iter().zip(frames.chunks_exact_mut(px)) {
        env.set_state(s).expect("valid state");
        env.render(f).expect("render");
    }
    model.encode(&frames).expect("encode")
}

fn row(v: &[f32], i: usize, d: usize) -> &[f32] {
    &v[i * d..(i + 1) * d]
}

/// Held-out transitions (another seed than training): (frame t, frame t+1).
fn held_out(env: &str) -> Dataset {
    dataset(
        env,
        CollectSize {
            contexts: 1,
            episodes_per_context: 20,
            episode_len: 25,
        },
        99,
    )
}

/// Block-s's held-out data, encoded by `model`: the dataset, its latents
/// `[T, d]` and `d`.
fn held_out_latents(model: &LearnedModel) -> (Dataset, Vec<f32>, usize) {
    let ho = held_out("block-s");
    let z = model.encode(&ho.frames).expect("encode");
    let d = model.meta().latent_dim;
    (ho, z, d)
}

#[test]
fn encoder_top1_far_above_chance() {
    let t = lock(&BLOCK_S);
    let f = &t.report.final_metrics;
    eprintln!(
        "validation InfoNCE top-1 {:.3} (chance {:.4}), loss {:.3}",
        f.val_infonce_top1, f.chance_top1, f.val_infonce_loss
    );
    // Chance is 1/128; 0.25 is 32x chance (measured about 0.5 with the quick preset).
    assert!(f.chance_top1 < 0.01);
    assert!(f.val_infonce_top1 > 0.25, "top-1 {}", f.val_infonce_top1);
    assert!(f.val_infonce_loss < 0.6 * (128f64).ln());
}

#[test]
fn latent_distance_grows_with_true_distance() {
    let t = lock(&BLOCK_S);
    let mut env = make_env("block-s", None, 64).expect("env");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    // The three lanes of the S (free y ranges of the block's centre); within
    // a lane the straight line between two states is free, so the true
    // distance is the Euclidean one.
    let lanes = [(-0.92f32, -0.47f32), (-0.20, 0.20), (0.47, 0.92)];
    let mut states = Vec::new();
    for _ in 0..300 {
        let (lo, hi) = lanes[rng.random_range(0..3)];
        for _ in 0..2 {
            states.push([rng.random_range(-0.92f32..0.92), rng.random_range(lo..hi)]);
        }
    }
    let z = encode_states(&t.model, env.as_mut(), &states);
    let d = t.model.meta().latent_dim;
    let (mut truth, mut latent) = (Vec::new(), Vec::new());
    for p in 0..states.len() / 2 {
        let (a, b) = (states[2 * p], states[2 * p + 1]);
        truth.push(f64::from(dist(&a, &b)));
        latent.push(f64::from(elast_plan::dist(
            row(&z, 2 * p, d),
            row(&z, 2 * p + 1, d),
        )));
    }
    let rho = elast_learn::stats::spearman(&truth, &latent);
    eprintln!("Spearman(true distance, latent distance) over 300 same-lane pairs: {rho:.3}");
    assert!(rho > 0.6, "rho {rho}");
}

#[test]
fn density_ranks_real_transitions_above_shuffled_pairs() {
    let mut t = lock(&BLOCK_S);
    let (ho, z, d) = held_out_latents(&t.model);
    let tr: Vec<usize> = ho.transitions().collect();
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let (mut from, mut real, mut shuffled) = (Vec::new(), Vec::new(), Vec::new());
    for &i in &tr {
        from.extend_from_slice(row(&z, i, d));
        real.extend_from_slice(row(&z, i + 1, d));
        shuffled.extend_from_slice(row(&z, tr[rng.random_range(0..tr.len())] + 1, d));
    }
    let n = tr.len();
    let (mut pr, mut ps) = (vec![0.0; n], vec![0.0; n]);
    t.model.log_density(&from, &real, &mut pr).expect("psi");
    t.model.log_density(&from, &shuffled, &mut ps).expect("psi");
    let f = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<_>>();
    let auc = elast_learn::stats::auc(&f(&pr), &f(&ps));
    let tau_t = t.model.thresholds().tau_t;
    let pass_real = pr.iter().filter(|&&v| v >= tau_t).count() as f64 / n as f64;
    eprintln!(
        "held-out AUC real vs shuffled {auc:.3}; real transitions passing tau_t: {pass_real:.3}"
    );
    assert!(auc > 0.85, "AUC {auc}");
    // tau_t is the 2nd percentile on training data: most held-out real ones pass.
    assert!(pass_real > 0.85, "{pass_real}");
}

#[test]
fn density_scores_down_the_stream_above_up_it() {
    let mut t = lock(&BLOCK_ASYM);
    let mut env = make_env("block-asym", None, 64).expect("env");
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    // Inside the left corridor (the stream: x < -0.45, |y| < 0.5) every step
    // moves the block 0.15 down plus 0.1 a: down by 0.15 is typical, up by
    // 0.15 impossible.
    let step = 0.15f32;
    let mut states = Vec::new();
    let n = 100;
    for _ in 0..n {
        let s = [
            rng.random_range(-0.9f32..-0.55),
            rng.random_range(-0.3f32..0.3),
        ];
        states.push(s);
        states.push([s[0], s[1] - step]);
        states.push([s[0], s[1] + step]);
    }
    let z = encode_states(&t.model, env.as_mut(), &states);
    let d = t.model.meta().latent_dim;
    let (mut from, mut down, mut up) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..n {
        from.extend_from_slice(row(&z, 3 * i, d));
        down.extend_from_slice(row(&z, 3 * i + 1, d));
        up.extend_from_slice(row(&z, 3 * i + 2, d));
    }
    let (mut pd, mut pu) = (vec![0.0; n], vec![0.0; n]);
    t.model.log_density(&from, &down, &mut pd).expect("psi");
    t.model.log_density(&from, &up, &mut pu).expect("psi");
    let wins = pd.iter().zip(&pu).filter(|(a, b)| a > b).count() as f64 / n as f64;
    let tau_t = t.model.thresholds().tau_t;
    let up_rejected = pu.iter().filter(|&&v| v < tau_t).count() as f64 / n as f64;
    eprintln!(
        "psi(down) > psi(up) in {wins:.2} of cases; up moves rejected by tau_t: {up_rejected:.2}"
    );
    assert!(wins > 0.8, "{wins}");
}

#[test]
fn ensemble_is_more_uncertain_off_the_data() {
    let mut t = lock(&BLOCK_S);
    let (ho, z, d) = held_out_latents(&t.model);
    let tr: Vec<usize> = ho.transitions().collect();
    let n = tr.len();
    let (mut zs, mut acts) = (Vec::new(), Vec::new());
    for &i in &tr {
        zs.extend_from_slice(row(&z, i, d));
        acts.extend_from_slice(ho.action(i));
    }
    // Off the data: each latent pushed 3 data standard deviations (per
    // dimension) along a random direction.
    let mean: Vec<f32> = (0..d)
        .map(|j| zs.iter().skip(j).step_by(d).sum::<f32>() / n as f32)
        .collect();
    let std: Vec<f32> = (0..d)
        .map(|j| {
            (zs.iter()
                .skip(j)
                .step_by(d)
                .map(|v| (v - mean[j]).powi(2))
                .sum::<f32>()
                / n as f32)
                .sqrt()
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let mut off = zs.clone();
    for r in off.chunks_exact_mut(d) {
        let dir: Vec<f32> = (0..d).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        let norm = dir.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-6);
        for j in 0..d {
            r[j] += 3.0 * std[j] * dir[j] / norm * (d as f32).sqrt();
        }
    }
    let (mut next, mut u_on, mut u_off) = (vec![0.0; n * d], vec![0.0; n], vec![0.0; n]);
    t.model
        .expand(&zs, &acts, &mut next, &mut u_on)
        .expect("expand");
    t.model
        .expand(&off, &acts, &mut next, &mut u_off)
        .expect("expand");
    let med = |v: &[f32]| {
        elast_learn::stats::median(&v.iter().map(|&x| f64::from(x)).collect::<Vec<_>>())
    };
    let (m_on, m_off) = (med(&u_on), med(&u_off));
    let tau_e = t.model.thresholds().tau_e;
    let off_rejected = u_off.iter().filter(|&&u| u > tau_e).count() as f64 / n as f64;
    let on_rejected = u_on.iter().filter(|&&u| u > tau_e).count() as f64 / n as f64;
    eprintln!(
        "median uncertainty on data {m_on:.5}, off data {m_off:.5} (x{:.1}); above tau_e: on {on_rejected:.3}, off {off_rejected:.3}",
        m_off / m_on
    );
    assert!(m_off > 5.0 * m_on, "{m_off} vs {m_on}");
    // tau_e is the 98th percentile on the training transitions; held-out
    // ones exceed it more often (0.102 on an AVX-512 EPYC VM, whose libtorch
    // kernels train a slightly different model), off-data ones nearly all.
    assert!(
        off_rejected > 0.5 && on_rejected < 0.15,
        "on {on_rejected}, off {off_rejected}"
    );
}

#[test]
fn policy_moves_towards_the_next_state() {
    let mut t = lock(&BLOCK_S);
    let (ho, z, d) = held_out_latents(&t.model);
    let mut env = make_env("block-s", None, 64).expect("env");
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (mut tally, mut a) = (Closer::default(), vec![0.0f32; 2]);
    for i in ho.transitions() {
        let (s, s1) = (ho.state(i), ho.state(i + 1));
        // A step against a wall may not move at all; "closer" means nothing there.
        if dist(s, s1) < 0.03 {
            continue;
        }
        t.model
            .act(row(&z, i, d), row(&z, i + 1, d), &mut a)
            .expect("act");
        tally.add(env.as_mut(), &mut rng, s, s1, &a);
    }
    let ((frac, random), total) = (tally.fractions(), tally.total);
    eprintln!(
        "policy gets closer to the next state in {frac:.3} of {total} held-out steps (random actions: {random:.3})"
    );
    assert!(total > 200);
    assert!(frac > 0.8, "{frac}");
}

#[test]
fn kernel_agrees_with_libtorch() {
    use tch::{Kind, Tensor};
    let t = lock(&BLOCK_S);
    let nets = t.model.torch_nets();
    let lm = t.model.latent_model();
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let rows = 257;
    let check = |name: &str, torch_out: &Tensor, kernel: &elast_plan::mlp::Mlp, x: &[f32]| {
        let k = kernel.forward_vec(x).expect("kernel");
        let tv: Vec<f32> =
            Vec::try_from(&torch_out.to_kind(Kind::Float).contiguous().view([-1])).expect("values");
        assert_eq!(k.len(), tv.len(), "{name}");
        let max = k
            .iter()
            .zip(&tv)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        let scale = tv.iter().map(|v| v.abs()).fold(0.0f32, f32::max);
        eprintln!("{name}: max |kernel - libtorch| = {max:.2e} (outputs up to {scale:.2})");
        assert!(max <= 1e-5 * scale.max(1.0), "{name}: {max}");
    };
    let input = |din: usize, rng: &mut ChaCha8Rng| -> Vec<f32> {
        (0..rows * din)
            .map(|_| rng.random_range(-3.0f32..3.0))
            .collect()
    };
    let as_tensor = |x: &[f32], din: usize| Tensor::from_slice(x).view([rows as i64, din as i64]);
    for (m, member) in lm.ensemble().iter().enumerate() {
        let x = input(member.input_dim(), &mut rng);
        let out = tch::no_grad(|| {
            nets.ensemble
                .forward_shared(&as_tensor(&x, member.input_dim()))
                .get(m as i64)
        });
        check(&format!("ensemble member {m}"), &out, member, &x);
    }
    let x = input(lm.density().input_dim(), &mut rng);
    let out = tch::no_grad(|| {
        nets.density
            .forward1(&as_tensor(&x, lm.density().input_dim()))
    });
    check("density", &out, lm.density(), &x);
    let x = input(t.model.policy_net().input_dim(), &mut rng);
    let out = tch::no_grad(|| {
        nets.policy
            .forward1(&as_tensor(&x, t.model.policy_net().input_dim()))
    });
    check("policy", &out, t.model.policy_net(), &x);
    let x = input(t.model.forward_net().input_dim(), &mut rng);
    let out = tch::no_grad(|| {
        nets.forward
            .forward1(&as_tensor(&x, t.model.forward_net().input_dim()))
    });
    check("forward", &out, t.model.forward_net(), &x);
}

#[test]
fn checkpoint_round_trips_and_loads_in_the_planner() {
    let mut t = lock(&BLOCK_S);
    let dir = std::env::temp_dir().join(format!("elast-learn-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("model.safetensors");
    t.model.save(&path).expect("save");
    let mut back = LearnedModel::load_for(&path, "block-s", 64).expect("load");
    assert_eq!(back.meta(), t.model.meta());
    // Every tensor and every metadata entry is identical.
    let a = std::fs::read(&path).expect("read");
    let b = back.to_bytes().expect("bytes");
    let (sa, sb) = (
        safetensors::SafeTensors::deserialize(&a).expect("a"),
        safetensors::SafeTensors::deserialize(&b).expect("b"),
    );
    let mut names = sa.names();
    names.sort();
    let mut names_b = sb.names();
    names_b.sort();
    assert_eq!(names, names_b);
    for n in names {
        let (x, y) = (sa.tensor(n).expect("x"), sb.tensor(n).expect("y"));
        assert_eq!(x.shape(), y.shape(), "{n}");
        assert_eq!(x.data(), y.data(), "{n}");
    }
    let (_, ha) = safetensors::SafeTensors::read_metadata(&a).expect("ha");
    let (_, hb) = safetensors::SafeTensors::read_metadata(&b).expect("hb");
    assert_eq!(ha.metadata(), hb.metadata());
    // Same outputs, bit for bit.
    let ho = held_out("block-s");
    let frames = &ho.frames[..8 * 64 * 64 * 3];
    let (za, zb) = (
        t.model.encode(frames).expect("a"),
        back.encode(frames).expect("b"),
    );
    assert_eq!(za, zb);
    let acts = vec![0.3f32; 16];
    let (mut na, mut nb, mut ua, mut ub) = (
        vec![0.0; za.len()],
        vec![0.0; za.len()],
        vec![0.0; 8],
        vec![0.0; 8],
    );
    t.model.expand(&za, &acts, &mut na, &mut ua).expect("a");
    back.expand(&zb, &acts, &mut nb, &mut ub).expect("b");
    assert_eq!((na, ua), (nb, ub));
    assert_eq!(back.thresholds(), t.model.thresholds());
    // The same file is a planner model as it is.
    let (mut pm, meta) = elast_plan::MlpLatentModel::load(&path).expect("planner load");
    assert_eq!(meta.get("elast.env").map(String::as_str), Some("block-s"));
    let (mut pa, mut pb) = (vec![0.0; 7], vec![0.0; 7]);
    pm.log_density(&za[..7 * 8], &za[8..], &mut pa)
        .expect("psi");
    t.model
        .log_density(&za[..7 * 8], &za[8..], &mut pb)
        .expect("psi");
    assert_eq!(pa, pb);
    assert_eq!(pm.thresholds(), t.model.thresholds());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_checkpoints_are_errors_not_panics() {
    let t = lock(&BLOCK_S);
    let dir = std::env::temp_dir().join(format!("elast-learn-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let bytes = t.model.to_bytes().expect("bytes");
    let write = |name: &str, b: &[u8]| {
        let p = dir.join(name);
        std::fs::write(&p, b).expect("write");
        p
    };
    let expect_err = |p: &std::path::Path, what: &str| {
        let e = LearnedModel::load(p).expect_err(what);
        eprintln!("{what}: {e}");
        e.to_string()
    };
    for cut in [0, 7, 100, bytes.len() / 2, bytes.len() - 1] {
        expect_err(
            &write("cut.safetensors", &bytes[..cut]),
            &format!("truncated at {cut}"),
        );
    }
    expect_err(&dir.join("missing.safetensors"), "missing file");
    expect_err(&write("garbage.safetensors", &[0xAB; 4096]), "garbage");
    // Another env asked for.
    let good = write("good.safetensors", &bytes);
    let e = LearnedModel::load_for(&good, "block-asym", 64).expect_err("wrong env");
    assert!(e.to_string().contains("block-s"), "{e}");
    // Metadata that disagrees with the tensors' shapes.
    let retag = |key: &str, value: &str| {
        let st = safetensors::SafeTensors::deserialize(&bytes).expect("st");
        let (_, h) = safetensors::SafeTensors::read_metadata(&bytes).expect("h");
        let mut meta = h.metadata().clone().unwrap_or_default();
        meta.insert(key.to_string(), value.to_string());
        let views: Vec<(String, safetensors::tensor::TensorView)> =
            st.tensors().into_iter().collect();
        safetensors::serialize(views, Some(meta)).expect("serialize")
    };
    // (file, key, value, what the error must mention besides refusing)
    let retagged = [
        ("latent16", "elast.latent_dim", "16", Some("shape")),
        ("ctx", "elast.context_dim", "4", None),
        ("kind", "elast.kind", "something-else", None),
        ("fmt", "elast.format_version", "99", None),
        ("tau", "elast.tau_t", "not-a-number", None),
        ("huge", "elast.image_size", "1048576", None),
        ("img", "elast.image_size", "32", Some("shape")),
        // Each number within its cap, their product beyond the file.
        ("members", "elast.ensemble_size", "1024", Some("parameters")),
    ];
    for (file, key, value, mention) in retagged {
        let msg = expect_err(
            &write(&format!("{file}.safetensors"), &retag(key, value)),
            &format!("{key} = {value}"),
        );
        if let Some(m) = mention {
            assert!(msg.contains(m), "{msg}");
        }
    }
    // A planner model file (no encoder) is not a learned model.
    let plain = dir.join("plain.safetensors");
    t.model
        .latent_model()
        .save(&plain, &Default::default())
        .expect("plain");
    expect_err(&plain, "planner-only file");
    std::fs::remove_dir_all(&dir).ok();
}

/// A seeded fuzz generator over the checkpoint reader: 300 mutants of a real
/// checkpoint (bytes flipped in the header or anywhere, the header length
/// rewritten, the file cut, metadata values replaced by random numbers and
/// words) must each load or be refused with an error; a panic or an abort
/// (an allocation asked for by a lying header) fails the test.
#[test]
fn fuzzed_checkpoints_load_or_are_refused_never_panic() {
    let bytes = lock(&BLOCK_S).model.to_bytes().expect("bytes");
    let header_len = u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes")) as usize;
    let (_, h) = safetensors::SafeTensors::read_metadata(&bytes).expect("h");
    let meta = h.metadata().clone().unwrap_or_default();
    let keys: Vec<String> = meta.keys().cloned().collect();
    let mut rng = ChaCha8Rng::seed_from_u64(0xF022);
    let (mut loaded, mut refused) = (0, 0);
    for i in 0..300 {
        let mut m = bytes.clone();
        match i % 5 {
            0 => {
                for _ in 0..rng.random_range(1..=8) {
                    let at = rng.random_range(8..8 + header_len);
                    m[at] = rng.random();
                }
            }
            1 => {
                for _ in 0..rng.random_range(1..=64) {
                    let at = rng.random_range(0..m.len());
                    m[at] = rng.random();
                }
            }
            2 => {
                let lie: u64 = match rng.random_range(0..3) {
                    0 => rng.random(),
                    1 => rng.random_range(0..(header_len as u64 * 2)),
                    _ => u64::MAX - rng.random_range(0..16),
                };
                m[..8].copy_from_slice(&lie.to_le_bytes());
            }
            3 => m.truncate(rng.random_range(0..m.len())),
            _ => {
                let st = safetensors::SafeTensors::deserialize(&bytes).expect("st");
                let mut meta = meta.clone();
                let key = &keys[rng.random_range(0..keys.len())];
                let value = match rng.random_range(0..4) {
                    0 => rng.random::<u64>().to_string(),
                    1 => format!("{}", rng.random_range(-1e9f64..1e9)),
                    2 => "-1".to_string(),
                    _ => "garbage".to_string(),
                };
                meta.insert(key.clone(), value);
                let views: Vec<(String, safetensors::tensor::TensorView)> =
                    st.tensors().into_iter().collect();
                m = safetensors::serialize(views, Some(meta)).expect("serialize");
            }
        }
        match LearnedModel::from_bytes(&m) {
            Ok(_) => loaded += 1,
            Err(e) => {
                assert!(!e.to_string().is_empty());
                refused += 1;
            }
        }
    }
    // Most mutants must be caught; flips inside tensor data can load.
    assert!(refused >= 150, "{refused} refused, {loaded} loaded");
}

#[test]
fn the_dataset_must_fit_the_encoder() {
    let mut ds = dataset(
        "block-s",
        CollectSize {
            contexts: 1,
            episodes_per_context: 1,
            episode_len: 5,
        },
        3,
    );
    let e = elast_learn::train(&ds, &TrainConfig::quick(), Progress::Quiet).expect_err("1 episode");
    assert!(e.to_string().contains("at least 2"), "{e}");
    ds.meta.image_size = 40;
    let e = elast_learn::train(&ds, &TrainConfig::quick(), Progress::Quiet).expect_err("size");
    assert!(e.to_string().contains("multiple of 16"), "{e}");
}

#[test]
fn the_planner_plans_on_the_learned_model() {
    let mut t = lock(&BLOCK_S);
    let mut env = make_env("block-s", None, 64).expect("env");
    // Along the middle lane, where the straight way is free: a near goal
    // (0.4 away, 4 full steps) and a far one (1.4 away).
    let z = encode_states(
        &t.model,
        env.as_mut(),
        &[[-0.7, 0.0], [-0.3, 0.0], [0.7, 0.0]],
    );
    let d = t.model.meta().latent_dim;
    let (start, near, far) = (&z[..d], &z[d..2 * d], &z[2 * d..]);
    let mut planner = elast_plan::Planner::new(elast_plan::PlannerConfig {
        n_iter: 3000,
        ..Default::default()
    })
    .expect("planner");
    let r = planner
        .solve_default(&mut t.model, start, near)
        .expect("plan");
    eprintln!(
        "near goal: exact {}, goal distance {:.2} of {:.2}, {} path nodes, {} tree nodes, {:?}; {:?}",
        r.exact,
        r.goal_distance,
        elast_plan::dist(start, near),
        r.path.len(),
        r.tree.len(),
        r.stats.elapsed,
        r.stats
    );
    // The quick model is a small one: its tree must grow and head for the
    // goal; reaching it is the full preset's job (a full block-s model
    // reaches both goals exactly).
    assert!(r.tree.len() > 500, "{} nodes", r.tree.len());
    assert!(r.goal_distance < 0.9 * elast_plan::dist(start, near));
    let r = planner
        .solve_default(&mut t.model, start, far)
        .expect("plan");
    let d0 = elast_plan::dist(start, far);
    eprintln!(
        "far goal: exact {}, goal distance {:.2} of {d0:.2} at the start, {} tree nodes",
        r.exact,
        r.goal_distance,
        r.tree.len()
    );
    assert!(r.goal_distance < d0);
}

/// The CPC-BC goal policy (stage `bc_policy`): from held-out states, its
/// first action towards a goal 3 to 8 steps later in the same trajectory
/// brings the true state closer to the goal's more often than random actions.
#[test]
fn cpc_bc_policy_moves_towards_later_goals() {
    let mut t = lock(&BLOCK_S);
    assert!(t.model.has_goal_policy());
    let bc = t
        .report
        .stages
        .iter()
        .find(|s| s.name == "bc_policy")
        .expect("bc_policy stage");
    let best = bc.best().expect("best epoch");
    eprintln!(
        "bc_policy: {} epochs in {:.1} s, validation MSE {:.4} (zero actions {:.4})",
        bc.epochs.len(),
        bc.seconds,
        best["loss"],
        best["zero_action_mse"]
    );
    assert!(best["loss"] < 0.8 * best["zero_action_mse"]);
    let (ho, z, d) = held_out_latents(&t.model);
    let mut env = make_env("block-s", None, 64).expect("env");
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut tally = Closer::default();
    let mut a = vec![0.0f32; 2];
    let last = |i: usize| {
        let e = ho.episode_starts.partition_point(|&s| s as usize <= i);
        ho.episode_starts[e] as usize - 1
    };
    for i in ho.transitions() {
        let g = i + 3 + (i % 6);
        if g > last(i) {
            continue;
        }
        let (s, sg) = (ho.state(i), ho.state(g));
        // Goals about where the agent is already say nothing about direction.
        if dist(s, sg) < 0.15 {
            continue;
        }
        t.model
            .act_goal(row(&z, i, d), row(&z, g, d), &mut a)
            .expect("act_goal");
        tally.add(env.as_mut(), &mut rng, s, sg, &a);
    }
    let ((frac, random), total) = (tally.fractions(), tally.total);
    eprintln!(
        "CPC-BC first action gets closer to a goal 3-8 steps ahead in {frac:.3} of {total} \
         held-out cases (random actions: {random:.3})"
    );
    assert!(total > 100, "{total}");
    assert!(
        frac > 0.7 && frac > random + 0.2,
        "{frac} vs random {random}"
    );
}

/// The goal policy survives the checkpoint, agrees with libtorch in the
/// kernel, and a checkpoint without it (from before the stage) still loads
/// and refuses `act_goal` clearly.
#[test]
fn cpc_bc_checkpoint_round_trips_and_old_checkpoints_load() {
    use tch::{Kind, Tensor};
    let mut t = lock(&BLOCK_S);
    let bytes = t.model.to_bytes().expect("bytes");
    let mut back = LearnedModel::from_bytes(&bytes).expect("load");
    assert!(back.has_goal_policy());
    let ho = held_out("block-s");
    let z = t
        .model
        .encode(&ho.frames[..16 * 64 * 64 * 3])
        .expect("encode");
    let d = t.model.meta().latent_dim;
    let (zs, zg) = (&z[..8 * d], &z[8 * d..]);
    let (mut aa, mut ab) = (vec![0.0f32; 16], vec![0.0f32; 16]);
    t.model.act_goal(zs, zg, &mut aa).expect("a");
    back.act_goal(zs, zg, &mut ab).expect("b");
    assert_eq!(aa, ab);
    assert!(aa.iter().all(|v| v.abs() <= 1.0));
    // Kernel against libtorch.
    let x: Vec<f32> = (0..8)
        .flat_map(|i| [row(zs, i, d), row(zg, i, d)].concat())
        .collect();
    let torch = tch::no_grad(|| {
        t.model
            .goal_policy_torch()
            .expect("torch")
            .forward1(&Tensor::from_slice(&x).view([8, 2 * d as i64]))
    });
    let tv: Vec<f32> =
        Vec::try_from(&torch.to_kind(Kind::Float).contiguous().view([-1])).expect("v");
    let max = tv
        .iter()
        .zip(&aa)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(max < 1e-5, "kernel vs libtorch {max}");
    assert!(back.act_goal(zs, &zg[..d], &mut ab).is_err());
    // An old checkpoint: the same file without the bc_policy tensors.
    let st = safetensors::SafeTensors::deserialize(&bytes).expect("st");
    let (_, h) = safetensors::SafeTensors::read_metadata(&bytes).expect("h");
    let mut meta = h.metadata().clone().unwrap_or_default();
    meta.retain(|k, _| !k.starts_with("bc_policy"));
    let views: Vec<(String, safetensors::tensor::TensorView)> = st
        .tensors()
        .into_iter()
        .filter(|(n, _)| !n.starts_with("bc_policy"))
        .collect();
    assert!(views.len() < st.len());
    let old_bytes = safetensors::serialize(views, Some(meta)).expect("serialize");
    let mut old = LearnedModel::from_bytes(&old_bytes).expect("old checkpoints load");
    assert!(!old.has_goal_policy());
    let e = old.act_goal(zs, zg, &mut ab).expect_err("no goal policy");
    eprintln!("act_goal on an old checkpoint: {e}");
    assert!(e.to_string().contains("no goal-conditioned"), "{e}");
    let mut a2 = vec![0.0f32; 16];
    old.act(zs, zg, &mut a2)
        .expect("the local policy still works");
    // A checkpoint whose goal policy is cut short is an error, not a panic.
    let st = safetensors::SafeTensors::deserialize(&bytes).expect("st");
    let views: Vec<(String, safetensors::tensor::TensorView)> = st
        .tensors()
        .into_iter()
        .filter(|(n, _)| n != "bc_policy.4.bias")
        .collect();
    let cut = safetensors::serialize(views, Some(h.metadata().clone().unwrap_or_default()))
        .expect("serialize");
    let e = LearnedModel::from_bytes(&cut).expect_err("partial goal policy");
    assert!(e.to_string().contains("bc_policy.4.bias"), "{e}");
}

#[test]
fn retraining_the_heads_keeps_the_encoder_and_refits_the_rest() {
    let (bytes, frames) = {
        let t = lock(&BLOCK_S);
        let ds = dataset("block-s", CollectSize::quick(false), 1);
        let px = 64 * 64 * 3;
        (
            t.model.to_bytes().expect("bytes"),
            ds.frames[..8 * px].to_vec(),
        )
    };
    let base = LearnedModel::from_bytes(&bytes).expect("base");
    let z_base = base.encode(&frames).expect("encode");
    let r_neigh = base.meta().thresholds.r_neigh;
    let mut cfg = TrainConfig::quick();
    cfg.seed = 7;
    let ds = dataset("block-s", CollectSize::quick(false), 1);
    let _guard = TRAINING.lock().unwrap_or_else(|e| e.into_inner());
    let mut re = elast_learn::retrain_heads(base, &ds, &cfg, Progress::Lines).expect("retrain");
    let names: Vec<&str> = re.report.stages.iter().map(|s| s.name.as_str()).collect();
    assert!(
        !names.contains(&"encoder"),
        "the encoder is not retrained: {names:?}"
    );
    assert!(
        names.contains(&"ensemble") && names.contains(&"density"),
        "{names:?}"
    );
    assert_eq!(
        re.model.encode(&frames).expect("encode"),
        z_base,
        "same encoder"
    );
    // The same latents, but seed 7 draws another train/validation split, so
    // the mean step over the training split moves a little.
    let th = re.model.meta().thresholds;
    assert!(
        (th.r_neigh - r_neigh).abs() <= 0.05 * r_neigh,
        "r_neigh comes from the same latents: {} vs {r_neigh}",
        th.r_neigh
    );
    // A new seed gives a different ensemble.
    let base = LearnedModel::from_bytes(&bytes).expect("base");
    let d = base.meta().latent_dim;
    let (mut a, mut b) = (vec![0.0; d], vec![0.0; d]);
    let (mut ua, mut ub) = (vec![0.0; 1], vec![0.0; 1]);
    let mut base = base;
    base.expand(&z_base[..d], &[0.5, -0.5], &mut a, &mut ua)
        .expect("expand");
    re.model
        .expand(&z_base[..d], &[0.5, -0.5], &mut b, &mut ub)
        .expect("expand");
    assert_ne!(a, b, "the ensemble was retrained");
    // Another env's data does not fit.
    let other = dataset("block-asym", CollectSize::quick(false), 1);
    let err = elast_learn::retrain_heads(base, &other, &cfg, Progress::Lines)
        .expect_err("block-asym data on a block-s model");
    assert!(err.to_string().contains("block"), "{err}");
    // Nor does a network shape other than the kept forward model's: the
    // checkpoint written would not load.
    let base = LearnedModel::from_bytes(&bytes).expect("base");
    let mut wide = cfg.clone();
    wide.mlp_width *= 2;
    let err = elast_learn::retrain_heads(base, &ds, &wide, Progress::Lines)
        .expect_err("wider networks on a kept forward model");
    assert!(err.to_string().contains("mlp_width"), "{err}");
}

/// The mean squared error of `model`'s ensemble chained `h` steps along the
/// recorded actions, from every `stride`-th start of `ds` with `h` steps
/// left in its episode (latents `z`, `d` wide).
fn chained_error(model: &mut LearnedModel, ds: &Dataset, z: &[f32], d: usize, h: usize) -> f64 {
    let ends: Vec<usize> = ds.episode_starts[1..].iter().map(|&e| e as usize).collect();
    let (mut sum, mut n) = (0.0f64, 0usize);
    let (mut next, mut unc) = (vec![0.0f32; d], vec![0.0f32; 1]);
    for t in (0..ds.len()).step_by(7) {
        let end = ends.iter().copied().find(|&e| e > t).unwrap_or(ds.len());
        if t + h >= end {
            continue;
        }
        let mut zc = row(z, t, d).to_vec();
        for s in 0..h {
            model
                .expand(&zc, ds.action(t + s), &mut next, &mut unc)
                .expect("expand");
            zc.copy_from_slice(&next);
        }
        sum += f64::from(dist(&zc, row(z, t + h, d))).powi(2);
        n += 1;
    }
    assert!(n > 50, "{n} starts");
    sum / n as f64
}

#[test]
fn a_rollout_loss_makes_chained_predictions_drift_less() {
    let (bytes, ds) = {
        let t = lock(&BLOCK_S);
        let ds = dataset("block-s", CollectSize::quick(false), 1);
        (t.model.to_bytes().expect("bytes"), ds)
    };
    let mut base = LearnedModel::from_bytes(&bytes).expect("base");
    let d = base.meta().latent_dim;
    let z = base.encode(&ds.frames).expect("encode");
    let mut cfg = TrainConfig::quick();
    cfg.ensemble.rollout_steps = 5;
    let _guard = TRAINING.lock().unwrap_or_else(|e| e.into_inner());
    let re = elast_learn::retrain_heads(
        LearnedModel::from_bytes(&bytes).expect("base"),
        &ds,
        &cfg,
        Progress::Lines,
    )
    .expect("retrain");
    let mut rolled = re.model;
    let one_step = chained_error(&mut base, &ds, &z, d, 5);
    let rollout = chained_error(&mut rolled, &ds, &z, d, 5);
    eprintln!("5-step chained MSE: one-step loss {one_step:.4}, rollout loss {rollout:.4}");
    assert!(rollout < one_step, "{rollout} vs {one_step}");
    // A horizon no episode holds is refused by name.
    cfg.ensemble.rollout_steps = 30;
    let base = LearnedModel::from_bytes(&bytes).expect("base");
    let err = elast_learn::retrain_heads(base, &ds, &cfg, Progress::Lines)
        .expect_err("30 steps in episodes of 25 frames");
    assert!(err.to_string().contains("rollout_steps = 30"), "{err}");
}
