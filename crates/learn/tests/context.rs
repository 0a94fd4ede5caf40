//! The context path (block-param): the autoencoder's code captures the
//! scene, and the whole pipeline trains, saves and loads with a context.

use elast_learn::{LearnedModel, Progress, TrainConfig};
use elast_plan::LatentModel;
use elast_sim::dataset::{CollectSize, CollectSpec, collect};
use elast_sim::make_env;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A small block-param dataset: `contexts` contexts of 4 episodes of 20 steps.
fn block_param_data(contexts: usize, seed: u64) -> elast_sim::dataset::Dataset {
    collect(
        &CollectSpec {
            world: &elast_sim::World::builtin("block-param").unwrap(),
            resolution: 64,
            size: CollectSize {
                contexts,
                episodes_per_context: 4,
                episode_len: 20,
            },
            seed,
        },
        &|_| {},
    )
    .expect("collect")
}

#[test]
fn context_pipeline_learns_the_scene() {
    elast_learn::tune_malloc();
    let ds = block_param_data(10, 2);
    let mut cfg = TrainConfig::quick();
    // The encoder's learning is tested on block-s; here it only has to run.
    cfg.encoder.stage.max_epochs = 2;
    // One-context InfoNCE batches: a context here holds about 70 training
    // transitions, fewer than the preset's batch of 128.
    cfg.encoder.stage.batch_size = 32;
    cfg.ensemble.stage.max_epochs = 5;
    cfg.density.stage.max_epochs = 5;
    cfg.policy.stage.max_epochs = 5;
    cfg.context.extra_scenes = 600;
    cfg.context.stage.max_epochs = 25;
    let t = std::time::Instant::now();
    let trained = elast_learn::train(&ds, &cfg, Progress::Lines).expect("train");
    eprintln!("trained in {:.1} s", t.elapsed().as_secs_f64());
    let mut model = trained.model;
    assert_eq!(model.meta().context_dim, cfg.context.dim);
    assert_eq!(model.context_codes().len(), 10 * cfg.context.dim);

    // Scenes never seen: code distance should follow the distance of the
    // true wall parameters (each scaled by its range).
    let mut env = make_env("block-param", None, 64).expect("env");
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let mut scene = vec![0u8; 64 * 64 * 3];
    let (mut codes, mut params, mut scenes) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..120 {
        env.sample_context(&mut rng);
        env.render_scene(&mut scene).expect("scene");
        codes.push(model.scene_code(&scene).expect("code"));
        scenes.push(scene.clone());
        let p = env.context();
        params.push([p[0] / 0.4, p[1] / 0.8, p[2] / 0.6]);
    }
    let (mut dc, mut dp) = (Vec::new(), Vec::new());
    for i in 0..60 {
        let (a, b) = (2 * i, 2 * i + 1);
        dc.push(f64::from(elast_plan::dist(&codes[a], &codes[b])));
        dp.push(f64::from(elast_plan::dist(&params[a], &params[b])));
    }
    let rho = elast_learn::stats::spearman(&dp, &dc);
    // Reconstructions from the code against the best code-free guess (the
    // mean of these scenes): the code must carry most of what varies.
    let px = scene.len();
    let mean: Vec<f64> = (0..px)
        .map(|i| scenes.iter().map(|s| f64::from(s[i])).sum::<f64>() / scenes.len() as f64)
        .collect();
    let (mut err_code, mut err_mean) = (0.0, 0.0);
    for s in &scenes {
        let r = model.reconstruct_scene(s).expect("reconstruct");
        for i in 0..px {
            err_code += (f64::from(r[i]) - f64::from(s[i])).powi(2);
            err_mean += (mean[i] - f64::from(s[i])).powi(2);
        }
    }
    let ratio = err_code / err_mean;
    eprintln!(
        "new scenes: reconstruction error {ratio:.3} of the mean scene's; \
         Spearman(wall parameter distance, code distance) over 60 pairs {rho:.3}"
    );
    assert!(ratio < 0.3, "{ratio}");
    assert!(rho > 0.4, "{rho}");

    // With a context: save, load, same codes and predictions.
    let path = std::env::temp_dir().join(format!(
        "elast-learn-ctx-{}.safetensors",
        std::process::id()
    ));
    model.set_scene(&scene).expect("scene");
    model.save(&path).expect("save");
    let mut back = LearnedModel::load_for(&path, "block-param", 64).expect("load");
    back.set_scene(&scene).expect("scene");
    assert_eq!(back.context(), model.context());
    let frames = &ds.frames[..4 * 64 * 64 * 3];
    let (za, zb) = (
        model.encode(frames).expect("a"),
        back.encode(frames).expect("b"),
    );
    assert_eq!(za, zb);
    let d = model.meta().latent_dim;
    let (mut pa, mut pb) = (vec![0.0; 3], vec![0.0; 3]);
    model
        .log_density(&za[..3 * d], &za[d..], &mut pa)
        .expect("psi");
    back.log_density(&zb[..3 * d], &zb[d..], &mut pb)
        .expect("psi");
    assert_eq!(pa, pb);
    assert!(back.set_context(&[0.0; 3]).is_err());
    std::fs::remove_file(&path).ok();

    // Retraining the heads keeps the context autoencoder: on the model's
    // own data it keeps the stored codes; on a dataset of other and more
    // contexts each code is the kept autoencoder's code of that scene.
    let bytes = model.to_bytes().expect("bytes");
    let mut quick = cfg.clone();
    quick.ensemble.stage.max_epochs = 1;
    quick.density.stage.max_epochs = 1;
    quick.policy.stage.max_epochs = 1;
    quick.bc_policy.max_epochs = 1;
    let base = || LearnedModel::from_bytes(&bytes).expect("base");
    let same = elast_learn::retrain_heads(base(), &ds, &quick, Progress::Lines).expect("same data");
    assert_eq!(same.model.context_codes(), model.context_codes());
    let more = block_param_data(14, 9);
    let re = elast_learn::retrain_heads(base(), &more, &quick, Progress::Lines).expect("more data");
    let dim = cfg.context.dim;
    let codes = re.model.context_codes();
    assert_eq!(codes.len(), 14 * dim);
    let px = 64 * 64 * 3;
    for (k, scene) in more.context_images.chunks(px).enumerate() {
        let want = model.scene_code(scene).expect("code");
        let got = &codes[k * dim..(k + 1) * dim];
        let gap = elast_plan::dist(got, &want);
        assert!(gap < 1e-3, "context {k}: code {gap} from the scene's");
    }
}

