//! The training loop: Adam on cross-entropy (optionally class-weighted), seeded shuffling, per-epoch curves
//! and model selection (best validation epoch by accuracy, macro-F1 or balanced accuracy, last epoch, or the
//! authors' `max_test_over_steps`).

use std::time::Instant;

use burn::module::Module;
use burn::nn::loss::CrossEntropyLossConfig;
use burn::optim::GradientsParams;
use burn::tensor::Device;
use dlc_core::metrics::Metrics;
use dlc_core::{N_CLASSES, SplitMix64};
use dlc_models::{EpochStats, FitProgress, FitReport, ModelError, Result, Selection, SelectionMetric};

use crate::adam::HostAdam;
use crate::data::{Prepared, TrainCases};
use crate::inference::EvalSet;
use crate::model::DsaNet;
use crate::work::FitWork;
use crate::{ClassWeight, DsaConfig};

/// Batches assembled ahead of the step that trains on them.
const PREFETCH_BATCHES: usize = 2;

/// The best validation score so far under one [`SelectionMetric`]: an epoch is kept when it scores strictly
/// higher than every earlier one (ties keep the earlier epoch); a number always beats NaN.
#[derive(Debug, Clone, Copy)]
pub struct BestScore {
    metric: SelectionMetric,
    best: Option<f64>,
}

impl BestScore {
    /// Nothing seen yet.
    pub fn new(metric: SelectionMetric) -> Self {
        Self { metric, best: None }
    }

    /// Offers the metrics of one epoch; true (and remembered) when they beat every earlier offer.
    pub fn offer(&mut self, m: &Metrics) -> bool {
        let score = self.metric.of(m);
        let better = match self.best {
            None => true,
            Some(b) => score > b || (b.is_nan() && !score.is_nan()),
        };
        if better {
            self.best = Some(score);
        }
        better
    }

    /// The best score offered (None before any offer).
    pub fn best(&self) -> Option<f64> {
        self.best
    }
}

/// Loss weights of `class_weight = "balanced"`: `w_k = n / (K · n_k)` over the `K` classes present in
/// `labels` (the training samples after oversampling); an absent class gets 1 (it never enters the loss, and
/// burn requires positive weights).
pub fn balanced_class_weights(labels: &[u8]) -> [f32; N_CLASSES] {
    let mut counts = [0usize; N_CLASSES];
    for &l in labels {
        if let Some(c) = counts.get_mut(usize::from(l)) {
            *c += 1;
        }
    }
    let present = counts.iter().filter(|&&c| c > 0).count().max(1);
    let n: usize = counts.iter().sum();
    counts.map(|c| if c == 0 { 1.0 } else { (n as f64 / (present * c) as f64) as f32 })
}

/// `f()`, its wall time added to `total`.
fn timed<T>(total: &mut std::time::Duration, f: impl FnOnce() -> T) -> T {
    let start = Instant::now();
    let out = f();
    *total += start.elapsed();
    out
}

/// What training produced: the selected network and its report.
#[derive(Debug)]
pub struct Trained {
    /// The selected network (on the autodiff device).
    pub net: DsaNet,
    /// Curves and selection.
    pub report: FitReport,
    /// With `also_max_test_over_steps`: the weights the authors' selection keeps from the same run (maximum
    /// test accuracy over steps) and their report, so both can be reported side by side.
    pub max_test: Option<(DsaNet, FitReport)>,
}

