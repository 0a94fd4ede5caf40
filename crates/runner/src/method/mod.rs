//! The methods of Table 1, one file each: what it needs trained, where its
//! files live ([`Method::model_file`]) and its agent.
//!
//! A method is a [`Method`] (`id.rs`); its name is parsed in one place
//! (`Method::from_str`) and written by [`Method::name`] (the names of
//! records, tables and the command line: `elast`, `cpc-cem`, ...).

pub mod cpc_bc;
pub mod cpc_cem;
pub mod elast;
pub mod htm;
pub(crate) mod id;
pub mod oracle;
pub mod random;
pub mod visual_bc;

use std::path::{Path, PathBuf};
use std::time::Instant;

use elast_control::Agent;
use elast_learn::Progress;

pub use id::{Method, UnknownMethod};

use crate::layout::RunLayout;
use crate::provenance::{self, Record, Status};
use crate::{Result, RunError};

impl Method {
    /// The paper's Table 1 row of the method (mean, std per column), if the
    /// paper has one.
    pub fn paper_row(self) -> Option<[(f64, f64); 6]> {
        match self {
            Method::Elast | Method::ElastPaper | Method::ElastRt => Some(elast::PAPER),
            Method::CpcCem | Method::CpcCemEnsemble => Some(cpc_cem::PAPER),
            Method::CpcBc => Some(cpc_bc::PAPER),
            Method::Htm => Some(htm::PAPER),
            Method::VisualBc => Some(visual_bc::PAPER),
            Method::Random => Some(random::PAPER),
            Method::Oracle => None,
        }
    }

    /// The checkpoint the method acts with in run folder `run`, if it needs one.
    pub fn model_file(self, run: &RunLayout) -> Option<PathBuf> {
        match self {
            Method::Elast
            | Method::ElastPaper
            | Method::ElastRt
            | Method::CpcCem
            | Method::CpcCemEnsemble
            | Method::CpcBc => Some(run.elast_model()),
            Method::VisualBc => Some(run.visual_bc_model()),
            Method::Htm => Some(run.htm_model()),
            Method::Random | Method::Oracle => None,
        }
    }

    /// Which ELAST-MPC variant the method is, if it is one.
    pub fn elast_variant(self) -> Option<elast::Variant> {
        match self {
            Method::Elast => Some(elast::Variant::Tuned),
            Method::ElastPaper => Some(elast::Variant::Paper),
            Method::ElastRt => Some(elast::Variant::RealTime),
            _ => None,
        }
    }

    /// The method's agent in `world` (only the oracle looks at the world
    /// itself; ELAST takes its env's settings by name).
    /// `model` is its checkpoint's bytes (each worker thread decodes its own
    /// copy).
    pub fn agent(self, world: &elast_sim::World, model: Option<&[u8]>) -> Result<Box<dyn Agent>> {
        let env = world.name();
        let bytes = || model.ok_or(RunError::MissingModel { method: self });
        Ok(match self {
            Method::Elast | Method::ElastPaper | Method::ElastRt => Box::new(elast::agent_with(
                elast::shared(bytes()?)?,
                env,
                self.elast_variant().unwrap_or(elast::Variant::Tuned),
            )),
            Method::CpcCem => cpc_cem::agent(bytes()?)?,
            Method::CpcCemEnsemble => cpc_cem::ensemble_agent(bytes()?)?,
            Method::CpcBc => cpc_bc::agent(bytes()?)?,
            Method::VisualBc => visual_bc::agent(bytes()?)?,
            Method::Htm => htm::agent(bytes()?)?,
            Method::Random => random::agent(),
            Method::Oracle => oracle::agent(world)?,
        })
    }
}

/// What a run trains, and how.
#[derive(Clone, Copy)]
pub struct TrainPlan<'a> {
    /// The world's name (what env-specific presets key on).
    pub env: &'a str,
    pub run: &'a RunLayout,
    pub data: &'a Path,
    /// The id of the dataset's record ([`crate::provenance`]).
    pub data_id: &'a str,
    pub seed: u64,
    pub quick: bool,
    /// The convolutions' arithmetic in training (ELAST's encoder,
    /// Visual-BC's), replacing the preset's; `None`: the preset's.
    pub precision: Option<elast_learn::Precision>,
    pub progress: Progress,
}

/// The quick and full presets of a method's training config.
pub(crate) trait Presets: Sized {
    fn quick() -> Self;
    fn full() -> Self;
    fn seed(&mut self) -> &mut u64;
    /// Sets the arithmetic of the config's convolutions (a no-op for a
    /// config without a precision setting).
    fn set_precision(&mut self, precision: elast_learn::Precision);
}

