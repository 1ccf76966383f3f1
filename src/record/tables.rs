//! `vsn encode`'s embeddings table (schema `vsn.embeddings/1`): one row per embedded frame.

use std::path::Path;
use std::sync::Arc;

use arrow_array::builder::{FixedSizeBinaryBuilder, Int64Builder, StringBuilder};
use arrow_array::{ArrayRef, RecordBatch};
use arrow_schema::{DataType, Field, Schema};

use super::RecordError;
use crate::task::write_batch;

/// Schema name and version of `vsn encode`'s embeddings table.
pub const EMBEDDINGS_SCHEMA: &str = "vsn.embeddings/1";

/// One embedded frame.
#[derive(Clone, Debug, PartialEq)]
pub struct EmbeddingRow {
    /// Where the frame came from (an image file, or `TESTSET/maze/K`).
    pub source: String,
    /// Step of the rollout, for rollout frames.
    pub step: Option<i64>,
    /// SHA-256 of the frame's pixels.
    pub observation_hash: [u8; 32],
    /// The embedding.
    pub embedding: Vec<f32>,
}

/// Writes embeddings (`source`, `step`, `observation.hash`, `embedding` as a fixed-size list
/// of float32) to one Parquet file.
pub fn write_embeddings(path: &Path, rows: &[EmbeddingRow], dim: usize) -> Result<(), RecordError> {
    use arrow_array::FixedSizeListArray;
    let mut source = StringBuilder::new();
    let mut step = Int64Builder::new();
    let mut hash = FixedSizeBinaryBuilder::with_capacity(rows.len(), 32);
    let mut values = Vec::with_capacity(rows.len() * dim);
    for r in rows {
        if r.embedding.len() != dim {
            return Err(RecordError::failed(
                "writing the embeddings table",
                format!("an embedding has {} values, expected {dim}", r.embedding.len()),
            ));
        }
        source.append_value(&r.source);
        step.append_option(r.step);
        hash.append_value(r.observation_hash).map_err(arrow_err(path))?;
        values.extend_from_slice(&r.embedding);
    }
    let item = Arc::new(Field::new("item", DataType::Float32, false));
    let list =
        FixedSizeListArray::try_new(item.clone(), dim as i32, Arc::new(arrow_array::Float32Array::from(values)), None)
            .map_err(arrow_err(path))?;
    let schema = Schema::new(vec![
        Field::new("source", DataType::Utf8, false),
        Field::new("step", DataType::Int64, true),
        Field::new("observation.hash", DataType::FixedSizeBinary(32), false),
        Field::new("embedding", DataType::FixedSizeList(item, dim as i32), false),
    ]);
    let columns: Vec<ArrayRef> =
        vec![Arc::new(source.finish()), Arc::new(step.finish()), Arc::new(hash.finish()), Arc::new(list)];
    let batch = RecordBatch::try_new(Arc::new(schema), columns).map_err(arrow_err(path))?;
    write_batch(path, &batch, EMBEDDINGS_SCHEMA)
}

fn arrow_err(path: &Path) -> impl Fn(arrow_schema::ArrowError) -> RecordError + '_ {
    move |e| RecordError::io(path, e)
}
