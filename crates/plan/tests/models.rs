//! The learned-model adapter and the CEM baseline.

use std::collections::HashMap;

use elast_plan::mlp::Mlp;
use elast_plan::toy::ToyModel;
use elast_plan::{
    Cem, CemConfig, CemConfigError, CemCost, CemExecute, ForwardOutput, LatentModel,
    MlpLatentModel, MlpModelError, ModelThresholds, PlanError, Planner, PlannerConfig,
    calibrate_thresholds, dist, percentile,
};

const TH: ModelThresholds = ModelThresholds {
    tau_t: -3.0,
    tau_e: 0.1,
    r_neigh: 0.2,
    r_discard: 0.05,
};

fn ensemble(k: usize, d: usize, a: usize, c: usize) -> Vec<Mlp> {
    (0..k)
        .map(|m| Mlp::random(&[d + a + c, 16, 16, d], 100 + m as u64).expect("valid dims"))
        .collect()
}

#[test]
fn expand_is_ensemble_mean_and_mean_variance() {
    let (d, a, n) = (4, 2, 7);
    let members = ensemble(3, d, a, 0);
    let density = Mlp::random(&[2 * d, 16, 1], 1).expect("valid dims");
    let mut m = MlpLatentModel::new(members.clone(), density.clone(), TH, ForwardOutput::Delta)
        .expect("consistent");
    assert_eq!((m.latent_dim(), m.action_dim(), m.context_dim()), (d, a, 0));
    let z: Vec<f32> = (0..n * d).map(|i| (i as f32 * 0.37).sin()).collect();
    let act: Vec<f32> = (0..n * a).map(|i| (i as f32 * 0.91).cos()).collect();
    let mut next = vec![0.0; n * d];
    let mut unc = vec![0.0; n];
    m.expand(&z, &act, &mut next, &mut unc)
        .expect("sizes match");
    for i in 0..n {
        let mut input = z[i * d..(i + 1) * d].to_vec();
        input.extend_from_slice(&act[i * a..(i + 1) * a]);
        let outs: Vec<Vec<f32>> = members
            .iter()
            .map(|net| net.forward_vec(&input).expect("fits"))
            .collect();
        let mut var_sum = 0.0;
        for j in 0..d {
            let mean = outs.iter().map(|o| o[j]).sum::<f32>() / 3.0;
            var_sum += outs.iter().map(|o| (o[j] - mean).powi(2)).sum::<f32>() / 3.0;
            assert!((next[i * d + j] - (z[i * d + j] + mean)).abs() < 1e-5);
        }
        assert!((unc[i] - var_sum / d as f32).abs() < 1e-6);
    }
    let mut psi = vec![0.0; n];
    m.log_density(&z, &next, &mut psi).expect("sizes match");
    for i in 0..n {
        let mut input = z[i * d..(i + 1) * d].to_vec();
        input.extend_from_slice(&next[i * d..(i + 1) * d]);
        assert_eq!(psi[i], density.forward_vec(&input).expect("fits")[0]);
    }
    // Absolute outputs are the mean itself.
    let mut abs =
        MlpLatentModel::new(members, density, TH, ForwardOutput::Absolute).expect("consistent");
    let mut next_abs = vec![0.0; n * d];
    abs.expand(&z, &act, &mut next_abs, &mut unc)
        .expect("sizes match");
    for k in 0..n * d {
        assert!((next[k] - z[k] - next_abs[k]).abs() < 1e-5);
    }
    assert!(m.expand(&z, &act[1..], &mut next, &mut unc).is_err());
    assert!(m.log_density(&z[1..], &next, &mut psi).is_err());
}

#[test]
fn context_is_fed_to_every_network() {
    let (d, a, c) = (3, 2, 4);
    let mut m = MlpLatentModel::new(
        ensemble(2, d, a, c),
        Mlp::random(&[2 * d + c, 8, 1], 3).expect("valid dims"),
        TH,
        ForwardOutput::Delta,
    )
    .expect("consistent");
    assert_eq!((m.latent_dim(), m.action_dim(), m.context_dim()), (d, a, c));
    let z = [0.1, 0.2, 0.3];
    let act = [0.5, -0.5];
    let run = |m: &mut MlpLatentModel| {
        let mut next = [0.0; 3];
        let mut u = [0.0];
        let mut p = [0.0];
        m.expand(&z, &act, &mut next, &mut u).expect("fits");
        m.log_density(&z, &next, &mut p).expect("fits");
        (next, p[0])
    };
    let before = run(&mut m);
    m.set_context(&[1.0, 2.0, 3.0, 4.0]).expect("right width");
    let after = run(&mut m);
    assert_ne!(before.0, after.0);
    assert_ne!(before.1, after.1);
    assert!(matches!(
        m.set_context(&[1.0]),
        Err(MlpModelError::Shape(_))
    ));
}

