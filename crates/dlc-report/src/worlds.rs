//! The report of an experiment run in several worlds (simulated data sets that differ in their drivers or
//! their sensor): each world's comparison under `worlds/<name>/`, and above them one `report.md` that opens
//! with the findings table (one column per world), the horizon figure with one line per world, and each
//! world's settings with a link to its comparison.

use std::path::Path;

use serde::Serialize;

use crate::compare::{ArmReport, ArmResult, Comparison, write_comparison};
use crate::findings::Findings;
use crate::{Horizon, Result};

/// Folder (under the report) of the worlds' comparisons.
pub const WORLDS_DIR: &str = "worlds";

/// One world as the report states it.
#[derive(Debug, Clone, Serialize)]
pub struct WorldSummary {
    /// Name (folder).
    pub name: String,
    /// What sets it apart (its simulator overrides, in words or as TOML).
    pub description: String,
    /// Its comparison report, relative to the top report.
    pub link: String,
}

/// The top of a multi-world report (`comparison.json`).
#[derive(Debug, Clone, Serialize)]
pub struct WorldsSummary {
    /// Experiment name.
    pub experiment: String,
    /// Where the recordings came from.
    pub data_source: String,
    /// The experiment seed.
    pub seed: u64,
    /// The worlds, in the file's order.
    pub worlds: Vec<WorldSummary>,
    /// The findings table.
    pub findings: Findings,
    /// The model the horizon figure draws.
    pub model: String,
}

/// One world's comparison and the arm reports written under it.
pub struct WorldReport<'a> {
    /// World name.
    pub name: &'a str,
    /// Its comparison.
    pub comparison: &'a Comparison,
    /// Its arms' reports.
    pub arms: Vec<ArmReport<'a>>,
    /// Extra files of its folder (its manifest).
    pub extra: Vec<(&'a str, Vec<u8>)>,
}

/// The union of the worlds' sweep horizons: anchors in the order they first appear, offsets ascending.
fn all_horizons(worlds: &[WorldReport<'_>]) -> Vec<Horizon> {
    let mut out: Vec<Horizon> = Vec::new();
    for w in worlds {
        for h in w.comparison.arms.iter().filter_map(|a| a.horizon) {
            if !out.contains(&h) {
                out.push(h);
            }
        }
    }
    let anchors: Vec<_> = out.iter().fold(Vec::new(), |mut v, h| {
        if !v.contains(&h.anchor) {
            v.push(h.anchor);
        }
        v
    });
    let rank = |h: &Horizon| anchors.iter().position(|a| *a == h.anchor).unwrap_or(0);
    out.sort_by(|a, b| rank(a).cmp(&rank(b)).then(a.offset_s.total_cmp(&b.offset_s)));
    out
}

/// The horizon figure's series: `model` in each world, NaN where a world did not run a point.
fn world_series(
    worlds: &[WorldReport<'_>],
    horizons: &[Horizon],
    model: &str,
) -> Vec<crate::figures::HorizonSeries> {
    worlds
        .iter()
        .map(|w| {
            let at = |h: &Horizon, f: fn(&dlc_core::metrics::Metrics) -> f64| {
                w.comparison
                    .arms
                    .iter()
                    .find(|a: &&ArmResult| a.horizon.as_ref() == Some(h))
                    .and_then(|a| a.models.iter().find(|m| m.name == model && !m.flagged))
                    .map_or(f64::NAN, |m| f(&m.metrics))
            };
            crate::figures::HorizonSeries {
                model: format!("{model} · {}", w.name),
                balanced_accuracy: horizons.iter().map(|h| at(h, |m| m.balanced_accuracy)).collect(),
                lc_recall: horizons.iter().map(|h| at(h, |m| m.lc_recall)).collect(),
            }
        })
        .collect()
}

/// Writes the multi-world report into `dir` atomically: each world's comparison (with its arms) under
/// `worlds/<name>/`, the horizon figure across worlds, `report.md`, `tables.tex`, `comparison.json` and the
/// `extra` files (the runner's manifest).
pub fn write_worlds(
    dir: &Path,
    summary: &WorldsSummary,
    worlds: &[WorldReport<'_>],
    figures: bool,
    simulated: bool,
    extra: &[(&str, Vec<u8>)],
) -> Result<()> {
    dlc_core::write_dir_atomic(dir, |tmp| -> Result<()> {
        for w in worlds {
            write_comparison(
                &tmp.join(WORLDS_DIR).join(w.name),
                w.comparison,
                &w.arms,
                figures,
                simulated,
                &w.extra,
            )?;
        }
        let horizons = all_horizons(worlds);
        let mut figure = None;
        if figures && !horizons.is_empty() {
            let series = world_series(worlds, &horizons, &summary.model);
            crate::figures::horizon_curves(&tmp.join("figures/horizon"), &horizons, &series)?;
            figure = Some("figures/horizon");
        }
        let comparisons: Vec<&Comparison> = worlds.iter().map(|w| w.comparison).collect();
        crate::collect::write_texts(
            tmp,
            &crate::render::worlds_markdown(summary, &comparisons, figure),
            &crate::render::findings_latex(summary),
            ("comparison.json", summary),
            extra,
        )
    })
}
