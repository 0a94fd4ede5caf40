//! Datasets: determinism, thread-count independence, file round trips, bad files.

use elast_sim::World;
use elast_sim::dataset::{CollectSize, CollectSpec, Dataset, collect};
use elast_sim::npz::{NpyArray, read_npz, write_npz};

fn spec(world: &World, seed: u64) -> CollectSpec<'_> {
    let env = world.name();
    let context = env == "block-param" || env == "planar-robot";
    let size = if context {
        CollectSize {
            contexts: 3,
            episodes_per_context: 2,
            episode_len: 6,
        }
    } else {
        CollectSize {
            contexts: 1,
            episodes_per_context: 6,
            episode_len: 8,
        }
    };
    CollectSpec {
        world,
        resolution: 32,
        size,
        seed,
    }
}

fn tmp(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("elast-ds-{}-{name}", std::process::id()))
}

#[test]
fn same_seed_same_bytes_different_seed_differs_any_thread_count() {
    for env in ["block-s", "block-param", "planar-robot"] {
        let a = collect(&spec(&World::builtin(env).unwrap(), 7), &|_| {}).unwrap();
        let one_thread = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let b = one_thread
            .install(|| collect(&spec(&World::builtin(env).unwrap(), 7), &|_| {}).unwrap());
        let c = collect(&spec(&World::builtin(env).unwrap(), 8), &|_| {}).unwrap();
        assert_eq!(a, b, "{env}: thread count changed the data");
        assert_ne!(
            a.frames, c.frames,
            "{env}: seeds 7 and 8 gave the same frames"
        );
        let (pa, pb) = (tmp(&format!("{env}-a.npz")), tmp(&format!("{env}-b.npz")));
        a.save(&pa).unwrap();
        b.save(&pb).unwrap();
        assert_eq!(
            std::fs::read(&pa).unwrap(),
            std::fs::read(&pb).unwrap(),
            "{env}: file bytes differ"
        );
        let back = Dataset::load(&pa).unwrap();
        assert_eq!(back, a);
        let _ = std::fs::remove_file(pa);
        let _ = std::fs::remove_file(pb);
    }
}

#[test]
fn data_follow_the_random_action_process_and_the_dynamics() {
    let d = collect(&spec(&World::builtin("block-s").unwrap(), 1), &|_| {}).unwrap();
    assert_eq!(d.len(), 48);
    assert_eq!(d.episode_starts, vec![0, 8, 16, 24, 32, 40, 48]);
    let mut increments = Vec::new();
    for t in d.transitions() {
        let (s0, s1, a) = (d.state(t), d.state(t + 1), d.action(t));
        assert!(a.iter().all(|v| (-1.0..=1.0).contains(v)));
        // Free motion is exactly 0.1 a; contact only shortens it.
        for k in 0..2 {
            assert!(
                (s1[k] - s0[k]).abs() <= 0.1 * a[k].abs() + 1e-4,
                "t {t}: {s0:?} -> {s1:?} with {a:?}"
            );
        }
        if d.episode[t + 1] == d.episode[t] && t + 2 < d.len() && d.episode[t + 2] == d.episode[t] {
            increments.push(d.action(t + 1)[0] - a[0]);
        }
    }
    // Consecutive actions are correlated: increments are much smaller than U(-1,1) gaps.
    let rms = (increments.iter().map(|x| x * x).sum::<f32>() / increments.len() as f32).sqrt();
    assert!(rms < 0.45, "action increments rms {rms}");
    // Contexts: one image per context, and every frame points at one.
    let p = collect(&spec(&World::builtin("block-param").unwrap(), 1), &|_| {}).unwrap();
    assert_eq!(p.contexts.len(), 3 * 3);
    assert_eq!(p.context_images.len(), 3 * 32 * 32 * 3);
    assert_eq!(p.context_id.iter().max(), Some(&2));
}

#[test]
fn bad_files_are_clear_errors() {
    let d = collect(&spec(&World::builtin("block-s").unwrap(), 2), &|_| {}).unwrap();
    let path = tmp("good.npz");
    d.save(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    // Truncated.
    let cut = tmp("cut.npz");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let e = Dataset::load(&cut).unwrap_err().to_string();
    assert!(e.contains("cut.npz"), "{e}");
    // Wrong metadata and wrong shapes.
    let mut arrays = read_npz(&path).unwrap();
    let mut meta: serde_json::Value = match &arrays["metadata"].data {
        elast_sim::npz::NpyData::Str(s) => serde_json::from_str(s).unwrap(),
        _ => unreachable!(),
    };
    meta["image_size"] = 64.into();
    arrays.insert("metadata".into(), NpyArray::string(&meta.to_string()));
    let wrong = tmp("wrong.npz");
    let refs: Vec<(&str, &NpyArray)> = arrays.iter().map(|(k, v)| (k.as_str(), v)).collect();
    write_npz(&wrong, &refs).unwrap();
    let e = Dataset::load(&wrong).unwrap_err().to_string();
    assert!(e.contains("frames") && e.contains("64"), "{e}");
    meta["image_size"] = 32.into();
    meta["env"] = "block-q".into();
    meta["layout"] = serde_json::Value::Null;
    arrays.insert("metadata".into(), NpyArray::string(&meta.to_string()));
    let refs: Vec<(&str, &NpyArray)> = arrays.iter().map(|(k, v)| (k.as_str(), v)).collect();
    write_npz(&wrong, &refs).unwrap();
    let e = Dataset::load(&wrong).unwrap_err().to_string();
    assert!(e.contains("block-q"), "{e}");
    meta["env"] = "block-s".into();
    arrays.insert("metadata".into(), NpyArray::string(&meta.to_string()));
    arrays.remove("actions");
    let refs: Vec<(&str, &NpyArray)> = arrays.iter().map(|(k, v)| (k.as_str(), v)).collect();
    write_npz(&wrong, &refs).unwrap();
    let e = Dataset::load(&wrong).unwrap_err().to_string();
    assert!(e.contains("actions"), "{e}");
    // Not a zip at all.
    std::fs::write(&wrong, b"hello").unwrap();
    assert!(Dataset::load(&wrong).is_err());
    for p in [path, cut, wrong] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn an_external_recording_saves_loads_and_refuses_bad_arrays() {
    use elast_sim::dataset::{ExternalRecording, episode_actions};
    let (s, t) = (16usize, 7usize);
    let frames: Vec<u8> = (0..t * s * s * 3).map(|i| (i % 251) as u8).collect();
    let actions: Vec<f32> = episode_actions(3, 0, 2, t).into_iter().flatten().collect();
    let rec = ExternalRecording {
        id: "my/Env-v0",
        frames: &frames,
        image_size: s,
        actions: &actions,
        action_dim: 2,
        states: &[],
        state_dim: 0,
        episode_lengths: &[4, 3],
        seed: 3,
    };
    let d = Dataset::from_external(&rec).unwrap();
    assert_eq!(d.meta.env, "gym:my/Env-v0");
    assert_eq!(d.episode_starts, vec![0, 4, 7]);
    assert_eq!(d.transitions().count(), 5);
    let path = tmp("external.npz");
    d.save(&path).unwrap();
    assert_eq!(Dataset::load(&path).unwrap(), d);
    let _ = std::fs::remove_file(&path);
    let wide = vec![1.5f32; t * 2];
    let e = Dataset::from_external(&ExternalRecording {
        actions: &wide,
        ..rec
    })
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("[-1, 1]"), "{e}");
    let e = Dataset::from_external(&ExternalRecording {
        episode_lengths: &[6, 1],
        ..rec
    })
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("episode 1"), "{e}");
}
