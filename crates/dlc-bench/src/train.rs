//! `dlc bench train`: DSA-DLC training throughput (samples/s) on burn's flex CPU backend versus PyTorch on the
//! CPU with the same architecture, optimiser, batch size, data and number of threads, at one or more batch
//! sizes; target ratio (burn / PyTorch) ≥ 3 at batch 16, the other batch sizes reported. Each
//! batch size runs `pairs` pairs (burn, then PyTorch) and prints the medians and the median of the per-pair
//! ratios. `project` also times the four DSA variants at batch 16, one after another and side by side on
//! rayon's pool (as `dlc train` fits its models), and projects the paper's protocol at highD scale (620 k
//! samples per epoch × 50 epochs × 4 variants; target ≤ 2 h on 2 cores).
//!
//! Both sides train on the same standardised synthetic cases (`dlc_models::lane_change_problem`), written
//! once to `<work>/train-bench/*.f32` for PyTorch. Timed: the epochs of the training loop only (shuffle, batch
//! gather, forward, loss, backward, Adam step); imports, data loading and initialisation are excluded.

use std::fmt;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use dlc_core::median;
use dlc_dsa::Variant;
use rayon::prelude::*;

use crate::{BenchError, Result, io};

/// Samples per epoch of the paper's protocol at highD scale: 706 k cases, lane changes ×16.
pub const PAPER_SAMPLES_PER_EPOCH: f64 = 620_000.0;
/// Epochs of the paper's protocol.
pub const PAPER_EPOCHS: f64 = 50.0;
/// Cases of the paper's protocol at highD scale (before oversampling).
pub const PAPER_CASES: f64 = 706_000.0;
/// Validation cases scored after every epoch (`experiments/simulated-full.toml`: 10 % of the 90 % training
/// side).
pub const PAPER_VALID_CASES: f64 = PAPER_CASES * 0.9 * 0.1;
/// Test cases scored every [`PAPER_EVAL_EVERY`] steps when the authors' selection is tracked (10 %).
pub const PAPER_TEST_CASES: f64 = PAPER_CASES * 0.1;
/// `eval_every_steps` of `experiments/simulated-full.toml`.
pub const PAPER_EVAL_EVERY: f64 = 1_000.0;
/// The projection's target: the four DSA variants in 2 h.
pub const PAPER_TARGET_S: f64 = 7_200.0;
/// Target ratio burn / PyTorch at batch 16.
pub const TARGET_RATIO_16: f64 = 3.0;

/// What to run.
#[derive(Debug, Clone)]
pub struct TrainBench {
    /// Synthetic training cases.
    pub samples: usize,
    /// Epochs per timed run.
    pub epochs: usize,
    /// Batch sizes, each timed against PyTorch.
    pub batches: Vec<usize>,
    /// Pairs (burn, PyTorch) per batch size; medians are printed.
    pub pairs: usize,
    /// Also time the four variants at batch 16 and project the paper's protocol.
    pub project: bool,
    /// Run PyTorch beside burn (false: burn only, nothing written for PyTorch).
    pub peers: bool,
}

/// One batch size: every pair's throughput.
#[derive(Debug, Clone)]
pub struct BatchRow {
    /// Batch size.
    pub batch_size: usize,
    /// burn samples/s, one per pair.
    pub burn_sps: Vec<f64>,
    /// PyTorch samples/s, one per pair.
    pub torch_sps: Vec<f64>,
    /// burn's final-epoch mean training loss (last pair).
    pub burn_loss: f64,
    /// PyTorch's final-epoch mean training loss (last pair).
    pub torch_loss: f64,
}

impl BatchRow {
    /// Median burn throughput.
    pub fn burn_median(&self) -> f64 {
        median(&self.burn_sps)
    }

    /// Median PyTorch throughput.
    pub fn torch_median(&self) -> f64 {
        median(&self.torch_sps)
    }

    /// Median of the per-pair ratios burn / PyTorch.
    pub fn ratio_median(&self) -> f64 {
        let r: Vec<f64> = self.burn_sps.iter().zip(&self.torch_sps).map(|(b, t)| b / t.max(1e-9)).collect();
        median(&r)
    }
}

/// One variant's training throughput at batch 16 and its share of the projected paper run.
#[derive(Debug, Clone)]
pub struct VariantRow {
    /// The variant.
    pub variant: Variant,
    /// Median samples/s.
    pub sps: f64,
    /// Median cases/s of the accuracy pass that scores a split during training.
    pub score_cps: f64,
}

