//! Evaluation metrics, impact tables and the rendered experiment report.
//!
//! Pure functions on plain data: the other dlc crates convert their types into the ones defined here.
//! - [`metrics`]: confusion matrix, precision / recall / F1, bootstrap intervals, McNemar's test;
//! - [`impact`]: the paper's lane-change impact analysis (speed change rate and TTC safety of the follower);
//! - [`render`]: the report as Markdown and as LaTeX tables;
//! - [`figures`]: PNG and SVG figures drawn with plotters.

pub mod error;
pub mod impact;
pub mod metrics;
pub mod nan_null;

pub use error::{ReportError, Result};
pub use metrics::{
    BootstrapCi, CLASS_NAMES, Confusion, McNemar, Metrics, N_CLASSES, SplitMix64, bootstrap, mcnemar,
};
pub use impact::{FollowerObs, GroupImpact, ImpactCase, ImpactGroup, ImpactTable, SafetyImpact};
