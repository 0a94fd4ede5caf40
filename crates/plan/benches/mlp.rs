//! Throughput of the MLP kernel at the planner's network sizes.

use divan::Bencher;
use elast_plan::mlp::{Isa, Mlp, MlpScratch};

fn main() {
    divan::main();
}

fn bench_net(b: Bencher, dims: &[usize], rows: usize, isa: Isa) {
    let mut mlp = Mlp::random(dims, 1).expect("valid dims");
    if mlp.set_isa(isa).is_err() {
        return;
    }
    let input: Vec<f32> = (0..rows * dims[0])
        .map(|i| ((i * 37 % 101) as f32) / 50.0 - 1.0)
        .collect();
    let mut out = vec![0.0; rows * mlp.output_dim()];
    let mut scratch = MlpScratch::new();
    b.counter(divan::counter::ItemsCount::new(
        rows * mlp.macs_per_row() * 2,
    ))
    .bench_local(|| {
        mlp.forward(divan::black_box(&input), &mut out, &mut scratch)
            .expect("sizes match");
    });
}

const ISAS: [Isa; 3] = [Isa::Portable, Isa::Avx2Fma, Isa::Avx512];

/// Forward-model member: [z(8), a(2)] -> 4x64 -> delta(8).
#[divan::bench(args = [1, 16, 64, 256], consts = [0, 1, 2])]
fn forward_member<const I: usize>(b: Bencher, rows: usize) {
    bench_net(b, &[10, 64, 64, 64, 64, 8], rows, ISAS[I]);
}

/// Density: [z(8), z'(8)] -> 4x64 -> log p.
#[divan::bench(args = [1, 16, 64, 256], consts = [0, 1, 2])]
fn density<const I: usize>(b: Bencher, rows: usize) {
    bench_net(b, &[16, 64, 64, 64, 64, 1], rows, ISAS[I]);
}
