//! Evaluation metrics, impact tables and the rendered experiment report.
//!
//! Pure functions on plain data: the other dlc crates convert their types into the ones defined here.
//! - [`metrics`]: confusion matrix, precision / recall / F1, bootstrap intervals, McNemar's test;
//! - [`impact`]: the paper's lane-change impact analysis (speed change rate and TTC safety of the follower);
//! - [`data`]: the plain data a report is rendered from;
//! - [`render`]: the report as Markdown and as LaTeX tables;
//! - [`figures`]: PNG and SVG figures drawn with plotters.

pub mod data;
pub mod error;
pub mod figures;
pub mod impact;
pub mod metrics;
pub mod nan_null;
pub mod render;

pub use data::{
    Curve, Figure, ImpactSection, LabellingSummary, MAX_TEST_OVER_STEPS, McNemarRow, ModelResult, Quantiles,
    ReportData, TruthSummary,
};
pub use error::{ReportError, Result};
pub use figures::{
    FigureFiles, TrajectoryExample, confusion_heatmap, speed_change_histogram, training_curves,
    trajectory_example,
};
pub use impact::{FollowerObs, GroupImpact, ImpactCase, ImpactGroup, ImpactTable, SafetyImpact};
pub use metrics::{
    BootstrapCi, CLASS_NAMES, Confusion, McNemar, Metrics, N_CLASSES, SplitMix64, bootstrap, mcnemar,
};
pub use render::{latex, markdown};
