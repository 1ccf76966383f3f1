//! A run's MCAP log, for any task: typed channels `/vsn/step` (the task's step messages),
//! `/vsn/pose`, `/vsn/camera`, `/vsn/episode`, `/vsn/policy` (when a policy acted), and for
//! Foxglove's 3D panel `/tf` (the z-up world to the task's y-up frame) and `/vsn/scene` (the
//! episode's world and its path); JSON-encoded with the JSON schemas of `schemas/` but for the
//! camera's images (Foxglove's protobuf `foxglove.CompressedImage`, see [`super::camera`]); zstd
//! chunks ([`write_options`]), the last of each episode closed at its end, so a killed run's
//! file holds every completed episode in whole chunks.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use bytes::Bytes;
use mcap::records::{MessageHeader, Metadata};
use serde_json::{Value, json};

use super::{RecordError, camera};
use crate::task::{EpisodeRecord, StepRecord, Task};

/// Simulation time between steps, nanoseconds (log_time = global index × tick).
const TICK_NS: u64 = 100_000_000;

/// The log time of global step `index`, nanoseconds (a negative index is time 0).
fn log_time(index: i64) -> u64 {
    index.max(0) as u64 * TICK_NS
}

/// A Foxglove time's (sec, nsec) at global step `index`.
fn stamp(index: i64) -> (u64, u64) {
    let t = log_time(index);
    (t / 1_000_000_000, t % 1_000_000_000)
}

/// The MCAP writer of a run of task `T`.
pub(crate) struct McapLog<T> {
    writer: mcap::Writer<BufWriter<File>>,
    step: u16,
    pose: u16,
    camera: u16,
    episode: u16,
    transform: u16,
    scene: u16,
    /// `/vsn/policy`, registered at the first step a policy chose (runs of other agents keep
    /// the channels they always had).
    policy: Option<u16>,
    sequence: u32,
    task: std::marker::PhantomData<T>,
}

/// The zstd level of the log of a run that stores images. mcap 0.26 passes its `u32` level to
/// zstd as an `i32`, so this is written as `-1i32 as u32`. A negative level stores the
/// literals raw: the PNG bytes a camera chunk is made of gain little from Huffman coding, and
/// the repeats a random walk shows (turning back, bumping into a wall) are still found as
/// matches. Rewriting the 606 MB of messages of a 30-episode 224x224 log (`docs/recording.md`):
/// 317 MB against 331 MB at level 1 with 1 MiB chunks, written 1.8x and read 4.6x as fast.
const IMAGE_LOG_LEVEL: i32 = -1;

/// The chunk size of the log of a run that stores images: a chunk spans several frames, so
/// fewer repeats are cut off by a chunk boundary than at mcap's default 1 MiB. A reader holds
/// one chunk at a time.
const IMAGE_LOG_CHUNK_BYTES: u64 = 4 << 20;

/// How vsn writes MCAP files: zstd chunks, compressed on the calling thread, the library named
/// `vsn VERSION`. A log without images is at level 1: its JSON messages need zstd's Huffman
/// coding (level -1 would write 36 % more bytes for no faster reading), and level 1
/// compresses 1.7x faster than zstd's default 3 for 2.7 % more bytes. A log with images is at
/// [`IMAGE_LOG_LEVEL`] in chunks of [`IMAGE_LOG_CHUNK_BYTES`].
pub(crate) fn write_options(images: bool) -> mcap::WriteOptions {
    let options = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile("")
        .library(format!("vsn {}", env!("CARGO_PKG_VERSION")));
    if images {
        options.compression_level(IMAGE_LOG_LEVEL as u32).chunk_size(Some(IMAGE_LOG_CHUNK_BYTES))
    } else {
        options.compression_level(1)
    }
}

/// A new MCAP file at `path` as vsn writes them ([`write_options`]; `images`: a log of stored images).
pub(crate) fn create_writer(path: &Path, images: bool) -> Result<mcap::Writer<BufWriter<File>>, RecordError> {
    let file = File::create(path).map_err(|e| RecordError::io(path, e))?;
    write_options(images).create(BufWriter::new(file)).map_err(|e| RecordError::io(path, e))
}

impl<T: Task> McapLog<T> {
    /// Creates the file with its schemas and channels, and the run's manifest as metadata;
    /// `images`: the run stores images ([`write_options`]).
    pub(crate) fn create(path: &Path, manifest_json: &str, images: bool) -> Result<Self, RecordError> {
        let io = |e: mcap::McapError| RecordError::io(path, e);
        let mut writer = create_writer(path, images)?;
        let none = BTreeMap::new();
        let channel = |w: &mut mcap::Writer<_>, name: &str, schema: &str, topic: &str| -> Result<u16, RecordError> {
            let id = w.add_schema(name, "jsonschema", schema.as_bytes()).map_err(io)?;
            w.add_channel(id, topic, "json", &none).map_err(io)
        };
        let step = channel(&mut writer, T::STEP_CHANNEL.schema_name, T::STEP_CHANNEL.schema, "/vsn/step")?;
        let pose = channel(
            &mut writer,
            "foxglove.PoseInFrame",
            include_str!("../../schemas/foxglove.PoseInFrame.json"),
            "/vsn/pose",
        )?;
        let camera = {
            let id = writer.add_schema(camera::SCHEMA_NAME, camera::ENCODING, &camera::schema()).map_err(io)?;
            writer.add_channel(id, "/vsn/camera", camera::ENCODING, &none).map_err(io)?
        };
        let episode = channel(&mut writer, T::EVENT_CHANNEL.schema_name, T::EVENT_CHANNEL.schema, "/vsn/episode")?;
        let transform = channel(
            &mut writer,
            "foxglove.FrameTransform",
            include_str!("../../schemas/foxglove.FrameTransform.json"),
            "/tf",
        )?;
        let scene = channel(
            &mut writer,
            "foxglove.SceneUpdate",
            include_str!("../../schemas/foxglove.SceneUpdate.json"),
            "/vsn/scene",
        )?;
        let metadata = Metadata {
            name: "vsn.manifest".to_string(),
            metadata: BTreeMap::from([("manifest".to_string(), manifest_json.to_string())]),
        };
        writer.write_metadata(&metadata).map_err(io)?;
        Ok(McapLog {
            writer,
            step,
            pose,
            camera,
            episode,
            transform,
            scene,
            policy: None,
            sequence: 0,
            task: std::marker::PhantomData,
        })
    }

