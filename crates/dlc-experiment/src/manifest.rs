//! The report's `manifest.json`: what produced it — the experiment config (as run, seeds applied, and the
//! file's hash), the seed, the content hashes of every input recording, the store generations, the versions
//! of dlc and of the crates that compute, the git commit of the build, the machine's architecture and SIMD
//! features, the threads and the wall time, throughput and peak memory of each stage; for an experiment with arms, the resolved arms.
//! What only the binary knows (its commit, the Cargo.lock it was built with) comes in as [`BuildInfo`].

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use crate::{Arm, Experiment, ExperimentError, Result, World};

/// Crates whose versions the manifest records.
pub const RECORDED_CRATES: [&str; 10] = [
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

/// The build that runs the experiment; by default an `unknown` commit, as `build.rs` names a build outside git.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BuildInfo {
    /// The git commit it was built from (`<sha>`, `<sha>-dirty` or `unknown`).
    pub git_commit: String,
    /// `name → version` of dlc and of the [`RECORDED_CRATES`].
    pub versions: BTreeMap<String, String>,
}

impl Default for BuildInfo {
    fn default() -> Self {
        BuildInfo { git_commit: "unknown".to_string(), versions: BTreeMap::new() }
    }
}

impl BuildInfo {
    /// The build of dlc `version` at `git_commit`, with the recorded crates' versions read from the text of
    /// the Cargo.lock it was built with.
    pub fn from_lock(version: &str, git_commit: &str, cargo_lock: &str) -> Self {
        let mut versions = BTreeMap::new();
        versions.insert("dlc".to_string(), version.to_string());
        let mut name: Option<&str> = None;
        for line in cargo_lock.lines() {
            if let Some(n) = line.strip_prefix("name = ") {
                name = Some(n.trim_matches('"'));
            } else if let (Some(v), Some(n)) = (line.strip_prefix("version = "), name) {
                if RECORDED_CRATES.contains(&n) {
                    versions.insert(n.to_string(), v.trim_matches('"').to_string());
                }
                name = None;
            }
        }
        BuildInfo { git_commit: git_commit.to_string(), versions }
    }

    /// The text of `dlc --version`: dlc's version and build commit, then the versions of the data and
    /// model stacks compiled in (the same numbers the manifest records).
    pub fn version_text(&self) -> String {
        let of = |name: &str| self.versions.get(name).map_or("unknown", String::as_str);
        format!(
            "{} (commit {})\narrow {}, datafusion {}, burn {}",
            of("dlc"),
            self.git_commit,
            of("arrow"),
            of("datafusion"),
            of("burn")
        )
    }
}

/// The x86-64 SIMD features that the matrix kernels (gemm, under burn-flex) choose between at run time, as
/// `/proc/cpuinfo` names them. Same code, config, seed and threads give the same stores and metrics bit for
/// bit on one machine; between machines another kernel may sum in another order, and this list lets a
/// reader tell such machines apart.
#[cfg(target_arch = "x86_64")]
pub fn simd_features() -> Vec<&'static str> {
    let detected = [
        ("sse4_1", std::arch::is_x86_feature_detected!("sse4.1")),
        ("avx", std::arch::is_x86_feature_detected!("avx")),
        ("fma", std::arch::is_x86_feature_detected!("fma")),
        ("avx2", std::arch::is_x86_feature_detected!("avx2")),
        ("avx512f", std::arch::is_x86_feature_detected!("avx512f")),
    ];
    detected.into_iter().filter_map(|(name, on)| on.then_some(name)).collect()
}

/// The SIMD features the kernels choose between (none recorded on this architecture).
#[cfg(not(target_arch = "x86_64"))]
pub fn simd_features() -> Vec<&'static str> {
    Vec::new()
}

/// The machine a run ran on.
#[derive(Debug, Clone, Serialize)]
pub struct Machine {
    /// `std::env::consts::ARCH`.
    pub arch: &'static str,
    /// [`simd_features`].
    pub simd: Vec<&'static str>,
    /// How the network's matrix products sum here: runs whose `products` agree (and whose training
    /// batches are at most its `max_fixed_batch`) train to the same bits.
    pub products: dlc_dsa::ProductOrder,
}

