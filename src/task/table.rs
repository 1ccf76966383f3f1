//! What every task's Parquet tables share: files written under a temporary name and renamed
//! when complete (so a glob over `*.parquet` never meets a partial file), zstd (but for the
//! frames column, already compressed), the schema's name and version in the file's metadata
//! (`vsn.schema`), steps tables streamed a chunk of rows at a time, typed column access that
//! names what is wrong, and a policy's four columns.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{BooleanBuilder, FixedSizeListBuilder, Float32Builder, Float64Builder};
use arrow_array::types::Int32Type;
use arrow_array::{
    Array, ArrayRef, BinaryArray, BooleanArray, DictionaryArray, FixedSizeListArray, Float32Array, Float64Array,
    RecordBatch,
};
use arrow_schema::{DataType, Field, FieldRef, Schema};
use bytes::Bytes;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::{ArrowReaderMetadata, ArrowReaderOptions, ParquetRecordBatchReaderBuilder};
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::schema::types::ColumnPath;
use sha2::{Digest, Sha256};

use super::{RecordError, StepRecord, Task};
use crate::agent::{ActionProbs, MAX_ACTIONS};
use crate::record::FileSum;
use crate::render::ImageCompression;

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

/// The column that holds PNG frames: dictionary-encoded (a row group stores each distinct PNG
/// once, and a view an episode shows again is an index), no statistics over image bytes, and
/// zstd only where the PNG level asks for it ([`ImageCompression::column_zstd`]).
const IMAGE_COLUMN: &str = "observation.image";

/// A table that holds frames closes a row group once it holds this many bytes, so a writer
/// holds at most one row group's frames however large the part, and a reader one row group's
/// dictionary of distinct frames.
const IMAGE_ROW_GROUP_BYTES: usize = 8 << 20;

/// A Parquet file as vsn writes it: zstd, the schema's name in the metadata (`vsn.schema`),
/// written under a temporary name and renamed when complete (so a glob over `*.parquet` never
/// meets a partial file), hashed as it is written.
pub(crate) struct ParquetFile {
    path: PathBuf,
    tmp: PathBuf,
    writer: ArrowWriter<HashingFile>,
}

impl ParquetFile {
    /// Starts `path` with `schema`, tagged `schema_name`; with `images` (PNGs of that level),
    /// its row groups are closed as they fill and its frames column is stored with a dictionary
    /// as large as a row group, without statistics, and uncompressed unless the level says
    /// otherwise.
    pub(crate) fn create(
        path: &Path,
        schema: arrow_schema::SchemaRef,
        schema_name: &str,
        images: Option<ImageCompression>,
    ) -> Result<Self, RecordError> {
        let tmp = path.with_extension("parquet.tmp");
        let file = File::create(&tmp).map_err(|e| RecordError::io(&tmp, e))?;
        let mut props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(ZstdLevel::default()))
            .set_created_by(format!("vsn {}", env!("CARGO_PKG_VERSION")))
            .set_key_value_metadata(Some(vec![KeyValue::new("vsn.schema".to_string(), schema_name.to_string())]));
        if let Some(level) = images {
            let column = ColumnPath::from(IMAGE_COLUMN);
            if !level.column_zstd() {
                props = props.set_column_compression(column.clone(), Compression::UNCOMPRESSED);
            }
            props = props
                .set_column_dictionary_enabled(column.clone(), true)
                .set_column_dictionary_page_size_limit(column.clone(), IMAGE_ROW_GROUP_BYTES)
                .set_column_statistics_enabled(column, EnabledStatistics::None)
                .set_max_row_group_bytes(Some(IMAGE_ROW_GROUP_BYTES));
        }
        let hashing = HashingFile { file, sha: Sha256::new(), size: 0 };
        let writer =
            ArrowWriter::try_new(hashing, schema, Some(props.build())).map_err(|e| RecordError::io(&tmp, e))?;
        Ok(ParquetFile { path: path.to_path_buf(), tmp, writer })
    }

    /// Appends `batch` (the row group it fills is written out once full).
    pub(crate) fn write(&mut self, batch: &RecordBatch) -> Result<(), RecordError> {
        self.writer.write(batch).map_err(|e| RecordError::io(&self.tmp, e))
    }

    /// Closes the file, syncs it, gives it its name, and returns its size and SHA-256.
    pub(crate) fn finish(self) -> Result<FileSum, RecordError> {
        let pq = |e: parquet::errors::ParquetError| RecordError::io(&self.tmp, e);
        let hashing = self.writer.into_inner().map_err(pq)?;
        hashing.file.sync_all().map_err(|e| RecordError::io(&self.tmp, e))?;
        std::fs::rename(&self.tmp, &self.path).map_err(|e| RecordError::io(&self.path, e))?;
        Ok(FileSum { size: hashing.size, sha256: crate::hash::hex(&hashing.sha.finalize()) })
    }
}

