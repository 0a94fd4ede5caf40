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
//!
//! # Code
//!
//! `network` holds the model ([`Mlp`], its layers and the forward pass),
//! `tensor_file` the safetensors reading and writing, and `kernel` the layer
//! kernels (portable, and one generic SIMD kernel instantiated for AVX2 and
//! AVX-512).

mod kernel;
mod layer;
mod network;
mod tensor_file;

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

pub use network::{LayerWeights, Mlp, MlpScratch};
pub use tensor_file::{TensorFile, mlps_to_bytes, save_mlps};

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
