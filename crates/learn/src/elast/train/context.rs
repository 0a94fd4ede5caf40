//! The context autoencoder (context envs): one code per scene.

use elast_sim::dataset::Dataset;
use rand::seq::SliceRandom;
use tch::nn::VarStore;
use tch::{Device, Tensor};

use crate::common::data;
use crate::common::metrics::{metrics, scalar};
use crate::common::nets::{ContextAe, images_to_tensor};
use crate::common::seed::{ElastStream, SCENE_SALT, stream, torch_seed};
use crate::common::stage::{Restore, Stage, StageReport, batches, run_shuffled, train_batches};
use crate::elast::config::TrainConfig;
use crate::error::{LearnError, Result};
use crate::progress::Progress;

/// Scene images for the context autoencoder: the dataset's, plus freshly
/// rendered scenes of newly drawn contexts where the env can be rebuilt.
fn context_images(ds: &Dataset, cfg: &TrainConfig) -> Result<Vec<u8>> {
    let mut images = ds.context_images.clone();
    if cfg.context.extra_scenes == 0 {
        return Ok(images);
    }
    let Ok(mut env) = crate::common::data::env_for(&ds.meta) else {
        return Ok(images);
    };
    let px = ds.meta.image_size * ds.meta.image_size * 3;
    let mut buf = vec![0u8; px];
    // A stream of its own, so that the scenes never repeat the dataset's
    // contexts' draws (the dataset seeds its own streams).
    let mut rng = stream(cfg.seed ^ SCENE_SALT, ElastStream::ContextScenes);
    for _ in 0..cfg.context.extra_scenes {
        env.sample_context(&mut rng);
        env.render_scene(&mut buf)?;
        images.extend_from_slice(&buf);
    }
    Ok(images)
}

/// Trains the context autoencoder on the dataset's scene images (plus
/// `cfg.context.extra_scenes` freshly rendered ones); returns it with the
/// codes of the dataset's contexts (`[C, dim]`).
pub fn train_context(
    ds: &Dataset,
    cfg: &TrainConfig,
    progress: Progress,
) -> Result<(ContextAe, Tensor, StageReport)> {
    let size = ds.meta.image_size;
    let images = context_images(ds, cfg)?;
    let x_all = images_to_tensor(&images, size, true)?;
    let n = x_all.size()[0] as usize;
    let mut order: Vec<usize> = (0..n).collect();
    let mut rng = stream(cfg.seed, ElastStream::ContextAe);
    order.shuffle(&mut rng);
    let n_val = (n / 10).max(1).min(n.saturating_sub(1));
    if n < 2 {
        return Err(LearnError::Data(
            "the context autoencoder needs at least 2 scene images".into(),
        ));
    }
    let val_idx = data::index_tensor(&order[..n_val]);
    let mut train_idx: Vec<usize> = order[n_val..].to_vec();
    torch_seed(cfg.seed, ElastStream::ContextAe);
    let vs = VarStore::new(Device::Cpu);
    let mut ae = ContextAe::new(&(vs.root() / "context_ae"), size, cfg.context.dim)?;
    let x_train = x_all.index_select(0, &data::index_tensor(&train_idx));
    ae.set_mean(&x_train);
    ae.spread_codes(&x_train.narrow(0, 0, x_train.size()[0].min(512)));
    drop(x_train);
    let st = &cfg.context.stage;
    let steps = batches(&train_idx, st.batch_size).len();
    let x_val = x_all.index_select(0, &val_idx);
    let report = run_shuffled(
        Stage::new("context_ae", st, steps, Restore::Trainable, &vs, progress),
        (&mut train_idx, &mut rng),
        |opt, bar, train_idx, _| {
            train_batches(opt, bar, batches(train_idx, st.batch_size), |b| {
                let x = x_all.index_select(0, &data::index_tensor(b));
                let loss = ae.reconstruction_loss(&x);
                let l = scalar(&loss);
                Ok((loss, vec![("loss", l)]))
            })
        },
        |_| {
            Ok(metrics(&[(
                "loss",
                scalar(&ae.reconstruction_loss(&x_val)),
            )]))
        },
    )?;
    let px = size * size * 3;
    let n_ctx = ds.context_images.len() / px;
    let codes = tch::no_grad(|| ae.encode(&x_all.narrow(0, 0, n_ctx as i64)));
    Ok((ae, codes.detach(), report))
}