/// A file that hashes what is written to it, so a table's sum needs no second read.
struct HashingFile {
    file: File,
    sha: Sha256,
    size: u64,
}

impl std::io::Write for HashingFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.sha.update(&buf[..n]);
        self.size += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

/// Writes one batch to `path` as vsn writes tables ([`ParquetFile`]).
pub(crate) fn write_batch(path: &Path, batch: &RecordBatch, schema_name: &str) -> Result<(), RecordError> {
    let mut file = ParquetFile::create(path, batch.schema(), schema_name, None)?;
    file.write(batch)?;
    file.finish().map(drop)
}

/// Rows a steps table is built from at a time: the Parquet writer's own mini-batch size, so a
/// table streamed chunk by chunk is encoded as one written in a single batch would be.
const STEP_CHUNK: usize = 1024;
/// Rows a steps table holding frames is built from at a time: few, so the writer holds few
/// frames and the image column's pages stay small.
const IMAGE_STEP_CHUNK: usize = 16;

/// A task's steps table written as its rows come ([`StepsTable::push`]), a chunk at a time, so
/// a part's rows are never all held. Its policy columns (and their width) are those of the
/// first chunk's policy outputs, as a table written at once takes them from its rows.
pub(crate) struct StepsTable<T: Task> {
    path: PathBuf,
    images: Option<ImageCompression>,
    rows: Vec<T::Step>,
    file: Option<ParquetFile>,
    policy: Option<usize>,
}

impl<T: Task> StepsTable<T> {
    /// A steps table to be written at `path` (created at its first chunk); `images`: its rows
    /// hold frames, PNGs of that level.
    pub(crate) fn create(path: &Path, images: Option<ImageCompression>) -> Self {
        StepsTable { path: path.to_path_buf(), images, rows: Vec::new(), file: None, policy: None }
    }

    fn chunk(&self) -> usize {
        if self.images.is_some() { IMAGE_STEP_CHUNK } else { STEP_CHUNK }
    }

    /// Adds rows, writing every whole chunk.
    pub(crate) fn push(&mut self, rows: impl IntoIterator<Item = T::Step>) -> Result<(), RecordError> {
        let chunk = self.chunk();
        for row in rows {
            self.rows.push(row);
            if self.rows.len() == chunk {
                let rows = std::mem::replace(&mut self.rows, Vec::with_capacity(chunk));
                self.write(&rows)?;
            }
        }
        Ok(())
    }

    fn write(&mut self, rows: &[T::Step]) -> Result<(), RecordError> {
        let width = rows.iter().find_map(|r| r.policy().map(|p| p.probs.len()));
        if self.file.is_none() {
            self.policy = width;
        } else if width.is_some() && width != self.policy {
            return Err(RecordError::failed(
                "writing the steps table",
                format!(
                    "{}: policy outputs of {} actions after rows with {}",
                    self.path.display(),
                    width.unwrap_or(0),
                    self.policy.map_or("none".to_string(), |n| format!("{n} actions"))
                ),
            ));
        }
        let batch = T::steps_batch(rows, self.policy)?;
        let file = match &mut self.file {
            Some(file) => file,
            None => self.file.insert(ParquetFile::create(&self.path, batch.schema(), T::TABLES[0], self.images)?),
        };
        file.write(&batch)
    }

