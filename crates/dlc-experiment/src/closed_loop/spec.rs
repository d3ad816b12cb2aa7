//! `[closed_loop]` of an experiment file: which policies drive fresh simulated traffic, for which shares of
//! controlled vehicles, on how many recordings and traffic seeds. Checked with the rest of the file before
//! anything runs: a share outside (0, 1], a traffic seed that simulated the training data, a policy naming
//! an arm or model the experiment does not train, one reading the drivers' true styles, or a model folder
//! that does not exist or was trained on features this build computes differently is a config error keyed
//! `closed_loop.…`.

use std::path::PathBuf;

use dlc_core::{ConfigIssue, Issues};
use serde::{Deserialize, Serialize};

use crate::experiment::{Experiment, Source};

/// A built-in rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rule {
    /// MOBIL with each driver's own style (the simulator's default): the reference, run once per seed.
    Mobil,
    /// The controlled vehicles never change lane by choice.
    Keep,
}

/// `[[closed_loop.policy]]`: one rule or one model.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PolicySpec {
    /// Name in the report.
    pub name: String,
    /// A built-in rule (instead of a model).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rule: Option<Rule>,
    /// A registry model the experiment trains (e.g. `dsa_dlc`), with `arm`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// The `[[arm]]` whose store holds `model`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arm: Option<String>,
    /// A model folder trained elsewhere (instead of `model`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dir: Option<PathBuf>,
}

/// `[closed_loop]` as written.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ClosedLoopSpec {
    /// The world whose simulator (all but the seed) makes the fresh traffic and whose arms' models drive;
    /// required in an experiment with `[[world]]`s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world: Option<String>,
    /// Recordings per run (ids 1..=n, the simulator's layouts in turn).
    #[serde(default = "default_recordings")]
    pub recordings: usize,
    /// Seconds per recording.
    #[serde(default = "default_duration")]
    pub duration_s: f64,
    /// Traffic seeds, one run per seed, policy and share (none may be the experiment's seed, which
    /// simulated the training data).
    pub seeds: Vec<u64>,
    /// Shares of controlled vehicles, each in (0, 1].
    pub shares: Vec<f64>,
    /// The policies (a `mobil` rule is the reference).
    pub policy: Vec<PolicySpec>,
}

impl ClosedLoopSpec {
    /// The shares of controlled vehicles a policy runs at: the reference once with nobody controlled
    /// (`None`), every other policy at each configured share.
    pub fn shares_of(&self, reference: bool) -> Vec<Option<f64>> {
        if reference { vec![None] } else { self.shares.iter().map(|&s| Some(s)).collect() }
    }

    /// The number of simulation runs: on every traffic seed, each policy at each of its shares.
    pub fn runs(&self) -> usize {
        let per_seed: usize =
            self.policy.iter().map(|p| self.shares_of(p.rule == Some(Rule::Mobil)).len()).sum();
        per_seed * self.seeds.len()
    }
}

fn default_recordings() -> usize {
    4
}

fn default_duration() -> f64 {
    600.0
}

/// What a resolved policy is.
#[derive(Debug, Clone, PartialEq)]
pub enum PolicyKind {
    /// A built-in rule.
    Rule(Rule),
    /// The model saved in this folder.
    Model {
        /// The model folder.
        dir: PathBuf,
        /// In words: `dsa_dlc (arm paper)`.
        describe: String,
    },
}

/// A resolved policy.
#[derive(Debug, Clone, PartialEq)]
pub struct Policy {
    /// Name.
    pub name: String,
    /// Rule or model.
    pub kind: PolicyKind,
}

impl Policy {
    /// What decides, in words.
    pub fn decides(&self) -> String {
        match &self.kind {
            PolicyKind::Rule(Rule::Mobil) => "MOBIL (every vehicle)".into(),
            PolicyKind::Rule(Rule::Keep) => "always keep".into(),
            PolicyKind::Model { describe, .. } => describe.clone(),
        }
    }
}

