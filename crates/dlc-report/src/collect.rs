//! Gathers a report from the stores of one experiment and writes the report directory: test predictions
//! joined with the labelled cases, metrics with bootstrap intervals, McNemar tests against the reference
//! model, the impact analysis of SPEC §10 (follower in the target lane, read from the tracks), the labelling
//! report, figures, `report.md`, `tables.tex` and `metrics.json`.
//!
//! This module reads the stores and checks that they belong together (predictions made on the current
//! features/cases generations); the follower geometry is [`crate::impact`]'s, which figures a report has is
//! [`crate::figures`]'s and the text is [`crate::render`]'s.
//!
//! `metrics.json` holds only numbers computed from the stores (no timings, no paths), so the same config and
//! seed give the same file bit for bit; timings belong in the runner's `manifest.json`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use dlc_core::tables::{CASES, FEATURES};
use dlc_highd::{LoadedRecording, SeriesColumn, load_recording};
use dlc_label::{CaseRecord, EventRecord, read_cases, read_events};
use dlc_models::{
    ModelFileHead, PredictionsInfo, Selection, StoredPredictions, TRAIN_SUMMARY, TrainSummary,
    read_predictions,
};
use dlc_store::{Generations, Store};
use serde::Serialize;

use crate::data::{
    Curve, Gallery, ImpactSection, LabellingSummary, McNemarRow, ModelResult, Quantiles, ReportData,
    TruthSummary,
};
use crate::error::{ReportError, Result};
use crate::figures::{TrajectoryExample, draw_figures};
use crate::impact::{ImpactCase, ImpactGroup, ImpactTable, VehicleAt, observe_follower};
use crate::metrics::{BootstrapCi, Metrics, bootstrap, mcnemar};

/// What the report needs beyond the stores.
#[derive(Debug, Clone)]
pub struct ReportOptions {
    /// Experiment name (header).
    pub experiment: String,
    /// Where the data came from (header), e.g. `simulated (dlc-sim, 3 recordings)`.
    pub data_source: String,
    /// Labelling/features protocol (`paper` or `authors`).
    pub protocol: String,
    /// Reference model of the McNemar tests and the impact analysis.
    pub reference: String,
    /// Bootstrap resamples (0 = no intervals).
    pub bootstrap_resamples: usize,
    /// Seed of the bootstrap.
    pub seed: u64,
    /// Draw the figures (PNG + SVG).
    pub figures: bool,
}

/// The report's data and its `metrics.json` value.
#[derive(Debug, Clone)]
pub struct BuiltReport {
    /// What the renderers print.
    pub data: ReportData,
    /// The deterministic metrics file.
    pub metrics: serde_json::Value,
}

/// The generations of the `features` and `cases` partitions of a store: recorded with the predictions at
/// training time and compared by the report, so predictions are never joined with relabelled cases.
fn input_generations(store: &Store) -> Generations {
    dlc_store::generations(store, &[FEATURES, CASES])
}

pub(crate) fn err(context: impl std::fmt::Display, e: impl std::fmt::Display) -> ReportError {
    ReportError::Source(format!("{context}: {e}"))
}

