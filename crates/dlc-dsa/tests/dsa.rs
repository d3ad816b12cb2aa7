#![allow(clippy::unwrap_used)]
//! Integration tests of the DSA-DLC network: learning, shapes, parameter counts, ablations, seeding,
//! save/load, selection labels and the work a fit reports for its ETA.

use std::cell::RefCell;

use dlc_dsa::{ClassWeight, DsaConfig, DsaModel, Variant};
use dlc_features::{DOP_LEN, dop_vehicle_range};
use dlc_models::*;

fn cfg(variant: Variant, epochs: usize, seed: u64) -> DsaConfig {
    DsaConfig { variant, epochs, seed, ..DsaConfig::default() }
}

/// Parameters of Conv2d(c_in → c_out, k×k) and Linear(i → o), with biases.
fn conv(c_in: usize, c_out: usize, k: usize) -> usize {
    c_in * c_out * k * k + c_out
}
fn lin(i: usize, o: usize) -> usize {
    i * o + o
}

#[test]
fn parameter_counts_by_hand() {
    let cnn1 = conv(7, 16, 4) + conv(16, 32, 5); // 1808 + 12832
    let cnn2 = conv(1, 16, 4) + conv(16, 8, 5); // 272 + 3208
    let fc = |input: usize| lin(input, 128) + lin(128, 32) + lin(32, 16) + lin(16, 3);
    let want = [
        (Variant::Full, cnn1 + cnn2 + fc(10 + 32 + 8)),
        (Variant::NoEgoDs, cnn1 + fc(10 + 32)),
        (Variant::NoSurroundDs, cnn2 + fc(10 + 8)),
        (Variant::NoDs, fc(10)),
    ];
    for (v, n) in want {
        assert_eq!(DsaModel::param_count_of(v), n, "{v:?}");
    }
    assert_eq!(want[0].1, 29_355);
    assert_eq!(want[1].1, 24_851);
    assert_eq!(want[2].1, 10_619);
    assert_eq!(want[3].1, 6_115);
}

#[test]
fn learns_a_separable_problem_and_reports_curves() {
    let data = lane_change_problem(960, 8, 11);
    let s = split(&data, SplitKind::Recording, 0.25, 1).unwrap();
    let (train, test) = (data.select(&s.train), data.select(&s.test));
    let v = split(&train, SplitKind::Recording, 0.2, 2).unwrap();
    let (tr, va) = (train.select(&v.train), train.select(&v.test));
    let mut m = DsaModel::new(cfg(Variant::Full, 3, 7));
    let seen = RefCell::new(Vec::new());
    let report = m
        .fit(FitData { train: Cases::all(&tr), valid: Some(&va), test: None }, &|e| seen.borrow_mut().push(e))
        .unwrap();
    assert_eq!(seen.borrow().len(), 3);
    assert_eq!(report.curves.len(), 3);
    assert_eq!(report.selection, Selection::BestValidation);
    assert!(report.curves.iter().all(|e| e.train_loss.is_finite() && e.valid_accuracy.is_some()));
    // Scoring the validation split after each epoch is timed, as part of the epoch.
    assert!(
        report.curves.iter().all(|e| e.scoring_seconds > 0.0 && e.scoring_seconds < e.seconds),
        "{report:?}"
    );
    // The default selection metric is macro-F1, recorded and named in the summary.
    let (metric, score) = report.selected_by.unwrap();
    assert_eq!(metric, SelectionMetric::MacroF1);
    assert!((0.0..=1.0).contains(&score), "{score}");
    assert!(report.summary().contains("best validation macro-F1"), "{}", report.summary());
    let probs = m.predict_proba(&test).unwrap();
    assert_eq!(probs.len(), test.len());
    assert!(probs.iter().all(|p| (p.iter().sum::<f32>() - 1.0).abs() < 1e-4));
    let acc = accuracy(&probs, &test.label);
    assert!(acc > 0.95, "test accuracy {acc}");
}

#[test]
fn same_seed_same_predictions_different_seed_different() {
    let data = lane_change_problem(160, 2, 3);
    let run = |seed| {
        let mut m = DsaModel::new(cfg(Variant::Full, 1, seed));
        m.fit(FitData::train(&data), &|_| {}).unwrap();
        m.predict_proba(&data).unwrap()
    };
    let a = run(5);
    assert_eq!(a, run(5));
    assert_ne!(a, run(6));
}

