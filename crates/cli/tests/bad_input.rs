//! A corpus of bad inputs run through the real binary: every one must end
//! with exit code 1 and a message naming the problem, never a panic or an
//! abort, and must leave every file already written as it was.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use elast_sim::npz::{NpyArray, write_npz};

/// A work folder with the files a user would already have: a good dataset,
/// a broken one and one whose zip header lies, layouts, a run folder with a
/// garbage checkpoint and one with a checkpoint of another env.
fn workspace() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("elast-bad-input-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let status = Command::new(env!("CARGO_BIN_EXE_elast"))
        .args(["collect", "--quick", "--episodes", "4", "--out", "good.npz"])
        .current_dir(&dir)
        .output()
        .unwrap();
    assert!(status.status.success(), "{status:?}");
    let good = std::fs::read(dir.join("good.npz")).unwrap();
    std::fs::write(dir.join("cut.npz"), &good[..good.len() / 2]).unwrap();
    std::fs::write(dir.join("garbage.npz"), b"PK\x03\x04 not really").unwrap();
    // A zip entry declaring 4 GB decompressed from a few dozen bytes.
    let lie = dir.join("lie.npz");
    write_npz(&lie, &[("frames", &NpyArray::u8(vec![64], vec![7; 64]))]).unwrap();
    let mut bytes = std::fs::read(&lie).unwrap();
    for (sig, at) in [(0x04034b50u32, 22), (0x02014b50, 24)] {
        let pos = (0..bytes.len() - 4)
            .find(|&i| bytes[i..i + 4] == sig.to_le_bytes())
            .unwrap();
        bytes[pos + at..pos + at + 4].copy_from_slice(&(u32::MAX - 1).to_le_bytes());
    }
    std::fs::write(&lie, bytes).unwrap();
    let builtin = include_str!("../../sim/layouts/block-s.toml");
    let layouts = [
        ("big-block-s.toml", builtin.replacen("max_steps", "agent_size = 0.6\nmax_steps", 1)),
        ("renamed-param.toml", "name = \"block-param\"\nmax_steps = 50\nlatent_dim = 16\n".into()),
        (
            "huge-range.toml",
            "name = \"pw\"\nmax_steps = 50\nlatent_dim = 16\n[param_wall]\nwidth = 0.15\n\
             height = [0.6, 1.0]\ncenter_x = [-3e38, 3e38]\ncenter_y = [-0.3, 0.3]\n"
                .into(),
        ),
        (
            "covering.toml",
            "name = \"cover\"\nmax_steps = 50\nlatent_dim = 16\n[param_wall]\nwidth = 1.99\n\
             height = [1.99, 1.99]\ncenter_x = [0, 0]\ncenter_y = [0, 0]\n"
                .into(),
        ),
        ("agent.toml", "name = \"a\"\nmax_steps = 50\nlatent_dim = 8\nagent_size = 1.5\n".into()),
        ("unknown.toml", "name = \"u\"\nmax_steps = 50\nlatent_dim = 8\nwal = 1\n".into()),
        (
            "inverted.toml",
            "name = \"i\"\nmax_steps = 50\nlatent_dim = 8\n[[walls]]\nmin = [0.5, 0.0]\nmax = [0.2, 0.1]\n"
                .into(),
        ),
        (
            "nan.toml",
            "name = \"n\"\nmax_steps = 50\nlatent_dim = 8\n[[walls]]\nmin = [nan, 0.0]\nmax = [0.2, 0.1]\n"
                .into(),
        ),
        (
            "stream.toml",
            "name = \"s\"\nmax_steps = 50\nlatent_dim = 8\n[[streams]]\nmin = [0.0, 0.0]\n\
             max = [0.2, 0.1]\ndisplacement = [inf, 0.0]\n"
                .into(),
        ),
        ("broken.toml", "name = \"b\nmax_steps = ".into()),
        ("zero-steps.toml", "name = \"z\"\nmax_steps = 0\nlatent_dim = 8\n".into()),
        ("path-name.toml", "name = \"../up\"\nmax_steps = 50\nlatent_dim = 8\n".into()),
    ];
    for (name, text) in layouts {
        std::fs::write(dir.join(name), text).unwrap();
    }
    std::fs::write(dir.join("bad-config.json"), b"{\"bad\": 1}").unwrap();
    std::fs::write(dir.join("not-json.json"), b"not json").unwrap();
    let model_dir = dir.join("garbage-run/model");
    std::fs::create_dir_all(&model_dir).unwrap();
    std::fs::write(model_dir.join("model.safetensors"), [0xABu8; 4096]).unwrap();
    // A header-only safetensors file that says it was trained on block-asym.
    let header = br#"{"__metadata__":{"elast.env":"block-asym"}}"#;
    let mut other = (header.len() as u64).to_le_bytes().to_vec();
    other.extend_from_slice(header);
    let other_dir = dir.join("asym-run/model");
    std::fs::create_dir_all(&other_dir).unwrap();
    std::fs::write(other_dir.join("model.safetensors"), other).unwrap();
    std::fs::create_dir_all(dir.join("empty-results")).unwrap();
    // A custom world, and a header-only checkpoint of another world of the
    // same name (its wall moved).
    let room = "name = \"room\"\nmax_steps = 60\nlatent_dim = 8\n[[walls]]\nmin = [-0.05, -1.0]\nmax = [0.05, 0.6]\n";
    std::fs::write(dir.join("room.toml"), room).unwrap();
    let moved = room.replace("0.6]", "0.4]");
    let meta = serde_json::json!({"__metadata__": {"elast.env": "room", "elast.layout": moved}});
    let header = serde_json::to_vec(&meta).unwrap();
    let mut other = (header.len() as u64).to_le_bytes().to_vec();
    other.extend_from_slice(&header);
    let room_dir = dir.join("room-run/model");
    std::fs::create_dir_all(&room_dir).unwrap();
    std::fs::write(room_dir.join("model.safetensors"), other).unwrap();
    dir
}