    fn put(&mut self, channel: u16, index: i64, data: &[u8], path: &Path) -> Result<(), RecordError> {
        let t = log_time(index);
        let header = MessageHeader { channel_id: channel, sequence: self.sequence, log_time: t, publish_time: t };
        self.sequence = self.sequence.wrapping_add(1);
        self.writer.write_to_known_channel(&header, data).map_err(|e| RecordError::io(path, e))
    }

    /// Writes one completed episode (its world from `source`) and closes its chunk.
    pub(crate) fn write_episode(
        &mut self,
        steps: &[T::Step],
        row: &T::Episode,
        source: &T::Source,
        path: &Path,
    ) -> Result<(), RecordError> {
        let first = steps.first().map_or(0, StepRecord::index);
        self.put(self.episode, first, T::start_event(row).to_string().as_bytes(), path)?;
        // The z-up world Foxglove's 3D panel expects, and the episode's world in it (repeated
        // per episode, so a seek anywhere finds them).
        let t0 = time(first);
        let half = std::f64::consts::FRAC_PI_4;
        let tf = json!({
            "timestamp": t0, "parent_frame_id": "world", "child_frame_id": T::FRAME,
            "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
            "rotation": {"x": core_math::sin(half), "y": 0.0, "z": 0.0, "w": core_math::cos(half)},
        });
        self.put(self.transform, first, tf.to_string().as_bytes(), path)?;
        if let Some(cubes) = T::scene_cubes(source, row) {
            let update = scene_update::<T>(t0, T::FRAME, row, cubes, Vec::new());
            self.put(self.scene, first, update.to_string().as_bytes(), path)?;
        }
        for s in steps {
            self.put(self.step, s.index(), &T::step_message(s), path)?;
            if let Some(p) = &s.policy() {
                let channel = self.policy_channel(path)?;
                let msg = json!({
                    "episode_index": s.episode_index(), "frame_index": s.frame_index(), "index": s.index(),
                    "probs": p.probs, "value": p.value, "epsilon": p.epsilon, "exploratory": p.exploratory,
                });
                self.put(channel, s.index(), msg.to_string().as_bytes(), path)?;
            }
            self.put(self.pose, s.index(), &pose_message::<T>(s), path)?;
            if let Some(png) = s.image_png() {
                self.put(self.camera, s.index(), &camera_message(camera::ENCODING, s.index(), png), path)?;
            }
        }
        let last = steps.last().map_or(first, StepRecord::index);
        let path_points: Vec<_> =
            steps.iter().map(|s| json!({"x": s.pose()[0], "y": 0.05, "z": s.pose()[1]})).collect();
        let line = json!({
            "type": 0, "pose": IDENTITY_POSE.clone(), "thickness": 0.05, "scale_invariant": false,
            "points": path_points, "color": {"r": 0.1, "g": 0.4, "b": 1.0, "a": 1.0}, "colors": [], "indices": [],
        });
        let update = scene_update::<T>(time(last), "trajectory", row, Vec::new(), vec![line]);
        self.put(self.scene, last, update.to_string().as_bytes(), path)?;
        self.put(self.episode, last, T::end_event(row).to_string().as_bytes(), path)?;
        let mut metadata: BTreeMap<String, String> =
            row.measures().0.iter().map(|(name, value)| (name.clone(), value.to_string())).collect();
        metadata.insert("episode_hash".to_string(), row.episode_hash().to_string());
        let metrics = Metadata { name: format!("episode-{:06}", row.episode_index()), metadata };
        self.writer.write_metadata(&metrics).map_err(|e| RecordError::io(path, e))?;
        self.writer.flush().map_err(|e| RecordError::io(path, e))
    }

    /// The `/vsn/policy` channel, registered on first use.
    fn policy_channel(&mut self, path: &Path) -> Result<u16, RecordError> {
        if let Some(id) = self.policy {
            return Ok(id);
        }
        let io = |e: mcap::McapError| RecordError::io(path, e);
        let schema = include_str!("../../schemas/vsn.PolicyStep.json");
        let id = self.writer.add_schema("vsn.PolicyStep", "jsonschema", schema.as_bytes()).map_err(io)?;
        let channel = self.writer.add_channel(id, "/vsn/policy", "json", &BTreeMap::new()).map_err(io)?;
        self.policy = Some(channel);
        Ok(channel)
    }

