//! `elast`: the command line, one small file per command over the libraries.

mod commands;
mod common;

use clap::{Parser, Subcommand};

use commands::{collect, demo, eval, inspect, oracle, plan, report, reproduce, testcases, train};

#[derive(Parser)]
#[command(
    name = "elast",
    version,
    about = "Expansive Latent Space Trees: long-horizon control from images by planning in a learned latent space",
    long_about = "Expansive Latent Space Trees: long-horizon control from images by planning in a learned latent space.\n\n\
        Environments: block-s (levels medium, hard), block-asym, block-param, planar-robot, cable.\n\
        Start with `elast demo`; every subcommand has its own --help."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Quick end-to-end demo on block-s: collect a small dataset, train every
    /// model (quick preset), evaluate every method on a few test cases, and
    /// write the table, figures and an HTML page under --out.
    Demo(demo::Args),
    /// Collect a random-interaction dataset (.npz) and a montage PNG of its frames.
    Collect(collect::Args),
    /// Build the fixed test cases of an env (JSON), each with a witness action
    /// sequence that proves it solvable, and a PNG of them drawn on the scene.
    Testcases(testcases::Args),
    /// Run the true-state oracle planner in closed loop on test cases and print
    /// its success rate and mean steps beside the witnesses' mean length.
    Oracle(oracle::Args),
    /// Plan one query with ELAST and write the tree and path (JSON and a PNG
    /// over the scene). `--model oracle` plans on the env's true model.
    Plan(plan::Args),
    /// Evaluate one method on one env's test cases with a run folder's trained
    /// model; writes one JSON record per episode (success, steps, planning time).
    Eval(eval::Args),
    /// The model health report of an ELAST checkpoint: which learned piece
    /// works (encoder probe, context share, density, ensemble, policy), on
    /// its training data and on fresh held-out data; writes health.json.
    Inspect(inspect::Args),
    /// Reproduce Table 1: for every env and seed collect data, train every
    /// model and evaluate every method. Resumable; `--shard i/n` for job arrays.
    Reproduce(reproduce::Args),
    /// Merge every evaluated cell under --out into TABLE1.md, table1.csv and
    /// report/index.html.
    Report(report::Args),
    /// Train every learned model (encoder, forward model, ensemble, density,
    /// policy, context autoencoder) on a dataset; writes the checkpoint,
    /// metrics.json and training-curves.png under --out.
    Train(train::Args),
}

fn main() {
    // Bad flags exit 1 like every other bad input (clap's own code is 2);
    // --help and --version print and exit 0.
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            std::process::exit(if e.use_stderr() { 1 } else { 0 });
        }
    };
    let result = match &cli.command {
        Command::Demo(a) => demo::run(a),
        Command::Collect(a) => collect::run(a),
        Command::Testcases(a) => testcases::run(a),
        Command::Oracle(a) => oracle::run(a),
        Command::Plan(a) => plan::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Inspect(a) => inspect::run(a),
        Command::Reproduce(a) => reproduce::run(a),
        Command::Report(a) => report::run(a),
        Command::Train(a) => train::run(a),
    };
    if let Err(e) = result {
        eprintln!("error: {}", message(&e));
        std::process::exit(1);
    }
}

/// The error and its causes, each cause once: most errors already print
/// the cause they wrap, which `{:#}` would repeat.
fn message(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !text.contains(&c) {
            text.push_str(": ");
            text.push_str(&c);
        }
    }
    text
}
