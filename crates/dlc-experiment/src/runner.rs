//! Running an experiment: simulate (or a highD folder) → ingest → per arm: label → features → train (and
//! the DSA seed replicas) → report. An experiment without arms runs as its one implicit arm in the base
//! store, through the same steps; only the last write differs (one report, or the arms' reports and their
//! comparison). Each stage skips work whose lineage is unchanged (the simulation stamp, ingest content
//! hashes, the labelling/features partition lineage, the train stage record in `stages.json`), so a changed
//! `[train]` retrains without relabelling and a killed run resumes at the unfinished stage.

use std::path::{Path, PathBuf};
use std::time::Instant;

use dlc_report::ReportData;

use crate::lock::{LockPolicy, lock_store, remove_created_store};
use crate::manifest::{BuildInfo, Manifest, StageTiming};
use crate::observer::Observer;
use crate::simulation::simulation_freshness;
use crate::stage_stats::{StageMeter, StageWork};
use crate::{Arm, ArmKind, Experiment, ExperimentError, Result, Source, World, arms, stages};

/// What only the caller knows: the build, and what to do when a store is locked by another process.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// The build that runs (recorded in the manifest and the train stage record).
    pub build: BuildInfo,
    /// When a store is locked by another process.
    pub lock: LockPolicy,
}

/// One written report.
#[derive(Debug, Clone)]
pub struct WrittenReport {
    /// The arm (None for an experiment without arms).
    pub arm: Option<String>,
    /// Its folder.
    pub dir: PathBuf,
    /// What it says.
    pub data: ReportData,
}

/// The end-of-run table: accuracy, macro-F1 and balanced accuracy per model, with the selection rule (a
/// selection on the test split marked), then where the report is.
impl std::fmt::Display for WrittenReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if let Some(arm) = &self.arm {
            writeln!(f, "arm {arm}:")?;
        }
        writeln!(f, "{:<24} {:>9} {:>9} {:>9}  selection", "model", "accuracy", "macro-F1", "bal. acc")?;
        for m in &self.data.models {
            writeln!(
                f,
                "{:<24} {:>9.4} {:>9.4} {:>9.4}  {}{}",
                m.name,
                m.metrics.accuracy,
                m.metrics.macro_f1,
                m.metrics.balanced_accuracy,
                if m.uses_test || m.imported() {
                    dlc_models::Selection::from_name(&m.selection)
                        .map_or(m.selection.as_str(), |s| s.short_label())
                } else {
                    m.selection_label.as_str()
                },
                if m.uses_test { " † (selected on the test split)" } else { "" }
            )?;
        }
        writeln!(f, "report written to {}", self.dir.display())
    }
}

/// The outcome of [`run`].
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The report folder (with arms: the comparison's).
    pub report_dir: PathBuf,
    /// Every report written, in the plan's order.
    pub reports: Vec<WrittenReport>,
    /// Each stage run: wall time, throughput and peak memory (as in the manifest).
    pub stages: Vec<StageTiming>,
}

/// The numbered plan of `exp`: one line per stage, in the order [`run`] runs them.
pub fn plan(exp: &Experiment) -> Vec<String> {
    match exp.worlds() {
        Ok(worlds) if !worlds.is_empty() => {
            let mut plan = Vec::new();
            for w in &worlds {
                plan.push(format!("world {} ({}):", w.name, w.description));
                plan.extend(plan_of(&w.exp).into_iter().map(|l| format!("  {l}")));
                if let Some(cl) = exp.closed_loop.as_ref().filter(|c| c.world.as_deref() == Some(&w.name)) {
                    plan.push(format!("  {}", closed_loop_line(cl)));
                }
            }
            plan.push(format!("report → {} (the findings across the worlds)", exp.report_dir().display()));
            plan
        }
        _ => plan_of(exp),
    }
}