/// The per-context offset of the latents, against their spread within a
/// context: mean over contexts of `|mean_c z|^2`, divided by the mean
/// within-context variance (summed over dimensions).
fn context_offset_ratio(model: &mut LearnedModel, ds: &elast_sim::dataset::Dataset) -> f64 {
    let dc = model.meta().context_dim;
    let px = ds.meta.image_size * ds.meta.image_size * 3;
    let codes = model.context_codes().to_vec();
    let (mut offset, mut spread, mut n) = (0.0, 0.0, 0.0);
    for (c, code) in codes.chunks(dc).enumerate() {
        let frames: Vec<u8> = (0..ds.context_id.len())
            .filter(|&t| ds.context_id[t] == c as i64)
            .flat_map(|t| ds.frames[t * px..(t + 1) * px].iter().copied())
            .collect();
        model.set_context(code).expect("context");
        let z = model.encode(&frames).expect("encode");
        let d = model.meta().latent_dim;
        let rows = z.len() / d;
        let mean: Vec<f64> = (0..d)
            .map(|j| (0..rows).map(|r| f64::from(z[r * d + j])).sum::<f64>() / rows as f64)
            .collect();
        offset += mean.iter().map(|m| m * m).sum::<f64>();
        spread += (0..rows)
            .map(|r| {
                (0..d)
                    .map(|j| (f64::from(z[r * d + j]) - mean[j]).powi(2))
                    .sum::<f64>()
            })
            .sum::<f64>()
            / rows as f64;
        n += 1.0;
    }
    (offset / n) / (spread / n)
}

#[test]
fn centring_pulls_every_contexts_latents_to_the_origin() {
    elast_learn::tune_malloc();
    let ds = block_param_data(6, 5);
    let mut ratios = Vec::new();
    for weight in [0.0, 1.0] {
        let mut cfg = TrainConfig::quick();
        cfg.encoder.stage.max_epochs = 4;
        cfg.encoder.stage.batch_size = 32;
        cfg.encoder.centre_weight = weight;
        cfg.ensemble.stage.max_epochs = 1;
        cfg.density.stage.max_epochs = 1;
        cfg.policy.stage.max_epochs = 1;
        cfg.bc_policy.max_epochs = 1;
        cfg.context.extra_scenes = 100;
        cfg.context.stage.max_epochs = 5;
        let mut model = elast_learn::train(&ds, &cfg, Progress::Lines)
            .expect("train")
            .model;
        ratios.push(context_offset_ratio(&mut model, &ds));
    }
    eprintln!(
        "context offset / within-context variance: {:.3} without centring, {:.3} with",
        ratios[0], ratios[1]
    );
    // Measured: 7.9 without, 0.075 with (this VM, AMD EPYC).
    assert!(ratios[1] < 0.5 * ratios[0], "{ratios:?}");
}
