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

#[test]
fn unknown_methods_and_missing_inputs_are_clear_errors() {
    let (ok, text) = elast(&["reproduce", "--env", "block-s", "--methods", "elast,magic"]);
    assert!(
        !ok && text.contains("unknown method 'magic'") && text.contains("cpc-cem"),
        "{text}"
    );
    let (ok, text) = elast(&["eval", "--method", "nope", "--run-dir", "x"]);
    assert!(!ok && text.contains("unknown method 'nope'"), "{text}");
    let dir = tmp("missing");
    let (ok, text) = elast(&[
        "eval",
        "--method",
        "elast",
        "--run-dir",
        dir.to_str().unwrap(),
    ]);
    assert!(
        !ok && text.contains("no trained elast model") && text.contains("elast train"),
        "{text}"
    );
    let (ok, text) = elast(&[
        "reproduce",
        "--shard",
        "3/2",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(!ok && text.contains("--shard 3/2"), "{text}");
    assert!(!text.contains("panicked"), "{text}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn unknown_env_and_bad_layout_are_clear_errors() {
    let (ok, text) = elast(&["collect", "--env", "block-x", "--quick"]);
    assert!(
        !ok && text.contains("unknown environment 'block-x'") && text.contains("block-s"),
        "{text}"
    );
    assert!(!text.contains("panicked"), "{text}");
    let dir = tmp("layout");
    let layout = write_layout(
        &dir,
        "bad.toml",
        "name = 'mine'\nmax_steps = 10\nlatent_dim = 8\nstep_scale = 3.0\n",
    );
    let (ok, text) = elast(&[
        "collect",
        "--env",
        "mine",
        "--layout",
        layout.to_str().unwrap(),
        "--quick",
    ]);
    assert!(
        !ok && text.contains("bad.toml") && text.contains("step_scale") && text.contains('3'),
        "{text}"
    );
    let (ok, text) = elast(&[
        "testcases",
        "--env",
        "block-s",
        "--level",
        "extreme",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        !ok && text.contains("extreme") && text.contains("medium"),
        "{text}"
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
    let (ok, text) = elast(&[
        "collect",
        "--env",
        "room",
        "--layout",
        l,
        "--episodes",
        "5",
        "--out",
        data.to_str().unwrap(),
    ]);
    assert!(ok, "{text}");
    assert!(data.exists() && data.with_extension("png").exists());
    let cases = dir.join("cases");
    let c = cases.to_str().unwrap();
    let (ok, text) = elast(&[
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
    assert!(ok, "{text}");
    let (ok, text) = elast(&["oracle", "--env", "room", "--layout", l, "--cases", c]);
    assert!(
        ok && text.contains("room") && text.contains("1.00"),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(dir);
}
