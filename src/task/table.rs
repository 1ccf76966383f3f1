//! What every task's Parquet tables share: one batch per file written under a temporary name
//! and renamed when complete (so a glob over `*.parquet` never meets a partial file), zstd, the
//! schema's name and version in the file's metadata (`vsn.schema`), typed column access that
//! names what is wrong, and a policy's four columns.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{BooleanBuilder, FixedSizeListBuilder, Float32Builder, Float64Builder};
use arrow_array::{Array, ArrayRef, BooleanArray, FixedSizeListArray, Float32Array, Float64Array, RecordBatch};
use arrow_schema::{DataType, Field};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

use super::RecordError;
use crate::agent::{ActionProbs, MAX_ACTIONS};

/// A policy's view of a step: the columns `policy.probs`, `policy.value`, `policy.epsilon` and
/// `policy.exploratory`, present in the steps tables of runs whose agent is a policy.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolicyStep {
    /// Probabilities of the actions, in action-id order.
    pub probs: ActionProbs,
    /// The critic's value of the state.
    pub value: f32,
    /// ε of the selection, when it has one.
    pub epsilon: Option<f64>,
    /// The action was uniform exploration.
    pub exploratory: bool,
}

/// The four policy columns' fields, for a policy over `actions` actions.
pub(crate) fn policy_fields(actions: usize) -> [Field; 4] {
    let prob = Arc::new(Field::new("item", DataType::Float32, false));
    [
        Field::new("policy.probs", DataType::FixedSizeList(prob, actions as i32), true),
        Field::new("policy.value", DataType::Float32, true),
        Field::new("policy.epsilon", DataType::Float64, true),
        Field::new("policy.exploratory", DataType::Boolean, true),
    ]
}

/// The policy columns of rows with these policy steps, over `actions` actions (a step whose
/// probabilities have another length is an error of the caller's, written as zeros).
pub(crate) fn policy_columns(policies: &[Option<PolicyStep>], actions: usize) -> Vec<ArrayRef> {
    let item = Arc::new(Field::new("item", DataType::Float32, false));
    let mut probs = FixedSizeListBuilder::new(Float32Builder::new(), actions as i32).with_field(item);
    let (mut value, mut epsilon, mut explored) = (Float32Builder::new(), Float64Builder::new(), BooleanBuilder::new());
    let zeros = vec![0.0; actions];
    for policy in policies {
        let given = policy.as_ref().map(|p| &p.probs[..]).filter(|p| p.len() == actions);
        probs.values().append_slice(given.unwrap_or(&zeros));
        probs.append(policy.is_some());
        value.append_option(policy.map(|p| p.value));
        epsilon.append_option(policy.and_then(|p| p.epsilon));
        explored.append_option(policy.map(|p| p.exploratory));
    }
    vec![Arc::new(probs.finish()), Arc::new(value.finish()), Arc::new(epsilon.finish()), Arc::new(explored.finish())]
}

/// A lookup of a batch's policy columns by row.
pub(crate) type PolicyLookup<'a> = Box<dyn Fn(usize) -> Option<PolicyStep> + 'a>;

/// The policy columns of a steps batch, when it has them, as a lookup by row.
pub(crate) fn read_policy<'a>(b: &'a RecordBatch, path: &Path) -> Result<Option<PolicyLookup<'a>>, RecordError> {
    if b.column_by_name("policy.probs").is_none() {
        return Ok(None);
    }
    let probs = column::<FixedSizeListArray>(b, "policy.probs", path)?;
    let values = probs
        .values()
        .as_any()
        .downcast_ref::<Float32Array>()
        .ok_or_else(|| RecordError::corrupt(path, "column 'policy.probs' does not hold float32 values"))?;
    let value = column::<Float32Array>(b, "policy.value", path)?;
    let epsilon = column::<Float64Array>(b, "policy.epsilon", path)?;
    let explored = column::<BooleanArray>(b, "policy.exploratory", path)?;
    let n = probs.value_length() as usize;
    if !(1..=MAX_ACTIONS).contains(&n) {
        return Err(RecordError::corrupt(
            path,
            format!("column 'policy.probs' holds {n} probabilities per row (accepted: 1 to {MAX_ACTIONS})"),
        ));
    }
    Ok(Some(Box::new(move |k| {
        probs.is_valid(k).then(|| {
            let p = &values.values()[n * k..n * k + n];
            PolicyStep {
                probs: ActionProbs::new(p).unwrap_or(ActionProbs::from([0.0; 3])),
                value: value.value(k),
                epsilon: epsilon.is_valid(k).then(|| epsilon.value(k)),
                exploratory: explored.value(k),
            }
        })
    })))
}

/// Writes one batch to `path` (zstd, schema name in the metadata) through a temporary file.
pub(crate) fn write_batch(path: &Path, batch: &RecordBatch, schema_name: &str) -> Result<(), RecordError> {
    let tmp = path.with_extension("parquet.tmp");
    let file = File::create(&tmp).map_err(|e| RecordError::io(&tmp, e))?;
    let props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(ZstdLevel::default()))
        .set_created_by(format!("vsn {}", env!("CARGO_PKG_VERSION")))
        .set_key_value_metadata(Some(vec![KeyValue::new("vsn.schema".to_string(), schema_name.to_string())]))
        .build();
    let pq = |e: parquet::errors::ParquetError| RecordError::io(&tmp, e);
    let mut writer = ArrowWriter::try_new(file, batch.schema(), Some(props)).map_err(pq)?;
    writer.write(batch).map_err(pq)?;
    let file = writer.into_inner().map_err(pq)?;
    file.sync_all().map_err(|e| RecordError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| RecordError::io(path, e))
}

/// Reads all record batches of a file, checking its schema tag.
pub(crate) fn read_batches(path: &Path, schema_name: &str) -> Result<Vec<RecordBatch>, RecordError> {
    let file = File::open(path).map_err(|e| RecordError::io(path, e))?;
    let corrupt =
        |e: parquet::errors::ParquetError| RecordError::corrupt(path, format!("not a readable Parquet file ({e})"));
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(corrupt)?;
    let tag = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .and_then(|kv| kv.iter().find(|k| k.key == "vsn.schema").and_then(|k| k.value.clone()));
    if tag.as_deref() != Some(schema_name) {
        return Err(RecordError::corrupt(
            path,
            format!("table schema {} is not supported (accepted: {schema_name})", tag.as_deref().unwrap_or("(none)")),
        ));
    }
    let reader = builder.build().map_err(corrupt)?;
    reader.collect::<Result<Vec<_>, _>>().map_err(|e| RecordError::corrupt(path, format!("unreadable rows ({e})")))
}

/// Column `name` of `batch` as array type `T`, or an error naming it.
pub(crate) fn column<'a, T: 'static>(batch: &'a RecordBatch, name: &str, path: &Path) -> Result<&'a T, RecordError> {
    batch
        .column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .ok_or_else(|| RecordError::corrupt(path, format!("column '{name}' is missing or has the wrong type")))
}

/// A 32-byte hash from a table cell.
pub(crate) fn hash32(bytes: &[u8], path: &Path) -> Result<[u8; 32], RecordError> {
    bytes.try_into().map_err(|_| RecordError::corrupt(path, "a hash is not 32 bytes"))
}

/// The file of episode `episode` in a table folder.
pub fn episode_file(dir: &Path, table: &str, episode: usize) -> PathBuf {
    dir.join(table).join(format!("episode-{episode:06}.parquet"))
}
