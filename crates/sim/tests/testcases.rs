//! Test cases are built as SPEC §2 says, carry witnesses that replay to
//! success, and the oracle solves them in closed loop.

use elast_sim::make_env;
use elast_sim::oracle::{SearchConfig, replay, run_closed_loop, search, search_best};
use elast_sim::testcases::{FAR_APART, FORMAT_VERSION, Family, TestSuite, generate};

fn suite(env: &str, level: Option<&str>, n: usize) -> TestSuite {
    generate(env, level, None, n, 1234, &|_| {}).unwrap()
}

fn check_witnesses_and_oracle(s: &TestSuite) {
    let mut env = make_env(&s.env, None, 32).unwrap();
    let mut model = make_env(&s.env, None, 32).unwrap();
    let cfg = SearchConfig::for_env(&s.env);
    for case in &s.cases {
        let d = &case.draft;
        env.set_context(&d.context).unwrap();
        assert!(d.witness.len() <= env.max_steps());
        let steps = replay(env.as_mut(), &d.start, &d.goal, &d.witness).unwrap();
        assert_eq!(
            steps,
            Some(case.witness_steps),
            "{}: case {} witness does not replay",
            s.env,
            case.id
        );
        assert!(
            !env.is_success(&d.start, &d.goal),
            "{}: case {} starts at its goal",
            s.env,
            case.id
        );
        let ep = run_closed_loop(
            env.as_mut(),
            model.as_mut(),
            &d.context,
            &d.start,
            &d.goal,
            &cfg,
        )
        .unwrap();
        assert!(
            ep.success,
            "{}: oracle failed case {}: {ep:?}",
            s.env, case.id
        );
        assert!(ep.steps <= env.max_steps());
    }
}

fn lane(y: f32) -> i32 {
    if y < -1.0 / 3.0 {
        0
    } else if y < 1.0 / 3.0 {
        1
    } else {
        2
    }
}

#[test]
fn block_s_paper_cases_are_one_or_two_walls_apart() {
    let medium = suite("block-s", Some("medium"), 8);
    assert_eq!(medium.family, Family::Paper);
    let mut sides = [0usize; 2];
    for c in &medium.cases {
        let (s, g) = (&c.draft.start, &c.draft.goal);
        let (ls, lg) = (lane(s[1]), lane(g[1]));
        assert_eq!((ls - lg).abs(), 1, "medium: lanes {ls} and {lg}");
        let d = (s[0] - g[0]).hypot(s[1] - g[1]);
        assert!(d >= FAR_APART, "only {d} apart: {s:?} {g:?}");
        sides[usize::from(s[0] > 0.0)] += 1;
    }
    // No side constraint: starts on both halves.
    assert!(sides[0] > 0 && sides[1] > 0, "{sides:?}");
    check_witnesses_and_oracle(&medium);
    let hard = suite("block-s", Some("hard"), 6);
    for c in &hard.cases {
        let lanes = [lane(c.draft.start[1]), lane(c.draft.goal[1])];
        assert!(lanes == [0, 2] || lanes == [2, 0], "hard: lanes {lanes:?}");
    }
    check_witnesses_and_oracle(&hard);
    // The same seed gives the same cases.
    assert_eq!(suite("block-s", Some("hard"), 6).cases, hard.cases);
}

#[test]
fn block_s_strict_cases_are_away_from_the_gap() {
    let strict = suite("block-s", Some("medium-strict"), 6);
    assert_eq!(strict.family, Family::Strict);
    assert_eq!(strict.name(), "block-s-medium-strict");
    for c in &strict.cases {
        let (s, g) = (&c.draft.start, &c.draft.goal);
        let (ls, lg) = (lane(s[1]), lane(g[1]));
        assert_eq!((ls - lg).abs(), 1, "lanes {ls} and {lg}");
        // Away from the gap: bottom-middle gap is on the right, middle-top on the left.
        if ls.min(lg) == 0 {
            assert!(s[0] <= 0.0 && g[0] <= 0.0, "{s:?} {g:?}");
        } else {
            assert!(s[0] >= 0.0 && g[0] >= 0.0, "{s:?} {g:?}");
        }
    }
    check_witnesses_and_oracle(&strict);
}

#[test]
fn cable_strict_cases_defeat_a_straight_walk() {
    use elast_sim::Env as _;
    let strict = suite("cable", Some("strict"), 3);
    assert_eq!(strict.family, Family::Strict);
    assert_eq!(strict.name(), "cable-strict");
    let mut env = elast_sim::cable::CableEnv::new(32).unwrap();
    for c in &strict.cases {
        env.set_state(&c.draft.start).unwrap();
        assert!(!elast_sim::cable::straight_walk_meets(
            &mut env,
            &c.draft.goal,
            strict.max_steps
        ));
    }
}