/// The plan of one data set.
fn plan_of(exp: &Experiment) -> Vec<String> {
    let train_line = |labelling: &dlc_label::LabelConfig,
                      features: &dlc_features::FeaturesConfig,
                      train: &dlc_train::TrainConfig| {
        format!(
            "label ({} protocol) → features ({} protocol) → train {} ({} split, {} epochs)",
            labelling.protocol,
            features.protocol,
            train.models.join(", "),
            train.split.name(),
            train.dsa.epochs
        )
    };
    let mut plan = vec![
        match exp.data.source {
            Source::Simulate => format!("simulate → {}", exp.data.dir.display()),
            Source::Highd => format!("read highD from {}", exp.data.dir.display()),
        },
        format!("ingest → {}", exp.ingest.store.display()),
    ];
    match exp.arms() {
        Ok(arms) if !arms.is_empty() => {
            for a in &arms {
                let seeds = if a.replicas.is_empty() {
                    String::new()
                } else {
                    format!(" + {} more DSA seeds", a.replicas.len())
                };
                plan.push(format!(
                    "arm {}: {}{seeds}",
                    a.name,
                    train_line(&a.labelling, &a.features, &a.train)
                ));
            }
        }
        _ => plan.push(train_line(&exp.labelling, &exp.features, &exp.train_config())),
    }
    if let Some(cl) = &exp.closed_loop
        && cl.world.is_none()
    {
        plan.push(closed_loop_line(cl));
    }
    plan.push(format!("report → {}", exp.report_dir().display()));
    plan
}

/// The plan's line of the closed loop.
fn closed_loop_line(cl: &crate::closed_loop::ClosedLoopSpec) -> String {
    format!(
        "closed loop: {} runs ({} policies × {} shares × {} traffic seeds, the MOBIL reference once per seed), \
         {} recordings × {} s each",
        cl.runs(),
        cl.policy.len(),
        cl.shares.len(),
        cl.seeds.len(),
        cl.recordings,
        cl.duration_s
    )
}

/// Runs every stage of `exp` (read from `config_path`) under the base store's lock; a failed run that
/// created the base store leaves no empty store behind.
pub fn run(
    config_path: &Path,
    exp: &Experiment,
    opts: &RunOptions,
    observer: &dyn Observer,
) -> Result<RunOutcome> {
    let store_dir = &exp.ingest.store;
    let worlds = exp.worlds()?;
    let created = !store_dir.exists();
    let lock = lock_store(store_dir, opts.lock, true, &|m| observer.waiting(m))?;
    let run = Run {
        config_path,
        top: exp,
        exp,
        worlds: &worlds,
        world: None,
        opts,
        obs: observer,
        timings: Vec::new(),
        current: None,
    };
    let result = run.stages();
    if result.is_err() && created {
        remove_created_store(store_dir, lock);
    }
    result
}

/// One run's state: what it reports to and the stage timings so far.
struct Run<'a> {
    config_path: &'a Path,
    /// The experiment file.
    top: &'a Experiment,
    /// The experiment of the world under way (the file's own without worlds).
    exp: &'a Experiment,
    worlds: &'a [World],
    /// The world under way.
    world: Option<String>,
    opts: &'a RunOptions,
    obs: &'a dyn Observer,
    timings: Vec<StageTiming>,
    /// The stage of the plan under way, and when it started.
    current: Option<(String, Instant)>,
}

/// What one world's (or the one data set's) stages produced, before anything is written.
struct WorldOutput {
    arms: Vec<Arm>,
    /// Each arm's report and its seed replicas'.
    built: Vec<(dlc_report::BuiltReport, Vec<ReportData>)>,
    comparison: Option<dlc_report::Comparison>,
    /// In a world: its manifest and its arms' manifests, made while the world's stores are locked, from its
    /// own stages' timings.
    manifests: Option<(Manifest, Vec<Vec<u8>>)>,
}

