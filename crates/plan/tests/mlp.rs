//! The MLP kernel against a naive reference, and its file format.

use std::collections::HashMap;

use elast_plan::mlp::{
    Activation, Isa, LayerWeights, Mlp, MlpError, MlpScratch, TensorFile, mlps_to_bytes,
};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use safetensors::tensor::{Dtype, TensorView};

/// Straight from the definition, in f64.
fn reference(mlp: &Mlp, input: &[f32]) -> Vec<f32> {
    let din = mlp.input_dim();
    let n = input.len() / din;
    let mut rows: Vec<Vec<f64>> = (0..n)
        .map(|r| {
            input[r * din..(r + 1) * din]
                .iter()
                .map(|&v| f64::from(v))
                .collect()
        })
        .collect();
    for k in 0..mlp.num_layers() {
        let l = mlp.layer(k).expect("layer");
        for row in &mut rows {
            let out: Vec<f64> = (0..l.out_dim)
                .map(|o| {
                    let s: f64 = f64::from(l.bias[o])
                        + (0..l.in_dim)
                            .map(|i| f64::from(l.weight[o * l.in_dim + i]) * row[i])
                            .sum::<f64>();
                    match l.activation {
                        Activation::Identity => s,
                        Activation::Tanh => s.tanh(),
                        Activation::LeakyRelu { slope } => {
                            if s < 0.0 {
                                s * f64::from(slope)
                            } else {
                                s
                            }
                        }
                    }
                })
                .collect();
            *row = out;
        }
    }
    rows.into_iter().flatten().map(|v| v as f32).collect()
}

fn random_input(n: usize, d: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n * d).map(|_| rng.random_range(-2.0f32..2.0)).collect()
}

fn isas() -> Vec<Isa> {
    [Isa::Portable, Isa::Avx2Fma, Isa::Avx512]
        .into_iter()
        .filter(|i| i.is_supported())
        .collect()
}

fn close(a: &[f32], b: &[f32], what: &str) {
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= 1e-4 * (1.0 + y.abs()),
            "{what}[{i}]: {x} vs reference {y}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Any widths (narrow, padded, wide), any batch size, every instruction
    /// set of this machine, every activation.
    #[test]
    fn kernel_matches_reference(
        dims in prop::collection::vec(1usize..80, 2..6),
        rows in 0usize..23,
        seed in any::<u64>(),
        hidden in prop_oneof![Just(Activation::LEAKY_RELU), Just(Activation::Tanh),
                              Just(Activation::Identity), Just(Activation::LeakyRelu { slope: 0.2 })],
        output in prop_oneof![Just(Activation::Identity), Just(Activation::Tanh)],
    ) {
        let mut mlp = Mlp::random(&dims, seed).expect("valid dims").with_activations(hidden, output);
        let input = random_input(rows, dims[0], seed ^ 1);
        let want = reference(&mlp, &input);
        for isa in isas() {
            mlp.set_isa(isa).expect("supported");
            let mut out = vec![f32::NAN; rows * mlp.output_dim()];
            let n = mlp.forward(&input, &mut out, &mut MlpScratch::new()).expect("sizes match");
            prop_assert_eq!(n, rows);
            close(&out, &want, &format!("{isa:?}"));
        }
    }
}

/// The paper's sizes with large batches (the planner's regime), and the two
/// FMA paths agree to the bit.
#[test]
fn paper_sizes_and_fma_paths_agree_bitwise() {
    for dims in [
        [10, 64, 64, 64, 64, 8],
        [16, 64, 64, 64, 64, 1],
        [18, 64, 64, 64, 64, 2],
    ] {
        let mut mlp = Mlp::random(&dims, 3).expect("valid dims");
        let input = random_input(301, dims[0], 9);
        let want = reference(&mlp, &input);
        let mut outs = Vec::new();
        let mut scratch = MlpScratch::new();
        for isa in isas() {
            mlp.set_isa(isa).expect("supported");
            let mut out = vec![0.0; 301 * mlp.output_dim()];
            mlp.forward(&input, &mut out, &mut scratch)
                .expect("sizes match");
            close(&out, &want, &format!("{isa:?} {dims:?}"));
            // Row results do not depend on the batch they are computed in.
            let single = mlp.forward_vec(&input[..dims[0]]).expect("sizes match");
            assert_eq!(single, out[..mlp.output_dim()]);
            outs.push((isa, out));
        }
        let fma: Vec<_> = outs.iter().filter(|(i, _)| *i != Isa::Portable).collect();
        for w in fma.windows(2) {
            assert_eq!(w[0].1, w[1].1, "{:?} vs {:?}", w[0].0, w[1].0);
        }
    }
}

#[test]
fn forward_checks_buffer_sizes() {
    let mlp = Mlp::random(&[4, 8, 2], 0).expect("valid dims");
    let mut s = MlpScratch::new();
    let mut out = vec![0.0; 4];
    assert!(matches!(
        mlp.forward(&[0.0; 7], &mut out, &mut s),
        Err(MlpError::Length { .. })
    ));
    assert!(matches!(
        mlp.forward(&[0.0; 8], &mut out[..3], &mut s),
        Err(MlpError::Length { .. })
    ));
    assert_eq!(mlp.forward(&[0.0; 8], &mut out, &mut s).expect("fits"), 2);
    assert_eq!(mlp.forward(&[], &mut [], &mut s).expect("empty batch"), 0);
}