    /// Writes the summary and closes the file.
    pub(crate) fn finish(mut self, path: &Path) -> Result<(), RecordError> {
        self.writer.finish().map_err(|e| RecordError::io(path, e))?;
        Ok(())
    }
}

/// The `/vsn/pose` message of step `s`: its position on the floor and [`Task::orientation`],
/// at its global step's time, as a `foxglove.PoseInFrame` with its members in sorted order (the
/// bytes vsn wrote through a `serde_json::Value` before). Written member by member, each number
/// by serde_json: the members' names need no escaping, and verify writes one a step to compare.
pub(crate) fn pose_message<T: Task>(s: &T::Step) -> Vec<u8> {
    use crate::task::json_member;
    let [x, z, _] = s.pose();
    let [qx, qy, qz, qw] = T::orientation(s);
    let (sec, nsec) = stamp(s.index());
    // Room for the longest: seven 17-digit numbers.
    let mut b = Vec::with_capacity(288);
    json_member(&mut b, "{\"frame_id\":", T::FRAME);
    json_member(&mut b, ",\"pose\":{\"orientation\":{\"w\":", qw);
    json_member(&mut b, ",\"x\":", qx);
    json_member(&mut b, ",\"y\":", qy);
    json_member(&mut b, ",\"z\":", qz);
    json_member(&mut b, "},\"position\":{\"x\":", x);
    json_member(&mut b, ",\"y\":", 0.0);
    json_member(&mut b, ",\"z\":", z);
    json_member(&mut b, "}},\"timestamp\":{\"nsec\":", nsec);
    json_member(&mut b, ",\"sec\":", sec);
    b.extend_from_slice(b"}}");
    b
}

/// The `/vsn/camera` message of the PNG frame `png` at global step `index`, in the channel's
/// `encoding` (`protobuf`; `json` in logs written before): what the log holds and what
/// `vsn verify` expects there.
pub(crate) fn camera_message(encoding: &str, index: i64, png: &[u8]) -> Vec<u8> {
    let t = log_time(index);
    if encoding == "json" { camera::json_message(t, png) } else { camera::message(t, png) }
}

/// Whether `data` is [`camera_message`]`(encoding, index, png)` (a protobuf one compared in
/// place, without building it).
pub(crate) fn is_camera_message(encoding: &str, index: i64, png: &[u8], data: &[u8]) -> bool {
    let t = log_time(index);
    if encoding == "json" { camera::json_message(t, png) == data } else { camera::is_message(t, png, data) }
}

/// A Foxglove time at global step `index`, as a JSON value (for the messages built as one).
fn time(index: i64) -> Value {
    let (sec, nsec) = stamp(index);
    json!({"nsec": nsec, "sec": sec})
}

