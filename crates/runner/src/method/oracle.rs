//! The oracle (not in the paper): A* on the true state with the true
//! dynamics, replanned whenever the state leaves the plan; Table 1's
//! upper-bound row.

use elast_control::Agent;
use elast_control::agents::OracleAgent;
use elast_sim::World;

use crate::Result;

/// Resolution of the oracle's search env: it never renders, so the
/// smallest image that builds an env will do.
const SEARCH_RESOLUTION: usize = 32;

pub fn agent(world: &World) -> Result<Box<dyn Agent>> {
    Ok(Box::new(OracleAgent::new(world.make(SEARCH_RESOLUTION)?)))
}
