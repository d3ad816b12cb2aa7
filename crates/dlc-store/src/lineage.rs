//! Stage lineage: what every stage's output was computed from, recorded in one shape so that "why did (or
//! didn't) this stage rerun?" has one answer. A stage declares its [`StageInputs`]: its name, a per-stage
//! version constant (bumped when the stage's output changes for the same inputs), the fingerprint of its
//! config ([`dlc_core::fingerprint`]) and the generations of the store partitions it reads. Whole-store
//! stages (training) record them in `<store>/stages.json` ([`record_stage`], [`freshness`]); per-recording
//! stages (labelling, features) keep them in each partition's manifest inputs ([`StageInputs::to_partition_inputs`],
//! [`partition_freshness`]). The build's git commit is recorded beside the key, never in it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::manifest::{Partition, Store};
use crate::{Result, StoreError};

/// File of the whole-store stage records.
pub const STAGES_FILE: &str = "stages.json";

/// Generations of table partitions: `table → partition key → generation`.
pub type Generations = BTreeMap<String, BTreeMap<String, u64>>;

/// The generations of every partition of `tables` in `store` (a missing table maps to an empty set).
pub fn generations(store: &Store, tables: &[&str]) -> Generations {
    tables
        .iter()
        .map(|t| {
            let parts = store
                .table(t)
                .map(|m| m.partitions.iter().map(|(k, p)| (k.clone(), p.generation)).collect())
                .unwrap_or_default();
            (t.to_string(), parts)
        })
        .collect()
}

/// What a stage's output depends on. Equal inputs ⇒ the stored output is current.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageInputs {
    /// Stage name (`label`, `features`, `train`, ...).
    pub stage: String,
    /// The stage's version constant.
    pub version: u32,
    /// Fingerprint of the stage's config as run.
    pub config: String,
    /// Generations of the partitions it reads.
    pub inputs: Generations,
}

impl StageInputs {
    /// Inputs of `stage` at `version` with `config` reading `inputs`.
    pub fn new<C: Serialize + ?Sized>(stage: &str, version: u32, config: &C, inputs: Generations) -> Self {
        StageInputs { stage: stage.into(), version, config: dlc_core::fingerprint(config), inputs }
    }

    /// The stage key: the fingerprint of all of the above.
    pub fn key(&self) -> String {
        dlc_core::fingerprint(self)
    }

    /// The form kept in a partition's manifest inputs (`version`, `config`, one `<table>/<key>` entry per
    /// input partition with its generation).
    pub fn to_partition_inputs(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        m.insert("stage".into(), self.stage.clone());
        m.insert("version".into(), self.version.to_string());
        m.insert("config".into(), self.config.clone());
        for (table, parts) in &self.inputs {
            for (key, generation) in parts {
                m.insert(format!("{table}/{key}"), format!("g{generation}"));
            }
        }
        m
    }

    /// Why a stored output recorded with `recorded` is not current for these inputs, one phrase per
    /// difference (empty when it is current).
    pub fn differences(&self, recorded: &StageInputs) -> Vec<String> {
        let mut why = Vec::new();
        if recorded.stage != self.stage {
            why.push(format!("recorded for stage `{}`", recorded.stage));
        }
        if recorded.version != self.version {
            why.push(format!("{} stage version {} → {}", self.stage, recorded.version, self.version));
        }
        if recorded.config != self.config {
            why.push("config changed".into());
        }
        why.extend(generation_differences(&recorded.inputs, &self.inputs));
        why
    }
}

