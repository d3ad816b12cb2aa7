//! The `predictions` store: one partition per (model, split), committed atomically through `dlc_store`.
//!
//! # Columns of `predictions`
//!
//! | column | type | content |
//! |---|---|---|
//! | `case_id` | Int64 | the case |
//! | `model` | Utf8 | model name (kind or the run's label for it, e.g. `dsa_dlc`, `dsa_dlc_no_ds`) |
//! | `split` | Utf8 | `test`, `validation`, `train`, ... |
//! | `selection` | Utf8 | how the model was selected (`best_validation`, `last_epoch`, `max_test_over_steps`) |
//! | `p_keep`, `p_left`, `p_right` | Float32 | class probabilities |
//! | `predicted` | Int32 | argmax class (0 keep, 1 left, 2 right) |
//!
//! Partition key: `<model>-<split>`; the partition's manifest `info` holds `model`, `split`, `selection` and
//! its label, plus whatever the caller adds.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use arrow::array::{ArrayRef, Float32Array, Int32Array, Int64Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef};
use dlc_store::{PartitionCommit, Store, write_parquet_file};

use crate::{ModelError, N_CLASSES, Result, Selection, argmax3};

/// Table name of the predictions store.
pub const PREDICTIONS: &str = "predictions";

/// Schema of the `predictions` table.
pub fn predictions_schema() -> SchemaRef {
    Arc::new(Schema::new(vec![
        Field::new("case_id", DataType::Int64, false),
        Field::new("model", DataType::Utf8, false),
        Field::new("split", DataType::Utf8, false),
        Field::new("selection", DataType::Utf8, false),
        Field::new("p_keep", DataType::Float32, false),
        Field::new("p_left", DataType::Float32, false),
        Field::new("p_right", DataType::Float32, false),
        Field::new("predicted", DataType::Int32, false),
    ]))
}

/// One model's predictions on one split.
#[derive(Debug, Clone, Copy)]
pub struct PredictionSet<'a> {
    /// Model name.
    pub model: &'a str,
    /// Split name.
    pub split: &'a str,
    /// Selection the model was trained with.
    pub selection: Selection,
    /// Case ids.
    pub case_ids: &'a [i64],
    /// Probabilities per case.
    pub probs: &'a [[f32; N_CLASSES]],
}

/// The arrow batch of a prediction set.
pub fn predictions_batch(p: &PredictionSet<'_>) -> Result<RecordBatch> {
    if p.case_ids.len() != p.probs.len() {
        return Err(ModelError::Input(format!(
            "{} case ids for {} predictions",
            p.case_ids.len(),
            p.probs.len()
        )));
    }
    let n = p.case_ids.len();
    let col =
        |k: usize| -> ArrayRef { Arc::new(Float32Array::from_iter_values(p.probs.iter().map(|q| q[k]))) };
    let cols: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from(p.case_ids.to_vec())),
        Arc::new(StringArray::from(vec![p.model; n])),
        Arc::new(StringArray::from(vec![p.split; n])),
        Arc::new(StringArray::from(vec![p.selection.name(); n])),
        col(0),
        col(1),
        col(2),
        Arc::new(Int32Array::from_iter_values(p.probs.iter().map(|q| argmax3(q) as i32))),
    ];
    Ok(RecordBatch::try_new(predictions_schema(), cols)?)
}

/// Writes `sets` into the `predictions` table of the store at `store_dir` (created if missing), one partition
/// per set, all in one atomic commit; returns the rows written. `info` is merged into each partition's
/// manifest info.
pub fn write_predictions(
    store_dir: &Path,
    sets: &[PredictionSet<'_>],
    info: &serde_json::Value,
) -> Result<u64> {
    let mut store = Store::open(store_dir)?;
    let mut commits = Vec::with_capacity(sets.len());
    let mut total = 0;
    for p in sets {
        let batch = predictions_batch(p)?;
        let (file, rows) =
            write_parquet_file(store.tmp_path(PREDICTIONS), predictions_schema(), &[batch], 3)?;
        total += rows;
        let mut part_info = serde_json::json!({
            "model": p.model,
            "split": p.split,
            "selection": p.selection.name(),
            "selection_label": p.selection.label(),
        });
        if let (Some(obj), Some(extra)) = (part_info.as_object_mut(), info.as_object()) {
            for (k, v) in extra {
                obj.insert(k.clone(), v.clone());
            }
        }
        commits.push(PartitionCommit {
            table: PREDICTIONS.into(),
            key: format!("{}-{}", p.model, p.split),
            tmp_files: vec![file],
            rows,
            inputs: BTreeMap::new(),
            info: part_info,
        });
    }
    store.commit(commits)?;
    Ok(total)
}
