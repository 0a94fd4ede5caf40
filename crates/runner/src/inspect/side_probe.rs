//! Does the latent tell which way round the pole the cable goes
//! ([`SideProbe`])? The cable's own false arrival, measured on test cases.

use serde::{Deserialize, Serialize};

use elast_sim::cable::{CableEnv, side_of_pole, wrap_confuser};
use elast_sim::testcases::TestSuite;

use crate::Result;

/// The suite level whose cases the side probe runs on, for the envs it
/// applies to: the cable's strict suite, where a straight walk at the goal
/// misses every goal by construction and ended with the gripper there in
/// all 100 cases measured (on the paper-literal suite the walk meets 97 of
/// 100 goals, leaving next to no confusers to measure).
pub fn side_probe_level(env: &str) -> Option<&'static str> {
    (env == "cable").then_some("strict")
}

/// Wrap confusers ([`wrap_confuser`]: the gripper at the goal's, the cable
/// round the pole the other way) against the planner's goal region, over
/// the cases of a suite. A confuser within `r_neigh` of the encoded goal
/// is an arrival the planner accepts and no policy can finish.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SideProbe {
    pub suite: String,
    pub cases: usize,
    /// Cases that have a confuser.
    pub confusers: usize,
    /// Of those, the confusers whose cable crosses the pole's vertical line
    /// on the other side from the goal's (`side_of_pole`; both cross it).
    #[serde(default)]
    pub other_side: usize,
    /// Of those, the confusers whose latent lies within `r_neigh` of the
    /// goal's (the planner's default goal region).
    pub inside_goal_region: usize,
    /// Median distance of the encoded confusers to the encoded goals, in
    /// `r_neigh` (`None`: no confuser).
    pub median_gap: Option<f64>,
    /// The same for the witness's state one step before its end (the right
    /// side, one step short): the scale a confuser's gap compares with.
    pub median_gap_one_short: Option<f64>,
}

impl SideProbe {
    /// `inside of confusers (median gap; one step short; other side)`, for
    /// tables.
    pub fn summary(probe: Option<&SideProbe>) -> String {
        let num = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{v:.2}"));
        probe.map_or("–".into(), |p| {
            format!(
                "{} of {} (median {}; one step short {}; {} on the other side)",
                p.inside_goal_region,
                p.confusers,
                num(p.median_gap),
                num(p.median_gap_one_short),
                p.other_side
            )
        })
    }
}

/// [`SideProbe`] over every case of `suite`, with `encode` mapping a true
/// cable state to its latent (render and encode) and the planner's
/// `r_neigh`.
pub fn side_probe(
    suite: &TestSuite,
    encode: &mut dyn FnMut(&[f32]) -> Result<Vec<f32>>,
    r_neigh: f32,
) -> Result<SideProbe> {
    // The walker only steps (the physics does not depend on the canvas):
    // the smallest canvas the env accepts.
    let mut walker = CableEnv::new(8)?;
    let (mut gaps, mut short, mut other_side) = (Vec::new(), Vec::new(), 0);
    for case in &suite.cases {
        let d = &case.draft;
        let Some(confuser) = wrap_confuser(&mut walker, &d.start, &d.goal)? else {
            continue;
        };
        if let (Some(a), Some(b)) = (side_of_pole(&confuser), side_of_pole(&d.goal)) {
            other_side += usize::from(a != b);
        }
        let goal = encode(&d.goal)?;
        let gap = |z: &[f32]| elast_plan::dist(z, &goal) / r_neigh;
        gaps.push(f64::from(gap(&encode(&confuser)?)));
        elast_sim::Env::set_state(&mut walker, &d.start)?;
        for a in d.witness.iter().take(case.witness_steps.saturating_sub(1)) {
            elast_sim::Env::step(&mut walker, a)?;
        }
        let one_short = elast_sim::Env::state(&walker);
        short.push(f64::from(gap(&encode(&one_short)?)));
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied()
    };
    Ok(SideProbe {
        suite: suite.name(),
        cases: suite.cases.len(),
        confusers: gaps.len(),
        other_side,
        inside_goal_region: gaps.iter().filter(|&&g| g < 1.0).count(),
        median_gap: median(&mut gaps),
        median_gap_one_short: median(&mut short),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A latent of the gripper alone (scaled by 10, `r_neigh` 1: the goal
    /// region is 0.1 around the goal's gripper) puts every confuser, whose
    /// gripper lies within 0.05 of the goal's, inside it; a latent of the
    /// whole state puts none there (a confuser misses the success test, a
    /// mean node distance of 0.15, so its state lies at least 0.15 away).
    #[test]
    fn the_side_probe_tells_a_gripper_latent_from_a_whole_state_one() {
        let world = elast_sim::World::from_record("cable", None).expect("cable exists");
        let suite = elast_sim::testcases::generate_in(
            &world,
            Some("strict"),
            3,
            elast_sim::testcases::TEST_SEED,
            &|_| {},
        )
        .expect("strict cases");
        let mut gripper = |s: &[f32]| Ok(s[..2].iter().map(|v| 10.0 * v).collect());
        let blind = side_probe(&suite, &mut gripper, 1.0).expect("probes");
        assert_eq!((blind.cases, blind.confusers), (3, 3), "{blind:?}");
        assert_eq!(blind.inside_goal_region, 3, "{blind:?}");
        let mut whole = |s: &[f32]| Ok(s.iter().map(|v| 10.0 * v).collect());
        let seeing = side_probe(&suite, &mut whole, 1.0).expect("probes");
        assert_eq!(seeing.inside_goal_region, 0, "{seeing:?}");
        assert!(seeing.median_gap.expect("confusers") >= 1.5, "{seeing:?}");
        assert!(seeing.median_gap_one_short.is_some());
    }
}