#[test]
fn construction_errors() {
    assert!(matches!(Mlp::random(&[3], 0), Err(MlpError::NoLayers(_))));
    assert!(matches!(
        Mlp::random(&[3, 0, 2], 0),
        Err(MlpError::ZeroDim(_))
    ));
    let layer = |i: usize, o: usize| LayerWeights {
        weight: vec![0.1; i * o],
        bias: vec![0.0; o],
        in_dim: i,
        out_dim: o,
        activation: Activation::Identity,
    };
    assert!(matches!(
        Mlp::new(vec![layer(3, 4), layer(5, 2)]),
        Err(MlpError::BadShape { .. })
    ));
    let mut short = layer(3, 4);
    short.weight.pop();
    assert!(matches!(
        Mlp::new(vec![short]),
        Err(MlpError::Length { .. })
    ));
    let mut nan = layer(3, 4);
    nan.bias[2] = f32::NAN;
    assert!(matches!(Mlp::new(vec![nan]), Err(MlpError::NonFinite(_))));
}

#[test]
fn safetensors_round_trip() {
    let dir = std::env::temp_dir().join(format!("elast-plan-mlp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("nets.safetensors");
    let a = Mlp::random(&[10, 64, 64, 8], 1).expect("valid dims");
    let b = Mlp::random(&[6, 5, 1], 2)
        .expect("valid dims")
        .with_activations(Activation::Tanh, Activation::LeakyRelu { slope: 0.3 });
    let meta = HashMap::from([("env".to_string(), "block-s".to_string())]);
    elast_plan::mlp::save_mlps(&path, &[("fwd", &a), ("pi", &b)], &meta).expect("saves");
    let file = TensorFile::open(&path).expect("opens");
    assert_eq!(
        file.metadata().get("env").map(String::as_str),
        Some("block-s")
    );
    for (prefix, net) in [("fwd", &a), ("pi", &b)] {
        let back = file.mlp(prefix).expect("loads");
        assert_eq!(back.dims(), net.dims());
        assert_eq!(back.activations(), net.activations());
        for k in 0..net.num_layers() {
            assert_eq!(back.layer(k), net.layer(k));
        }
        let x = random_input(5, net.input_dim(), 4);
        assert_eq!(
            back.forward_vec(&x).expect("fits"),
            net.forward_vec(&x).expect("fits")
        );
    }
    assert!(
        file.names()
            .expect("names")
            .contains(&"fwd.0.weight".to_string())
    );
    // Single-network helpers.
    let p2 = dir.join("one.safetensors");
    a.save(&p2, "net").expect("saves");
    assert_eq!(Mlp::load(&p2, "net").expect("loads").dims(), a.dims());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Hand-built files: PyTorch's nn.Sequential indices (0, 2, 4), f64 tensors,
/// and every way a file can be wrong.
fn file_of(tensors: &[(&str, Vec<usize>, Vec<f32>)], meta: &[(&str, &str)]) -> Vec<u8> {
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .iter()
        .map(|(n, s, v)| {
            (
                n.to_string(),
                s.clone(),
                v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            )
        })
        .collect();
    let views: Vec<(String, TensorView<'_>)> = bytes
        .iter()
        .map(|(n, s, b)| {
            (
                n.clone(),
                TensorView::new(Dtype::F32, s.clone(), b).expect("view"),
            )
        })
        .collect();
    let meta: HashMap<String, String> = meta
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    safetensors::serialize(views, Some(meta)).expect("serialises")
}

#[test]
fn torch_sequential_layout_loads() {
    let w0: Vec<f32> = (0..12).map(|i| i as f32 * 0.1).collect();
    let w2: Vec<f32> = vec![1.0, -1.0, 0.5, 2.0];
    let bytes = file_of(
        &[
            ("net.0.weight", vec![4, 3], w0.clone()),
            ("net.0.bias", vec![4], vec![0.0, -5.0, 0.1, 0.2]),
            ("net.2.weight", vec![1, 4], w2.clone()),
            ("net.2.bias", vec![1], vec![0.5]),
        ],
        &[],
    );
    let mlp = TensorFile::from_bytes(bytes)
        .expect("valid")
        .mlp("net")
        .expect("loads");
    assert_eq!(mlp.dims(), vec![3, 4, 1]);
    assert_eq!(
        mlp.activations(),
        vec![Activation::LEAKY_RELU, Activation::Identity]
    );
    let x = [1.0, 2.0, 3.0];
    let h: Vec<f32> = (0..4)
        .map(|o| {
            let b = [0.0, -5.0, 0.1, 0.2][o];
            let s: f32 = b + (0..3).map(|i| w0[o * 3 + i] * x[i]).sum::<f32>();
            if s < 0.0 { 0.01 * s } else { s }
        })
        .collect();
    let want = 0.5 + (0..4).map(|i| w2[i] * h[i]).sum::<f32>();
    let got = mlp.forward_vec(&x).expect("fits")[0];
    assert!((got - want).abs() < 1e-5, "{got} vs {want}");
}

#[test]
fn bad_files_are_clear_errors() {
    let ok_w = || ("n.0.weight", vec![2, 3], vec![0.0; 6]);
    let ok_b = || ("n.0.bias", vec![2], vec![0.0; 2]);
    let load = |bytes: Vec<u8>| TensorFile::from_bytes(bytes).and_then(|f| f.mlp("n"));

    let missing_bias = load(file_of(&[ok_w()], &[]));
    assert!(matches!(&missing_bias, Err(MlpError::MissingTensor(n)) if n == "n.0.bias"));
    assert!(
        missing_bias
            .expect_err("error")
            .to_string()
            .contains("n.0.bias")
    );

    let no_net = load(file_of(&[ok_w(), ok_b()], &[]))
        .and(TensorFile::from_bytes(file_of(&[ok_w(), ok_b()], &[])).and_then(|f| f.mlp("other")));
    assert!(matches!(no_net, Err(MlpError::MissingTensor(n)) if n == "other.0.weight"));

    let bad_bias = load(file_of(&[ok_w(), ("n.0.bias", vec![3], vec![0.0; 3])], &[]));
    assert!(matches!(bad_bias, Err(MlpError::BadShape { name, .. }) if name == "n.0.bias"));

    let rank3 = load(file_of(
        &[("n.0.weight", vec![2, 3, 1], vec![0.0; 6]), ok_b()],
        &[],
    ));
    assert!(matches!(rank3, Err(MlpError::BadShape { name, .. }) if name == "n.0.weight"));

    let unchained = load(file_of(
        &[
            ok_w(),
            ok_b(),
            ("n.1.weight", vec![1, 5], vec![0.0; 5]),
            ("n.1.bias", vec![1], vec![0.0]),
        ],
        &[],
    ));
    assert!(matches!(unchained, Err(MlpError::BadShape { name, .. }) if name == "n.1.weight"));

    let acts = load(file_of(
        &[ok_w(), ok_b()],
        &[("n.activations", "tanh,identity")],
    ));
    assert!(matches!(
        acts,
        Err(MlpError::ActivationCount {
            expected: 1,
            got: 2,
            ..
        })
    ));

    let bad_act = load(file_of(&[ok_w(), ok_b()], &[("n.activations", "relu6")]));
    assert!(matches!(bad_act, Err(MlpError::BadActivation(_))));

    let nan = load(file_of(
        &[("n.0.weight", vec![2, 3], vec![f32::NAN; 6]), ok_b()],
        &[],
    ));
    assert!(matches!(nan, Err(MlpError::NonFinite(_))));

    assert!(matches!(
        TensorFile::from_bytes(b"not a safetensors file".to_vec()),
        Err(MlpError::Format(_))
    ));
    assert!(matches!(
        TensorFile::from_bytes(Vec::new()),
        Err(MlpError::Format(_))
    ));
    assert!(matches!(
        TensorFile::open("/nonexistent/elast.safetensors"),
        Err(MlpError::Io { .. })
    ));

    // An integer tensor is refused by dtype.
    let ints: Vec<u8> = [1i32; 6].iter().flat_map(|x| x.to_le_bytes()).collect();
    let b: Vec<u8> = [0f32; 2].iter().flat_map(|x| x.to_le_bytes()).collect();
    let views = vec![
        (
            "n.0.weight".to_string(),
            TensorView::new(Dtype::I32, vec![2, 3], &ints).expect("view"),
        ),
        (
            "n.0.bias".to_string(),
            TensorView::new(Dtype::F32, vec![2], &b).expect("view"),
        ),
    ];
    let bytes = safetensors::serialize(views, None).expect("serialises");
    assert!(matches!(load(bytes), Err(MlpError::BadDtype { .. })));
}

#[test]
fn activation_names_round_trip() {
    for a in [
        Activation::Identity,
        Activation::Tanh,
        Activation::LEAKY_RELU,
        Activation::LeakyRelu { slope: 0.25 },
    ] {
        assert_eq!(a.to_string().parse::<Activation>().expect("parses"), a);
    }
    assert_eq!(
        "leaky_relu".parse::<Activation>().expect("parses"),
        Activation::LEAKY_RELU
    );
    assert!("leaky_relu:abc".parse::<Activation>().is_err());
}

#[test]
fn bytes_round_trip_keeps_metadata() {
    let a = Mlp::random(&[3, 9, 2], 5).expect("valid dims");
    let meta = HashMap::from([("version".to_string(), "1".to_string())]);
    let bytes = mlps_to_bytes(&[("a", &a)], &meta).expect("serialises");
    let f = TensorFile::from_bytes(bytes).expect("valid");
    assert_eq!(f.metadata().get("version").map(String::as_str), Some("1"));
    assert_eq!(
        f.metadata().get("a.activations").map(String::as_str),
        Some("leaky_relu:0.01,identity")
    );
}
