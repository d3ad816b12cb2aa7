//! Inference: class probabilities through the plain-f32 forward pass ([`crate::host`]), for every score
//! (predictions, validation, the test split tracked during training), and [`EvalSet`], a split scored
//! repeatedly during training. The burn forward on the plain (non-autodiff) device,
//! [`predict_proba_burn`], stays as the reference the host path is tested and benchmarked against.

use burn::tensor::Device;
use burn::tensor::activation::softmax;
use dlc_core::N_CLASSES;
use dlc_core::metrics::Metrics;
use dlc_models::{ModelError, Result, argmax3};

use crate::data::{Batch, Prepared, batch};
use crate::host::HostNet;
use crate::model::DsaNet;

/// A split for the repeated scoring during training, `chunk` cases per parallel job; each batch is
/// unfolded when it is scored (into buffers reused per thread), so nothing is kept between scorings.
#[derive(Debug, Clone)]
pub struct EvalSet<'a> {
    p: &'a Prepared,
    chunk: usize,
}

impl<'a> EvalSet<'a> {
    /// The cases of `p` in order, `chunk` at a time.
    pub fn new(p: &'a Prepared, chunk: usize) -> EvalSet<'a> {
        EvalSet { p, chunk: chunk.max(1) }
    }

    /// Number of cases.
    pub fn len(&self) -> usize {
        self.p.len()
    }

    /// True without cases.
    pub fn is_empty(&self) -> bool {
        self.p.is_empty()
    }

    /// Probabilities `[keep, left, right]` for every case, in order.
    pub fn predict_proba(&self, net: &DsaNet) -> Result<Vec<[f32; N_CLASSES]>> {
        predict_proba(net, self.p, self.chunk)
    }

    /// Confusion-based metrics of `net` (argmax predictions against the labels).
    pub fn metrics(&self, net: &DsaNet) -> Result<Metrics> {
        let pred: Vec<u8> = self.predict_proba(net)?.iter().map(argmax3).collect();
        Metrics::from_labels(&self.p.labels, &pred).map_err(|e| ModelError::Fit {
            model: crate::KIND.into(),
            message: format!("validation metrics: {e}"),
        })
    }

    /// Accuracy of `net` (0 without cases).
    pub fn accuracy(&self, net: &DsaNet) -> Result<f64> {
        if self.is_empty() {
            return Ok(0.0);
        }
        let probs = self.predict_proba(net)?;
        let ok = probs.iter().zip(&self.p.labels).filter(|(q, l)| argmax3(q) == **l).count();
        Ok(ok as f64 / self.len() as f64)
    }
}

/// Probabilities `[keep, left, right]` for every case of `p`, `chunk` cases per parallel job, through the
/// host forward pass.
pub fn predict_proba(net: &DsaNet, p: &Prepared, chunk: usize) -> Result<Vec<[f32; N_CLASSES]>> {
    HostNet::new(net)?.predict_proba(p, chunk)
}

/// Appends the probabilities of batch `b` to `out`.
fn push_proba(net: &DsaNet, b: &Batch, out: &mut Vec<[f32; N_CLASSES]>) -> Result<()> {
    let probs = softmax(net.forward(b), 1);
    let v = probs.into_data().try_to_vec::<f32>().map_err(|e| ModelError::Fit {
        model: crate::KIND.into(),
        message: format!("read probabilities: {e:?}"),
    })?;
    out.extend(v.chunks_exact(N_CLASSES).map(|c| [c[0], c[1], c[2]]));
    Ok(())
}

/// The reference: probabilities through burn's forward on `device`, `chunk` cases at a time (each batch of
/// tensors built just before it is used).
pub fn predict_proba_burn(
    net: &DsaNet,
    p: &Prepared,
    chunk: usize,
    device: &Device,
) -> Result<Vec<[f32; N_CLASSES]>> {
    let (s, e) = (net.has_surround(), net.has_ego());
    let mut out = Vec::with_capacity(p.len());
    let all: Vec<usize> = (0..p.len()).collect();
    for idx in all.chunks(chunk.max(1)) {
        push_proba(net, &batch(p, idx, s, e, device), &mut out)?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::Variant;
    use crate::data::{EGO_LEN, SURROUND_LEN};
    use burn::module::Module;
    use dlc_core::SplitMix64;

    /// The largest absolute difference between two sets of probabilities.
    fn max_diff(a: &[[f32; N_CLASSES]], b: &[[f32; N_CLASSES]]) -> f32 {
        assert_eq!(a.len(), b.len());
        a.iter().zip(b).flat_map(|(x, y)| x.iter().zip(y).map(|(u, v)| (u - v).abs())).fold(0.0, f32::max)
    }

    /// `n` cases of uniform values in ±2 laid out for `variant`, labels cycling through the classes.
    fn random_cases(variant: Variant, n: usize, seed: u64) -> Prepared {
        let mut rng = SplitMix64::new(seed);
        let mut draw =
            |len: usize| (0..len).map(|_| (rng.next_f64() * 4.0 - 2.0) as f32).collect::<Vec<f32>>();
        let fw = variant.factor_width();
        Prepared {
            factor_width: fw,
            factors: draw(n * fw),
            surround: draw(n * SURROUND_LEN),
            ego: draw(n * EGO_LEN),
            labels: (0..n).map(|i| (i % 3) as u8).collect(),
        }
    }

    #[test]
    fn the_host_forward_gives_burns_probabilities_for_every_variant() {
        let device = Device::flex();
        // 203 cases in jobs of 100: whole tiles, a short tile and a short last job.
        let n = 203;
        for (k, variant) in Variant::ALL.into_iter().chain([Variant::Oracle]).enumerate() {
            let p = random_cases(variant, n, 40 + k as u64);
            // Weights three times the initial bounds: logits far enough apart that the probabilities
            // spread, so a wrong layout cannot hide behind outputs near 1/3.
            let net = DsaNet::new(variant, 7 + k as u64, &device);
            let w: Vec<f32> = net.weights().unwrap().iter().map(|v| v * 3.0).collect();
            let net = net.with_weights(&w, &device).unwrap();
            let want = predict_proba_burn(&net, &p, 100, &device).unwrap();
            let got = predict_proba(&net, &p, 100).unwrap();
            let d = max_diff(&got, &want);
            assert!(d <= 1e-6, "{variant:?}: host differs from burn by {d}");
            let spread = got.iter().flatten().fold(0.0f32, |m, &v| m.max(v));
            assert!(spread > 0.6, "{variant:?}: probabilities too flat to test the layout ({spread})");
            for q in &got {
                assert!((q.iter().sum::<f32>() - 1.0).abs() < 1e-5, "{variant:?}: {q:?}");
            }
            // A case's probabilities do not depend on the job or tile it is scored in.
            for chunk in [1, 64, 1024] {
                assert_eq!(predict_proba(&net, &p, chunk).unwrap(), got, "{variant:?} in jobs of {chunk}");
            }
        }
    }

    #[test]
    fn a_trained_net_scores_the_same_on_the_host_as_in_burn() {
        let data = dlc_models::lane_change_problem(240, 2, 9);
        let st = crate::fit_standardizer(&data, Variant::Full).unwrap();
        let p = Prepared::new(&data, &st, Variant::Full).unwrap();
        let cfg = crate::DsaConfig {
            epochs: 3,
            batch_size: 16,
            selection: dlc_models::Selection::LastEpoch,
            ..crate::DsaConfig::default()
        };
        let train = crate::TrainCases::new(dlc_models::Cases::all(&data), &st, Variant::Full).unwrap();
        let trained = crate::train(&cfg, &train, None, None, &()).unwrap();
        let net = trained.net.valid();
        let device = Device::flex();
        let want = predict_proba_burn(&net, &p, 1024, &device).unwrap();
        let got = predict_proba(&net, &p, 1024).unwrap();
        let d = max_diff(&got, &want);
        assert!(d <= 1e-6, "trained net: host differs from burn by {d}");
        // Training moved the weights away from the initial ones: the comparison is not of a fresh net.
        let fresh = predict_proba(&DsaNet::new(Variant::Full, cfg.seed, &device), &p, 1024).unwrap();
        assert!(max_diff(&got, &fresh) > 1e-3);
    }

    #[test]
    fn eval_set_scores_every_case_like_the_predictions() {
        let data = dlc_models::lane_change_problem(103, 2, 5);
        let st = crate::fit_standardizer(&data, Variant::Full).unwrap();
        let p = Prepared::new(&data, &st, Variant::Full).unwrap();
        let net = DsaNet::new(Variant::Full, 3, &Device::flex());
        let set = EvalSet::new(&p, 10);
        assert_eq!(set.len(), 103);
        let probs = predict_proba(&net, &p, 10).unwrap();
        assert_eq!(probs.len(), 103);
        assert_eq!(set.predict_proba(&net).unwrap(), probs);
        let pred: Vec<u8> = probs.iter().map(argmax3).collect();
        let want = Metrics::from_labels(&p.labels, &pred).unwrap();
        let got = set.metrics(&net).unwrap();
        assert_eq!(got.confusion, want.confusion);
        assert_eq!(set.accuracy(&net).unwrap(), want.accuracy);
    }

    #[test]
    fn cases_of_another_width_are_refused() {
        let net = DsaNet::new(Variant::Full, 1, &Device::flex());
        let mut p = random_cases(Variant::Oracle, 5, 1);
        assert!(matches!(predict_proba(&net, &p, 8), Err(ModelError::Input(_))));
        p = random_cases(Variant::Full, 5, 1);
        p.surround.truncate(4 * SURROUND_LEN);
        assert!(matches!(predict_proba(&net, &p, 8), Err(ModelError::Input(_))));
    }
}
