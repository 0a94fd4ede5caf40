//! Throughput of HTM's CVAE training step for a few widths (development aid).
//! `cargo run --release -p elast-learn --example htm_bench`
use elast_learn::htm::nets::Cvae;
use tch::nn::{self, OptimizerConfig};
use tch::{Device, Kind, Tensor};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    elast_learn::tune_malloc();
    let variants: [(&str, Vec<usize>, usize); 4] = [
        ("16-256 b64", vec![16, 32, 64, 128, 256], 64),
        ("16-256 b32", vec![16, 32, 64, 128, 256], 32),
        ("8-128 b64", vec![8, 16, 32, 64, 128], 64),
        ("32-512 b64 (authors')", vec![32, 64, 128, 256, 512], 64),
    ];
    for (name, ch, b) in variants {
        let x =
            (Tensor::rand([b as i64, 64, 64, 3], (Kind::Float, Device::Cpu))).permute([0, 3, 1, 2]);
        let vs = nn::VarStore::new(Device::Cpu);
        let cvae = Cvae::new(&vs.root(), &ch, 64, 100, false);
        let mut opt = nn::Adam::default().build(&vs, 1e-3)?;
        let mut step = || {
            let eps = Tensor::randn([b as i64, 100], (Kind::Float, Device::Cpu));
            let l = cvae.loss(&x, None, &eps, 10.0, true);
            opt.backward_step(&l.loss);
        };
        for _ in 0..3 {
            step();
        }
        let n = 12;
        let t = std::time::Instant::now();
        for _ in 0..n {
            step();
        }
        let s = t.elapsed().as_secs_f64() / n as f64;
        println!(
            "{name:>24}: {:.1} ms/step, {:.0} images/s",
            1e3 * s,
            b as f64 / s
        );
    }
    Ok(())
}
