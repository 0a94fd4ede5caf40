//! The report reads what it can: one bad results file never hides the
//! others, copies of run folders do not count twice, and what it leaves
//! out is named.

use elast_runner::io::write_json;
use elast_runner::report::table::CellResult;
use elast_runner::report::write_report;
use elast_runner::{Method, Results, load_cells};

fn cell(suite: &str, seed: u64) -> CellResult {
    CellResult {
        suite: suite.into(),
        suite_hash: Some("0123456789abcdef".into()),
        method: Method::Random,
        seed,
        episodes: Vec::new(),
        train_seconds: None,
    }
}

#[test]
fn bad_and_misplaced_results_are_skipped_and_named() {
    let dir = std::env::temp_dir().join(format!("elast-report-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Results::new(&dir);
    let eval = |seed_folder: &str| {
        dir.join("runs/block-asym")
            .join(seed_folder)
            .join("eval/block-asym")
    };
    write_json(&eval("seed0").join("random.json"), &cell("block-asym", 0)).unwrap();
    // The cell's record of what made it is not a cell.
    let record = elast_runner::provenance::record_file(&eval("seed0").join("random.json"));
    write_json(
        &record,
        &elast_runner::provenance::Record::new("eval", serde_json::Value::Null),
    )
    .unwrap();
    // A backup copy of the run folder, a corrupt record, a misfiled one.
    write_json(
        &eval("seed0.bak").join("random.json"),
        &cell("block-asym", 0),
    )
    .unwrap();
    std::fs::write(eval("seed0").join("oracle.json"), b"{ not json").unwrap();
    write_json(&eval("seed1").join("random.json"), &cell("block-asym", 7)).unwrap();
    let (cells, skipped) = load_cells(&out);
    assert_eq!(cells.len(), 1, "{cells:?}");
    assert_eq!(skipped.len(), 3, "{skipped:?}");
    let reasons: Vec<String> = skipped
        .iter()
        .map(|s| format!("{}: {}", s.path.display(), s.reason))
        .collect();
    assert!(
        reasons.iter().any(|r| r.contains("seed0.bak")),
        "{reasons:?}"
    );
    assert!(
        reasons.iter().any(|r| r.contains("oracle.json")),
        "{reasons:?}"
    );
    assert!(
        reasons.iter().any(|r| r.contains("holds seed 7")),
        "{reasons:?}"
    );
    // The report is written from the good cell and lists the others.
    let written = write_report(&out).unwrap();
    assert_eq!(written.skipped, skipped);
    let html = std::fs::read_to_string(written.dir.join("index.html")).unwrap();
    assert!(html.contains("Left out") && html.contains("oracle.json"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn cells_of_another_suite_under_the_same_name_are_left_out() {
    let dir = std::env::temp_dir().join(format!("elast-report-hash-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Results::new(&dir);
    let suite = elast_sim::testcases::generate("block-asym", None, None, 1, 3, &|_| {}).unwrap();
    suite
        .save(&out.testcases().join("block-asym.json"))
        .unwrap();
    let eval = |seed: u64| {
        dir.join(format!(
            "runs/block-asym/seed{seed}/eval/block-asym/random.json"
        ))
    };
    let with_hash = |seed, hash: Option<&str>| CellResult {
        suite_hash: hash.map(str::to_string),
        ..cell("block-asym", seed)
    };
    write_json(&eval(0), &with_hash(0, Some(&suite.hash))).unwrap();
    // Made on an earlier suite file of the same name, and on one that
    // recorded no hash at all.
    write_json(&eval(1), &with_hash(1, Some("fedcba9876543210"))).unwrap();
    write_json(&eval(2), &with_hash(2, None)).unwrap();
    let (cells, skipped) = load_cells(&out);
    assert_eq!(cells.len(), 1, "{cells:?}");
    assert_eq!(cells[0].seed, 0);
    assert_eq!(skipped.len(), 2, "{skipped:?}");
    assert!(
        skipped[0].reason.contains("another suite") && skipped[1].reason.contains("no suite hash"),
        "{skipped:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_results_folder_without_cells_is_an_error() {
    let dir = std::env::temp_dir().join(format!("elast-report-empty-{}", std::process::id()));
    let e = write_report(&Results::new(&dir)).unwrap_err().to_string();
    assert!(e.contains("no evaluated cells"), "{e}");
}
