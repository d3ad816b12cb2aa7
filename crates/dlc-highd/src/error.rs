//! Errors and consistency issues of the highD reader. Parse errors are always fatal; consistency issues are
//! fatal by default and counted warnings with `--lenient`.

use std::fmt;
use std::path::PathBuf;

use serde::Serialize;

/// Kinds of consistency issue (the problems `--lenient` may downgrade to warnings).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum IssueKind {
    /// `numFrames != finalFrame - initialFrame + 1`.
    NumFrames,
    /// A track's row count differs from its `numFrames`.
    RowCount,
    /// A frame outside `initialFrame..=finalFrame`, or a frame that occurs twice.
    NonContiguousFrames,
    /// A track id in the tracks file that tracksMeta does not list.
    UnknownTrack,
    /// A track id listed twice in tracksMeta.
    DuplicateTrack,
    /// A neighbour id that is not a track present in that frame.
    NeighbourAbsent,
    /// A laneId outside its carriageway's range.
    LaneOutOfRange,
    /// `numLaneChanges` differs from the number of laneId switches in the tracks file.
    NumLaneChanges,
    /// The recording id in recordingMeta differs from the file name's number.
    RecordingId,
    /// A track whose drivingDirection disagrees with the carriageway of its laneIds.
    DirectionMismatch,
}

impl IssueKind {
    /// Every kind, in order.
    pub const ALL: [IssueKind; 10] = [
        IssueKind::NumFrames,
        IssueKind::RowCount,
        IssueKind::NonContiguousFrames,
        IssueKind::UnknownTrack,
        IssueKind::DuplicateTrack,
        IssueKind::NeighbourAbsent,
        IssueKind::LaneOutOfRange,
        IssueKind::NumLaneChanges,
        IssueKind::RecordingId,
        IssueKind::DirectionMismatch,
    ];

    /// Position in [`IssueKind::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Stable snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            IssueKind::NumFrames => "num_frames",
            IssueKind::RowCount => "row_count",
            IssueKind::NonContiguousFrames => "non_contiguous_frames",
            IssueKind::UnknownTrack => "unknown_track",
            IssueKind::DuplicateTrack => "duplicate_track",
            IssueKind::NeighbourAbsent => "neighbour_absent",
            IssueKind::LaneOutOfRange => "lane_out_of_range",
            IssueKind::NumLaneChanges => "num_lane_changes",
            IssueKind::RecordingId => "recording_id",
            IssueKind::DirectionMismatch => "direction_mismatch",
        }
    }
}

/// A consistency issue with its location.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Issue {
    /// What kind of problem.
    pub kind: IssueKind,
    /// The file it was found in.
    pub file: PathBuf,
    /// 1-based line, when the issue belongs to one row.
    pub line: Option<u64>,
    /// 1-based column number and name, when it belongs to one field.
    pub column: Option<(usize, String)>,
    /// Recording id.
    pub recording: u32,
    /// Track id, if any.
    pub track: Option<i64>,
    /// Frame, if any.
    pub frame: Option<i64>,
    /// What was expected and what was found.
    pub message: String,
}

impl fmt::Display for Issue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
            if let Some((col, _)) = &self.column {
                write!(f, ":{col}")?;
            }
        }
        write!(f, ": recording {}", self.recording)?;
        if let Some(t) = self.track {
            write!(f, ", track {t}")?;
        }
        if let Some(fr) = self.frame {
            write!(f, ", frame {fr}")?;
        }
        if let Some((_, name)) = &self.column {
            write!(f, ", column {name}")?;
        }
        write!(f, ": {} [{}]", self.message, self.kind.name())
    }
}

