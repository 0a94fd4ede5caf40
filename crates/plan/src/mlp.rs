//! A small, framework-free, batched dense-MLP inference kernel (f32).
//!
//! The planner evaluates a handful of tiny networks (widths of 64) hundreds of
//! thousands of times per query, in batches of a few to a few hundred rows. A
//! tensor framework spends more time dispatching than computing at that size;
//! this kernel spends nearly all of it in fused multiply-adds.
//!
//! # Layout
//!
//! Weights come in PyTorch `nn.Linear` layout (`weight: [out, in]`,
//! `bias: [out]`) and are transposed at load time to `[in, out_pad]`, where
//! `out_pad` is `out` rounded up to a multiple of 8 and padded with zeros.
//! A layer then computes a block of `R` batch rows by `C` output columns with
//! `R x C` accumulators that stay in vector registers while the loop runs over
//! the inputs: each step loads one row segment of the weights and broadcasts one
//! input value per batch row. The block sizes are picked per instruction set:
//! AVX-512 (4 rows x 64 columns, 16 zmm accumulators) and AVX2+FMA (4 x 16)
//! are hand-written with `std::arch` intrinsics, chosen at run time by CPU
//! feature detection; the portable path (3 x 8) is plain Rust over
//! fixed-size arrays that the compiler vectorises for the target's baseline.
//! On the development machine (Xeon, AVX-512) a 4 x 64 network runs at about
//! 130 GFLOP/s on one core from 16 rows up.
//!
//! Layers with fewer than 8 outputs (a density's scalar log-density, a policy's
//! 2 actions) are instead computed as dot products over a `[out, in]` layout, so
//! that they do not pay for 8 padded columns.
//!
//! # Numerics
//!
//! Every output of a wide layer is `bias + sum_i x_i w_i` accumulated in input
//! order; a narrow layer accumulates 16 partial sums and adds them in a fixed
//! tree. Each term is a fused multiply-add on machines that have FMA (AVX2+FMA
//! and AVX-512 give bit-identical results) and a separate multiply and add on
//! the portable path. Results are deterministic on a given machine; the portable path may
//! differ from the FMA paths in the last bits.
//!
//! # Files
//!
//! Networks are stored in safetensors files as `{prefix}.{i}.weight` (`[out,
//! in]`) and `{prefix}.{i}.bias` (`[out]`), `i` increasing along the network;
//! any increasing indices are accepted, so a PyTorch `nn.Sequential` whose
//! linear layers sit at 0, 2, 4, ... loads as it is. Activations are not
//! weights: they are stored in the file's metadata under
//! `{prefix}.activations` (comma separated, one per layer, e.g.
//! `leaky_relu:0.01,leaky_relu:0.01,identity`); a file without that key loads
//! with LeakyReLU(0.01) on hidden layers and identity on the output.

use std::borrow::Cow;
use std::collections::HashMap;
use std::fmt;
use std::path::Path;
use std::str::FromStr;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};

/// Activation applied after a linear layer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// `y = x`.
    Identity,
    /// `y = tanh(x)`.
    Tanh,
    /// `y = x` for `x >= 0`, `slope * x` otherwise (PyTorch's default slope is 0.01).
    LeakyRelu {
        /// Slope for negative inputs.
        slope: f32,
    },
}

impl Activation {
    /// LeakyReLU with PyTorch's default slope of 0.01.
    pub const LEAKY_RELU: Activation = Activation::LeakyRelu { slope: 0.01 };

    #[inline(always)]
    fn apply(self, v: f32) -> f32 {
        match self {
            Activation::Identity => v,
            Activation::Tanh => v.tanh(),
            Activation::LeakyRelu { slope } => {
                if v < 0.0 {
                    v * slope
                } else {
                    v
                }
            }
        }
    }
}

impl fmt::Display for Activation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Activation::Identity => f.write_str("identity"),
            Activation::Tanh => f.write_str("tanh"),
            Activation::LeakyRelu { slope } => write!(f, "leaky_relu:{slope}"),
        }
    }
}

impl FromStr for Activation {
    type Err = MlpError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        let bad = || MlpError::BadActivation(s.to_string());
        match s {
            "identity" | "linear" => Ok(Activation::Identity),
            "tanh" => Ok(Activation::Tanh),
            "leaky_relu" => Ok(Activation::LEAKY_RELU),
            _ => {
                let slope = s.strip_prefix("leaky_relu:").ok_or_else(bad)?;
                let slope: f32 = slope.trim().parse().map_err(|_| bad())?;
                if !slope.is_finite() {
                    return Err(bad());
                }
                Ok(Activation::LeakyRelu { slope })
            }
        }
    }
}