fn read_json_file<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = std::fs::read(path).map_err(|source| ReportError::Io {
        action: "reading",
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_slice(&bytes).map_err(|e| err(path.display(), e))
}

/// The training curves of a saved model (`report.curves` of its `model.json`), empty when absent.
fn model_curves(dir: &Path) -> Vec<Curve> {
    let Ok(ModelFileHead { report: Some(r), .. }) = ModelFileHead::read(dir) else { return Vec::new() };
    r.curves
        .iter()
        .map(|e| Curve {
            epoch: e.epoch,
            train_loss: e.train_loss.is_finite().then_some(e.train_loss),
            valid_accuracy: e.valid_accuracy,
            max_test_accuracy: e.max_test_accuracy,
        })
        .collect()
}

/// Cases of the store by id.
fn cases_by_id(store: &Store) -> Result<BTreeMap<i64, CaseRecord>> {
    let files = store.table_files(dlc_core::tables::CASES).map_err(|e| err("cases", e))?;
    let cases = read_cases(&files).map_err(|e| err("cases", e))?;
    Ok(cases.into_iter().map(|c| (c.case_id, c)).collect())
}

/// Builds the report data from the store at `store_dir` and the model folder `models_dir`.
pub fn build_report(store_dir: &Path, models_dir: &Path, opts: &ReportOptions) -> Result<BuiltReport> {
    let store = Store::open_read(store_dir).map_err(|e| err("store", e))?;
    let preds: Vec<StoredPredictions> = read_predictions(store_dir)
        .map_err(|e| err("predictions", e))?
        .into_iter()
        .filter(|p| p.split == "test")
        .collect();
    if preds.is_empty() {
        return Err(ReportError::Empty(format!(
            "{}: no test-split predictions (run `dlc train` first)",
            store_dir.display()
        )));
    }
    let current = input_generations(&store);
    for p in &preds {
        let info: Option<PredictionsInfo> = serde_json::from_value(p.info.clone()).ok();
        // Predictions of another model folder (`dlc evaluate --models OTHER`) must not be reported with this
        // folder's training summary, curves and parameters.
        if let Some(from) = info.as_ref().and_then(|i| i.evaluated_from.as_deref())
            && !dlc_core::same_path(Path::new(from), models_dir)
        {
            return Err(ReportError::Source(format!(
                "{}: the test predictions of {} come from the model folder {from} (`dlc evaluate --models`), \
                 not from {}: report with `--models {from}`, or re-run `dlc train`",
                store_dir.display(),
                p.model,
                models_dir.display()
            )));
        }
        if info.map(|i| i.inputs) != Some(current.clone()) {
            return Err(ReportError::Source(format!(
                "{}: the test predictions of {} were made on features/cases that have changed since \
                 (relabelled or recomputed): re-run `dlc train`",
                store_dir.display(),
                p.model
            )));
        }
    }
    let cases = cases_by_id(&store)?;
    let summary: TrainSummary = TrainSummary::read(models_dir).map_err(|e| err("training summary", e))?;
    let truth_of = |p: &StoredPredictions| -> Result<Vec<u8>> {
        p.case_ids
            .iter()
            .map(|id| match cases.get(id) {
                Some(c) if (0..3).contains(&c.label) => Ok(c.label as u8),
                Some(c) => {
                    Err(ReportError::Source(format!("case {id} has label {}, not 0, 1 or 2", c.label)))
                }
                None => Err(ReportError::Source(format!(
                    "predictions of {} name case {id}, which is not in the `cases` store (relabelled \
                     after training? re-run `dlc train`)",
                    p.model
                ))),
            })
            .collect()
    };
    // Report order: the paper's models, then the baselines; honest selection before `max_test_over_steps`.
    let mut preds = preds;
    let row_of = |p: &StoredPredictions| {
        summary.models.iter().find(|r| r.model == p.model && r.selection.name() == p.selection)
    };
    preds.sort_by_key(|p| {
        let rank = row_of(p).map(|r| r.rank).unwrap_or(usize::MAX);
        (rank, p.model.clone(), p.selection == Selection::MaxTestOverSteps.name())
    });
    let mut models = Vec::new();
    let mut per_model_truth = Vec::new();
    for p in &preds {
        let truth = truth_of(p)?;
        let metrics = Metrics::from_labels(&truth, &p.predicted)?;
        let ci: Option<BootstrapCi> = if opts.bootstrap_resamples > 0 {
            Some(bootstrap(&truth, &p.predicted, opts.bootstrap_resamples, opts.seed)?)
        } else {
            None
        };
        let selection = Selection::from_name(&p.selection).unwrap_or_default();
        let row = row_of(p).ok_or_else(|| {
            ReportError::Source(format!(
                "{}: the test predictions of {} [{}] are not in {} (evaluated from another model folder? \
                 re-run `dlc train`)",
                store_dir.display(),
                p.model,
                p.selection,
                models_dir.join(TRAIN_SUMMARY).display()
            ))
        })?;
        models.push(ModelResult {
            name: p.model.clone(),
            display: row.display.clone(),
            selection: p.selection.clone(),
            selection_label: row.selection_label.clone(),
            uses_test: selection.uses_test(),
            params: row.params,
            fit_seconds: row.seconds,
            scoring_seconds: row.scoring_seconds,
            metrics,
            ci,
            curves: model_curves(&models_dir.join(&row.dir)),
        });
        per_model_truth.push(truth);
    }

    let gallery = crate::gallery::best_honest(&models).map(|i| Gallery {
        model: models[i].name.clone(),
        display: models[i].display.clone(),
        selection: models[i].selection.clone(),
        seed: opts.seed,
        cases: crate::gallery::pick_cases(
            &preds[i].case_ids,
            &per_model_truth[i],
            &preds[i].predicted,
            opts.seed,
        ),
        figures: Vec::new(),
    });

    // McNemar: the reference (its honest selection) against every other model, on common cases.
    let reference_idx = models
        .iter()
        .position(|m| m.name == opts.reference && !m.uses_test)
        .or_else(|| models.iter().position(|m| m.name == opts.reference));
    let mut mcnemar_rows = Vec::new();
    if let Some(r) = reference_idx {
        let ref_pred: BTreeMap<i64, u8> =
            preds[r].case_ids.iter().copied().zip(preds[r].predicted.iter().copied()).collect();
        for (i, p) in preds.iter().enumerate() {
            if i == r {
                continue;
            }
            let (mut truth, mut a, mut b) = (Vec::new(), Vec::new(), Vec::new());
            for ((id, &pb), &t) in p.case_ids.iter().zip(&p.predicted).zip(&per_model_truth[i]) {
                if let Some(&pa) = ref_pred.get(id) {
                    truth.push(t);
                    a.push(pa);
                    b.push(pb);
                }
            }
            mcnemar_rows.push(McNemarRow {
                reference: preds[r].model.clone(),
                other: p.model.clone(),
                other_selection: p.selection.clone(),
                result: mcnemar(&truth, &a, &b)?,
            });
        }
    }

    // Impact analysis of the reference model's test lane changes.
    let impact = match reference_idx {
        Some(r) => Some(ImpactSection {
            model: models[r].name.clone(),
            selection_label: models[r].selection_label.clone(),
            table: ImpactTable::compute(&impact_cases(&store, &cases, &preds[r])?),
        }),
        None => None,
    };

    let (labelling, truth) = labelling_summary(store_dir)?;
    let si = &summary.split;
    let split = si.kind.clone();
    let split_detail = format!(
        "test fraction {}, validation fraction {} of training; {} train, {} validation, {} test cases; seed {}",
        si.test_fraction, si.valid_fraction, si.train, si.validation, si.test, si.seed
    );
    let oversample_lc = si.oversample_lc;

    let data = ReportData {
        experiment: opts.experiment.clone(),
        data_source: opts.data_source.clone(),
        protocol: opts.protocol.clone(),
        split,
        split_detail,
        oversample_lc,
        seed: opts.seed,
        models,
        reference: opts.reference.clone(),
        mcnemar: mcnemar_rows,
        impact,
        labelling,
        truth,
        figures: Vec::new(),
        leak: dlc_models::LeakProbe::read(models_dir).map_err(|e| err("leak probe", e))?,
        gallery,
    };
    let metrics = metrics_json(&data);
    Ok(BuiltReport { data, metrics })
}

#[derive(Serialize)]
struct MetricsFile<'a> {
    experiment: &'a str,
    protocol: &'a str,
    split: &'a str,
    split_detail: &'a str,
    seed: u64,
    models: Vec<MetricsModel<'a>>,
    mcnemar: &'a [McNemarRow],
    impact: &'a Option<ImpactSection>,
    labelling: &'a LabellingSummary,
    truth: &'a Option<TruthSummary>,
    /// The leak probe's best scalars (the report's table).
    leak_probe_top: Option<&'a [dlc_models::ScalarResult]>,
}