/// Errors of the highD reader and ingest.
#[derive(Debug, thiserror::Error)]
pub enum HighdError {
    /// A filesystem operation failed.
    #[error("{op} {path}: {source}")]
    Io {
        /// What was being done.
        op: &'static str,
        /// The path.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The header row lacks a required column.
    #[error("{file}:1: header has no column `{column}` (expected the highD header, found: {found})")]
    MissingColumn {
        /// The file.
        file: PathBuf,
        /// The column that is missing.
        column: &'static str,
        /// The header that was found.
        found: String,
    },
    /// A row has the wrong number of fields.
    #[error("{file}:{line}: expected {expected} fields (as in the header), found {found}")]
    FieldCount {
        /// The file.
        file: PathBuf,
        /// 1-based line.
        line: u64,
        /// Fields in the header.
        expected: usize,
        /// Fields in the row.
        found: usize,
    },
    /// A field does not parse as its type or lies outside its domain.
    #[error("{file}:{line}:{column}: column {name}: expected {expected}, found \"{found}\"")]
    Parse {
        /// The file.
        file: PathBuf,
        /// 1-based line.
        line: u64,
        /// 1-based column number.
        column: usize,
        /// Column name.
        name: &'static str,
        /// What the column must hold.
        expected: &'static str,
        /// The text found.
        found: String,
    },
    /// Something wrong at one line (and maybe column) that is not a single field's value: a line over the
    /// length limit, an impossible frame span, a tracks file without rows.
    #[error("{}: {message}", location(file, *line, *column))]
    At {
        /// The file.
        file: PathBuf,
        /// 1-based line.
        line: u64,
        /// 1-based column number, when one field is at fault.
        column: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// Lenient mode met more consistency issues than its ceiling allows.
    #[error(
        "{file}: recording {recording}: more than {limit} consistency warnings in lenient mode ({summary}); the first: {first} (the ceiling is --max-warnings, by default 1 % of the rows tracksMeta claims)"
    )]
    TooManyWarnings {
        /// The file being read when the ceiling was passed.
        file: PathBuf,
        /// Recording id.
        recording: u32,
        /// The ceiling.
        limit: u64,
        /// Counts by kind so far, e.g. `row_count: 3, lane_out_of_range: 9`.
        summary: String,
        /// The first issue of the file part that passed the ceiling.
        first: Box<Issue>,
    },
    /// An option has a value outside its range.
    #[error("{key}: {message}")]
    Option {
        /// The option's key (`zstd_level`, `max_warnings`); callers name it as a flag or config key.
        key: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A file is structurally wrong (empty, no data row, ...).
    #[error("{file}: {message}")]
    Format {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A consistency check failed (strict mode).
    #[error("{0}")]
    Inconsistent(Box<Issue>),
    /// One of a recording's three files is missing.
    #[error(
        "recording {recording}: {path} is missing (each recording needs NN_recordingMeta.csv, NN_tracksMeta.csv and NN_tracks.csv)"
    )]
    MissingFile {
        /// Recording id.
        recording: u32,
        /// The expected path.
        path: PathBuf,
    },
    /// The data folder holds no recordings (or none selected).
    #[error("{dir}: {message}")]
    NoRecordings {
        /// The folder.
        dir: PathBuf,
        /// Details.
        message: String,
    },
    /// A `--recordings` selection could not be parsed.
    #[error("recording selection \"{spec}\": {message}")]
    Selection {
        /// The selection text.
        spec: String,
        /// What is wrong.
        message: String,
    },
    /// Writing the store failed.
    #[error(transparent)]
    Store(#[from] dlc_store::StoreError),
    /// Building Arrow arrays failed.
    #[error("arrow: {0}")]
    Arrow(#[from] arrow::error::ArrowError),
    /// The run was cancelled because another recording failed.
    #[error("cancelled")]
    Cancelled,
}

fn location(file: &std::path::Path, line: u64, column: Option<usize>) -> String {
    match column {
        Some(c) => format!("{}:{line}:{c}", file.display()),
        None => format!("{}:{line}", file.display()),
    }
}

/// Result with [`HighdError`].
pub type Result<T> = std::result::Result<T, HighdError>;

pub(crate) fn io(op: &'static str, path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> HighdError {
    let path = path.into();
    move |source| HighdError::Io { op, path, source }
}
