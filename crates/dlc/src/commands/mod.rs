//! Dispatch of the subcommands.

mod bench;
mod features;
mod ingest;
mod label;
mod manifest;
mod report;
mod run;
mod simulate;
mod sql;
mod train;

use anyhow::Result;

use crate::cli::{Cli, Command};

pub use manifest::version_text;

/// Runs the parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    if let Some(n) = cli.threads {
        rayon_threads(n)?;
    }
    match cli.command {
        Command::Ingest(a) => ingest::run(a, cli.quiet),
        Command::Label(a) => label::run(a, cli.quiet),
        Command::Features(a) => features::run(a, cli.quiet),
        Command::Train { store, config } => train::run(&store, config.as_deref(), cli.quiet),
        Command::Evaluate { store, models, cases, only } => {
            train::run_evaluate(&store, models.as_deref(), cases, &only, cli.quiet)
        }
        Command::Report(a) => report::run(a),
        Command::Sql(a) => sql::run(a),
        Command::Simulate(a) => simulate::run(a, cli.quiet),
        Command::Run { experiment, dry_run, explain } => run::run(&experiment, dry_run, explain, cli.quiet),
        Command::Bench(a) => bench::run(a, cli.quiet),
    }
}

/// Sets the number of worker threads of rayon's global pool (every parallel stage); once, before any work.
fn rayon_threads(n: usize) -> Result<()> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n.max(1))
        .build_global()
        .map_err(|e| anyhow::anyhow!("--threads {n}: {e}"))
}
