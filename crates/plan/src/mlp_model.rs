//! The learned latent model: an ensemble of forward MLPs and a density MLP,
//! evaluated with the framework-free kernel of [`crate::mlp`].

use std::collections::HashMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::mlp::{Mlp, MlpError, MlpScratch, TensorFile, save_mlps};
use crate::model::{LatentModel, ModelError, ModelResult, ModelThresholds, dist};

/// What a forward network predicts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ForwardOutput {
    /// `delta`, with `next = z + delta` (SPEC §3: `h_f` predicts `z + delta`).
    Delta,
    /// `next` itself.
    Absolute,
}

impl ForwardOutput {
    fn as_str(self) -> &'static str {
        match self {
            ForwardOutput::Delta => "delta",
            ForwardOutput::Absolute => "absolute",
        }
    }
}

/// Errors building, loading or saving an [`MlpLatentModel`].
#[derive(Debug, thiserror::Error)]
pub enum MlpModelError {
    /// The kernel or the file failed.
    #[error(transparent)]
    Mlp(#[from] MlpError),
    /// The networks' widths do not fit together.
    #[error("inconsistent networks: {0}")]
    Shape(String),
    /// A metadata entry is missing or unreadable.
    #[error("metadata `{key}`: {problem}")]
    Metadata {
        /// Key.
        key: String,
        /// What is wrong.
        problem: String,
    },
}

/// Metadata keys of a saved model (all under `elast.`).
const K_ENSEMBLE: &str = "elast.ensemble_size";
const K_OUTPUT: &str = "elast.forward_output";
const K_TAU_T: &str = "elast.tau_t";
const K_TAU_E: &str = "elast.tau_e";
const K_R_NEIGH: &str = "elast.r_neigh";
const K_R_DISCARD: &str = "elast.r_discard";

/// A [`LatentModel`] made of `k` forward MLPs `[z, a, c] -> delta` (or
/// `-> next`), a density MLP `[z, z', c] -> log p(z' | z)` and thresholds;
/// `c` is an optional context vector (empty for single-scene environments).
///
/// The expansion is the ensemble mean; the uncertainty is the mean over
/// latent dimensions of the population variance (divided by `k`) across
/// members.
///
/// # File format
///
/// One safetensors file: members under `ensemble.{m}` (`m = 0..k`), the
/// density under `density` (tensor names as in [`crate::mlp`]), and metadata
/// `elast.ensemble_size`, `elast.forward_output` (`delta` | `absolute`),
/// `elast.tau_t`, `elast.tau_e`, `elast.r_neigh`, `elast.r_discard`, plus any
/// caller metadata (env, version, ...).
#[derive(Clone, Debug)]
pub struct MlpLatentModel {
    ensemble: Vec<Mlp>,
    density: Mlp,
    thresholds: ModelThresholds,
    output: ForwardOutput,
    latent_dim: usize,
    action_dim: usize,
    context: Vec<f32>,
    // Scratch, so that expansion allocates nothing after warm-up.
    input: Vec<f32>,
    member_out: Vec<f32>,
    scratch: MlpScratch,
}

impl MlpLatentModel {
    /// Builds the model; the latent, action and context widths are inferred
    /// from the networks (`density: 2 d + c -> 1`, members: `d + a + c -> d`).
    pub fn new(
        ensemble: Vec<Mlp>,
        density: Mlp,
        thresholds: ModelThresholds,
        output: ForwardOutput,
    ) -> Result<Self, MlpModelError> {
        let first = ensemble
            .first()
            .ok_or_else(|| MlpModelError::Shape("the ensemble is empty".into()))?;
        let d = first.output_dim();
        if density.output_dim() != 1 {
            return Err(MlpModelError::Shape(format!(
                "the density must output 1 value, it outputs {}",
                density.output_dim()
            )));
        }
        let c = density.input_dim().checked_sub(2 * d).ok_or_else(|| {
            MlpModelError::Shape(format!(
                "density input {} is narrower than 2 x latent {d}",
                density.input_dim()
            ))
        })?;
        let a = first
            .input_dim()
            .checked_sub(d + c)
            .filter(|&a| a > 0)
            .ok_or_else(|| {
                MlpModelError::Shape(format!(
                    "forward input {} leaves no room for an action beside latent {d} and context {c}",
                    first.input_dim()
                ))
            })?;
        for (m, net) in ensemble.iter().enumerate() {
            if net.input_dim() != d + a + c || net.output_dim() != d {
                return Err(MlpModelError::Shape(format!(
                    "member {m} maps {} -> {}, member 0 maps {} -> {d}",
                    net.input_dim(),
                    net.output_dim(),
                    d + a + c
                )));
            }
        }
        Ok(MlpLatentModel {
            ensemble,
            density,
            thresholds,
            output,
            latent_dim: d,
            action_dim: a,
            context: vec![0.0; c],
            input: Vec::new(),
            member_out: Vec::new(),
            scratch: MlpScratch::new(),
        })
    }

