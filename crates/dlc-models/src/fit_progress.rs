//! What a fit reports while it runs: each finished epoch and, for fits that know their whole work in advance
//! (DSA-DLC: its optimiser steps and the scoring between them), the planned total and each piece done, so a
//! caller can show one bar with an honest ETA over the whole fit.

use crate::EpochStats;

/// Receives a fit's progress ([`crate::Model::fit_observed`]). Only [`FitProgress::epoch`] is required.
pub trait FitProgress {
    /// One epoch finished (one-shot models report their single fit as epoch 1).
    fn epoch(&self, stats: EpochStats);
    /// The whole fit is `units` of work; called once, before any [`FitProgress::advance`].
    fn planned(&self, _units: u64) {}
    /// `units` more of the planned work are done.
    fn advance(&self, _units: u64) {}
}

/// Reports nothing.
impl FitProgress for () {
    fn epoch(&self, _stats: EpochStats) {}
}

/// A per-epoch callback ([`crate::Model::fit`]'s) as a [`FitProgress`] that ignores the finer work.
pub struct EpochsOnly<'a>(pub &'a dyn Fn(EpochStats));

impl FitProgress for EpochsOnly<'_> {
    fn epoch(&self, stats: EpochStats) {
        (self.0)(stats)
    }
}
