//! The labelling report: events by direction and kind, cases by label, drops by reason, and the
//! t_start − t_cross distribution; printed by `dlc label` and saved as JSON.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

use dlc_core::calibration::{CalibrationTable, LaneChangeStatistics};

use crate::config::Horizon;
use crate::truth::TruthComparison;

fn one() -> u32 {
    1
}

/// Counts of one recording (also stored in its partition, so unchanged recordings need no relabelling).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RecordingCounts {
    /// Events by `"<kind> <direction>"`, e.g. `"DLC left"`.
    pub events: BTreeMap<String, u64>,
    /// Cases by label name (`keep`, `left`, `right`).
    pub cases: BTreeMap<String, u64>,
    /// Events that did not become cases, by reason.
    pub drops: BTreeMap<String, u64>,
    /// t_start − t_cross of DLC events (s).
    pub start_offsets_s: Vec<f64>,
    /// Lane-keep windows left out by `keep_every` (not in `cases`).
    #[serde(default)]
    pub keep_windows_skipped: u64,
    /// Events with neither start nor end clamped (highD's "complete lane changes").
    #[serde(default)]
    pub complete_events: u64,
    /// t_end − t_start of complete events of cars (s).
    #[serde(default)]
    pub car_durations_s: Vec<f64>,
    /// t_end − t_start of complete events of trucks (s).
    #[serde(default)]
    pub truck_durations_s: Vec<f64>,
    /// Recordings by the t_start rule that placed their onsets (the configured one, or the one
    /// `t_start_rule = "adaptive"` chose).
    #[serde(default)]
    pub start_rules: BTreeMap<String, u64>,
    /// Under `t_start_rule = "adaptive"`: per recording, the median root mean squared residual of its
    /// after-crossing fits (m), on which the rule decided (NaN, written null, without any fit).
    #[serde(default)]
    pub after_crossing_rms_m: BTreeMap<u32, Nullable>,
}

/// An `f64` written as JSON `null` when not finite.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Nullable(#[serde(with = "dlc_core::nan_null")] pub f64);

impl RecordingCounts {
    /// Adds another recording's counts.
    pub fn add(&mut self, o: &RecordingCounts) {
        for (map, other) in [
            (&mut self.events, &o.events),
            (&mut self.cases, &o.cases),
            (&mut self.drops, &o.drops),
            (&mut self.start_rules, &o.start_rules),
        ] {
            for (k, v) in other {
                *map.entry(k.clone()).or_default() += v;
            }
        }
        self.after_crossing_rms_m.extend(&o.after_crossing_rms_m);
        self.start_offsets_s.extend_from_slice(&o.start_offsets_s);
        self.keep_windows_skipped += o.keep_windows_skipped;
        self.complete_events += o.complete_events;
        self.car_durations_s.extend_from_slice(&o.car_durations_s);
        self.truck_durations_s.extend_from_slice(&o.truck_durations_s);
    }

    /// The lane-change rows' statistics for the calibration table.
    pub fn lane_change_statistics(&self) -> LaneChangeStatistics {
        LaneChangeStatistics {
            all: self.events.values().sum(),
            complete: self.complete_events,
            car_duration_s: dlc_core::quantiles(&self.car_durations_s),
            truck_duration_s: dlc_core::quantiles(&self.truck_durations_s),
        }
    }
}

use dlc_core::Quantiles;

/// `labelling.json` as saved in the store: the report without the raw offsets list and timings.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LabellingFile {
    /// Protocol name.
    pub protocol: String,
    /// Where lane-change windows end (anchor and offset after defaults; absent in files written before it).
    #[serde(default)]
    pub horizon: Option<Horizon>,
    /// One in `keep_every` lane-keep windows was kept (1 = all).
    #[serde(default = "one")]
    pub keep_every: u32,
    /// Lane-keep windows left out by `keep_every`.
    #[serde(default)]
    pub keep_windows_skipped: u64,
    /// Recordings labelled.
    pub recordings: Vec<u32>,
    /// Events by kind and direction.
    pub events: BTreeMap<String, u64>,
    /// Cases by label.
    pub cases: BTreeMap<String, u64>,
    /// Drops by reason.
    pub drops: BTreeMap<String, u64>,
    /// Recordings by the t_start rule that placed their onsets.
    #[serde(default)]
    pub start_rules: BTreeMap<String, u64>,
    /// Under `t_start_rule = "adaptive"`: per recording, the median root mean squared residual of its
    /// after-crossing fits (m).
    #[serde(default)]
    pub after_crossing_rms_m: BTreeMap<u32, Nullable>,
    /// t_start − t_cross over DLC events.
    pub start_offset_s: Quantiles,
    /// Ground-truth comparison, when asked for.
    pub truth: Option<TruthComparison>,
    /// The simulated data set's statistics beside highD's published ones (simulated data only).
    #[serde(default)]
    pub calibration: Option<CalibrationTable>,
}