/// Every file under `dir` with its contents.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(p.clone(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// `(arguments, what the message must say)`.
const CORPUS: &[(&str, &str)] = &[
    // Sizes, counts and durations from the command line.
    (
        "plan --start 0,0 --goal 0.5,0.5 --time-budget 1e20",
        "--time-budget",
    ),
    (
        "plan --start 0,0 --goal 0.5,0.5 --time-budget nan",
        "--time-budget",
    ),
    (
        "plan --start 0,0 --goal 0.5,0.5 --time-budget 0",
        "--time-budget",
    ),
    ("plan --start nan,0 --goal 0.5,0.5", "--start"),
    ("plan --start 0 --goal 0.5,0.5", "--start"),
    ("plan --start 0,0 --goal 5,5", "--goal"),
    ("plan --start 0,0", "--goal"),
    (
        "plan --start 0,0 --goal 0.5,0.5 --json good.npz --png good.npz",
        "same file",
    ),
    ("plan --start 0,0 --goal 0.5,0.5 --iterations 0", "n_iter"),
    ("testcases --n 100000000000000000 --out tc", "at most"),
    ("testcases --env nope --out tc", "nope"),
    (
        "testcases --env block-s --level extreme --out tc",
        "extreme",
    ),
    ("oracle --env cable --n 100000000000", "at most"),
    ("collect --episode-len 100000000000 --out a.npz", "memory"),
    (
        "collect --env block-param --contexts 4294967297 --episodes 4294967297 --out a.npz",
        "4294967297 contexts",
    ),
    ("collect --episodes 0 --out a.npz", "--episodes"),
    ("collect --episode-len 1 --out a.npz", "2 frames"),
    ("collect --resolution 0 --out a.npz", "resolution"),
    ("collect --resolution 100000 --out a.npz", "resolution"),
    ("collect --contexts 5 --out a.npz", "--contexts"),
    ("collect --quick --out good.png", ".npz"),
    ("collect --seed -1 --out a.npz", "-1"),
    (
        "train --env block-s --quick --threads 4294967295 --data good.npz --out m",
        "threads",
    ),
    (
        "train --env block-s --quick --threads 0 --data good.npz --out m",
        "threads",
    ),
    (
        "train --env block-s --quick --inverse-weight nan --data good.npz --out m",
        "encoder.inverse_weight",
    ),
    (
        "train --env block-s --quick --data missing.npz --out m",
        "missing.npz",
    ),
    (
        "train --env block-s --quick --data garbage.npz --out m",
        "garbage.npz",
    ),
    (
        "train --env block-s --quick --data cut.npz --out m",
        "cut.npz",
    ),
    (
        "train --env block-s --quick --data lie.npz --out m",
        "declares",
    ),
    (
        "train --env block-asym --quick --data good.npz --out m",
        "block-s data",
    ),
    (
        "train --env block-s --config bad-config.json --data good.npz --out m",
        "bad-config.json",
    ),
    (
        "train --env block-s --config not-json.json --data good.npz --out m",
        "not-json.json",
    ),
    (
        "train --env block-s --config missing.json --data good.npz --out m",
        "missing.json",
    ),
    // Models and results.
    (
        "eval --env block-s --run-dir nowhere",
        "no trained elast model",
    ),
    (
        "eval --env block-s --method nonsense --run-dir nowhere",
        "unknown method 'nonsense'",
    ),
    (
        "eval --env block-s --run-dir garbage-run --n 1",
        "model.safetensors",
    ),
    (
        "eval --env block-s --run-dir asym-run --n 1",
        "trained on block-asym",
    ),
    // Custom worlds: the model's world is checked by its layout's hash.
    (
        "eval --layout room.toml --run-dir room-run --n 1",
        "trained on room (custom layout",
    ),
    (
        "eval --env block-s --run-dir room-run --n 1",
        "not on block-s",
    ),
    (
        "eval --layout room.toml --run-dir asym-run --n 1",
        "trained on block-asym",
    ),
    (
        "eval --layout room.toml --level medium --run-dir room-run",
        "one suite",
    ),
    (
        "testcases --env block-s --layout room.toml --out tc",
        "named 'room'",
    ),
    (
        "reproduce --env block-s,cable --layout room.toml --out r",
        "one world",
    ),
    (
        "train --layout room.toml --quick --data good.npz --out m",
        "not room (custom layout",
    ),
    ("inspect --run-dir nowhere", "nowhere"),
    ("report --out empty-results", "no evaluated cells"),
    ("reproduce --seeds abc --out r", "--seeds"),
    (
        "reproduce --methods bogus --out r",
        "unknown method 'bogus'",
    ),
    ("reproduce --shard 3/2 --out r", "--shard 3/2"),
    ("reproduce --env nope --out r", "nope"),
    ("demo --out good.npz", "good.npz"),
    // Layouts.
    (
        "collect --quick --layout big-block-s.toml --out a.npz",
        "built-in",
    ),
    ("testcases --layout renamed-param.toml --out tc", "built-in"),
    (
        "collect --quick --layout huge-range.toml --out a.npz",
        "center_x",
    ),
    (
        "collect --quick --layout covering.toml --out a.npz",
        "no free space",
    ),
    (
        "collect --quick --layout agent.toml --out a.npz",
        "agent_size",
    ),
    ("collect --quick --layout unknown.toml --out a.npz", "wal"),
    (
        "collect --quick --layout inverted.toml --out a.npz",
        "walls[0]",
    ),
    ("collect --quick --layout nan.toml --out a.npz", "walls[0]"),
    (
        "collect --quick --layout stream.toml --out a.npz",
        "displacement",
    ),
    (
        "collect --quick --layout broken.toml --out a.npz",
        "broken.toml",
    ),
    (
        "collect --quick --layout zero-steps.toml --out a.npz",
        "max_steps",
    ),
    (
        "collect --quick --layout missing.toml --out a.npz",
        "missing.toml",
    ),
    (
        "collect --quick --layout path-name.toml --out a.npz",
        "field 'name'",
    ),
    (
        "plan --layout covering.toml --start 0,0 --goal 0.5,0.5",
        "no free space",
    ),
];

#[test]
fn every_bad_input_is_a_clear_error_that_changes_nothing() {
    assert!(CORPUS.len() >= 40);
    let dir = workspace();
    let mut failures = Vec::new();
    for (args, needle) in CORPUS {
        let before = snapshot(&dir);
        let out = Command::new(env!("CARGO_BIN_EXE_elast"))
            .args(args.split_whitespace())
            .current_dir(&dir)
            .output()
            .unwrap();
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        let after = snapshot(&dir);
        // Nothing changed, removed, or added (no partial output, no
        // temporary file left behind).
        let changed: Vec<_> = before
            .iter()
            .filter(|(p, bytes)| after.get(*p) != Some(bytes))
            .map(|(p, _)| p.display().to_string())
            .chain(
                after
                    .keys()
                    .filter(|p| !before.contains_key(*p))
                    .map(|p| format!("new {}", p.display())),
            )
            .collect();
        if out.status.code() != Some(1) || text.contains("panicked") || !text.contains(needle) {
            failures.push(format!(
                "`elast {args}`: exit {:?}, wanted 1 and '{needle}' in: {}",
                out.status.code(),
                text.trim()
            ));
        }
        if !changed.is_empty() {
            failures.push(format!("`elast {args}` changed {changed:?}"));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