/// Errors of the MLP kernel and its file format.
#[derive(Debug, thiserror::Error)]
pub enum MlpError {
    /// An MLP needs at least one layer.
    #[error("an MLP needs at least one layer (got dims {0:?})")]
    NoLayers(Vec<usize>),
    /// A layer dimension was zero.
    #[error("layer dimensions must be positive (got {0:?})")]
    ZeroDim(Vec<usize>),
    /// A buffer did not have the length its shape requires.
    #[error("{what}: expected {expected} values, got {got}")]
    Length {
        /// Which buffer.
        what: String,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A weight or bias was NaN or infinite.
    #[error("{0} contains a non-finite value")]
    NonFinite(String),
    /// A tensor the network needs is not in the file.
    #[error("tensor `{0}` is missing from the file")]
    MissingTensor(String),
    /// A tensor had the wrong rank or size.
    #[error("tensor `{name}` has shape {got:?}, expected {expected}")]
    BadShape {
        /// Tensor name.
        name: String,
        /// Shape found.
        got: Vec<usize>,
        /// What was expected, in words.
        expected: String,
    },
    /// A tensor had a dtype the kernel cannot read.
    #[error("tensor `{name}` has dtype {dtype}; only F32 and F64 are supported")]
    BadDtype {
        /// Tensor name.
        name: String,
        /// Dtype found.
        dtype: String,
    },
    /// An activation name could not be parsed.
    #[error("unknown activation `{0}` (expected identity, tanh, leaky_relu or leaky_relu:SLOPE)")]
    BadActivation(String),
    /// The activation list in the metadata does not match the layers.
    #[error("metadata `{key}` lists {got} activations for {expected} layers")]
    ActivationCount {
        /// Metadata key.
        key: String,
        /// Number of layers.
        expected: usize,
        /// Number of activations listed.
        got: usize,
    },
    /// The bytes are not a valid safetensors file.
    #[error("invalid safetensors data: {0}")]
    Format(#[from] safetensors::SafeTensorError),
    /// Reading or writing the file failed.
    #[error("{path}: {source}")]
    Io {
        /// File path.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The requested instruction set is not available on this machine.
    #[error("instruction set {0:?} is not supported by this CPU")]
    UnsupportedIsa(Isa),
}

/// The instruction set a network's kernel runs with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Isa {
    /// Plain Rust, no FMA (vectorised for the compilation target's baseline).
    Portable,
    /// x86-64 AVX2 with FMA.
    Avx2Fma,
    /// x86-64 AVX-512F (with FMA).
    Avx512,
}

impl Isa {
    /// The best instruction set of this machine.
    pub fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Isa::Avx2Fma;
            }
        }
        Isa::Portable
    }

    /// Whether this machine can run `self`.
    pub fn is_supported(self) -> bool {
        match self {
            Isa::Portable => true,
            Isa::Avx2Fma => matches!(Isa::detect(), Isa::Avx2Fma | Isa::Avx512),
            Isa::Avx512 => Isa::detect() == Isa::Avx512,
        }
    }
}

/// Layers narrower than this are computed as dot products (see module docs).
const NARROW: usize = 8;

/// One dense layer, stored for the kernel.
#[derive(Clone, Debug)]
struct Linear {
    in_dim: usize,
    out_dim: usize,
    /// Row stride of `w` (and length of `bias`): `out_dim` rounded up to 8 for
    /// wide layers, `in_dim` for narrow ones.
    out_pad: usize,
    /// Wide: `[in_dim][out_pad]` (transposed, zero padded). Narrow:
    /// `[out_dim][in_dim]` (PyTorch layout).
    w: Vec<f32>,
    bias: Vec<f32>,
    act: Activation,
}

impl Linear {
    fn narrow(&self) -> bool {
        self.out_dim < NARROW
    }

    fn from_torch(
        weight: &[f32],
        bias: &[f32],
        out_dim: usize,
        in_dim: usize,
        act: Activation,
    ) -> Linear {
        if out_dim < NARROW {
            return Linear {
                in_dim,
                out_dim,
                out_pad: out_dim,
                w: weight.to_vec(),
                bias: bias.to_vec(),
                act,
            };
        }
        let out_pad = out_dim.next_multiple_of(8);
        let mut w = vec![0.0; in_dim * out_pad];
        for o in 0..out_dim {
            for i in 0..in_dim {
                w[i * out_pad + o] = weight[o * in_dim + i];
            }
        }
        let mut b = vec![0.0; out_pad];
        b[..out_dim].copy_from_slice(bias);
        Linear {
            in_dim,
            out_dim,
            out_pad,
            w,
            bias: b,
            act,
        }
    }

    fn weight_torch(&self) -> Vec<f32> {
        if self.narrow() {
            return self.w.clone();
        }
        let mut out = vec![0.0; self.out_dim * self.in_dim];
        for o in 0..self.out_dim {
            for i in 0..self.in_dim {
                out[o * self.in_dim + i] = self.w[i * self.out_pad + o];
            }
        }
        out
    }

    fn bias_torch(&self) -> &[f32] {
        &self.bias[..self.out_dim]
    }

    fn scale(&mut self, s: f32) {
        for v in &mut self.w {
            *v *= s;
        }
        for v in &mut self.bias {
            *v *= s;
        }
    }
}

