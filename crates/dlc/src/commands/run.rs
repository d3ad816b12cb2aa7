//! `dlc run <experiment.toml>`: one config drives every stage: simulate (or a highD folder) → ingest →
//! label → features → train (every model, test predictions) → report (`reports/<name>/`: report.md,
//! tables.tex, figures, metrics.json, manifest.json). The whole file is checked before any work
//! (`dlc_train::Experiment`). Each stage skips work whose lineage is unchanged (the simulation stamp, ingest
//! content hashes, the labelling/features partition lineage, the train stage record in `stages.json`), so a
//! changed `[train]` retrains without relabelling and a killed run resumes at the unfinished stage;
//! `--explain` prints, per stage, why it ran or was skipped.

use std::path::Path;

use anyhow::Result;
use dlc_train::{Experiment, Source};

use crate::progress::{self, TrainBars};

/// Wall seconds per stage, for the manifest.
#[derive(Debug, Default)]
struct Timings(Vec<(String, f64)>);

impl Timings {
    fn time<T>(&mut self, stage: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        let t0 = std::time::Instant::now();
        let out = f()?;
        self.0.push((stage.to_string(), t0.elapsed().as_secs_f64()));
        Ok(out)
    }
}

/// The numbered plan `dlc run` prints before it starts.
fn plan(exp: &Experiment) -> Vec<String> {
    let train = exp.train_config();
    vec![
        match exp.data.source {
            Source::Simulate => format!("simulate → {}", exp.data.dir.display()),
            Source::Highd => format!("read highD from {}", exp.data.dir.display()),
        },
        format!("ingest → {}", exp.ingest.store.display()),
        format!("label ({} protocol)", exp.labelling.protocol),
        format!("features ({} protocol)", exp.features.protocol),
        format!(
            "train {} ({} split, {} epochs)",
            train.models.join(", "),
            train.split.name(),
            train.dsa.epochs
        ),
        format!("report → {}", exp.report_dir().display()),
    ]
}

pub fn run(path: &Path, dry_run: bool, explain: bool, wait: bool, quiet: bool) -> Result<()> {
    let exp = Experiment::load(path)?;
    let store_dir = exp.ingest.store.clone();
    let plan = plan(&exp);
    println!("experiment {} (seed {}):", exp.name, exp.seed);
    for (i, p) in plan.iter().enumerate() {
        println!("  {}. {p}", i + 1);
    }
    if dry_run {
        return Ok(());
    }
    let created = !store_dir.exists();
    let lock = super::lock_store(&store_dir, wait, true)?;
    let result = run_stages(path, &exp, explain, quiet);
    if result.is_err() && created {
        super::remove_created_store(&store_dir, lock);
    }
    result
}

