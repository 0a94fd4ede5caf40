//! ELAST-MPC on an env's true model with a perfect state read-out: how often
//! do planner settings reach the goal? `cargo run --release -p elast-control
//! --example true_elast -- block-s medium 5000 1 20`
//! (env, level or -, n_iter, replan period, cases, and `runner` for the
//! runner's settings instead of the paper's). `cem` or `cem-best` in the
//! last place runs the CPC-CEM agent on the same true model instead (the
//! final mean executed, or the best sample): CEM's ceiling, without any
//! learned piece.

use elast_control::agents::{CemAgent, ElastAgent};
use elast_control::{AgentError, Encoder, StateEmbedding, TargetPolicy, TrueModel, run_episode};
use elast_plan::{CemConfig, CemExecute, PlannerConfig};
use elast_sim::make_env;
use elast_sim::testcases::{TEST_SEED, generate};

/// Hands the agent the true state (encoded as the true model's latent):
/// isolates planning and control from representation learning.
struct StateEncoder {
    latest: Vec<f32>,
}
impl Encoder for StateEncoder {
    fn latent_dim(&self) -> usize {
        self.latest.len()
    }
    fn set_scene(&mut self, _: &[u8]) -> Result<(), AgentError> {
        Ok(())
    }
    fn encode(&mut self, _: &[u8], _: usize) -> Result<Vec<f32>, AgentError> {
        Ok(self.latest.clone())
    }
}

/// Straight at the target in state space: the true local policy.
struct Straight {
    embedding: StateEmbedding,
    step: f32,
}
impl TargetPolicy for Straight {
    fn act(&mut self, z: &[f32], t: &[f32]) -> Result<Vec<f32>, AgentError> {
        let (mut s, mut g) = (Vec::new(), Vec::new());
        self.embedding.to_state(z, &mut s);
        self.embedding.to_state(t, &mut g);
        let wraps = self.embedding == StateEmbedding::WrappedFirstAngle;
        Ok(s.iter()
            .zip(&g)
            .enumerate()
            .map(|(i, (a, b))| {
                let mut d = b - a;
                if wraps && i == 0 {
                    d = (d + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU)
                        - std::f32::consts::PI;
                }
                (d / self.step).clamp(-1.0, 1.0)
            })
            .collect())
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let env_name = args.get(1).map(String::as_str).unwrap_or("block-s");
    let level = args.get(2).map(String::as_str).filter(|l| *l != "-");
    let n_iter: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(5000);
    let replan: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(1);
    let n: usize = args.get(5).and_then(|s| s.parse().ok()).unwrap_or(20);
    // "runner": the runner's ELAST settings (r_discard 0.75 r_neigh, 4 x
    // n_iter while no exact plan is held); anything else: the paper's.
    let mode = args.get(6).map(String::as_str);
    let runner = mode == Some("runner");
    let cem = match mode {
        Some("cem") => Some(CemExecute::Mean),
        Some("cem-best") => Some(CemExecute::BestSample),
        _ => None,
    };
    let suite = generate(env_name, level, None, n, TEST_SEED, &|_| {}).expect("suite");
    let (mut ok, mut steps, mut plan_s, mut plans) = (0, 0, 0.0, 0);
    for case in &suite.cases {
        let mut model_env = make_env(env_name, None, 32).unwrap();
        model_env.set_context(&case.draft.context).unwrap();
        let model = TrueModel::new(model_env, 0).unwrap();
        let mut env = make_env(env_name, None, 32).unwrap();
        let rec = match cem {
            Some(execute) => {
                let agent = CemAgent::new(
                    StateEncoder { latest: Vec::new() },
                    model,
                    CemConfig {
                        execute,
                        ..CemConfig::default()
                    },
                );
                run_episode(env.as_mut(), &mut TrueState(agent), case, 0, None)
            }
            None => {
                let cfg = PlannerConfig {
                    n_iter,
                    seed: case.id as u64,
                    r_discard_factor: runner.then_some(0.75),
                    ..PlannerConfig::default()
                };
                let mut agent = ElastAgent::new(
                    StateEncoder { latest: Vec::new() },
                    model,
                    Straight {
                        embedding: StateEmbedding::for_env(env_name),
                        // SPEC §2: the arm's joints move 0.12 a, a block 0.1 a.
                        step: if env_name == "planar-robot" {
                            0.12
                        } else {
                            0.1
                        },
                    },
                    cfg,
                );
                agent.replan_every = replan;
                if runner {
                    agent.unsolved_iterations = Some(4 * n_iter);
                } else {
                    agent.keep_exact_plan = false;
                }
                run_episode(env.as_mut(), &mut TrueState(agent), case, 0, None)
            }
        }
        .unwrap();
        ok += rec.success as usize;
        if rec.success {
            steps += rec.steps;
        }
        plan_s += rec.planning_seconds.iter().sum::<f64>();
        plans += rec.planning_seconds.len();
    }
    let what = match cem {
        Some(e) => format!("true-model CEM ({e:?})"),
        None => format!("n_iter {n_iter}"),
    };
    println!(
        "{env_name} {level:?} {what}: success {ok}/{} mean steps {:.1}, planning {:.1} ms/call",
        suite.cases.len(),
        steps as f64 / ok.max(1) as f64,
        plan_s * 1e3 / plans.max(1) as f64
    );
}

/// An agent on the true model whose encoder is handed the true state's
/// latent before each call.
trait OnTrueState: elast_control::Agent {
    fn hold(&mut self, state: &[f32]);
}
impl OnTrueState for ElastAgent<StateEncoder, TrueModel, Straight> {
    fn hold(&mut self, state: &[f32]) {
        self.encoder.latest = self.model.latent_of(state);
    }
}
impl OnTrueState for CemAgent<StateEncoder, TrueModel> {
    fn hold(&mut self, state: &[f32]) {
        self.encoder.latest = self.model.latent_of(state);
    }
}

/// The encoder cannot see the env, so the episode is wrapped by hand: the
/// agent's encode() returns the state put in before each call.
struct TrueState<A>(A);
impl<A: OnTrueState> elast_control::Agent for TrueState<A> {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn begin(&mut self, setup: &elast_control::EpisodeSetup) -> Result<(), AgentError> {
        self.0.hold(setup.goal_state);
        self.0.begin(setup)
    }
    fn act(
        &mut self,
        obs: &elast_control::Observation,
    ) -> Result<elast_control::Decision, AgentError> {
        self.0.hold(obs.state);
        self.0.act(obs)
    }
}