/// Reusable buffers for [`Mlp::forward`], so that the hot loop allocates nothing.
#[derive(Clone, Debug, Default)]
pub struct MlpScratch {
    a: Vec<f32>,
    b: Vec<f32>,
}

impl MlpScratch {
    /// Empty scratch; it grows on first use.
    pub fn new() -> Self {
        Self::default()
    }
}

/// A dense feed-forward network for batched f32 inference.
#[derive(Clone, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
    isa: Isa,
}

/// One layer's weights in PyTorch `nn.Linear` layout, to build an [`Mlp`].
#[derive(Clone, Debug, PartialEq)]
pub struct LayerWeights {
    /// `[out, in]`, row-major.
    pub weight: Vec<f32>,
    /// `[out]`.
    pub bias: Vec<f32>,
    /// Input width.
    pub in_dim: usize,
    /// Output width.
    pub out_dim: usize,
    /// Activation after this layer.
    pub activation: Activation,
}

impl Mlp {
    /// Builds a network from layers in PyTorch layout; checks that the shapes
    /// chain and that every value is finite.
    pub fn new(layers: Vec<LayerWeights>) -> Result<Mlp, MlpError> {
        if layers.is_empty() {
            return Err(MlpError::NoLayers(Vec::new()));
        }
        let mut out = Vec::with_capacity(layers.len());
        for (k, l) in layers.iter().enumerate() {
            if l.in_dim == 0 || l.out_dim == 0 {
                return Err(MlpError::ZeroDim(vec![l.in_dim, l.out_dim]));
            }
            if k > 0 && layers[k - 1].out_dim != l.in_dim {
                return Err(MlpError::BadShape {
                    name: format!("layer {k} weight"),
                    got: vec![l.out_dim, l.in_dim],
                    expected: format!(
                        "[_, {}] to chain with layer {}",
                        layers[k - 1].out_dim,
                        k - 1
                    ),
                });
            }
            if l.weight.len() != l.out_dim * l.in_dim {
                return Err(MlpError::Length {
                    what: format!("layer {k} weight"),
                    expected: l.out_dim * l.in_dim,
                    got: l.weight.len(),
                });
            }
            if l.bias.len() != l.out_dim {
                return Err(MlpError::Length {
                    what: format!("layer {k} bias"),
                    expected: l.out_dim,
                    got: l.bias.len(),
                });
            }
            if l.weight.iter().chain(&l.bias).any(|v| !v.is_finite()) {
                return Err(MlpError::NonFinite(format!("layer {k}")));
            }
            if let Activation::LeakyRelu { slope } = l.activation
                && !slope.is_finite()
            {
                return Err(MlpError::BadActivation(l.activation.to_string()));
            }
            out.push(Linear::from_torch(
                &l.weight,
                &l.bias,
                l.out_dim,
                l.in_dim,
                l.activation,
            ));
        }
        Ok(Mlp {
            layers: out,
            isa: Isa::detect(),
        })
    }

