//! The agents built on the planners and policies, one file each:
//! ELAST-MPC, CEM-MPC, a goal-conditioned policy, random actions, the
//! oracle, and a follower of a fixed latent path (for diagnosis).

mod cem;
mod elast;
mod goal_policy;
mod oracle;
mod path_follower;
mod random;

pub use cem::CemAgent;
pub use elast::ElastAgent;
pub use goal_policy::GoalPolicyAgent;
pub use oracle::OracleAgent;
pub use path_follower::{PathFollowerAgent, subgoal};
pub use random::RandomAgent;