#[test]
fn inconsistent_networks_are_refused() {
    let d = 4;
    let density = Mlp::random(&[2 * d, 8, 1], 0).expect("valid dims");
    assert!(MlpLatentModel::new(vec![], density.clone(), TH, ForwardOutput::Delta).is_err());
    let mut mixed = ensemble(2, d, 2, 0);
    mixed.push(Mlp::random(&[d + 3, 8, d], 9).expect("valid dims"));
    assert!(matches!(
        MlpLatentModel::new(mixed, density.clone(), TH, ForwardOutput::Delta),
        Err(MlpModelError::Shape(_))
    ));
    let wide_density = Mlp::random(&[2 * d, 8, 2], 0).expect("valid dims");
    assert!(
        MlpLatentModel::new(ensemble(2, d, 2, 0), wide_density, TH, ForwardOutput::Delta).is_err()
    );
    let no_action = vec![Mlp::random(&[d, 8, d], 0).expect("valid dims")];
    assert!(MlpLatentModel::new(no_action, density, TH, ForwardOutput::Delta).is_err());
}

#[test]
fn model_file_round_trip() {
    let dir = std::env::temp_dir().join(format!("elast-plan-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("model.safetensors");
    let mut m = MlpLatentModel::random(8, 2, 5, 4, 64, 0.1, TH, 3).expect("valid sizes");
    let meta = HashMap::from([("env".to_string(), "block-s".to_string())]);
    m.save(&path, &meta).expect("saves");
    let (mut back, meta_back) = MlpLatentModel::load(&path).expect("loads");
    assert_eq!(meta_back.get("env").map(String::as_str), Some("block-s"));
    assert_eq!(back.thresholds(), TH);
    assert_eq!(back.ensemble().len(), 5);
    assert_eq!(back.forward_output(), ForwardOutput::Delta);
    let z = vec![0.3; 16];
    let a = vec![-0.2; 4];
    let (mut n1, mut n2, mut u1, mut u2) =
        (vec![0.0; 16], vec![0.0; 16], vec![0.0; 2], vec![0.0; 2]);
    m.expand(&z, &a, &mut n1, &mut u1).expect("fits");
    back.expand(&z, &a, &mut n2, &mut u2).expect("fits");
    assert_eq!((n1, u1), (n2, u2));
    // Planning with the loaded model gives the same tree.
    let cfg = PlannerConfig {
        n_iter: 300,
        ..PlannerConfig::default()
    };
    let r1 = Planner::new(cfg.clone())
        .expect("valid")
        .solve_default(&mut m, &[0.0; 8], &[0.5; 8]);
    let r2 = Planner::new(cfg)
        .expect("valid")
        .solve_default(&mut back, &[0.0; 8], &[0.5; 8]);
    assert_eq!(r1.expect("plans").tree, r2.expect("plans").tree);
    // Missing metadata is a clear error.
    elast_plan::mlp::save_mlps(&path, &[("density", m.density())], &HashMap::new()).expect("saves");
    let err = MlpLatentModel::load(&path).expect_err("no metadata");
    assert!(err.to_string().contains("elast.ensemble_size"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn percentiles_and_calibration() {
    let v: Vec<f32> = (0..=100).map(|i| i as f32).collect();
    assert_eq!(percentile(&v, 2.0), Some(2.0));
    assert_eq!(percentile(&v, 98.0), Some(98.0));
    assert_eq!(percentile(&[1.0, 3.0], 50.0), Some(2.0));
    assert_eq!(percentile(&[], 50.0), None);
    assert_eq!(percentile(&[f32::NAN], 50.0), None);

    // On a true model: r_neigh is the mean step, tau_t the 2nd percentile.
    let mut toy = ToyModel::open();
    let z: Vec<f32> = (0..200)
        .map(|i| ((i * 37 % 100) as f32 / 100.0) - 0.5)
        .collect();
    let a: Vec<f32> = (0..200)
        .map(|i| ((i * 53 % 100) as f32 / 50.0) - 1.0)
        .collect();
    let mut next = vec![0.0; 200];
    let mut u = vec![0.0; 100];
    toy.expand(&z, &a, &mut next, &mut u).expect("fits");
    let t = calibrate_thresholds(&mut toy, &z, &a, &next, 2.0, 98.0).expect("calibrates");
    let mean_step = (0..100)
        .map(|i| dist(&z[2 * i..2 * i + 2], &next[2 * i..2 * i + 2]))
        .sum::<f32>()
        / 100.0;
    assert!((t.r_neigh - mean_step).abs() < 1e-5);
    assert!((t.r_discard - 0.25 * t.r_neigh).abs() < 1e-7);
    assert_eq!((t.tau_t, t.tau_e), (0.0, 0.0));
    assert!(calibrate_thresholds(&mut toy, &z, &a[1..], &next, 2.0, 98.0).is_err());
}

#[test]
fn cem_reaches_a_goal_within_its_horizon() {
    let mut model = ToyModel::open();
    let start = [-0.5, -0.4];
    let goal = [0.6, 0.5];
    let runs = [CemCost::Final, CemCost::MinOverRollout]
        .into_iter()
        .flat_map(|c| [(c, CemExecute::Mean), (c, CemExecute::BestSample)]);
    for (cost, execute) in runs {
        let mut cem = Cem::new(CemConfig {
            cost,
            execute,
            ..CemConfig::default()
        })
        .expect("valid");
        let r = cem.plan(&mut model, &start, &goal, None).expect("plans");
        if execute == CemExecute::Mean {
            // The paper's CEM executes the final distribution's mean.
            assert_eq!(r.actions, r.mean);
        } else {
            assert_ne!(r.actions, r.mean);
        }
        assert_eq!(r.actions.len(), 25 * 2);
        assert_eq!(r.predicted.len(), 26 * 2);
        assert!(r.actions.iter().all(|a| (-1.0..=1.0).contains(a)));
        assert!(r.cost < 0.1, "{cost:?} {execute:?}: cost {}", r.cost);
        // The reported cost is the predicted rollout's.
        let fin = &r.predicted[50..];
        match cost {
            CemCost::Final => assert!((dist(fin, &goal) - r.cost).abs() < 1e-6),
            CemCost::MinOverRollout => {
                let m = (0..26)
                    .map(|t| dist(&r.predicted[2 * t..2 * t + 2], &goal))
                    .fold(f32::INFINITY, f32::min);
                assert!((m - r.cost).abs() < 1e-6);
            }
        }
        assert_eq!(r.first_action(), &r.actions[..2]);
        let shifted = r.shifted_mean();
        assert_eq!(shifted.len(), r.mean.len());
        assert_eq!(shifted[..48], r.mean[2..]);
    }
}

#[test]
fn cem_is_deterministic_and_batched() {
    let mut model = MlpLatentModel::random(8, 2, 5, 4, 64, 0.05, TH, 1).expect("valid sizes");
    let run = |model: &mut MlpLatentModel| {
        Cem::new(CemConfig {
            seed: 5,
            ..CemConfig::default()
        })
        .expect("valid")
        .plan(model, &[0.0; 8], &[0.3; 8], None)
        .expect("plans")
    };
    let a = run(&mut model);
    let b = run(&mut model);
    assert_eq!(a, b);
    assert!(a.cost.is_finite());
    // Warm start with the wrong length is an error.
    let mut cem = Cem::new(CemConfig::default()).expect("valid");
    assert!(matches!(
        cem.plan(&mut model, &[0.0; 8], &[0.3; 8], Some(&[0.0; 3])),
        Err(PlanError::Dimension { .. })
    ));
    assert!(
        cem.plan(&mut model, &[0.0; 8], &[0.3; 8], Some(&a.shifted_mean()))
            .is_ok()
    );
}

#[test]
fn cem_config_validation() {
    let with = |f: &dyn Fn(&mut CemConfig)| {
        let mut c = CemConfig::default();
        f(&mut c);
        c.validate()
    };
    assert_eq!(with(&|_| {}), Ok(()));
    assert_eq!(
        with(&|c| c.horizon = 0),
        Err(CemConfigError::Zero("horizon"))
    );
    assert_eq!(with(&|c| c.elites = 0), Err(CemConfigError::Zero("elites")));
    assert!(matches!(
        with(&|c| c.elites = 101),
        Err(CemConfigError::TooManyElites { .. })
    ));
    assert!(matches!(
        with(&|c| c.init_std = -1.0),
        Err(CemConfigError::BadStd { .. })
    ));
    let d = CemConfig::default();
    assert_eq!(
        (d.horizon, d.samples, d.iterations, d.elites),
        (25, 100, 5, 10)
    );
}
