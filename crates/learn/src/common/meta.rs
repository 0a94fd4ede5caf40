//! The one metadata schema of this crate's checkpoints: `elast.*` string
//! entries. Every checkpoint carries `kind`, `format_version`, `version`
//! (of elast), `env`, `layout` (block envs) and `config` (the training
//! configuration as JSON); each model adds its own dimensions.

use std::collections::HashMap;

use serde::Serialize;
use serde::de::DeserializeOwned;

use super::checkpoint::problem;
use crate::error::{LearnError, Result};

/// Crate version, recorded in checkpoints and reports.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// Key of the checkpoint kind.
pub(crate) const KIND: &str = "kind";
const FORMAT: &str = "format_version";
const ELAST_VERSION: &str = "version";
const ENV: &str = "env";
const LAYOUT: &str = "layout";
const CONFIG: &str = "config";

/// Width of the latent (ELAST, HTM).
pub(crate) const LATENT_DIM: &str = "latent_dim";
/// Action width.
pub(crate) const ACTION_DIM: &str = "action_dim";
/// Width of the learned context code, 0 without context (ELAST, Visual-BC).
pub(crate) const CONTEXT_DIM: &str = "context_dim";
/// Whether the model conditions on a context image, `true`/`false` (HTM).
pub(crate) const CONTEXT_IMAGE: &str = "context";
/// Image side in pixels.
pub(crate) const IMAGE_SIZE: &str = "image_size";

fn key(k: &str) -> String {
    format!("elast.{k}")
}

/// What every checkpoint says about itself.
pub(crate) struct Header<'a> {
    /// `elast.kind`.
    pub kind: &'a str,
    /// `elast.format_version`.
    pub format: u32,
    /// elast version that trained it.
    pub elast_version: &'a str,
    /// Env of the training data.
    pub env: &'a str,
    /// Its block layout (TOML text), if a block env.
    pub layout: Option<&'a str>,
}

/// `fn header(&self) -> Header` for a method's meta struct, from the
/// `env`, `layout` and `elast_version` fields that every one of them has,
/// so that all checkpoints describe themselves the same way.
macro_rules! impl_header {
    ($meta:ty, $kind:expr, $format:expr) => {
        impl $meta {
            fn header(&self) -> $crate::common::meta::Header<'_> {
                $crate::common::meta::Header {
                    kind: $kind,
                    format: $format,
                    elast_version: &self.elast_version,
                    env: &self.env,
                    layout: self.layout.as_deref(),
                }
            }
        }
    };
}
pub(crate) use impl_header;

/// `Debug` for a trained model: its meta (the tensors would say nothing).
macro_rules! debug_by_meta {
    ($model:ident) => {
        impl std::fmt::Debug for $model {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.debug_struct(stringify!($model))
                    .field("meta", &self.meta)
                    .finish_non_exhaustive()
            }
        }
    };
}
pub(crate) use debug_by_meta;

/// Builds a checkpoint's metadata.
pub(crate) struct MetaWriter(HashMap<String, String>);

impl MetaWriter {
    /// The common entries and the training configuration.
    pub(crate) fn new<C: Serialize>(h: &Header<'_>, config: &C) -> Result<Self> {
        let mut w = MetaWriter(HashMap::new());
        w.put(KIND, h.kind)
            .put(FORMAT, h.format)
            .put(ELAST_VERSION, h.elast_version)
            .put(ENV, h.env)
            .put(
                CONFIG,
                serde_json::to_string(config).map_err(|e| LearnError::Config(e.to_string()))?,
            );
        if let Some(l) = h.layout {
            w.put(LAYOUT, l);
        }
        Ok(w)
    }

    /// Sets `elast.{k}`. Numbers are written as Rust prints them: the
    /// shortest text that parses back to the same value, so floats
    /// round-trip exactly.
    pub(crate) fn put(&mut self, k: &str, v: impl ToString) -> &mut Self {
        self.0.insert(key(k), v.to_string());
        self
    }

    /// The entries.
    pub(crate) fn finish(self) -> HashMap<String, String> {
        self.0
    }
}

/// Reads a checkpoint's metadata; every error is a checkpoint error.
pub(crate) struct MetaReader<'a> {
    m: &'a HashMap<String, String>,
}

impl<'a> MetaReader<'a> {
    /// Checks kind and format; `what` names the model in the errors.
    pub(crate) fn open(
        m: &'a HashMap<String, String>,
        kind: &str,
        format: u32,
        what: &str,
    ) -> Result<Self> {
        let r = MetaReader { m };
        let k = r.text(KIND)?;
        if k != kind {
            return Err(problem(format!(
                "metadata `elast.{KIND}` is `{k}`, not `{kind}` (not {what})"
            )));
        }
        let f: u32 = r
            .text(FORMAT)?
            .parse()
            .map_err(|_| problem(format!("metadata `elast.{FORMAT}` is not a number")))?;
        if f != format {
            return Err(problem(format!(
                "{what}: checkpoint format {f}; this elast reads format {format}"
            )));
        }
        Ok(r)
    }

    /// `elast.{k}`, which must be present.
    pub(crate) fn text(&self, k: &str) -> Result<&'a String> {
        self.m
            .get(&key(k))
            .ok_or_else(|| problem(format!("metadata `elast.{k}` is missing")))
    }

    /// `elast.{k}` as a count.
    pub(crate) fn count(&self, k: &str) -> Result<usize> {
        let v = self.text(k)?;
        v.parse()
            .map_err(|_| problem(format!("metadata `elast.{k}` is `{v}`, not a count")))
    }

    /// `elast.{k}` as a number that is not NaN.
    pub(crate) fn number<T: std::str::FromStr + Into<f64> + Copy>(&self, k: &str) -> Result<T> {
        let v: T = self
            .text(k)?
            .parse()
            .map_err(|_| problem(format!("metadata `elast.{k}` is not a number")))?;
        if v.into().is_nan() {
            return Err(problem(format!("metadata `elast.{k}` is NaN")));
        }
        Ok(v)
    }

    /// `elast.{k}` as `true` / `false`.
    pub(crate) fn boolean(&self, k: &str) -> Result<bool> {
        match self.text(k)?.as_str() {
            "true" => Ok(true),
            "false" => Ok(false),
            other => Err(problem(format!(
                "metadata `elast.{k}` is `{other}`, not a boolean"
            ))),
        }
    }

    /// The env of the training data.
    pub(crate) fn env(&self) -> Result<String> {
        self.text(ENV).cloned()
    }

    /// The block layout, if any.
    pub(crate) fn layout(&self) -> Option<String> {
        self.m.get(&key(LAYOUT)).cloned()
    }

    /// The elast version that wrote it.
    pub(crate) fn elast_version(&self) -> Result<String> {
        self.text(ELAST_VERSION).cloned()
    }

    /// The training configuration.
    pub(crate) fn config<C: DeserializeOwned>(&self) -> Result<C> {
        serde_json::from_str(self.text(CONFIG)?)
            .map_err(|e| problem(format!("metadata `elast.{CONFIG}`: {e}")))
    }
}
