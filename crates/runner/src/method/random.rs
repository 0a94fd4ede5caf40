//! Random: the data-collection process's actions (paper Table 1's last row).

use elast_control::Agent;
use elast_control::agents::RandomAgent;

/// The paper's Table 1 row.
pub const PAPER: [(f64, f64); 6] = [
    (0.07, 0.02),
    (0.0, 0.0),
    (0.0, 0.0),
    (0.03, 0.02),
    (0.04, 0.01),
    (0.02, 0.01),
];

pub fn agent() -> Box<dyn Agent> {
    Box::new(RandomAgent::default())
}