macro_rules! presets {
    ($($t:ty => |$c:ident, $p:ident| $set:expr),*) => {$(
        impl Presets for $t {
            fn quick() -> Self {
                <$t>::quick()
            }
            fn full() -> Self {
                <$t>::full()
            }
            fn seed(&mut self) -> &mut u64 {
                &mut self.seed
            }
            fn set_precision(&mut self, $p: elast_learn::Precision) {
                let $c = self;
                $set
            }
        }
    )*};
}
presets!(
    elast_learn::TrainConfig => |c, p| c.encoder.precision = p,
    elast_learn::VisualBcConfig => |c, p| c.precision = p,
    // HTM's convolutions stay f32: bf16 was slower there (README, "Design
    // choices").
    elast_learn::htm::HtmConfig => |_c, _p| {}
);

impl TrainPlan<'_> {
    /// The plan's preset of a method's config, seeded with the run seed.
    pub(crate) fn config<C: Presets>(&self) -> C {
        let mut cfg = if self.quick { C::quick() } else { C::full() };
        *cfg.seed() = self.seed;
        if let Some(p) = self.precision {
            cfg.set_precision(p);
        }
        cfg
    }

    /// What a training stage with `cfg` on the plan's dataset records.
    pub(crate) fn record<C: serde::Serialize>(&self, stage: Stage, cfg: &C) -> Result<Record> {
        let config = serde_json::to_value(cfg)
            .map_err(|e| RunError::Invalid(format!("{} config: {e}", stage.label())))?;
        let preset = if self.quick { "quick" } else { "full" };
        Ok(Record::new(
            stage.label(),
            serde_json::json!({ "preset": preset, "config": config }),
        )
        .input("data", self.data_id))
    }

    /// Trains a stage unless `artifact` is there from the same settings:
    /// `train` gets the run's dataset and writes the artifact; the time it
    /// took goes to `timing` (a file of the stage's folder).
    pub(crate) fn ensure(
        &self,
        artifact: &Path,
        timing: &Path,
        record: &Record,
        train: impl FnOnce(elast_sim::dataset::Dataset) -> Result<()>,
    ) -> Result<Status> {
        provenance::ensure(artifact, record, || {
            let ds = elast_sim::dataset::Dataset::load(self.data)?;
            let began = Instant::now();
            train(ds)?;
            crate::io::write_timing(timing, began)
        })
    }
}

/// One training stage of a run, in the order a run trains them (Visual-BC
/// after ELAST: on context envs it borrows ELAST's context autoencoder).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// The ELAST checkpoint (for ELAST, CPC-CEM and CPC-BC: it holds the
    /// CPC-BC goal policy too).
    Elast,
    VisualBc,
    Htm,
}

impl Stage {
    /// The stages `methods` need, in training order.
    pub fn needed_by(methods: &[Method]) -> Vec<Stage> {
        let any = |f: fn(Method) -> bool| methods.iter().any(|&m| f(m));
        let mut stages = Vec::new();
        // Visual-BC borrows the ELAST model's context autoencoder (on context
        // envs), so that both see the same context code: ELAST trains first.
        if any(Method::uses_elast_model) || any(|m| m == Method::VisualBc) {
            stages.push(Stage::Elast);
        }
        if any(|m| m == Method::VisualBc) {
            stages.push(Stage::VisualBc);
        }
        if any(|m| m == Method::Htm) {
            stages.push(Stage::Htm);
        }
        stages
    }

    /// The name of the stage in progress lines.
    pub fn label(self) -> &'static str {
        match self {
            Stage::Elast => "train",
            Stage::VisualBc => "train visual-bc",
            Stage::Htm => "train htm",
        }
    }

    /// The stage's artifact in run folder `run`.
    pub fn artifact(self, run: &RunLayout) -> PathBuf {
        match self {
            Stage::Elast => run.elast_model(),
            Stage::VisualBc => run.visual_bc_model(),
            Stage::Htm => run.htm_model(),
        }
    }

    /// The stage's artifact and the record its training writes.
    pub fn model_record(self, plan: &TrainPlan) -> Result<(PathBuf, Record)> {
        match self {
            Stage::Elast => elast::model_record(plan),
            Stage::VisualBc => visual_bc::model_record(plan),
            Stage::Htm => htm::model_record(plan),
        }
    }

    /// Trains the stage unless its artifact is there from the same settings
    /// and data; returns the artifact and how it stood.
    pub fn ensure(self, plan: &TrainPlan) -> Result<(PathBuf, Status)> {
        match self {
            Stage::Elast => elast::ensure_model(plan),
            Stage::VisualBc => visual_bc::ensure_model(plan),
            Stage::Htm => htm::ensure_model(plan),
        }
    }
}
