//! A tiny end-to-end run: quick data and training on block-s, two test cases,
//! every method; the runner writes the records and the table, and a rerun
//! resumes instead of redoing.

use std::time::SystemTime;

use elast_runner::report::run_figures::grid_figures;
use elast_runner::report::write_report;
use elast_runner::{Event, Grid, Method, Results, load_cells, provenance, reproduce};

fn mtime(p: &std::path::Path) -> SystemTime {
    std::fs::metadata(p).and_then(|m| m.modified()).unwrap()
}

#[test]
fn quick_grid_produces_records_table_and_resumes() {
    let out = std::env::temp_dir().join(format!("elast-e2e-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let grid = Grid {
        envs: vec!["block-s".into()],
        seeds: vec![0],
        methods: Method::TABLE1.to_vec(),
        quick: true,
        episodes: None,
        contexts: None,
        cases: 2,
        precision: None,
        out: Results::new(&out),
        shard: (0, 1),
        layout: None,
    };
    reproduce(&grid, &|_| {}).unwrap();
    let run = grid.out.run("block-s", 0);
    let model = run.elast_model();
    assert!(run.data().exists() && model.exists());
    // Visual-BC has its own model; both BC baselines record training times.
    assert!(run.visual_bc_model().exists());
    let (cells, skipped) = load_cells(&grid.out);
    assert!(skipped.is_empty(), "{skipped:?}");
    // Three suites (medium, hard, medium-strict) x every method, two
    // episodes each.
    assert_eq!(cells.len(), 3 * Method::TABLE1.len());
    for c in &cells {
        assert_eq!(c.episodes.len(), 2, "{} {}", c.suite, c.method);
        for e in &c.episodes {
            assert!(e.steps <= 100 && (e.success || e.steps == 100));
        }
    }
    // The oracle solves everything; model-based methods recorded planning times.
    assert!(
        cells
            .iter()
            .filter(|c| c.method == Method::Oracle)
            .all(|c| c.success_rate() == 1.0)
    );
    assert!(
        cells
            .iter()
            .filter(|c| c.method == Method::Elast)
            .all(|c| c.episodes.iter().all(|e| !e.planning_seconds.is_empty()))
    );
    assert!(
        cells
            .iter()
            .filter(|c| matches!(c.method, Method::Elast | Method::CpcBc | Method::VisualBc))
            .all(|c| c.train_seconds.is_some())
    );
    // Figures: training curves, the Isomap with plans, episode GIFs, HTM's
    // graph; a second call finds them and writes nothing.
    let figures = grid_figures(&grid).unwrap();
    let named = |part: &str| figures.iter().any(|p| p.to_string_lossy().contains(part));
    assert!(
        named("training-curves.png") && named("isomap.png") && named(".gif") && named("htm-graph"),
        "{figures:?}"
    );
    assert!(figures.iter().all(|p| p.exists()));
    // Every method that missed a case of the first suite has a GIF of it.
    let first = grid.suite("block-s", 0).unwrap().unwrap().name();
    // (ELAST's first two cases are drawn by the run's own episode GIFs.)
    for c in cells.iter().filter(|c| c.suite == first) {
        let drawn = |id: usize| named(&format!("{first}-case{id}-failure"));
        let missed = c
            .episodes
            .iter()
            .filter(|e| !e.success)
            .any(|e| c.method != Method::Elast || !drawn(e.case));
        let gif = format!("{first}-{}-case", c.method);
        assert_eq!(named(&gif), missed, "{} ({gif}): {figures:?}", c.method);
    }
    assert!(grid_figures(&grid).unwrap().is_empty());
    let report = write_report(&grid.out).unwrap().dir;
    let table = std::fs::read_to_string(report.join("TABLE1.md")).unwrap();
    for m in Method::TABLE1 {
        assert!(
            table.contains(&format!("| {m} |")),
            "{m} missing from\n{table}"
        );
    }
    assert!(
        table.contains("[0.97 ± 0.01]"),
        "paper numbers missing:\n{table}"
    );
    // The strict suite has a table of its own, without the paper's numbers.
    let (paper, strict) = table
        .split_once("## Strict suites")
        .expect("a second table");
    assert!(!paper.contains("block-s-medium-strict"), "{table}");
    let strict = strict.split("## Per cell").next().unwrap();
    assert!(
        strict.contains("block-s-medium-strict") && !strict.contains(" ["),
        "{table}"
    );
    assert!(report.join("index.html").exists() && report.join("table1.csv").exists());
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    assert!(html.contains("isomap.png") && html.contains(".gif"));
    // The model health report was written beside the checkpoint and shown.
    let health: elast_runner::inspect::HealthReport = serde_json::from_str(
        &std::fs::read_to_string(model.with_file_name(elast_runner::inspect::HEALTH_FILE)).unwrap(),
    )
    .unwrap();
    assert!(health.held_out.transitions > 0 && health.training.transitions > 0);
    // On block-s even a quick model tells real successors from shuffled ones.
    assert!(health.training.density_auc_shuffled > 0.8, "{health:?}");
    // The paper's random walk keeps its direction for several steps, so in
    // the S corridor's narrow lanes it slides along a wall much of the time
    // (0.63 of the training transitions of this quick run): the replayed
    // blocked steps are many but not all, and the rest are free; enough of
    // both to score the ensemble on them. block-s has no context to probe.
    for m in [&health.training, &health.held_out] {
        let share = m.blocked_share.expect("measured");
        assert!(share > 0.05 && share < 0.95, "{m:?}");
        assert!(m.ensemble_mse_blocked.is_some() && m.mean_sq_step_blocked.is_some());
        let (b, f) = (
            m.accepted_blocked.expect("measured"),
            m.accepted_free.expect("measured"),
        );
        assert!((0.0..=1.0).contains(&b), "{m:?}");
        // tau_t passes nearly every real successor and tau_e a high
        // percentile of the data's disagreement, so the ensemble's
        // predictions of free steps, near their real successors, mostly
        // pass both: the planner can grow the moves the data shows.
        assert!(f > 0.5, "{m:?}");
        // block-s's state is the agent's position: the whole-state probe is
        // the mean of the agent's two.
        let whole = m.state_probe_r2.expect("measured");
        assert!(
            (whole - (m.probe_r2[0] + m.probe_r2[1]) / 2.0).abs() < 1e-9,
            "{m:?}"
        );
        assert!(m.goal_region.is_some(), "{m:?}");
    }
    assert!(health.context_probe.is_none());
    assert!(html.contains("Model health"));
    // A rerun finds every stage done: nothing is rewritten.
    let cell = run.cell("block-s-medium", Method::Elast);
    let (m0, c0) = (mtime(&model), mtime(&cell));
    let began = std::time::Instant::now();
    reproduce(&grid, &|_| {}).unwrap();
    assert!(
        began.elapsed().as_secs_f64() < 5.0,
        "rerun took {:?}",
        began.elapsed()
    );
    assert_eq!((mtime(&model), mtime(&cell)), (m0, c0));
    // A cell whose record does not match (here: a suite of other cases)
    // is evaluated again, and the run says so; the model is reused.
    let record = provenance::record_file(&cell);
    let mut r: provenance::Record =
        serde_json::from_str(&std::fs::read_to_string(&record).unwrap()).unwrap();
    r.inputs.insert("suite".into(), "another-suite".into());
    std::fs::write(&record, serde_json::to_string(&r).unwrap()).unwrap();
    let redone = std::sync::Mutex::new(Vec::new());
    reproduce(&grid, &|ev| {
        if let Event::Stage {
            stage,
            status: provenance::Status::Redone(why),
            ..
        } = ev
        {
            redone.lock().unwrap().push(format!("{stage}: {why}"));
        }
    })
    .unwrap();
    let redone = redone.into_inner().unwrap();
    assert_eq!(redone.len(), 1, "{redone:?}");
    assert!(
        redone[0].contains("block-s-medium elast") && redone[0].contains("suite"),
        "{redone:?}"
    );
    assert_eq!(mtime(&model), m0);
    assert_ne!(mtime(&cell), c0);
    // A finished run keeps its cells and records without its dataset and
    // models: the grid resumes without collecting or training again, and
    // the table and figures are still made.
    let cells_before = load_cells(&grid.out).0.len();
    let c1 = mtime(&cell);
    for file in [
        run.data(),
        model.clone(),
        run.visual_bc_model(),
        run.htm_model(),
    ] {
        std::fs::remove_file(&file).unwrap();
    }
    let stages = std::sync::Mutex::new(Vec::new());
    reproduce(&grid, &|ev| {
        if let Event::Stage { stage, status, .. } = ev {
            stages.lock().unwrap().push(format!("{stage}: {status:?}"));
        }
    })
    .unwrap();
    let stages = stages.into_inner().unwrap();
    let labels: Vec<&str> = stages
        .iter()
        .map(|s| s.split(':').next().unwrap())
        .collect();
    assert_eq!(
        labels,
        [
            "collect",
            "train",
            "inspect",
            "train visual-bc",
            "train htm"
        ],
        "{stages:?}"
    );
    assert!(stages.iter().all(|s| s.ends_with("Reused")), "{stages:?}");
    for file in [
        run.data(),
        model.clone(),
        run.visual_bc_model(),
        run.htm_model(),
    ] {
        assert!(!file.exists(), "made again: {}", file.display());
    }
    assert_eq!(mtime(&cell), c1);
    assert_eq!(load_cells(&grid.out).0.len(), cells_before);
    // Figures drawn afresh draw what needs no model (the training curves,
    // the model-free methods' failures) and quietly leave out the rest
    // (the Isomap, the learned methods' episodes).
    std::fs::remove_dir_all(grid.out.figures()).unwrap();
    let redrawn = grid_figures(&grid).unwrap();
    let name = |p: &std::path::PathBuf| p.to_string_lossy().into_owned();
    assert!(
        redrawn.iter().any(|p| name(p).contains("training-curves")),
        "{redrawn:?}"
    );
    assert!(
        redrawn.iter().all(|p| !name(p).contains("isomap")
            && (!name(p).ends_with(".gif")
                || name(p).contains("-random-")
                || name(p).contains("-oracle-"))),
        "{redrawn:?}"
    );
    assert!(
        write_report(&grid.out)
            .unwrap()
            .dir
            .join("TABLE1.md")
            .exists()
    );
    // ... and what the kept cells do not cover is not hidden by them: a
    // dataset of another size, a model of other settings on the same data,
    // a method with no cell yet, or a model record gone.
    use elast_runner::grid::finished;
    assert!(finished(&grid, "block-s", 0).unwrap());
    let mut other = grid.clone();
    other.episodes = Some(120);
    assert!(!finished(&other, "block-s", 0).unwrap(), "data size");
    let mut other = grid.clone();
    other.precision = Some(elast_learn::Precision::Bf16);
    assert!(
        !finished(&other, "block-s", 0).unwrap(),
        "training settings"
    );
    let mut other = grid.clone();
    other.methods.push(Method::ElastRt);
    assert!(!finished(&other, "block-s", 0).unwrap(), "a new method");
    // A stale cell of a finished grid whose checkpoints are gone trains
    // only what it reads: nothing for a model-free method's cell ...
    let stages_of = |grid: &Grid| {
        let stages = std::sync::Mutex::new(Vec::new());
        reproduce(grid, &|ev| {
            if let Event::Stage { stage, status, .. } = ev {
                stages.lock().unwrap().push(format!("{stage}: {status:?}"));
            }
        })
        .unwrap();
        stages.into_inner().unwrap()
    };
    let random_cell = run.cell("block-s-hard", Method::Random);
    std::fs::remove_file(&random_cell).unwrap();
    let pending = elast_runner::resume::pending(&grid, "block-s", 0).unwrap();
    assert_eq!(
        pending,
        ["eval block-s-hard random: not made yet"],
        "{pending:?}"
    );
    let stages = stages_of(&grid);
    assert!(stages.iter().all(|s| s.ends_with("Reused")), "{stages:?}");
    assert!(random_cell.exists() && !run.data().exists() && !model.exists());
    // ... and for a cell of CPC-BC (which acts with the ELAST checkpoint),
    // the dataset and the ELAST model, not Visual-BC's or HTM's.
    let bc_cell = run.cell("block-s-hard", Method::CpcBc);
    std::fs::remove_file(&bc_cell).unwrap();
    let pending = elast_runner::resume::pending(&grid, "block-s", 0).unwrap();
    let has = |prefix: &str| pending.iter().any(|l| l.starts_with(prefix));
    assert!(
        has("collect: missing; needed by train")
            && has("train: missing; needed by eval block-s-hard cpc-bc (not made yet)")
            && has("inspect:")
            && has("eval block-s-hard cpc-bc: not made yet"),
        "{pending:?}"
    );
    assert!(!has("train visual-bc") && !has("train htm"), "{pending:?}");
    assert_eq!(pending.len(), 4, "{pending:?}");
    let bytes_before = provenance::content_id_of(&model).unwrap();
    let stages = stages_of(&grid);
    let status = |label: &str| {
        stages
            .iter()
            .find(|s| s.split(':').next() == Some(label))
            .cloned()
            .unwrap_or_default()
    };
    assert!(status("collect").ends_with("Made"), "{stages:?}");
    assert!(status("train").ends_with("Made"), "{stages:?}");
    // The report is made again exactly when the rebuilt bytes differ
    // (training on several threads need not repeat them).
    let rebuilt_differs = provenance::content_id_of(&model).unwrap() != bytes_before;
    let inspect = status("inspect");
    assert_eq!(inspect.contains("Redone"), rebuilt_differs, "{stages:?}");
    assert_eq!(inspect.ends_with("Reused"), !rebuilt_differs, "{stages:?}");
    assert!(status("train visual-bc").ends_with("Reused"), "{stages:?}");
    assert!(status("train htm").ends_with("Reused"), "{stages:?}");
    assert!(model.exists() && bc_cell.exists());
    assert!(!run.visual_bc_model().exists() && !run.htm_model().exists());
    // The rebuilt ELAST checkpoint has the settings id of the old one: the
    // pair's other cells stay.
    assert_eq!(mtime(&cell), c1);
    assert!(finished(&grid, "block-s", 0).unwrap());
    std::fs::remove_file(provenance::record_file(&run.visual_bc_model())).unwrap();
    assert!(!finished(&grid, "block-s", 0).unwrap(), "a model record");
    // No temporary files were left behind anywhere.
    let mut stack = vec![out.clone()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                assert!(
                    !p.to_string_lossy().ends_with(".tmp"),
                    "left behind: {}",
                    p.display()
                );
            }
        }
    }
    let _ = std::fs::remove_dir_all(&out);
}