static IDENTITY_POSE: std::sync::LazyLock<Value> = std::sync::LazyLock::new(
    || json!({"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}),
);

/// A `foxglove.SceneUpdate` with one entity in the task's frame.
fn scene_update<T: Task>(timestamp: Value, id: &str, row: &T::Episode, cubes: Vec<Value>, lines: Vec<Value>) -> Value {
    json!({
        "deletions": [],
        "entities": [{
            "timestamp": timestamp, "frame_id": T::FRAME, "id": id,
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": true,
            "metadata": [{"key": "episode_index", "value": row.episode_index().to_string()},
                         {"key": T::PLACE, "value": T::place(row).to_string()}],
            "arrows": [], "cubes": cubes, "spheres": [], "cylinders": [], "lines": lines,
            "triangles": [], "texts": [], "models": [],
        }],
    })
}

/// Reads the `/vsn/step` messages of an MCAP file (as JSON), in order, with the indices of
/// episodes whose end marker was read. A file cut short (a killed run) yields what precedes the
/// cut; a file with no readable MCAP data is an error.
pub fn read_mcap_steps(path: &Path) -> Result<(Vec<Value>, Vec<i64>), RecordError> {
    let bytes = std::fs::read(path).map_err(|e| RecordError::io(path, e))?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(RecordError::corrupt(path, "not an MCAP file (no MCAP magic at the start)"));
    }
    let stream = mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
        .map_err(|e| RecordError::corrupt(path, format!("not an MCAP file ({e})")))?;
    let (mut steps, mut ended) = (Vec::new(), Vec::new());
    for message in stream {
        let Ok(message) = message else { break };
        match message.channel.topic.as_str() {
            "/vsn/step" => steps.push(
                serde_json::from_slice(&message.data)
                    .map_err(|e| RecordError::corrupt(path, format!("bad /vsn/step message ({e})")))?,
            ),
            "/vsn/episode" => {
                let event: Value = serde_json::from_slice(&message.data)
                    .map_err(|e| RecordError::corrupt(path, format!("bad /vsn/episode message ({e})")))?;
                if event["event"] == "end" {
                    ended.push(event["episode_index"].as_i64().unwrap_or(-1));
                }
            }
            _ => {}
        }
    }
    Ok((steps, ended))
}

/// A message of a run's log as `vsn verify` compares it.
#[derive(Clone, Debug, PartialEq)]
pub enum LogMessage {
    /// A `/vsn/step` message: the episode it names, and its bytes.
    Step(i64, Bytes),
    /// The `/vsn/episode` end marker of an episode.
    End(i64),
    /// A `/vsn/camera` message: its global step (log time in ticks), its channel's message
    /// encoding, and its bytes.
    Camera(u64, String, Bytes),
    /// A `/vsn/pose` message: its global step (log time in ticks) and its bytes (compared with
    /// the message its row is written as, so not parsed).
    Pose(u64, Bytes),
    /// Any other message of the log's channels (checked to decode).
    Other,
}

/// The one field of a step message or episode event that reading a log needs.
#[derive(serde::Deserialize)]
struct Head {
    episode_index: i64,
    #[serde(default)]
    event: Option<String>,
}

/// The episode index of a step message as vsn writes it (its `"episode_index":N` member), found
/// without parsing the rest: verify compares every step message's bytes with the message its
/// row is written as, which a message that is not valid JSON cannot match. `None` for a message
/// without the member as vsn writes it, which is then parsed.
fn written_episode_index(data: &[u8]) -> Option<i64> {
    const KEY: &[u8] = b"\"episode_index\":";
    let at = data.windows(KEY.len()).position(|w| w == KEY)? + KEY.len();
    let rest = &data[at..];
    let digits = &rest[..rest.iter().position(|&b| b == b',' || b == b'}')?];
    std::str::from_utf8(digits).ok()?.parse().ok()
}

/// A run's MCAP log read as a stream, message by message ([`LogReader::next_message`]).
///
/// The file is read in order, its chunks still compressed, one per thread of the pool at a time;
/// those chunks are decompressed, checked (a chunk's messages are handed out only once its CRC
/// holds) and their messages decoded, on the pool when the chunks are large, and the messages
/// handed out in file order. Memory holds that many chunks. What is read, and the first problem
/// reported, is the same on any thread count.
pub struct LogReader {
    path: PathBuf,
    source: std::io::Take<File>,
    records: mcap::sans_io::LinearReader,
    channels: mcap::read::ChannelAccumulator<'static>,
    /// Whether reading ends at the data end record (a growing log, or one cut at a commit).
    stop_at_data_end: bool,
    /// Past the data end record: the summary repeats schemas and channels, read but not used.
    past_data_end: bool,
    /// No record is left to read (or one failed).
    exhausted: bool,
    /// Messages decoded ahead of the caller, in file order; a problem is the last entry.
    ready: std::collections::VecDeque<Result<LogMessage, RecordError>>,
    /// Messages taken from the file so far (the number in a problem's message).
    read: usize,
}

/// The mean uncompressed size from which the chunks read ahead are opened on the pool (an image
/// run's log closes its chunks at 4 MiB).
const LARGE_CHUNK: u64 = 1 << 20;

/// The most bytes a chunk may hold uncompressed (vsn closes its chunks at 4 MiB): a damaged
/// header claiming more is a damaged chunk, not an allocation.
const MAX_CHUNK: u64 = 1 << 30;

/// A record of the file as read ahead: a chunk still compressed, or any other record.
enum Ahead {
    Chunk(mcap::records::ChunkHeader, Vec<u8>),
    Record(mcap::records::Record<'static>),
}

/// A record as opened: a message (its header, and its bytes, which share the decompressed
/// chunk's memory), or any other record.
enum Opened {
    Message(MessageHeader, Bytes),
    Record(mcap::records::Record<'static>),
}

impl From<mcap::records::Record<'_>> for Opened {
    fn from(record: mcap::records::Record<'_>) -> Opened {
        match record {
            mcap::records::Record::Message { header, data } => Opened::Message(header, Bytes::from(data.into_owned())),
            other => Opened::Record(other.into_owned()),
        }
    }
}

/// The records of a chunk, read whole or not at all. A small chunk compressed with zstd or not
/// at all (what vsn writes for a run without images: one an episode) is decompressed at once,
/// its CRC checked as `mcap::read::ChunkReader` checks it, and split by `mcap::parse_record`,
/// each message's bytes a slice of it: copying each message cost more than decoding it (a
/// part's log holds a few a step). `large` chunks (an image run's, whose messages are frames)
/// and other compressions go through `ChunkReader`, which copies each message: decompressing
/// each 4 MiB chunk into fresh memory cost more in page faults than the copies it saved.
fn open_chunk(header: mcap::records::ChunkHeader, data: Vec<u8>, large: bool) -> mcap::McapResult<Vec<Opened>> {
    use mcap::McapError;
    let size = header.uncompressed_size;
    let whole = match header.compression.as_str() {
        "zstd" if !large => {
            let capacity =
                usize::try_from(size).ok().filter(|_| size <= MAX_CHUNK).ok_or(McapError::ChunkTooLarge(size))?;
            Bytes::from(
                zstd::bulk::decompress(&data, capacity).map_err(|e| McapError::DecompressionError(e.to_string()))?,
            )
        }
        "" if !large => Bytes::from(data),
        _ => return mcap::read::ChunkReader::new(header, &data)?.map(|r| r.map(Opened::from)).collect(),
    };
    if whole.len() as u64 != size {
        return Err(McapError::DecompressionError(format!("{} bytes, not the {size} of its header", whole.len())));
    }
    // A CRC of 0 is none written.
    let saved = header.uncompressed_crc;
    if saved != 0 {
        let calculated = crc32fast::hash(&whole);
        if calculated != saved {
            return Err(McapError::BadChunkCrc { saved, calculated });
        }
    }
    // Records: an opcode byte, a little-endian u64 length, then that many bytes.
    let (mut records, mut rest) = (Vec::new(), &whole[..]);
    while let Some((&opcode, after)) = rest.split_first() {
        let (len, after) = after.split_first_chunk::<8>().ok_or(McapError::UnexpectedEoc)?;
        let len = usize::try_from(u64::from_le_bytes(*len)).ok().filter(|&l| l <= after.len());
        let (body, after) = after.split_at(len.ok_or(McapError::UnexpectedEoc)?);
        rest = after;
        records.push(match mcap::parse_record(opcode, body)? {
            mcap::records::Record::Message { header, data: std::borrow::Cow::Borrowed(data) } => {
                Opened::Message(header, whole.slice_ref(data))
            }
            other => Opened::from(other),
        });
    }
    Ok(records)
}

/// A message, its channel found: (its number in the file, channel, log time, bytes).
type Linked = (usize, std::sync::Arc<mcap::Channel<'static>>, u64, Bytes);

impl LogReader {
    /// Opens an MCAP log (its first `limit` bytes: what was committed); `complete` also
    /// requires its summary and closing magic (a finished run's log).
    pub fn open(path: &Path, limit: Option<u64>, complete: bool) -> Result<LogReader, RecordError> {
        use std::io::{Read, Seek, SeekFrom};
        let io = |e: std::io::Error| RecordError::io(path, e);
        let mut file = File::open(path).map_err(io)?;
        let size = file.metadata().map_err(io)?.len();
        let end = limit.map_or(size, |l| l.min(size));
        let magic = mcap::MAGIC.len() as u64;
        let mut magic_at = |at: u64| -> Result<bool, RecordError> {
            let mut found = vec![0u8; mcap::MAGIC.len()];
            if end < magic {
                return Ok(false);
            }
            file.seek(SeekFrom::Start(at)).map_err(io)?;
            file.read_exact(&mut found).map_err(io)?;
            Ok(found == mcap::MAGIC)
        };
        if !magic_at(0)? {
            return Err(RecordError::corrupt(path, "not an MCAP file (no MCAP magic at the start)"));
        }
        if complete && !magic_at(end - magic)? {
            return Err(RecordError::corrupt(path, "the log of a finished run has no closing MCAP magic (cut short?)"));
        }
        file.seek(SeekFrom::Start(0)).map_err(io)?;
        // Chunks come out whole and compressed; `ChunkReader` checks each one's CRC.
        let options =
            mcap::sans_io::LinearReaderOptions::default().with_emit_chunks(true).with_skip_end_magic(!complete);
        Ok(LogReader {
            path: path.to_path_buf(),
            source: file.take(end),
            records: mcap::sans_io::LinearReader::new_with_options(options),
            channels: mcap::read::ChannelAccumulator::default(),
            stop_at_data_end: !complete,
            past_data_end: false,
            exhausted: false,
            ready: std::collections::VecDeque::new(),
            read: 0,
        })
    }

    /// The next message (none at the end), failing on the first record that does not decode;
    /// after a failure there are no more messages.
    pub fn next_message(&mut self) -> Result<Option<LogMessage>, RecordError> {
        // Records between chunks (message indexes) can fill a read ahead without a message.
        while self.ready.is_empty() && !self.exhausted {
            self.read_ahead();
        }
        match self.ready.pop_front() {
            None => Ok(None),
            Some(Ok(message)) => Ok(Some(message)),
            Some(Err(e)) => {
                self.ready.clear();
                self.exhausted = true;
                Err(e)
            }
        }
    }

    /// The problem of a record that does not read, after the messages read so far.
    fn damaged(&self, e: &dyn std::fmt::Display) -> RecordError {
        RecordError::corrupt(&self.path, format!("record after message {} is damaged ({e})", self.read))
    }

    /// The file's next record before its data end (chunks compressed), `None` at its end.
    fn next_record(&mut self) -> Result<Option<mcap::records::Record<'static>>, mcap::McapError> {
        use mcap::sans_io::LinearReadEvent;
        use std::io::Read;
        loop {
            let Some(event) = self.records.next_event() else { return Ok(None) };
            match event? {
                LinearReadEvent::ReadRequest(need) => {
                    let got = self.source.read(self.records.insert(need))?;
                    self.records.notify_read(got);
                }
                LinearReadEvent::Record { opcode: mcap::records::op::DATA_END, .. } => {
                    if self.stop_at_data_end {
                        return Ok(None);
                    }
                    self.past_data_end = true;
                }
                // Read to the closing magic, not checked again.
                LinearReadEvent::Record { .. } if self.past_data_end => {}
                LinearReadEvent::Record { opcode, data } => {
                    return Ok(Some(mcap::parse_record(opcode, data)?.into_owned()));
                }
            }
        }
    }

    /// Reads the next chunks of the file and decodes their messages into `ready`.
    fn read_ahead(&mut self) {
        use mcap::records::Record;
        use rayon::prelude::*;
        let threads = rayon::current_num_threads();
        let (mut ahead, mut chunks, mut bytes, mut failure) = (Vec::new(), 0, 0u64, None);
        // A bound on records outside chunks too (a log written without them).
        while chunks < threads && ahead.len() < 4096 * threads {
            match self.next_record() {
                Ok(None) => {
                    self.exhausted = true;
                    break;
                }
                Ok(Some(Record::Chunk { header, data })) => {
                    bytes = bytes.saturating_add(header.uncompressed_size);
                    ahead.push(Ahead::Chunk(header, data.into_owned()));
                    chunks += 1;
                }
                Ok(Some(record)) => ahead.push(Ahead::Record(record)),
                Err(e) => {
                    failure = Some(e);
                    self.exhausted = true;
                    break;
                }
            }
        }
        // Large chunks (an image run's) on the pool; the small ones of a run without images (one
        // an episode, whose parts verify checks side by side) on this thread, where handing them
        // to the pool costs more than it gains.
        let parallel = chunks > 0 && bytes / chunks as u64 >= LARGE_CHUNK;
        let min_len = |on_pool: usize| if parallel { on_pool } else { usize::MAX };
        // Each chunk decompressed and split into records, or its problem.
        let opened: Vec<Vec<mcap::McapResult<Opened>>> = ahead
            .into_par_iter()
            .with_min_len(min_len(1))
            .map(|ahead| match ahead {
                Ahead::Record(record) => vec![Ok(Opened::from(record))],
                Ahead::Chunk(header, data) => match open_chunk(header, data, parallel) {
                    Ok(records) => records.into_iter().map(Ok).collect(),
                    Err(e) => vec![Err(e)],
                },
            })
            .collect();
        // Schemas and channels in file order, each message linked to its channel.
        let mut linked: Vec<Linked> = Vec::new();
        let mut problem = None;
        'records: for record in opened.into_iter().flatten() {
            let added = match record {
                Err(e) => Err(e),
                Ok(Opened::Record(Record::Schema { header, data })) => self.channels.add_schema(header, data),
                Ok(Opened::Record(Record::Channel(channel))) => self.channels.add_channel(channel),
                Ok(Opened::Message(header, data)) => match self.channels.get(header.channel_id) {
                    None => Err(mcap::McapError::UnknownChannel(header.sequence, header.channel_id)),
                    Some(channel) => {
                        linked.push((self.read, channel, header.log_time, data));
                        self.read += 1;
                        Ok(())
                    }
                },
                Ok(Opened::Record(_)) => Ok(()),
            };
            if let Err(e) = added {
                problem = Some(self.damaged(&e));
                break 'records;
            }
        }
        if problem.is_none() {
            problem = failure.map(|e| self.damaged(&e));
        }
        if problem.is_some() {
            self.exhausted = true;
        }
        let path = &self.path;
        let decoded: Vec<Result<LogMessage, RecordError>> = linked
            .into_par_iter()
            .with_min_len(min_len(64))
            .map(|(n, channel, time, data)| decode_message(path, n, &channel, time, data))
            .collect();
        self.ready.extend(decoded);
        self.ready.extend(problem.map(Err));
    }
}

/// Message `n` of the log at `path`, on `channel` at log time `time`, as verify compares it.
fn decode_message(
    path: &Path,
    n: usize,
    channel: &mcap::Channel,
    time: u64,
    data: Bytes,
) -> Result<LogMessage, RecordError> {
    let bad = |what: &str, e: &dyn std::fmt::Display| {
        RecordError::corrupt(path, format!("message {n} on {what} does not decode ({e})"))
    };
    Ok(match channel.topic.as_str() {
        "/vsn/step" => match written_episode_index(&data) {
            Some(episode) => LogMessage::Step(episode, data),
            None => {
                let head: Head = serde_json::from_slice(&data).map_err(|e| bad("/vsn/step", &e))?;
                LogMessage::Step(head.episode_index, data)
            }
        },
        "/vsn/episode" => {
            let head: Head = serde_json::from_slice(&data).map_err(|e| bad("/vsn/episode", &e))?;
            if head.event.as_deref() == Some("end") { LogMessage::End(head.episode_index) } else { LogMessage::Other }
        }
        "/vsn/camera" => {
            let encoding = channel.message_encoding.clone();
            camera::check(&encoding, &data).map_err(|e| bad("/vsn/camera", &e))?;
            LogMessage::Camera(time / TICK_NS, encoding, data)
        }
        "/vsn/pose" => LogMessage::Pose(time / TICK_NS, data),
        topic @ ("/tf" | "/vsn/scene" | "/vsn/policy") => {
            serde_json::from_slice::<serde::de::IgnoredAny>(&data).map_err(|e| bad(topic, &e))?;
            LogMessage::Other
        }
        other => return Err(RecordError::corrupt(path, format!("message {n} is on an unknown channel '{other}'"))),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_message_gives_its_episode_index_unparsed_and_anything_else_is_parsed() {
        assert_eq!(written_episode_index(br#"{"episode_index":12,"frame_index":0}"#), Some(12));
        assert_eq!(written_episode_index(br#"{"action":1,"episode_index":-1,"x":0}"#), Some(-1));
        assert_eq!(written_episode_index(br#"{"x":0,"episode_index":7}"#), Some(7));
        for other in [&br#"{"frame_index":0}"#[..], br#"{"episode_index":x,}"#, br#"{"episode_index":3"#, b""] {
            assert_eq!(written_episode_index(other), None, "{}", String::from_utf8_lossy(other));
        }
        // What the maze task writes is read as parsing it would.
        let row = crate::record::StepRow {
            episode_index: 42,
            frame_index: 3,
            index: 9,
            timestamp: 0.3,
            action: Some(1),
            reward: -0.5,
            done: false,
            success: false,
            reached: false,
            pose: [1.0, 2.0, 0.5],
            distance: 3.0,
            state_hash: [7; 32],
            observation_hash: Some([1; 32]),
            image_png: None,
            embedding: None,
            policy: None,
        };
        let message = <crate::task::Maze as crate::task::Task>::step_message(&row);
        let head: Head = serde_json::from_slice(&message).unwrap();
        assert_eq!((written_episode_index(&message), head.episode_index), (Some(42), 42));
    }

    /// The pose message as vsn wrote it before, through a `serde_json::Value`.
    fn pose_as_written_before<T: Task>(s: &T::Step) -> String {
        let t = s.index().max(0) as u64 * TICK_NS;
        let stamp = json!({"sec": t / 1_000_000_000, "nsec": t % 1_000_000_000});
        let [x, z, _] = s.pose();
        let [qx, qy, qz, qw] = T::orientation(s);
        json!({
            "timestamp": stamp, "frame_id": T::FRAME,
            "pose": {"position": {"x": x, "y": 0.0, "z": z}, "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}}
        })
        .to_string()
    }

    #[test]
    fn pose_messages_are_the_bytes_written_through_a_json_value() {
        use crate::task::house::HouseStepRow;
        use crate::task::{Maze, ObjectNav};
        let maze = |index: i64, pose: [f64; 3]| crate::record::StepRow {
            episode_index: 0,
            frame_index: 0,
            index,
            timestamp: 0.0,
            action: None,
            reward: 0.0,
            done: false,
            success: false,
            reached: false,
            pose,
            distance: 0.0,
            state_hash: [0; 32],
            observation_hash: None,
            image_png: None,
            embedding: None,
            policy: None,
        };
        for (index, pose) in [(0, [0.0; 3]), (-4, [-0.0, 1e-300, 7.25]), (12_345_678_901, [3.1, -2.2, -1e9])] {
            let s = maze(index, pose);
            assert_eq!(String::from_utf8(pose_message::<Maze>(&s)).unwrap(), pose_as_written_before::<Maze>(&s));
        }
        let house = HouseStepRow {
            episode_index: 0,
            frame_index: 0,
            index: 31,
            action: None,
            reward: 0.0,
            done: false,
            success: false,
            collided: false,
            pose: [2.5, -1.25, 40.0],
            pitch: -0.52,
            dtg: 0.0,
            state_hash: [0; 32],
            observation_hash: None,
            image_png: None,
            policy: None,
        };
        let written = pose_message::<ObjectNav>(&house);
        assert_eq!(String::from_utf8(written).unwrap(), pose_as_written_before::<ObjectNav>(&house));
    }

    /// The type of the literals section (RFC 8878 3.1.1.3.1.1: 0 raw, 1 RLE, 2 Huffman-coded,
    /// 3 Huffman-coded with the previous block's table) of every compressed block of the zstd
    /// frames in `data`.
    fn literals_types(mut data: &[u8]) -> Vec<u8> {
        let mut types = Vec::new();
        while !data.is_empty() {
            assert_eq!(data[..4], [0x28, 0xb5, 0x2f, 0xfd], "a zstd frame");
            let descriptor = data[4];
            let (content_size, single_segment) = (descriptor >> 6, (descriptor >> 5) & 1 == 1);
            let dictionary = [0, 1, 2, 4][usize::from(descriptor & 3)];
            let content_bytes = match content_size {
                0 => usize::from(single_segment),
                1 => 2,
                2 => 4,
                _ => 8,
            };
            let mut at = 5 + usize::from(!single_segment) + dictionary + content_bytes;
            loop {
                let header = u32::from_le_bytes([data[at], data[at + 1], data[at + 2], 0]);
                let (last, kind, size) = (header & 1 == 1, (header >> 1) & 3, (header >> 3) as usize);
                at += 3;
                match kind {
                    0 => at += size,
                    1 => at += 1,
                    2 => {
                        types.push(data[at] & 3);
                        at += size;
                    }
                    _ => panic!("a reserved zstd block type"),
                }
                if last {
                    break;
                }
            }
            at += 4 * usize::from((descriptor >> 2) & 1);
            data = &data[at..];
        }
        types
    }

    /// A random agent's `vsn-s3` run of `episodes` episodes of at most 300 steps observed at
    /// `observe`, recorded into a fresh temporary folder named by `name` (one part).
    fn recorded(name: &str, observe: [usize; 2], images: bool, episodes: usize, seed: u64) -> PathBuf {
        use crate::record::{RunConfig, record};
        let dir = std::env::temp_dir().join(format!("vsn-log-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let testset = crate::world::TestSetName::parse("vsn-s3").unwrap();
        let maze = crate::env::MazeConfig::paper(testset.size);
        let config = RunConfig {
            max_steps: 300,
            observe: Some(observe),
            images,
            episodes,
            episodes_per_file: 1000,
            ..RunConfig::of(&crate::agent::AgentKind::Random, seed, testset, &maze).unwrap()
        };
        record::<crate::task::Maze>(&dir, config, None, &|| {}).unwrap();
        dir
    }

    /// A log of stored images is compressed at zstd level -1, which stores literals raw
    /// (every compressed block's literals raw or RLE), in chunks larger than mcap's default;
    /// a log without images at level 1, which Huffman-codes them.
    #[test]
    fn image_logs_store_literals_raw_and_other_logs_huffman_code_them() {
        let literals_of = |images: bool| {
            let dir = recorded(&format!("literals-{images}"), [80, 60], images, 2, 5);
            let log = std::fs::read(dir.join("log/part-000000.mcap")).unwrap();
            let (mut types, mut largest) = (Vec::new(), 0);
            for record in mcap::read::LinearReader::new(&log).unwrap() {
                if let mcap::records::Record::Chunk { header, data } = record.unwrap() {
                    assert_eq!(header.compression, "zstd");
                    largest = largest.max(header.uncompressed_size);
                    types.extend(literals_types(&data));
                }
            }
            let _ = std::fs::remove_dir_all(&dir);
            (types, largest)
        };
        let (with_images, largest) = literals_of(true);
        assert!(!with_images.is_empty() && with_images.iter().all(|&t| t <= 1), "{with_images:?}");
        assert!(largest > 1 << 20, "a chunk of {largest} bytes");
        let (without, _) = literals_of(false);
        assert!(without.iter().any(|&t| t >= 2), "{without:?}");
    }

    /// Reads the log at `path` on `threads` threads: its messages, then its first problem.
    fn read_all(path: &Path, threads: usize) -> (Vec<LogMessage>, Option<String>) {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut reader = LogReader::open(path, None, true).unwrap();
            let mut messages = Vec::new();
            loop {
                match reader.next_message() {
                    Ok(Some(message)) => messages.push(message),
                    Ok(None) => return (messages, None),
                    Err(e) => {
                        assert_eq!(reader.next_message().unwrap(), None, "nothing after a problem");
                        return (messages, Some(e.to_string()));
                    }
                }
            }
        })
    }

    /// Both ways a chunk is opened: a 224x224 image log's large chunks (mcap's `ChunkReader`)
    /// and a log's small chunks without images (decompressed whole, messages sliced from it).
    #[test]
    fn a_log_reads_to_the_same_messages_and_the_same_first_problem_on_any_thread_count() {
        for (name, observe, images, episodes) in [("large", [224, 224], true, 3), ("small", [80, 60], false, 12)] {
            let dir = recorded(&format!("threads-{name}"), observe, images, episodes, 9);
            let path = dir.join("log/part-000000.mcap");
            let log = std::fs::read(&path).unwrap();
            let (whole, problem) = read_all(&path, 1);
            assert_eq!(problem, None);
            let ends = whole.iter().filter(|m| matches!(m, LogMessage::End(_))).count();
            assert_eq!(ends, episodes, "every episode's end marker");
            // Every message of the log, the step, pose and camera ones with mcap's bytes.
            let stream: Vec<_> = mcap::MessageStream::new(&log).unwrap().map(Result::unwrap).collect();
            assert_eq!(whole.len(), stream.len(), "{name}: every message of the log");
            for (ours, theirs) in whole.iter().zip(&stream) {
                let (time, bytes) = match ours {
                    LogMessage::Step(_, b) => (theirs.log_time, b),
                    LogMessage::Pose(t, b) | LogMessage::Camera(t, _, b) => (t * TICK_NS, b),
                    LogMessage::End(_) | LogMessage::Other => continue,
                };
                assert_eq!((time, &bytes[..]), (theirs.log_time, &theirs.data[..]), "{name}: {}", theirs.channel.topic);
            }
            // A byte of the sixth chunk's compressed data changed: the messages of the chunks
            // before it, none of its own (its CRC is checked after its last record), then the
            // problem.
            let summary = mcap::Summary::read(&log).unwrap().unwrap();
            assert!(summary.chunk_indexes.len() > 8, "{name}: {} chunks", summary.chunk_indexes.len());
            let mut chunks = summary.chunk_indexes.clone();
            chunks.sort_by_key(|c| c.chunk_start_offset);
            let chunk = &chunks[5];
            let messages_of_first_five: usize = mcap::read::LinearReader::new(&log)
                .unwrap()
                .filter_map(|record| match record.unwrap() {
                    mcap::records::Record::Chunk { header, data } => Some((header, data)),
                    _ => None,
                })
                .take(5)
                .map(|(header, data)| {
                    let records = mcap::read::ChunkReader::new(header, &data).unwrap();
                    records.filter(|r| matches!(r, Ok(mcap::records::Record::Message { .. }))).count()
                })
                .sum();
            let mut damaged = log.clone();
            damaged[(chunk.chunk_start_offset + chunk.chunk_length / 2) as usize] ^= 0x5a;
            let damaged_path = dir.join("damaged.mcap");
            std::fs::write(&damaged_path, &damaged).unwrap();
            let (before, problem) = read_all(&damaged_path, 1);
            let problem = problem.expect("the damaged chunk is found");
            let after = format!("record after message {messages_of_first_five} is damaged");
            assert!(problem.contains(&after), "{name}: {problem}");
            assert!(
                !before.is_empty() && whole.starts_with(&before) && before.len() < whole.len(),
                "{name}: {} of {}: {problem}",
                before.len(),
                whole.len()
            );
            for threads in [2, 3] {
                assert!(read_all(&path, threads) == (whole.clone(), None), "{name}: {threads} threads");
                let found = read_all(&damaged_path, threads);
                assert!(found == (before.clone(), Some(problem.clone())), "{name}: {threads} threads");
            }
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
}
