//! Table 1: success rates (mean ± std over seeds) for every suite and method,
//! beside the paper's numbers, with per-cell steps, planning times and
//! training times. Markdown and CSV.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use elast_control::EpisodeRecord;
use elast_sim::testcases::{Family, SUITES, suite_name};

use crate::method::Method;

/// Suites of a family in table order (the paper's column order first).
pub fn family_order(family: Family) -> Vec<String> {
    SUITES
        .iter()
        .filter(|d| d.family == family)
        .map(|d| suite_name(d.env, d.level))
        .collect()
}

/// Every suite in table order: the paper-literal ones, then the strict.
pub fn suite_order() -> Vec<String> {
    let mut v = family_order(Family::Paper);
    v.extend(family_order(Family::Strict));
    v
}

/// The paper's Table 1 (mean, std), by method and suite: paper-literal
/// suites only (the strict ones are not the paper's).
pub fn paper_value(method: Method, suite: &str) -> Option<(f64, f64)> {
    let row = method.paper_row()?;
    family_order(Family::Paper)
        .iter()
        .position(|s| s == suite)
        .and_then(|i| row.get(i).copied())
}

/// One evaluated cell: a suite, a method, a seed.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CellResult {
    pub suite: String,
    /// The suite's [`TestSuite::hash`](elast_sim::testcases::TestSuite):
    /// the report joins only cells of one suite.
    #[serde(default)]
    pub suite_hash: Option<String>,
    pub method: Method,
    pub seed: u64,
    pub episodes: Vec<EpisodeRecord>,
    /// Seconds spent training the models this cell used (if any).
    pub train_seconds: Option<f64>,
}

impl CellResult {
    pub fn success_rate(&self) -> f64 {
        self.episodes.iter().filter(|e| e.success).count() as f64
            / self.episodes.len().max(1) as f64
    }
}

/// Aggregates of one (suite, method) over seeds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Summary {
    pub suite: String,
    pub method: Method,
    pub seeds: usize,
    pub episodes: usize,
    pub success_mean: f64,
    pub success_std: f64,
    pub mean_steps_successful: Option<f64>,
    pub planning_median_s: Option<f64>,
    pub planning_p95_s: Option<f64>,
    pub train_seconds_mean: Option<f64>,
    pub paper: Option<(f64, f64)>,
}

fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    Some(sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64))
}

/// Summaries of every (suite, method) found, in the paper's order.
pub fn summarize(cells: &[CellResult]) -> Vec<Summary> {
    let order = suite_order();
    // Methods in Table 1's order (the enum's), suites in the paper's, then
    // any other suite by name.
    let mut groups: BTreeMap<(Method, usize, String), Vec<&CellResult>> = BTreeMap::new();
    for c in cells {
        let si = order
            .iter()
            .position(|s| *s == c.suite)
            .unwrap_or(order.len());
        groups
            .entry((c.method, si, c.suite.clone()))
            .or_default()
            .push(c);
    }
    groups
        .into_iter()
        .map(|((method, _, suite), cs)| {
            let rates: Vec<f64> = cs.iter().map(|c| c.success_rate()).collect();
            let mean = rates.iter().sum::<f64>() / rates.len() as f64;
            // Population std over runs, as "mean ± std over 3 runs" reports.
            let std =
                (rates.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / rates.len() as f64).sqrt();
            let ok: Vec<f64> = cs
                .iter()
                .flat_map(|c| {
                    c.episodes
                        .iter()
                        .filter(|e| e.success)
                        .map(|e| e.steps as f64)
                })
                .collect();
            let mut plan: Vec<f64> = cs
                .iter()
                .flat_map(|c| {
                    c.episodes
                        .iter()
                        .flat_map(|e| e.planning_seconds.iter().copied())
                })
                .collect();
            plan.sort_by(f64::total_cmp);
            let train: Vec<f64> = cs.iter().filter_map(|c| c.train_seconds).collect();
            Summary {
                paper: paper_value(method, &suite),
                seeds: cs.len(),
                episodes: cs.iter().map(|c| c.episodes.len()).sum(),
                success_mean: mean,
                success_std: std,
                mean_steps_successful: (!ok.is_empty())
                    .then(|| ok.iter().sum::<f64>() / ok.len() as f64),
                planning_median_s: quantile(&plan, 0.5),
                planning_p95_s: quantile(&plan, 0.95),
                train_seconds_mean: (!train.is_empty())
                    .then(|| train.iter().sum::<f64>() / train.len() as f64),
                suite,
                method,
            }
        })
        .collect()
}

fn fmt_opt(v: Option<f64>, f: impl Fn(f64) -> String) -> String {
    v.map(f).unwrap_or_else(|| "–".into())
}

