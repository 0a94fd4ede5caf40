//! The Visual-BC baseline learns (not just runs): trained with the quick
//! preset on a quick block-s dataset, its held-out action error is well
//! below that of predicting no action, its actions from rendered states
//! point towards rendered goals, and its checkpoint round-trips. A tiny
//! block-param run covers the context path.

mod support;

use elast_learn::visual_bc::{VisualBcReport, VisualBcTrained};
use elast_learn::{Progress, VisualBcConfig, VisualBcModel, train_visual_bc};
use elast_sim::dataset::CollectSize;
use elast_sim::{Env, make_env};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use support::{Closer, dataset, dist};

fn render(env: &mut dyn Env, s: &[f32; 2]) -> Vec<u8> {
    let mut f = vec![0u8; 64 * 64 * 3];
    env.set_state(s).expect("valid state");
    env.render(&mut f).expect("render");
    f
}

/// Same tensors (names, shapes, bytes) and the same metadata (the header's
/// order of metadata entries is not fixed).
fn same_checkpoint(a: &[u8], b: &[u8]) {
    let (sa, sb) = (
        safetensors::SafeTensors::deserialize(a).expect("a"),
        safetensors::SafeTensors::deserialize(b).expect("b"),
    );
    let (mut na, mut nb) = (sa.names(), sb.names());
    na.sort();
    nb.sort();
    assert_eq!(na, nb);
    for n in na {
        let (x, y) = (sa.tensor(n).expect("x"), sb.tensor(n).expect("y"));
        assert_eq!(x.shape(), y.shape(), "{n}");
        assert!(x.data() == y.data(), "tensor {n} differs");
    }
    let (_, ha) = safetensors::SafeTensors::read_metadata(a).expect("ha");
    let (_, hb) = safetensors::SafeTensors::read_metadata(b).expect("hb");
    assert_eq!(ha.metadata(), hb.metadata());
}

fn summary(r: &VisualBcReport) -> String {
    format!(
        "{:.1} s, validation MSE {:.4} (zero actions {:.4}), cos {:.3}, {:.0} images/s",
        r.total_seconds, r.val_mse, r.val_zero_action_mse, r.val_cos, r.images_per_second
    )
}

