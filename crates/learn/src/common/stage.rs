//! The training-stage runner every network of this crate is trained with:
//! Adam, epochs with early stopping on the validation `loss`, the best
//! epoch's weights restored at the end; and the report it writes.

use std::time::Instant;

use indicatif::ProgressBar;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::Tensor;
use tch::nn::{self, OptimizerConfig, VarStore};

use super::metrics::{Mean, Metrics, fmt_metrics};
use crate::elast::config::StageConfig;
use crate::error::{LearnError, Result};
use crate::progress::Progress;

/// One epoch of one network.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EpochRecord {
    /// 1-based epoch.
    pub epoch: usize,
    /// Training-split means over the epoch's batches (`loss` and others).
    pub train: Metrics,
    /// Validation metrics after the epoch.
    pub val: Metrics,
    /// Wall time of the epoch (training and validation).
    pub seconds: f64,
}

/// The training of one network.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StageReport {
    /// `context_ae`, `encoder`, `ensemble`, `density`, `policy`, ...
    pub name: String,
    /// Every epoch run.
    pub epochs: Vec<EpochRecord>,
    /// The epoch whose weights were kept (lowest validation loss).
    pub best_epoch: usize,
    /// Stopped by early stopping rather than by `max_epochs`.
    pub stopped_early: bool,
    /// Wall time of the stage.
    pub seconds: f64,
}

impl StageReport {
    /// Median of one training metric over the epochs (throughputs).
    pub fn median_train(&self, key: &str) -> f64 {
        crate::stats::median(
            &self
                .epochs
                .iter()
                .filter_map(|e| e.train.get(key).copied())
                .collect::<Vec<_>>(),
        )
    }

    /// Validation metrics of the kept epoch.
    pub fn best(&self) -> Option<&Metrics> {
        self.epochs
            .iter()
            .find(|e| e.epoch == self.best_epoch)
            .map(|e| &e.val)
    }
}

/// What the best epoch's snapshot holds.
///
/// The two differ for networks with batch norm: its running statistics are
/// variables but not trainable. ELAST's stages (and the BC baselines) have
/// always restored only the trainable parameters, HTM's every variable;
/// each keeps its own choice so that trained weights stay as they were.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Restore {
    /// `VarStore::trainable_variables` (ELAST, CPC-BC, Visual-BC).
    Trainable,
    /// Every variable, batch-norm statistics included (HTM).
    AllVariables,
}

/// One stage's settings for [`run_stage`].
pub(crate) struct Stage<'a> {
    /// Name in the report and on the progress bar.
    pub name: &'a str,
    /// Optimisation and stopping.
    pub cfg: &'a StageConfig,
    /// Optimiser steps one epoch takes (for the epoch cap and the bar).
    pub steps_per_epoch: usize,
    /// What the kept epoch restores.
    pub restore: Restore,
    /// The variables it trains.
    pub vs: &'a VarStore,
    /// Where it reports.
    pub progress: Progress,
}

impl<'a> Stage<'a> {
    pub(crate) fn new(
        name: &'a str,
        cfg: &'a StageConfig,
        steps_per_epoch: usize,
        restore: Restore,
        vs: &'a VarStore,
        progress: Progress,
    ) -> Self {
        Stage {
            name,
            cfg,
            steps_per_epoch,
            restore,
            vs,
            progress,
        }
    }
}

