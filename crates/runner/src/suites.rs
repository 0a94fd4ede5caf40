//! Test suites: which suites a request names, and each suite's file, loaded
//! and checked when it is there, generated (from the fixed test seed) and
//! written when it is not. One place for the grid and every command.

use std::path::Path;

use elast_sim::testcases::{
    Family, SUITES, TEST_SEED, TestSuite, check_level, generate, keyed_suite_name, suites_of_env,
};

use crate::layout::suite_file;
use crate::{Result, RunError};

/// A suite: an env, for block-s a level, and the hash of the custom layout
/// it is drawn in, if any (`BlockLayout::hash`): part of its name, so that a
/// custom world's cases never pass for a built-in env's.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SuiteId {
    pub env: String,
    pub level: Option<String>,
    pub layout_hash: Option<String>,
}

impl SuiteId {
    pub fn new(env: &str, level: Option<&str>) -> Self {
        SuiteId {
            env: env.to_string(),
            level: level.map(str::to_string),
            layout_hash: None,
        }
    }
    /// The same suite drawn in the layout of `layout_hash`.
    pub fn in_layout(self, layout_hash: Option<String>) -> Self {
        SuiteId {
            layout_hash,
            ..self
        }
    }
    pub fn name(&self) -> String {
        keyed_suite_name(
            &self.env,
            self.level.as_deref(),
            self.layout_hash.as_deref(),
        )
    }
}

/// The suites of one env: the paper-literal ones first (the first is the
/// one a single-suite summary uses), then the strict ones.
pub fn suites_of(env: &str) -> Vec<SuiteId> {
    let defs = suites_of_env(env);
    if defs.is_empty() {
        return vec![SuiteId::new(env, None)];
    }
    defs.iter().map(|d| SuiteId::new(env, d.level)).collect()
}

/// The level that names an env's paper-literal suites together (block-s:
/// medium and hard; the others: their one paper suite).
pub const PAPER_FAMILY: &str = "paper";

/// The suites a command addresses: every suite (`all`; with the level
/// [`PAPER_FAMILY`], every paper-literal one), one level of `env`, its
/// paper-literal ones ([`PAPER_FAMILY`]), or every level of it.
pub fn select(env: &str, level: Option<&str>, all: bool) -> Result<Vec<SuiteId>> {
    if all {
        return match level {
            None => Ok(SUITES
                .iter()
                .map(|d| SuiteId::new(d.env, d.level))
                .collect()),
            Some(PAPER_FAMILY) => Ok(SUITES
                .iter()
                .filter(|d| d.family == Family::Paper)
                .map(|d| SuiteId::new(d.env, d.level))
                .collect()),
            Some(l) => Err(RunError::Invalid(format!(
                "--all with --level {l}: a level belongs to one env; with --all give no \
                 level or --level {PAPER_FAMILY}"
            ))),
        };
    }
    match level {
        None => Ok(suites_of(env)),
        // The paper-literal family alone: Table 1's columns of the env (a
        // world without levels, as a custom layout, has its one suite).
        Some(PAPER_FAMILY) => {
            let defs = suites_of_env(env);
            if defs.is_empty() {
                return Ok(vec![SuiteId::new(env, None)]);
            }
            let paper: Vec<SuiteId> = defs
                .iter()
                .filter(|d| d.family == Family::Paper)
                .map(|d| SuiteId::new(env, d.level))
                .collect();
            if paper.is_empty() {
                return Err(RunError::Invalid(format!(
                    "--level {PAPER_FAMILY}: {env} has no paper-literal suite"
                )));
            }
            Ok(paper)
        }
        Some(l) => {
            check_level(env, Some(l))?;
            Ok(vec![SuiteId::new(env, Some(l))])
        }
    }
}

/// How to make a suite that is not there yet.
#[derive(Clone, Copy)]
pub struct Generate<'a> {
    /// A block-world layout replacing the env's built-in one.
    pub layout: Option<&'a Path>,
    pub seed: u64,
    pub progress: &'a (dyn Fn(usize) + Sync),
}

impl Default for Generate<'_> {
    fn default() -> Self {
        Generate {
            layout: None,
            seed: TEST_SEED,
            progress: &|_| {},
        }
    }
}

/// Generates the suite's `n` cases and writes them into `dir`.
pub fn generate_into(dir: &Path, id: &SuiteId, n: usize, how: &Generate) -> Result<TestSuite> {
    let suite = generate(
        &id.env,
        id.level.as_deref(),
        how.layout,
        n,
        how.seed,
        how.progress,
    )?;
    suite.save(&suite_file(dir, &id.name()))?;
    Ok(suite)
}

/// The suite's first `n` cases from its file in `dir` (checked: its env and
/// level, and that it holds `n` cases), generated and written if missing.
/// Returns the suite and whether it was generated.
pub fn load_or_generate(
    dir: &Path,
    id: &SuiteId,
    n: usize,
    how: &Generate,
) -> Result<(TestSuite, bool)> {
    let path = suite_file(dir, &id.name());
    if !path.exists() {
        return Ok((generate_into(dir, id, n, how)?, true));
    }
    let mut s = load(dir, id)?;
    if s.cases.len() < n {
        return Err(RunError::SuiteMismatch {
            path,
            found: format!("{} cases", s.cases.len()),
            expected: format!("at least {n}"),
        });
    }
    s.cases.truncate(n);
    Ok((s, false))
}

/// The suite's file in `dir`, checked to hold the suite's env and level.
pub fn load(dir: &Path, id: &SuiteId) -> Result<TestSuite> {
    let path = suite_file(dir, &id.name());
    let s = TestSuite::load(&path)?;
    if s.env != id.env || s.level != id.level || s.layout_hash != id.layout_hash {
        let layout = |h: &Option<String>| {
            h.as_ref()
                .map_or(String::new(), |h| format!(" in layout {h}"))
        };
        return Err(RunError::SuiteMismatch {
            path,
            found: format!(
                "test cases of {} {:?}{}",
                s.env,
                s.level,
                layout(&s.layout_hash)
            ),
            expected: format!("{} {:?}{}", id.env, id.level, layout(&id.layout_hash)),
        });
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(ids: &[SuiteId]) -> Vec<String> {
        ids.iter().map(SuiteId::name).collect()
    }

    #[test]
    fn the_paper_level_names_the_paper_literal_suites_alone() {
        let bs = names(&select("block-s", Some(PAPER_FAMILY), false).expect("block-s"));
        assert_eq!(bs, ["block-s-medium", "block-s-hard"]);
        let pr = select("planar-robot", Some(PAPER_FAMILY), false).expect("planar-robot");
        assert_eq!(pr, [SuiteId::new("planar-robot", None)]);
        // Every paper suite of every env, and no strict one.
        let all = select("block-s", Some(PAPER_FAMILY), true).expect("all");
        let paper = SUITES.iter().filter(|d| d.family == Family::Paper).count();
        assert_eq!(all.len(), paper);
        assert!(all.len() < SUITES.len());
        assert!(names(&all).iter().all(|n| !n.contains("strict")), "{all:?}");
    }

    #[test]
    fn a_level_with_all_or_of_another_env_is_refused_by_name() {
        let e = select("block-s", Some("hard"), true).expect_err("--all --level hard");
        assert!(e.to_string().contains("--level hard"), "{e}");
        let e = select("planar-robot", Some("hard"), false).expect_err("no such level");
        assert!(e.to_string().contains("'hard'"), "{e}");
    }
}
