//! Finding the recordings of a data folder (`NN_recordingMeta.csv`, `NN_tracksMeta.csv`, `NN_tracks.csv`)
//! and parsing `--recordings` selections such as `1-57,60`.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::error::{HighdError, Result, io};

/// The three files of one recording.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingFiles {
    /// Recording id (the file names' number).
    pub id: u32,
    /// `NN_recordingMeta.csv`.
    pub recording_meta: PathBuf,
    /// `NN_tracksMeta.csv`.
    pub tracks_meta: PathBuf,
    /// `NN_tracks.csv`.
    pub tracks: PathBuf,
}

impl RecordingFiles {
    /// Total size of the three files in bytes.
    pub fn total_bytes(&self) -> u64 {
        [&self.recording_meta, &self.tracks_meta, &self.tracks]
            .iter()
            .map(|p| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0))
            .sum()
    }
}

/// Parses `1-57,60` into a set of recording ids.
pub fn parse_selection(spec: &str) -> Result<BTreeSet<u32>> {
    let err = |message: String| HighdError::Selection { spec: spec.to_string(), message };
    let mut out = BTreeSet::new();
    for part in spec.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let num = |s: &str| {
            s.trim().parse::<u32>().map_err(|_| err(format!("expected a recording number, found \"{s}\"")))
        };
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (num(a)?, num(b)?);
                if a > b {
                    return Err(err(format!("range {part} is empty (start after end)")));
                }
                out.extend(a..=b);
            }
            None => {
                out.insert(num(part)?);
            }
        }
    }
    if out.is_empty() {
        return Err(err("no recording selected".into()));
    }
    Ok(out)
}

/// Lists the recordings of `dir` (optionally only `selection`), checking that each has its three files.
pub fn discover(dir: &Path, selection: Option<&BTreeSet<u32>>) -> Result<Vec<RecordingFiles>> {
    let entries = std::fs::read_dir(dir).map_err(io("read directory", dir))?;
    let mut ids = BTreeSet::new();
    for entry in entries {
        let entry = entry.map_err(io("read directory", dir))?;
        let name = entry.file_name().to_string_lossy().to_string();
        for suffix in ["_recordingMeta.csv", "_tracksMeta.csv", "_tracks.csv"] {
            if let Some(num) = name.strip_suffix(suffix)
                && !num.is_empty()
                && num.bytes().all(|b| b.is_ascii_digit())
                && let Ok(id) = num.parse::<u32>()
            {
                ids.insert((id, num.len()));
            }
        }
    }
    let mut out = Vec::new();
    let mut seen = BTreeSet::new();
    for (id, width) in ids {
        if selection.is_some_and(|s| !s.contains(&id)) || !seen.insert(id) {
            continue;
        }
        let nn = format!("{id:0width$}");
        let files = RecordingFiles {
            id,
            recording_meta: dir.join(format!("{nn}_recordingMeta.csv")),
            tracks_meta: dir.join(format!("{nn}_tracksMeta.csv")),
            tracks: dir.join(format!("{nn}_tracks.csv")),
        };
        for p in [&files.recording_meta, &files.tracks_meta, &files.tracks] {
            if !p.exists() {
                return Err(HighdError::MissingFile { recording: id, path: p.clone() });
            }
        }
        out.push(files);
    }
    if let Some(sel) = selection {
        let missing: Vec<String> = sel.iter().filter(|id| !seen.contains(id)).map(u32::to_string).collect();
        if !missing.is_empty() {
            return Err(HighdError::NoRecordings {
                dir: dir.into(),
                message: format!("selected recordings not found: {}", missing.join(", ")),
            });
        }
    }
    if out.is_empty() {
        return Err(HighdError::NoRecordings {
            dir: dir.into(),
            message: "no highD recordings here (expected files like 01_recordingMeta.csv, 01_tracksMeta.csv, 01_tracks.csv)".into(),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selections() {
        assert_eq!(parse_selection("1-3,60").unwrap().into_iter().collect::<Vec<_>>(), vec![1, 2, 3, 60]);
        assert!(parse_selection("5-2").is_err());
        assert!(parse_selection("a").unwrap_err().to_string().contains("\"a\""));
    }

    #[test]
    fn discover_requires_all_three_files() {
        let d = tempfile::tempdir().unwrap();
        for f in ["01_recordingMeta.csv", "01_tracksMeta.csv", "01_tracks.csv", "02_tracks.csv"] {
            std::fs::write(d.path().join(f), "").unwrap();
        }
        let e = discover(d.path(), None).unwrap_err().to_string();
        assert!(e.contains("02_recordingMeta.csv"), "{e}");
        let one = discover(d.path(), Some(&parse_selection("1").unwrap())).unwrap();
        assert_eq!(one.len(), 1);
        assert_eq!(one[0].id, 1);
    }
}
