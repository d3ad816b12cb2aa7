//! The planned work of one fit in units of optimiser steps, the scoring between them included, so that a
//! progress bar over the whole fit (every epoch) moves at an even pace and its ETA holds.

/// How many cases the scoring path (forward only, at `predict_batch`) gets through in the time a training
/// step spends on one case (forward, backward and the optimiser's update at `batch_size`): the ratio of the
/// two throughputs on the full network, rounded. It only weighs the ETA; the results do not depend on it.
pub const SCORED_PER_TRAINED_CASE: u64 = 15;

/// What one fit will do: its steps, and the cases it scores after each epoch (validation) and every
/// `eval_every_steps` steps (the tracked test split).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FitWork {
    /// Optimiser steps per epoch (the last batch may be short).
    pub steps_per_epoch: u64,
    /// Epochs.
    pub epochs: u64,
    /// Training cases per step.
    pub batch_size: u64,
    /// Validation cases scored after each epoch (0 without validation).
    pub valid_cases: u64,
    /// Test cases scored every `eval_every_steps` steps (0 without tracking).
    pub test_cases: u64,
    /// Steps between two scorings of the test split (counted over the whole fit, not per epoch).
    pub eval_every_steps: u64,
}

impl FitWork {
    /// The work of `epochs` epochs over `train_cases` cases in batches of `batch_size`.
    pub fn new(train_cases: usize, batch_size: usize, epochs: usize) -> Self {
        let batch_size = batch_size.max(1) as u64;
        FitWork {
            steps_per_epoch: (train_cases as u64).div_ceil(batch_size),
            epochs: epochs as u64,
            batch_size,
            valid_cases: 0,
            test_cases: 0,
            eval_every_steps: 1,
        }
    }

    /// Optimiser steps over the whole fit.
    pub fn steps(&self) -> u64 {
        self.steps_per_epoch * self.epochs
    }

    /// Scorings of the test split over the whole fit.
    pub fn test_scorings(&self) -> u64 {
        if self.test_cases == 0 { 0 } else { self.steps() / self.eval_every_steps.max(1) }
    }

    /// The units of scoring `cases` cases once: the steps' worth of time it takes, rounded up (0 for none).
    pub fn scoring_units(&self, cases: u64) -> u64 {
        cases.div_ceil(self.batch_size * SCORED_PER_TRAINED_CASE)
    }

    /// Units of the whole fit: every step, the validation split after every epoch and the test split at
    /// every tracked step.
    pub fn total(&self) -> u64 {
        self.steps()
            + self.epochs * self.scoring_units(self.valid_cases)
            + self.test_scorings() * self.scoring_units(self.test_cases)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_total_is_the_steps_of_every_epoch_plus_the_scoring_units() {
        // 1000 cases at batch 16: 63 steps per epoch (the last one short), 5 epochs.
        let w =
            FitWork { valid_cases: 200, test_cases: 500, eval_every_steps: 100, ..FitWork::new(1000, 16, 5) };
        assert_eq!((w.steps_per_epoch, w.steps()), (63, 315));
        // Scoring 16 × 15 cases takes about one step.
        assert_eq!(w.scoring_units(240), 1);
        assert_eq!(w.scoring_units(241), 2);
        assert_eq!(w.scoring_units(0), 0);
        assert_eq!((w.scoring_units(200), w.scoring_units(500)), (1, 3));
        // Test tracking counts steps across epochs: steps 100, 200 and 300.
        assert_eq!(w.test_scorings(), 3);
        // 315 steps, 5 validations of 1 unit each, 3 test scorings of 3.
        assert_eq!(w.total(), 315 + 5 + 3 * 3);
    }

    #[test]
    fn without_scoring_the_total_is_the_steps() {
        let w = FitWork::new(17, 16, 4);
        assert_eq!(w.total(), 8);
        let no_test = FitWork { test_cases: 0, eval_every_steps: 1, ..w };
        assert_eq!(no_test.test_scorings(), 0);
        assert_eq!(FitWork::new(0, 16, 3).total(), 0);
    }
}