#[derive(Serialize)]
struct MetricsModel<'a> {
    name: &'a str,
    selection: &'a str,
    selection_label: &'a str,
    uses_test: bool,
    params: usize,
    metrics: &'a Metrics,
    ci: &'a Option<BootstrapCi>,
}

/// The `metrics.json` value of a report (numbers only, no timings).
pub fn metrics_json(d: &ReportData) -> serde_json::Value {
    let f = MetricsFile {
        experiment: &d.experiment,
        protocol: &d.protocol,
        split: &d.split,
        split_detail: &d.split_detail,
        seed: d.seed,
        models: d
            .models
            .iter()
            .map(|m| MetricsModel {
                name: &m.name,
                selection: &m.selection,
                selection_label: &m.selection_label,
                uses_test: m.uses_test,
                params: m.params,
                metrics: &m.metrics,
                ci: &m.ci,
            })
            .collect(),
        mcnemar: &d.mcnemar,
        impact: &d.impact,
        labelling: &d.labelling,
        truth: &d.truth,
        leak_probe_top: d.leak.as_ref().map(|p| &p.results[..p.results.len().min(crate::render::LEAK_TOP)]),
    };
    serde_json::to_value(f).unwrap_or(serde_json::Value::Null)
}

fn labelling_summary(store_dir: &Path) -> Result<(LabellingSummary, Option<TruthSummary>)> {
    let path = store_dir.join(dlc_label::LABELLING_FILE);
    let r: dlc_label::LabellingFile = read_json_file(&path)?;
    let q = |q: &Quantiles| (q.n > 0).then_some(*q);
    let labelling = LabellingSummary {
        protocol: r.protocol.clone(),
        recordings: r.recordings.len(),
        events: r.events.clone(),
        cases: r.cases.clone(),
        drops: r.drops.clone(),
        start_offset: q(&r.start_offset_s),
        calibration: r.calibration.clone(),
    };
    let truth = r.truth.as_ref().map(|t| TruthSummary {
        truth_events: t.truth as u64,
        matched: t.matched as u64,
        recall: t.recall,
        precision: t.precision,
        kind_accuracy: t.kind_agreement,
        direction_accuracy: t.direction_agreement,
        start_error: q(&t.start_error_s),
    });
    Ok((labelling, truth))
}