/// Trains a fresh network on `train`; `valid` drives `best_validation`, `test` drives `max_test_over_steps`.
/// `progress` hears of each epoch and of the fit's work ([`FitWork`]): each step and each scoring.
pub fn train(
    cfg: &DsaConfig,
    train: &TrainCases<'_>,
    valid: Option<&Prepared>,
    test: Option<&Prepared>,
    progress: &dyn FitProgress,
) -> Result<Trained> {
    dlc_models::config_ok(cfg, "dsa")?;
    if train.is_empty() {
        return Err(ModelError::Input("dsa_dlc: no training cases".into()));
    }
    let start = Instant::now();
    let device = Device::flex().autodiff();
    let mut net = DsaNet::new(cfg.variant, cfg.seed, &device);
    let (s, e) = (net.has_surround(), net.has_ego());
    let mut opt = HostAdam::new(cfg.adam_epsilon);
    let weights = match cfg.class_weight {
        ClassWeight::None => None,
        ClassWeight::Balanced => Some(balanced_class_weights(&train.labels).to_vec()),
    };
    let loss_fn = CrossEntropyLossConfig::new().with_weights(weights).init(&device);
    let metric = cfg.selection_metric();
    let mut best_valid = BestScore::new(metric);
    let mut rng = SplitMix64::new(cfg.seed ^ 0xA5A5_5A5A_0F0F_F0F0);
    let mut order: Vec<usize> = (0..train.len()).collect();

    let valid = valid.filter(|v| !v.is_empty());
    let test = test.filter(|t| !t.is_empty());
    let selection = match cfg.selection {
        Selection::BestValidation if valid.is_none() => Selection::LastEpoch,
        Selection::MaxTestOverSteps if test.is_none() => {
            return Err(ModelError::Config {
                key: "dsa.selection".into(),
                message: "max_test_over_steps needs the test split".into(),
            });
        }
        Selection::Imported => {
            return Err(ModelError::Config {
                key: "dsa.selection".into(),
                message: "\"imported\" marks predictions made outside dlc, not a way to train".into(),
            });
        }
        s => s,
    };

    // The companion tracker: the authors' selection observed in the same run (never drives `best`).
    let shadow_test = match (cfg.also_max_test_over_steps, selection) {
        (true, Selection::BestValidation | Selection::LastEpoch) => test,
        _ => None,
    };
    // The splits scored during training, assembled into inference tensors once (not at every evaluation).
    let valid_set = valid.map(|v| EvalSet::new(v, cfg.predict_batch));
    let test_set = match (selection, shadow_test) {
        (Selection::MaxTestOverSteps, _) => test,
        (_, t) => t,
    }
    .map(|t| EvalSet::new(t, cfg.predict_batch));
    let work = FitWork {
        valid_cases: valid_set.as_ref().map_or(0, |v| v.len() as u64),
        test_cases: test_set.as_ref().map_or(0, |t| t.len() as u64),
        eval_every_steps: cfg.eval_every_steps as u64,
        ..FitWork::new(train.len(), cfg.batch_size, cfg.epochs)
    };
    progress.planned(work.total());
    let mut curves = Vec::with_capacity(cfg.epochs);
    let mut best: Option<(f64, DsaNet, usize, Option<usize>)> = None;
    let mut shadow: Option<(f64, DsaNet, usize, Option<usize>)> = None;
    let mut step = 0usize;
    for epoch in 1..=cfg.epochs {
        let t0 = Instant::now();
        rng.shuffle(&mut order);
        let mut loss_sum = 0.0;
        let mut batches = 0usize;
        let mut scoring = std::time::Duration::ZERO;
        let chunks: Vec<&[usize]> = order.chunks(cfg.batch_size).collect();
        // With more than one thread, a helper thread assembles the batches one step ahead (a bounded
        // channel), so that assembly overlaps the step; a batch's content does not depend on which thread
        // builds it. A plain thread, not a rayon job: a worker waiting in `join` for a stolen job may run
        // another model's whole fit meanwhile (`dlc train` fits models side by side on the pool).
        net = std::thread::scope(|sc| -> Result<DsaNet> {
            let mut net = net;
            let build = |idx: &[usize]| train.batch(idx, s, e, &device);
            let ahead = (rayon::current_num_threads() > 1).then(|| {
                let (tx, rx) = std::sync::mpsc::sync_channel(PREFETCH_BATCHES);
                let chunks = &chunks;
                sc.spawn(move || {
                    for idx in chunks {
                        if tx.send(build(idx)).is_err() {
                            break;
                        }
                    }
                });
                rx
            });
            for idx in &chunks {
                let b = match &ahead {
                    Some(rx) => rx.recv().map_err(|_| ModelError::Fit {
                        model: crate::KIND.into(),
                        message: "the batch thread stopped early".into(),
                    })?,
                    None => build(idx),
                };
                let logits = net.forward(&b);
                let loss = loss_fn.forward(logits, b.targets.clone());
                let value = loss.clone().into_scalar::<f32>();
                let grads = GradientsParams::from_grads(loss.backward(), &net);
                loss_sum += value as f64;
                batches += 1;
                net = opt.step(cfg.learning_rate, net, grads)?;
                step += 1;
                progress.advance(1);
                if let Some(t) = &test_set
                    && step.is_multiple_of(cfg.eval_every_steps)
                {
                    let acc = timed(&mut scoring, || t.accuracy(&net.valid()))?;
                    progress.advance(work.scoring_units(t.len() as u64));
                    // Under the authors' selection the test split picks the model; otherwise it only
                    // tracks the companion.
                    let kept = if selection == Selection::MaxTestOverSteps { &mut best } else { &mut shadow };
                    if kept.as_ref().is_none_or(|(a, ..)| acc > *a) {
                        *kept = Some((acc, net.clone(), epoch, Some(step)));
                    }
                }
            }
            Ok(net)
        })?;
        let valid_metrics = match &valid_set {
            Some(v) => {
                let m = timed(&mut scoring, || v.metrics(&net.valid()))?;
                progress.advance(work.scoring_units(v.len() as u64));
                Some(m)
            }
            None => None,
        };
        let valid_accuracy = valid_metrics.as_ref().map(|m| m.accuracy);
        if let (Selection::BestValidation, Some(m)) = (selection, &valid_metrics)
            && best_valid.offer(m)
        {
            best = Some((m.accuracy, net.clone(), epoch, None));
        }
        let stats = EpochStats {
            epoch,
            epochs: cfg.epochs,
            train_loss: loss_sum / batches.max(1) as f64,
            valid_accuracy,
            max_test_accuracy: match (selection, &best, &shadow) {
                (Selection::MaxTestOverSteps, Some((a, ..)), _) => Some(*a),
                (_, _, Some((a, ..))) => Some(*a),
                _ => None,
            },
            seconds: t0.elapsed().as_secs_f64(),
            scoring_seconds: scoring.as_secs_f64(),
        };
        curves.push(stats.clone());
        progress.epoch(stats);
    }
    let selected_by = match (selection, best_valid.best()) {
        (Selection::BestValidation, Some(score)) => Some((metric, score)),
        _ => None,
    };
    let (net, selected_epoch, selected_step, reported) = match (selection, best) {
        (Selection::LastEpoch | Selection::Imported, _) | (_, None) => (net, cfg.epochs, None, None),
        (Selection::BestValidation, Some((a, n, ep, _))) => {
            (n, ep, None, Some(("validation".to_string(), a)))
        }
        (Selection::MaxTestOverSteps, Some((a, n, ep, st))) => (n, ep, st, Some(("test".to_string(), a))),
    };
    let seconds = start.elapsed().as_secs_f64();
    let max_test = shadow.map(|(a, n, ep, st)| {
        let r = FitReport {
            model: cfg.kind(),
            selection: Selection::MaxTestOverSteps,
            selected_epoch: ep,
            selected_step: st,
            reported_accuracy: Some(("test".to_string(), a)),
            selected_by: None,
            curves: curves.clone(),
            train_cases: train.len(),
            seconds,
        };
        (n, r)
    });
    let report = FitReport {
        model: cfg.kind(),
        selection,
        selected_epoch,
        selected_step,
        reported_accuracy: reported,
        selected_by,
        curves,
        train_cases: train.len(),
        seconds,
    };
    Ok(Trained { net, report, max_test })
}

