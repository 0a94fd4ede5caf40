//! The report's figures: an episode GIF (one frame per state) and the Isomap
//! of a planned tree, drawn on the true model of block-s.

use elast_control::agents::OracleAgent;
use elast_control::{EpisodeTrace, TrueModel, run_episode};
use elast_plan::PlannerConfig;
use elast_runner::report::figures::{DrawnPlan, episode_gif, isomap_figure};
use elast_runner::report::isomap::{Isomap, LatentIndex};
use elast_sim::make_env;
use elast_sim::testcases::generate;

#[test]
fn episode_animation_and_isomap_figure_are_written() {
    let suite = generate("block-s", Some("medium"), None, 1, 5, &|_| {}).unwrap();
    let case = &suite.cases[0];
    let mut env = make_env("block-s", None, 32).unwrap();
    let mut oracle = OracleAgent::new(make_env("block-s", None, 32).unwrap());
    let mut trace = EpisodeTrace::default();
    let rec = run_episode(env.as_mut(), &mut oracle, case, 0, Some(&mut trace)).unwrap();
    assert!(rec.success);
    let dir = std::env::temp_dir().join(format!("elast-fig-{}", std::process::id()));
    let states: Vec<f32> = trace.states.iter().flatten().copied().collect();
    let positions: Vec<[f32; 2]> = trace.states.iter().map(|s| [s[0], s[1]]).collect();
    let index = LatentIndex::new(2, states.clone(), positions.clone());
    let gif = dir.join("episode.gif");
    let mut draw = make_env("block-s", None, 96).unwrap();
    episode_gif(
        draw.as_mut(),
        &case.draft.context,
        &case.draft.goal,
        &trace,
        Some(&index),
        96,
        &gif,
    )
    .unwrap();
    let bytes = std::fs::read(&gif).unwrap();
    assert!(bytes.starts_with(b"GIF89a"));
    // One image descriptor (0x2C after a graphic control block) per frame.
    let frames = bytes.windows(2).filter(|w| w == &[0x00, 0x2C]).count();
    assert!(
        frames >= trace.states.len(),
        "{frames} frames for {} states",
        trace.states.len()
    );
    // The Isomap of a planned tree's nodes, with the tree drawn in it.
    let model = TrueModel::new(make_env("block-s", None, 32).unwrap(), 0).unwrap();
    let mut m = model;
    let mut planner = elast_plan::Planner::new(PlannerConfig {
        n_iter: 800,
        seed: 1,
        ..PlannerConfig::default()
    })
    .unwrap();
    let r = planner
        .solve_default(&mut m, &case.draft.start, &case.draft.goal)
        .unwrap();
    let iso = Isomap::fit(&r.tree.latents, 2, 8).unwrap();
    let pos: Vec<[f32; 2]> = r.tree.latents.chunks(2).map(|z| [z[0], z[1]]).collect();
    let png = dir.join("isomap.png");
    isomap_figure(
        &iso,
        &pos,
        &[DrawnPlan {
            tree: &r.tree,
            path: &r.path,
            goal: &case.draft.goal,
        }],
        300,
        &png,
    )
    .unwrap();
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    let _ = std::fs::remove_dir_all(dir);
}

/// A cell evaluated again gets its failure GIFs redrawn: the GIF of a case
/// it now solves goes, and the next miss is drawn instead.
#[test]
fn failure_gifs_follow_the_cell_they_were_drawn_from() {
    use elast_control::EpisodeRecord;
    use elast_runner::io::write_json;
    use elast_runner::report::run_figures::failure_gifs;
    use elast_runner::report::table::CellResult;
    use elast_runner::{Method, Results};
    let dir = std::env::temp_dir().join(format!("elast-failure-gifs-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Results::new(&dir);
    let world = elast_sim::World::builtin("block-asym").unwrap();
    let suite = generate("block-asym", None, None, 3, 1, &|_| {}).unwrap();
    let cell = |solved: [bool; 3]| CellResult {
        suite: suite.name(),
        suite_hash: Some(suite.hash.clone()),
        method: Method::Random,
        seed: 0,
        episodes: suite
            .cases
            .iter()
            .zip(solved)
            .map(|(c, success)| EpisodeRecord {
                case: c.id,
                method: "random".into(),
                seed: 0,
                success,
                steps: 50,
                planning_seconds: Vec::new(),
                path_length: 0.0,
                final_distance: 1.0,
            })
            .collect(),
        train_seconds: None,
    };
    let path = out.run(&world.key(), 0).cell(&suite.name(), Method::Random);
    let gif = |case: usize| {
        out.figures().join(format!(
            "{}-seed0-{}-random-case{}-failure.gif",
            world.key(),
            suite.name(),
            suite.cases[case].id
        ))
    };
    write_json(&path, &cell([false, false, false])).unwrap();
    let first = failure_gifs(&out, &world, 0, &suite, Method::Random, 2).unwrap();
    assert_eq!(first, vec![gif(0), gif(1)]);
    // Drawn from this very cell: nothing to redo.
    assert!(
        failure_gifs(&out, &world, 0, &suite, Method::Random, 2)
            .unwrap()
            .is_empty()
    );
    // Evaluated again, with the first case now solved.
    write_json(&path, &cell([true, false, false])).unwrap();
    let again = failure_gifs(&out, &world, 0, &suite, Method::Random, 2).unwrap();
    assert_eq!(again, vec![gif(1), gif(2)]);
    assert!(!gif(0).exists(), "the solved case's GIF is gone");
    let _ = std::fs::remove_dir_all(&dir);
}
