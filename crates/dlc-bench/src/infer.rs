//! `dlc bench infer`: DSA-DLC scoring throughput (cases/s) of the full network in one run, side by side:
//! the host forward pass dlc scores with ([`dlc_dsa::HostNet`]), burn's forward on the plain device (the
//! reference, [`dlc_dsa::predict_proba_burn`]) and PyTorch's `torch.no_grad()` inference of the same net
//! with the same weights on the same cases, all at the same batch and number of threads; target ≥ 250 k
//! cases/s for the host path. Each side scores every case `pairs` times after one warm-up pass; medians are
//! printed, with the largest difference of each side's probabilities from the host path's.
//!
//! The cases are standardised synthetic ones (`dlc_models::lane_change_problem`), written with the weights
//! to `<work>/infer-bench/*.f32` for PyTorch. Timed: the scoring passes only (softmax included); imports,
//! data loading and the weights' extraction are excluded.

use std::fmt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use dlc_core::{N_CLASSES, median};
use dlc_dsa::Variant;

use crate::train::write_f32;
use crate::{BenchError, Result, io};

/// Target cases/s of the host path for the full network.
pub const TARGET_CPS: f64 = 250_000.0;

/// What to run.
#[derive(Debug, Clone)]
pub struct InferBench {
    /// Synthetic cases scored per pass.
    pub cases: usize,
    /// Cases per batch (all three sides).
    pub batch: usize,
    /// Timed passes per side (after one warm-up pass); medians are printed.
    pub pairs: usize,
    /// Run PyTorch beside dlc (false: dlc's two paths only, nothing written for PyTorch).
    pub peers: bool,
    /// A Python that imports torch (default: `<work>/venv`, created and pip-installed when missing).
    pub python: Option<PathBuf>,
}

/// Result of the inference benchmark.
#[derive(Debug, Clone)]
pub struct InferBenchResult {
    /// Cases per pass.
    pub cases: usize,
    /// Batch.
    pub batch: usize,
    /// Threads (rayon's pool for dlc; `torch.set_num_threads` for PyTorch).
    pub threads: usize,
    /// Parameters of the full network.
    pub params: usize,
    /// PyTorch version ("–" without the peer).
    pub torch_version: String,
    /// Host path cases/s, one per pass.
    pub host_cps: Vec<f64>,
    /// burn path cases/s, one per pass.
    pub burn_cps: Vec<f64>,
    /// PyTorch cases/s, one per pass (empty without the peer).
    pub torch_cps: Vec<f64>,
    /// Largest absolute difference of burn's probabilities from the host path's.
    pub burn_diff: f32,
    /// Largest absolute difference of PyTorch's probabilities from the host path's.
    pub torch_diff: Option<f32>,
}

impl fmt::Display for InferBenchResult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "infer benchmark: DSA-DLC full ({} parameters), {} cases per pass, batch {}, {} threads, medians of {} passes",
            self.params,
            self.cases,
            self.batch,
            self.threads,
            self.host_cps.len()
        )?;
        let host = median(&self.host_cps);
        let ok = if host >= TARGET_CPS { "met" } else { "missed" };
        writeln!(f, "  {:<34} {:>10}  {:>8}  max |Δp| from dlc", "path", "cases/s", "vs dlc")?;
        writeln!(
            f,
            "  {:<34} {host:>10.0}  {:>8}  –   (target ≥ {TARGET_CPS:.0}: {ok})",
            "dlc host f32 (gemm)", "1.00"
        )?;
        let burn = median(&self.burn_cps);
        writeln!(
            f,
            "  {:<34} {burn:>10.0}  {:>8.2}  {:.1e}",
            "burn 0.22 flex, no autodiff",
            burn / host.max(1e-9),
            self.burn_diff
        )?;
        match self.torch_diff {
            Some(d) if !self.torch_cps.is_empty() => {
                let torch = median(&self.torch_cps);
                writeln!(
                    f,
                    "  {:<34} {torch:>10.0}  {:>8.2}  {d:.1e}",
                    format!("PyTorch {} no_grad", self.torch_version),
                    torch / host.max(1e-9)
                )?;
            }
            _ => writeln!(f, "  {:<34} {:>10}  {:>8}  no peer run (--no-peers)", "PyTorch", "–", "–")?,
        }
        Ok(())
    }
}

