//! The network: layers stored for the kernel, construction from PyTorch
//! layout, and the batched forward pass.

use std::collections::HashMap;
use std::path::Path;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::kernel::run_layer;
use super::layer::Linear;
use super::tensor_file::{TensorFile, f32_bytes, save_mlps};
use super::{Activation, Isa, MlpError};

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
    pub(super) fn tensors(&self, prefix: &str) -> Vec<(String, Vec<usize>, Vec<u8>)> {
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
