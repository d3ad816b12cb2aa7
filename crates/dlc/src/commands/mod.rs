//! Dispatch of the subcommands.

mod bench;
mod features;
mod ingest;
mod label;
mod run;
mod simulate;
mod sql;
mod train;

use anyhow::Result;

use crate::cli::{Cli, Command};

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
        Command::Sql(a) => sql::run(a),
        Command::Simulate(a) => simulate::run(a, cli.quiet),
        Command::Run { experiment, dry_run } => run::run(&experiment, dry_run, cli.quiet),
        Command::Bench(a) => bench::run(a, cli.quiet),
    }
}

fn rayon_threads(n: usize) -> Result<()> {
    dlc_highd::tracks::set_threads(n).map_err(|e| anyhow::anyhow!("--threads {n}: {e}"))
}