impl Run<'_> {
    /// Runs `f` as the step `stage`, recording its wall time, throughput and peak memory.
    fn time<T: StageWork>(&mut self, stage: &str, f: impl FnOnce(&Self) -> Result<T>) -> Result<T> {
        let meter = StageMeter::start();
        let out = f(self)?;
        self.timings.push(meter.finish(stage, out.work()));
        Ok(out)
    }

    fn lock(&self, store: &Path) -> Result<dlc_store::StoreLock> {
        Ok(lock_store(store, self.opts.lock, true, &|m| self.obs.waiting(m))?)
    }

    /// `arm` qualified by the world under way: `default/paper-recording`.
    fn qualified(&self, arm: &str) -> String {
        match &self.world {
            None => arm.to_string(),
            Some(w) => format!("{w}/{arm}"),
        }
    }

    /// `stage`, `stage [arm]` inside an arm, `stage [world]` or `stage [world/arm]` inside a world.
    fn stage_name(&self, stage: &str, arm: Option<&str>) -> String {
        match (arm, &self.world) {
            (None, None) => stage.to_string(),
            (Some(a), _) => format!("{stage} [{}]", self.qualified(a)),
            (None, Some(w)) => format!("{stage} [{w}]"),
        }
    }

    fn stages(mut self) -> Result<RunOutcome> {
        let t_all = Instant::now();
        if self.worlds.is_empty() {
            let out = self.world_stages()?;
            self.timings.push(StageTiming::total(&self.timings, t_all.elapsed().as_secs_f64()));
            let reports = self.write_one(&out)?;
            self.finish_stage();
            self.obs.finished();
            return Ok(RunOutcome { report_dir: self.exp.report_dir(), reports, stages: self.timings });
        }
        let worlds = self.worlds;
        let mut outs = Vec::with_capacity(worlds.len());
        for w in worlds {
            self.exp = &w.exp;
            self.world = Some(w.name.clone());
            let _lock = self.lock(&w.store)?;
            outs.push(self.world_stages()?);
        }
        self.exp = self.top;
        self.world = None;
        self.timings.push(StageTiming::total(&self.timings, t_all.elapsed().as_secs_f64()));
        let reports = self.write_worlds(&outs)?;
        self.finish_stage();
        self.obs.finished();
        Ok(RunOutcome { report_dir: self.top.report_dir(), reports, stages: self.timings })
    }

    /// The stages of the world under way (or of the one data set): simulate, ingest, each arm, and the
    /// report data (each arm's, and the comparison of the arms when there are arms).
    fn world_stages(&mut self) -> Result<WorldOutput> {
        let exp = self.exp;
        let t_world = Instant::now();
        self.simulate()?;
        self.ingest()?;
        // Without arms the experiment is its own arm, in the base store.
        let has_arms = exp.has_arms();
        let arms = if has_arms {
            exp.arms()?
        } else {
            vec![Arm {
                name: String::new(),
                kind: ArmKind::Arm,
                store: exp.ingest.store.clone(),
                labelling: exp.labelling.clone(),
                features: exp.features.clone(),
                train: exp.train_config(),
                replicas: Vec::new(),
            }]
        };
        let arm_name = |a: &Arm| has_arms.then(|| a.name.clone());
        for arm in &arms {
            self.arm(arm, arm_name(arm).as_deref())?;
        }
        let closed_loop = self.closed_loop()?;

        let report_stage = self.stage_name("report", None);
        self.start(&report_stage);
        self.obs.explain(&report_stage, "always rebuilt from the stores (metrics, tables, figures)");
        let t_report = StageMeter::start();
        let mut built = Vec::with_capacity(arms.len());
        for arm in &arms {
            built.push(self.build_reports(arm, arm_name(arm).as_deref())?);
        }
        let comparison = if has_arms {
            let inputs: Vec<dlc_report::ArmInput> =
                arms.iter().zip(&built).map(|(arm, (b, replicas))| arm_input(arm, b, replicas)).collect();
            let top = self.top;
            let opts = dlc_report::ComparisonOptions {
                resamples: exp.report.bootstrap_resamples,
                reference_arm: exp.report.reference_arm.clone(),
                reference_model: Some(
                    top.findings.as_ref().map_or_else(|| exp.report.reference.clone(), |f| f.model.clone()),
                ),
            };
            let mut c = dlc_report::build_comparison(&exp.name, &data_source(exp), exp.seed, &inputs, &opts)?;
            if let (Some(spec), true) = (&top.findings, self.worlds.is_empty()) {
                c.findings = Some(dlc_report::findings(spec, &[("this data", &c)]));
            }
            c.closed_loop = closed_loop;
            Some(c)
        } else {
            None
        };
        self.timings.push(t_report.finish(&self.stage_name("report (metrics)", None), None));
        let manifests = match &self.world {
            None => None,
            Some(w) => {
                let mut timings: Vec<StageTiming> = self
                    .timings
                    .iter()
                    .filter(|t| t.stage.ends_with(&format!("[{w}]")) || t.stage.contains(&format!("[{w}/")))
                    .cloned()
                    .collect();
                timings.push(StageTiming::total(&timings, t_world.elapsed().as_secs_f64()));
                let of =
                    |store: &Path| Manifest::new(self.config_path, exp, store, &self.opts.build, &timings);
                let mut world = of(&exp.ingest.store)?;
                world.arms = Some(arms.clone());
                let per_arm = arms.iter().map(|a| of(&a.store)?.to_json()).collect::<Result<Vec<_>>>()?;
                Some((world, per_arm))
            }
        };
        Ok(WorldOutput { arms, built, comparison, manifests })
    }

    /// Writes the report of an experiment without worlds: one report, or the arms' and their comparison.
    fn write_one(&self, out: &WorldOutput) -> Result<Vec<WrittenReport>> {
        let exp = self.exp;
        let dir = exp.report_dir();
        let mut manifest = self.manifest(exp, &exp.ingest.store)?;
        let Some(comparison) = &out.comparison else {
            let b = &out.built[0].0;
            let manifest = manifest.to_json()?;
            dlc_report::write_report(
                &dir,
                &exp.ingest.store,
                b,
                exp.report.figures,
                &[("manifest.json", manifest)],
            )?;
            return Ok(vec![WrittenReport { arm: None, dir, data: b.data.clone() }]);
        };
        let arm_reports = self.arm_reports(exp, out)?;
        manifest.arms = Some(out.arms.clone());
        dlc_report::write_comparison(
            &dir,
            comparison,
            &arm_reports,
            exp.report.figures,
            exp.data.source == Source::Simulate,
            &[("manifest.json", manifest.to_json()?)],
        )?;
        Ok(written(&dir.join(dlc_report::ARMS_DIR), None, out))
    }

    /// Each arm's report with its manifest, for the comparison writers.
    fn arm_reports<'o>(
        &self,
        exp: &Experiment,
        out: &'o WorldOutput,
    ) -> Result<Vec<dlc_report::ArmReport<'o>>> {
        let mut arm_reports = Vec::with_capacity(out.arms.len());
        for (arm, (b, _)) in out.arms.iter().zip(&out.built) {
            arm_reports.push(dlc_report::ArmReport {
                name: &arm.name,
                store: &arm.store,
                built: b,
                extra: vec![("manifest.json", self.manifest(exp, &arm.store)?.to_json()?)],
            });
        }
        Ok(arm_reports)
    }

    /// Writes the report of an experiment with worlds: each world's comparison under `worlds/<name>/`, and
    /// the findings, the horizon figure across worlds and the manifest above them.
    fn write_worlds(&self, outs: &[WorldOutput]) -> Result<Vec<WrittenReport>> {
        let top = self.top;
        let dir = top.report_dir();
        let mut comparisons = Vec::with_capacity(outs.len());
        for (w, out) in self.worlds.iter().zip(outs) {
            let c = out.comparison.as_ref().ok_or_else(|| ExperimentError::UnknownArm {
                experiment: top.name.clone(),
                message: format!("world {} ran no arm", w.name),
            })?;
            comparisons.push((w.name.as_str(), c));
        }
        let findings = top.findings.as_ref().map_or_else(
            || dlc_report::Findings {
                worlds: self.worlds.iter().map(|w| w.name.clone()).collect(),
                rows: vec![],
            },
            |spec| dlc_report::findings(spec, &comparisons),
        );
        let summary = dlc_report::WorldsSummary {
            experiment: top.name.clone(),
            data_source: data_source(top),
            seed: top.seed,
            worlds: self
                .worlds
                .iter()
                .map(|w| dlc_report::WorldSummary {
                    name: w.name.clone(),
                    description: w.description.clone(),
                    link: format!("{}/{}/report.md", dlc_report::WORLDS_DIR, w.name),
                })
                .collect(),
            findings,
            model: top.findings.as_ref().map_or_else(|| top.report.reference.clone(), |f| f.model.clone()),
        };
        let mut world_reports = Vec::with_capacity(outs.len());
        let mut manifests = Vec::with_capacity(outs.len());
        for ((w, out), (_, c)) in self.worlds.iter().zip(outs).zip(&comparisons) {
            let Some((m, per_arm)) = &out.manifests else {
                return Err(ExperimentError::UnknownArm {
                    experiment: top.name.clone(),
                    message: format!("world {} has no manifest", w.name),
                });
            };
            let arms = out
                .arms
                .iter()
                .zip(&out.built)
                .zip(per_arm)
                .map(|((arm, (b, _)), manifest)| dlc_report::ArmReport {
                    name: &arm.name,
                    store: &arm.store,
                    built: b,
                    extra: vec![("manifest.json", manifest.clone())],
                })
                .collect();
            world_reports.push(dlc_report::WorldReport {
                name: &w.name,
                comparison: c,
                arms,
                extra: vec![("manifest.json", m.to_json()?)],
            });
            manifests.push((w.name.as_str(), m.clone()));
        }
        let manifest =
            Manifest::of_worlds(self.top_manifest_base()?, &manifests, self.worlds, &top.ingest.store);
        dlc_report::write_worlds(
            &dir,
            &summary,
            &world_reports,
            top.report.figures,
            true,
            &[("manifest.json", manifest.to_json()?)],
        )?;
        let mut reports = Vec::new();
        for (w, out) in self.worlds.iter().zip(outs) {
            let arms_dir = dir.join(dlc_report::WORLDS_DIR).join(&w.name).join(dlc_report::ARMS_DIR);
            reports.extend(written(&arms_dir, Some(&w.name), out));
        }
        Ok(reports)
    }

    /// The top manifest of a run in worlds, before the worlds' inputs are added: the first world's, with the
    /// file's own config.
    fn top_manifest_base(&self) -> Result<Manifest> {
        let first = self.worlds.first().map_or(&self.top.ingest.store, |w| &w.store);
        self.manifest(self.top, first)
    }

    /// Moves on to the stage `stage` of the plan (the previous one is finished).
    fn start(&mut self, stage: &str) {
        self.finish_stage();
        self.obs.stage_started(stage);
        self.current = Some((stage.to_string(), Instant::now()));
    }

    fn finish_stage(&mut self) {
        if let Some((stage, t0)) = self.current.take() {
            self.obs.stage_finished(&stage, t0.elapsed().as_secs_f64());
        }
    }

    fn manifest(&self, exp: &Experiment, store: &Path) -> Result<Manifest> {
        Manifest::new(self.config_path, exp, store, &self.opts.build, &self.timings)
    }

    /// The closed loop (`[closed_loop]`), when it runs in the world under way: always run anew (it reads
    /// the models just trained and writes nothing but its report section).
    fn closed_loop(&mut self) -> Result<Option<dlc_report::ClosedLoop>> {
        let exp = self.exp;
        let Some(spec) = &self.top.closed_loop else { return Ok(None) };
        if spec.world != self.world {
            return Ok(None);
        }
        let policies = crate::closed_loop::resolve(exp, spec).map_err(dlc_core::ConfigIssues)?;
        let Some(sim) = exp.sim_config() else { return Ok(None) };
        let stage = self.stage_name("closed loop", None);
        self.start(&stage);
        self.obs.explain(&stage, "always run: fresh traffic with the models just trained");
        let describe = match &self.world {
            Some(w) => format!("dlc-sim with world {w}'s settings"),
            None => "dlc-sim with the experiment's [simulate] settings".to_string(),
        };
        let out = self
            .time(&stage, |r| crate::closed_loop::run_closed_loop(&sim, &describe, spec, &policies, r.obs))?;
        self.obs.message(&format!(
            "{stage}: {} rows (policy × share) over {} traffic seeds, {} collisions",
            out.rows.len(),
            out.seeds.len(),
            out.collisions.len()
        ));
        Ok(Some(out))
    }

    /// The simulate stage (or, for highD data, where the recordings are read from).
    fn simulate(&mut self) -> Result<()> {
        let exp = self.exp;
        let dir = &exp.data.dir;
        let Some(cfg) = exp.sim_config() else {
            self.start(&self.stage_name("data", None));
            self.obs.explain("data", &format!("highD recordings are read from {}", dir.display()));
            return Ok(());
        };
        let stage = self.stage_name("simulate", None);
        self.start(&stage);
        let freshness = simulation_freshness(dir, &cfg);
        if freshness.is_current() {
            self.obs.explain(&stage, &format!("skipped: {}", freshness.explain(dir)));
            self.obs.message(&format!("{stage}: unchanged ({} has this config's output)", dir.display()));
            return Ok(());
        }
        self.obs.explain(&stage, &format!("runs: {}", freshness.explain(dir)));
        self.time(&stage, |r| {
            let summary = stages::simulate(&cfg, dir, r.obs)?;
            r.obs.message(&format!(
                "simulated {} recordings: {} vehicles, {} lane changes",
                summary.recordings.len(),
                summary.total.vehicles,
                summary.total.lane_changes
            ));
            Ok(summary)
        })
        .map(drop)
    }

    fn ingest(&mut self) -> Result<()> {
        let exp = self.exp;
        let stage = self.stage_name("ingest", None);
        self.start(&stage);
        let (data, selection, store) = (&exp.data.dir, exp.data.recordings.as_deref(), &exp.ingest.store);
        let report =
            self.time(&stage, |r| stages::ingest(data, selection, store, &exp.ingest.options(), r.obs))?;
        for line in report.explain() {
            self.obs.explain(&stage, &line);
        }
        self.obs.message(report.to_string().trim_end());
        Ok(())
    }

    /// One arm: its store linked to the base store's ingested tables (a real arm), label → features →
    /// train, then each seed replica's training over the arm's labels and features.
    fn arm(&mut self, arm: &Arm, name: Option<&str>) -> Result<()> {
        let _lock = match name {
            None => {
                self.start(&self.stage_name("label → features → train", None));
                None
            }
            Some(name) => {
                let stage = format!("arm {}", self.qualified(name));
                self.start(&stage);
                let lock = self.lock(&arm.store)?;
                let base = dlc_store::Store::open_read(&self.exp.ingest.store)?;
                let linked = dlc_store::Store::open(&arm.store)?.link_tables(&base, &arms::INGESTED)?;
                if !linked.is_empty() {
                    self.obs.explain(&stage, &format!("linked the base store's {}", linked.join(", ")));
                }
                Some(lock)
            }
        };
        self.label_features(arm, name)?;
        self.train(&arm.store, &arm.train, name.map(str::to_string))?;
        if arm.replicas.is_empty() {
            return Ok(());
        }
        let arm_store = dlc_store::Store::open_read(&arm.store)?;
        for r in &arm.replicas {
            let _lock = self.lock(&r.store)?;
            let mut tables: Vec<&str> = arms::REPLICA_LINKED.to_vec();
            tables.push(dlc_core::tables::FEATURES);
            dlc_store::Store::open(&r.store)?.link_tables(&arm_store, &tables)?;
            // The labelling report lives beside the manifest; the replica reports the arm's labels.
            let from = arm.store.join(dlc_label::LABELLING_FILE);
            let report = std::fs::read(&from).map_err(|e| ExperimentError::read(&from, e))?;
            dlc_core::write_atomic(&r.store.join(dlc_label::LABELLING_FILE), &report)?;
            self.train(&r.store, &r.train, Some(format!("{} seed {}", arm.name, r.seed)))?;
        }
        Ok(())
    }

    fn label_features(&mut self, arm: &Arm, name: Option<&str>) -> Result<()> {
        let truth = (self.exp.data.source == Source::Simulate).then_some(self.exp.data.dir.as_path());
        let label_stage = self.stage_name("label", name);
        let labels = self.time(&label_stage, |r| {
            stages::label(&arm.store, &arm.labelling, truth, false, &label_stage, r.obs)
        })?;
        for line in &labels.reasons {
            self.obs.explain(&label_stage, line);
        }
        self.obs.message(labels.to_string().trim_end());

        let features_stage = self.stage_name("features", name);
        let features = self.time(&features_stage, |r| {
            stages::features(&arm.store, &arm.features, truth, false, &features_stage, r.obs)
        })?;
        for line in features.explain() {
            self.obs.explain(&features_stage, &line);
        }
        self.obs.message(features.to_string().trim_end());
        Ok(())
    }

    /// The train stage on `store`, skipped when its record shows this config on the current features.
    fn train(&mut self, store: &Path, cfg: &dlc_train::TrainConfig, label: Option<String>) -> Result<()> {
        let name = self.stage_name("train", label.as_deref());
        let freshness = dlc_train::train_freshness(store, cfg)?;
        if freshness.is_current() {
            self.obs.explain(&name, &format!("skipped: {}", freshness.explain()));
            self.obs.message(&format!("{name}: unchanged (same [train] config, seed and features)"));
            return Ok(());
        }
        self.obs.explain(&name, &format!("runs: {}", freshness.explain()));
        let trained = self.time(&name, |r| {
            Ok(dlc_train::train(store, cfg, r.obs as &dyn dlc_train::Progress, &r.opts.build.git_commit)?)
        })?;
        self.obs.trained(&name, &trained.summary.models);
        if let Some(note) = trained.dropped_imports_note() {
            self.obs.message(&format!("{name}: {note}"));
        }
        Ok(())
    }

    /// The arm's report and its seed replicas' (their DSA models only, no intervals).
    fn build_reports(
        &self,
        arm: &Arm,
        name: Option<&str>,
    ) -> Result<(dlc_report::BuiltReport, Vec<ReportData>)> {
        let exp = self.exp;
        let title = match name {
            None => exp.name.clone(),
            Some(a) => format!("{} / {a}", exp.name),
        };
        let protocol = arm.protocol_label();
        let options = |title: String, resamples: usize| dlc_report::ReportOptions {
            experiment: title,
            data_source: data_source(exp),
            protocol: protocol.clone(),
            reference: exp.report.reference.clone(),
            bootstrap_resamples: resamples,
            seed: exp.seed,
            figures: exp.report.figures,
        };
        let opts = options(title.clone(), exp.report.bootstrap_resamples);
        let built = dlc_report::build_report(&arm.store, &arm.train.model_root(&arm.store), &opts)?;
        let mut replicas = Vec::with_capacity(arm.replicas.len());
        for r in &arm.replicas {
            let opts = options(format!("{title} seed {}", r.seed), 0);
            replicas.push(dlc_report::build_report(&r.store, &r.train.model_root(&r.store), &opts)?.data);
        }
        Ok((built, replicas))
    }
}