/// Every stage of `exp`, under the store's lock.
fn run_stages(path: &Path, exp: &Experiment, explain: bool, quiet: bool) -> Result<()> {
    let train_cfg = exp.train_config();
    let store_dir = exp.ingest.store.clone();
    let plan = plan(exp);
    let stages = progress::Stages::new(plan.len() as u64, quiet);
    let why = |stage: &str, line: &str| {
        if explain {
            stages.println(format!("explain {stage}: {line}"));
        }
    };
    let mut timings = Timings::default();
    let t_all = std::time::Instant::now();

    stages.next(if exp.data.source == Source::Simulate { "simulate" } else { "data" });
    match exp.sim_config() {
        Some(cfg) => match dlc_sim::stamp_differs(&exp.data.dir, &cfg) {
            None => {
                why("simulate", "skipped: the folder's stamp records this config and simulator version");
                stages.println(format!(
                    "simulate: unchanged ({} has this config's output)",
                    exp.data.dir.display()
                ));
            }
            Some(reason) => {
                why("simulate", &format!("runs: {reason}"));
                timings.time("simulate", || {
                    dlc_sim::clear_stamp(&exp.data.dir);
                    let pb = stages.count(cfg.recordings as u64, "simulate");
                    let summary = dlc_sim::simulate(&cfg, &exp.data.dir, &|_| pb.inc(1))?;
                    pb.finish_and_clear();
                    stages.println(format!(
                        "simulated {} recordings: {} vehicles, {} lane changes",
                        summary.recordings.len(),
                        summary.total.vehicles,
                        summary.total.lane_changes
                    ));
                    Ok(())
                })?;
            }
        },
        None => why("data", &format!("highD recordings are read from {}", exp.data.dir.display())),
    }

    stages.next("ingest");
    let selection = exp.data.recordings.as_deref().map(dlc_highd::parse_selection).transpose()?;
    let recs = dlc_highd::discover(&exp.data.dir, selection.as_ref())?;
    let report = timings.time("ingest", || {
        let total: u64 = recs.iter().map(|r| r.total_bytes()).sum();
        let pb = stages.bytes(total, "ingest");
        let opts = exp.ingest.options();
        let report = dlc_highd::ingest(&recs, &store_dir, &opts, &|n| pb.inc(n))?;
        pb.finish_and_clear();
        Ok(report)
    })?;
    for line in report.explain() {
        why("ingest", &line);
    }
    stages.println(report.to_string().trim_end());

    stages.next("label");
    let truth = (exp.data.source == Source::Simulate).then_some(exp.data.dir.as_path());
    let labels = timings.time("label", || {
        let pb = stages.count(recs.len() as u64, "label");
        let labels = dlc_label::label_store(&store_dir, &exp.labelling, truth, false, &|_| pb.inc(1))?;
        pb.finish_and_clear();
        Ok(labels)
    })?;
    for line in &labels.reasons {
        why("label", line);
    }
    stages.println(labels.to_string().trim_end());

    stages.next("features");
    let features = timings.time("features", || {
        let n_cases: u64 = labels.totals.cases.values().sum();
        let pb = stages.count(n_cases, "features");
        let f = dlc_features::compute_features(&store_dir, &exp.features, false, &|n| pb.inc(n))?;
        pb.finish_and_clear();
        Ok(f)
    })?;
    for line in features.explain() {
        why("features", &line);
    }
    stages.println(features.to_string().trim_end());

    stages.next("train");
    let models_dir = train_cfg.model_root(&store_dir);
    let freshness = dlc_train::train_freshness(&store_dir, &train_cfg)?;
    if freshness.is_current() {
        why("train", &format!("skipped: {}", freshness.explain()));
        stages.println("train: unchanged (same [train] config, seed and features)");
    } else {
        why("train", &format!("runs: {}", freshness.explain()));
        let bars = TrainBars::new(quiet);
        let trained = timings.time("train", || {
            Ok(stages
                .suspend(|| dlc_train::train(&store_dir, &train_cfg, &bars, super::manifest::GIT_COMMIT))?)
        })?;
        stages.suspend(|| super::train::print(&trained.summary.models));
    }

    stages.next("report");
    why("report", "always rebuilt from the stores (metrics, tables, figures)");
    let out = exp.report_dir();
    let opts = dlc_report::ReportOptions {
        experiment: exp.name.clone(),
        data_source: match exp.data.source {
            Source::Simulate => format!("simulated (dlc-sim) in {}", exp.data.dir.display()),
            Source::Highd => format!("highD at {}", exp.data.dir.display()),
        },
        protocol: exp.protocol_label(),
        reference: exp.report.reference.clone(),
        bootstrap_resamples: exp.report.bootstrap_resamples,
        seed: exp.seed,
        figures: exp.report.figures,
    };
    let t_report = std::time::Instant::now();
    let built = dlc_report::build_report(&store_dir, &models_dir, &opts)?;
    timings.0.push(("report (metrics)".into(), t_report.elapsed().as_secs_f64()));
    timings.0.push(("total".into(), t_all.elapsed().as_secs_f64()));
    let manifest = super::manifest::manifest(path, exp, &store_dir, &timings.0)?;
    dlc_report::write_report(&out, &store_dir, &built, exp.report.figures, &[("manifest.json", manifest)])?;
    stages.finish();
    print_summary(&built.data, &out);
    Ok(())
}

/// The end-of-run table: accuracy and macro-F1 per model, with the selection rule.
fn print_summary(d: &dlc_report::ReportData, out: &Path) {
    println!("{:<24} {:>9} {:>9} {:>9}  selection", "model", "accuracy", "macro-F1", "bal. acc");
    for m in &d.models {
        println!(
            "{:<24} {:>9.4} {:>9.4} {:>9.4}  {}{}",
            m.name,
            m.metrics.accuracy,
            m.metrics.macro_f1,
            m.metrics.balanced_accuracy,
            dlc_models::Selection::from_name(&m.selection).map_or(m.selection.as_str(), |s| s.short_label()),
            if m.uses_test { " † (selected on the test split)" } else { "" }
        );
    }
    println!("report written to {}", out.display());
}