    /// A model of random networks (`hidden` layers of `width`) for benches and
    /// tests; the forward outputs are scaled by `delta_scale`.
    #[allow(clippy::too_many_arguments)]
    pub fn random(
        latent_dim: usize,
        action_dim: usize,
        ensemble_size: usize,
        hidden: usize,
        width: usize,
        delta_scale: f32,
        thresholds: ModelThresholds,
        seed: u64,
    ) -> Result<Self, MlpModelError> {
        let dims = |i: usize, o: usize| {
            let mut v = vec![i];
            v.extend(std::iter::repeat_n(width, hidden));
            v.push(o);
            v
        };
        let ensemble = (0..ensemble_size)
            .map(|m| {
                let mut net = Mlp::random(
                    &dims(latent_dim + action_dim, latent_dim),
                    seed + 1 + m as u64,
                )?;
                net.scale_output(delta_scale);
                Ok(net)
            })
            .collect::<Result<Vec<_>, MlpError>>()?;
        let density = Mlp::random(&dims(2 * latent_dim, 1), seed)?;
        MlpLatentModel::new(ensemble, density, thresholds, ForwardOutput::Delta)
    }

    /// The forward networks.
    pub fn ensemble(&self) -> &[Mlp] {
        &self.ensemble
    }

    /// The density network.
    pub fn density(&self) -> &Mlp {
        &self.density
    }

    /// What the forward networks predict.
    pub fn forward_output(&self) -> ForwardOutput {
        self.output
    }

    /// Width of the context vector (0 without context).
    pub fn context_dim(&self) -> usize {
        self.context.len()
    }

    /// Sets the context vector fed to every network.
    pub fn set_context(&mut self, c: &[f32]) -> Result<(), MlpModelError> {
        if c.len() != self.context.len() {
            return Err(MlpModelError::Shape(format!(
                "context has {} values, the networks take {}",
                c.len(),
                self.context.len()
            )));
        }
        self.context.copy_from_slice(c);
        Ok(())
    }

    /// Replaces the thresholds.
    pub fn set_thresholds(&mut self, t: ModelThresholds) {
        self.thresholds = t;
    }

    /// Writes the model and `metadata` to a safetensors file (atomically).
    pub fn save(
        &self,
        path: impl AsRef<Path>,
        metadata: &HashMap<String, String>,
    ) -> Result<(), MlpModelError> {
        let names: Vec<String> = (0..self.ensemble.len())
            .map(|m| format!("ensemble.{m}"))
            .collect();
        let mut nets: Vec<(&str, &Mlp)> = names
            .iter()
            .map(String::as_str)
            .zip(&self.ensemble)
            .collect();
        nets.push(("density", &self.density));
        let mut meta = metadata.clone();
        let t = self.thresholds;
        for (k, v) in [
            (K_ENSEMBLE, self.ensemble.len().to_string()),
            (K_OUTPUT, self.output.as_str().to_string()),
            (K_TAU_T, t.tau_t.to_string()),
            (K_TAU_E, t.tau_e.to_string()),
            (K_R_NEIGH, t.r_neigh.to_string()),
            (K_R_DISCARD, t.r_discard.to_string()),
        ] {
            meta.insert(k.to_string(), v);
        }
        Ok(save_mlps(path, &nets, &meta)?)
    }