impl VariantRow {
    /// Projected seconds of 50 epochs × 620 k samples.
    pub fn projected_s(&self) -> f64 {
        PAPER_SAMPLES_PER_EPOCH * PAPER_EPOCHS / self.sps.max(1e-9)
    }

    /// Projected seconds of scoring during those 50 epochs: the validation split after every epoch, and with
    /// `authors` also the test split every 1000 steps (batch 16).
    pub fn projected_scoring_s(&self, authors: bool) -> f64 {
        let evals = PAPER_SAMPLES_PER_EPOCH / 16.0 / PAPER_EVAL_EVERY;
        let per_epoch = PAPER_VALID_CASES + if authors { PAPER_TEST_CASES * evals } else { 0.0 };
        per_epoch * PAPER_EPOCHS / self.score_cps.max(1e-9)
    }
}

/// Result of the training benchmark.
#[derive(Debug, Clone)]
pub struct TrainBenchResult {
    /// Training cases.
    pub samples: usize,
    /// Epochs timed per run.
    pub epochs: usize,
    /// Threads (rayon's pool for burn-flex; `torch.set_num_threads` for PyTorch).
    pub threads: usize,
    /// Parameters of the full network (both sides).
    pub params: usize,
    /// PyTorch version.
    pub torch_version: String,
    /// One row per batch size.
    pub rows: Vec<BatchRow>,
    /// With `project`: the four variants at batch 16.
    pub variants: Vec<VariantRow>,
    /// With `project`: median wall seconds of the four variants fitted side by side on rayon's pool, as
    /// `dlc train` fits its models, for `samples × epochs` each.
    pub side_by_side_s: Option<f64>,
}

impl TrainBenchResult {
    /// Projected seconds of the paper's protocol for the four variants fitted side by side.
    pub fn side_by_side_projected_s(&self) -> Option<f64> {
        let per_run = (self.samples * self.epochs) as f64;
        self.side_by_side_s.map(|s| s * PAPER_SAMPLES_PER_EPOCH * PAPER_EPOCHS / per_run.max(1.0))
    }
}

impl fmt::Display for TrainBenchResult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let pairs = self.rows.first().map_or(0, |r| r.burn_sps.len());
        writeln!(
            f,
            "train benchmark: DSA-DLC full ({} parameters), {} samples × {} epochs, {} threads, medians of {pairs} pairs",
            self.params, self.samples, self.epochs, self.threads
        )?;
        writeln!(
            f,
            "  {:>5}  {:>16}  {:>16}  {:>8}  target",
            "batch",
            "burn 0.22 flex/s",
            format!("PyTorch {}/s", self.torch_version),
            "ratio"
        )?;
        for r in &self.rows {
            // (PyTorch's figure, the ratio, the target's verdict, PyTorch's final loss), or dashes without it.
            let (torch, ratio, target, torch_loss) = if r.torch_sps.is_empty() {
                ("–".into(), "–".into(), "no peer run (--no-peers)".into(), "–".into())
            } else {
                let target = if r.batch_size == 16 {
                    let ok = if r.ratio_median() >= TARGET_RATIO_16 { "met" } else { "missed" };
                    format!("≥ {TARGET_RATIO_16:.0} ({ok})")
                } else {
                    "reported".to_string()
                };
                let torch = format!("{:.0}", r.torch_median());
                (torch, format!("{:.2}", r.ratio_median()), target, format!("{:.4}", r.torch_loss))
            };
            writeln!(
                f,
                "  {:>5}  {:>16.0}  {torch:>16}  {ratio:>8}  {target}   (final loss burn {:.4}, PyTorch {torch_loss})",
                r.batch_size,
                r.burn_median(),
                r.burn_loss,
            )?;
        }
        if !self.variants.is_empty() {
            writeln!(
                f,
                "  projection of the paper's protocol at highD scale: {PAPER_SAMPLES_PER_EPOCH:.0} samples/epoch \
                 (706 k cases, lane changes ×16) × {PAPER_EPOCHS:.0} epochs per variant, batch 16, {} threads, \
                 training steps (scoring below)",
                self.threads
            )?;
            let mut total = 0.0;
            for v in &self.variants {
                total += v.projected_s();
                writeln!(
                    f,
                    "    {:<15} {:>8.0} samples/s  →  {:>6.2} h   (scoring {:>7.0} cases/s)",
                    v.variant.name(),
                    v.sps,
                    v.projected_s() / 3600.0,
                    v.score_cps
                )?;
            }
            let ok = if total <= PAPER_TARGET_S { "met" } else { "missed" };
            writeln!(
                f,
                "    all four, one after another  {:>6.2} h  (target ≤ {:.0} h: {ok}; the full net would need ≈ {:.0} samples/s)",
                total / 3600.0,
                PAPER_TARGET_S / 3600.0,
                self.variants.first().map_or(f64::NAN, |v| {
                    // The full net's required speed if the others keep their measured cost relative to it.
                    v.sps * total / PAPER_TARGET_S
                })
            )?;
            if let Some(p) = self.side_by_side_projected_s() {
                let ok = if p <= PAPER_TARGET_S { "met" } else { "missed" };
                writeln!(
                    f,
                    "    all four side by side on the pool (as dlc train fits them)  {:>6.2} h  (target ≤ {:.0} h: {ok})",
                    p / 3600.0,
                    PAPER_TARGET_S / 3600.0
                )?;
            }
            let scoring = |authors| self.variants.iter().map(|v| v.projected_scoring_s(authors)).sum::<f64>();
            writeln!(
                f,
                "  scoring inside training, four variants one after another: validation ({PAPER_VALID_CASES:.0} \
                 cases) after every epoch {:.2} h; with the authors' selection tracked (test, {PAPER_TEST_CASES:.0} \
                 cases, every {PAPER_EVAL_EVERY:.0} steps) {:.2} h",
                scoring(false) / 3600.0,
                scoring(true) / 3600.0
            )?;
        }
        Ok(())
    }
}

