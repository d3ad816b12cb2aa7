//! Arms: several variants of one experiment over the same data. An experiment file declares them as
//! `[[arm]]` tables (a name plus `labelling`, `features` and `train` keys that override the file's own
//! sections) and as a `[sweep]` of prediction horizons (one arm per anchor + offset). [`resolve`] turns them
//! into [`Arm`]s: each its own store under `<ingest.store>/arms/<name>` that links the base store's ingested
//! tables, its own effective sections, and optional seed replicas of its DSA models (stores that link the
//! arm's labels and features and train only the networks again with another seed).

use std::path::PathBuf;

use dlc_core::tables;
use dlc_core::{Check, ConfigIssue, Issues};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use dlc_label::Horizon;

use crate::experiment::Experiment;
use dlc_train::TrainConfig;

/// Folder (under the base store) of the arms' stores.
pub const ARMS_DIR: &str = "arms";

/// The tables an arm links from the base store (the ingested data).
pub const INGESTED: [&str; 3] = [tables::RECORDINGS, tables::TRACKS_META, tables::TRACKS];

/// The tables a seed replica links from its arm (everything but what training writes).
pub const REPLICA_LINKED: [&str; 5] =
    [tables::RECORDINGS, tables::TRACKS_META, tables::TRACKS, tables::EVENTS, tables::CASES];

/// `[[arm]]` as written: overrides of the experiment's own sections.
#[derive(Debug, Clone, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ArmSpec {
    /// Name (folder of its store and of its report section): letters, digits, `-`, `_`, `.`, `+`.
    pub name: String,
    /// Seeds of the DSA networks (initial weights, shuffles); the split keeps the experiment seed. The
    /// first trains every model in the arm's store; each further seed retrains only the DSA models in a
    /// replica store. Empty: the experiment seed once.
    #[serde(default)]
    pub seeds: Vec<u64>,
    /// Keys overriding `[labelling]`.
    #[serde(default)]
    pub labelling: toml::Table,
    /// Keys overriding `[features]`.
    #[serde(default)]
    pub features: toml::Table,
    /// Keys overriding `[train]` (tables such as `dsa` merge key by key).
    #[serde(default)]
    pub train: toml::Table,
}

/// The arm name of a sweep point: `h.start-1s`, `h.start+0.52s`, `h.cross-2s`.
pub fn horizon_arm_name(h: &Horizon) -> String {
    let sign = if h.offset_s < 0.0 { "-" } else { "+" };
    format!("h.{}{sign}{}s", h.anchor.name(), h.offset_s.abs())
}

/// `[sweep]`: the prediction-horizon sweep, one arm per point over the experiment's own sections.
#[derive(Debug, Clone, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// The horizons, in the order the figure draws them.
    pub horizons: Vec<Horizon>,
    /// Keys overriding `[labelling]` in every sweep arm (the horizon keys are set per point).
    #[serde(default)]
    pub labelling: toml::Table,
    /// Keys overriding `[features]` in every sweep arm.
    #[serde(default)]
    pub features: toml::Table,
    /// Keys overriding `[train]` in every sweep arm (e.g. fewer models).
    #[serde(default)]
    pub train: toml::Table,
}

/// What an arm is in the comparison.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ArmKind {
    /// An `[[arm]]` table.
    Arm,
    /// A point of the `[sweep]`.
    Horizon(Horizon),
}

/// A further seed of an arm's DSA models, trained in its own store over the arm's labels and features.
#[derive(Debug, Clone, Serialize)]
pub struct Replica {
    /// The networks' seed.
    pub seed: u64,
    /// Its store (`<arm store>.seed-<seed>`... under the arms folder).
    pub store: PathBuf,
    /// Its `[train]`: the arm's, with only the DSA models and this seed.
    pub train: TrainConfig,
}

/// One resolved arm.
#[derive(Debug, Clone, Serialize)]
pub struct Arm {
    /// Name.
    pub name: String,
    /// `[[arm]]` or a sweep point.
    pub kind: ArmKind,
    /// Its store (links the base store's ingested tables).
    pub store: PathBuf,
    /// Effective `[labelling]`.
    pub labelling: dlc_label::LabelConfig,
    /// Effective `[features]`.
    pub features: dlc_features::FeaturesConfig,
    /// Effective `[train]`, seeded.
    pub train: TrainConfig,
    /// Further seeds of the DSA models.
    pub replicas: Vec<Replica>,
}

impl Arm {
    /// The protocol line of the arm's report.
    pub fn protocol_label(&self) -> String {
        crate::experiment::protocol_label(&self.labelling, &self.features)
    }
}

/// Whether a model name is one of the DSA networks (the models seed replicas retrain).
pub fn is_dsa(model: &str) -> bool {
    model.starts_with("dsa_dlc")
}

pub(crate) fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && !name.starts_with('.')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || "-_.+".contains(c))
}

