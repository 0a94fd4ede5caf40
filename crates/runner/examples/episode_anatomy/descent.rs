//! `--descent-probe`: does the latent distance to the goal fall along the
//! witness route? When no query reaches the goal region, ELAST-MPC follows
//! the approximate plan to the tree's node nearest the goal, i.e. it descends
//! the latent distance. A route on which that distance must first rise (a
//! "climb") is one the approximate plans do not take: the agent stops where
//! the rise begins. The probe encodes every witness state and reports, per
//! case, the climb (the largest rise above the running minimum, in
//! `r_neigh`) and the rank correlation of the latent distance with the
//! witness steps left; on planar-robot split by whether start and goal fold
//! the elbow opposite ways (the cases ELAST solves least).
//!
//! `--episodes EVAL.json` (a cell's evaluation record, e.g.
//! `RUN/eval/SUITE/elast.json`): also the climb of the cases that method
//! solved beside those it missed, and the AUC of the climb as a predictor of
//! a miss (0.5: the climb does not tell).

use rayon::prelude::*;

use elast_control::Encoder as _;
use elast_plan::LatentModel as _;
use elast_sim::testcases::TestSuite;

use crate::encoded_case;

/// One case's descent along its witness.
struct Descent {
    case: usize,
    /// Latent distance start -> goal, in `r_neigh`.
    start: f32,
    /// Largest rise of the distance above its running minimum, in `r_neigh`.
    climb: f32,
    /// Spearman correlation of the distance with the witness steps left.
    rank: f32,
    /// planar-robot: start and goal elbows of opposite signs, more than 2
    /// rad apart.
    flip: bool,
}

/// A named subset of the cases, for the summary lines.
type Group = (&'static str, fn(&Descent) -> bool);

/// The summary's groups: every case, the elbow flips, the rest.
const GROUPS: [Group; 3] = [
    ("all", |_| true),
    ("elbow flips", |r| r.flip),
    ("the rest", |r| !r.flip),
];

pub fn descent_probe(env_name: &str, bytes: &[u8], suite: &TestSuite, episodes: Option<&str>) {
    tch::set_num_threads(1);
    let rows: Vec<Descent> = suite
        .cases
        .par_iter()
        .map(|case| {
            let (mut env, mut m, z0, zg) = encoded_case(env_name, bytes, case);
            let r = m.thresholds().r_neigh;
            let mut image = vec![0u8; env.resolution() * env.resolution() * 3];
            let mut d = vec![elast_plan::dist(&z0, &zg) / r];
            for a in &case.draft.witness {
                env.step(a).expect("step");
                env.render(&mut image).expect("render");
                let z = m.encode(&image, 1).expect("encode");
                d.push(elast_plan::dist(&z, &zg) / r);
            }
            let (mut low, mut climb) = (f32::INFINITY, 0.0f32);
            for &x in &d {
                low = low.min(x);
                climb = climb.max(x - low);
            }
            let left: Vec<f64> = (0..d.len()).rev().map(|t| t as f64).collect();
            let dist: Vec<f64> = d.iter().map(|&x| f64::from(x)).collect();
            let (s, g) = (&case.draft.start, &case.draft.goal);
            let flip = env_name == "planar-robot" && s[1] * g[1] < 0.0 && (s[1] - g[1]).abs() > 2.0;
            Descent {
                case: case.id,
                start: d[0],
                climb,
                rank: elast_learn::stats::spearman(&dist, &left) as f32,
                flip,
            }
        })
        .collect();
    println!(
        "{} cases: the latent distance to the goal along the witness (in r_neigh)",
        rows.len()
    );
    for (name, keep) in GROUPS {
        let g: Vec<&Descent> = rows.iter().filter(|r| keep(r)).collect();
        if g.is_empty() {
            continue;
        }
        let n = g.len() as f32;
        let mut climbs: Vec<f32> = g.iter().map(|r| r.climb).collect();
        climbs.sort_by(f32::total_cmp);
        println!(
            "  {name} ({}): start {:.2}, climb mean {:.2} median {:.2}, climb > 1: {}, > 2: {}; rank correlation with steps left {:.2}",
            g.len(),
            g.iter().map(|r| r.start).sum::<f32>() / n,
            climbs.iter().sum::<f32>() / n,
            climbs[climbs.len() / 2],
            climbs.iter().filter(|&&c| c > 1.0).count(),
            climbs.iter().filter(|&&c| c > 2.0).count(),
            g.iter().map(|r| r.rank).sum::<f32>() / n,
        );
    }
    if let Some(path) = episodes
        && let Err(e) = by_outcome(&rows, path)
    {
        eprintln!("--episodes {path}: {e}");
    }
}

/// The climb of the solved cases beside the missed ones, per group, from an
/// evaluation record's per-episode successes.
fn by_outcome(rows: &[Descent], path: &str) -> Result<(), String> {
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let record: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    let success: std::collections::HashMap<usize, bool> = record["episodes"]
        .as_array()
        .ok_or("no `episodes` list")?
        .iter()
        .filter_map(|e| Some((e["case"].as_u64()? as usize, e["success"].as_bool()?)))
        .collect();
    println!(
        "against {path} ({}, {} episodes):",
        record["method"].as_str().unwrap_or("?"),
        success.len()
    );
    for (name, keep) in GROUPS {
        let (mut solved, mut missed) = (Vec::new(), Vec::new());
        for r in rows.iter().filter(|r| keep(r)) {
            match success.get(&r.case) {
                Some(true) => solved.push(f64::from(r.climb)),
                Some(false) => missed.push(f64::from(r.climb)),
                None => {}
            }
        }
        if solved.is_empty() || missed.is_empty() {
            println!("  {name}: solved {}, missed {}", solved.len(), missed.len());
            continue;
        }
        println!(
            "  {name}: solved {} (climb median {:.2}), missed {} (median {:.2}); AUC of the climb for a miss {:.2}",
            solved.len(),
            elast_learn::stats::median(&solved),
            missed.len(),
            elast_learn::stats::median(&missed),
            elast_learn::stats::auc(&missed, &solved),
        );
    }
    Ok(())
}
