//! Evaluation metrics, impact tables and the rendered experiment report.
//!
//! Everything but [`collect`] is pure functions on plain data; [`collect`] reads the stores of an experiment
//! (predictions, cases, events, tracks, labelling report, model folders) into that data and writes the
//! report directory.
//! - [`metrics`]: confusion matrix, precision / recall / F1, bootstrap intervals, McNemar's test;
//! - [`impact`]: the paper's lane-change impact analysis (speed change rate and TTC safety of the follower,
//!   the follower found by pure geometry on one frame);
//! - [`data`]: the plain data a report is rendered from;
//! - [`render`]: the report as Markdown ([`render::markdown`](mod@render::markdown)) and as LaTeX tables
//!   ([`render::latex`](mod@render::latex));
//! - [`figures`]: which figures a report has, drawn as PNG and SVG with plotters and an embedded font;
//! - [`collect`]: gathers the data from the stores and writes `report.md`, `tables.tex`, `metrics.json`
//!   and the figures.

pub mod collect;
pub mod compare;
pub mod data;
pub mod error;
pub mod figures;
pub mod impact;
pub use dlc_core::metrics;
pub mod render;

pub use collect::{BuiltReport, ReportOptions, build_report, metrics_json, write_report};
pub use compare::{
    ArmInput, ArmReport, Comparison, ComparisonOptions, Horizon, build_comparison, write_comparison,
};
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
    BootstrapCi, CLASS_NAMES, Confusion, McNemar, Metrics, N_CLASSES, SeedBootstrapCi, SplitMix64, bootstrap,
    bootstrap_difference_over_seeds, bootstrap_over_seeds, mcnemar,
};
pub use render::{latex, markdown};