#[test]
fn visual_bc_learns_goal_directed_actions_from_images() {
    elast_learn::tune_malloc();
    let ds = dataset("block-s", CollectSize::quick(false), 1);
    let cfg = VisualBcConfig::quick();
    let VisualBcTrained { mut model, report } =
        train_visual_bc(&ds, &cfg, None, Progress::Lines).expect("train");
    eprintln!("visual-bc quick on block-s: {}", summary(&report));
    assert_eq!(report.context_source, "none");
    assert_eq!(model.meta().feature_dim, 8);
    // Held-out trajectories, hindsight goals: well below predicting nothing.
    assert!(
        report.val_mse < 0.7 * report.val_zero_action_mse,
        "{} vs {}",
        report.val_mse,
        report.val_zero_action_mse
    );

    // Rendered start and goal states in one lane of the S (free straight
    // line), 0.3 to 0.8 apart: the action should point at the goal and its
    // step bring the block closer, more often than a random action does.
    let mut env = make_env("block-s", None, 64).expect("env");
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let lanes = [(-0.92f32, -0.47f32), (-0.20, 0.20), (0.47, 0.92)];
    let (mut cos_sum, mut tally) = (0.0f64, Closer::default());
    let n = 150;
    let mut a = vec![0.0f32; 2];
    let mut k = 0;
    while k < n {
        let (lo, hi) = lanes[rng.random_range(0..3)];
        let s = [rng.random_range(-0.92f32..0.92), rng.random_range(lo..hi)];
        let g = [rng.random_range(-0.92f32..0.92), rng.random_range(lo..hi)];
        if !(0.3..0.8).contains(&dist(&s, &g)) {
            continue;
        }
        k += 1;
        let (fs, fg) = (render(env.as_mut(), &s), render(env.as_mut(), &g));
        model.act(&fs, &fg, &mut a).expect("act");
        let dir = [g[0] - s[0], g[1] - s[1]];
        let na = (a[0] * a[0] + a[1] * a[1]).sqrt().max(1e-6);
        cos_sum += f64::from((a[0] * dir[0] + a[1] * dir[1]) / (na * dist(&s, &g)));
        tally.add(env.as_mut(), &mut rng, &s, &g, &a);
    }
    let cos = cos_sum / n as f64;
    let (frac, random) = tally.fractions();
    eprintln!(
        "rendered same-lane goals 0.3-0.8 away: mean cos(action, goal direction) {cos:.3}; \
         a step gets closer in {frac:.3} of {n} (random actions {random:.3})"
    );
    assert!(cos > 0.3, "{cos}");
    assert!(frac > random + 0.15, "{frac} vs {random}");

    // Checkpoint: bytes round-trip exactly, the same actions come back.
    let dir = std::env::temp_dir().join(format!("elast-visual-bc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("model.safetensors");
    model.save(&path).expect("save");
    let mut back = VisualBcModel::load(&path).expect("load");
    assert_eq!(back.meta(), model.meta());
    let bytes = std::fs::read(&path).expect("read");
    same_checkpoint(&bytes, &back.to_bytes().expect("bytes"));
    let frames = &ds.frames[..6 * 64 * 64 * 3];
    let (obs, goal) = frames.split_at(3 * 64 * 64 * 3);
    let (mut aa, mut ab) = (vec![0.0f32; 6], vec![0.0f32; 6]);
    model.act(obs, goal, &mut aa).expect("a");
    back.act(obs, goal, &mut ab).expect("b");
    assert_eq!(aa, ab);
    // Bad files and inputs are errors, not panics.
    for cut in [0, 9, bytes.len() / 2, bytes.len() - 1] {
        let e = VisualBcModel::from_bytes(&bytes[..cut]).expect_err("truncated");
        assert!(e.to_string().contains("checkpoint"), "{e}");
    }
    let st = safetensors::SafeTensors::deserialize(&bytes).expect("st");
    let (_, h) = safetensors::SafeTensors::read_metadata(&bytes).expect("h");
    let mut meta = h.metadata().clone().unwrap_or_default();
    meta.insert("elast.kind".into(), "elast-learned-model".into());
    let views: Vec<(String, safetensors::tensor::TensorView)> = st.tensors().into_iter().collect();
    let e = VisualBcModel::from_bytes(&safetensors::serialize(views, Some(meta)).expect("ser"))
        .expect_err("an ELAST checkpoint is not a Visual-BC model");
    assert!(e.to_string().contains("not a Visual-BC model"), "{e}");
    assert!(model.act(obs, &goal[..100], &mut aa).is_err());
    assert!(model.set_scene(&frames[..64 * 64 * 3]).is_err());
    std::fs::remove_dir_all(&dir).ok();
}

/// Context env: the model trains its own context autoencoder, takes the
/// code of the episode's scene, and saves and loads with it.
#[test]
fn visual_bc_runs_with_a_context() {
    elast_learn::tune_malloc();
    let ds = dataset(
        "block-param",
        CollectSize {
            contexts: 4,
            episodes_per_context: 3,
            episode_len: 10,
        },
        3,
    );
    let mut cfg = VisualBcConfig::quick();
    cfg.stage.max_epochs = 1;
    cfg.stage.batch_size = 32;
    cfg.context.extra_scenes = 60;
    cfg.context.stage.max_epochs = 2;
    let t = train_visual_bc(&ds, &cfg, None, Progress::Quiet).expect("train");
    eprintln!(
        "visual-bc on a tiny block-param set: {}",
        summary(&t.report)
    );
    assert_eq!(t.report.context_source, "trained");
    assert_eq!(t.report.stages.len(), 2);
    let mut model = t.model;
    let dc = model.meta().context_dim;
    assert_eq!(dc, cfg.context.dim);
    assert_eq!(model.context_codes().len(), 4 * dc);
    let mut env = make_env("block-param", None, 64).expect("env");
    let mut scene = vec![0u8; 64 * 64 * 3];
    env.render_scene(&mut scene).expect("scene");
    model.set_scene(&scene).expect("scene code");
    let c = model.context().to_vec();
    assert!(c.iter().all(|v| v.is_finite() && v.abs() <= 1.0));
    let frames = &ds.frames[..2 * 64 * 64 * 3];
    let (obs, goal) = frames.split_at(64 * 64 * 3);
    let mut a = vec![0.0f32; 2];
    model.act(obs, goal, &mut a).expect("act");
    let mut back = VisualBcModel::from_bytes(&model.to_bytes().expect("bytes")).expect("load");
    back.set_scene(&scene).expect("scene code");
    assert_eq!(back.context(), &c[..]);
    let mut b = vec![0.0f32; 2];
    back.act(obs, goal, &mut b).expect("act");
    assert_eq!(a, b);
    assert!(back.set_context(&c[..1]).is_err());
}