    /// Writes what is left and closes the table: its size and SHA-256.
    pub(crate) fn finish(mut self) -> Result<FileSum, RecordError> {
        let rows = std::mem::take(&mut self.rows);
        if !rows.is_empty() || self.file.is_none() {
            self.write(&rows)?;
        }
        match self.file {
            Some(file) => file.finish(),
            None => {
                Err(RecordError::failed("writing the steps table", format!("{}: not created", self.path.display())))
            }
        }
    }
}

/// Reads all record batches of a file, checking its schema tag.
pub(crate) fn read_batches(path: &Path, schema_name: &str) -> Result<Vec<RecordBatch>, RecordError> {
    let reader = batch_reader(path, schema_name, parquet::arrow::arrow_reader::DEFAULT_BATCH_SIZE)?;
    reader.collect::<Result<Vec<_>, _>>().map_err(|e| RecordError::corrupt(path, format!("unreadable rows ({e})")))
}

/// Rows a steps table is read in at a time (64 frames of 224x224 are about 4 MB).
const READ_ROWS: usize = 64;

/// A task's steps table read [`READ_ROWS`] rows at a time, so a reader holds a few frames at a
/// time, not the file's.
pub(crate) struct StepReader<T: Task> {
    path: PathBuf,
    batches: parquet::arrow::arrow_reader::ParquetRecordBatchReader,
    task: std::marker::PhantomData<T>,
}

impl<T: Task> StepReader<T> {
    /// Opens the steps table at `path`, checking its schema tag.
    pub(crate) fn open(path: &Path) -> Result<Self, RecordError> {
        let batches = batch_reader(path, T::TABLES[0], READ_ROWS)?;
        Ok(StepReader { path: path.to_path_buf(), batches, task: std::marker::PhantomData })
    }
}

impl<T: Task> Iterator for StepReader<T> {
    type Item = Result<Vec<T::Step>, RecordError>;

    fn next(&mut self) -> Option<Self::Item> {
        let batch = self.batches.next()?;
        Some(
            batch
                .map_err(|e| RecordError::corrupt(&self.path, format!("unreadable rows ({e})")))
                .and_then(|b| T::steps_of_batch(&b, &self.path)),
        )
    }
}

/// Every row of task `T`'s steps table at `path`.
pub fn read_all_steps<T: Task>(path: &Path) -> Result<Vec<T::Step>, RecordError> {
    let mut rows = Vec::new();
    for batch in StepReader::<T>::open(path)? {
        rows.extend(batch?);
    }
    Ok(rows)
}

/// A reader of `path`'s record batches of `rows` rows, its schema tag checked; a steps table's
/// stored PNGs are read as they are stored, dictionary-encoded ([`ImageCells`]).
fn batch_reader(
    path: &Path,
    schema_name: &str,
    rows: usize,
) -> Result<parquet::arrow::arrow_reader::ParquetRecordBatchReader, RecordError> {
    let file = File::open(path).map_err(|e| RecordError::io(path, e))?;
    let corrupt =
        |e: parquet::errors::ParquetError| RecordError::corrupt(path, format!("not a readable Parquet file ({e})"));
    let metadata = ArrowReaderMetadata::load(&file, ArrowReaderOptions::new()).map_err(corrupt)?;
    let tag = metadata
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
    let metadata = images_as_dictionary(metadata).map_err(corrupt)?;
    ParquetRecordBatchReaderBuilder::new_with_metadata(file, metadata).with_batch_size(rows).build().map_err(corrupt)
}

/// The type [`IMAGE_COLUMN`] is read as: the PNGs of a row group once, in its dictionary, and
/// each row an index into it.
fn image_dictionary_type() -> DataType {
    DataType::Dictionary(Box::new(DataType::Int32), Box::new(DataType::Binary))
}

