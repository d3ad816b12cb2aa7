//! Progress bars (indicatif), all switched off by `--quiet` or when stderr is not a terminal.

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A byte-count progress bar.
pub fn bytes(total: u64, quiet: bool, msg: &str) -> ProgressBar {
    let pb = ProgressBar::with_draw_target(Some(total), target(quiet));
    pb.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {bytes}/{total_bytes} {bytes_per_sec} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_message(msg.to_string());
    pb
}

/// A count progress bar.
pub fn count(total: u64, quiet: bool, msg: &str) -> ProgressBar {
    let pb = ProgressBar::with_draw_target(Some(total), target(quiet));
    pb.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_message(msg.to_string());
    pb
}

fn target(quiet: bool) -> ProgressDrawTarget {
    if quiet { ProgressDrawTarget::hidden() } else { ProgressDrawTarget::stderr() }
}

/// One progress display over the stages of `dlc run`: an overall "stage k/n" bar with each stage's own bar
/// beneath it; messages print above the bars.
pub struct Stages {
    multi: MultiProgress,
    overall: ProgressBar,
    quiet: bool,
}

impl Stages {
    /// A display for `n` stages (hidden with `quiet`).
    pub fn new(n: u64, quiet: bool) -> Self {
        let multi = MultiProgress::with_draw_target(target(quiet));
        let overall = multi.add(ProgressBar::new(n));
        overall.set_style(
            ProgressStyle::with_template("stage {pos}/{len} {msg} [{elapsed_precise}]")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Self { multi, overall, quiet }
    }

    /// Moves on to the stage `name`.
    pub fn next(&self, name: &str) {
        if self.overall.message().is_empty() {
            self.overall.set_position(0);
        } else {
            self.overall.inc(1);
        }
        self.overall.set_message(name.to_string());
    }

    /// A count bar for the current stage.
    pub fn count(&self, total: u64, msg: &str) -> ProgressBar {
        self.multi.add(count(total, self.quiet, msg))
    }

    /// A byte bar for the current stage.
    pub fn bytes(&self, total: u64, msg: &str) -> ProgressBar {
        self.multi.add(bytes(total, self.quiet, msg))
    }

    /// Prints a line above the bars (stdout when quiet, so output stays the same).
    pub fn println(&self, line: impl AsRef<str>) {
        if self.quiet || self.multi.is_hidden() {
            println!("{}", line.as_ref());
        } else {
            let _ = self.multi.println(line.as_ref());
        }
    }

    /// Runs `f` with the bars hidden (for work that prints or draws its own bars).
    pub fn suspend<T>(&self, f: impl FnOnce() -> T) -> T {
        self.multi.suspend(f)
    }

    /// Removes the bars.
    pub fn finish(&self) {
        self.overall.finish_and_clear();
        let _ = self.multi.clear();
    }
}

/// Training progress: one epoch bar per iterative model while it fits (models fit side by side, so several
/// bars at once; hidden with `quiet`), the split on stderr.
pub struct TrainBars {
    quiet: bool,
    multi: MultiProgress,
    bars: std::sync::Mutex<Vec<(String, ProgressBar)>>,
}

impl TrainBars {
    /// Bars for one training or evaluation run.
    pub fn new(quiet: bool) -> Self {
        Self {
            quiet,
            multi: MultiProgress::with_draw_target(target(quiet)),
            bars: std::sync::Mutex::new(Vec::new()),
        }
    }

    fn with_bar(&self, name: &str, f: impl FnOnce(&ProgressBar)) {
        if let Ok(bars) = self.bars.lock()
            && let Some((_, pb)) = bars.iter().find(|(n, _)| n == name)
        {
            f(pb);
        }
    }
}

impl dlc_train::Progress for TrainBars {
    fn split(&self, s: &dlc_models::SplitSummary, oversampled: usize) {
        if !self.quiet {
            eprintln!(
                "split {}: {} train cases ({oversampled} after ×{} lane-change oversampling), {} validation, {} test",
                s.kind, s.train, s.oversample_lc, s.validation, s.test
            );
        }
    }

    fn model_started(&self, name: &str, epochs: Option<usize>) {
        // Only iterative models get a visible bar; `MultiProgress::add` would give a hidden bar its own target.
        let pb = match epochs {
            Some(n) if !self.quiet => self.multi.add(count(n as u64, false, name)),
            _ => ProgressBar::hidden(),
        };
        if let Ok(mut bars) = self.bars.lock() {
            bars.push((name.to_string(), pb));
        }
    }

    fn epoch(&self, name: &str, e: &dlc_models::EpochStats) {
        self.with_bar(name, |pb| {
            pb.set_position(e.epoch as u64);
            pb.set_message(format!(
                "{name} loss {:.4} valid acc {:.3}",
                e.train_loss,
                e.valid_accuracy.unwrap_or(f64::NAN)
            ));
        });
    }

    fn model_finished(&self, name: &str) {
        if let Ok(mut bars) = self.bars.lock()
            && let Some(i) = bars.iter().position(|(n, _)| n == name)
        {
            bars.remove(i).1.finish_and_clear();
        }
    }
}
