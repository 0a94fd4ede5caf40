//! Tests of the health report's own measures (AUC, linear probe, context
//! share).

use super::*;

#[test]
fn auc_orders_and_ties() {
    assert_eq!(auc(&[2.0, 3.0], &[0.0, 1.0]), 1.0);
    assert_eq!(auc(&[0.0, 1.0], &[2.0, 3.0]), 0.0);
    assert_eq!(auc(&[1.0], &[1.0]), 0.5);
}

#[test]
fn a_linear_target_is_probed_exactly_and_noise_is_not() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let x: Vec<f32> = (0..400 * 3)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect();
    let linear: Vec<f64> = x
        .chunks(3)
        .map(|r| f64::from(2.0 * r[0] - r[2] + 0.5))
        .collect();
    assert!(probe_r2(&x, 3, &linear) > 0.999);
    let noise: Vec<f64> = (0..400).map(|_| rng.random_range(-1.0f64..1.0)).collect();
    assert!(probe_r2(&x, 3, &noise) < 0.1);
}

#[test]
fn context_share_is_one_for_constant_groups_and_small_for_mixed() {
    let z = [0.0f32, 0.0, 1.0, 1.0];
    assert!((between_share(&z, 1, &[(0, 2), (2, 4)]) - 1.0).abs() < 1e-12);
    let z = [0.0f32, 1.0, 0.0, 1.0];
    assert!(between_share(&z, 1, &[(0, 2), (2, 4)]) < 1e-12);
}