#[test]
fn balanced_class_weights_change_the_training() {
    let data = lane_change_problem(160, 2, 3);
    let counts = (0..3u8).map(|k| data.label.iter().filter(|&&l| l == k).count()).collect::<Vec<_>>();
    assert!(counts[0] != counts[1] || counts[1] != counts[2], "{counts:?}: balanced weights would all be 1");
    let run = |class_weight| {
        let mut m = DsaModel::new(DsaConfig { class_weight, ..cfg(Variant::Full, 1, 5) });
        m.fit(FitData::train(&data), &|_| {}).unwrap();
        m.predict_proba(&data).unwrap()
    };
    assert_ne!(run(ClassWeight::None), run(ClassWeight::Balanced));
}

#[test]
fn saved_model_reloads_to_identical_predictions() {
    let data = lane_change_problem(120, 2, 4);
    let dir = tempfile::tempdir().unwrap();
    for v in Variant::ALL {
        let mut m = DsaModel::new(cfg(v, 1, 1));
        m.fit(FitData::train(&data), &|_| {}).unwrap();
        let path = dir.path().join(v.name());
        m.save(&path).unwrap();
        let back = DsaModel::load(&path).unwrap();
        assert_eq!(back.kind(), m.kind());
        assert_eq!(back.param_count(), m.param_count());
        assert_eq!(back.predict_proba(&data).unwrap(), m.predict_proba(&data).unwrap(), "{v:?}");
        assert_eq!(back.fit_report().unwrap().curves.len(), 1);
    }
}

#[test]
fn ablations_do_not_read_the_removed_inputs() {
    let data = lane_change_problem(96, 2, 8);
    // (variant, vehicles whose DOP is scrambled: 0 = ego, 1..8 = surroundings)
    let cases: [(Variant, std::ops::Range<usize>); 3] =
        [(Variant::NoEgoDs, 0..1), (Variant::NoSurroundDs, 1..8), (Variant::NoDs, 0..8)];
    for (v, vehicles) in cases {
        let mut m = DsaModel::new(cfg(v, 1, 2));
        m.fit(FitData::train(&data), &|_| {}).unwrap();
        let mut other = data.clone();
        for i in 0..other.len() {
            for veh in vehicles.clone() {
                for (k, j) in dop_vehicle_range(veh).enumerate() {
                    other.dop[i * DOP_LEN + j] += 100.0 + k as f32;
                }
            }
        }
        assert_eq!(m.predict_proba(&data).unwrap(), m.predict_proba(&other).unwrap(), "{v:?}");
    }
    // the full model does read them
    let mut m = DsaModel::new(cfg(Variant::Full, 1, 2));
    m.fit(FitData::train(&data), &|_| {}).unwrap();
    let mut other = data.clone();
    for x in other.dop.iter_mut() {
        *x += 50.0;
    }
    assert_ne!(m.predict_proba(&data).unwrap(), m.predict_proba(&other).unwrap());
}

#[test]
fn max_test_over_steps_is_labelled() {
    let data = lane_change_problem(64, 2, 9);
    let mut c = cfg(Variant::NoDs, 2, 3);
    c.selection = Selection::MaxTestOverSteps;
    let mut m = DsaModel::new(c.clone());
    assert!(m.fit(FitData::train(&data), &|_| {}).is_err(), "needs the test split");
    let r = m.fit(FitData { train: Cases::all(&data), valid: None, test: Some(&data) }, &|_| {}).unwrap();
    assert_eq!(r.selection, Selection::MaxTestOverSteps);
    assert!(r.selected_step.is_some());
    assert_eq!(r.reported_accuracy.as_ref().unwrap().0, "test");
    assert!(r.summary().contains("max_test_over_steps"));
    // without a validation split, best_validation falls back to (and says) last_epoch
    let r = DsaModel::new(cfg(Variant::NoDs, 1, 3)).fit(FitData::train(&data), &|_| {}).unwrap();
    assert_eq!(r.selection, Selection::LastEpoch);
}

