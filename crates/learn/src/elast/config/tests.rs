//! The training configuration's presets, validation and JSON form.
use super::*;

#[test]
fn configs_without_bc_policy_still_parse() {
    let mut v = serde_json::to_value(TrainConfig::quick()).expect("json");
    v.as_object_mut().expect("object").remove("bc_policy");
    let back: TrainConfig = serde_json::from_value(v).expect("parse");
    assert_eq!(back.bc_policy, TrainConfig::full().bc_policy);
    assert_eq!(back.policy, TrainConfig::quick().policy);
}

#[test]
fn ensemble_and_density_widths_override_the_shared_width_only_for_them() {
    let mut c = TrainConfig::full();
    assert_eq!(c.ensemble_dims(26, 16), c.mlp_dims(26, 16));
    c.ensemble.width = Some(128);
    c.density.width = Some(32);
    assert_eq!(c.ensemble_dims(26, 16), vec![26, 128, 128, 128, 128, 16]);
    assert_eq!(c.density_dims(40, 1), vec![40, 32, 32, 32, 32, 1]);
    assert_eq!(c.mlp_dims(40, 2), vec![40, 64, 64, 64, 64, 2]);
    assert_eq!(c.min_width(), 32);
    assert!(c.validate().is_ok());
    c.ensemble.width = Some(0);
    let err = c.validate().unwrap_err().to_string();
    assert!(err.contains("ensemble.width = 0"), "{err}");
    // The default writes no width key, so configs (and the stage records
    // holding them) written before the fields existed compare equal, and
    // they read back as the shared width.
    let v = serde_json::to_value(TrainConfig::full()).expect("json");
    assert!(v["ensemble"].get("width").is_none(), "{}", v["ensemble"]);
    assert!(v["density"].get("width").is_none(), "{}", v["density"]);
    let back: TrainConfig = serde_json::from_value(v).expect("parse");
    assert_eq!(back.ensemble.width, None);
    assert_eq!(back, TrainConfig::full());
    // A set width is written and read back.
    let mut c = TrainConfig::full();
    c.ensemble.width = Some(128);
    let v = serde_json::to_value(&c).expect("json");
    assert_eq!(v["ensemble"]["width"], 128);
    let back: TrainConfig = serde_json::from_value(v).expect("parse");
    assert_eq!(back.ensemble.width, Some(128));
}

#[test]
fn centre_weight_is_checked_and_configs_without_it_read_as_the_papers_loss() {
    let mut c = TrainConfig::full();
    assert_eq!(c.encoder.centre_weight, 0.0);
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        c.encoder.centre_weight = bad;
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains("encoder.centre_weight"), "{err}");
    }
    // A config written before the field existed trained without it.
    let mut v = serde_json::to_value(TrainConfig::full()).expect("json");
    v["encoder"]
        .as_object_mut()
        .expect("object")
        .remove("centre_weight");
    let back: TrainConfig = serde_json::from_value(v).expect("parse");
    assert_eq!(back.encoder.centre_weight, 0.0);
    // 0 is left out of the JSON, so those configs' records still match;
    // a set weight is written and read back.
    let v = serde_json::to_value(TrainConfig::full()).expect("json");
    assert!(
        v["encoder"].get("centre_weight").is_none(),
        "{}",
        v["encoder"]
    );
    let mut c = TrainConfig::full();
    c.encoder.centre_weight = 1.0;
    let v = serde_json::to_value(&c).expect("json");
    assert_eq!(v["encoder"]["centre_weight"], 1.0);
    let back: TrainConfig = serde_json::from_value(v).expect("parse");
    assert_eq!(back.encoder.centre_weight, 1.0);
}

