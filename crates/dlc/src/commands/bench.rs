//! `dlc bench`: runs the benchmarks of the dlc-bench crate and prints their tables.

use anyhow::Result;

use crate::cli::{BenchArgs, BenchCommand};

pub fn run(a: BenchArgs, quiet: bool) -> Result<()> {
    let exe = std::env::current_exe()?;
    match a.which {
        BenchCommand::Ingest { size_mb, work, no_peers } => {
            let r = dlc_bench::ingest::run(&dlc_bench::ingest::IngestBench {
                size_mb,
                work,
                peers: !no_peers,
                dlc_exe: exe,
                quiet,
            })?;
            print!("{r}");
        }
        BenchCommand::Features { store, work } => {
            let r = dlc_bench::features::run(&store, &work)?;
            print!("{r}");
        }
        BenchCommand::Train { samples, epochs, batch, pairs, project, work } => {
            let b = dlc_bench::train::TrainBench { samples, epochs, batches: batch, pairs, project };
            let r = dlc_bench::train::run(&work, &b)?;
            print!("{r}");
        }
        BenchCommand::Label { store } => {
            let r = dlc_bench::label::run(&store)?;
            print!("{r}");
        }
        BenchCommand::Simulate { recordings, work } => {
            let r = dlc_bench::simulate::run(recordings, &work)?;
            print!("{r}");
        }
    }
    Ok(())
}
