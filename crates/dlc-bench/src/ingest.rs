//! `dlc bench ingest`: a generated highD-format tracks file of `--size-mb`, converted to zstd Parquet by
//! `dlc ingest`, by polars (`read_csv` → `write_parquet`) and by DuckDB (`COPY … TO … (FORMAT parquet)`), in
//! one run; prints wall time, MB/s, peak RSS and the ratios dlc/polars and dlc/duckdb.

use std::fmt;
use std::path::PathBuf;
use std::process::Command;

use crate::measure::{Measured, run as measure};
use crate::peers::{CSV_TO_PARQUET, python_with};
use crate::{Result, io, synth};

/// Parameters of the ingest benchmark.
#[derive(Debug, Clone)]
pub struct IngestBench {
    /// Size of the tracks file in MB.
    pub size_mb: u64,
    /// Working folder.
    pub work: PathBuf,
    /// Run the Python peers.
    pub peers: bool,
    /// The `dlc` executable to measure.
    pub dlc_exe: PathBuf,
    /// Suppress progress output.
    pub quiet: bool,
}

/// One tool's figures.
#[derive(Debug, Clone)]
pub struct Row {
    /// Tool name and version.
    pub tool: String,
    /// Seconds.
    pub seconds: f64,
    /// Peak RSS in bytes.
    pub peak_rss: u64,
    /// Output size in bytes.
    pub output_bytes: u64,
}

/// The benchmark's result table.
#[derive(Debug, Clone)]
pub struct IngestResult {
    /// Input tracks file size in bytes.
    pub input_bytes: u64,
    /// Rows in the file.
    pub rows: u64,
    /// Threads available.
    pub threads: usize,
    /// zstd level used by every tool.
    pub zstd_level: i32,
    /// dlc first, then the peers.
    pub rows_by_tool: Vec<Row>,
}

impl fmt::Display for IngestResult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "ingest benchmark: {:.0} MB tracks CSV, {} rows, {} threads, zstd level {}",
            self.input_bytes as f64 / 1e6,
            self.rows,
            self.threads,
            self.zstd_level
        )?;
        writeln!(
            f,
            "{:<22} {:>9} {:>9} {:>12} {:>12}",
            "tool", "wall s", "MB/s", "peak RSS MB", "parquet MB"
        )?;
        for r in &self.rows_by_tool {
            writeln!(
                f,
                "{:<22} {:>9.2} {:>9.1} {:>12.1} {:>12.1}",
                r.tool,
                r.seconds,
                self.input_bytes as f64 / 1e6 / r.seconds,
                r.peak_rss as f64 / 1e6,
                r.output_bytes as f64 / 1e6
            )?;
        }
        if let Some(dlc) = self.rows_by_tool.first() {
            for peer in &self.rows_by_tool[1..] {
                writeln!(
                    f,
                    "ratio dlc/{}: {:.2} (time; ≤ 1.0 means dlc is no slower)",
                    peer.tool.split(' ').next().unwrap_or(""),
                    dlc.seconds / peer.seconds
                )?;
            }
        }
        writeln!(f, "dlc validates every row and adds 10 road-frame columns; the peers only convert.")
    }
}

fn dir_size(p: &std::path::Path) -> u64 {
    if p.is_file() {
        return std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
    }
    std::fs::read_dir(p).map(|rd| rd.flatten().map(|e| dir_size(&e.path())).sum()).unwrap_or(0)
}

/// Runs the benchmark.
pub fn run(b: &IngestBench) -> Result<IngestResult> {
    const LEVEL: i32 = 3;
    let data = b.work.join(format!("ingest-{}mb", b.size_mb));
    let tracks = data.join("01_tracks.csv");
    let rows = if tracks.exists() && data.join("rows").exists() {
        std::fs::read_to_string(data.join("rows")).ok().and_then(|s| s.trim().parse().ok()).unwrap_or(0)
    } else {
        eprintln!("generating {} MB highD-format recording in {}", b.size_mb, data.display());
        let rows = synth::write_recording(&data, 1, b.size_mb * 1_000_000)?;
        std::fs::write(data.join("rows"), rows.to_string()).map_err(io("write row count"))?;
        rows
    };
    let input_bytes = std::fs::metadata(&tracks).map_err(io("stat tracks"))?.len();
    let out = b.work.join("out");
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).map_err(io("create out"))?;

    let mut table = Vec::new();
    let store = out.join("dlc-store");
    let mut cmd = Command::new(&b.dlc_exe);
    cmd.arg("--quiet")
        .arg("ingest")
        .arg(&data)
        .arg("--store")
        .arg(&store)
        .arg("--force")
        .arg("--zstd-level")
        .arg(LEVEL.to_string());
    let m: Measured = measure("dlc ingest", cmd)?;
    table.push(Row {
        tool: format!("dlc {}", env!("CARGO_PKG_VERSION")),
        seconds: m.wall_s,
        peak_rss: m.peak_rss,
        output_bytes: dir_size(&store.join("tracks")),
    });
    if b.peers {
        let py = python_with(&b.work, &["polars", "duckdb"])?;
        let script = b.work.join("csv_to_parquet.py");
        std::fs::write(&script, CSV_TO_PARQUET).map_err(io("write peer script"))?;
        for peer in ["polars", "duckdb"] {
            let dest = out.join(format!("{peer}.parquet"));
            let mut cmd = Command::new(&py);
            cmd.arg(&script).arg(peer).arg(&tracks).arg(&dest).arg(LEVEL.to_string());
            let m = measure(peer, cmd)?;
            let mut it = m.stdout.split_whitespace();
            let secs: f64 = it.next().and_then(|s| s.parse().ok()).unwrap_or(m.wall_s);
            let version = it.next().unwrap_or("?");
            table.push(Row {
                tool: format!("{peer} {version}"),
                seconds: secs,
                peak_rss: m.peak_rss,
                output_bytes: dir_size(&dest),
            });
        }
    }
    Ok(IngestResult {
        input_bytes,
        rows,
        threads: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        zstd_level: LEVEL,
        rows_by_tool: table,
    })
}