/// `metadata` with a binary [`IMAGE_COLUMN`] read as [`image_dictionary_type`] (as vsn stores
/// it: a view shown again is an index into the row group's dictionary), so that reading a
/// frame shown a hundred times copies it once, not a hundred times (and not once more per row).
fn images_as_dictionary(metadata: ArrowReaderMetadata) -> Result<ArrowReaderMetadata, parquet::errors::ParquetError> {
    let schema = metadata.schema();
    if !schema.field_with_name(IMAGE_COLUMN).is_ok_and(|f| f.data_type() == &DataType::Binary) {
        return Ok(metadata);
    }
    let fields: Vec<FieldRef> = schema
        .fields()
        .iter()
        .map(|f| {
            if f.name() == IMAGE_COLUMN {
                Arc::new(f.as_ref().clone().with_data_type(image_dictionary_type()))
            } else {
                f.clone()
            }
        })
        .collect();
    let hint = Arc::new(Schema::new_with_metadata(fields, schema.metadata().clone()));
    ArrowReaderMetadata::try_new(metadata.metadata().clone(), ArrowReaderOptions::new().with_schema(hint))
}

/// An arrow buffer as the owner of [`Bytes`].
struct SharedBuffer<B>(B);

impl<B: std::ops::Deref<Target = [u8]>> AsRef<[u8]> for SharedBuffer<B> {
    fn as_ref(&self) -> &[u8] {
        &self.0
    }
}

/// The stored PNGs of a batch of steps rows: each row's cell a [`Bytes`] that shares the
/// batch's dictionary of distinct PNGs instead of copying it.
pub(crate) struct ImageCells<'a> {
    keys: &'a DictionaryArray<Int32Type>,
    values: &'a BinaryArray,
    shared: Bytes,
}

impl<'a> ImageCells<'a> {
    /// The image column of `batch` (read from `path`), or an error naming it.
    pub(crate) fn of(batch: &'a RecordBatch, path: &Path) -> Result<Self, RecordError> {
        let keys = column::<DictionaryArray<Int32Type>>(batch, IMAGE_COLUMN, path)?;
        let values = keys
            .values()
            .as_any()
            .downcast_ref::<BinaryArray>()
            .ok_or_else(|| RecordError::corrupt(path, format!("column '{IMAGE_COLUMN}' is not binary")))?;
        let shared = Bytes::from_owner(SharedBuffer(values.values().clone()));
        Ok(ImageCells { keys, values, shared })
    }