#[cfg(test)]
mod tests {
    use dlc_core::metrics::Confusion;

    use super::*;

    /// Metrics of a constructed confusion matrix (rows real keep/left/right, columns predicted).
    fn scores(counts: [[u64; 3]; 3]) -> Metrics {
        Metrics::from_confusion(&Confusion { counts })
    }

    /// The epoch `BestScore` keeps over `epochs` (1-based), as the training loop offers them.
    fn selected(metric: SelectionMetric, epochs: &[Metrics]) -> usize {
        let mut best = BestScore::new(metric);
        let mut kept = 0;
        for (k, m) in epochs.iter().enumerate() {
            if best.offer(m) {
                kept = k + 1;
            }
        }
        kept
    }

    #[test]
    fn macro_f1_selection_picks_the_epoch_that_finds_lane_changes_where_accuracy_picks_always_keep() {
        // 990 keeps, 5 left, 5 right on validation.
        let epochs = [
            // Epoch 1: catches most lane changes at the cost of 20 false alarms: accuracy 0.978.
            scores([[970, 10, 10], [1, 4, 0], [1, 0, 4]]),
            // Epoch 2: always keep: accuracy 0.990, macro-F1 ≈ 0.33.
            scores([[990, 0, 0], [5, 0, 0], [5, 0, 0]]),
            // Epoch 3: in between: accuracy 0.985, one lane change found.
            scores([[984, 4, 2], [4, 1, 0], [5, 0, 0]]),
        ];
        assert!(epochs[1].accuracy > epochs[2].accuracy && epochs[2].accuracy > epochs[0].accuracy);
        assert!(epochs[0].macro_f1 > epochs[2].macro_f1 && epochs[2].macro_f1 > epochs[1].macro_f1);
        assert_eq!(selected(SelectionMetric::Accuracy, &epochs), 2);
        assert_eq!(selected(SelectionMetric::MacroF1, &epochs), 1);
        assert_eq!(selected(SelectionMetric::BalancedAccuracy, &epochs), 1);
    }

    #[test]
    fn ties_keep_the_earlier_epoch_and_a_number_beats_nan() {
        let m = scores([[8, 1, 1], [1, 1, 0], [0, 0, 2]]);
        assert_eq!(selected(SelectionMetric::MacroF1, &[m.clone(), m.clone()]), 1);
        let none = scores([[0; 3]; 3]);
        assert!(none.macro_f1.is_nan());
        assert_eq!(selected(SelectionMetric::MacroF1, &[none, m]), 2);
    }

    #[test]
    fn balanced_weights_are_inverse_frequency_over_present_classes() {
        let mut labels = vec![0u8; 90];
        labels.extend([1; 6]);
        labels.extend([2; 4]);
        let w = balanced_class_weights(&labels);
        let expect = [100.0 / 270.0, 100.0 / 18.0, 100.0 / 12.0];
        for k in 0..3 {
            assert!((w[k] - expect[k]).abs() < 1e-6, "class {k}: {} vs {}", w[k], expect[k]);
        }
        // Every class then carries the same total weight n / K.
        let totals = [90.0 * w[0], 6.0 * w[1], 4.0 * w[2]];
        assert!(totals.iter().all(|t| (t - 100.0 / 3.0).abs() < 1e-4), "{totals:?}");
        // Without right changes: K = 2 and the absent class gets 1.
        let w = balanced_class_weights(&[0, 0, 0, 1]);
        assert!((w[0] - 4.0 / 6.0).abs() < 1e-6 && (w[1] - 2.0).abs() < 1e-6 && w[2] == 1.0, "{w:?}");
    }
}