    /// A network with widths `dims` (`[in, hidden.., out]`), LeakyReLU(0.01) on
    /// hidden layers, identity output, and PyTorch's default initialisation
    /// (`U(-1/sqrt(in), 1/sqrt(in))` for weights and biases), from `seed`.
    pub fn random(dims: &[usize], seed: u64) -> Result<Mlp, MlpError> {
        if dims.len() < 2 {
            return Err(MlpError::NoLayers(dims.to_vec()));
        }
        if dims.contains(&0) {
            return Err(MlpError::ZeroDim(dims.to_vec()));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = dims.len() - 1;
        let layers = dims
            .windows(2)
            .enumerate()
            .map(|(k, w)| {
                let (i, o) = (w[0], w[1]);
                let bound = 1.0 / (i as f32).sqrt();
                let mut u = || rng.random_range(-bound..bound);
                LayerWeights {
                    weight: (0..o * i).map(|_| u()).collect(),
                    bias: (0..o).map(|_| u()).collect(),
                    in_dim: i,
                    out_dim: o,
                    activation: if k + 1 == n {
                        Activation::Identity
                    } else {
                        Activation::LEAKY_RELU
                    },
                }
            })
            .collect();
        Mlp::new(layers)
    }

    /// Replaces the activations: `hidden` after every layer but the last,
    /// `output` after the last.
    pub fn with_activations(mut self, hidden: Activation, output: Activation) -> Mlp {
        let n = self.layers.len();
        for (k, l) in self.layers.iter_mut().enumerate() {
            l.act = if k + 1 == n { output } else { hidden };
        }
        self
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.layers[0].in_dim
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        self.layers[self.layers.len() - 1].out_dim
    }

    /// Widths `[in, hidden.., out]`.
    pub fn dims(&self) -> Vec<usize> {
        std::iter::once(self.input_dim())
            .chain(self.layers.iter().map(|l| l.out_dim))
            .collect()
    }

    /// Number of linear layers.
    pub fn num_layers(&self) -> usize {
        self.layers.len()
    }

    /// Activation after each layer.
    pub fn activations(&self) -> Vec<Activation> {
        self.layers.iter().map(|l| l.act).collect()
    }

    /// Multiply-adds per input row.
    pub fn macs_per_row(&self) -> usize {
        self.layers.iter().map(|l| l.in_dim * l.out_dim).sum()
    }

    /// Layer `k`'s weights in PyTorch layout, or `None` past the last layer.
    pub fn layer(&self, k: usize) -> Option<LayerWeights> {
        self.layers.get(k).map(|l| LayerWeights {
            weight: l.weight_torch(),
            bias: l.bias_torch().to_vec(),
            in_dim: l.in_dim,
            out_dim: l.out_dim,
            activation: l.act,
        })
    }

    /// Multiplies the last layer's weights and bias by `s` (random networks
    /// predict tiny or huge outputs; benches rescale them to a useful size).
    pub fn scale_output(&mut self, s: f32) {
        let n = self.layers.len();
        self.layers[n - 1].scale(s);
    }

    /// The instruction set the kernel uses.
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Chooses the instruction set (e.g. to compare paths in tests).
    pub fn set_isa(&mut self, isa: Isa) -> Result<(), MlpError> {
        if !isa.is_supported() {
            return Err(MlpError::UnsupportedIsa(isa));
        }
        self.isa = isa;
        Ok(())
    }

    /// Evaluates the network on `input` (`n x input_dim`, row-major) into
    /// `output` (`n x output_dim`); returns `n`.
    pub fn forward(
        &self,
        input: &[f32],
        output: &mut [f32],
        scratch: &mut MlpScratch,
    ) -> Result<usize, MlpError> {
        let din = self.input_dim();
        let dout = self.output_dim();
        if !input.len().is_multiple_of(din) {
            return Err(MlpError::Length {
                what: format!("input (a multiple of {din})"),
                expected: input.len().next_multiple_of(din),
                got: input.len(),
            });
        }
        let n = input.len() / din;
        if output.len() != n * dout {
            return Err(MlpError::Length {
                what: "output".into(),
                expected: n * dout,
                got: output.len(),
            });
        }
        if n == 0 {
            return Ok(0);
        }
        let width = self.layers.iter().map(|l| l.out_pad).max().unwrap_or(0);
        for buf in [&mut scratch.a, &mut scratch.b] {
            if buf.len() < n * width {
                buf.resize(n * width, 0.0);
            }
        }
        let last = self.layers.len() - 1;
        let (mut cur, mut next) = (&mut scratch.a, &mut scratch.b);
        for (k, layer) in self.layers.iter().enumerate() {
            let (x, xs): (&[f32], usize) = if k == 0 {
                (input, din)
            } else {
                (cur.as_slice(), self.layers[k - 1].out_pad)
            };
            // The last layer writes straight into `output` when its rows are
            // unpadded there; otherwise through scratch and a copy.
            if k == last && (layer.narrow() || layer.out_pad == dout) {
                run_layer(self.isa, layer, x, xs, n, output, dout);
                return Ok(n);
            }
            run_layer(self.isa, layer, x, xs, n, next, layer.out_pad);
            std::mem::swap(&mut cur, &mut next);
        }
        let pad = self.layers[last].out_pad;
        for (dst, src) in output.chunks_exact_mut(dout).zip(cur.chunks_exact(pad)) {
            dst.copy_from_slice(&src[..dout]);
        }
        Ok(n)
    }

    /// [`Mlp::forward`] into a new vector.
    pub fn forward_vec(&self, input: &[f32]) -> Result<Vec<f32>, MlpError> {
        let din = self.input_dim();
        let mut out = vec![0.0; (input.len() / din) * self.output_dim()];
        self.forward(input, &mut out, &mut MlpScratch::new())?;
        Ok(out)
    }

    /// This network's tensors, named as in the module docs.
    fn tensors(&self, prefix: &str) -> Vec<(String, Vec<usize>, Vec<u8>)> {
        let mut out = Vec::new();
        for (k, l) in self.layers.iter().enumerate() {
            out.push((
                format!("{prefix}.{k}.weight"),
                vec![l.out_dim, l.in_dim],
                f32_bytes(&l.weight_torch()),
            ));
            out.push((
                format!("{prefix}.{k}.bias"),
                vec![l.out_dim],
                f32_bytes(l.bias_torch()),
            ));
        }
        out
    }

    /// Writes this network alone to a safetensors file under `prefix`.
    pub fn save(&self, path: impl AsRef<Path>, prefix: &str) -> Result<(), MlpError> {
        save_mlps(path, &[(prefix, self)], &HashMap::new())
    }

    /// Reads the network stored under `prefix` from a safetensors file.
    pub fn load(path: impl AsRef<Path>, prefix: &str) -> Result<Mlp, MlpError> {
        TensorFile::open(path)?.mlp(prefix)
    }
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Serialises networks (each under its prefix) and `metadata` to safetensors bytes.
pub fn mlps_to_bytes(
    mlps: &[(&str, &Mlp)],
    metadata: &HashMap<String, String>,
) -> Result<Vec<u8>, MlpError> {
    let tensors: Vec<(String, Vec<usize>, Vec<u8>)> =
        mlps.iter().flat_map(|(p, m)| m.tensors(p)).collect();
    let views = tensors
        .iter()
        .map(|(name, shape, data)| {
            TensorView::new(Dtype::F32, shape.clone(), data).map(|v| (name.clone(), v))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut meta = metadata.clone();
    for (p, m) in mlps {
        let acts: Vec<String> = m.activations().iter().map(|a| a.to_string()).collect();
        meta.insert(format!("{p}.activations"), acts.join(","));
    }
    Ok(safetensors::serialize(views, Some(meta))?)
}

/// Writes networks (each under its prefix) and `metadata` to a safetensors
/// file, atomically (a temporary file in the same folder, then a rename).
pub fn save_mlps(
    path: impl AsRef<Path>,
    mlps: &[(&str, &Mlp)],
    metadata: &HashMap<String, String>,
) -> Result<(), MlpError> {
    let path = path.as_ref();
    let bytes = mlps_to_bytes(mlps, metadata)?;
    let io = |source| MlpError::Io {
        path: path.display().to_string(),
        source,
    };
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    std::fs::write(&tmp, &bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// A safetensors file held in memory, from which networks are read by prefix.
#[derive(Clone, Debug)]
pub struct TensorFile {
    bytes: Vec<u8>,
    metadata: HashMap<String, String>,
}

impl TensorFile {
    /// Reads and checks a file.
    pub fn open(path: impl AsRef<Path>) -> Result<TensorFile, MlpError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| MlpError::Io {
            path: path.display().to_string(),
            source,
        })?;
        TensorFile::from_bytes(bytes)
    }

    /// Checks bytes already in memory.
    pub fn from_bytes(bytes: Vec<u8>) -> Result<TensorFile, MlpError> {
        let (_, meta) = SafeTensors::read_metadata(&bytes)?;
        let metadata = meta.metadata().clone().unwrap_or_default();
        Ok(TensorFile { bytes, metadata })
    }

    /// The file's string metadata.
    pub fn metadata(&self) -> &HashMap<String, String> {
        &self.metadata
    }

    /// Names of all tensors in the file.
    pub fn names(&self) -> Result<Vec<String>, MlpError> {
        let st = SafeTensors::deserialize(&self.bytes)?;
        let mut names: Vec<String> = st.names().into_iter().map(str::to_string).collect();
        names.sort();
        Ok(names)
    }

    /// Reads the network stored under `prefix`.
    pub fn mlp(&self, prefix: &str) -> Result<Mlp, MlpError> {
        let st = SafeTensors::deserialize(&self.bytes)?;
        let head = format!("{prefix}.");
        let mut indices: Vec<usize> = st
            .names()
            .into_iter()
            .filter_map(|n| n.strip_prefix(&head)?.strip_suffix(".weight")?.parse().ok())
            .collect();
        indices.sort_unstable();
        indices.dedup();
        if indices.is_empty() {
            return Err(MlpError::MissingTensor(format!("{prefix}.0.weight")));
        }
        let key = format!("{prefix}.activations");
        let acts: Option<Vec<Activation>> = self
            .metadata
            .get(&key)
            .map(|s| s.split(',').map(str::parse).collect::<Result<_, _>>())
            .transpose()?;
        if let Some(a) = &acts
            && a.len() != indices.len()
        {
            return Err(MlpError::ActivationCount {
                key,
                expected: indices.len(),
                got: a.len(),
            });
        }
        let n = indices.len();
        let mut layers = Vec::with_capacity(n);
        for (k, &i) in indices.iter().enumerate() {
            let wname = format!("{prefix}.{i}.weight");
            let bname = format!("{prefix}.{i}.bias");
            let (wshape, weight) = read_f32(&st, &wname)?;
            let (bshape, bias) = read_f32(&st, &bname)?;
            let &[out_dim, in_dim] = wshape.as_slice() else {
                return Err(MlpError::BadShape {
                    name: wname,
                    got: wshape,
                    expected: "[out, in]".into(),
                });
            };
            if bshape != [out_dim] {
                return Err(MlpError::BadShape {
                    name: bname,
                    got: bshape,
                    expected: format!("[{out_dim}]"),
                });
            }
            if let Some(prev) = layers.last().map(|l: &LayerWeights| l.out_dim)
                && prev != in_dim
            {
                return Err(MlpError::BadShape {
                    name: wname,
                    got: vec![out_dim, in_dim],
                    expected: format!("[_, {prev}] to take the previous layer's output"),
                });
            }
            let activation = match &acts {
                Some(a) => a[k],
                None if k + 1 == n => Activation::Identity,
                None => Activation::LEAKY_RELU,
            };
            layers.push(LayerWeights {
                weight,
                bias,
                in_dim,
                out_dim,
                activation,
            });
        }
        Mlp::new(layers)
    }
}

fn read_f32(st: &SafeTensors<'_>, name: &str) -> Result<(Vec<usize>, Vec<f32>), MlpError> {
    let t = st
        .tensor(name)
        .map_err(|_| MlpError::MissingTensor(name.to_string()))?;
    let data: Cow<'_, [u8]> = Cow::Borrowed(t.data());
    let values = match t.dtype() {
        Dtype::F32 => data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect(),
        Dtype::F64 => data
            .chunks_exact(8)
            .map(|c| {
                let mut b = [0u8; 8];
                b.copy_from_slice(c);
                f64::from_le_bytes(b) as f32
            })
            .collect(),
        other => {
            return Err(MlpError::BadDtype {
                name: name.to_string(),
                dtype: format!("{other:?}"),
            });
        }
    };
    Ok((t.shape().to_vec(), values))
}

// ---------------------------------------------------------------------------
// Kernel

fn run_layer(isa: Isa, layer: &Linear, x: &[f32], xs: usize, n: usize, y: &mut [f32], ys: usize) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => {
            // SAFETY: `Mlp::isa` is only ever `Avx512` after `Isa::detect` or
            // `Isa::is_supported` confirmed avx512f, avx2 and fma at run time,
            // which is what calling a `target_feature` function requires.
            unsafe { x86::layer_avx512(layer, x, xs, n, y, ys) }
        }
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2Fma => {
            // SAFETY: as above, `Avx2Fma` is only set once avx2 and fma were
            // detected at run time.
            unsafe { x86::layer_avx2(layer, x, xs, n, y, ys) }
        }
        _ => {
            if layer.narrow() {
                narrow_rows::<false>(layer, x, xs, n, y, ys);
            } else {
                wide_portable(layer, x, xs, n, y, ys);
            }
        }
    }
}

/// Portable wide layer: blocks of 3 rows x 8 columns over fixed-size arrays,
/// which the compiler vectorises for the target's baseline.
fn wide_portable(layer: &Linear, x: &[f32], xs: usize, n: usize, y: &mut [f32], ys: usize) {
    let mut r0 = 0;
    while r0 + 3 <= n {
        rows::<false, 3>(layer, x, xs, r0, y, ys);
        r0 += 3;
    }
    while r0 < n {
        rows::<false, 1>(layer, x, xs, r0, y, ys);
        r0 += 1;
    }
}

/// Rows `r0..r0+R` of a wide layer, in column blocks of 8.
#[inline(always)]
fn rows<const FMA: bool, const R: usize>(
    layer: &Linear,
    x: &[f32],
    xs: usize,
    r0: usize,
    y: &mut [f32],
    ys: usize,
) {
    const C: usize = 8;
    let din = layer.in_dim;
    let op = layer.out_pad;
    let xr: [&[f32]; R] = std::array::from_fn(|r| &x[(r0 + r) * xs..][..din]);
    let w = &layer.w[..din * op];
    let mut c0 = 0;
    while c0 < op {
        let b: [f32; C] = chunk(&layer.bias[c0..]);
        let mut acc = [b; R];
        for i in 0..din {
            let wv: [f32; C] = chunk(&w[i * op + c0..]);
            let xv: [f32; R] = std::array::from_fn(|r| xr[r][i]);
            for r in 0..R {
                for c in 0..C {
                    acc[r][c] = madd::<FMA>(xv[r], wv[c], acc[r][c]);
                }
            }
        }
        for (r, a) in acc.iter().enumerate() {
            let dst = &mut y[(r0 + r) * ys + c0..][..C];
            for (d, &v) in dst.iter_mut().zip(a.iter()) {
                *d = layer.act.apply(v);
            }
        }
        c0 += C;
    }
}

/// Hand-written AVX2 and AVX-512 wide layers.
///
/// Wide layers always write rows of `out_pad` columns (`ys == out_pad`);
/// `check` asserts this and every buffer length once, and every pointer below
/// stays inside those lengths: row `r < n` of `x` spans `r * xs .. r * xs +
/// in_dim`, column block `c0 .. c0 + width` lies within `out_pad`, and `w` is
/// `in_dim x out_pad`.
#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{Activation, Linear, narrow_rows};
    use std::arch::x86_64::*;

    fn check(layer: &Linear, x: &[f32], xs: usize, n: usize, y: &[f32], ys: usize) {
        let (din, op) = (layer.in_dim, layer.out_pad);
        assert!(ys == op && xs >= din && op % 8 == 0, "kernel: bad strides");
        assert!(
            layer.w.len() == din * op && layer.bias.len() == op,
            "kernel: bad layer"
        );
        if n > 0 {
            assert!(x.len() >= (n - 1) * xs + din, "kernel: input too short");
            assert!(y.len() >= n * ys, "kernel: output too short");
        }
    }

    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(super) fn layer_avx512(
        layer: &Linear,
        x: &[f32],
        xs: usize,
        n: usize,
        y: &mut [f32],
        ys: usize,
    ) {
        if layer.narrow() {
            narrow_rows::<true>(layer, x, xs, n, y, ys);
            return;
        }
        check(layer, x, xs, n, y, ys);
        let op = layer.out_pad;
        let mut r0 = 0;
        while r0 < n {
            let r = (n - r0).min(4);
            let mut c0 = 0;
            while c0 < op {
                let left = op - c0;
                let a = Args {
                    layer,
                    x: x[r0 * xs..].as_ptr(),
                    xs,
                    c0,
                    y: y[r0 * ys..].as_mut_ptr(),
                    ys,
                };
                // SAFETY: rows r0..r0+r < n and columns c0..c0+width <= out_pad
                // (width = 16 * NV, or 8 for the ymm block, chosen from `left`);
                // see the module docs and `check`.
                let width = unsafe {
                    match (r, left / 16) {
                        (4, 4..) => blk512::<4, 4>(a),
                        (4, 3) => blk512::<4, 3>(a),
                        (4, 2) => blk512::<4, 2>(a),
                        (4, 1) => blk512::<4, 1>(a),
                        (3, 4..) => blk512::<3, 4>(a),
                        (3, 3) => blk512::<3, 3>(a),
                        (3, 2) => blk512::<3, 2>(a),
                        (3, 1) => blk512::<3, 1>(a),
                        (2, 4..) => blk512::<2, 4>(a),
                        (2, 3) => blk512::<2, 3>(a),
                        (2, 2) => blk512::<2, 2>(a),
                        (2, 1) => blk512::<2, 1>(a),
                        (1, 4..) => blk512::<1, 4>(a),
                        (1, 3) => blk512::<1, 3>(a),
                        (1, 2) => blk512::<1, 2>(a),
                        (1, 1) => blk512::<1, 1>(a),
                        (4, _) => blk256::<4, 1>(a),
                        (3, _) => blk256::<3, 1>(a),
                        (2, _) => blk256::<2, 1>(a),
                        _ => blk256::<1, 1>(a),
                    }
                };
                c0 += width;
            }
            r0 += r;
        }
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) fn layer_avx2(
        layer: &Linear,
        x: &[f32],
        xs: usize,
        n: usize,
        y: &mut [f32],
        ys: usize,
    ) {
        if layer.narrow() {
            narrow_rows::<true>(layer, x, xs, n, y, ys);
            return;
        }
        check(layer, x, xs, n, y, ys);
        let op = layer.out_pad;
        let mut r0 = 0;
        while r0 < n {
            let r = (n - r0).min(4);
            let mut c0 = 0;
            while c0 < op {
                let left = op - c0;
                let a = Args {
                    layer,
                    x: x[r0 * xs..].as_ptr(),
                    xs,
                    c0,
                    y: y[r0 * ys..].as_mut_ptr(),
                    ys,
                };
                // SAFETY: as in `layer_avx512`, with width 8 * NV <= left.
                let width = unsafe {
                    match (r, left / 8) {
                        (4, 2..) => blk256::<4, 2>(a),
                        (4, _) => blk256::<4, 1>(a),
                        (3, 2..) => blk256::<3, 2>(a),
                        (3, _) => blk256::<3, 1>(a),
                        (2, 2..) => blk256::<2, 2>(a),
                        (2, _) => blk256::<2, 1>(a),
                        (1, 2..) => blk256::<1, 2>(a),
                        _ => blk256::<1, 1>(a),
                    }
                };
                c0 += width;
            }
            r0 += r;
        }
    }

    /// One block: `x` and `y` point at the block's first row.
    #[derive(Clone, Copy)]
    struct Args<'a> {
        layer: &'a Linear,
        x: *const f32,
        xs: usize,
        c0: usize,
        y: *mut f32,
        ys: usize,
    }