#[test]
fn block_asym_cases_go_up_where_the_stream_cannot_help() {
    let paper = suite("block-asym", None, 6);
    for c in &paper.cases {
        let (st, g) = (&c.draft.start, &c.draft.goal);
        assert!(st[1] < -0.5 && g[1] > 0.5, "{st:?} {g:?}");
    }
    assert!(paper.cases.iter().any(|c| c.draft.start[0] > 0.0));
    check_witnesses_and_oracle(&paper);
    let strict = suite("block-asym", Some("strict"), 6);
    for c in &strict.cases {
        let (st, g) = (&c.draft.start, &c.draft.goal);
        assert!(
            st[1] < -0.5 && g[1] > 0.5 && st[0] < 0.0 && g[0] < 0.0,
            "{st:?} {g:?}"
        );
        // Going round the right takes far more than the straight distance.
        assert!(
            c.witness_steps as f32 > 1.5 * (g[1] - st[1]) / 0.1,
            "witness {} steps",
            c.witness_steps
        );
    }
    check_witnesses_and_oracle(&strict);
}

#[test]
fn block_param_cases_are_on_opposite_sides_of_the_wall() {
    for level in [None, Some("strict")] {
        let s = suite("block-param", level, 6);
        let mut outside = 0;
        for c in &s.cases {
            let [h, cx, cy] = [c.draft.context[0], c.draft.context[1], c.draft.context[2]];
            let (st, g) = (&c.draft.start, &c.draft.goal);
            assert!(
                (st[0] - cx) * (g[0] - cx) < 0.0,
                "same side: {st:?} {g:?} wall x {cx}"
            );
            let within = [st, g].iter().all(|p| (p[1] - cy).abs() <= h / 2.0);
            assert!(within || level.is_none(), "outside the wall's extent");
            outside += usize::from(!within);
        }
        if level.is_none() {
            // The paper's: any height, so some pass above or below the wall.
            assert!(outside > 0);
        }
        check_witnesses_and_oracle(&s);
        assert_ne!(s.cases[0].draft.context, s.cases[1].draft.context);
    }
}

#[test]
fn planar_robot_cases_are_far_apart() {
    for level in [None, Some("strict")] {
        let s = suite("planar-robot", level, 5);
        for c in &s.cases {
            let d = elast_sim::arm::wrap_angle(c.draft.goal[0] - c.draft.start[0]).abs();
            assert!(
                d >= std::f32::consts::FRAC_PI_2 - 1e-4,
                "base angles only {d} apart"
            );
        }
        check_witnesses_and_oracle(&s);
    }
}

#[test]
fn every_suite_file_records_its_definition_and_refuses_edits() {
    let s = suite("block-s", Some("hard"), 2);
    assert_eq!(s.hash, s.cases_hash());
    assert!(s.definition.contains("two walls"), "{}", s.definition);
    let p = std::env::temp_dir().join(format!("elast-tc-hash-{}.json", std::process::id()));
    s.save(&p).unwrap();
    assert_eq!(TestSuite::load(&p).unwrap(), s);
    // One coordinate edited: refused, naming the field.
    let mut edited = s.clone();
    edited.cases[0].draft.goal[0] += 0.01;
    std::fs::write(&p, serde_json::to_string(&edited).unwrap()).unwrap();
    let e = TestSuite::load(&p).unwrap_err().to_string();
    assert!(e.contains("field hash"), "{e}");
    // A file of the old format (drawn by the strict rules) is named as such.
    let mut old = serde_json::to_value(&s).unwrap();
    old["format_version"] = 1.into();
    std::fs::write(&p, old.to_string()).unwrap();
    let e = TestSuite::load(&p).unwrap_err().to_string();
    assert!(e.contains("format_version 1"), "{e}");
    let _ = std::fs::remove_file(p);
}

#[test]
fn bad_levels_and_files_are_errors() {
    assert!(
        generate("block-s", None, None, 1, 0, &|_| {})
            .unwrap_err()
            .to_string()
            .contains("medium")
    );
    assert!(generate("block-asym", Some("hard"), None, 1, 0, &|_| {}).is_err());
    assert!(generate("cable", Some("hard"), None, 1, 0, &|_| {}).is_err());
    let p = std::env::temp_dir().join(format!("elast-tc-{}.json", std::process::id()));
    std::fs::write(&p, format!("{{\"format_version\": {FORMAT_VERSION}}}")).unwrap();
    let e = TestSuite::load(&p).unwrap_err().to_string();
    assert!(e.contains("not a test-case file"), "{e}");
    let _ = std::fs::remove_file(p);
}

