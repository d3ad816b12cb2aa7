//! Which figures a report has: one confusion heat map per evaluated result, the training curves of the
//! honestly selected models, the speed change histogram of the impact analysis and one example trajectory
//! per direction, drawn into `<report>/figures/` by [`draw_figures`]. The drawing itself (plotters, PNG and
//! SVG, the embedded font) is in [`draw`], whose functions are re-exported here.

use std::collections::BTreeSet;
use std::path::Path;

use dlc_highd::load::{SeriesColumn, load_recording};
use dlc_label::schema::EventRecord;
use dlc_store::Store;

use crate::collect::{err, events_by_id};
use crate::data::{Curve, Figure, ReportData};
use crate::error::Result;

mod draw;

pub use draw::{
    FigureFiles, TrajectoryExample, confusion_heatmap, speed_change_histogram, training_curves,
    trajectory_example,
};

/// File stem (under `figures/`) of the confusion heat map of one result.
pub fn confusion_stem(model: &str, selection: &str) -> String {
    format!("confusion-{model}-{selection}")
}

/// Draws the report's figures into `<dir>/figures/` and returns them (paths relative to `dir`).
pub fn draw_figures(dir: &Path, store_dir: &Path, data: &ReportData) -> Result<Vec<Figure>> {
    let fig_dir = dir.join("figures");
    let mut figures = Vec::new();
    let mut seen = BTreeSet::new();
    for m in &data.models {
        let stem = confusion_stem(&m.name, &m.selection);
        if !seen.insert(stem.clone()) {
            continue;
        }
        // The short name fits the figure's width; the caption carries the long one.
        let title = format!("{} [{}]", m.name, m.selection);
        confusion_heatmap(&fig_dir.join(&stem), &title, &m.metrics.confusion_matrix())?;
        figures.push(Figure {
            caption: format!(
                "Row-normalised confusion matrix (test split): {} [{}]",
                m.display, m.selection_label
            ),
            path: format!("figures/{stem}"),
        });
    }
    let curves: Vec<(String, Vec<Curve>)> = data
        .models
        .iter()
        .filter(|m| m.curves.len() > 1 && !m.uses_test)
        .map(|m| (m.name.clone(), m.curves.clone()))
        .collect();
    if !curves.is_empty() {
        training_curves(&fig_dir.join("training-curves"), &curves)?;
        figures.push(Figure {
            caption:
                "Training loss and validation accuracy per epoch (dashed: max test accuracy over steps, \
                      the authors' selection)"
                    .into(),
            path: "figures/training-curves".into(),
        });
    }
    if let Some(imp) = &data.impact {
        speed_change_histogram(&fig_dir.join("speed-change-rate"), &imp.table.tn.rates, &imp.table.fp.rates)?;
        figures.push(Figure {
            caption: format!(
                "Speed change rate of the follower in the target lane, TN vs FP cases of {} [{}]",
                imp.model, imp.selection_label
            ),
            path: "figures/speed-change-rate".into(),
        });
    }
    for (k, ex) in trajectory_examples(store_dir)?.into_iter().enumerate() {
        let stem = format!("trajectory-{}", k + 1);
        trajectory_example(&fig_dir.join(&stem), &ex)?;
        figures.push(Figure { caption: ex.title.clone(), path: format!("figures/{stem}") });
    }
    Ok(figures)
}

/// One example lane change per direction (the first DLC events of the first recording that has both), with
/// t_decision, t_start, t_cross and t_end marked.
fn trajectory_examples(store_dir: &Path) -> Result<Vec<TrajectoryExample>> {
    let store = Store::open_read(store_dir).map_err(|e| err("store", e))?;
    let events = events_by_id(&store)?;
    let mut picked: Vec<&EventRecord> = Vec::new();
    for dir in ["left", "right"] {
        if let Some(e) = events
            .values()
            .find(|e| e.direction == dir && e.kind.eq_ignore_ascii_case("dlc") && e.case_status == "case")
        {
            picked.push(e);
        }
    }
    let mut out = Vec::new();
    for e in picked {
        let rec =
            load_recording(&store, e.recording_id.max(0) as u32, &[SeriesColumn::L, SeriesColumn::VLat])
                .map_err(|x| err(format!("recording {}", e.recording_id), x))?;
        let Some(t) = rec.track(e.track_id) else { continue };
        let margin = rec.frame_rate.round() as i32;
        let (from, to) = (e.decision_frame.min(e.start_frame) - margin, e.end_frame + margin);
        let rows: Vec<usize> = (0..t.len()).filter(|&i| t.frame[i] >= from && t.frame[i] <= to).collect();
        if rows.len() < 2 {
            continue;
        }
        let time = |f: i32| (f - 1) as f64 / rec.frame_rate;
        out.push(TrajectoryExample {
            title: format!(
                "Lane change {} of vehicle {} (recording {}), lane {} → {}",
                e.direction, e.track_id, e.recording_id, e.from_lane, e.to_lane
            ),
            t: rows.iter().map(|&i| time(t.frame[i])).collect(),
            lateral: rows.iter().map(|&i| t.l[i]).collect(),
            v_lat: rows.iter().map(|&i| t.v_lat[i]).collect(),
            marks: vec![
                ("t_decision".into(), time(e.decision_frame)),
                ("t_start".into(), time(e.start_frame)),
                ("t_cross".into(), time(e.cross_frame)),
                ("t_end".into(), time(e.end_frame)),
            ],
        });
    }
    Ok(out)
}