/// The PyTorch peers' shared part (put before their scripts): `load(name, shape)`, a float32 file of the
/// folder `d` the script sets, and `DSA`, the full network in PyTorch.
pub const TORCH_DSA: &str = r#"
import os
import torch
from torch import nn
def load(name, shape):
    with open(os.path.join(d, name), "rb") as f:
        b = bytearray(f.read())
    return torch.frombuffer(b, dtype=torch.float32).reshape(shape)
class DSA(nn.Module):
    def __init__(self):
        super().__init__()
        self.cnn1 = nn.Sequential(nn.Conv2d(7, 16, 4, padding=1), nn.ReLU(), nn.MaxPool2d(2),
                                  nn.Conv2d(16, 32, 5, padding=2), nn.ReLU(), nn.MaxPool2d(2), nn.Flatten())
        self.cnn2 = nn.Sequential(nn.Conv2d(1, 16, 4, padding=1), nn.ReLU(), nn.MaxPool2d(2),
                                  nn.Conv2d(16, 8, 5, padding=2), nn.ReLU(), nn.MaxPool2d(2), nn.Flatten())
        self.fc = nn.Sequential(nn.Linear(50, 128), nn.ReLU(), nn.Linear(128, 32), nn.ReLU(),
                                nn.Linear(32, 16), nn.ReLU(), nn.Linear(16, 3))
    def forward(self, f, s, e):
        return self.fc(torch.cat([f, self.cnn1(s), self.cnn2(e)], 1))
"#;

/// The PyTorch side (after [`TORCH_DSA`]): `python bench.py DIR EPOCHS BATCH THREADS SEED`; prints
/// `seconds final_loss version`.
pub const TORCH_TRAIN: &str = r#"
import sys, time
d, epochs, bs, threads, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
torch.set_num_threads(threads)
torch.manual_seed(seed)
n = int(open(os.path.join(d, "n.txt")).read())
factors = load("factors.f32", (n, 10))
surround = load("surround.f32", (n, 7, 7, 8))
ego = load("ego.f32", (n, 1, 7, 8))
labels = load("labels.f32", (n,)).long()
model = DSA()
opt = torch.optim.Adam(model.parameters(), lr=1e-3)
loss_fn = nn.CrossEntropyLoss()
g = torch.Generator().manual_seed(seed)
t = time.perf_counter()
last = 0.0
for epoch in range(epochs):
    perm = torch.randperm(n, generator=g)
    total, batches = 0.0, 0
    for i in range(0, n, bs):
        idx = perm[i:i + bs]
        opt.zero_grad()
        loss = loss_fn(model(factors[idx], surround[idx], ego[idx]), labels[idx])
        loss.backward()
        opt.step()
        total += loss.item()
        batches += 1
    last = total / max(batches, 1)