    /// `R` rows x `16 * NV` columns from `c0`; returns the width done.
    ///
    /// # Safety
    /// avx512f and fma are available; rows `0..R` of `a.x` (stride `a.xs`, `in_dim`
    /// values each) and of `a.y` (stride `a.ys`, columns `c0..c0 + 16 NV`) are in
    /// bounds, and `c0 + 16 NV <= out_pad`.
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn blk512<const R: usize, const NV: usize>(a: Args<'_>) -> usize {
        let l = a.layer;
        let (din, op) = (l.in_dim, l.out_pad);
        // SAFETY: all offsets are within the bounds stated above.
        unsafe {
            let w = l.w.as_ptr().add(a.c0);
            let b = l.bias.as_ptr().add(a.c0);
            let bias: [__m512; NV] = std::array::from_fn(|v| _mm512_loadu_ps(b.add(16 * v)));
            let mut acc = [bias; R];
            for i in 0..din {
                let wr = w.add(i * op);
                let wv: [__m512; NV] = std::array::from_fn(|v| _mm512_loadu_ps(wr.add(16 * v)));
                for (r, acc_r) in acc.iter_mut().enumerate() {
                    let xv = _mm512_set1_ps(*a.x.add(r * a.xs + i));
                    for v in 0..NV {
                        acc_r[v] = _mm512_fmadd_ps(xv, wv[v], acc_r[v]);
                    }
                }
            }
            let zero = _mm512_setzero_ps();
            for (r, acc_r) in acc.iter().enumerate() {
                let yr = a.y.add(r * a.ys + a.c0);
                for (v, &val) in acc_r.iter().enumerate() {
                    let out = match l.act {
                        Activation::LeakyRelu { slope } => {
                            let neg = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(val, zero);
                            _mm512_mask_mul_ps(val, neg, val, _mm512_set1_ps(slope))
                        }
                        _ => val,
                    };
                    _mm512_storeu_ps(yr.add(16 * v), out);
                    if l.act == Activation::Tanh {
                        for k in 0..16 {
                            let p = yr.add(16 * v + k);
                            *p = (*p).tanh();
                        }
                    }
                }
            }
        }
        16 * NV
    }

