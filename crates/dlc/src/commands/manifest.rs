//! The report's `manifest.json`: what produced it — the experiment config (as run, seeds applied, and the
//! file's hash),
//! the seed, the content hashes of every input recording, the store generations, the versions of dlc and
//! of the crates that compute (read from the Cargo.lock the binary was built with), the git commit, the
//! threads and the wall time of each stage.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;

use dlc_train::Experiment;

/// The workspace lock file, embedded at build time so the manifest names the versions actually compiled in.
const CARGO_LOCK: &str = include_str!("../../../../Cargo.lock");

/// Crates whose versions the manifest records.
const RECORDED_CRATES: [&str; 10] = [
    "arrow",
    "parquet",
    "datafusion",
    "burn",
    "burn-flex",
    "linfa",
    "linfa-logistic",
    "smartcore",
    "plotters",
    "indicatif",
];

/// `name → version` of the recorded crates in the embedded Cargo.lock.
pub fn crate_versions() -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    out.insert("dlc".to_string(), env!("CARGO_PKG_VERSION").to_string());
    let mut name: Option<&str> = None;
    for line in CARGO_LOCK.lines() {
        if let Some(n) = line.strip_prefix("name = ") {
            name = Some(n.trim_matches('"'));
        } else if let (Some(v), Some(n)) = (line.strip_prefix("version = "), name) {
            if RECORDED_CRATES.contains(&n) {
                out.insert(n.to_string(), v.trim_matches('"').to_string());
            }
            name = None;
        }
    }
    out
}

/// The git commit of the working directory (with `-dirty` when it has uncommitted changes), or `unknown`.
fn git_commit() -> String {
    let run = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match run(&["rev-parse", "HEAD"]) {
        Some(c) if !c.is_empty() => {
            let dirty =
                run(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
            if dirty { format!("{c}-dirty") } else { c }
        }
        _ => "unknown".to_string(),
    }
}

/// The manifest as pretty JSON bytes.
pub fn manifest(
    config_path: &Path,
    exp: &Experiment,
    store_dir: &Path,
    timings: &[(String, f64)],
) -> Result<Vec<u8>> {
    let config_bytes = std::fs::read(config_path)?;
    let store = dlc_store::Store::open_read(store_dir)?;
    let mut inputs = BTreeMap::new();
    let mut generations = BTreeMap::new();
    for table in store.table_names() {
        if let Some(t) = store.table(&table) {
            let g: BTreeMap<&String, u64> = t.partitions.iter().map(|(k, p)| (k, p.generation)).collect();
            generations.insert(table.clone(), serde_json::to_value(g)?);
            if table == dlc_highd::columns::tables::TRACKS {
                for (k, p) in &t.partitions {
                    inputs.insert(format!("recording {k}"), serde_json::to_value(&p.inputs)?);
                }
            }
        }
    }
    let m = serde_json::json!({
        "experiment": exp.name,
        "seed": exp.seed,
        "config_file": config_path.display().to_string(),
        "config_hash": dlc_core::hash_bytes(&config_bytes),
        "config": exp.effective(),
        "inputs": inputs,
        "store": store_dir.display().to_string(),
        "store_generations": generations,
        "versions": crate_versions(),
        "git_commit": git_commit(),
        "threads": rayon::current_num_threads(),
        "timings_s": timings.iter().map(|(k, v)| serde_json::json!({ "stage": k, "seconds": v })).collect::<Vec<_>>(),
    });
    let mut bytes = serde_json::to_vec_pretty(&m)?;
    bytes.push(b'\n');
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    #[test]
    fn versions_come_from_the_lock_file() {
        let v = super::crate_versions();
        assert_eq!(v.get("burn").map(String::as_str), Some("0.22.1"));
        assert!(v.get("datafusion").is_some_and(|d| d.starts_with("56.")), "{v:?}");
        assert!(v.contains_key("dlc") && v.contains_key("plotters"));
    }
}
