//! HTM's networks in libtorch: the conditional VAE and the energy model.
//!
//! Images are `[B, 3, H, W]` in `[0, 1]` (BCE targets); the context image,
//! where there is one, is the scene without the agent, in the same format.
//! Every parameter and batch-norm statistic lives in the caller's
//! `VarStore`, under the names the checkpoint stores.

use tch::nn::{self, ModuleT, Path};
use tch::{Kind, Tensor};

/// LeakyReLU slope of the encoders (the authors' code: 0.1).
pub const HTM_LEAKY_SLOPE: f64 = 0.1;

/// Initial bias of the log-variance heads.
const LOGVAR_INIT: f64 = -6.0;

/// Bounds of predicted log-variances (numerical safety of `exp`).
const LOGVAR_RANGE: (f64, f64) = (-12.0, 8.0);

fn bn(p: Path, c: i64) -> nn::BatchNorm {
    nn::batch_norm2d(
        p,
        c,
        nn::BatchNormConfig {
            ws_init: nn::Init::Const(1.0),
            ..Default::default()
        },
    )
}

/// Images `u8` `[n, H, W, 3]` (as the envs render them) to `f32`
/// `[n, 3, H, W]` in `[0, 1]` (channels-last strides, oneDNN's fast layout).
pub fn unit_images(bytes: &[u8], size: usize) -> crate::error::Result<Tensor> {
    Ok(crate::common::nets::images_to_tensor(bytes, size, false)? * 0.5 + 0.5)
}

/// `[n, 3, H, W]` in `[0, 1]` back to `u8` `[n, H, W, 3]` bytes.
pub fn image_bytes(x: &Tensor) -> crate::error::Result<Vec<u8>> {
    let t = (x.detach().clamp(0.0, 1.0) * 255.0)
        .round()
        .permute([0, 2, 3, 1])
        .to_kind(Kind::Uint8)
        .contiguous()
        .view([-1]);
    Ok(Vec::<u8>::try_from(&t)?)
}

/// 4x4 stride-2 convolutions, each with batch norm and LeakyReLU(0.1), then
/// two linear heads: the mean and the log-variance of a Gaussian.
#[derive(Debug)]
pub struct ConvGaussian {
    convs: Vec<(nn::Conv2D, nn::BatchNorm)>,
    mean: nn::Linear,
    logvar: nn::Linear,
}

impl ConvGaussian {
    /// The encoder of observations under `p / "encoder"`: the image, with
    /// the context image stacked on its channels where there is one.
    pub fn observation(
        p: &Path,
        channels: &[usize],
        image_size: usize,
        latent: usize,
        context: bool,
    ) -> Self {
        let in_ch = if context { 6 } else { 3 };
        ConvGaussian::new(&(p / "encoder"), in_ch, channels, image_size, latent)
    }

    /// `in_channels` (3, or 6 with a context image) at `image_size` pixels.
    pub fn new(
        p: &Path,
        in_channels: usize,
        channels: &[usize],
        image_size: usize,
        latent: usize,
    ) -> Self {
        let cfg = nn::ConvConfig {
            stride: 2,
            padding: 1,
            ..Default::default()
        };
        let mut convs = Vec::new();
        let mut cin = in_channels as i64;
        for (i, &c) in channels.iter().enumerate() {
            let c = c as i64;
            convs.push((
                nn::conv2d(p / format!("conv{i}"), cin, c, 4, cfg),
                bn(p / format!("bn{i}"), c),
            ));
            cin = c;
        }
        let side = (image_size >> channels.len()) as i64;
        let flat = cin * side * side;
        let mean = nn::linear(p / "mean", flat, latent as i64, Default::default());
        // Log-variances start at -6 (std 0.05): the latent carries the image
        // from the first step instead of drowning it in unit noise.
        let logvar = nn::linear(
            p / "logvar",
            flat,
            latent as i64,
            nn::LinearConfig {
                bs_init: Some(nn::Init::Const(LOGVAR_INIT)),
                ..Default::default()
            },
        );
        ConvGaussian {
            convs,
            mean,
            logvar,
        }
    }

    /// `(mean, log-variance)`, each `[B, latent]`.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> (Tensor, Tensor) {
        let mut h = x.shallow_clone();
        for (conv, norm) in &self.convs {
            h = norm
                .forward_t(&h.apply(conv), train)
                .leaky_relu_with_slope(HTM_LEAKY_SLOPE);
        }
        let h = h.flatten(1, -1);
        let logvar = h.apply(&self.logvar).clamp(LOGVAR_RANGE.0, LOGVAR_RANGE.1);
        (h.apply(&self.mean), logvar)
    }
}

/// Small extension: LeakyReLU with a slope (tch's `leaky_relu` has 0.01).
trait LeakyExt {
    fn leaky_relu_with_slope(&self, slope: f64) -> Tensor;
}

impl LeakyExt for Tensor {
    /// `slope * x + (1 - slope) * relu(x)`: on the 2-core machine 1.3x
    /// faster through backward than `max(x, slope * x)`.
    fn leaky_relu_with_slope(&self, slope: f64) -> Tensor {
        self * slope + self.relu() * (1.0 - slope)
    }
}