/// Phrases naming each input partition whose generation differs between `old` and `new`.
pub fn generation_differences(old: &Generations, new: &Generations) -> Vec<String> {
    let mut why = Vec::new();
    let empty = BTreeMap::new();
    let tables: std::collections::BTreeSet<&String> = old.keys().chain(new.keys()).collect();
    for t in tables {
        let (o, n) = (old.get(t).unwrap_or(&empty), new.get(t).unwrap_or(&empty));
        let keys: std::collections::BTreeSet<&String> = o.keys().chain(n.keys()).collect();
        for k in keys {
            match (o.get(k), n.get(k)) {
                (Some(a), Some(b)) if a != b => why.push(format!("{t}/{k} generation {a} → {b}")),
                (None, Some(_)) => why.push(format!("{t}/{k} is new")),
                (Some(_), None) => why.push(format!("{t}/{k} is gone")),
                _ => {}
            }
        }
    }
    why
}

/// Whether a stage's stored output is current.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Freshness {
    /// Recorded with exactly these inputs: the stage can be skipped.
    Current,
    /// No record: the stage never finished (or was invalidated).
    NotRecorded,
    /// Recorded with other inputs: why.
    Changed(Vec<String>),
}

impl Freshness {
    /// True for [`Freshness::Current`].
    pub fn is_current(&self) -> bool {
        matches!(self, Freshness::Current)
    }

    /// One line: `current`, or why the stage runs.
    pub fn explain(&self) -> String {
        match self {
            Freshness::Current => "unchanged inputs, config and stage version".into(),
            Freshness::NotRecorded => "no finished run recorded".into(),
            Freshness::Changed(why) => why.join("; "),
        }
    }
}

/// A finished whole-store stage, as `stages.json` keeps it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageRecord {
    /// [`StageInputs::key`].
    pub key: String,
    /// The inputs it was computed from.
    pub inputs: StageInputs,
    /// The git commit of the build that ran it (not part of the key).
    pub build: String,
}

fn stages_path(store_dir: &Path) -> PathBuf {
    store_dir.join(STAGES_FILE)
}

fn read_stages(store_dir: &Path) -> BTreeMap<String, StageRecord> {
    // An unreadable or old-format file counts as "nothing recorded": the stages rerun.
    std::fs::read(stages_path(store_dir))
        .ok()
        .and_then(|b| serde_json::from_slice::<BTreeMap<String, serde_json::Value>>(&b).ok())
        .map(|m| m.into_iter().filter_map(|(k, v)| Some((k, serde_json::from_value(v).ok()?))).collect())
        .unwrap_or_default()
}

fn write_stages(store_dir: &Path, stages: &BTreeMap<String, StageRecord>) -> Result<()> {
    let mut bytes = serde_json::to_vec_pretty(stages)
        .map_err(|e| StoreError::Manifest { path: stages_path(store_dir), message: e.to_string() })?;
    bytes.push(b'\n');
    crate::write_atomic(&stages_path(store_dir), &bytes)
}

/// The record of `stage`, if it finished.
pub fn stage_record(store_dir: &Path, stage: &str) -> Option<StageRecord> {
    read_stages(store_dir).remove(stage)
}

/// Whether `stage`'s recorded output is current for `now`.
pub fn freshness(store_dir: &Path, now: &StageInputs) -> Freshness {
    match stage_record(store_dir, &now.stage) {
        None => Freshness::NotRecorded,
        Some(r) if r.key == now.key() => Freshness::Current,
        Some(r) => {
            let why = now.differences(&r.inputs);
            Freshness::Changed(if why.is_empty() { vec!["key changed".into()] } else { why })
        }
    }
}

/// Records that `inputs.stage` finished with these inputs, built from `build`.
pub fn record_stage(store_dir: &Path, inputs: &StageInputs, build: &str) -> Result<()> {
    let mut stages = read_stages(store_dir);
    stages.insert(
        inputs.stage.clone(),
        StageRecord { key: inputs.key(), inputs: inputs.clone(), build: build.to_string() },
    );
    write_stages(store_dir, &stages)
}

/// Forgets `stage`'s record (done when the stage starts, so a killed run never looks finished).
pub fn clear_stage(store_dir: &Path, stage: &str) -> Result<()> {
    let mut stages = read_stages(store_dir);
    if stages.remove(stage).is_some() || !stages_path(store_dir).exists() {
        write_stages(store_dir, &stages)?;
    }
    Ok(())
}

