//! Progress bars (indicatif), all switched off by `--quiet` or when stderr is not a terminal: the bars of
//! the single-stage commands, and [`Bars`], which draws training's progress and a whole run's [`Observer`]
//! events.

use dlc_experiment::{Counter, Observer, Units};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A progress bar of `total` units labelled `msg`.
fn bar(total: u64, units: Units, quiet: bool, msg: &str) -> ProgressBar {
    let template = match units {
        Units::Bytes => "{msg} [{bar:40}] {bytes}/{total_bytes} {bytes_per_sec} eta {eta}",
        Units::Items => "{msg} [{bar:40}] {pos}/{len} eta {eta}",
    };
    let pb = ProgressBar::with_draw_target(Some(total), target(quiet));
    pb.set_style(
        ProgressStyle::with_template(template)
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_message(msg.to_string());
    pb
}

fn target(quiet: bool) -> ProgressDrawTarget {
    if quiet { ProgressDrawTarget::hidden() } else { ProgressDrawTarget::stderr() }
}

/// A stage's counter: a bar beneath the stage bar, cleared when the work is done.
struct StageBar(ProgressBar);

impl Counter for StageBar {
    fn advance(&self, n: u64) {
        self.0.inc(n);
    }
}

impl Drop for StageBar {
    fn drop(&mut self) {
        self.0.finish_and_clear();
    }
}

/// The bar of one fitting model: by epochs, or by its planned work (steps and scoring) once it plans it.
struct FitBar {
    name: String,
    bar: ProgressBar,
    epochs: Option<usize>,
    by_work: bool,
}

/// One display: for `dlc run`, an overall "stage k/n" bar with each stage's bars beneath it; while models
/// fit, one bar per iterative model (several at once, as they fit side by side) over all its steps and
/// scoring, with the ETA of the whole fit, and the split on stderr. Messages print above the bars (on stdout when quiet, so output stays the same); `--explain`
/// lines only when asked for.
pub struct Bars {
    multi: MultiProgress,
    overall: Option<ProgressBar>,
    quiet: bool,
    explain: bool,
    fits: std::sync::Mutex<Vec<FitBar>>,
}

impl Bars {
    /// Bars without a stage bar (the single-stage commands).
    pub fn new(quiet: bool) -> Self {
        let multi = MultiProgress::with_draw_target(target(quiet));
        Self { multi, overall: None, quiet, explain: false, fits: Default::default() }
    }

    /// A run of `stages` stages, printing explain lines when `explain`.
    pub fn run(stages: u64, quiet: bool, explain: bool) -> Self {
        let mut bars = Self::new(quiet);
        let overall = bars.multi.add(ProgressBar::new(stages));
        overall.set_style(
            ProgressStyle::with_template("stage {pos}/{len} {msg} [{elapsed_precise}]")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bars.overall = Some(overall);
        bars.explain = explain;
        bars
    }

    /// Runs `f` on the bar of the fitting model `name`, if it has one.
    fn with_fit(&self, name: &str, f: impl FnOnce(&mut FitBar)) {
        if let Ok(mut fits) = self.fits.lock()
            && let Some(fit) = fits.iter_mut().find(|b| b.name == name)
        {
            f(fit);
        }
    }

    fn println(&self, line: &str) {
        if self.quiet || self.multi.is_hidden() {
            println!("{line}");
        } else {
            let _ = self.multi.println(line);
        }
    }
}

impl Observer for Bars {
    fn stage_started(&self, name: &str) {
        if let Some(o) = &self.overall {
            if o.message().is_empty() {
                o.set_position(0)
            } else {
                o.inc(1)
            }
            o.set_message(name.to_string());
        }
    }

    fn counter(&self, name: &str, total: u64, units: Units) -> Box<dyn Counter + '_> {
        Box::new(StageBar(self.multi.add(bar(total, units, self.quiet, name))))
    }

    fn message(&self, line: &str) {
        self.println(line);
    }

    fn explain(&self, stage: &str, line: &str) {
        if self.explain {
            self.println(&format!("explain {stage}: {line}"));
        }
    }

    fn trained(&self, _stage: &str, models: &[dlc_models::ModelSummary]) {
        self.multi.suspend(|| print!("{}", dlc_train::ModelTable(models)));
    }

    fn waiting(&self, message: &str) {
        self.multi.suspend(|| eprintln!("{message}"));
    }

    fn finished(&self) {
        if let Some(o) = &self.overall {
            o.finish_and_clear();
        }
        let _ = self.multi.clear();
    }
}

impl dlc_train::Progress for Bars {
    fn split(&self, s: &dlc_models::SplitSummary, oversampled: usize) {
        if !self.quiet {
            self.multi.suspend(|| {
                eprintln!(
                    "split {}: {} train cases ({oversampled} after ×{} lane-change oversampling), {} validation, {} test",
                    s.kind, s.train, s.oversample_lc, s.validation, s.test
                )
            });
        }
    }

    fn model_started(&self, name: &str, epochs: Option<usize>) {
        // Only iterative models get a visible bar; `MultiProgress::add` would give a hidden bar its own target.
        let bar = match epochs {
            Some(n) if !self.quiet => self.multi.add(bar(n as u64, Units::Items, false, name)),
            _ => ProgressBar::hidden(),
        };
        if let Ok(mut fits) = self.fits.lock() {
            fits.push(FitBar { name: name.to_string(), bar, epochs, by_work: false });
        }
    }

    fn planned(&self, name: &str, units: u64) {
        self.with_fit(name, |f| {
            f.by_work = true;
            f.bar.set_style(
                ProgressStyle::with_template("{msg} [{bar:40}] {percent:>3}% eta {eta}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            f.bar.reset();
            f.bar.set_length(units);
            f.bar.set_message(format!("{name} epoch 1/{}", f.epochs.unwrap_or(1)));
        });
    }

    fn advance(&self, name: &str, units: u64) {
        self.with_fit(name, |f| f.bar.inc(units));
    }

    fn epoch(&self, name: &str, e: &dlc_models::EpochStats) {
        self.with_fit(name, |f| {
            let scores =
                format!("loss {:.4} valid acc {:.3}", e.train_loss, e.valid_accuracy.unwrap_or(f64::NAN));
            if f.by_work {
                f.bar.set_message(format!("{name} epoch {}/{} done: {scores}", e.epoch, e.epochs));
            } else {
                f.bar.set_position(e.epoch as u64);
                f.bar.set_message(format!("{name} {scores}"));
            }
        });
    }

    fn model_finished(&self, name: &str) {
        if let Ok(mut fits) = self.fits.lock()
            && let Some(i) = fits.iter().position(|f| f.name == name)
        {
            fits.remove(i).bar.finish_and_clear();
        }
    }
}
