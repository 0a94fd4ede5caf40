//! The model health reports of a results folder, as one table per data
//! split for the report page.

use std::fmt::Write as _;

use crate::inspect::{
    ContextProbe, GoalRegion, HEALTH_FILE, HealthMetrics, HealthReport, SideProbe,
};
use crate::io::{read_json, sorted_entries};
use crate::layout::{Results, RunLayout};

/// Every run's health report (`runs/<env>/seed<k>/model/health.json`), with
/// its run's name; reports that cannot be read are left out.
pub fn load_health(out: &Results) -> Vec<(String, HealthReport)> {
    let mut found = Vec::new();
    for env in sorted_entries(&out.runs()) {
        for seed in sorted_entries(&env) {
            let path = RunLayout::new(&seed).elast_dir().join(HEALTH_FILE);
            if let Ok(report) = read_json::<HealthReport>(&path) {
                let name = format!(
                    "{} {}",
                    env.file_name().unwrap_or_default().to_string_lossy(),
                    seed.file_name().unwrap_or_default().to_string_lossy()
                );
                found.push((name, report));
            }
        }
    }
    found
}

/// Markdown: one table on the held-out data, one on the training data.
pub fn health_markdown(reports: &[(String, HealthReport)]) -> String {
    let mut out = String::new();
    if reports.is_empty() {
        return out;
    }
    for (split, held_out) in [("held-out data", true), ("training data", false)] {
        let _ = writeln!(out, "\n## Model health ({split}; `elast inspect`)\n");
        let _ = writeln!(
            out,
            "| run | probe R² x, y | whole-state probe R² | context share | density AUC shuffled / reversed / noise | pass tau_t | ensemble MSE / step² | blocked: share, ensemble MSE / step² | ensemble steps grown: blocked / free | goal region: false arrivals; missed | h_f MSE | policy MSE / zero-action | witness followed | context probe R² | side probe: confusers in goal region |"
        );
        let _ = writeln!(
            out,
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
        );
        for (name, r) in reports {
            let m: &HealthMetrics = if held_out { &r.held_out } else { &r.training };
            let _ = writeln!(
                out,
                "| {name} | {:.2}, {:.2} | {} | {} | {:.3} / {:.3} / {:.3} | {:.3} | {:.4} / {:.4} | {} | {} | {} | {:.4} | {:.3} / {:.3} | {} | {} | {} |",
                m.probe_r2[0],
                m.probe_r2[1],
                m.state_probe_r2
                    .map_or("–".to_string(), |v| format!("{v:.2}")),
                m.context_variance_share
                    .map_or("–".to_string(), |v| format!("{v:.3}")),
                m.density_auc_shuffled,
                m.density_auc_reversed,
                m.density_auc_noise,
                m.density_pass_rate,
                m.ensemble_mse,
                m.mean_sq_step,
                m.blocked_summary(),
                m.accepted_summary(),
                GoalRegion::summary(m.goal_region.as_ref()),
                m.forward_mse,
                m.policy_mse,
                m.zero_action_mse,
                r.witness.as_ref().map_or("–".to_string(), |w| format!(
                    "{} of {} {}",
                    w.successes, w.cases, w.suite
                )),
                r.context_probe
                    .as_ref()
                    .map_or("–".to_string(), ContextProbe::summary),
                SideProbe::summary(r.side_probe.as_ref()),
            );
        }
    }
    out
}