/// One success-rate table over `suites` (those with a result), a row per
/// method.
fn success_table(out: &mut String, summaries: &[Summary], suites: &[String]) {
    let suites: Vec<&String> = suites
        .iter()
        .filter(|s| summaries.iter().any(|x| x.suite == **s))
        .collect();
    let mut methods: Vec<Method> = Vec::new();
    for s in summaries {
        if !methods.contains(&s.method) && suites.contains(&&s.suite) {
            methods.push(s.method);
        }
    }
    let names: Vec<&str> = suites.iter().map(|s| s.as_str()).collect();
    let _ = writeln!(out, "| Method | {} |", names.join(" | "));
    let _ = writeln!(out, "|---|{}", "---|".repeat(suites.len()));
    for m in &methods {
        let mut row = format!("| {m} |");
        for s in &suites {
            let cell = summaries.iter().find(|x| x.method == *m && x.suite == **s);
            let text = match cell {
                Some(c) => {
                    let paper = c
                        .paper
                        .map(|(pm, ps)| format!(" [{pm:.2} ± {ps:.2}]"))
                        .unwrap_or_default();
                    format!(
                        " {:.2} ± {:.2} (n={}){paper} |",
                        c.success_mean, c.success_std, c.seeds
                    )
                }
                None => " – |".into(),
            };
            row.push_str(&text);
        }
        let _ = writeln!(out, "{row}");
    }
}

/// The Markdown report: Table 1 on the paper-literal suites (ours vs the
/// paper), the strict suites (and any other) in a second table, then
/// per-cell details.
pub fn table1_markdown(summaries: &[Summary]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# Table 1: success rates (mean ± std over seeds); paper's value in brackets\n"
    );
    let paper = family_order(Family::Paper);
    success_table(&mut out, summaries, &paper);
    let mut rest = family_order(Family::Strict);
    for s in summaries {
        if !paper.contains(&s.suite) && !rest.contains(&s.suite) {
            rest.push(s.suite.clone());
        }
    }
    if summaries.iter().any(|s| rest.contains(&s.suite)) {
        let _ = writeln!(
            out,
            "\n## Strict suites (harder than the paper's text; SPEC §2) and other suites\n"
        );
        success_table(&mut out, summaries, &rest);
    }
    let _ = writeln!(out, "\n## Per cell\n");
    let _ = writeln!(
        out,
        "| suite | method | seeds | episodes | success | mean steps (successful) | planning median / p95 (ms) | training (s) |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|");
    for s in summaries {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {:.2} ± {:.2} | {} | {} / {} | {} |",
            s.suite,
            s.method,
            s.seeds,
            s.episodes,
            s.success_mean,
            s.success_std,
            fmt_opt(s.mean_steps_successful, |v| format!("{v:.1}")),
            fmt_opt(s.planning_median_s, |v| format!("{:.1}", v * 1e3)),
            fmt_opt(s.planning_p95_s, |v| format!("{:.1}", v * 1e3)),
            fmt_opt(s.train_seconds_mean, |v| format!("{v:.0}")),
        );
    }
    out
}

/// Table 1 as CSV, one row per (suite, method), empty fields where a value
/// is missing.
pub fn table1_csv(summaries: &[Summary]) -> String {
    let mut out = String::from(
        "suite,method,seeds,episodes,success_mean,success_std,paper_mean,paper_std,mean_steps_successful,planning_median_s,planning_p95_s,train_seconds_mean\n",
    );
    let o = |v: Option<f64>| v.map(|x| format!("{x}")).unwrap_or_default();
    for s in summaries {
        let fields = [
            s.suite.clone(),
            s.method.to_string(),
            s.seeds.to_string(),
            s.episodes.to_string(),
            s.success_mean.to_string(),
            s.success_std.to_string(),
            o(s.paper.map(|p| p.0)),
            o(s.paper.map(|p| p.1)),
            o(s.mean_steps_successful),
            o(s.planning_median_s),
            o(s.planning_p95_s),
            o(s.train_seconds_mean),
        ];
        let _ = writeln!(out, "{}", fields.join(","));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ep(success: bool, steps: usize, plan: &[f64]) -> EpisodeRecord {
        EpisodeRecord {
            case: 0,
            method: "elast".into(),
            seed: 0,
            success,
            steps,
            planning_seconds: plan.to_vec(),
            path_length: 0.0,
            final_distance: 0.0,
        }
    }

    #[test]
    fn summaries_average_over_seeds_and_sit_beside_the_paper() {
        let cell = |seed, eps: Vec<EpisodeRecord>| CellResult {
            suite: "block-s-medium".into(),
            suite_hash: None,
            method: Method::Elast,
            seed,
            episodes: eps,
            train_seconds: Some(10.0 * (seed + 1) as f64),
        };
        let cells = vec![
            cell(
                0,
                vec![ep(true, 10, &[0.01, 0.03]), ep(false, 100, &[0.02])],
            ),
            cell(1, vec![ep(true, 20, &[0.05]), ep(true, 30, &[0.04])]),
        ];
        let s = summarize(&cells);
        assert_eq!(s.len(), 1);
        let s = &s[0];
        assert!((s.success_mean - 0.75).abs() < 1e-12 && (s.success_std - 0.25).abs() < 1e-12);
        assert_eq!(s.mean_steps_successful, Some(20.0));
        assert_eq!(s.planning_median_s, Some(0.03));
        assert_eq!(s.train_seconds_mean, Some(15.0));
        assert_eq!(s.paper, Some((0.97, 0.01)));
        let md = table1_markdown(std::slice::from_ref(s));
        assert!(
            md.contains("0.75 ± 0.25") && md.contains("[0.97 ± 0.01]"),
            "{md}"
        );
        let csv = table1_csv(std::slice::from_ref(s));
        assert_eq!(csv.lines().count(), 2);
    }
}