/// Every vehicle of a loaded recording present at `frame`.
fn scene_at(rec: &LoadedRecording, frame: i32) -> Vec<VehicleAt> {
    rec.tracks
        .iter()
        .filter_map(|t| {
            let i = t.row_of(frame)?;
            Some(VehicleAt { id: t.id, lane: t.lane[i], s: t.s[i], v: t.v_lon[i], length: t.length })
        })
        .collect()
}

pub(crate) fn events_by_id(store: &Store) -> Result<BTreeMap<i64, EventRecord>> {
    let files = store.table_files(dlc_core::tables::EVENTS).map_err(|e| err("events", e))?;
    let events = read_events(&files).map_err(|e| err("events", e))?;
    Ok(events.into_iter().map(|e| (e.event_id, e)).collect())
}

/// The impact cases of one model's test predictions: lane-change cases, TN when a change was predicted, FP
/// when keep was predicted, with the follower observed in the tracks.
fn impact_cases(
    store: &Store,
    cases: &BTreeMap<i64, CaseRecord>,
    p: &StoredPredictions,
) -> Result<Vec<ImpactCase>> {
    let events = events_by_id(store)?;
    let mut by_recording: BTreeMap<u32, Vec<(i64, ImpactGroup, EventRecord)>> = BTreeMap::new();
    for (&id, &pred) in p.case_ids.iter().zip(&p.predicted) {
        let Some(c) = cases.get(&id).filter(|c| c.label != 0) else { continue };
        let ev = c.event_id.and_then(|e| events.get(&e)).ok_or_else(|| {
            ReportError::Source(format!(
                "lane-change case {id} names event {:?}, which is not in the `events` store",
                c.event_id
            ))
        })?;
        let group = if pred == 0 { ImpactGroup::Fp } else { ImpactGroup::Tn };
        by_recording.entry(c.recording_id.max(0) as u32).or_default().push((id, group, ev.clone()));
    }
    let mut out = Vec::new();
    for (rec_id, list) in by_recording {
        let rec = load_recording(store, rec_id, &[SeriesColumn::S, SeriesColumn::VLon])
            .map_err(|e| err(format!("recording {rec_id}"), e))?;
        for (case_id, group, ev) in list {
            let follower = observe_follower(
                &scene_at(&rec, ev.start_frame),
                &scene_at(&rec, ev.end_frame),
                ev.track_id,
                ev.to_lane,
            );
            out.push(ImpactCase { case_id, group, follower });
        }
    }
    out.sort_by_key(|c| c.case_id);
    Ok(out)
}