dt = time.perf_counter() - t
print(dt, last, torch.__version__)
"#;

/// Writes `v` as little-endian f32 (the PyTorch peers' input files).
pub(crate) fn write_f32(path: &Path, v: &[f32]) -> Result<()> {
    let mut b = Vec::with_capacity(v.len() * 4);
    for x in v {
        b.extend_from_slice(&x.to_le_bytes());
    }
    std::fs::write(path, b).map_err(io(format!("write {}", path.display())))
}

fn model_err(e: dlc_models::ModelError) -> BenchError {
    BenchError::Command { what: "burn training".into(), detail: e.to_string() }
}

/// Trains `variant` on the cases of `data` (standardised with `st`) for `epochs` epochs at `batch_size`;
/// returns (samples/s, final loss).
fn burn_run(
    (data, st): (&dlc_models::ModelInput, &dlc_models::Standardizer),
    variant: Variant,
    epochs: usize,
    batch_size: usize,
) -> Result<(f64, f64)> {
    let cfg = dlc_dsa::DsaConfig {
        variant,
        epochs,
        batch_size,
        selection: dlc_models::Selection::LastEpoch,
        ..dlc_dsa::DsaConfig::default()
    };
    let train = dlc_dsa::TrainCases::new(dlc_models::Cases::all(data), st, variant).map_err(model_err)?;
    let start = Instant::now();
    let trained = dlc_dsa::train(&cfg, &train, None, None, &()).map_err(model_err)?;
    let s = start.elapsed().as_secs_f64();
    let loss = trained.report.curves.last().map(|e| e.train_loss).unwrap_or(f64::NAN);
    Ok(((train.len() * epochs) as f64 / s.max(1e-9), loss))
}

/// Median cases/s over `pairs` accuracy passes of `variant` over `prepared` as training scores a split;
/// untrained weights (the cost does not depend on them).
fn score_run(prepared: &dlc_dsa::Prepared, variant: Variant, pairs: usize) -> Result<f64> {
    let cfg = dlc_dsa::DsaConfig::default();
    let net = dlc_dsa::DsaNet::new(variant, cfg.seed, &burn::tensor::Device::flex());
    let set = dlc_dsa::EvalSet::new(prepared, cfg.predict_batch);
    let mut cps = Vec::new();
    for _ in 0..pairs {
        let start = Instant::now();
        set.accuracy(&net).map_err(model_err)?;
        cps.push(prepared.len() as f64 / start.elapsed().as_secs_f64().max(1e-9));
    }
    Ok(median(&cps))
}

