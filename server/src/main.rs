//! The `omomo` binary: turns a phone strapped to an object into full-body
//! human motion. Each subcommand is a thin module in `cli/` over library
//! functions; this file only parses flags, sets up tracing and dispatches.

mod cli;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "omomo",
    version,
    about = "Object motion in, full-body human motion out"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Parse a capture (pose log, optional mesh and rig offset) and print its report.
    Inspect(cli::inspect::Args),
    /// Run the capture server (HTTP API, job queue, model).
    Serve(cli::serve::Args),
    /// Run a worker-only node on a shared PostgreSQL queue.
    Worker(cli::worker::Args),
    /// Exit 0 when a node's health endpoint answers 200 (for containers).
    Healthcheck(cli::healthcheck::Args),
    /// Generate the procedural interaction dataset for training and evaluation.
    Data(cli::data::Args),
    /// Train one stage of a model on a dataset (CPU, resumable).
    Train(cli::train::Args),
    /// Score a model on the paper's metrics against baselines.
    Eval(cli::eval::Args),
    /// Convert the official OMOMO checkpoints into a model bundle.
    Import(cli::import::Args),
    /// Synthesize motion for a capture offline and write it to a file.
    Synth(cli::synth::Args),
    /// Manage API tokens.
    Token(cli::token::Args),
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Inspect(args) => cli::inspect::run(args),
        Command::Serve(args) => cli::serve::run(args),
        Command::Worker(args) => cli::worker::run(args),
        Command::Healthcheck(args) => cli::healthcheck::run(args),
        Command::Synth(args) => cli::synth::run(args),
        Command::Data(args) => cli::data::run(args),
        Command::Train(args) => cli::train::run(args),
        Command::Eval(args) => cli::eval::run(args),
        Command::Import(args) => cli::import::run(args),
        Command::Token(args) => cli::token::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
