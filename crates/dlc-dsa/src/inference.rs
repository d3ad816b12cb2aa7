//! Inference: class probabilities in batches on the plain (non-autodiff) device.

use burn::tensor::Device;
use burn::tensor::activation::softmax;
use dlc_core::metrics::Metrics;
use dlc_models::{ModelError, N_CLASSES, Result, argmax3};

use crate::data::{Prepared, batch};
use crate::model::DsaNet;

/// Probabilities `[keep, left, right]` for every case of `p`, `chunk` cases at a time.
pub fn predict_proba(
    net: &DsaNet,
    p: &Prepared,
    chunk: usize,
    device: &Device,
) -> Result<Vec<[f32; N_CLASSES]>> {
    let (s, e) = (net.has_surround(), net.has_ego());
    let mut out = Vec::with_capacity(p.len());
    let all: Vec<usize> = (0..p.len()).collect();
    for idx in all.chunks(chunk.max(1)) {
        let b = batch(p, idx, s, e, device);
        let probs = softmax(net.forward(&b), 1);
        let v = probs.into_data().try_to_vec::<f32>().map_err(|e| ModelError::Fit {
            model: crate::KIND.into(),
            message: format!("read probabilities: {e:?}"),
        })?;
        out.extend(v.chunks_exact(N_CLASSES).map(|c| [c[0], c[1], c[2]]));
    }
    Ok(out)
}

/// Confusion-based metrics of `net` on `p` (argmax predictions against the labels).
pub fn metrics(net: &DsaNet, p: &Prepared, chunk: usize, device: &Device) -> Result<Metrics> {
    let pred: Vec<u8> = predict_proba(net, p, chunk, device)?.iter().map(argmax3).collect();
    Metrics::from_labels(&p.labels, &pred).map_err(|e| ModelError::Fit {
        model: crate::KIND.into(),
        message: format!("validation metrics: {e}"),
    })
}

/// Accuracy of `net` on `p`.
pub fn accuracy(net: &DsaNet, p: &Prepared, chunk: usize, device: &Device) -> Result<f64> {
    if p.is_empty() {
        return Ok(0.0);
    }
    let probs = predict_proba(net, p, chunk, device)?;
    let ok = probs.iter().zip(&p.labels).filter(|(q, l)| argmax3(q) == **l).count();
    Ok(ok as f64 / p.len() as f64)
}
