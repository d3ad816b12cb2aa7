//! `dlc bench train`: DSA-DLC training throughput (samples/s at batch 16) on burn's flex CPU backend versus
//! PyTorch on the CPU with the same architecture, optimiser, batch size, data and number of threads; target
//! ratio (burn / PyTorch) ≥ 1.0.
//!
//! Both sides train on the same standardised synthetic cases (`dlc_models::synthetic`), written once to
//! `<work>/train-bench/*.f32` for PyTorch. Timed: the epochs of the training loop only (shuffle, batch
//! gather, forward, loss, backward, Adam step); imports, data loading and initialisation are excluded.

use std::fmt;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use crate::{BenchError, Result, io};

/// Result of the training benchmark.
#[derive(Debug, Clone)]
pub struct TrainBenchResult {
    /// Training cases.
    pub samples: usize,
    /// Epochs timed.
    pub epochs: usize,
    /// Batch size.
    pub batch_size: usize,
    /// Threads (rayon's pool for burn-flex; `torch.set_num_threads` for PyTorch).
    pub threads: usize,
    /// Parameters of the network (both sides).
    pub params: usize,
    /// burn seconds.
    pub burn_s: f64,
    /// burn samples per second.
    pub burn_sps: f64,
    /// PyTorch seconds.
    pub torch_s: f64,
    /// PyTorch samples per second.
    pub torch_sps: f64,
    /// PyTorch version.
    pub torch_version: String,
    /// burn's final-epoch mean training loss.
    pub burn_loss: f64,
    /// PyTorch's final-epoch mean training loss.
    pub torch_loss: f64,
}

impl TrainBenchResult {
    /// burn throughput / PyTorch throughput.
    pub fn ratio(&self) -> f64 {
        self.burn_sps / self.torch_sps
    }
}

impl fmt::Display for TrainBenchResult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "train benchmark: DSA-DLC ({} parameters), {} samples × {} epochs, batch {}, {} threads",
            self.params, self.samples, self.epochs, self.batch_size, self.threads
        )?;
        writeln!(
            f,
            "  burn 0.22 flex:  {:>8.2} s  {:>10.0} samples/s  (final loss {:.4})",
            self.burn_s, self.burn_sps, self.burn_loss
        )?;
        writeln!(
            f,
            "  PyTorch {:<8} {:>8.2} s  {:>10.0} samples/s  (final loss {:.4})",
            self.torch_version, self.torch_s, self.torch_sps, self.torch_loss
        )?;
        writeln!(f, "  ratio burn/PyTorch: {:.2} (target ≥ 1.0)", self.ratio())
    }
}

/// The PyTorch side: `python bench.py DIR EPOCHS BATCH THREADS SEED`; prints `seconds final_loss version`.
pub const TORCH_TRAIN: &str = r#"
import sys, time, os
import torch
from torch import nn
d, epochs, bs, threads, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
torch.set_num_threads(threads)
torch.manual_seed(seed)
def load(name, shape):
    with open(os.path.join(d, name), "rb") as f:
        b = bytearray(f.read())
    return torch.frombuffer(b, dtype=torch.float32).reshape(shape)
n = int(open(os.path.join(d, "n.txt")).read())
factors = load("factors.f32", (n, 10))
surround = load("surround.f32", (n, 7, 7, 8))
ego = load("ego.f32", (n, 1, 7, 8))
labels = load("labels.f32", (n,)).long()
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

fn write_f32(path: &Path, v: &[f32]) -> Result<()> {
    let mut b = Vec::with_capacity(v.len() * 4);
    for x in v {
        b.extend_from_slice(&x.to_le_bytes());
    }
    std::fs::write(path, b).map_err(io(format!("write {}", path.display())))
}

fn model_err(e: dlc_models::ModelError) -> BenchError {
    BenchError::Command { what: "burn training".into(), detail: e.to_string() }
}

/// Runs the benchmark with `samples` synthetic cases for `epochs` epochs (PyTorch installed into
/// `<work>/venv` when missing).
pub fn run(work: &Path, samples: usize, epochs: usize) -> Result<TrainBenchResult> {
    let samples = samples.max(16);
    let epochs = epochs.max(1);
    let batch_size = 16;
    let threads = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let data = dlc_models::synthetic::lane_change_problem(samples, 8, 1);
    let st = dlc_dsa::fit_standardizer(&data);
    let prepared = dlc_dsa::Prepared::new(&data, &st);

    let cfg = dlc_dsa::DsaConfig {
        epochs,
        batch_size,
        selection: dlc_models::Selection::LastEpoch,
        ..dlc_dsa::DsaConfig::default()
    };
    let start = Instant::now();
    let trained = dlc_dsa::training::train(&cfg, &prepared, None, None, &|_| {}).map_err(model_err)?;
    let burn_s = start.elapsed().as_secs_f64();
    let burn_loss = trained.report.curves.last().map(|e| e.train_loss).unwrap_or(f64::NAN);
    let params = dlc_dsa::DsaModel::param_count_of(dlc_dsa::Variant::Full);

    let dir = work.join("train-bench");
    std::fs::create_dir_all(&dir).map_err(io(format!("create {}", dir.display())))?;
    write_f32(&dir.join("factors.f32"), &prepared.factors)?;
    write_f32(&dir.join("surround.f32"), &prepared.surround)?;
    write_f32(&dir.join("ego.f32"), &prepared.ego)?;
    let labels: Vec<f32> = prepared.labels.iter().map(|&l| l as f32).collect();
    write_f32(&dir.join("labels.f32"), &labels)?;
    std::fs::write(dir.join("n.txt"), samples.to_string()).map_err(io("write n.txt"))?;
    let script = dir.join("torch_train.py");
    std::fs::write(&script, TORCH_TRAIN).map_err(io("write torch_train.py"))?;

    let py = crate::peers::python_with(work, &["torch"])?;
    let mut cmd = Command::new(py);
    cmd.arg(&script)
        .arg(&dir)
        .arg(epochs.to_string())
        .arg(batch_size.to_string())
        .arg(threads.to_string())
        .arg("42");
    let out = crate::measure::run("pytorch training", cmd)?;
    let mut it = out.stdout.split_whitespace();
    let parse = |s: Option<&str>| s.and_then(|s| s.parse::<f64>().ok());
    let (torch_s, torch_loss) = match (parse(it.next()), parse(it.next())) {
        (Some(a), Some(b)) => (a, b),
        _ => {
            return Err(BenchError::Command {
                what: "pytorch training".into(),
                detail: format!("unexpected output: {}", out.stdout.trim()),
            });
        }
    };
    let torch_version = it.next().unwrap_or("?").to_string();
    let n = (samples * epochs) as f64;
    Ok(TrainBenchResult {
        samples,
        epochs,
        batch_size,
        threads,
        params,
        burn_s,
        burn_sps: n / burn_s.max(1e-9),
        torch_s,
        torch_sps: n / torch_s.max(1e-9),
        torch_version,
        burn_loss,
        torch_loss,
    })
}