/// A linear layer to the smallest feature map, then 4x4 stride-2 transposed
/// convolutions (batch norm and ReLU between them) to image logits, plus a
/// learned per-pixel logit bias.
///
/// The bias starts at the logit of the mean training image
/// ([`Decoder::set_pixel_bias`]): the static scene is then right from the
/// first step and the gradient goes to what varies, the agent. Without it
/// the decoder spends most of the quick preset learning the background, and
/// the KL term has pushed `q` onto the prior before the agent matters.
#[derive(Debug)]
pub struct Decoder {
    fc: nn::Linear,
    ups: Vec<(Option<nn::BatchNorm>, nn::ConvTranspose2D)>,
    pixel_bias: Tensor,
    c0: i64,
    side: i64,
}

impl Decoder {
    /// Mirrors `channels` of the encoder back to 3 output channels.
    pub fn new(p: &Path, channels: &[usize], image_size: usize, latent: usize) -> Self {
        let side = (image_size >> channels.len()) as i64;
        let mut chans: Vec<i64> = channels.iter().rev().map(|&c| c as i64).collect();
        chans.push(3);
        let c0 = chans[0];
        let fc = nn::linear(
            p / "fc",
            latent as i64,
            c0 * side * side,
            Default::default(),
        );
        let cfg = nn::ConvTransposeConfig {
            stride: 2,
            padding: 1,
            ..Default::default()
        };
        let ups = chans
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                let norm = (i > 0).then(|| bn(p / format!("bn{i}"), w[0]));
                (
                    norm,
                    nn::conv_transpose2d(p / format!("up{i}"), w[0], w[1], 4, cfg),
                )
            })
            .collect();
        let s = image_size as i64;
        let pixel_bias = p.var("pixel_bias", &[1, 3, s, s], nn::Init::Const(0.0));
        Decoder {
            fc,
            ups,
            pixel_bias,
            c0,
            side,
        }
    }

    /// Sets the per-pixel bias to the logit of `mean` `[1, 3, H, W]` (in
    /// `[0, 1]`, clamped to `[0.01, 0.99]`).
    pub fn set_pixel_bias(&self, mean: &Tensor) {
        tch::no_grad(|| {
            let m = mean.clamp(0.01, 0.99);
            let logit = (&m / (m.ones_like() - &m)).log();
            self.pixel_bias.shallow_clone().copy_(&logit);
        });
    }

    /// Image logits `[B, 3, H, W]` (the image is their sigmoid).
    pub fn forward_t(&self, z: &Tensor, train: bool) -> Tensor {
        let mut h = z.apply(&self.fc).view([-1, self.c0, self.side, self.side]);
        for (norm, up) in &self.ups {
            if let Some(norm) = norm {
                h = norm.forward_t(&h, train).relu();
            }
            h = h.apply(up);
        }
        h + &self.pixel_bias
    }
}

/// The losses of one CVAE batch (means over the batch).
pub struct CvaeLoss {
    /// `bce + beta * kl`.
    pub loss: Tensor,
    /// Summed binary cross-entropy per image.
    pub bce: Tensor,
    /// `KL(q(z|x,c) || p(z|c))` per image.
    pub kl: Tensor,
}

/// What both of HTM's image networks (the CVAE and the energy model) are
/// built from, so that the two are always made to the same shape.
#[derive(Clone, Copy, Debug)]
pub struct ImageNetDims<'a> {
    /// Encoder conv channels.
    pub channels: &'a [usize],
    /// Image side in pixels.
    pub image_size: usize,
    /// Latent width.
    pub latent: usize,
    /// A context image is stacked on the observation.
    pub context: bool,
}

impl ImageNetDims<'_> {
    /// The observation encoder under `p`.
    fn encoder(&self, p: &Path) -> ConvGaussian {
        ConvGaussian::observation(p, self.channels, self.image_size, self.latent, self.context)
    }
}

/// The conditional VAE.
#[derive(Debug)]
pub struct Cvae {
    /// `q(z | x, c)`.
    pub encoder: ConvGaussian,
    /// `p(z | c)`; `None`: the unit Gaussian (envs without context).
    pub prior: Option<ConvGaussian>,
    /// `p(x | z)`.
    pub decoder: Decoder,
    latent: usize,
}

impl Cvae {
    /// Under `p` (`encoder`, `prior`, `decoder`).
    pub fn new(p: &Path, dims: ImageNetDims<'_>) -> Self {
        let ImageNetDims {
            channels,
            image_size,
            latent,
            context,
        } = dims;
        Cvae {
            encoder: dims.encoder(p),
            prior: context
                .then(|| ConvGaussian::new(&(p / "prior"), 3, channels, image_size, latent)),
            decoder: Decoder::new(&(p / "decoder"), channels, image_size, latent),
            latent,
        }
    }

    /// Latent width.
    pub fn latent_dim(&self) -> usize {
        self.latent
    }

    /// Whether the model conditions on a context image.
    pub fn has_context(&self) -> bool {
        self.prior.is_some()
    }

