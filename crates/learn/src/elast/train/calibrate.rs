//! Thresholds `tau_t`, `tau_e` and radii from the training data, measured
//! with the planner's kernel.

use std::collections::BTreeMap;

use elast_plan::{LatentModel, MlpLatentModel, ModelThresholds, percentile};
use rand::RngExt;
use tch::Tensor;

use super::report::FinalMetrics;
use crate::common::nets::tensor_to_vec;
use crate::common::seed::{ElastStream, stream};
use crate::elast::config::TrainConfig;
use crate::elast::latents::Latents;
use crate::error::{LearnError, Result};
use crate::stats;

/// Thresholds from the training transitions, evaluated by the planner's
/// kernel context by context; plus final validation numbers.
pub(super) fn calibrate(
    model: &mut MlpLatentModel,
    cfg: &TrainConfig,
    lat: &Latents,
    codes: Option<&Tensor>,
) -> Result<(ModelThresholds, FinalMetrics)> {
    let d = lat.d;
    let z = tensor_to_vec(&lat.z)?;
    let a = tensor_to_vec(&lat.a)?;
    let da = lat.a.size()[1] as usize;
    let code_rows = codes.map(tensor_to_vec).transpose()?;
    let dc = lat.dc;
    // Group transitions by context so that each group runs with its code set.
    let mut groups: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for &t in &lat.train {
        groups.entry(lat.ctx[t]).or_default().push(t);
    }
    let eval = |model: &mut MlpLatentModel,
                idx: &[usize],
                ctx: usize,
                pairs: &[(usize, usize)]|
     -> Result<(Vec<f32>, Vec<f32>)> {
        if let Some(rows) = &code_rows {
            model.set_context(&rows[ctx * dc..(ctx + 1) * dc])?;
        }
        let mut zs = Vec::with_capacity(idx.len() * d);
        let mut zn = Vec::with_capacity(idx.len() * d);
        let mut acts = Vec::with_capacity(idx.len() * da);
        for (&t, &(from, to)) in idx.iter().zip(pairs) {
            zs.extend_from_slice(&z[from * d..(from + 1) * d]);
            zn.extend_from_slice(&z[to * d..(to + 1) * d]);
            acts.extend_from_slice(&a[t * da..(t + 1) * da]);
        }
        let n = idx.len();
        let mut psi = vec![0.0; n];
        model
            .log_density(&zs, &zn, &mut psi)
            .map_err(|e| LearnError::Input(e.to_string()))?;
        let mut next = vec![0.0; n * d];
        let mut unc = vec![0.0; n];
        model
            .expand(&zs, &acts, &mut next, &mut unc)
            .map_err(|e| LearnError::Input(e.to_string()))?;
        Ok((psi, unc))
    };
    let mut psi_all = Vec::new();
    let mut unc_all = Vec::new();
    let mut step_sum = 0.0f64;
    for (&ctx, idx) in &groups {
        let pairs: Vec<(usize, usize)> = idx.iter().map(|&t| (t, t + 1)).collect();
        let (psi, unc) = eval(model, idx, ctx, &pairs)?;
        psi_all.extend(psi);
        unc_all.extend(unc);
        for &t in idx {
            step_sum += f64::from(elast_plan::dist(
                &z[t * d..(t + 1) * d],
                &z[(t + 1) * d..(t + 2) * d],
            ));
        }
    }
    let r_neigh = (step_sum / lat.train.len() as f64) as f32;
    let tau_t = percentile(&psi_all, cfg.density.percentile)
        .ok_or_else(|| LearnError::Data("density values contain NaN".into()))?;
    let tau_e = percentile(&unc_all, cfg.uncertainty_percentile)
        .ok_or_else(|| LearnError::Data("uncertainties contain NaN".into()))?;
    // Validation: real transitions against shuffled pairs (same context).
    let mut vgroups: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for &t in &lat.val {
        vgroups.entry(lat.ctx[t]).or_default().push(t);
    }
    let mut rng = stream(cfg.seed, ElastStream::Calibrate);
    let (mut pos, mut neg, mut unc_val) = (Vec::new(), Vec::new(), Vec::new());
    for (&ctx, idx) in &vgroups {
        let real: Vec<(usize, usize)> = idx.iter().map(|&t| (t, t + 1)).collect();
        let shuffled: Vec<(usize, usize)> = idx
            .iter()
            .map(|&t| (t, idx[rng.random_range(0..idx.len())] + 1))
            .collect();
        let (p, u) = eval(model, idx, ctx, &real)?;
        let (q, _) = eval(model, idx, ctx, &shuffled)?;
        pos.extend(p.iter().map(|&v| f64::from(v)));
        neg.extend(q.iter().map(|&v| f64::from(v)));
        unc_val.extend(u.iter().map(|&v| f64::from(v)));
    }
    let fm = FinalMetrics {
        val_density_auc_shuffled: stats::auc(&pos, &neg),
        val_ensemble_uncertainty: unc_val.iter().sum::<f64>() / unc_val.len().max(1) as f64,
        ..FinalMetrics::default()
    };
    Ok((ModelThresholds::new(tau_t, tau_e, r_neigh), fm))
}
