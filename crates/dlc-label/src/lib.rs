//! Labelling: turns an ingested store into the cases the models learn from (SPEC §1–3, §8).
//!
//! * **Events** (`events` store): one row per laneId change of a track — direction (left/right in the
//!   direction of travel), kind (`MLC` when the origin lane is an acceleration lane, else `DLC`), `start_frame`
//!   (t_start, from the smoothed lateral velocity toward the target lane), `cross_frame` (first frame in the new
//!   lane), `end_frame` (t_end), `decision_frame` (the window end: the horizon anchor t_start or t_cross plus
//!   `horizon_offset_s`), quality flags and the case status.
//! * **Cases** (`cases` store): one row per labelled case — label 0 keep, 1 left, 2 right — with its 2-s history
//!   window (`window_start_frame..=window_end_frame`, ending at the decision frame); lane changes also carry
//!   their event's `start_frame` and `cross_frame`, the window end relative to both in seconds and
//!   `overlaps_manoeuvre` (null for keeps).
//! * Every event that does not become a case is counted by reason ([`cases::DropReason`]); the labelling
//!   report prints and saves them. Every row count comes from the recording's frameRate.
//!
//! Protocols: `paper` (the paper's text, SPEC §2–3) and `authors` (the released code, SPEC §8). The maths
//! lives in pure functions over slices ([`events`], [`cases`]) so it can be tested on constructed tracks; I/O is
//! in [`run`].

pub mod cases;
pub mod config;
pub mod error;
pub mod events;
pub mod report;
pub mod run;
pub mod schema;
pub mod truth;

pub use config::{Horizon, HorizonAnchor, KeepWindows, LabelConfig, Protocol};
pub use error::{LabelError, Result};
pub use events::{Direction, EventKind, LaneChangeEvent};
pub use report::LabellingReport;
pub use run::LABELLING_FILE;
pub use run::label_store;
pub use truth::{TruthComparison, compare_with_truth};