/// Runs the benchmark (PyTorch installed into `<work>/venv` when missing).
pub fn run(work: &Path, b: &TrainBench) -> Result<TrainBenchResult> {
    let samples = b.samples.max(16);
    let epochs = b.epochs.max(1);
    let pairs = b.pairs.max(1);
    let threads = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let data = dlc_models::lane_change_problem(samples, 8, 1);
    let st = dlc_dsa::fit_standardizer(&data, Variant::Full).map_err(model_err)?;
    let prepared = dlc_dsa::Prepared::new(&data, &st, Variant::Full).map_err(model_err)?;
    let params = dlc_dsa::DsaModel::param_count_of(Variant::Full);

    let dir = work.join("train-bench");
    let script = dir.join("torch_train.py");
    let py = if b.batches.is_empty() || !b.peers {
        None
    } else {
        std::fs::create_dir_all(&dir).map_err(io(format!("create {}", dir.display())))?;
        write_f32(&dir.join("factors.f32"), &prepared.factors)?;
        write_f32(&dir.join("surround.f32"), &prepared.surround)?;
        write_f32(&dir.join("ego.f32"), &prepared.ego)?;
        let labels: Vec<f32> = prepared.labels.iter().map(|&l| l as f32).collect();
        write_f32(&dir.join("labels.f32"), &labels)?;
        std::fs::write(dir.join("n.txt"), samples.to_string()).map_err(io("write n.txt"))?;
        std::fs::write(&script, format!("{TORCH_DSA}{TORCH_TRAIN}")).map_err(io("write torch_train.py"))?;
        Some(crate::peers::python_with(work, &["torch"])?)
    };

    let mut torch_version = String::from("?");
    let mut rows = Vec::new();
    for &batch_size in &b.batches {
        let batch_size = batch_size.max(1);
        let mut row = BatchRow {
            batch_size,
            burn_sps: Vec::new(),
            torch_sps: Vec::new(),
            burn_loss: f64::NAN,
            torch_loss: f64::NAN,
        };
        for _ in 0..pairs {
            let (sps, loss) = burn_run((&data, &st), Variant::Full, epochs, batch_size)?;
            row.burn_sps.push(sps);
            row.burn_loss = loss;
            let Some(py) = &py else { continue };
            let (torch_s, torch_loss, version) = torch_run(py, &script, &dir, epochs, batch_size, threads)?;
            row.torch_sps.push((samples * epochs) as f64 / torch_s.max(1e-9));
            row.torch_loss = torch_loss;
            torch_version = version;
        }
        rows.push(row);
    }
    let mut variants = Vec::new();
    if b.project {
        for variant in Variant::ALL {
            let mut sps = Vec::new();
            for _ in 0..pairs {
                sps.push(burn_run((&data, &st), variant, epochs, 16)?.0);
            }
            variants.push(VariantRow {
                variant,
                sps: median(&sps),
                score_cps: score_run(&prepared, variant, pairs)?,
            });
        }
    }
    let side_by_side_s = if b.project {
        let mut walls = Vec::new();
        for _ in 0..pairs {
            let start = Instant::now();
            let runs: Vec<Result<(f64, f64)>> =
                Variant::ALL.par_iter().map(|&v| burn_run((&data, &st), v, epochs, 16)).collect();
            walls.push(start.elapsed().as_secs_f64());
            for r in runs {
                r?;
            }
        }
        Some(median(&walls))
    } else {
        None
    };
    Ok(TrainBenchResult { samples, epochs, threads, params, torch_version, rows, variants, side_by_side_s })
}

/// One PyTorch run: (seconds, final loss, version).
fn torch_run(
    py: &Path,
    script: &Path,
    dir: &Path,
    epochs: usize,
    batch_size: usize,
    threads: usize,
) -> Result<(f64, f64, String)> {
    let mut cmd = Command::new(py);
    cmd.arg(script)
        .arg(dir)
        .arg(epochs.to_string())
        .arg(batch_size.to_string())
        .arg(threads.to_string())
        .arg("42");
    let out = crate::measure::run("pytorch training", cmd)?;
    let mut it = out.stdout.split_whitespace();
    let parse = |s: Option<&str>| s.and_then(|s| s.parse::<f64>().ok());
    match (parse(it.next()), parse(it.next())) {
        (Some(a), Some(b)) => Ok((a, b, it.next().unwrap_or("?").to_string())),
        _ => Err(BenchError::Command {
            what: "pytorch training".into(),
            detail: format!("unexpected output: {}", out.stdout.trim()),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn medians_and_pair_ratios() {
        // The ratio is the median of per-pair ratios, not the ratio of medians.
        let r = BatchRow {
            batch_size: 16,
            burn_sps: vec![10.0, 30.0, 20.0],
            torch_sps: vec![1.0, 30.0, 10.0],
            burn_loss: 0.0,
            torch_loss: 0.0,
        };
        assert_eq!(r.ratio_median(), 2.0);
        assert_eq!(r.burn_median() / r.torch_median(), 2.0);
        let r = BatchRow { torch_sps: vec![1.0, 15.0, 40.0], ..r };
        assert_eq!(r.ratio_median(), 2.0);
        assert!((r.burn_median() / r.torch_median() - 4.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn projection_is_samples_times_epochs_over_speed() {
        let v = VariantRow { variant: Variant::Full, sps: 10_000.0, score_cps: 63_540.0 };
        assert!((v.projected_s() - 3_100.0).abs() < 1e-9);
        // Validation only: 63 540 cases × 50 epochs at 63 540 cases/s.
        assert!((v.projected_scoring_s(false) - 50.0).abs() < 1e-9);
        // Plus 70 600 test cases 38.75 times an epoch (620 k samples / 16 / 1000 steps).
        let want = 50.0 * (63_540.0 + 70_600.0 * 38.75) / 63_540.0;
        assert!((v.projected_scoring_s(true) - want).abs() < 1e-6, "{}", v.projected_scoring_s(true));
    }
}