/// Runs epochs of `train_epoch` with early stopping on the `loss` that
/// `validate` (called with the 1-based epoch, without gradients) reports.
///
/// An epoch whose validation metrics hold `warmup` = 1 (HTM's KL warm-up)
/// neither counts for patience nor stays the best once a later epoch
/// exists; stages that never report `warmup` are unaffected.
pub(crate) fn run_stage(
    stage: Stage<'_>,
    mut train_epoch: impl FnMut(&mut nn::Optimizer, &ProgressBar) -> Result<Metrics>,
    mut validate: impl FnMut(usize) -> Result<Metrics>,
) -> Result<StageReport> {
    let (name, cfg, vs, progress) = (stage.name, stage.cfg, stage.vs, stage.progress);
    let steps_per_epoch = stage.steps_per_epoch;
    let t0 = Instant::now();
    let mut opt = nn::Adam::default().build(vs, cfg.lr)?;
    let vars: Vec<Tensor> = match stage.restore {
        Restore::Trainable => vs.trainable_variables(),
        Restore::AllVariables => {
            let mut v: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
            v.sort_by(|a, b| a.0.cmp(&b.0));
            v.into_iter().map(|(_, t)| t).collect()
        }
    };
    let max_epochs = cfg.epochs(steps_per_epoch);
    let bar = progress.bar(name, (max_epochs * steps_per_epoch) as u64);
    // (loss, epoch, in warm-up, variables)
    let mut best: Option<(f64, usize, bool, Vec<Tensor>)> = None;
    let mut epochs = Vec::new();
    let mut stopped_early = false;
    for epoch in 1..=max_epochs {
        let te = Instant::now();
        bar.set_message(format!("epoch {epoch}/{max_epochs}"));
        let train = train_epoch(&mut opt, &bar)?;
        let val = tch::no_grad(|| validate(epoch))?;
        let loss = val.get("loss").copied().unwrap_or(f64::INFINITY);
        if !loss.is_finite() {
            return Err(LearnError::Data(format!(
                "{name}: validation loss became {loss} in epoch {epoch} (diverged)"
            )));
        }
        let warming = val.get("warmup").is_some_and(|&w| w > 0.5);
        let improved = best
            .as_ref()
            .is_none_or(|(b, _, w, _)| loss < *b || (*w && !warming));
        if improved {
            let snap = tch::no_grad(|| vars.iter().map(|p| p.detach().copy()).collect());
            best = Some((loss, epoch, warming, snap));
        }
        let seconds = te.elapsed().as_secs_f64();
        progress.line(
            &bar,
            &format!(
                "{name:>10} epoch {epoch:>3}/{max_epochs}  train: {} | val: {}{}  ({seconds:.1} s)",
                fmt_metrics(&train),
                fmt_metrics(&val),
                if improved { " *" } else { "" }
            ),
        );
        epochs.push(EpochRecord {
            epoch,
            train,
            val,
            seconds,
        });
        let best_epoch = best.as_ref().map_or(epoch, |b| b.1);
        if !warming && epoch - best_epoch >= cfg.patience && epoch < max_epochs {
            stopped_early = true;
            break;
        }
    }
    bar.finish_and_clear();
    let (_, best_epoch, _, snap) =
        best.ok_or_else(|| LearnError::Data(format!("{name}: no epoch ran")))?;
    tch::no_grad(|| {
        for (p, s) in vars.iter().zip(&snap) {
            p.shallow_clone().copy_(s);
        }
    });
    Ok(StageReport {
        name: name.to_string(),
        epochs,
        best_epoch,
        stopped_early,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// [`run_stage`] for the stages whose every epoch starts by shuffling their
/// batch order `order` with their stream `rng`: `train_epoch` gets the
/// shuffled order, and the stream for any further draws of the epoch.
pub(crate) fn run_shuffled(
    stage: Stage<'_>,
    (order, rng): (&mut [usize], &mut ChaCha8Rng),
    mut train_epoch: impl FnMut(
        &mut nn::Optimizer,
        &ProgressBar,
        &[usize],
        &mut ChaCha8Rng,
    ) -> Result<Metrics>,
    validate: impl FnMut(usize) -> Result<Metrics>,
) -> Result<StageReport> {
    run_stage(
        stage,
        |opt, bar| {
            order.shuffle(rng);
            train_epoch(opt, bar, order, rng)
        },
        validate,
    )
}

/// One batch's loss and the metrics to average over the epoch (`loss`
/// among them).
pub(crate) type BatchOut = (Tensor, Vec<(&'static str, f64)>);

/// The body of a training epoch: an Adam step on each batch's loss (from
/// `step`), the metrics averaged over the batches.
pub(crate) fn train_batches<B>(
    opt: &mut nn::Optimizer,
    bar: &ProgressBar,
    batches: impl IntoIterator<Item = B>,
    mut step: impl FnMut(B) -> Result<BatchOut>,
) -> Result<Metrics> {
    let mut mean = Mean::default();
    for b in batches {
        let (loss, metrics) = step(b)?;
        opt.backward_step(&loss);
        mean.add(&metrics);
        bar.inc(1);
    }
    Ok(mean.finish())
}

/// Batches of `b` from `order` (the remainder is dropped, unless it is all
/// there is), so that every InfoNCE batch has the same chance level.
pub(crate) fn batches(order: &[usize], b: usize) -> Vec<&[usize]> {
    if order.len() <= b {
        return vec![order];
    }
    order.chunks_exact(b).collect()
}

/// A stage's batch order (to be shuffled every epoch), batch size (at most
/// the number of items) and steps per epoch (the remainder is dropped).
pub(crate) fn batch_plan(items: &[usize], batch_size: usize) -> (Vec<usize>, usize, usize) {
    let b = batch_size.min(items.len());
    (items.to_vec(), b, items.len() / b)
}
