//! Dispatch of the subcommands.

mod bench;
mod export;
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

pub use train::EvalCases;

/// Runs the parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    if let Some(n) = cli.threads {
        rayon_threads(n)?;
    }
    // The stages hold the store's write lock for the whole command (tables, manifest, stages.json,
    // labelling.json, models/, train.json); the library calls below share it. `dlc run` takes it itself.
    let _lock = match &cli.command {
        Command::Label(a) => Some(lock_store(&a.store, a.wait, false)?),
        Command::Features(a) => Some(lock_store(&a.store, a.wait, false)?),
        Command::Train { store, wait, .. } | Command::Evaluate { store, wait, .. } => {
            Some(lock_store(store, *wait, false)?)
        }
        _ => None,
    };
    match cli.command {
        Command::Ingest(a) => ingest::run(a, cli.quiet),
        Command::Label(a) => label::run(a, cli.quiet),
        Command::Features(a) => features::run(a, cli.quiet),
        Command::Train { store, config, .. } => train::run(&store, config.as_deref(), cli.quiet),
        Command::Evaluate { store, models, cases, only, .. } => {
            train::run_evaluate(&store, models.as_deref(), cases, &only, cli.quiet)
        }
        Command::Report(a) => report::run(a),
        Command::Sql(a) => sql::run(a),
        Command::Export(a) => export::run(a),
        Command::Simulate(a) => simulate::run(a, cli.quiet),
        Command::Run { experiment, dry_run, wait } => run::run(&experiment, dry_run, wait, cli.quiet),
        Command::Bench(a) => bench::run(a, cli.quiet),
    }
}

/// Takes the write lock of the store at `store` (creating the folder only when `create`): fails at once
/// when another process holds it, or with `wait` says so on stderr and waits.
pub fn lock_store(store: &std::path::Path, wait: bool, create: bool) -> Result<dlc_store::StoreLock> {
    let say = |m: &str| eprintln!("{m}");
    let on_busy = if wait { dlc_store::OnBusy::Wait(&say) } else { dlc_store::OnBusy::Fail };
    Ok(if create {
        dlc_store::StoreLock::acquire_creating(store, on_busy)?
    } else {
        dlc_store::StoreLock::acquire(store, on_busy)?
    })
}

/// Reads the `[section]` table of a TOML file (or, when it has none, its top-level keys) as `T`; unknown keys
/// and bad values are errors naming the file.
pub fn read_section<T: serde::de::DeserializeOwned>(path: &std::path::Path, section: &str) -> Result<T> {
    use anyhow::Context;
    let text = std::fs::read_to_string(path).with_context(|| format!("read {}", path.display()))?;
    let value: toml::Table = toml::from_str(&text).with_context(|| format!("parse {}", path.display()))?;
    let table = match value.get(section) {
        Some(toml::Value::Table(t)) => t.clone(),
        _ => value,
    };
    toml::from_str(&toml::to_string(&table)?)
        .with_context(|| format!("config {}: [{section}]", path.display()))
}

fn rayon_threads(n: usize) -> Result<()> {
    dlc_highd::tracks::set_threads(n).map_err(|e| anyhow::anyhow!("--threads {n}: {e}"))
}