#[test]
fn max_test_companion_leaves_the_honest_model_untouched() {
    let data = lane_change_problem(240, 4, 12);
    let s = split(&data, SplitKind::Recording, 0.25, 1).unwrap();
    let (train, test) = (data.select(&s.train), data.select(&s.test));
    let v = split(&train, SplitKind::Recording, 0.34, 2).unwrap();
    let (tr, va) = (train.select(&v.train), train.select(&v.test));
    let fit = |also: bool| {
        let mut c = cfg(Variant::NoDs, 3, 5);
        c.also_max_test_over_steps = also;
        c.eval_every_steps = 3;
        let mut m = DsaModel::new(c);
        let r =
            m.fit(FitData { train: Cases::all(&tr), valid: Some(&va), test: Some(&test) }, &|_| {}).unwrap();
        (m, r)
    };
    let (plain, plain_report) = fit(false);
    let (tracked, tracked_report) = fit(true);
    assert!(plain.max_test_companion().is_none());
    // Scoring (validation each epoch, and the test split every 3 steps when tracked) is timed within the epoch.
    for r in [&plain_report, &tracked_report] {
        assert!(r.curves.iter().all(|e| e.scoring_seconds > 0.0 && e.scoring_seconds < e.seconds), "{r:?}");
    }
    // The honest selection is the same with or without the companion (the test split chose nothing).
    assert_eq!(plain.predict_proba(&test).unwrap(), tracked.predict_proba(&test).unwrap());
    assert_eq!(plain_report.selected_epoch, tracked_report.selected_epoch);
    assert_eq!(tracked_report.selection, Selection::BestValidation);
    let c = tracked.max_test_companion().unwrap();
    let cr = c.fit_report().unwrap();
    assert_eq!(cr.selection, Selection::MaxTestOverSteps);
    assert!(cr.selected_step.is_some_and(|st| st % 3 == 0));
    let (on, best) = cr.reported_accuracy.clone().unwrap();
    assert_eq!(on, "test");
    // Its reported accuracy is the test accuracy of the weights it kept.
    assert!((accuracy(&c.predict_proba(&test).unwrap(), &test.label) - best).abs() < 1e-9);
}

#[test]
fn bad_config_and_input_are_errors() {
    let data = lane_change_problem(16, 1, 1);
    assert!(DsaModel::new(cfg(Variant::Full, 0, 1)).fit(FitData::train(&data), &|_| {}).is_err());
    let mut bad = data.clone();
    bad.dop[3] = f32::NAN;
    assert!(DsaModel::new(cfg(Variant::Full, 1, 1)).fit(FitData::train(&bad), &|_| {}).is_err());
    assert!(DsaModel::new(cfg(Variant::Full, 1, 1)).predict_proba(&data).is_err());
}

/// `data` with true styles: the ego's and present neighbours' parameters drawn, NaN for absent neighbours.
fn with_styles(mut data: ModelInput, seed: u64) -> ModelInput {
    use dlc_features::{N_STYLES, STYLES_LEN};
    let mut rng = dlc_core::SplitMix64::new(seed);
    data.styles = Vec::with_capacity(data.len() * STYLES_LEN);
    for i in 0..data.len() {
        let mask = data.mask_of(i).to_vec();
        for v in 0..8 {
            let present = v == 0 || mask[v - 1] > 0.5;
            data.styles.extend((0..N_STYLES).map(|_| if present { rng.next_f64() as f32 } else { f32::NAN }));
        }
    }
    data
}

#[test]
fn the_oracle_reads_the_wider_factor_vector_and_is_refused_without_styles() {
    let cnn1 = conv(7, 16, 4) + conv(16, 32, 5);
    let cnn2 = conv(1, 16, 4) + conv(16, 8, 5);
    let fc = |input: usize| lin(input, 128) + lin(128, 32) + lin(32, 16) + lin(16, 3);
    // 10 factors + 7 presence flags + 8 vehicles × 11 style parameters.
    assert_eq!(Variant::Oracle.factor_width(), 105);
    assert_eq!(DsaModel::param_count_of(Variant::Oracle), cnn1 + cnn2 + fc(105 + 32 + 8));
    assert_eq!(dlc_dsa::std_width(Variant::Oracle), 105 + DOP_LEN);

    let plain = lane_change_problem(64, 2, 6);
    let mut m = DsaModel::new(cfg(Variant::Oracle, 1, 3));
    let err = m.fit(FitData::train(&plain), &|_| {}).unwrap_err().to_string();
    assert!(err.contains("dsa_dlc_oracle") && err.contains("true_styles = true"), "{err}");
    assert_eq!(m.kind(), "dsa_dlc_oracle");

    // One epoch on the styled cases; the styles change the predictions (the network reads them), and a
    // saved oracle reloads to the same predictions.
    let data = with_styles(plain.clone(), 1);
    data.validate().unwrap();
    assert!(data.has_styles() && data.styles.iter().any(|v| v.is_nan()), "some neighbours are absent");
    m.fit(FitData::train(&data), &|_| {}).unwrap();
    let p = m.predict_proba(&data).unwrap();
    assert!(p.iter().flatten().all(|v| v.is_finite()));
    assert_ne!(p, m.predict_proba(&with_styles(plain.clone(), 2)).unwrap());
    assert!(m.predict_proba(&plain).is_err(), "predicting without styles is refused too");
    let dir = tempfile::tempdir().unwrap();
    m.save(dir.path()).unwrap();
    assert_eq!(DsaModel::load(dir.path()).unwrap().predict_proba(&data).unwrap(), p);
    // The other variants ignore the styles: the same predictions with or without them.
    let mut full = DsaModel::new(cfg(Variant::Full, 1, 3));
    full.fit(FitData::train(&plain), &|_| {}).unwrap();
    assert_eq!(full.predict_proba(&plain).unwrap(), full.predict_proba(&data).unwrap());
}