/// The wall time of one stage, with its throughput and peak memory ([`crate::StageMeter`]).
#[derive(Debug, Clone, Serialize)]
pub struct StageTiming {
    /// Stage name (`label [paper]`, `report (metrics)`, `total`, ...).
    pub stage: String,
    /// Wall seconds.
    pub seconds: f64,
    /// The rows or cases it processed (null when it has no such count or left its inputs as they were).
    pub work: Option<crate::Work>,
    /// Those per wall second.
    pub per_second: Option<f64>,
    /// Its peak resident memory in bytes (Linux's `VmHWM`, reset at the stage's start; null where the
    /// kernel gives or allows neither; for `total` the highest stage's).
    pub peak_rss_bytes: Option<u64>,
}

/// `manifest.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Manifest {
    /// The resolved arms (experiments with arms, in the comparison's manifest only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub arms: Option<Vec<Arm>>,
    /// For an experiment run in worlds: the resolved worlds (their data folders and stores).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub worlds: Option<Vec<World>>,
    /// The experiment as run (seeds applied).
    pub config: Experiment,
    /// The experiment file as given.
    pub config_file: String,
    /// Content hash of the experiment file.
    pub config_hash: String,
    /// The experiment's name.
    pub experiment: String,
    /// The git commit of the build.
    pub git_commit: String,
    /// `recording NN → input → content hash` of every ingested recording.
    pub inputs: BTreeMap<String, BTreeMap<String, String>>,
    /// The machine.
    pub machine: Machine,
    /// The experiment seed.
    pub seed: u64,
    /// The store the report reads.
    pub store: String,
    /// `table → partition → generation` of that store.
    pub store_generations: BTreeMap<String, BTreeMap<String, u64>>,
    /// Worker threads.
    pub threads: usize,
    /// Wall time per stage.
    pub timings_s: Vec<StageTiming>,
    /// dlc's and the recorded crates' versions.
    pub versions: BTreeMap<String, String>,
}

impl Manifest {
    /// The top manifest of a run in worlds: `base` (the file's config and build) with every world's input
    /// hashes and store generations, keyed `<world>: …`, and the resolved worlds.
    pub fn of_worlds(
        mut base: Manifest,
        worlds: &[(&str, Manifest)],
        resolved: &[World],
        store: &Path,
    ) -> Manifest {
        base.store = store.display().to_string();
        base.inputs.clear();
        base.store_generations.clear();
        for (name, m) in worlds {
            for (k, v) in &m.inputs {
                base.inputs.insert(format!("{name}: {k}"), v.clone());
            }
            for (k, v) in &m.store_generations {
                base.store_generations.insert(format!("{name}: {k}"), v.clone());
            }
        }
        base.worlds = Some(resolved.to_vec());
        base
    }

    /// The manifest of the report over `store_dir`, for `exp` run from `config_path` by `build`.
    pub fn new(
        config_path: &Path,
        exp: &Experiment,
        store_dir: &Path,
        build: &BuildInfo,
        timings: &[StageTiming],
    ) -> Result<Manifest> {
        let config_bytes = std::fs::read(config_path).map_err(|e| ExperimentError::read(config_path, e))?;
        let store = dlc_store::Store::open_read(store_dir)?;
        let mut inputs = BTreeMap::new();
        let mut store_generations = BTreeMap::new();
        for table in store.table_names() {
            if let Some(t) = store.table(&table) {
                let g = t.partitions.iter().map(|(k, p)| (k.clone(), p.generation)).collect();
                store_generations.insert(table.clone(), g);
                if table == dlc_core::tables::TRACKS {
                    for (k, p) in &t.partitions {
                        inputs.insert(format!("recording {k}"), p.inputs.clone());
                    }
                }
            }
        }
        Ok(Manifest {
            arms: None,
            worlds: None,
            config: exp.effective(),
            config_file: config_path.display().to_string(),
            config_hash: dlc_core::hash_bytes(&config_bytes),
            experiment: exp.name.clone(),
            git_commit: build.git_commit.clone(),
            inputs,
            machine: Machine {
                arch: std::env::consts::ARCH,
                simd: simd_features(),
                products: dlc_dsa::product_order(),
            },
            seed: exp.seed,
            store: store_dir.display().to_string(),
            store_generations,
            threads: rayon::current_num_threads(),
            timings_s: timings.to_vec(),
            versions: build.versions.clone(),
        })
    }

    /// Pretty JSON with a final newline. Written through a JSON value so every object's keys are sorted,
    /// as in the manifests reports already hold.
    pub fn to_json(&self) -> Result<Vec<u8>> {
        let mut bytes = serde_json::to_vec_pretty(&serde_json::to_value(self)?)?;
        bytes.push(b'\n');
        Ok(bytes)
    }
}