#[test]
fn episode_chunk_must_divide_the_batch_and_is_left_out_when_off() {
    let mut c = TrainConfig::full();
    assert_eq!(c.encoder.episode_chunk, 0);
    let v = serde_json::to_value(&c).expect("json");
    assert!(
        v["encoder"].get("episode_chunk").is_none(),
        "{}",
        v["encoder"]
    );
    for bad in [3, 256] {
        c.encoder.episode_chunk = bad;
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains("encoder.episode_chunk"), "{err}");
    }
    c.encoder.episode_chunk = 8;
    c.validate().expect("8 divides 128");
    let v = serde_json::to_value(&c).expect("json");
    assert_eq!(v["encoder"]["episode_chunk"], 8);
    let back: TrainConfig = serde_json::from_value(v).expect("parse");
    assert_eq!(back, c);
}

#[test]
fn neighbour_share_needs_grouped_batches_and_a_share() {
    let mut c = TrainConfig::full();
    let v = serde_json::to_value(&c).expect("json");
    assert!(v["encoder"].get("neighbour_share").is_none());
    c.encoder.neighbour_share = 0.5;
    // One-context batches (the presets') are groups too.
    c.validate().expect("one-context batches and a share");
    c.encoder.context_batches = false;
    let err = c.validate().unwrap_err().to_string();
    assert!(err.contains("episode_chunk"), "{err}");
    c.encoder.episode_chunk = 8;
    c.validate().expect("chunks and a share");
    for bad in [-0.1, 1.5, f64::NAN] {
        c.encoder.neighbour_share = bad;
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains("encoder.neighbour_share"), "{err}");
    }
}

#[test]
fn forward_init_reads_as_no_change_when_absent_and_names_its_values() {
    let mut c = TrainConfig::full();
    let v = serde_json::to_value(&c).expect("json");
    assert!(
        v["encoder"].get("forward_init").is_none(),
        "{}",
        v["encoder"]
    );
    let back: TrainConfig = serde_json::from_value(v.clone()).expect("parse");
    assert_eq!(back.encoder.forward_init, ForwardInit::NoChange);
    c.encoder.forward_init = ForwardInit::Random;
    let v = serde_json::to_value(&c).expect("json");
    assert_eq!(v["encoder"]["forward_init"], "random");
    assert_eq!(serde_json::from_value::<TrainConfig>(v).expect("parse"), c);
    let mut bad = serde_json::to_value(&c).expect("json");
    bad["encoder"]["forward_init"] = "zero".into();
    let err = serde_json::from_value::<TrainConfig>(bad)
        .unwrap_err()
        .to_string();
    assert!(err.contains("no-change") && err.contains("random"), "{err}");
}

#[test]
fn inverse_weight_is_checked_and_left_out_when_off() {
    let mut c = TrainConfig::full();
    let v = serde_json::to_value(&c).expect("json");
    assert!(
        v["encoder"].get("inverse_weight").is_none(),
        "{}",
        v["encoder"]
    );
    for bad in [-0.5, f64::NAN, f64::INFINITY] {
        c.encoder.inverse_weight = bad;
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains("encoder.inverse_weight"), "{err}");
    }
    c.encoder.inverse_weight = 1.0;
    c.validate().expect("1 is a weight");
    let v = serde_json::to_value(&c).expect("json");
    assert_eq!(v["encoder"]["inverse_weight"], 1.0);
    assert_eq!(serde_json::from_value::<TrainConfig>(v).expect("parse"), c);
}

