//! `--true-reach-probe`: the planner on the simulator's own dynamics seen
//! through the learned encoder. It splits a tree that cannot reach the goal
//! into "the ensemble's predictions" (the tree reaches the goal region when
//! every expansion is the true successor, encoded) and "the latent space
//! itself" (it does not even then: the goal region, the density test or the
//! embedding's geometry).

use std::collections::HashMap;

use rayon::prelude::*;

use elast_control::Encoder as _;
use elast_plan::{LatentModel, ModelResult, ModelThresholds};
use elast_runner::method::elast;
use elast_sim::Env;
use elast_sim::testcases::TestSuite;

use crate::encoded_case;
use crate::probes::one_query;

/// The simulator as a [`LatentModel`] in the encoder's space: `expand` looks
/// up the true state behind each latent (every latent the planner holds
/// came from this model, so a bitwise lookup finds it), steps the simulator
/// and encodes the rendered successor; the uncertainty is 0 and the density
/// is the learned one.
struct EncodedTrue {
    env: Box<dyn Env>,
    model: elast::Shared,
    /// True state behind each latent, keyed by the latent's bits.
    states: HashMap<Vec<u32>, Vec<f32>>,
    image: Vec<u8>,
}

fn key(z: &[f32]) -> Vec<u32> {
    z.iter().map(|v| v.to_bits()).collect()
}

impl LatentModel for EncodedTrue {
    fn latent_dim(&self) -> usize {
        LatentModel::latent_dim(&self.model)
    }
    fn action_dim(&self) -> usize {
        LatentModel::action_dim(&self.model)
    }
    fn thresholds(&self) -> ModelThresholds {
        self.model.thresholds()
    }
    fn expand(&mut self, z: &[f32], a: &[f32], next: &mut [f32], unc: &mut [f32]) -> ModelResult {
        let (d, ad, n) = (LatentModel::latent_dim(self), self.action_dim(), unc.len());
        let px = self.image.len();
        let mut images = vec![0u8; n * px];
        let mut successors = Vec::with_capacity(n);
        for j in 0..n {
            let s = self
                .states
                .get(&key(&z[j * d..(j + 1) * d]))
                .ok_or("a latent the model did not produce")?
                .clone();
            self.env.set_state(&s)?;
            self.env.step(&a[j * ad..(j + 1) * ad])?;
            self.env.render(&mut images[j * px..(j + 1) * px])?;
            successors.push(self.env.state());
        }
        let zs = self.model.encode(&images, n)?;
        next.copy_from_slice(&zs);
        for (j, s) in successors.into_iter().enumerate() {
            self.states.insert(key(&zs[j * d..(j + 1) * d]), s);
        }
        unc.fill(0.0);
        Ok(())
    }
    fn log_density(&mut self, z: &[f32], z_next: &[f32], out: &mut [f32]) -> ModelResult {
        self.model.log_density(z, z_next, out)
    }
}

/// One query per case on [`EncodedTrue`], `depth` x `n_iter` iterations
/// stopping at the goal region, with the learned density test and without
/// it. Per setting: how many reach the goal region (in latent space), how
/// many trees hold a node whose true state meets the env's success test,
/// how many exact paths end at a true success, the closest approach (in
/// `r_neigh`) and the tree's size.
pub fn true_reach_probe(
    env_name: &str,
    bytes: &[u8],
    suite: &TestSuite,
    depth: usize,
    tune: &(dyn Fn(&mut elast_plan::PlannerConfig) + Sync),
) {
    let variants: [(&str, Option<f32>); 2] =
        [("learned density", None), ("no density test", Some(-1e30))];
    tch::set_num_threads(1);
    // (latent goal reached, a true success in the tree, exact path ends at a
    // true success, closest / r_neigh, nodes)
    type Row = (bool, bool, bool, f32, f32);
    let rows: Vec<Vec<Row>> = suite
        .cases
        .par_iter()
        .map(|case| {
            let (env, m, z0, zg) = encoded_case(env_name, bytes, case);
            let r_neigh = m.thresholds().r_neigh;
            let mut base = elast::planner_config(env_name);
            tune(&mut base);
            let res = env.resolution();
            let mut model = EncodedTrue {
                states: HashMap::from([(key(&z0), env.state())]),
                env,
                model: m,
                image: vec![0u8; res * res * 3],
            };
            let goal = &case.draft.goal;
            variants
                .iter()
                .map(|&(_, tau_t)| {
                    let r = one_query(&mut model, &base, (tau_t, None), case.id, (&z0, &zg), depth);
                    let success = |model: &EncodedTrue, z: &[f32]| match model.states.get(&key(z)) {
                        Some(s) => model.env.is_success(s, goal),
                        None => false,
                    };
                    let in_tree = (0..r.tree.len()).any(|i| success(&model, r.tree.latent(i)));
                    let path_end = r.exact && r.path.last().is_some_and(|z| success(&model, z));
                    (
                        r.exact,
                        in_tree,
                        path_end,
                        r.goal_distance / r_neigh,
                        r.stats.nodes as f32,
                    )
                })
                .collect()
        })
        .collect();
    let n = rows.len().max(1) as f32;
    println!(
        "{} cases, one query of {depth} x n_iter iterations each on the encoded true dynamics (stop at the goal region)",
        rows.len()
    );
    println!(
        "setting            reached  true success in tree  exact path ends at success  closest/r_neigh  nodes"
    );
    for (k, (name, _)) in variants.iter().enumerate() {
        let count = |f: &dyn Fn(&Row) -> bool| rows.iter().filter(|r| f(&r[k])).count();
        let mean = |f: &dyn Fn(&Row) -> f32| rows.iter().map(|r| f(&r[k])).sum::<f32>() / n;
        println!(
            "{name:<18} {:>7}  {:>20}  {:>26}  {:>15.2}  {:>5.0}",
            count(&|x| x.0),
            count(&|x| x.1),
            count(&|x| x.2),
            mean(&|x| x.3),
            mean(&|x| x.4)
        );
    }
    println!("per case (reached / true success in tree, per setting):");
    for (case, r) in suite.cases.iter().zip(&rows) {
        let marks: String = r
            .iter()
            .map(|x| {
                format!(
                    "{}{} ",
                    if x.0 { 'y' } else { '.' },
                    if x.1 { 's' } else { '.' }
                )
            })
            .collect();
        println!("  case {:3}: {marks} closest {:.2}", case.id, r[0].3);
    }
}