/// Writes `report.md`, `tables.tex`, `metrics.json`, the figures (with the gallery's cases) and the `extra` files (e.g. the runner's
/// `manifest.json`) into `dir` atomically (a temporary sibling directory renamed into place); returns the
/// report data with its figure list.
pub fn write_report(
    dir: &Path,
    store_dir: &Path,
    built: &BuiltReport,
    figures: bool,
    extra: &[(&str, Vec<u8>)],
) -> Result<ReportData> {
    let mut data = built.data.clone();
    dlc_core::write_dir_atomic(dir, |tmp| -> Result<()> {
        if figures {
            data.figures = draw_figures(tmp, &data, &trajectory_examples(store_dir)?)?;
            if let Some(g) = data.gallery.as_mut() {
                crate::gallery::draw_gallery(tmp, store_dir, g)?;
            }
        }
        write_texts(
            tmp,
            &crate::render::markdown(&data),
            &crate::render::latex(&data),
            ("metrics.json", &built.metrics),
            extra,
        )
    })?;
    Ok(data)
}

/// The text files of a report folder, into `dir`: `report.md`, `tables.tex`, the JSON named `json.0` (pretty,
/// with a final newline) and the `extra` files.
pub(crate) fn write_texts(
    dir: &Path,
    markdown: &str,
    latex: &str,
    json: (&str, &impl serde::Serialize),
    extra: &[(&str, Vec<u8>)],
) -> Result<()> {
    let write = |name: &str, text: &[u8]| {
        let path: PathBuf = dir.join(name);
        std::fs::write(&path, text).map_err(|source| ReportError::Io { action: "writing", path, source })
    };
    write("report.md", markdown.as_bytes())?;
    write("tables.tex", latex.as_bytes())?;
    let mut bytes = serde_json::to_vec_pretty(json.1).map_err(|e| err(json.0, e))?;
    bytes.push(b'\n');
    write(json.0, &bytes)?;
    for (name, bytes) in extra {
        write(name, bytes)?;
    }
    Ok(())
}

/// One example lane change per direction (the first DLC events of the first recording that has both), with
/// t_decision, t_start, t_cross and t_end marked.
pub(crate) fn trajectory_examples(store_dir: &Path) -> Result<Vec<TrajectoryExample>> {
    let store = Store::open_read(store_dir).map_err(|e| err("store", e))?;
    let events = events_by_id(&store)?;
    let mut picked: Vec<&EventRecord> = Vec::new();
    for dir in ["left", "right"] {
        if let Some(e) = events
            .values()
            .find(|e| e.direction == dir && e.kind.eq_ignore_ascii_case("dlc") && e.case_status == "case")
        {
            picked.push(e);
        }
    }
    let mut out = Vec::new();
    for e in picked {
        let rec =
            load_recording(&store, e.recording_id.max(0) as u32, &[SeriesColumn::L, SeriesColumn::VLat])
                .map_err(|x| err(format!("recording {}", e.recording_id), x))?;
        let Some(t) = rec.track(e.track_id) else { continue };
        let margin = rec.frame_rate.round() as i32;
        let (from, to) = (e.decision_frame.min(e.start_frame) - margin, e.end_frame + margin);
        let rows: Vec<usize> = (0..t.len()).filter(|&i| t.frame[i] >= from && t.frame[i] <= to).collect();
        if rows.len() < 2 {
            continue;
        }
        let time = |f: i32| (f - 1) as f64 / rec.frame_rate;
        out.push(TrajectoryExample {
            title: format!(
                "Lane change {} of vehicle {} (recording {}), lane {} → {}",
                e.direction, e.track_id, e.recording_id, e.from_lane, e.to_lane
            ),
            t: rows.iter().map(|&i| time(t.frame[i])).collect(),
            lateral: rows.iter().map(|&i| t.l[i]).collect(),
            v_lat: rows.iter().map(|&i| t.v_lat[i]).collect(),
            marks: vec![
                ("t_decision".into(), time(e.decision_frame)),
                ("t_start".into(), time(e.start_frame)),
                ("t_cross".into(), time(e.cross_frame)),
                ("t_end".into(), time(e.end_frame)),
            ],
        });
    }
    Ok(out)
}