    /// `q(z | x, c)`: `(mean, log-variance)`.
    pub fn posterior(&self, x: &Tensor, c: Option<&Tensor>, train: bool) -> (Tensor, Tensor) {
        self.encoder.forward_t(&with_context(x, c), train)
    }

    /// `p(z | c)` for context images `c` `[B, 3, H, W]`; the unit Gaussian
    /// (`[batch, latent]` zeros) without context.
    pub fn prior_of(&self, c: Option<&Tensor>, batch: i64, train: bool) -> (Tensor, Tensor) {
        match (&self.prior, c) {
            (Some(p), Some(c)) => p.forward_t(c, train),
            _ => {
                let z = Tensor::zeros([batch, self.latent as i64], (Kind::Float, tch::Device::Cpu));
                (z.shallow_clone(), z)
            }
        }
    }

    /// Summed BCE + `beta` KL of images `x` (context images `c`), with the
    /// reparameterisation noise `eps` `[B, latent]`.
    pub fn loss(
        &self,
        x: &Tensor,
        c: Option<&Tensor>,
        eps: &Tensor,
        beta: f64,
        train: bool,
    ) -> CvaeLoss {
        let b = x.size()[0];
        let (mu, logvar) = self.posterior(x, c, train);
        let (mu_p, logvar_p) = self.prior_of(c, b, train);
        let z = &mu + (&logvar * 0.5).exp() * eps;
        let logits = self.decoder.forward_t(&z, train);
        let bce = logits
            .binary_cross_entropy_with_logits::<Tensor>(x, None, None, tch::Reduction::None)
            .sum_dim_intlist([1i64, 2, 3].as_slice(), false, Kind::Float)
            .mean(Kind::Float);
        // KL(N(mu, s^2) || N(mu_p, s_p^2)) summed over dims.
        let kl = ((&logvar_p - &logvar) + (logvar.exp() + (&mu - &mu_p).square()) / logvar_p.exp()
            - 1.0)
            .sum_dim_intlist(-1, false, Kind::Float)
            .mean(Kind::Float)
            * 0.5;
        let loss = &bce + &kl * beta;
        CvaeLoss { loss, bce, kl }
    }

    /// Decoded posterior means (eval mode): the reconstructions the energy
    /// model sees in place of observations.
    pub fn reconstruct(&self, x: &Tensor, c: Option<&Tensor>) -> Tensor {
        let (mu, _) = self.posterior(x, c, false);
        self.decoder.forward_t(&mu, false).sigmoid()
    }

    /// Decoded samples of the prior (eval mode): `eps` `[n, latent]` standard
    /// normal noise, `c` one context image `[1, 3, H, W]` (or `None`).
    pub fn sample(&self, c: Option<&Tensor>, eps: &Tensor) -> Tensor {
        let n = eps.size()[0];
        let (mu, logvar) = self.prior_of(c, 1, false);
        let z = mu.expand([n, self.latent as i64], false)
            + (logvar * 0.5).exp().expand([n, self.latent as i64], false) * eps;
        self.decoder.forward_t(&z, false).sigmoid()
    }
}

/// `x` with the context image as three more channels (unchanged without).
pub fn with_context(x: &Tensor, c: Option<&Tensor>) -> Tensor {
    match c {
        Some(c) => Tensor::cat(&[x.shallow_clone(), c.expand_as(x)], 1),
        None => x.shallow_clone(),
    }
}

/// The energy model: a copy of the CVAE's encoder design (its mean head is
/// the embedding `z`) and the bilinear score `f(o, o') = z'^T W z`.
#[derive(Debug)]
pub struct Energy {
    /// Embedding network (same design and inputs as `q(z | x, c)`).
    pub encoder: ConvGaussian,
    /// `W` `[latent, latent]`.
    pub w: Tensor,
}

impl Energy {
    /// Under `p` (`encoder`, `w`).
    pub fn new(p: &Path, dims: ImageNetDims<'_>) -> Self {
        let encoder = dims.encoder(p);
        let d = dims.latent as i64;
        let w = p.var("w", &[d, d], nn::Init::Const(0.0));
        tch::no_grad(|| {
            w.shallow_clone()
                .copy_(&(Tensor::eye(d, (Kind::Float, tch::Device::Cpu)) * 0.1));
        });
        Energy { encoder, w }
    }

    /// Embeddings `[B, latent]` of images (context images `c`).
    pub fn embed(&self, x: &Tensor, c: Option<&Tensor>, train: bool) -> Tensor {
        self.encoder.forward_t(&with_context(x, c), train).0
    }

    /// `f(o_i, o'_i)` for rows of `z` and `z_next`: `[B]`.
    pub fn score_pairs(&self, z: &Tensor, z_next: &Tensor) -> Tensor {
        (z.matmul(&self.w.tr()) * z_next).sum_dim_intlist(-1, false, Kind::Float)
    }

    /// `S[i, j] = f(from_i, to_j)`: `[n, m]`, one batched bilinear product.
    pub fn score_matrix(&self, from: &Tensor, to: &Tensor) -> Tensor {
        from.matmul(&self.w.tr()).matmul(&to.tr())
    }
}
