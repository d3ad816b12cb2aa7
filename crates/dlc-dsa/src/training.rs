//! The training loop: Adam on cross-entropy, seeded shuffling, per-epoch curves and model selection
//! (best validation epoch, last epoch, or the authors' `max_test_over_steps`).

use std::time::Instant;

use burn::module::Module;
use burn::nn::loss::CrossEntropyLossConfig;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::Device;
use dlc_models::{EpochStats, FitReport, ModelError, Result, Selection, SplitMix64};

use crate::DsaConfig;
use crate::data::{Prepared, batch};
use crate::inference::accuracy;
use crate::model::DsaNet;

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
pub fn train(
    cfg: &DsaConfig,
    train: &Prepared,
    valid: Option<&Prepared>,
    test: Option<&Prepared>,
    progress: &dyn Fn(EpochStats),
) -> Result<Trained> {
    dlc_models::config_ok(cfg, "dsa")?;
    if train.is_empty() {
        return Err(ModelError::Input("dsa_dlc: no training cases".into()));
    }
    let start = Instant::now();
    let device = Device::flex().autodiff();
    let eval_device = device.clone().without_autodiff();
    let mut net = DsaNet::new(cfg.variant, cfg.seed, &device);
    let (s, e) = (net.has_surround(), net.has_ego());
    let mut opt = AdamConfig::new().with_epsilon(cfg.adam_epsilon).init();
    let loss_fn = CrossEntropyLossConfig::new().init(&device);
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
        s => s,
    };

    // The companion tracker: the authors' selection observed in the same run (never drives `best`).
    let shadow_test = match (cfg.also_max_test_over_steps, selection) {
        (true, Selection::BestValidation | Selection::LastEpoch) => test,
        _ => None,
    };
    let mut curves = Vec::with_capacity(cfg.epochs);
    let mut best: Option<(f64, DsaNet, usize, Option<usize>)> = None;
    let mut shadow: Option<(f64, DsaNet, usize, Option<usize>)> = None;
    let mut step = 0usize;
    for epoch in 1..=cfg.epochs {
        let t0 = Instant::now();
        rng.shuffle(&mut order);
        let mut loss_sum = 0.0;
        let mut batches = 0usize;
        for idx in order.chunks(cfg.batch_size) {
            let b = batch(train, idx, s, e, &device);
            let logits = net.forward(&b);
            let loss = loss_fn.forward(logits, b.targets.clone());
            loss_sum += loss.clone().into_scalar::<f32>() as f64;
            batches += 1;
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = opt.step(cfg.learning_rate, net, grads);
            step += 1;
            if let (Selection::MaxTestOverSteps, Some(t)) = (selection, test)
                && step.is_multiple_of(cfg.eval_every_steps)
            {
                let acc = accuracy(&net.valid(), t, cfg.predict_batch, &eval_device)?;
                if best.as_ref().is_none_or(|(a, ..)| acc > *a) {
                    best = Some((acc, net.clone(), epoch, Some(step)));
                }
            }
            if let Some(t) = shadow_test
                && step.is_multiple_of(cfg.eval_every_steps)
            {
                let acc = accuracy(&net.valid(), t, cfg.predict_batch, &eval_device)?;
                if shadow.as_ref().is_none_or(|(a, ..)| acc > *a) {
                    shadow = Some((acc, net.clone(), epoch, Some(step)));
                }
            }
        }
        let valid_accuracy = match valid {
            Some(v) => Some(accuracy(&net.valid(), v, cfg.predict_batch, &eval_device)?),
            None => None,
        };
        if let (Selection::BestValidation, Some(a)) = (selection, valid_accuracy)
            && best.as_ref().is_none_or(|(b, ..)| a > *b)
        {
            best = Some((a, net.clone(), epoch, None));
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
        };
        curves.push(stats.clone());
        progress(stats);
    }
    let (net, selected_epoch, selected_step, reported) = match (selection, best) {
        (Selection::LastEpoch, _) | (_, None) => (net, cfg.epochs, None, None),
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
        curves,
        train_cases: train.len(),
        seconds,
    };
    Ok(Trained { net, report, max_test })
}