#[test]
fn a_search_out_of_budget_returns_an_approximate_route_the_closed_loop_finishes() {
    // Along the bottom lane of block-s: no wall between, about 30 steps.
    let (start, goal) = ([-0.8f32, -0.8f32], [0.8f32, -0.8f32]);
    let mut env = make_env("block-s", None, 32).unwrap();
    let mut model = make_env("block-s", None, 32).unwrap();
    // Five expansions reach five steps deep at most.
    let cfg = SearchConfig {
        max_expansions: 5,
        ..SearchConfig::default()
    };
    let max_steps = env.max_steps();
    assert!(
        search(env.as_mut(), &start, &goal, max_steps, &cfg)
            .unwrap()
            .is_none()
    );
    let p = search_best(env.as_mut(), &start, &goal, max_steps, &cfg)
        .unwrap()
        .expect("some progress");
    assert!(!p.exact);
    assert_eq!(p.states.len(), p.actions.len() + 1);
    let end = p.states.last().unwrap().clone();
    assert!(env.distance(&end, &goal) < env.distance(&start, &goal) - 0.1);
    // The replay of an approximate plan ends where it says.
    env.set_state(&start).unwrap();
    for a in &p.actions {
        env.step(a).unwrap();
    }
    assert_eq!(env.state(), end);
    // Leg after leg, the closed loop gets there with the same tiny budget.
    let ep = run_closed_loop(env.as_mut(), model.as_mut(), &[], &start, &goal, &cfg).unwrap();
    assert!(ep.success && ep.replans > 1, "{ep:?}");
}

/// The oracle on the cable's 100 test cases (run by hand, ~2 min):
/// `cargo test -p elast-sim --test testcases cable_oracle -- --ignored --nocapture`.
/// Prints the success rate, mean steps and the failed cases; 0.93 before
/// the side-of-the-pole heuristic.
#[test]
#[ignore]
fn cable_oracle_on_the_full_suite() {
    let s = generate(
        "cable",
        None,
        None,
        100,
        elast_sim::testcases::TEST_SEED,
        &|_| {},
    )
    .unwrap();
    let mut env = make_env("cable", None, 32).unwrap();
    let mut model = make_env("cable", None, 32).unwrap();
    let cfg = SearchConfig::for_env("cable");
    let (mut ok, mut steps, mut failed) = (0, 0, Vec::new());
    for case in &s.cases {
        let d = &case.draft;
        let ep = run_closed_loop(
            env.as_mut(),
            model.as_mut(),
            &d.context,
            &d.start,
            &d.goal,
            &cfg,
        )
        .unwrap();
        if ep.success {
            ok += 1;
            steps += ep.steps;
        } else {
            failed.push(case.id);
        }
    }
    println!(
        "cable oracle: {ok} of {}, mean steps {:.1}; failed {failed:?}",
        s.cases.len(),
        steps as f64 / ok.max(1) as f64
    );
    assert!(ok >= 93, "{ok} of 100");
}

#[test]
fn a_custom_worlds_suite_is_far_apart_by_the_oracles_route_and_loads_back() {
    // block-s's walls under a name of its own: drawn anywhere free, keyed
    // by the layout's hash, every witness at least a quarter of max steps.
    let dir = std::env::temp_dir().join(format!("elast-tc-custom-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = elast_sim::layout::BlockLayout::builtin_text("block-s")
        .unwrap()
        .replace("name = \"block-s\"", "name = \"longer-s\"");
    let layout = dir.join("longer-s.toml");
    std::fs::write(&layout, text).unwrap();
    let s = generate("longer-s", None, Some(&layout), 6, 5, &|_| {}).unwrap();
    assert_eq!(s.family, Family::Paper);
    assert!(s.definition.contains("anywhere"), "{}", s.definition);
    assert!(s.layout_hash.is_some());
    for c in &s.cases {
        assert!(
            c.witness_steps * 4 >= s.max_steps,
            "case {}: witness {} of {}",
            c.id,
            c.witness_steps,
            s.max_steps
        );
    }
    let p = dir.join(format!("{}.json", s.name()));
    assert!(s.name().starts_with("longer-s-layout-"), "{}", s.name());
    s.save(&p).unwrap();
    assert_eq!(TestSuite::load(&p).unwrap(), s);
    // Levels are the built-in envs'; a custom world has one suite.
    let e = generate("longer-s", Some("medium"), Some(&layout), 1, 5, &|_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("medium") && e.contains("custom layout"), "{e}");
    // The env of a layout is its name: another --env is refused, naming both.
    let e = generate("block-s", Some("medium"), Some(&layout), 1, 5, &|_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("longer-s") && e.contains("--env"), "{e}");
    let asym = dir.join("named-block-asym.toml");
    std::fs::write(
        &asym,
        elast_sim::layout::BlockLayout::builtin_text("block-asym").unwrap(),
    )
    .unwrap();
    let e = generate("block-s", Some("hard"), Some(&asym), 1, 5, &|_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("block-asym") && e.contains("--env"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
