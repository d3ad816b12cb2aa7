//! Comparison of detected events with the simulator's ground truth (`NN_laneChanges.csv`): recall, precision,
//! DLC/MLC and left/right agreement, and the t_start error.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{LabelError, Result};
use crate::schema::EventRecord;
use dlc_core::tables::truth as gt;
use dlc_core::{Quantiles, quantiles};

/// One ground-truth lane change.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthChange {
    /// Recording.
    pub recording: u32,
    /// Track.
    pub track: i32,
    /// First frame of lateral motion.
    pub start_frame: i32,
    /// First frame in the new lane.
    pub cross_frame: i32,
    /// `left` / `right`.
    pub direction: String,
    /// `discretionary` / `mandatory`.
    pub reason: String,
}

/// Checks that `dir` is a folder holding the ground truth (`NN_laneChanges.csv`) of at least one of
/// `recordings`, so a mistyped `--truth` is an error instead of a comparison with nothing.
pub fn check_truth_dir(dir: &Path, recordings: &[u32]) -> Result<()> {
    let bad = |message: String| LabelError::TruthFolder { dir: dir.to_path_buf(), message };
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => return Err(bad("is not a folder".into())),
        Err(e) => return Err(bad(e.to_string())),
    }
    if recordings.is_empty() || recordings.iter().any(|id| dir.join(gt::file_name(*id)).is_file()) {
        return Ok(());
    }
    let first = recordings.first().map(|id| gt::file_name(*id)).unwrap_or_default();
    Err(bad(format!(
        "holds no ground-truth file of the {} labelled recordings (expected e.g. {first}, written by `dlc simulate`)",
        recordings.len()
    )))
}

/// Reads `NN_laneChanges.csv` of `recording` from `dir` (None if the file does not exist).
pub fn read_truth(dir: &Path, recording: u32) -> Result<Option<Vec<TruthChange>>> {
    let path = dir.join(gt::file_name(recording));
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => return Err(LabelError::Io { op: "read", path, source }),
    };
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let col = |name: &str| {
        header.iter().position(|h| *h == name).ok_or_else(|| LabelError::Truth {
            file: path.clone(),
            line: 1,
            message: format!("header has no column `{name}`"),
        })
    };
    let (t, s, c, d, r) = (
        col(gt::TRACK_ID)?,
        col(gt::START_FRAME)?,
        col(gt::CROSS_FRAME)?,
        col(gt::DIRECTION)?,
        col(gt::REASON)?,
    );
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        let bad = |what: &str| LabelError::Truth {
            file: path.clone(),
            line: i as u64 + 2,
            message: format!("bad {what}"),
        };
        let int =
            |k: usize, what: &str| f.get(k).and_then(|v| v.parse::<i32>().ok()).ok_or_else(|| bad(what));
        out.push(TruthChange {
            recording,
            track: int(t, gt::TRACK_ID)?,
            start_frame: int(s, gt::START_FRAME)?,
            cross_frame: int(c, gt::CROSS_FRAME)?,
            direction: f.get(d).ok_or_else(|| bad(gt::DIRECTION))?.to_string(),
            reason: f.get(r).ok_or_else(|| bad(gt::REASON))?.to_string(),
        });
    }
    Ok(Some(out))
}

/// The comparison's figures.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TruthComparison {
    /// Ground-truth changes.
    pub truth: usize,
    /// Detected events.
    pub detected: usize,
    /// Matched by (recording, track, crossing frame).
    pub matched: usize,
    /// matched / truth.
    pub recall: f64,
    /// matched / detected.
    pub precision: f64,
    /// Share of matched events whose DLC/MLC agrees with discretionary/mandatory.
    pub kind_agreement: f64,
    /// Share of matched events whose left/right agrees.
    pub direction_agreement: f64,
    /// |detected t_start − true start| in seconds, over matched events whose true start is inside the track.
    pub start_error_s: Quantiles,
    /// Matched events left out of the t_start error because the true start precedes the track's first frame.
    pub start_unobservable: usize,
}