/// The PyTorch side (after [`crate::train::TORCH_DSA`]): `python infer.py DIR BATCH THREADS PASSES`; loads
/// the cases and the weights (dlc's order: each layer's weight then bias; Linear weights transposed from
/// burn's `[in, out]`), scores every case `1 + PASSES` times under `torch.no_grad()`, writes the last pass's
/// probabilities to `probs.f32` and prints the version, then each timed pass's seconds.
pub const TORCH_INFER: &str = r#"
import sys, time, struct
d, bs, threads, passes = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
torch.set_num_threads(threads)
n = int(open(os.path.join(d, "n.txt")).read())
factors = load("factors.f32", (n, 10))
surround = load("surround.f32", (n, 7, 7, 8))
ego = load("ego.f32", (n, 1, 7, 8))
model = DSA().eval()
w = load("weights.f32", (-1,))
at = 0
with torch.no_grad():
    for layer in [model.cnn1[0], model.cnn1[3], model.cnn2[0], model.cnn2[3]] + [model.fc[i] for i in (0, 2, 4, 6)]:
        for p, linear in ((layer.weight, isinstance(layer, nn.Linear)), (layer.bias, False)):
            shape = tuple(reversed(p.shape)) if linear else tuple(p.shape)
            k = p.numel()
            v = w[at:at + k].reshape(shape)
            p.copy_(v.t() if linear else v)
            at += k
    assert at == w.numel(), (at, w.numel())
    def score():
        return torch.cat([torch.softmax(model(factors[i:i + bs], surround[i:i + bs], ego[i:i + bs]), 1)
                          for i in range(0, n, bs)])
    probs = score()
    times = []
    for _ in range(passes):
        t = time.perf_counter()
        probs = score()
        times.append(time.perf_counter() - t)
with open(os.path.join(d, "probs.f32"), "wb") as f:
    f.write(struct.pack("<%df" % probs.numel(), *probs.flatten().tolist()))
print(torch.__version__)
print(*times)
"#;

fn model_err(e: dlc_models::ModelError) -> BenchError {
    BenchError::Command { what: "dlc scoring".into(), detail: e.to_string() }
}

/// The largest absolute difference between two sets of probabilities (infinite when the counts differ).
fn max_diff(a: &[[f32; N_CLASSES]], b: &[[f32; N_CLASSES]]) -> f32 {
    if a.len() != b.len() {
        return f32::INFINITY;
    }
    a.iter().zip(b).flat_map(|(x, y)| x.iter().zip(y).map(|(u, v)| (u - v).abs())).fold(0.0, f32::max)
}

/// Cases/s of `passes` timed runs of `score` over `cases` cases, after one warm-up run; the last result.
fn timed<T>(cases: usize, passes: usize, score: impl Fn() -> Result<T>) -> Result<(Vec<f64>, T)> {
    let mut last = score()?;
    let mut cps = Vec::with_capacity(passes);
    for _ in 0..passes {
        let start = Instant::now();
        last = score()?;
        cps.push(cases as f64 / start.elapsed().as_secs_f64().max(1e-9));
    }
    Ok((cps, last))
}