impl From<&LabellingReport> for LabellingFile {
    fn from(r: &LabellingReport) -> Self {
        LabellingFile {
            protocol: r.protocol.clone(),
            horizon: r.horizon,
            keep_every: r.keep_every,
            keep_windows_skipped: r.totals.keep_windows_skipped,
            recordings: r.recordings.clone(),
            events: r.totals.events.clone(),
            cases: r.totals.cases.clone(),
            drops: r.totals.drops.clone(),
            start_rules: r.totals.start_rules.clone(),
            after_crossing_rms_m: r.totals.after_crossing_rms_m.clone(),
            start_offset_s: r.start_offset_s,
            truth: r.truth.clone(),
            calibration: r.calibration.clone(),
        }
    }
}

/// The whole report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LabellingReport {
    /// Protocol name.
    pub protocol: String,
    /// Where lane-change windows end (anchor and offset after defaults).
    #[serde(default)]
    pub horizon: Option<Horizon>,
    /// One in `keep_every` lane-keep windows was kept (1 = all).
    #[serde(default = "one")]
    pub keep_every: u32,
    /// Recordings labelled.
    pub recordings: Vec<u32>,
    /// Recordings recomputed (the rest were unchanged).
    pub relabelled: Vec<u32>,
    /// Per recording: labelled or skipped, and why (the lineage comparison; `dlc run --explain`).
    #[serde(default)]
    pub reasons: Vec<String>,
    /// Totals.
    pub totals: RecordingCounts,
    /// t_start − t_cross over DLC events.
    pub start_offset_s: Quantiles,
    /// Ground-truth comparison, when asked for.
    pub truth: Option<TruthComparison>,
    /// The simulated data set's statistics beside highD's published ones: traffic rows from the simulation's
    /// `simulation.json` in the ground-truth folder, lane-change rows from these labels.
    #[serde(default)]
    pub calibration: Option<CalibrationTable>,
    /// Wall time (s).
    pub seconds: f64,
}

impl fmt::Display for LabellingReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let t = &self.totals;
        let sum = |m: &BTreeMap<String, u64>| m.values().sum::<u64>();
        writeln!(
            f,
            "labelled {} recordings ({} recomputed) with protocol {} in {:.2} s",
            self.recordings.len(),
            self.relabelled.len(),
            self.protocol,
            self.seconds
        )?;
        let show = |m: &BTreeMap<String, u64>| {
            m.iter().map(|(k, v)| format!("{k}: {v}")).collect::<Vec<_>>().join(", ")
        };
        writeln!(f, "events: {} ({})", sum(&t.events), show(&t.events))?;
        writeln!(f, "cases:  {} ({})", sum(&t.cases), show(&t.cases))?;
        if let Some(h) = &self.horizon {
            writeln!(f, "lane-change windows end at t_{} {:+.2} s", h.anchor.name(), h.offset_s)?;
        }
        if self.keep_every > 1 {
            writeln!(
                f,
                "lane-keep windows: one in {} kept ({} left out)",
                self.keep_every, t.keep_windows_skipped
            )?;
        }
        writeln!(f, "drops:  {} ({})", sum(&t.drops), show(&t.drops))?;
        if !t.start_rules.is_empty() {
            writeln!(f, "t_start rule, recordings: {}", show(&t.start_rules))?;
        }
        if !t.after_crossing_rms_m.is_empty() {
            let rms: Vec<String> = t
                .after_crossing_rms_m
                .iter()
                .map(|(r, v)| format!("{r:02}: {:.1} mm", v.0 * 1000.0))
                .collect();
            writeln!(f, "adaptive: median after-crossing residual per recording {}", rms.join(", "))?;
        }
        let q = &self.start_offset_s;
        writeln!(
            f,
            "t_start − t_cross (DLC, s): median {:.2}, 5% {:.2}, 95% {:.2} (n = {})",
            q.median, q.p5, q.p95, q.n
        )?;
        if let Some(tr) = &self.truth {
            write!(f, "{tr}")?;
        }
        if let Some(c) = &self.calibration {
            write!(f, "{c}")?;
        }
        Ok(())
    }
}