/// The policies of `spec` in `exp` (the world's experiment when it has worlds), every problem keyed
/// `closed_loop.…`; `check_folders` also loads each outside model folder (done before anything runs;
/// the folders of models the experiment trains exist only after training).
pub fn resolve(exp: &Experiment, spec: &ClosedLoopSpec) -> Result<Vec<Policy>, Vec<ConfigIssue>> {
    let mut i = Issues::default();
    if exp.data.source != Source::Simulate || exp.simulate.is_none() {
        i.push("closed_loop", "the closed loop simulates fresh traffic: it needs data.source = \"simulate\"");
    }
    i.require(spec.recordings >= 1, "closed_loop.recordings", "at least one recording per run");
    i.require(
        spec.duration_s.is_finite() && spec.duration_s >= 10.0,
        "closed_loop.duration_s",
        format!("{} is not a duration of at least 10 s", spec.duration_s),
    );
    i.require(!spec.seeds.is_empty(), "closed_loop.seeds", "at least one traffic seed");
    for (k, s) in spec.seeds.iter().enumerate() {
        if *s == exp.seed {
            i.push(
                &format!("closed_loop.seeds[{k}]"),
                format!("{s} is the experiment's seed, which simulated the training data: use fresh traffic"),
            );
        }
        if spec.seeds[..k].contains(s) {
            i.push(&format!("closed_loop.seeds[{k}]"), format!("{s} is listed twice"));
        }
    }
    i.require(!spec.shares.is_empty(), "closed_loop.shares", "at least one share of controlled vehicles");
    for (k, s) in spec.shares.iter().enumerate() {
        i.require(
            s.is_finite() && *s > 0.0 && *s <= 1.0,
            &format!("closed_loop.shares[{k}]"),
            format!("{s} is not a share in (0, 1]"),
        );
        if spec.shares[..k].contains(s) {
            i.push(&format!("closed_loop.shares[{k}]"), format!("{s} is listed twice"));
        }
    }
    if spec.policy.iter().filter(|p| p.rule == Some(Rule::Mobil)).count() > 1 {
        i.push("closed_loop.policy", "at most one rule = \"mobil\" policy: it is the reference");
    }
    i.require(!spec.policy.is_empty(), "closed_loop.policy", "at least one [[closed_loop.policy]]");
    let arms = exp.arms().unwrap_or_default();
    let mut out = Vec::new();
    for (k, p) in spec.policy.iter().enumerate() {
        let key = format!("closed_loop.policy[{k}]");
        if p.name.trim().is_empty() || p.name.len() > 64 {
            i.push(&format!("{key}.name"), "a policy needs a name of 1 to 64 characters");
        }
        if spec.policy[..k].iter().any(|q| q.name == p.name) {
            i.push(&format!("{key}.name"), "two policies have this name");
        }
        let kind = match (&p.rule, &p.model, &p.dir) {
            (Some(r), None, None) if p.arm.is_none() => Some(PolicyKind::Rule(*r)),
            (None, Some(model), None) => model_in_arm(&arms, p, model, &key, &mut i),
            (None, None, Some(dir)) if p.arm.is_none() => match super::ModelPolicy::load(dir, 1.0, 0) {
                Ok(_) => Some(PolicyKind::Model { dir: dir.clone(), describe: format!("{}", dir.display()) }),
                Err(e) => {
                    i.push(&format!("{key}.dir"), e);
                    None
                }
            },
            _ => {
                i.push(&key, "give exactly one of rule, model (with arm) or dir");
                None
            }
        };
        if let Some(kind) = kind {
            out.push(Policy { name: p.name.clone(), kind });
        }
    }
    let issues = i.into_vec();
    if issues.is_empty() { Ok(out) } else { Err(issues) }
}

/// A `model` + `arm` policy: the arm exists, trains the model, and does not feed true styles.
fn model_in_arm(
    arms: &[crate::Arm],
    p: &PolicySpec,
    model: &str,
    key: &str,
    i: &mut Issues,
) -> Option<PolicyKind> {
    if dlc_train::entry(model).is_none() {
        i.push(
            &format!("{key}.model"),
            format!(
                "unknown model \"{model}\" (known: {})",
                dlc_train::model_names().collect::<Vec<_>>().join(", ")
            ),
        );
        return None;
    }
    // [closed_loop] needs arms (checked by the experiment), so a model policy names its arm.
    let Some(a) = &p.arm else {
        i.push(&format!("{key}.arm"), "name the [[arm]] whose model drives");
        return None;
    };
    let Some(arm) = arms.iter().find(|x| &x.name == a) else {
        let names: Vec<&str> = arms.iter().map(|x| x.name.as_str()).collect();
        i.push(&format!("{key}.arm"), format!("no arm is named \"{a}\" (arms: {})", names.join(", ")));
        return None;
    };
    let (train, features, arm_label) = (&arm.train, &arm.features, format!("arm {a}"));
    if !train.models.is_empty() && !train.models.iter().any(|m| m == model) {
        i.push(
            &format!("{key}.model"),
            format!("{arm_label} does not train \"{model}\" (its models: {})", train.models.join(", ")),
        );
        return None;
    }
    if features.true_styles {
        i.push(
            &format!("{key}.arm"),
            format!("{arm_label} feeds the drivers' true styles, which the closed loop does not have"),
        );
        return None;
    }
    Some(PolicyKind::Model {
        dir: train.model_root(&arm.store).join(model),
        describe: format!("{model} ({arm_label}, {} protocol)", features.protocol),
    })
}