impl fmt::Display for TruthComparison {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "ground truth: {} changes, {} detected, {} matched: recall {:.2} %, precision {:.2} %, DLC/MLC agreement {:.2} %, left/right {:.2} %",
            self.truth,
            self.detected,
            self.matched,
            100.0 * self.recall,
            100.0 * self.precision,
            100.0 * self.kind_agreement,
            100.0 * self.direction_agreement
        )?;
        writeln!(
            f,
            "|t_start error|: median {:.3} s, 95% {:.3} s (n = {}; {} with the true start before the track began left out)",
            self.start_error_s.median, self.start_error_s.p95, self.start_error_s.n, self.start_unobservable
        )
    }
}

/// Compares `events` with `truth`; t_start errors are converted to seconds with each recording's frame rate
/// from `frame_rates` (an error names a matched recording without one).
pub fn compare_with_truth(
    events: &[EventRecord],
    truth: &[TruthChange],
    frame_rates: &BTreeMap<u32, f64>,
) -> Result<TruthComparison> {
    let by_key: HashMap<(u32, i32, i32), &EventRecord> =
        events.iter().map(|e| ((e.recording_id as u32, e.track_id, e.cross_frame), e)).collect();
    let (mut matched, mut kind_ok, mut dir_ok, mut unobservable) = (0usize, 0usize, 0usize, 0usize);
    let mut errors = Vec::new();
    for t in truth {
        let Some(e) = by_key.get(&(t.recording, t.track, t.cross_frame)) else { continue };
        matched += 1;
        let kind = if t.reason == "mandatory" { "MLC" } else { "DLC" };
        kind_ok += usize::from(e.kind == kind);
        dir_ok += usize::from(e.direction == t.direction);
        if t.start_frame < e.track_first_frame {
            unobservable += 1;
        } else {
            let frame_rate = frame_rates.get(&t.recording).copied().ok_or_else(|| LabelError::FrameRate {
                recording: t.recording,
                message: "no frameRate known for the ground-truth comparison".into(),
            })?;
            errors.push(f64::from((e.start_frame - t.start_frame).abs()) / frame_rate);
        }
    }
    let share = |n: usize, d: usize| if d == 0 { f64::NAN } else { n as f64 / d as f64 };
    let q = quantiles(&errors);
    Ok(TruthComparison {
        truth: truth.len(),
        detected: events.len(),
        matched,
        recall: share(matched, truth.len()),
        precision: share(matched, events.len()),
        kind_agreement: share(kind_ok, matched),
        direction_agreement: share(dir_ok, matched),
        start_error_s: q,
        start_unobservable: unobservable,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(recording: i32, track: i32, start: i32, cross: i32) -> EventRecord {
        EventRecord {
            recording_id: recording,
            track_id: track,
            event_id: i64::from(recording) * 10_000_000 + i64::from(track),
            driving_direction: 1,
            from_lane: 2,
            to_lane: 3,
            direction: "left".into(),
            kind: "DLC".into(),
            start_frame: start,
            cross_frame: cross,
            end_frame: cross + 50,
            decision_frame: start - 25,
            start_clamped: false,
            end_clamped: false,
            end_unobserved: false,
            case_status: "case".into(),
            start_offset_s: 0.0,
            track_first_frame: 1,
            track_last_frame: 1000,
        }
    }

    fn change(recording: u32, track: i32, start: i32, cross: i32) -> TruthChange {
        TruthChange {
            recording,
            track,
            start_frame: start,
            cross_frame: cross,
            direction: "left".into(),
            reason: "discretionary".into(),
        }
    }

    #[test]
    fn start_errors_use_each_recordings_frame_rate() {
        // 5 frames off at 25 Hz and 6 frames off at 30 Hz are both 0.2 s.
        let events = [event(1, 7, 205, 300), event(2, 7, 206, 300)];
        let truth = [change(1, 7, 200, 300), change(2, 7, 200, 300)];
        let rates = BTreeMap::from([(1, 25.0), (2, 30.0)]);
        let c = compare_with_truth(&events, &truth, &rates).unwrap();
        assert_eq!((c.matched, c.start_error_s.n), (2, 2));
        assert!(
            (c.start_error_s.p5 - 0.2).abs() < 1e-12 && (c.start_error_s.p95 - 0.2).abs() < 1e-12,
            "{c:?}"
        );
        let missing = compare_with_truth(&events, &truth, &BTreeMap::from([(1, 25.0)])).unwrap_err();
        assert!(missing.to_string().starts_with("recording 2: "), "{missing}");
    }
}