/// Records a fit's planned work and what it reports done, in order.
#[derive(Default)]
struct Work {
    planned: RefCell<Vec<u64>>,
    /// (units advanced so far, epochs finished so far) at every call.
    events: RefCell<Vec<(u64, usize)>>,
}

impl FitProgress for Work {
    fn epoch(&self, _stats: EpochStats) {
        let mut ev = self.events.borrow_mut();
        let (done, epochs) = ev.last().copied().unwrap_or((0, 0));
        ev.push((done, epochs + 1));
    }
    fn planned(&self, units: u64) {
        assert!(self.events.borrow().is_empty(), "planned after work was reported");
        self.planned.borrow_mut().push(units);
    }
    fn advance(&self, units: u64) {
        let mut ev = self.events.borrow_mut();
        let (done, epochs) = ev.last().copied().unwrap_or((0, 0));
        ev.push((done + units, epochs));
    }
}

#[test]
fn a_fit_advances_exactly_the_work_it_planned_steps_and_scoring_included() {
    let data = lane_change_problem(200, 2, 12);
    let (train, rest) =
        (data.select(&(0..150).collect::<Vec<_>>()), data.select(&(150..200).collect::<Vec<_>>()));
    let c = DsaConfig {
        batch_size: 16,
        eval_every_steps: 4,
        also_max_test_over_steps: true,
        ..cfg(Variant::NoDs, 3, 4)
    };
    let work = Work::default();
    DsaModel::new(c.clone())
        .fit_observed(FitData { train: Cases::all(&train), valid: Some(&rest), test: Some(&rest) }, &work)
        .unwrap();
    // 150 cases at batch 16: 10 steps an epoch, 30 in all; the test split scored at steps 4, 8, …, 28.
    let expect = dlc_dsa::FitWork {
        valid_cases: 50,
        test_cases: 50,
        eval_every_steps: 4,
        ..dlc_dsa::FitWork::new(150, 16, 3)
    };
    assert_eq!((expect.steps(), expect.test_scorings()), (30, 7));
    let units = expect.scoring_units(50);
    assert!(units > 0, "scoring counts");
    assert_eq!(expect.total(), 30 + 3 * units + 7 * units);
    assert_eq!(*work.planned.borrow(), vec![expect.total()]);
    let events = work.events.borrow();
    assert_eq!(events.last().copied(), Some((expect.total(), 3)), "everything planned is done, no more");
    // Each epoch ends once its steps, its test scorings and its validation are counted.
    let at_epochs: Vec<u64> = events.windows(2).filter(|w| w[1].1 > w[0].1).map(|w| w[1].0).collect();
    let after = |epoch: u64| 10 * epoch + epoch * units + (10 * epoch / 4) * units;
    assert_eq!(at_epochs, vec![after(1), after(2), after(3)]);
    // The per-epoch callback of `fit` still sees every epoch.
    let seen = RefCell::new(0);
    DsaModel::new(c)
        .fit(FitData { train: Cases::all(&train), valid: Some(&rest), test: Some(&rest) }, &|_| {
            *seen.borrow_mut() += 1
        })
        .unwrap();
    assert_eq!(*seen.borrow(), 3);
}
