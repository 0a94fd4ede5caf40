//! Metrics of an epoch: named numbers, averaged over batches.

use std::collections::BTreeMap;

use tch::Tensor;

/// Metric name -> value for one epoch of one split.
pub type Metrics = BTreeMap<String, f64>;

/// Mean of each metric over batches.
#[derive(Default)]
pub(crate) struct Mean {
    sums: Metrics,
    n: f64,
}

impl Mean {
    /// Adds one batch's values.
    pub(crate) fn add(&mut self, items: &[(&str, f64)]) {
        for (k, v) in items {
            *self.sums.entry((*k).to_string()).or_default() += v;
        }
        self.n += 1.0;
    }

    /// The means (0 batches count as 1, leaving sums of 0).
    pub(crate) fn finish(self) -> Metrics {
        let n = self.n.max(1.0);
        self.sums.into_iter().map(|(k, v)| (k, v / n)).collect()
    }
}

/// The value of a one-element tensor.
pub(crate) fn scalar(t: &Tensor) -> f64 {
    t.double_value(&[])
}

/// `name value` pairs for a progress line.
pub(crate) fn fmt_metrics(m: &Metrics) -> String {
    m.iter()
        .map(|(k, v)| format!("{k} {v:.4}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Metrics from name / value pairs.
pub(crate) fn metrics(items: &[(&str, f64)]) -> Metrics {
    items.iter().map(|(k, v)| ((*k).to_string(), *v)).collect()
}
