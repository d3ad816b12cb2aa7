//! highD-format recordings: the schema, a strict streaming reader and validator, the road-frame transform of
//! SPEC §1, lane layouts (laneId ranges, acceleration lanes) and `ingest`, which writes the `recordings`,
//! `tracks_meta` and `tracks` stores.
//!
//! The reader follows `shared/highd-format.md`: exact header names (extra columns ignored), `month` kept as a
//! string, exponent notation accepted, lane markings split on `;`. Every error names the file, line and column
//! (or the recording, track and frame) with what was expected and what was found.

pub mod columns;
pub mod error;
pub mod fields;
pub mod fixture;
pub mod hash;
pub mod ingest;
pub mod lanes;
pub mod load;
pub mod meta;
pub mod road;
pub mod select;
pub mod tracks;

pub use error::{HighdError, Issue, IssueKind, Result};
pub use ingest::{IngestOptions, IngestReport, RecordingReport, RecordingStatus, ingest};
pub use lanes::LaneLayout;
pub use meta::{RecordingMeta, TrackMeta};
pub use select::{RecordingFiles, discover, parse_selection};