/// Whether a stored partition is current for `now` (per-recording stages): why not, when it is not.
pub fn partition_freshness(stored: Option<&Partition>, now: &StageInputs) -> Freshness {
    let Some(p) = stored else { return Freshness::NotRecorded };
    let want = now.to_partition_inputs();
    if p.inputs == want {
        return Freshness::Current;
    }
    Freshness::Changed(input_differences(&p.inputs, &want, &now.stage))
}

/// Phrases naming each entry in which a partition's recorded inputs differ from `now` (the inputs map every
/// stage keeps in the manifest: lineage entries, or ingest's source content hashes).
pub fn input_differences(
    recorded: &BTreeMap<String, String>,
    now: &BTreeMap<String, String>,
    stage: &str,
) -> Vec<String> {
    let mut why = Vec::new();
    let keys: std::collections::BTreeSet<&String> = recorded.keys().chain(now.keys()).collect();
    for k in keys {
        match (recorded.get(k), now.get(k)) {
            (Some(a), Some(b)) if a != b => why.push(match k.as_str() {
                "config" => "config changed".to_string(),
                "version" => format!("{stage} stage version {a} → {b}"),
                _ => format!("{k} {a} → {b}"),
            }),
            (None, Some(b)) if k == "version" => {
                why.push(format!("computed before stage versions ({b} now)"))
            }
            (None, Some(_)) => why.push(format!("{k} is new")),
            (Some(_), None) => why.push(format!("{k} is gone")),
            _ => {}
        }
    }
    why
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn gens(pairs: &[(&str, &str, u64)]) -> Generations {
        let mut g = Generations::new();
        for (t, k, n) in pairs {
            g.entry(t.to_string()).or_default().insert(k.to_string(), *n);
        }
        g
    }

    #[test]
    fn a_stage_is_current_only_for_the_same_config_version_and_generations() {
        let dir = tempfile::tempdir().unwrap();
        let now = StageInputs::new("train", 3, &("epochs", 4), gens(&[("features", "01", 2)]));
        assert_eq!(freshness(dir.path(), &now), Freshness::NotRecorded);
        record_stage(dir.path(), &now, "abc123").unwrap();
        assert_eq!(freshness(dir.path(), &now), Freshness::Current);
        assert_eq!(stage_record(dir.path(), "train").unwrap().build, "abc123");

        let other_config = StageInputs::new("train", 3, &("epochs", 5), now.inputs.clone());
        assert_eq!(freshness(dir.path(), &other_config), Freshness::Changed(vec!["config changed".into()]));
        let bumped = StageInputs { version: 4, ..now.clone() };
        assert_eq!(freshness(dir.path(), &bumped).explain(), "train stage version 3 → 4");
        let regen =
            StageInputs { inputs: gens(&[("features", "01", 3), ("features", "02", 1)]), ..now.clone() };
        assert_eq!(
            freshness(dir.path(), &regen).explain(),
            "features/01 generation 2 → 3; features/02 is new"
        );
        clear_stage(dir.path(), "train").unwrap();
        assert_eq!(freshness(dir.path(), &now), Freshness::NotRecorded);
    }

    #[test]
    fn partition_freshness_names_what_changed() {
        let now = StageInputs::new("label", 1, &1u8, gens(&[("tracks", "01", 4)]));
        let mut p = Partition {
            generation: 1,
            files: vec![],
            rows: 0,
            inputs: now.to_partition_inputs(),
            info: serde_json::Value::Null,
        };
        assert!(partition_freshness(Some(&p), &now).is_current());
        p.inputs.insert("tracks/01".into(), "g3".into());
        assert_eq!(partition_freshness(Some(&p), &now).explain(), "tracks/01 g3 → g4");
        assert_eq!(partition_freshness(None, &now), Freshness::NotRecorded);
    }
}
