//! `--recover`: after each ELAST failure, whether the goal is still
//! reachable from where the planner's route left the agent (the oracle
//! from the end state, with a whole budget) and, on the cable, how far the
//! gripper and the centroid ended from the goal's.

use elast_sim::testcases::TestCase;
use elast_sim::{DEFAULT_RESOLUTION, make_env};

use crate::{Row, encoded_case};

/// `--recover`: where a failed episode ended, against its goal.
pub struct Recovery {
    /// The oracle's closed loop from the end state, with a whole budget
    /// (failures only).
    oracle: Option<elast_sim::oracle::OracleEpisode>,
    /// Gripper (node 0) and centroid distances to the goal's (the cable).
    gripper: f32,
    centroid: f32,
    /// The side (+1 above, -1 below) on which the end's and the goal's
    /// cable pass the pole's vertical line nearest the pole (0: not at all).
    sides: [f32; 2],
    /// The encoded end's distance to the encoded goal, in `r_neigh`.
    latent_gap: f32,
}

pub fn recovery(
    env_name: &str,
    bytes: &[u8],
    case: &TestCase,
    end: &[f32],
    failed: bool,
) -> Recovery {
    use elast_control::Encoder as _;
    use elast_plan::LatentModel as _;
    use elast_sim::oracle::{SearchConfig, run_closed_loop};
    let (mut env, mut m, _, zg) = encoded_case(env_name, bytes, case);
    env.set_state(end).expect("end");
    let mut image = vec![0u8; env.resolution() * env.resolution() * 3];
    env.render(&mut image).expect("render");
    let z_end = m.encode(&image, 1).expect("encode");
    let latent_gap = elast_plan::dist(&z_end, &zg) / m.thresholds().r_neigh;
    let mut world = make_env(env_name, None, DEFAULT_RESOLUTION).expect("env");
    let mut model = make_env(env_name, None, DEFAULT_RESOLUTION).expect("env");
    let d = &case.draft;
    let oracle = failed.then(|| {
        run_closed_loop(
            world.as_mut(),
            model.as_mut(),
            &d.context,
            end,
            &d.goal,
            &SearchConfig::for_env(env_name),
        )
        .expect("oracle")
    });
    let nodes = |s: &[f32]| -> Vec<[f32; 2]> { s.chunks(2).map(|p| [p[0], p[1]]).collect() };
    let (a, b) = (nodes(end), nodes(&d.goal));
    let centroid = |n: &[[f32; 2]]| {
        let k = n.len().max(1) as f32;
        [
            n.iter().map(|p| p[0]).sum::<f32>() / k,
            n.iter().map(|p| p[1]).sum::<f32>() / k,
        ]
    };
    let dist = |p: [f32; 2], q: [f32; 2]| (p[0] - q[0]).hypot(p[1] - q[1]);
    let side = |s: &[f32]| elast_sim::cable::side_of_pole(s).unwrap_or(0.0);
    Recovery {
        oracle,
        gripper: dist(a[0], b[0]),
        centroid: dist(centroid(&a), centroid(&b)),
        sides: [side(end), side(&d.goal)],
        latent_gap,
    }
}

pub fn print_recoveries(rows: &[Row]) {
    println!(
        "recovery of ELAST's failures: case last gripper centroid side(end/goal) latent-gap/r_neigh oracle-from-end(ok steps)"
    );
    let (mut n, mut ok, mut steps) = (0, 0, 0);
    let mut arrived = Vec::new();
    for (id, _, e, _, _, r) in rows {
        let Some(r) = r else { continue };
        let Some(oracle) = &r.oracle else {
            arrived.push(r.latent_gap);
            continue;
        };
        n += 1;
        if oracle.success {
            ok += 1;
            steps += oracle.steps;
        }
        println!(
            "{id:4} {:.2} {:.3} {:.3} {:+}/{:+} {:.2} {} {}",
            e.last,
            r.gripper,
            r.centroid,
            r.sides[0],
            r.sides[1],
            r.latent_gap,
            u8::from(oracle.success),
            oracle.steps
        );
    }
    arrived.sort_by(f32::total_cmp);
    if let (Some(lo), Some(hi)) = (arrived.first(), arrived.last()) {
        println!(
            "latent gap at success, in r_neigh: min {lo:.2} median {:.2} p90 {:.2} max {hi:.2} ({} episodes)",
            arrived[arrived.len() / 2],
            arrived[arrived.len() * 9 / 10],
            arrived.len()
        );
    }
    println!(
        "recovered by the oracle: {ok} of {n} failures (mean {:.1} steps)",
        steps as f32 / ok.max(1) as f32
    );
}
