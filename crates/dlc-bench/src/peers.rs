//! The Python peers (polars, DuckDB): a local virtualenv with them installed by pip when missing, and the
//! scripts they run.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::{BenchError, Result, io};

/// A virtualenv's Python that can import `modules`, creating the venv and pip-installing them if needed.
pub fn python_with(work: &Path, modules: &[&str]) -> Result<PathBuf> {
    let venv = work.join("venv");
    let py = venv.join("bin/python");
    let probe = |py: &Path| {
        Command::new(py)
            .arg("-c")
            .arg(format!("import {}", modules.join(", ")))
            .status()
            .map(|s| s.success())
            .unwrap_or(false)
    };
    if py.exists() && probe(&py) {
        return Ok(py);
    }
    if !py.exists() {
        eprintln!("creating virtualenv {}", venv.display());
        let st = Command::new("python3")
            .arg("-m")
            .arg("venv")
            .arg(&venv)
            .status()
            .map_err(io("python3 -m venv"))?;
        if !st.success() {
            return Err(BenchError::Command { what: "python3 -m venv".into(), detail: st.to_string() });
        }
    }
    eprintln!("pip install {}", modules.join(" "));
    let st = Command::new(&py)
        .args(["-m", "pip", "install", "-q"])
        .args(modules)
        .status()
        .map_err(io("pip install"))?;
    if !st.success() || !probe(&py) {
        return Err(BenchError::Command {
            what: format!("pip install {}", modules.join(" ")),
            detail: st.to_string(),
        });
    }
    Ok(py)
}

/// The conversion script: `python peers.py polars|duckdb SRC.csv OUT.parquet LEVEL`; prints the seconds the
/// conversion took (imports excluded) and the library version.
pub const CSV_TO_PARQUET: &str = r#"
import sys, time
mode, src, out, level = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
if mode == "polars":
    import polars as pl
    t = time.perf_counter()
    pl.read_csv(src).write_parquet(out, compression="zstd", compression_level=level)
    dt = time.perf_counter() - t
    print(dt, pl.__version__)
elif mode == "duckdb":
    import duckdb
    con = duckdb.connect()
    t = time.perf_counter()
    con.execute(f"COPY (SELECT * FROM read_csv('{src}')) TO '{out}' (FORMAT parquet, COMPRESSION zstd, COMPRESSION_LEVEL {level})")
    dt = time.perf_counter() - t
    print(dt, duckdb.__version__)
else:
    raise SystemExit("unknown mode " + mode)
"#;
