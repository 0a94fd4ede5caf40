//! ELAST query time (SPEC §8: 5000 iterations, latent 8, k = 5, under 100 ms
//! median on one core), plus the analytic 2-D model and CEM.
//!
//! The learned model is replaced by random networks of the paper's sizes
//! (forward: [z, a] -> 4 x 64 -> delta, density: [z, z'] -> 4 x 64 -> 1),
//! run through the crate's kernel. Its output layer is scaled so that a step
//! moves about `R_NEIGH`, and its thresholds are calibrated like a learned
//! model's, from its own outputs on random data: `tau_t` = 2nd percentile of
//! the density, `tau_e` = 98th percentile of the uncertainty, `r_neigh` = the
//! mean step.

use divan::Bencher;
use elast_plan::mlp::{LayerWeights, Mlp};
use elast_plan::toy::ToyModel;
use elast_plan::{
    Cem, CemConfig, ForwardOutput, LatentModel, MlpLatentModel, ModelThresholds, PlanResult,
    Planner, PlannerConfig, Termination, calibrate_thresholds,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn main() {
    report_stats();
    divan::main();
}

/// Prints the work behind the timing once: the tree, the rows evaluated and
/// the FLOP rate they imply.
fn report_stats() {
    let mut model = paper_sized_model();
    let (start, goal) = start_goal();
    let t = model.thresholds();
    let mut p = Planner::new(PlannerConfig::default()).expect("valid config");
    let r = p.solve_default(&mut model, &start, &goal).expect("plans");
    let s = &r.stats;
    let flop = 2.0
        * (s.expand_rows as f64 * 5.0 * model.ensemble()[0].macs_per_row() as f64
            + s.density_rows as f64 * model.density().macs_per_row() as f64);
    eprintln!(
        "paper-sized model: {t:?}\n  {} nodes, {} rejected (density {}, uncertainty {}), {} discarded, \
         {} rewirings; {:.1} density rows per admitted node; {} expand + {} density rows = \
         {:.2} GFLOP, {:.0} GFLOP/s in this run ({:?}, kernel {:?})",
        s.nodes,
        s.rejected_density + s.rejected_uncertainty,
        s.rejected_density,
        s.rejected_uncertainty,
        s.discarded,
        s.rewirings,
        (s.density_rows - s.expand_rows) as f64 / s.nodes as f64,
        s.expand_rows,
        s.density_rows,
        flop / 1e9,
        flop / 1e9 / s.elapsed.as_secs_f64(),
        s.elapsed,
        model.density().isa(),
    );
}

const D: usize = 8;
const A: usize = 2;

/// Random networks of the paper's sizes, shaped like a trained ensemble of a
/// 2-D environment (see below), with thresholds calibrated on its own
/// transitions.
///
/// Plain random networks are degenerate dynamics: their output barely
/// depends on the action, so every expansion of a node lands in the same
/// spot and is discarded (a 49-node tree in 5000 iterations). A learned
/// model of a 2-D environment moves a latent along a 2-D manifold by an
/// amount set by the action. So the first layer's weights are scaled down
/// (latent inputs by 0.05, action inputs by 0.3), which keeps the network
/// near its linear regime, the output at zero input is subtracted (no
/// drift), the members are one base network with 5 % relative weight noise
/// (members that mostly agree), and the output is scaled for a mean step of
/// 0.1. All the arithmetic is still the full 4 x 64 networks.
fn paper_sized_model() -> MlpLatentModel {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let base = Mlp::random(&[D + A, 64, 64, 64, 64, D], 11).expect("valid dims");
    let mut layers: Vec<LayerWeights> = (0..base.num_layers())
        .map(|k| base.layer(k).expect("layer exists"))
        .collect();
    for o in 0..64 {
        for i in 0..D + A {
            layers[0].weight[o * (D + A) + i] *= if i < D { 0.05 } else { 0.3 };
        }
    }
    let shaped = Mlp::new(layers.clone()).expect("valid layers");
    let f0 = shaped.forward_vec(&[0.0; D + A]).expect("sizes match");
    let last = layers.len() - 1;
    for (b, f) in layers[last].bias.iter_mut().zip(&f0) {
        *b -= f;
    }
    let members: Vec<Vec<LayerWeights>> = (0..5)
        .map(|_| {
            let mut ls = layers.clone();
            for l in &mut ls {
                for w in l.weight.iter_mut().chain(l.bias.iter_mut()) {
                    *w *= 1.0 + 0.05 * rng.random_range(-1.7f32..1.7);
                }
            }
            ls
        })
        .collect();
    let n = 4096;
    let z: Vec<f32> = (0..n * D).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    let a: Vec<f32> = (0..n * A).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    let build = |scale: f32| {
        let ensemble = members
            .iter()
            .map(|ls| {
                let mut net = Mlp::new(ls.clone()).expect("valid layers");
                net.scale_output(scale);
                net
            })
            .collect();
        let density = Mlp::random(&[2 * D, 64, 64, 64, 64, 1], 5).expect("valid dims");
        let placeholder = ModelThresholds::new(0.0, f32::INFINITY, 1.0);
        MlpLatentModel::new(ensemble, density, placeholder, ForwardOutput::Delta)
            .expect("consistent networks")
    };
    let step = |m: &mut MlpLatentModel| {
        let mut next = vec![0.0; n * D];
        let mut unc = vec![0.0; n];
        m.expand(&z, &a, &mut next, &mut unc).expect("sizes match");
        next
    };
    let mut m = build(1.0);
    let scale = 0.1 / mean_dist(&z, &step(&mut m));
    let mut m = build(scale);
    let next = step(&mut m);
    let t = calibrate_thresholds(&mut m, &z, &a, &next, 2.0, 98.0).expect("finite outputs");
    m.set_thresholds(t);
    m
}

fn mean_dist(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len() / D;
    (0..n)
        .map(|i| elast_plan::dist(&a[i * D..(i + 1) * D], &b[i * D..(i + 1) * D]))
        .sum::<f32>()
        / n as f32
}

fn start_goal() -> (Vec<f32>, Vec<f32>) {
    let start = vec![-0.5; D];
    let goal = vec![0.5; D];
    (start, goal)
}

/// One 5000-iteration query on the paper-sized model (a new seed per sample).
#[divan::bench(sample_count = 30, sample_size = 1)]
fn elast_query_latent8_k5(b: Bencher) {
    let mut model = paper_sized_model();
    let (start, goal) = start_goal();
    let mut seed = 0;
    b.bench_local(|| {
        seed += 1;
        query(&mut model, &start, &goal, seed)
    });
}

/// One 5000-iteration query on the analytic S corridor.
#[divan::bench(sample_count = 50, sample_size = 1)]
fn elast_query_toy_s_corridor(b: Bencher) {
    let mut model = ToyModel::s_corridor();
    let mut seed = 0;
    b.bench_local(|| {
        seed += 1;
        query(&mut model, &[-0.8, -0.8], &[0.8, 0.8], seed)
    });
}

/// Real-time replanning: one replan of 500 iterations that re-roots a
/// 5000-iteration tree of the paper-sized model at its path's second node
/// (the agent one step along its plan), against the full query above.
#[divan::bench(sample_count = 30, sample_size = 1)]
fn elast_replan_reusing_latent8_k5(b: Bencher) {
    let mut model = paper_sized_model();
    let (start, goal) = start_goal();
    let first = query(&mut model, &start, &goal, 1);
    let next = first.path.get(1).unwrap_or(&first.path[0]).clone();
    let mut p = Planner::new(PlannerConfig::default()).expect("valid config");
    let mut seed = 0;
    b.bench_local(|| {
        seed += 1;
        p.reseed(seed);
        p.solve_reusing(
            &mut model,
            &first.tree,
            &next,
            &goal,
            Termination::iterations(500),
        )
        .expect("plans")
    });
}

/// One query with the default configuration and `seed`.
fn query(model: &mut impl LatentModel, start: &[f32], goal: &[f32], seed: u64) -> PlanResult {
    let cfg = PlannerConfig {
        seed,
        ..PlannerConfig::default()
    };
    let mut p = Planner::new(cfg).expect("valid config");
    p.solve_default(model, start, goal).expect("plans")
}

/// One CEM call (horizon 25, 100 samples, 5 iterations) on the paper-sized model.
#[divan::bench(sample_count = 30, sample_size = 1)]
fn cem_latent8_k5(b: Bencher) {
    let mut model = paper_sized_model();
    let (start, goal) = start_goal();
    let mut cem = Cem::new(CemConfig::default()).expect("valid config");
    b.bench_local(|| cem.plan(&mut model, &start, &goal, None).expect("plans"));
}
