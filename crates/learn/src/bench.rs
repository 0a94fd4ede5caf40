//! Throughput of the encoder's training step (SPEC §8: image pairs per
//! second at batch 128, against PyTorch on the same CPU), and of HTM's CVAE
//! step (the baseline's costliest stage).

use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::{self, OptimizerConfig, VarStore};
use tch::{Device, Kind, Tensor};

use crate::common::nets::{Encoder, MlpNet, OutAct, images_to_tensor};
use crate::elast::config::Precision;
use crate::elast::train::infonce;
use crate::error::Result;

/// One measurement.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StepBench {
    /// Arithmetic.
    pub precision: Precision,
    /// Pairs per step.
    pub batch: usize,
    /// Latent width.
    pub latent_dim: usize,
    /// Seconds of each timed step.
    pub step_seconds: Vec<f64>,
    /// `batch / median step time`.
    pub pairs_per_second_median: f64,
    /// libtorch intra-op threads.
    pub threads: i32,
}

/// Times `steps` full training steps of Eq. 1 (channels-last images, as
/// training uses them) (image bytes to tensors, the
/// encoder on `2 * batch` images, forward model, InfoNCE + MSE, backward,
/// Adam) after `warmup` untimed ones, on random 64x64 images.
pub fn encoder_step(
    precision: Precision,
    batch: usize,
    latent_dim: usize,
    warmup: usize,
    steps: usize,
) -> Result<StepBench> {
    encoder_step_layout(precision, true, batch, latent_dim, warmup, steps)
}

/// As [`encoder_step`], choosing the images' memory layout (channels-last
/// or contiguous NCHW) independently of the precision.
pub fn encoder_step_layout(
    precision: Precision,
    channels_last: bool,
    batch: usize,
    latent_dim: usize,
    warmup: usize,
    steps: usize,
) -> Result<StepBench> {
    let size = 64usize;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let px = size * size * 3;
    let n_frames = 4 * batch;
    let frames: Vec<u8> = (0..n_frames * px).map(|_| rng.random::<u8>()).collect();
    let actions = Tensor::rand([batch as i64, 2], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
    tch::manual_seed(7);
    let vs = VarStore::new(Device::Cpu);
    let enc = Encoder::new(&(vs.root() / "encoder"), size, latent_dim, 0)?;
    let hf = MlpNet::new(
        &(vs.root() / "forward"),
        1,
        &[latent_dim + 2, 64, 64, 64, 64, latent_dim],
        OutAct::Identity,
    );
    let mut opt = nn::Adam::default().build(&vs, 1e-4)?;
    let mut times = Vec::with_capacity(steps);
    for s in 0..warmup + steps {
        let t = Instant::now();
        // Two disjoint windows of the frame pool, as a batch gather would.
        let start = (s % 2) * 2 * batch;
        let bytes = &frames[start * px..(start + 2 * batch) * px];
        let x = images_to_tensor(bytes, size, !channels_last)?;
        let z = enc.forward(&x, None, precision);
        let b = batch as i64;
        let (z0, z1) = (z.narrow(0, 0, b), z.narrow(0, b, b));
        let pred = &z0
            + hf.forward1(&Tensor::cat(
                &[z0.shallow_clone(), actions.shallow_clone()],
                1,
            ));
        let (nce, _) = infonce(&pred, &z1);
        let mse = (&pred - &z1)
            .square()
            .sum_dim_intlist(-1, false, Kind::Float)
            .mean(Kind::Float);
        opt.backward_step(&(nce + mse));
        if s >= warmup {
            times.push(t.elapsed().as_secs_f64());
        }
    }
    let med = crate::stats::median(&times);
    Ok(StepBench {
        precision,
        batch,
        latent_dim,
        step_seconds: times,
        pairs_per_second_median: if med > 0.0 { batch as f64 / med } else { 0.0 },
        threads: tch::get_num_threads(),
    })
}

/// Times `steps` CVAE training steps of HTM's full preset (batch `batch`,
/// latent 100, channels 16-256, no context; images to tensors, encoder,
/// decoder, BCE + KL, backward, Adam) after `warmup` untimed ones, on random
/// 64x64 images, in f32. `pairs_per_second_median` counts images here.
pub fn htm_cvae_step(batch: usize, warmup: usize, steps: usize) -> Result<StepBench> {
    use crate::htm::HtmConfig;
    use crate::htm::nets::{Cvae, ImageNetDims, unit_images};
    let size = 64usize;
    let cfg = HtmConfig::full();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let px = size * size * 3;
    let frames: Vec<u8> = (0..2 * batch * px).map(|_| rng.random::<u8>()).collect();
    tch::manual_seed(7);
    let vs = VarStore::new(Device::Cpu);
    let dims = ImageNetDims {
        channels: &cfg.channels,
        image_size: size,
        latent: cfg.latent_dim,
        context: false,
    };
    let cvae = Cvae::new(&(vs.root() / "cvae"), dims);
    let mut opt = nn::Adam::default().build(&vs, 1e-3)?;
    let mut times = Vec::with_capacity(steps);
    for s in 0..warmup + steps {
        let t = Instant::now();
        let start = (s % 2) * batch;
        let x = unit_images(&frames[start * px..(start + batch) * px], size)?;
        let eps = Tensor::randn(
            [batch as i64, cfg.latent_dim as i64],
            (Kind::Float, Device::Cpu),
        );
        let loss = cvae.loss(&x, None, &eps, cfg.beta, true);
        opt.backward_step(&loss.loss);
        if s >= warmup {
            times.push(t.elapsed().as_secs_f64());
        }
    }
    let med = crate::stats::median(&times);
    Ok(StepBench {
        precision: Precision::Fp32,
        batch,
        latent_dim: cfg.latent_dim,
        step_seconds: times,
        pairs_per_second_median: if med > 0.0 { batch as f64 / med } else { 0.0 },
        threads: tch::get_num_threads(),
    })
}
