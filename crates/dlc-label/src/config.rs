//! Labelling configuration (`[labelling]` in an experiment file), with the SPEC's defaults and a `validate`
//! that names the bad key.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::error::{LabelError, Result};

pub use dlc_core::Protocol;

/// Lane-keep windows per track.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KeepWindows {
    /// Consecutive non-overlapping windows from the track's first frame.
    All,
    /// One window, frames 101–150 of the track.
    One,
}

/// `[labelling]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LabelConfig {
    /// Protocol.
    pub protocol: Protocol,
    /// Centred moving-average length for the lateral velocity (s).
    pub smooth_s: f64,
    /// Lateral speed toward the target below which the manoeuvre has not started / has ended (m/s).
    pub v_lat_start: f64,
    /// Earliest t_start before t_cross (s): t_start is clamped to `t_cross − start_max_s`.
    pub start_max_s: f64,
    /// Latest t_start before t_cross (s): t_start is clamped to `t_cross − start_min_s`.
    pub start_min_s: f64,
    /// Reaction time between decision and t_start (s).
    pub t_react: f64,
    /// History window length (s).
    pub window_s: f64,
    /// A lane-keep track must be visible longer than this (s).
    pub keep_min_s: f64,
    /// Lane-keep windows; default `all` for `paper`, `one` for `authors`.
    pub keep_windows: Option<KeepWindows>,
    /// Drop lane changes whose end (t_end) is not observed before the track ends.
    pub drop_incomplete_end: bool,
    /// Acceleration lanes per recording (`"58" = [2]`), overriding detection from the markings.
    pub merge_lanes: BTreeMap<String, Vec<i32>>,
    /// Recordings to label (`"1-57"`); default all (`authors`: 1–57).
    pub recordings: Option<String>,
}

impl Default for LabelConfig {
    fn default() -> Self {
        LabelConfig {
            protocol: Protocol::Paper,
            smooth_s: 0.4,
            v_lat_start: 0.1,
            start_max_s: 8.0,
            start_min_s: 0.5,
            t_react: 1.0,
            window_s: 2.0,
            keep_min_s: 12.0,
            keep_windows: None,
            drop_incomplete_end: true,
            merge_lanes: BTreeMap::new(),
            recordings: None,
        }
    }
}

impl LabelConfig {
    /// Parses a TOML table of labelling keys.
    pub fn from_toml_str(s: &str) -> Result<LabelConfig> {
        let c: LabelConfig = toml::from_str(s).map_err(|e| LabelError::ConfigParse(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// Rejects non-finite or out-of-range values, naming the key.
    pub fn validate(&self) -> Result<()> {
        let bad = |key: &str, message: String| Err(LabelError::Config { key: key.into(), message });
        for (key, v, lo, hi) in [
            ("smooth_s", self.smooth_s, 0.0, 5.0),
            ("v_lat_start", self.v_lat_start, 0.0, 5.0),
            ("start_max_s", self.start_max_s, 0.0, 60.0),
            ("start_min_s", self.start_min_s, 0.0, 60.0),
            ("t_react", self.t_react, 0.0, 10.0),
            ("window_s", self.window_s, 0.01, 60.0),
            ("keep_min_s", self.keep_min_s, 0.0, 3600.0),
        ] {
            if !v.is_finite() || v < lo || v > hi {
                return bad(key, format!("expected a number in {lo}..={hi}, found {v}"));
            }
        }
        if self.start_min_s > self.start_max_s {
            return bad(
                "start_min_s",
                format!("must not exceed start_max_s ({} > {})", self.start_min_s, self.start_max_s),
            );
        }
        for k in self.merge_lanes.keys() {
            if k.parse::<u32>().is_err() {
                return bad("merge_lanes", format!("keys are recording numbers, found \"{k}\""));
            }
        }
        if let Some(sel) = &self.recordings {
            dlc_highd::parse_selection(sel)
                .map_err(|e| LabelError::Config { key: "recordings".into(), message: e.to_string() })?;
        }
        Ok(())
    }

    /// Keep-window mode after protocol defaults.
    pub fn keep_windows(&self) -> KeepWindows {
        self.keep_windows.unwrap_or(match self.protocol {
            Protocol::Paper => KeepWindows::All,
            Protocol::Authors => KeepWindows::One,
        })
    }

    /// Recording selection after protocol defaults.
    pub fn recording_selection(&self) -> Option<String> {
        self.recordings.clone().or_else(|| (self.protocol == Protocol::Authors).then(|| "1-57".to_string()))
    }

    /// Seconds to frames at `frame_rate`.
    pub fn frames(&self, seconds: f64, frame_rate: f64) -> i32 {
        (seconds * frame_rate).round() as i32
    }
}

impl dlc_core::Check for LabelConfig {
    fn check(&self) -> Vec<dlc_core::ConfigIssue> {
        dlc_core::check::issues_of(self.validate(), |e| match e {
            LabelError::Config { key, message } => Some((key.clone(), message.clone())),
            _ => None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_specs_and_bad_keys_are_named() {
        let c = LabelConfig::default();
        assert_eq!(
            (c.smooth_s, c.v_lat_start, c.t_react, c.window_s, c.keep_min_s),
            (0.4, 0.1, 1.0, 2.0, 12.0)
        );
        assert_eq!(c.keep_windows(), KeepWindows::All);
        let a = LabelConfig::from_toml_str("protocol = \"authors\"").unwrap();
        assert_eq!((a.keep_windows(), a.recording_selection()), (KeepWindows::One, Some("1-57".into())));
        assert!(
            LabelConfig::from_toml_str("t_react = -1").unwrap_err().to_string().contains("labelling.t_react")
        );
        assert!(LabelConfig::from_toml_str("smoth_s = 1").unwrap_err().to_string().contains("smoth_s"));
    }
}
