//! From events to cases: the history window of a lane change (or the reason it cannot be built) and the
//! lane-keep windows of a track (SPEC §2–3, §8). Pure functions over row indices.

use serde::Serialize;

use crate::config::{KeepWindows, Protocol};
use crate::events::{EventKind, LaneChangeEvent};

/// Why an event does not become a case.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DropReason {
    /// The history window starts before the track does.
    ShortHistory,
    /// The ego is not in the origin lane for the whole window (another event falls in it).
    PriorEvent,
    /// A mandatory lane change (only DLC events become cases).
    Mandatory,
    /// The track ends before the manoeuvre does (t_end unobserved).
    IncompleteEnd,
}

impl DropReason {
    /// snake_case name used in stores and reports.
    pub fn name(self) -> &'static str {
        match self {
            DropReason::ShortHistory => "short_history",
            DropReason::PriorEvent => "prior_event",
            DropReason::Mandatory => "mandatory",
            DropReason::IncompleteEnd => "incomplete_end",
        }
    }
}

/// Window geometry in rows.
#[derive(Debug, Clone, Copy)]
pub struct WindowRules {
    /// Protocol.
    pub protocol: Protocol,
    /// Rows in a history window (50 at 25 Hz).
    pub window_rows: usize,
    /// Rows between decision and t_start (t_react).
    pub react_rows: usize,
    /// Drop events whose end is not observed.
    pub drop_incomplete_end: bool,
    /// Lane-keep tracks must have more rows than this.
    pub keep_min_rows: usize,
    /// Which keep windows.
    pub keep_windows: KeepWindows,
}

/// The decision row of an event under the protocol (may be negative when the track starts too late).
pub fn decision_row(e: &LaneChangeEvent, r: &WindowRules) -> i64 {
    match r.protocol {
        Protocol::Paper => e.start_row as i64 - r.react_rows as i64,
        // Authors: window i−100 … i−51 with i the last row in the old lane.
        Protocol::Authors => e.cross_row as i64 - 1 - 51,
    }
}

/// The history window (first row, last row) of event `k`, or why there is none.
pub fn lane_change_window(
    events: &[LaneChangeEvent],
    k: usize,
    lane: &[i32],
    r: &WindowRules,
) -> Result<(usize, usize), DropReason> {
    let e = &events[k];
    if e.kind == EventKind::Mlc {
        return Err(DropReason::Mandatory);
    }
    let end = decision_row(e, r);
    let start = match r.protocol {
        Protocol::Paper => end - (r.window_rows as i64 - 1),
        Protocol::Authors => e.cross_row as i64 - 1 - 100,
    };
    if start < 0 || end < start {
        return Err(DropReason::ShortHistory);
    }
    let (start, end) = (start as usize, end as usize);
    if r.protocol == Protocol::Paper {
        if lane[start..=end].iter().any(|&l| l != e.from_lane) {
            return Err(DropReason::PriorEvent);
        }
        if r.drop_incomplete_end && e.end_unobserved {
            return Err(DropReason::IncompleteEnd);
        }
    }
    Ok((start, end))
}

/// Lane-keep windows (first row, last row) of a track with `rows` rows and laneIds `lane`.
/// `paper`: only tracks without any event visible for more than `keep_min_rows`; `authors`: tracks whose lane
/// is unchanged over their first 301 rows.
pub fn keep_windows(lane: &[i32], has_events: bool, r: &WindowRules) -> Vec<(usize, usize)> {
    let rows = lane.len();
    let eligible = match r.protocol {
        Protocol::Paper => !has_events && rows > r.keep_min_rows,
        Protocol::Authors => rows >= 301 && lane[..301].iter().all(|&l| l == lane[0]),
    };
    if !eligible {
        return Vec::new();
    }
    match r.keep_windows {
        KeepWindows::All => {
            (0..rows / r.window_rows).map(|k| (k * r.window_rows, (k + 1) * r.window_rows - 1)).collect()
        }
        KeepWindows::One => {
            if rows >= 100 + r.window_rows {
                vec![(100, 100 + r.window_rows - 1)]
            } else {
                Vec::new()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Direction;

    fn rules(protocol: Protocol) -> WindowRules {
        WindowRules {
            protocol,
            window_rows: 50,
            react_rows: 25,
            drop_incomplete_end: true,
            keep_min_rows: 300,
            keep_windows: KeepWindows::All,
        }
    }

    fn ev(start: usize, cross: usize, from: i32, kind: EventKind) -> LaneChangeEvent {
        LaneChangeEvent {
            cross_row: cross,
            start_row: start,
            end_row: cross + 60,
            from_lane: from,
            to_lane: from + 1,
            direction: Direction::Left,
            kind,
            start_clamped: false,
            end_clamped: false,
            end_unobserved: false,
        }
    }

    #[test]
    fn paper_window_ends_at_decision() {
        let lane = vec![3; 400];
        let e = [ev(150, 200, 3, EventKind::Dlc)];
        assert_eq!(lane_change_window(&e, 0, &lane, &rules(Protocol::Paper)), Ok((76, 125)));
        // Authors: i = 199, window 99..=148.
        assert_eq!(lane_change_window(&e, 0, &lane, &rules(Protocol::Authors)), Ok((99, 148)));
    }

    #[test]
    fn drops_are_reasoned() {
        let lane = vec![3; 400];
        let r = rules(Protocol::Paper);
        assert_eq!(
            lane_change_window(&[ev(60, 100, 3, EventKind::Dlc)], 0, &lane, &r),
            Err(DropReason::ShortHistory)
        );
        assert_eq!(
            lane_change_window(&[ev(150, 200, 3, EventKind::Mlc)], 0, &lane, &r),
            Err(DropReason::Mandatory)
        );
        let mut lane2 = lane.clone();
        lane2[100] = 2;
        assert_eq!(
            lane_change_window(&[ev(150, 200, 3, EventKind::Dlc)], 0, &lane2, &r),
            Err(DropReason::PriorEvent)
        );
        let mut e = ev(150, 200, 3, EventKind::Dlc);
        e.end_unobserved = true;
        assert_eq!(lane_change_window(&[e], 0, &lane, &r), Err(DropReason::IncompleteEnd));
    }

    #[test]
    fn keep_windows_cut_the_track() {
        let r = rules(Protocol::Paper);
        assert_eq!(keep_windows(&[5; 301], false, &r).len(), 6);
        assert!(keep_windows(&[5; 300], false, &r).is_empty(), "needs more than 12 s");
        assert!(keep_windows(&[5; 900], true, &r).is_empty(), "tracks with events are not lane-keep");
        let one = WindowRules { keep_windows: KeepWindows::One, ..rules(Protocol::Authors) };
        assert_eq!(keep_windows(&[5; 301], false, &one), vec![(100, 149)]);
        let mut lane = vec![5; 400];
        lane[350] = 6;
        assert_eq!(
            keep_windows(&lane, true, &one),
            vec![(100, 149)],
            "authors: lane unchanged for 301 frames"
        );
        lane[200] = 6;
        assert!(keep_windows(&lane, true, &one).is_empty());
    }
}
