//! The command line: clear errors for bad input, and the main commands work.

use std::process::Command;

fn elast(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_elast"))
        .args(args)
        .output()
        .expect("run elast");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("elast-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Writes a layout file `name` into `dir`.
fn write_layout(dir: &std::path::Path, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs `elast args`, which must succeed; returns what it printed.
fn succeeds(args: &[&str]) -> String {
    let (ok, text) = elast(args);
    assert!(ok, "{args:?} failed: {text}");
    text
}

/// Runs `elast args`, which must fail (exit code 1, no panic) with a message
/// holding every one of `needles`.
fn fails_with(args: &[&str], needles: &[&str]) {
    let (ok, text) = elast(args);
    assert!(!ok, "{args:?} succeeded: {text}");
    assert!(!text.contains("panicked"), "{args:?} panicked: {text}");
    for n in needles {
        assert!(text.contains(n), "{args:?}: no '{n}' in: {text}");
    }
}

#[test]
fn unknown_methods_and_missing_inputs_are_clear_errors() {
    fails_with(
        &["reproduce", "--env", "block-s", "--methods", "elast,magic"],
        &["unknown method 'magic'", "cpc-cem"],
    );
    fails_with(
        &["eval", "--method", "nope", "--run-dir", "x"],
        &["unknown method 'nope'"],
    );
    let dir = tmp("missing");
    let d = dir.to_str().unwrap();
    fails_with(
        &["eval", "--method", "elast", "--run-dir", d],
        &["no trained elast model", "elast train"],
    );
    fails_with(
        &["reproduce", "--shard", "3/2", "--out", d],
        &["--shard 3/2"],
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn unknown_env_and_bad_layout_are_clear_errors() {
    fails_with(
        &["collect", "--env", "block-x", "--quick"],
        &["unknown environment 'block-x'", "block-s"],
    );
    let dir = tmp("layout");
    let layout = write_layout(
        &dir,
        "bad.toml",
        "name = 'mine'\nmax_steps = 10\nlatent_dim = 8\nstep_scale = 3.0\n",
    );
    let l = layout.to_str().unwrap();
    fails_with(
        &["collect", "--env", "mine", "--layout", l, "--quick"],
        &["bad.toml", "step_scale", "3"],
    );
    let d = dir.to_str().unwrap();
    fails_with(
        &[
            "testcases",
            "--env",
            "block-s",
            "--level",
            "extreme",
            "--out",
            d,
        ],
        &["extreme", "medium"],
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn collect_testcases_and_oracle_on_a_custom_layout() {
    let dir = tmp("custom");
    let layout = write_layout(
        &dir,
        "room.toml",
        "name = 'room'\nmax_steps = 60\nlatent_dim = 8\n[[walls]]\nmin = [-0.05, -1.0]\nmax = [0.05, 0.6]\n",
    );
    let l = layout.to_str().unwrap();
    let data = dir.join("room.npz");
    let out = data.to_str().unwrap();
    succeeds(&[
        "collect",
        "--env",
        "room",
        "--layout",
        l,
        "--episodes",
        "5",
        "--out",
        out,
    ]);
    assert!(data.exists() && data.with_extension("png").exists());
    let cases = dir.join("cases");
    let c = cases.to_str().unwrap();
    succeeds(&[
        "testcases",
        "--env",
        "room",
        "--layout",
        l,
        "--n",
        "4",
        "--out",
        c,
    ]);
    let text = succeeds(&["oracle", "--env", "room", "--layout", l, "--cases", c]);
    assert!(text.contains("room") && text.contains("1.00"), "{text}");
    // The cases are filed under the layout's hash, never a bare name.
    let files: Vec<String> = std::fs::read_dir(&cases)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        files
            .iter()
            .any(|f| f.starts_with("room-layout-") && f.ends_with(".json")),
        "{files:?}"
    );
    assert!(!files.iter().any(|f| f == "room.json"), "{files:?}");
    // A built-in env's layout file, edited, is a custom world too: its cases
    // never land under the built-in suite's name, and a file renamed to it is
    // refused.
    let edited = write_layout(
        &dir,
        "longer-s.toml",
        &include_str!("../../sim/layouts/block-s.toml")
            .replacen("max_steps = 100", "max_steps = 120", 1)
            .replacen("name = \"block-s\"", "name = \"longer-s\"", 1),
    );
    let e = edited.to_str().unwrap();
    let text = succeeds(&["testcases", "--layout", e, "--n", "2", "--out", c]);
    assert!(text.contains("longer-s-layout-"), "{text}");
    assert!(!cases.join("block-s-medium.json").exists());
    // With --layout the env is the layout's: a built-in name is refused.
    fails_with(
        &[
            "testcases",
            "--env",
            "block-s",
            "--layout",
            e,
            "--level",
            "medium",
            "--out",
            c,
        ],
        &["longer-s", "--env"],
    );
    let keyed = std::fs::read_dir(&cases)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| {
            let n = p.file_name().unwrap().to_string_lossy().into_owned();
            n.starts_with("longer-s-layout-") && n.ends_with(".json")
        })
        .unwrap();
    std::fs::copy(&keyed, cases.join("block-s-medium.json")).unwrap();
    fails_with(
        &[
            "oracle", "--env", "block-s", "--level", "medium", "--cases", c,
        ],
        &["block-s-medium.json", "layout"],
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_custom_world_runs_through_the_grid_under_its_layouts_key() {
    let dir = tmp("custom-grid");
    let layout = write_layout(
        &dir,
        "room.toml",
        "name = 'room'\nmax_steps = 60\nlatent_dim = 8\n[[walls]]\nmin = [-0.05, -1.0]\nmax = [0.05, 0.6]\n",
    );
    let out = dir.join("results");
    let text = succeeds(&[
        "reproduce",
        "--layout",
        layout.to_str().unwrap(),
        "--methods",
        "random,oracle",
        "--quick",
        "--episodes",
        "10",
        "--seeds",
        "0",
        "--cases",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    // The run, its dataset, its suite and its cells are filed under the
    // layout's name and hash, never a bare or built-in name.
    let runs: Vec<String> = std::fs::read_dir(out.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(runs.len(), 1, "{runs:?}");
    let key = &runs[0];
    assert!(key.starts_with("room-layout-"), "{key}");
    let run = out.join("runs").join(key).join("seed0");
    assert!(run.join("data.npz").exists());
    let cell = run.join("eval").join(key).join("oracle.json");
    let cell: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cell).unwrap()).unwrap();
    assert_eq!(cell["suite"], key.as_str());
    assert!(out.join("testcases").join(format!("{key}.json")).exists());
    // The oracle solves every case, and the report lists the suite.
    let eps = cell["episodes"].as_array().unwrap();
    assert_eq!(eps.len(), 3);
    assert!(eps.iter().all(|e| e["success"] == true), "{cell}");
    let table = std::fs::read_to_string(out.join("report/TABLE1.md")).unwrap();
    assert!(table.contains(key.as_str()), "{table}\n{text}");
    // Every case is far apart by the oracle's route: at least max_steps / 4.
    let suite: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("testcases").join(format!("{key}.json"))).unwrap(),
    )
    .unwrap();
    for c in suite["cases"].as_array().unwrap() {
        assert!(c["witness_steps"].as_u64().unwrap() * 4 >= 60, "{c}");
    }
    let _ = std::fs::remove_dir_all(dir);
}