/// The written reports of one world's arms (`world`: its name, which qualifies the arms' names).
fn written(arms_dir: &Path, world: Option<&str>, out: &WorldOutput) -> Vec<WrittenReport> {
    out.arms
        .iter()
        .zip(&out.built)
        .map(|(arm, (b, _))| WrittenReport {
            arm: Some(match world {
                None => arm.name.clone(),
                Some(w) => format!("{w}/{}", arm.name),
            }),
            dir: arms_dir.join(&arm.name),
            data: b.data.clone(),
        })
        .collect()
}

/// An arm as the comparison reads it.
fn arm_input(arm: &Arm, built: &dlc_report::BuiltReport, replicas: &[ReportData]) -> dlc_report::ArmInput {
    dlc_report::ArmInput {
        name: arm.name.clone(),
        horizon: match arm.kind {
            ArmKind::Horizon(h) => Some(h),
            ArmKind::Arm => None,
        },
        store: arm.store.clone(),
        report: built.data.clone(),
        replicas: replicas.to_vec(),
        replica_stores: arm.replicas.iter().map(|r| r.store.clone()).collect(),
        notes: arm_notes(arm),
        link: format!("{}/{}/report.md", dlc_report::ARMS_DIR, arm.name),
    }
}

/// Where the recordings came from, for the reports' headers.
fn data_source(exp: &Experiment) -> String {
    match exp.data.source {
        Source::Simulate => format!("simulated (dlc-sim) in {}", exp.data.dir.display()),
        Source::Highd => format!("highD at {}", exp.data.dir.display()),
    }
}

/// The settings of an arm the comparison states beside it.
fn arm_notes(arm: &Arm) -> Vec<String> {
    let t = &arm.train;
    let mut notes = vec![format!(
        "split {} with test fraction {} and validation fraction {}; lane changes ×{} in training; DSA selection: {}",
        t.split.name(),
        t.test_fraction,
        t.valid_fraction,
        t.oversample_lc,
        dlc_models::selection_label(
            t.dsa.selection,
            Some(t.dsa.selection_metric()),
            Some(t.dsa.eval_every_steps)
        )
    )];
    let h = arm.labelling.horizon();
    notes.push(format!(
        "lane-change windows end at t_{} {:+} s; lane-keep windows: {}",
        h.anchor.name(),
        h.offset_s,
        match arm.labelling.keep_every {
            0 | 1 => "all".to_string(),
            n => format!("one in {n} kept (keep_every = {n})"),
        }
    ));
    if !arm.replicas.is_empty() {
        let seeds: Vec<String> = std::iter::once(t.dsa.seed)
            .chain(arm.replicas.iter().map(|r| r.seed))
            .map(|s| s.to_string())
            .collect();
        notes.push(format!("DSA networks trained with seeds {} (same split)", seeds.join(", ")));
    }
    notes
}