    /// `R` rows x `8 * NV` columns from `c0`; returns the width done.
    ///
    /// # Safety
    /// As `blk512` with avx2 and fma and width `8 NV`.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn blk256<const R: usize, const NV: usize>(a: Args<'_>) -> usize {
        let l = a.layer;
        let (din, op) = (l.in_dim, l.out_pad);
        // SAFETY: all offsets are within the bounds stated above.
        unsafe {
            let w = l.w.as_ptr().add(a.c0);
            let b = l.bias.as_ptr().add(a.c0);
            let bias: [__m256; NV] = std::array::from_fn(|v| _mm256_loadu_ps(b.add(8 * v)));
            let mut acc = [bias; R];
            for i in 0..din {
                let wr = w.add(i * op);
                let wv: [__m256; NV] = std::array::from_fn(|v| _mm256_loadu_ps(wr.add(8 * v)));
                for (r, acc_r) in acc.iter_mut().enumerate() {
                    let xv = _mm256_set1_ps(*a.x.add(r * a.xs + i));
                    for v in 0..NV {
                        acc_r[v] = _mm256_fmadd_ps(xv, wv[v], acc_r[v]);
                    }
                }
            }
            let zero = _mm256_setzero_ps();
            for (r, acc_r) in acc.iter().enumerate() {
                let yr = a.y.add(r * a.ys + a.c0);
                for (v, &val) in acc_r.iter().enumerate() {
                    let out = match l.act {
                        Activation::LeakyRelu { slope } => {
                            let neg = _mm256_cmp_ps::<_CMP_LT_OQ>(val, zero);
                            let scaled = _mm256_mul_ps(val, _mm256_set1_ps(slope));
                            _mm256_blendv_ps(val, scaled, neg)
                        }
                        _ => val,
                    };
                    _mm256_storeu_ps(yr.add(8 * v), out);
                    if l.act == Activation::Tanh {
                        for k in 0..8 {
                            let p = yr.add(8 * v + k);
                            *p = (*p).tanh();
                        }
                    }
                }
            }
        }
        8 * NV
    }
}

