//! The networks, in libtorch: encoder `phi`, batched MLPs (forward model,
//! ensemble, density, policy) and the context autoencoder.
//!
//! Every network keeps its parameters as plain tensors (created in a
//! `VarStore` for training, overwritten from a checkpoint for inference) and
//! names them the way the checkpoint stores them: PyTorch layout,
//! `{prefix}.{i}.weight` `[out, in]` for linear layers, `[out, in, kh, kw]`
//! for convolutions.

mod context_ae;
mod encoder;
mod layers;
mod mlp;
mod tensors;

pub use context_ae::ContextAe;
pub use encoder::{ENCODER_DENSE, ENCODER_FILTERS, ENCODER_KERNELS, ENCODER_STRIDES, Encoder};
pub use layers::LEAKY_SLOPE;
pub use mlp::{MlpNet, OutAct};
pub(crate) use tensors::take;
pub use tensors::{codes_to_vec, images_to_tensor, mlp_widths, tensor_to_vec};
