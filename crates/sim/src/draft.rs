//! A test case as a sampler draws it, before it is checked and numbered
//! (its own module so that the env-specific samplers and the suite builder
//! in [`crate::testcases`] need not import each other).

use serde::{Deserialize, Serialize};

/// One test case before it is checked and numbered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TestCaseDraft {
    /// True context parameters (empty without context).
    pub context: Vec<f32>,
    pub start: Vec<f32>,
    pub goal: Vec<f32>,
    /// Actions (each `action_dim` long) that, replayed from `start` in the
    /// simulator, meet the success test for `goal`.
    pub witness: Vec<Vec<f32>>,
}