#[test]
fn only_the_cable_planar_robot_and_block_s_change_the_presets() {
    for preset in [TrainConfig::full(), TrainConfig::quick()] {
        let cable = preset.clone().for_env("cable");
        assert_eq!(cable.encoder.episode_chunk, CABLE_EPISODE_CHUNK);
        assert_eq!(cable.encoder.inverse_weight, TUNED_INVERSE_WEIGHT);
        assert_eq!(cable.encoder.lag_weight, CABLE_LAG_WEIGHT);
        cable.validate().expect("the cable's preset is valid");
        let arm = preset.clone().for_env("planar-robot");
        assert_eq!(
            arm.encoder.episode_chunk, 0,
            "the arm has one-context batches"
        );
        assert_eq!(arm.encoder.inverse_weight, TUNED_INVERSE_WEIGHT);
        assert_eq!(arm.encoder.lag_weight, PLANAR_ROBOT_LAG_WEIGHT);
        arm.validate().expect("planar-robot's preset is valid");
        for tuned in [cable, arm] {
            let mut back = tuned;
            back.encoder.episode_chunk = 0;
            back.encoder.inverse_weight = 0.0;
            back.encoder.lag_weight = 0.0;
            assert_eq!(back, preset, "nothing else changes");
        }
        for env in ["block-asym", "block-param", "my-maze"] {
            assert_eq!(preset.clone().for_env(env), preset, "{env}");
        }
        // block-s: the encoder's cap halved where there is one (the
        // quick preset has none), nothing else.
        let mut block_s = preset.clone().for_env("block-s");
        let cap = preset.encoder.stage.max_steps;
        assert_eq!(
            block_s.encoder.stage.max_steps,
            cap.map(|c| c.min(BLOCK_S_ENCODER_STEPS))
        );
        block_s.encoder.stage.max_steps = cap;
        assert_eq!(block_s, preset, "nothing else changes on block-s");
    }
    assert_eq!(
        TrainConfig::full()
            .for_env("block-s")
            .encoder
            .stage
            .max_steps,
        Some(BLOCK_S_ENCODER_STEPS)
    );
}

#[test]
fn step_cap_cuts_epochs() {
    let s = TrainConfig::full().encoder.stage;
    assert_eq!(s.epochs(168), 18);
    assert_eq!(s.epochs(10), 30);
    assert_eq!(s.epochs(10_000), 1);
}

#[test]
fn lag_term_is_off_and_absent_by_default_and_checks_its_settings() {
    let mut c = TrainConfig::full();
    let v = serde_json::to_value(&c).expect("json");
    assert!(v["encoder"].get("lag_weight").is_none());
    assert!(v["encoder"].get("lag_steps").is_none());
    let back: TrainConfig = serde_json::from_value(v).expect("parse");
    assert_eq!(back.encoder.lag_weight, 0.0);
    assert_eq!(back.encoder.lag_steps, DEFAULT_LAG_STEPS);
    c.encoder.lag_weight = 1.0;
    c.encoder.lag_steps = 4;
    c.validate().expect("a weight and lags up to 4");
    let v = serde_json::to_value(&c).expect("json");
    assert_eq!(v["encoder"]["lag_steps"], 4);
    let back: TrainConfig = serde_json::from_value(v).expect("parse");
    assert_eq!(back, c);
    c.encoder.lag_steps = 1;
    let err = c.validate().unwrap_err().to_string();
    assert!(err.contains("encoder.lag_steps = 1"), "{err}");
    c.encoder.lag_steps = 8;
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        c.encoder.lag_weight = bad;
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains("encoder.lag_weight"), "{err}");
    }
    // Lags without the term would change the record and nothing else.
    c.encoder.lag_weight = 0.0;
    c.encoder.lag_steps = 4;
    let err = c.validate().unwrap_err().to_string();
    assert!(err.contains("encoder.lag_steps = 4 without"), "{err}");
    // The critic's width: absent at `unit`, written and read back as
    // `step`, refused without the term.
    c.encoder.lag_steps = DEFAULT_LAG_STEPS;
    let v = serde_json::to_value(&c).expect("json");
    assert!(v["encoder"].get("lag_scale").is_none());
    c.encoder.lag_weight = 1.0;
    c.encoder.lag_scale = LagScale::Step;
    c.validate().expect("the step-scaled critic");
    let v = serde_json::to_value(&c).expect("json");
    assert_eq!(v["encoder"]["lag_scale"], "step");
    let back: TrainConfig = serde_json::from_value(v).expect("parse");
    assert_eq!(back, c);
    c.encoder.lag_weight = 0.0;
    let err = c.validate().unwrap_err().to_string();
    assert!(err.contains("encoder.lag_scale = step without"), "{err}");
    assert_eq!("step".parse::<LagScale>().expect("parses"), LagScale::Step);
    let err = "wide".parse::<LagScale>().unwrap_err().to_string();
    assert!(err.contains("lag scale `wide`"), "{err}");
}
