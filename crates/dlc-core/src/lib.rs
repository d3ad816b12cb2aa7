//! The facts every dlc crate shares, defined once at the bottom of the workspace. This crate depends on no
//! heavy crate (no arrow, datafusion or burn), so every other crate can use it and start compiling early.
//!
//! Items live at the root, except six namespaces whose items are read with their module's name:
//!
//! - [`calibration`]: highD's published statistics (quoted, with their sources) and the calibration table that
//!   puts a simulated data set's statistics beside them (`calibration::CalibrationTable`).
//! - [`tables`]: the names of every store table (`tables::TRACKS`) and their columns.
//! - [`metrics`]: confusion, per-class recall, macro-F1, balanced accuracy, bootstrap CIs, McNemar (shared by
//!   training's model selection and the report).
//! - [`nan_null`]: serde helper writing non-finite floats as JSON `null`
//!   (`#[serde(with = "dlc_core::nan_null")]`).
//! - [`config_file`]: the one TOML loader (`config_file::load`, `config_file::load_section`).
//! - [`peak_memory`]: this process's peak resident memory, reset between a run's stages (Linux).
//!
//! At the root:
//!
//! - [`Protocol`]: the paper's text or the authors' released code (SPEC §8).
//! - The three decisions ([`N_CLASSES`], [`CLASS_NAMES`], [`KEEP`], [`LEFT`], [`RIGHT`]) and the
//!   [`LaneDirection`] of a lane change.
//! - [`SplitMix64`]: the one seeded generator of splits, shuffles and bootstrap draws.
//! - Numpy-matching percentiles ([`percentile_sorted`], [`median`]) and the [`Quantiles`] summary.
//! - Files and directories written to a temporary sibling and renamed into place ([`write_atomic`],
//!   [`AtomicFile`], [`write_dir_atomic`]) and the [`IoError`] naming the action and path.
//! - Content hashes ([`hash_bytes`]) and the config [`fingerprint`].
//! - The [`Check`] trait every config section implements, with its [`ConfigIssue`]s.

mod atomic;
pub mod calibration;
mod check;
mod classes;
pub mod config_file;
mod hash;
pub mod metrics;
pub mod nan_null;
pub mod peak_memory;
mod protocol;
mod rng;
mod stats;
pub mod tables;

pub use atomic::{AtomicFile, IoError, io, persist, same_path, temp_path, write_atomic, write_dir_atomic};
pub use check::{Check, ConfigIssue, ConfigIssues, Issues, issues_of};
pub use classes::{CLASS_NAMES, KEEP, LEFT, LaneDirection, N_CLASSES, RIGHT};
pub use hash::{fingerprint, hash_bytes};
pub use protocol::Protocol;
pub use rng::SplitMix64;
pub use stats::{Quantiles, median, median_sorted, percentile_sorted, quantiles};