    /// Row `k`'s PNG (`None` where the row stores none), or an error for an index outside the
    /// dictionary (parquet checks the indices too; a column stored without a dictionary, as
    /// older runs hold it, is packed into one as it is read).
    pub(crate) fn get(&self, k: usize, path: &Path) -> Result<Option<Bytes>, RecordError> {
        if !self.keys.is_valid(k) {
            return Ok(None);
        }
        let at = usize::try_from(self.keys.keys().value(k)).ok().filter(|&at| at < self.values.len());
        let at = at.ok_or_else(|| RecordError::corrupt(path, format!("row {k}'s image is not in its dictionary")))?;
        let offsets = self.values.value_offsets();
        Ok(Some(self.shared.slice(offsets[at] as usize..offsets[at + 1] as usize)))
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::Maze;
    use crate::task::maze::{STEPS_SCHEMA, StepRow};

    /// Rows of a few episodes of varied lengths, values and (every other one) policy outputs.
    fn rows(n: usize) -> Vec<StepRow> {
        (0..n)
            .map(|i| {
                let x = (i as f64 * 0.37).sin();
                StepRow {
                    episode_index: (i / 290) as i64,
                    frame_index: (i % 290) as i64,
                    index: i as i64,
                    timestamp: (i % 290) as f64 * 0.1,
                    action: (i % 290 != 0).then_some((i % 3) as i64),
                    reward: x,
                    done: i % 290 == 289,
                    success: false,
                    reached: i % 7 == 0,
                    pose: [x, 2.0 * x, (i % 8) as f64],
                    distance: x.abs(),
                    state_hash: {
                        let mut h = crate::hash::CanonicalHasher::new("t");
                        h.u64(i as u64);
                        h.finish()
                    },
                    observation_hash: None,
                    image_png: None,
                    embedding: None,
                    policy: (i % 290 != 0).then(|| PolicyStep {
                        probs: ActionProbs::from([0.25, 0.25, 0.5]),
                        value: x as f32,
                        epsilon: Some(0.2),
                        exploratory: i % 5 == 0,
                    }),
                }
            })
            .collect()
    }

    /// Stored images read back as written whatever their encoding: a table written without
    /// vsn's image settings (parquet's default 1 MiB dictionary, so its column chunk falls back
    /// to plain pages part way, as a column stored without a dictionary is read).
    #[test]
    fn stored_images_read_back_from_dictionary_and_plain_pages() {
        let dir = std::env::temp_dir().join(format!("vsn-table-images-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut all = rows(3000);
        for (i, r) in all.iter_mut().enumerate() {
            // 600 distinct 4 kB views (2.4 MB), each shown five times, and no image at every
            // seventh step; parquet checks the dictionary's size after each 1,024 rows.
            let view = (i * 7 % 600) as u64;
            let bytes: Vec<u8> = (0..4_000u64).map(|k| ((k * 31 + view * 17) ^ (k >> 5) ^ (view >> 3)) as u8).collect();
            r.image_png = (i % 7 != 3).then(|| bytes.into());
            r.policy = None;
        }
        let path = dir.join("steps.parquet");
        write_batch(&path, &Maze::steps_batch(&all, None).unwrap(), STEPS_SCHEMA).unwrap();
        // Its data pages: dictionary indices first, plain values once the dictionary is full.
        use parquet::basic::Encoding;
        use parquet::file::reader::{FileReader, SerializedFileReader};
        let reader = SerializedFileReader::new(File::open(&path).unwrap()).unwrap();
        let mut encodings = Vec::new();
        for g in 0..reader.num_row_groups() {
            let group = reader.get_row_group(g).unwrap();
            let column = group.metadata().columns().iter().position(|c| c.column_path().string() == IMAGE_COLUMN);
            for page in group.get_column_page_reader(column.unwrap()).unwrap() {
                let page = page.unwrap();
                if page.page_type() != parquet::basic::PageType::DICTIONARY_PAGE {
                    encodings.push(page.encoding());
                }
            }
        }
        assert!(encodings.contains(&Encoding::PLAIN), "plain data pages: {encodings:?}");
        assert!(encodings.contains(&Encoding::RLE_DICTIONARY), "dictionary data pages: {encodings:?}");
        assert_eq!(crate::task::read_all_steps::<Maze>(&path).unwrap(), all);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_streamed_steps_table_holds_the_rows_and_flat_bytes_of_one_written_at_once() {
        let dir = std::env::temp_dir().join(format!("vsn-table-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (n, policy) in [(30_000, None), (2_500, None), (30_000, Some(3))] {
            let mut all = rows(n);
            if policy.is_none() {
                all.iter_mut().for_each(|r| r.policy = None);
            }
            let (once, streamed) = (dir.join("once.parquet"), dir.join("streamed.parquet"));
            write_batch(&once, &Maze::steps_batch(&all, policy).unwrap(), STEPS_SCHEMA).unwrap();
            let mut table = StepsTable::<Maze>::create(&streamed, None);
            for episode in all.chunks(290) {
                table.push(episode.iter().cloned()).unwrap();
            }
            let sum = table.finish().unwrap();
            let bytes = std::fs::read(&streamed).unwrap();
            // A table without nested columns is encoded as one written at once; a policy's
            // probabilities (nested) may be paged elsewhere, and hold the same rows.
            if policy.is_none() {
                assert!(std::fs::read(&once).unwrap() == bytes, "{n} rows: the streamed table's bytes differ");
            }
            assert_eq!(sum, FileSum::of_bytes(&bytes), "the sum taken while writing is the file's");
            assert_eq!(crate::task::read_all_steps::<Maze>(&streamed).unwrap(), all);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