    /// Reads a model written by [`MlpLatentModel::save`] (or exported in the
    /// same format); returns it with the file's metadata.
    pub fn load(path: impl AsRef<Path>) -> Result<(Self, HashMap<String, String>), MlpModelError> {
        let file = TensorFile::open(path)?;
        Self::from_file(&file)
    }

    /// As [`MlpLatentModel::load`], from a file already read.
    pub fn from_file(file: &TensorFile) -> Result<(Self, HashMap<String, String>), MlpModelError> {
        let meta = file.metadata().clone();
        let get = |key: &str| {
            meta.get(key).ok_or_else(|| MlpModelError::Metadata {
                key: key.to_string(),
                problem: "missing".into(),
            })
        };
        let num = |key: &str| -> Result<f32, MlpModelError> {
            get(key)?
                .trim()
                .parse()
                .map_err(|e| MlpModelError::Metadata {
                    key: key.to_string(),
                    problem: format!("not a number ({e})"),
                })
        };
        let k: usize = get(K_ENSEMBLE)?
            .trim()
            .parse()
            .map_err(|e| MlpModelError::Metadata {
                key: K_ENSEMBLE.into(),
                problem: format!("not a count ({e})"),
            })?;
        let output = match get(K_OUTPUT)?.trim() {
            "delta" => ForwardOutput::Delta,
            "absolute" => ForwardOutput::Absolute,
            other => {
                return Err(MlpModelError::Metadata {
                    key: K_OUTPUT.into(),
                    problem: format!("`{other}` is neither `delta` nor `absolute`"),
                });
            }
        };
        let thresholds = ModelThresholds {
            tau_t: num(K_TAU_T)?,
            tau_e: num(K_TAU_E)?,
            r_neigh: num(K_R_NEIGH)?,
            r_discard: num(K_R_DISCARD)?,
        };
        let ensemble = (0..k)
            .map(|m| file.mlp(&format!("ensemble.{m}")))
            .collect::<Result<Vec<_>, _>>()?;
        let density = file.mlp("density")?;
        let model = MlpLatentModel::new(ensemble, density, thresholds, output)?;
        Ok((model, meta))
    }

    fn check_rows(&self, what: &str, len: usize, width: usize) -> Result<usize, ModelError> {
        if width == 0 || !len.is_multiple_of(width) {
            return Err(
                format!("{what}: {len} values is not a whole number of rows of {width}").into(),
            );
        }
        Ok(len / width)
    }
}

impl LatentModel for MlpLatentModel {
    fn latent_dim(&self) -> usize {
        self.latent_dim
    }

    fn action_dim(&self) -> usize {
        self.action_dim
    }

    fn thresholds(&self) -> ModelThresholds {
        self.thresholds
    }

    fn expand(&mut self, z: &[f32], a: &[f32], next: &mut [f32], unc: &mut [f32]) -> ModelResult {
        let (d, da) = (self.latent_dim, self.action_dim);
        let n = self.check_rows("z", z.len(), d)?;
        if a.len() != n * da || next.len() != n * d || unc.len() != n {
            return Err(format!(
                "expand: {n} rows need {} actions, {} next values and {n} uncertainties; got {}, {}, {}",
                n * da,
                n * d,
                a.len(),
                next.len(),
                unc.len()
            )
            .into());
        }
        let din = d + da + self.context.len();
        self.input.clear();
        for i in 0..n {
            self.input.extend_from_slice(&z[i * d..(i + 1) * d]);
            self.input.extend_from_slice(&a[i * da..(i + 1) * da]);
            self.input.extend_from_slice(&self.context);
        }
        debug_assert_eq!(self.input.len(), n * din);
        let k = self.ensemble.len();
        self.member_out.resize(k * n * d, 0.0);
        for (m, net) in self.ensemble.iter().enumerate() {
            net.forward(
                &self.input,
                &mut self.member_out[m * n * d..(m + 1) * n * d],
                &mut self.scratch,
            )?;
        }
        // Mean and population variance over members, in two passes (no
        // cancellation), per row and dimension.
        let kf = k as f32;
        for (i, u) in unc.iter_mut().enumerate() {
            let mut var_sum = 0.0;
            for j in 0..d {
                let idx = i * d + j;
                let mean = (0..k)
                    .map(|m| self.member_out[m * n * d + idx])
                    .sum::<f32>()
                    / kf;
                let var = (0..k)
                    .map(|m| {
                        let e = self.member_out[m * n * d + idx] - mean;
                        e * e
                    })
                    .sum::<f32>()
                    / kf;
                var_sum += var;
                next[idx] = match self.output {
                    ForwardOutput::Delta => z[idx] + mean,
                    ForwardOutput::Absolute => mean,
                };
            }
            *u = var_sum / d as f32;
        }
        Ok(())
    }