#[inline(always)]
fn madd<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

/// The first `N` values of `s` as an array (callers guarantee the length).
#[inline(always)]
fn chunk<const N: usize>(s: &[f32]) -> [f32; N] {
    match s.first_chunk::<N>() {
        Some(c) => *c,
        None => panic!("kernel block past the end of a buffer"),
    }
}

/// Layers with fewer than 8 outputs: one dot product per output, 16 lanes of
/// partial sums reduced in a fixed order.
#[inline(always)]
fn narrow_rows<const FMA: bool>(
    layer: &Linear,
    x: &[f32],
    xs: usize,
    n: usize,
    y: &mut [f32],
    ys: usize,
) {
    const L: usize = 16;
    let din = layer.in_dim;
    for r in 0..n {
        let xr = &x[r * xs..][..din];
        for (o, wrow) in layer.w.chunks_exact(din).enumerate() {
            let mut acc = [0.0f32; L];
            let xc = xr.chunks_exact(L);
            let wc = wrow.chunks_exact(L);
            let (xt, wt) = (xc.remainder(), wc.remainder());
            for (xv, wv) in xc.zip(wc) {
                for l in 0..L {
                    acc[l] = madd::<FMA>(xv[l], wv[l], acc[l]);
                }
            }
            for (l, (&xv, &wv)) in xt.iter().zip(wt).enumerate() {
                acc[l] = madd::<FMA>(xv, wv, acc[l]);
            }
            let mut width = L;
            while width > 1 {
                width /= 2;
                for l in 0..width {
                    acc[l] += acc[l + width];
                }
            }
            y[r * ys + o] = layer.act.apply(layer.bias[o] + acc[0]);
        }
    }
}