/// Merges `over` into `base` key by key (tables recursively; any other value replaces).
fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// `section` with `overrides` applied (one or more layers), read back as its type; the message of a
/// failure names the bad key as serde reports it.
pub(crate) fn overlay<T: Serialize + DeserializeOwned>(
    section: &T,
    overrides: &[&toml::Table],
) -> Result<T, String> {
    let mut table =
        toml::Table::try_from(section).map_err(|e| format!("cannot serialise the section: {e}"))?;
    for o in overrides {
        merge(&mut table, o);
    }
    toml::Value::Table(table).try_into::<T>().map_err(|e| e.message().trim().to_string())
}

/// The arms of `exp`: its `[[arm]]` tables, then its `[sweep]` points; every problem as a config issue
/// keyed `arm.<name>.…` / `sweep.…` (nothing resolved when there is any).
pub fn resolve(exp: &Experiment) -> Result<Vec<Arm>, Vec<ConfigIssue>> {
    let mut issues = Issues::default();
    let mut arms: Vec<Arm> = Vec::new();
    let arms_root = exp.ingest.store.join(ARMS_DIR);
    let mut specs: Vec<(String, ArmKind, Vec<toml::Table>, Vec<u64>)> = Vec::new();
    for (k, a) in exp.arm.iter().enumerate() {
        let key = if valid_name(&a.name) { format!("arm.{}", a.name) } else { format!("arm[{k}]") };
        if !valid_name(&a.name) {
            issues.push(
                &format!("{key}.name"),
                format!("\"{}\" is not a folder name (letters, digits, - _ . +; at most 64)", a.name),
            );
            continue;
        }
        let layers = vec![a.labelling.clone(), a.features.clone(), a.train.clone()];
        specs.push((a.name.clone(), ArmKind::Arm, layers, a.seeds.clone()));
    }
    if let Some(sw) = &exp.sweep {
        if sw.horizons.is_empty() {
            issues.push("sweep.horizons", "a sweep needs at least one horizon");
        }
        for h in &sw.horizons {
            if !(h.offset_s.is_finite() && h.offset_s.abs() <= 10.0) {
                issues.push("sweep.horizons", format!("offset_s {} is not in [-10, 10] s", h.offset_s));
                continue;
            }
            let mut lab = sw.labelling.clone();
            lab.insert("horizon_anchor".into(), toml::Value::String(h.anchor.name().into()));
            lab.insert("horizon_offset_s".into(), toml::Value::Float(h.offset_s));
            specs.push((
                horizon_arm_name(h),
                ArmKind::Horizon(*h),
                vec![lab, sw.features.clone(), sw.train.clone()],
                vec![],
            ));
        }
    }
    for (k, (name, ..)) in specs.iter().enumerate() {
        if specs[..k].iter().any(|(n, ..)| n == name) {
            issues.push(&format!("arm.{name}.name"), "two arms have this name");
        }
    }
    for (name, kind, layers, seeds) in specs {
        let key = match kind {
            ArmKind::Arm => format!("arm.{name}"),
            ArmKind::Horizon(_) => format!("sweep.{name}"),
        };
        let labelling = overlay(&exp.labelling, &[&layers[0]]);
        let features = overlay(&exp.features, &[&layers[1]]);
        let train = overlay(&exp.train, &[&layers[2]]);
        let (labelling, features, train) = match (labelling, features, train) {
            (Ok(l), Ok(f), Ok(t)) => (l, f, t),
            (l, f, t) => {
                for (section, r) in [("labelling", l.err()), ("features", f.err()), ("train", t.err())] {
                    if let Some(m) = r {
                        issues.push(&format!("{key}.{section}"), m);
                    }
                }
                continue;
            }
        };
        let mut own = Issues::default();
        own.nested("labelling", labelling.check());
        own.nested("features", features.check());
        own.nested("train", train.check());
        let own = own.into_vec();
        if !own.is_empty() {
            issues.nested(&key, own);
            continue;
        }
        let train = train.seeded(exp.seed);
        let mut seeds = seeds.into_iter();
        let first = seeds.next();
        let mut main_train = train.clone();
        if let Some(s) = first {
            main_train.dsa.seed = s;
        }
        let store = arms_root.join(&name);
        let dsa_models: Vec<String> = train.models.iter().filter(|m| is_dsa(m)).cloned().collect();
        let replicas: Vec<Replica> = seeds
            .map(|seed| {
                let mut t = train.clone();
                t.dsa.seed = seed;
                t.models = dsa_models.clone();
                t.model_dir = None;
                Replica { seed, store: arms_root.join(format!("{name}.seed-{seed}")), train: t }
            })
            .collect();
        if !replicas.is_empty() && dsa_models.is_empty() {
            issues.push(
                &format!("{key}.seeds"),
                "further seeds retrain the DSA models, but train.models has none",
            );
        }
        if main_train.model_dir.is_some() {
            issues.push(&format!("{key}.train.model_dir"), "arms keep their models in their own store");
        }
        arms.push(Arm { name, kind, store, labelling, features, train: main_train, replicas });
    }
    let issues = issues.into_vec();
    if issues.is_empty() { Ok(arms) } else { Err(issues) }
}
