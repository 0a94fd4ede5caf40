//! The encoder's inverse-dynamics term (`encoder.inverse_weight`) is
//! trained with Eq. 1: on held-out pairs its prediction of the action from
//! `(z_t, z_{t+1})` falls well below the error of predicting no action (an
//! untrained head sits at or above it).

mod support;

use elast_learn::{Progress, TrainConfig};
use elast_sim::dataset::CollectSize;
use support::dataset;

#[test]
fn the_inverse_term_learns_the_action_from_pairs_of_latents() {
    elast_learn::tune_malloc();
    let size = CollectSize {
        contexts: 1,
        episodes_per_context: 60,
        episode_len: 25,
    };
    let ds = dataset("block-s", size, 6);
    let mut cfg = TrainConfig::quick();
    cfg.encoder.inverse_weight = 1.0;
    cfg.encoder.stage.max_epochs = 4;
    cfg.encoder.stage.batch_size = 64;
    cfg.ensemble.stage.max_epochs = 1;
    cfg.density.stage.max_epochs = 1;
    cfg.policy.stage.max_epochs = 1;
    cfg.bc_policy.max_epochs = 1;
    let trained = elast_learn::train(&ds, &cfg, Progress::Lines).expect("train");
    let encoder = trained
        .report
        .stages
        .iter()
        .find(|s| s.name == "encoder")
        .expect("an encoder stage");
    let kept = encoder.best().expect("a kept epoch");
    let inverse = kept["inverse"];
    // The error of predicting no action: the mean squared norm of an action.
    let d = ds.meta.action_dim;
    let zero =
        ds.actions.iter().map(|a| f64::from(a * a)).sum::<f64>() / (ds.actions.len() / d) as f64;
    let first = encoder.epochs[0].val["inverse"];
    eprintln!(
        "held-out inverse error {first:.3} after epoch 1, {inverse:.3} kept, against {zero:.3} \
         for no action"
    );
    // Measured: 0.73 after the first epoch, 0.54 after the fourth, 0.77
    // for no action.
    assert!(
        inverse < 0.85 * zero,
        "inverse {inverse} against zero {zero}"
    );
    assert!(inverse < first, "not learning: {first} -> {inverse}");
}
