//! Dispatch of the subcommands, and what only the binary knows: its build and its lock policy.

mod bench;
mod export;
mod features;
mod ingest;
mod label;
mod report;
mod run;
mod show;
mod simulate;
mod sql;
mod train;

use std::sync::OnceLock;

use anyhow::Result;
use dlc_experiment::{BuildInfo, LockPolicy};

use crate::cli::{Cli, Command};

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
        // `dlc train` checks its config file first, then locks (crates/dlc/src/commands/train.rs).
        Command::Evaluate { store, wait, .. } => Some(lock_store(store, *wait, false)?),
        Command::ImportPredictions(a) => Some(lock_store(&a.store, a.wait, false)?),
        _ => None,
    };
    match cli.command {
        Command::Ingest(a) => ingest::run(a, cli.quiet),
        Command::Label(a) => label::run(a, cli.quiet),
        Command::Features(a) => features::run(a, cli.quiet),
        Command::Train { store, config, wait } => train::run(&store, config.as_deref(), wait, cli.quiet),
        Command::Evaluate { store, models, cases, only, .. } => {
            train::run_evaluate(&store, models.as_deref(), cases, &only, cli.quiet)
        }
        Command::ImportPredictions(a) => train::run_import(&a),
        Command::Report(a) => report::run(a),
        Command::Sql(a) => sql::run(a),
        Command::Export(a) => export::run(a),
        Command::Simulate(a) => simulate::run(a, cli.quiet),
        Command::Run { experiment, dry_run, explain, wait } => {
            run::run(&experiment, dry_run, explain, wait, cli.quiet)
        }
        Command::Show(a) => show::run(a),
        Command::Bench(a) => bench::run(a, cli.quiet),
    }
}

/// This binary's build: the git commit `build.rs` recorded (an installed binary names its own source, not
/// the directory it runs in) and the crate versions of the Cargo.lock it was built with.
pub fn build_info() -> &'static BuildInfo {
    static INFO: OnceLock<BuildInfo> = OnceLock::new();
    INFO.get_or_init(|| {
        let lock = include_str!("../../../../Cargo.lock");
        BuildInfo::from_lock(env!("CARGO_PKG_VERSION"), env!("DLC_GIT_COMMIT"), lock)
    })
}

/// The text of `dlc --version`.
pub fn version_text() -> &'static str {
    static TEXT: OnceLock<String> = OnceLock::new();
    TEXT.get_or_init(|| build_info().version_text())
}

/// One command's stage, measured from [`Measured::start`] to [`Measured::done`].
struct Measured {
    stage: &'static str,
    meter: dlc_experiment::StageMeter,
    quiet: bool,
}

impl Measured {
    fn start(stage: &'static str, quiet: bool) -> Self {
        Measured { stage, meter: dlc_experiment::StageMeter::start(), quiet }
    }

    /// Unless quiet, prints the stage's line (wall time, rows or cases per second, peak memory) for `out`.
    fn done(self, out: &impl dlc_experiment::StageWork) {
        if !self.quiet {
            println!("{}", self.meter.finish(self.stage, out.work()));
        }
    }
}

/// `--wait` as a lock policy.
fn lock_policy(wait: bool) -> LockPolicy {
    if wait { LockPolicy::Wait } else { LockPolicy::Fail }
}

/// Takes the write lock of the store at `store` (creating the folder only when `create`): fails at once
/// when another process holds it, or with `wait` says so on stderr and waits.
fn lock_store(store: &std::path::Path, wait: bool, create: bool) -> Result<dlc_store::StoreLock> {
    Ok(dlc_experiment::lock_store(store, lock_policy(wait), create, &|m| eprintln!("{m}"))?)
}

/// Sets the number of worker threads of rayon's global pool (every parallel stage); once, before any work.
fn rayon_threads(n: usize) -> Result<()> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n.max(1))
        .build_global()
        .map_err(|e| anyhow::anyhow!("--threads {n}: {e}"))
}