    fn log_density(&mut self, z: &[f32], z_next: &[f32], out: &mut [f32]) -> ModelResult {
        let d = self.latent_dim;
        let n = self.check_rows("z", z.len(), d)?;
        if z_next.len() != n * d || out.len() != n {
            return Err(format!(
                "log_density: {n} rows need {} next values and {n} outputs; got {}, {}",
                n * d,
                z_next.len(),
                out.len()
            )
            .into());
        }
        self.input.clear();
        for i in 0..n {
            self.input.extend_from_slice(&z[i * d..(i + 1) * d]);
            self.input.extend_from_slice(&z_next[i * d..(i + 1) * d]);
            self.input.extend_from_slice(&self.context);
        }
        self.density.forward(&self.input, out, &mut self.scratch)?;
        Ok(())
    }
}

/// The `p`-th percentile (`0..=100`, linear interpolation) of `values`;
/// `None` when empty or when a value is NaN.
pub fn percentile(values: &[f32], p: f64) -> Option<f32> {
    if values.is_empty() || values.iter().any(|v| v.is_nan()) || !(0.0..=100.0).contains(&p) {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f32::total_cmp);
    let pos = p / 100.0 * (v.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    let t = (pos - lo as f64) as f32;
    Some(v[lo] + (v[hi] - v[lo]) * t)
}

/// Thresholds from data transitions `(z_t, a_t, z_{t+1})` (SPEC §3, paper
/// Table 4): `tau_t` = `density_percentile` (2) of `log_density(z_t,
/// z_{t+1})`, `tau_e` = `uncertainty_percentile` (98) of the ensemble
/// uncertainty at `(z_t, a_t)`, `r_neigh` = mean `||z_{t+1} - z_t||`,
/// `r_discard = 0.25 r_neigh`.
pub fn calibrate_thresholds<M: LatentModel + ?Sized>(
    model: &mut M,
    z: &[f32],
    a: &[f32],
    z_next: &[f32],
    density_percentile: f64,
    uncertainty_percentile: f64,
) -> Result<ModelThresholds, ModelError> {
    let d = model.latent_dim();
    let n = z.len() / d.max(1);
    if n == 0 || z.len() != n * d || z_next.len() != n * d || a.len() != n * model.action_dim() {
        return Err("calibrate_thresholds: empty or inconsistent transition buffers".into());
    }
    let mut psi = vec![0.0; n];
    model.log_density(z, z_next, &mut psi)?;
    let mut next = vec![0.0; n * d];
    let mut unc = vec![0.0; n];
    model.expand(z, a, &mut next, &mut unc)?;
    let r_neigh = (0..n)
        .map(|i| f64::from(dist(&z[i * d..(i + 1) * d], &z_next[i * d..(i + 1) * d])))
        .sum::<f64>()
        / n as f64;
    let tau_t = percentile(&psi, density_percentile).ok_or("log densities contain NaN")?;
    let tau_e = percentile(&unc, uncertainty_percentile).ok_or("uncertainties contain NaN")?;
    Ok(ModelThresholds::new(tau_t, tau_e, r_neigh as f32))
}
