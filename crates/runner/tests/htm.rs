//! The HTM method in the runner: its resumable training stage, an episode
//! through `Method::agent`, and the picture of its graph and path.

use std::time::SystemTime;

use elast_control::run_episode;
use elast_learn::Progress;
use elast_learn::htm::HtmModel;
use elast_runner::RunLayout;
use elast_runner::method::{Method, Stage, TrainPlan};
use elast_runner::provenance::Status;
use elast_runner::report::htm_figure::htm_case_figure;
use elast_sim::dataset::{CollectSize, CollectSpec, collect};
use elast_sim::make_env;
use elast_sim::testcases::{TEST_SEED, generate};

fn mtime(p: &std::path::Path) -> SystemTime {
    std::fs::metadata(p)
        .and_then(|m| m.modified())
        .expect("mtime")
}

#[test]
fn htm_trains_resumably_runs_an_episode_and_draws_its_graph() {
    elast_learn::tune_malloc();
    let dir = std::env::temp_dir().join(format!("elast-htm-runner-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let data = dir.join("data.npz");
    collect(
        &CollectSpec {
            world: &elast_sim::World::builtin("block-s").unwrap(),
            resolution: 64,
            size: CollectSize {
                contexts: 1,
                episodes_per_context: 40,
                episode_len: 25,
            },
            seed: 4,
        },
        &|_| {},
    )
    .expect("collect")
    .save(&data)
    .expect("save");
    let run = RunLayout::new(&dir);
    let plan = TrainPlan {
        env: "block-s",
        run: &run,
        data: &data,
        data_id: "test-data",
        seed: 0,
        quick: true,
        precision: None,
        progress: Progress::Quiet,
    };
    let began = std::time::Instant::now();
    let (path, status) = Stage::Htm.ensure(&plan).expect("train");
    assert_eq!(status, Status::Made);
    eprintln!(
        "quick HTM on 1000 frames: {:.1} s",
        began.elapsed().as_secs_f64()
    );
    assert_eq!(path, run.htm_model());
    assert_eq!(Method::Htm.model_file(&run), Some(path.clone()));
    for f in ["htm.safetensors", "htm-metrics.json", "timing.json"] {
        assert!(dir.join("htm").join(f).exists(), "{f} missing");
    }
    // Resumable: a second call finds the model and rewrites nothing.
    let m0 = mtime(&path);
    let again = std::time::Instant::now();
    assert_eq!(Stage::Htm.ensure(&plan).expect("resume").1, Status::Reused);
    assert!(again.elapsed().as_secs_f64() < 2.0);
    assert_eq!(mtime(&path), m0);
    // One episode of the method as the runner builds it.
    let suite = generate("block-s", Some("medium"), None, 1, TEST_SEED, &|_| {}).expect("cases");
    let case = &suite.cases[0];
    let bytes = std::fs::read(&path).expect("read");
    let mut agent = Method::Htm
        .agent(&elast_sim::World::builtin("block-s").unwrap(), Some(&bytes))
        .expect("agent");
    assert!(
        Method::Htm
            .agent(&elast_sim::World::builtin("block-s").unwrap(), None)
            .is_err()
    );
    let mut world = make_env("block-s", None, 64).expect("env");
    let rec = run_episode(world.as_mut(), agent.as_mut(), case, 7, None).expect("episode");
    eprintln!(
        "episode: success {}, {} steps, planning {:?} s",
        rec.success,
        rec.steps,
        rec.planning_seconds
            .iter()
            .map(|s| (s * 1e3).round() / 1e3)
            .collect::<Vec<_>>()
    );
    assert!(rec.steps <= 100 && (rec.success || rec.steps == 100));
    // It planned on the first step (graph built then) and replanned since.
    assert!(!rec.planning_seconds.is_empty());
    assert!(rec.success || rec.planning_seconds.len() >= 10);

    // The picture of the graph and the path.
    let png = dir.join("htm-graph.png");
    let fig =
        htm_case_figure(HtmModel::load(&path).expect("load"), case, 0, 320, &png).expect("figure");
    assert!(!fig.nodes.is_empty());
    let meta = std::fs::metadata(&png).expect("png written");
    assert!(meta.len() > 1000);
    eprintln!(
        "figure {}: {} path nodes, first planning {:.2} s",
        png.display(),
        fig.nodes.len(),
        fig.planning_seconds
    );
    let _ = std::fs::remove_dir_all(&dir);
}
