//! Worlds: one experiment run on several simulated data sets. An experiment file declares them as
//! `[[world]]` tables (a name plus `simulate` keys that override its `[simulate]` section, and optionally the
//! arms and sweep points it runs there); [`resolve`] turns each into an [`Experiment`] of its own: its
//! recordings in `<data.dir>/<name>`, its store `<ingest.store>/worlds/<name>` (its arms under it), its
//! comparison under `<report dir>/worlds/<name>`. The runner runs them one after another and reports the
//! findings across them.

use std::path::PathBuf;

use dlc_core::{Check, ConfigIssue, Issues};
use dlc_label::Horizon;
use serde::{Deserialize, Serialize};

use crate::experiment::{Experiment, Source};

/// Folder (under the base store and the report) of the worlds' stores and comparisons.
pub const WORLDS_DIR: &str = "worlds";

/// `[[world]]` as written.
#[derive(Debug, Clone, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WorldSpec {
    /// Name (folder of its recordings, store and report): letters, digits, `-`, `_`, `.`, `+`.
    pub name: String,
    /// What sets it apart, in words (default: its overrides).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// Keys overriding `[simulate]` (tables such as `wander` merge key by key).
    #[serde(default)]
    pub simulate: toml::Table,
    /// The `[[arm]]`s it runs (default: every one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arms: Option<Vec<String>>,
    /// The `[sweep]` points it runs (default: every one; empty: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizons: Option<Vec<Horizon>>,
}

/// One resolved world.
#[derive(Debug, Clone, Serialize)]
pub struct World {
    /// Name.
    pub name: String,
    /// What sets it apart.
    pub description: String,
    /// The experiment as run in it (its own data folder, store, report folder, simulator, arms).
    #[serde(skip)]
    pub exp: Experiment,
    /// Its recordings.
    pub data_dir: PathBuf,
    /// Its base store.
    pub store: PathBuf,
}

/// `key = value; …` of a table's leaves, tables flattened to dotted keys.
fn flat(prefix: &str, t: &toml::Table, out: &mut Vec<String>) {
    for (k, v) in t {
        let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match v {
            toml::Value::Table(sub) => flat(&key, sub, out),
            v => out.push(format!("{key} = {v}")),
        }
    }
}

fn describe(w: &WorldSpec) -> String {
    if !w.description.is_empty() {
        return w.description.clone();
    }
    let mut parts = Vec::new();
    flat("simulate", &w.simulate, &mut parts);
    if parts.is_empty() { "the simulator's defaults".to_string() } else { parts.join("; ") }
}

/// The worlds of `exp` (empty without `[[world]]`); every problem as a config issue keyed `world.<name>.…`.
pub fn resolve(exp: &Experiment) -> Result<Vec<World>, Vec<ConfigIssue>> {
    let mut issues = Issues::default();
    if exp.world.is_empty() {
        return Ok(Vec::new());
    }
    if exp.data.source != Source::Simulate {
        issues.push("world", "worlds are simulated data sets: they need data.source = \"simulate\"");
        return Err(issues.into_vec());
    }
    let Some(sim) = &exp.simulate else { return Ok(Vec::new()) };
    let arm_names: Vec<&str> = exp.arm.iter().map(|a| a.name.as_str()).collect();
    let horizons: Vec<Horizon> = exp.sweep.as_ref().map(|s| s.horizons.clone()).unwrap_or_default();
    let mut worlds = Vec::new();
    for (k, w) in exp.world.iter().enumerate() {
        if !crate::arms::valid_name(&w.name) {
            issues.push(
                &format!("world[{k}].name"),
                format!("\"{}\" is not a folder name (letters, digits, - _ . +; at most 64)", w.name),
            );
            continue;
        }
        let key = format!("world.{}", w.name);
        if exp.world[..k].iter().any(|o| o.name == w.name) {
            issues.push(&format!("{key}.name"), "two worlds have this name");
        }
        let simulate = match crate::arms::overlay(sim, &[&w.simulate]) {
            Ok(s) => s,
            Err(m) => {
                issues.push(&format!("{key}.simulate"), m);
                continue;
            }
        };
        let own = simulate.check();
        if !own.is_empty() {
            issues.nested(&format!("{key}.simulate"), own);
            continue;
        }
        let mut e = exp.clone();
        e.world.clear();
        e.name = format!("{}/{}", exp.name, w.name);
        e.simulate = Some(simulate);
        e.data.dir = exp.data.dir.join(&w.name);
        e.ingest.store = exp.ingest.store.join(WORLDS_DIR).join(&w.name);
        e.report.dir = Some(exp.report_dir().join(WORLDS_DIR).join(&w.name));
        if let Some(arms) = &w.arms {
            for a in arms.iter().filter(|a| !arm_names.contains(&a.as_str())) {
                issues.push(
                    &format!("{key}.arms"),
                    format!("no [[arm]] is named \"{a}\" (arms: {})", arm_names.join(", ")),
                );
            }
            e.arm.retain(|a| arms.contains(&a.name));
        }
        if let Some(hs) = &w.horizons {
            for h in hs.iter().filter(|h| !horizons.contains(h)) {
                issues.push(&format!("{key}.horizons"), format!("{} is not a point of [sweep]", h.label()));
            }
            match (&mut e.sweep, hs.is_empty()) {
                (Some(_), true) => e.sweep = None,
                (Some(sw), false) => sw.horizons.retain(|h| hs.contains(h)),
                (None, _) => {}
            }
        }
        if !e.has_arms() {
            issues.push(&key, "runs no arm and no sweep point");
        }
        worlds.push(World {
            name: w.name.clone(),
            description: describe(w),
            data_dir: e.data.dir.clone(),
            store: e.ingest.store.clone(),
            exp: e,
        });
    }
    let issues = issues.into_vec();
    if issues.is_empty() { Ok(worlds) } else { Err(issues) }
}
