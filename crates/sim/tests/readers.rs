//! The readers of user files never panic: a dataset archive with bytes
//! changed anywhere, and block layouts of any numbers, are read or refused
//! with an error; a layout that is accepted runs.

use elast_sim::Env;
use elast_sim::block::BlockEnv;
use elast_sim::dataset::{CollectSize, CollectSpec, Dataset, collect};
use elast_sim::layout::BlockLayout;
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A small valid dataset file's bytes.
fn dataset_bytes() -> &'static [u8] {
    static BYTES: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    BYTES.get_or_init(|| {
        let spec = CollectSpec {
            world: &elast_sim::World::builtin("block-s").unwrap(),
            resolution: 16,
            size: CollectSize {
                contexts: 1,
                episodes_per_context: 2,
                episode_len: 4,
            },
            seed: 0,
        };
        let path = std::env::temp_dir().join(format!("elast-readers-{}.npz", std::process::id()));
        collect(&spec, &|_| {}).unwrap().save(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        bytes
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn a_dataset_with_changed_bytes_loads_or_is_an_error(
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        cut in any::<prop::sample::Index>(),
        truncate in any::<bool>(),
    ) {
        let mut bytes = dataset_bytes().to_vec();
        for (at, b) in edits {
            let i = at.index(bytes.len());
            bytes[i] = b;
        }
        if truncate {
            bytes.truncate(cut.index(bytes.len()));
        }
        let path = std::env::temp_dir().join(format!(
            "elast-readers-mut-{}-{:?}.npz",
            std::process::id(),
            std::thread::current().id()
        ));
        std::fs::write(&path, &bytes).unwrap();
        // Either answer is fine; a panic or an abort fails the test.
        let _ = Dataset::load(&path);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn layouts_of_any_numbers_are_refused_or_run(
        agent in prop_oneof![Just(0.16f32), -1.0f32..2.0, Just(f32::NAN)],
        step in prop_oneof![Just(0.1f32), -1.0f32..2.0],
        wall in prop::array::uniform4(prop_oneof![-1.5f32..1.5, Just(f32::INFINITY), Just(-3e38f32)]),
        param in prop::option::of(prop::array::uniform4(prop_oneof![-1.5f32..2.5, Just(3e38f32)])),
        seed in 0u64..100,
    ) {
        let mut text = format!(
            "name = \"p\"\nmax_steps = 20\nlatent_dim = 8\nagent_size = {agent:?}\nstep_scale = {step:?}\n\
             [[walls]]\nmin = [{:?}, {:?}]\nmax = [{:?}, {:?}]\n",
            wall[0], wall[1], wall[2], wall[3]
        );
        if let Some(p) = param {
            text.push_str(&format!(
                "[param_wall]\nwidth = {:?}\nheight = [{:?}, {:?}]\ncenter_x = [{:?}, {:?}]\ncenter_y = [0.0, 0.0]\n",
                p[0], p[1], p[1].max(p[2]), -p[3].abs(), p[3].abs()
            ));
        }
        // TOML spells NaN `nan`.
        let text = text.replace("NaN", "nan");
        let Ok(layout) = BlockLayout::parse(&text, "generated") else {
            return Ok(());
        };
        let mut env = BlockEnv::new(layout, 16).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..3 {
            env.sample_context(&mut rng);
            env.reset(&mut rng);
            let step = env.layout().step_scale;
            for a in [[1.0f32, 0.0], [0.0, -1.0], [-1.0, 1.0]] {
                let before = env.state();
                env.step(&a).unwrap();
                let s = env.state();
                prop_assert!(!env.collides([s[0], s[1]]), "{text}: agent inside a wall at {s:?}");
                // A step never moves farther than asked (plus the skin kept
                // off walls): no jumps along or through a wall.
                let moved = ((s[0] - before[0]).powi(2) + (s[1] - before[1]).powi(2)).sqrt();
                let asked = step * (a[0] * a[0] + a[1] * a[1]).sqrt();
                prop_assert!(moved <= asked + 2e-3, "{text}: {before:?} -> {s:?}, asked {asked}");
            }
        }
    }
}