/// Runs the benchmark.
pub fn run(work: &Path, b: &InferBench) -> Result<InferBenchResult> {
    let (cases, batch, passes) = (b.cases.max(1), b.batch.max(1), b.pairs.max(1));
    let threads = rayon::current_num_threads();
    let data = dlc_models::lane_change_problem(cases, 8, 1);
    let st = dlc_dsa::fit_standardizer(&data, Variant::Full).map_err(model_err)?;
    let prepared = dlc_dsa::Prepared::new(&data, &st, Variant::Full).map_err(model_err)?;
    let device = burn::tensor::Device::flex();
    let net = dlc_dsa::DsaNet::new(Variant::Full, dlc_dsa::DsaConfig::default().seed, &device);
    let host_net = dlc_dsa::HostNet::new(&net).map_err(model_err)?;

    let (host_cps, host) =
        timed(cases, passes, || host_net.predict_proba(&prepared, batch).map_err(model_err))?;
    let (burn_cps, burn) = timed(cases, passes, || {
        dlc_dsa::predict_proba_burn(&net, &prepared, batch, &device).map_err(model_err)
    })?;

    let (mut torch_cps, mut torch_version, mut torch_diff) = (Vec::new(), "–".to_string(), None);
    if b.peers {
        let dir = work.join("infer-bench");
        std::fs::create_dir_all(&dir).map_err(io(format!("create {}", dir.display())))?;
        write_f32(&dir.join("factors.f32"), &prepared.factors)?;
        write_f32(&dir.join("surround.f32"), &prepared.surround)?;
        write_f32(&dir.join("ego.f32"), &prepared.ego)?;
        write_f32(&dir.join("weights.f32"), &net.weights().map_err(model_err)?)?;
        std::fs::write(dir.join("n.txt"), cases.to_string()).map_err(io("write n.txt"))?;
        let script = dir.join("torch_infer.py");
        std::fs::write(&script, format!("{}{TORCH_INFER}", crate::train::TORCH_DSA))
            .map_err(io("write torch_infer.py"))?;
        let py = match &b.python {
            Some(p) => p.clone(),
            None => crate::peers::python_with(work, &["torch"])?,
        };
        let mut cmd = Command::new(py);
        cmd.arg(&script).arg(&dir).arg(batch.to_string()).arg(threads.to_string()).arg(passes.to_string());
        let out = crate::measure::run("pytorch inference", cmd)?;
        let mut lines = out.stdout.lines();
        torch_version = lines.next().unwrap_or("?").trim().to_string();
        let secs: Vec<f64> =
            lines.next().unwrap_or("").split_whitespace().filter_map(|s| s.parse::<f64>().ok()).collect();
        if secs.len() != passes {
            return Err(BenchError::Command {
                what: "pytorch inference".into(),
                detail: format!("unexpected output: {}", out.stdout.trim()),
            });
        }
        torch_cps = secs.iter().map(|s| cases as f64 / s.max(1e-9)).collect();
        let raw = std::fs::read(dir.join("probs.f32")).map_err(io("read probs.f32"))?;
        let probs: Vec<[f32; N_CLASSES]> = raw
            .chunks_exact(4 * N_CLASSES)
            .map(|c| {
                std::array::from_fn(|k| {
                    f32::from_le_bytes([c[4 * k], c[4 * k + 1], c[4 * k + 2], c[4 * k + 3]])
                })
            })
            .collect();
        torch_diff = Some(max_diff(&probs, &host));
    }
    Ok(InferBenchResult {
        cases,
        batch,
        threads,
        params: dlc_dsa::DsaModel::param_count_of(Variant::Full),
        torch_version,
        host_cps,
        burn_cps,
        torch_cps,
        burn_diff: max_diff(&burn, &host),
        torch_diff,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differences_are_the_largest_over_every_probability() {
        let a = [[0.2, 0.3, 0.5], [1.0, 0.0, 0.0]];
        let b = [[0.2, 0.35, 0.45], [0.9, 0.0, 0.1]];
        assert!((max_diff(&a, &b) - 0.1).abs() < 1e-6);
        assert_eq!(max_diff(&a, &a), 0.0);
        assert_eq!(max_diff(&a, &b[..1]), f32::INFINITY);
    }

    #[test]
    fn the_table_names_the_target_and_the_missing_peer() {
        let r = InferBenchResult {
            cases: 100,
            batch: 10,
            threads: 2,
            params: 1,
            torch_version: "–".into(),
            host_cps: vec![300_000.0, 200_000.0, 260_000.0],
            burn_cps: vec![65_000.0; 3],
            torch_cps: Vec::new(),
            burn_diff: 1e-7,
            torch_diff: None,
        };
        let s = r.to_string();
        assert!(s.contains("260000") && s.contains("met"), "{s}");
        assert!(s.contains("0.25"), "burn / host ratio: {s}");
        assert!(s.contains("no peer run"), "{s}");
        let s = InferBenchResult { host_cps: vec![200_000.0], ..r }.to_string();
        assert!(s.contains("missed"), "{s}");
    }
}
