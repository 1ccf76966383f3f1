//! A run as a Rerun recording (`vsn export rerun RUN --out run.rrd`), written with Rerun's own
//! chunk and RRD encoder crates (the `rerun` feature).
//!
//! Entities, per exported episode:
//!
//! ```text
//! world                 view coordinates (y up, right-handed: the maze frame), static
//! world/maze            Boxes3D: floors, walls, the red box         (at the episode's first step)
//! world/trajectory      LineStrips3D: the whole path                 (at the episode's first step)
//! world/agent           Arrows3D: position and heading               (every step)
//! ego                   EncodedImage (PNG): the egocentric view      (every step)
//! map                   EncodedImage (PNG): top-down map and path    (at the episode's first step)
//! metrics/reward, metrics/return, metrics/distance, metrics/action   Scalars (every step)
//! policy/p_turn_left, policy/p_turn_right, policy/p_move_forward, policy/value,
//! policy/exploratory    Scalars (every step with an action, in runs of a trained policy)
//! episodes/success, episodes/length, episodes/spl, episodes/return   Scalars (at the episode's last step)
//! run/manifest          TextDocument (markdown), static
//! ```
//!
//! Timelines: `step` (the run's global step index, so playing it runs the episodes one after
//! another), `frame` (the step within its episode) and `episode`. No wall-clock timeline. The
//! content is deterministic: the application id and recording id derive from the run's content
//! hash, and row and chunk ids count up from fixed values, so exporting twice gives the same
//! chunks (not the same bytes: Rerun's file footer is not byte-stable).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::Path;

use re_chunk::{Chunk, ChunkId, RowId};
use re_log_encoding::{CrateVersion, DecoderApp, EncodingOptions};
use re_log_types::{
    ApplicationId, LogMsg, SetStoreInfo, StoreId, StoreInfo, StoreKind, StoreSource, TimePoint, Timeline,
};
use re_sdk_types::archetypes::{Arrows3D, Boxes3D, EncodedImage, LineStrips3D, Scalars, TextDocument, ViewCoordinates};
use re_sdk_types::components::{Color, FillMode, MediaType};
use re_sdk_types::datatypes::Quaternion;

use crate::record::{EpisodeRow, IntactRun, PolicyStep, RecordError, StepRow, read_intact_run, scene_of};
use crate::render::{RenderSettings, Renderer, default_textures, render_top_down};
use crate::sim::AgentPose;

/// The Rerun release whose crates write the file.
pub const RERUN_VERSION: &str = "0.36";

/// What an export wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RerunExport {
    /// Episodes exported.
    pub episodes: usize,
    /// Steps exported.
    pub steps: usize,
    /// The recording id (the run's content hash).
    pub recording_id: String,
}

/// What a `.rrd` file holds, as Rerun's decoder reads it back.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RrdSummary {
    /// Application id of the (single) recording.
    pub application_id: String,
    /// Recording id.
    pub recording_id: String,
    /// Rows per entity path.
    pub rows: BTreeMap<String, usize>,
    /// Names of the timelines used.
    pub timelines: Vec<String>,
}

/// Exports the complete, intact run in `dir` (the episodes `only`, or all) to the new file `out`;
/// a recorded house evaluation (`house.json`) is exported by [`super::rerun_house`].
pub fn export_rerun(dir: &Path, only: &[usize], out: &Path) -> Result<RerunExport, RecordError> {
    if crate::objectnav::is_house_run(dir) {
        return super::rerun_house::export_house_rerun(dir, only, out);
    }
    let run = read_intact_run(dir)?;
    let range = run.manifest.config.episode_range();
    if let Some(k) = only.iter().find(|&&k| !range.contains(&k)) {
        return Err(RecordError::Input(format!(
            "episode {k} is not in {} (accepted: {}..{})",
            dir.display(),
            range.start,
            range.end
        )));
    }
    write_new(out, |out| write_rrd(&run, only, out))
}

/// Runs `write` into the new file `out`, removing what it left when it fails.
pub(super) fn write_new(
    out: &Path,
    write: impl FnOnce(&Path) -> Result<RerunExport, RecordError>,
) -> Result<RerunExport, RecordError> {
    if out.exists() {
        return Err(RecordError::output(out, "already exists (accepted: a new file)"));
    }
    let result = write(out);
    if result.is_err() {
        let _ = std::fs::remove_file(out);
    }
    result
}

/// An open `.rrd` file: one recording whose ids derive from `content_hash`, chunks appended in
/// order.
pub(super) struct RrdWriter {
    encoder: re_log_encoding::Encoder<BufWriter<File>>,
    store_id: StoreId,
    out: std::path::PathBuf,
    /// The ids of the rows and chunks to come.
    pub ids: Ids,
}

impl RrdWriter {
    /// Creates `out` and writes the recording's store info.
    pub fn create(out: &Path, content_hash: &str) -> Result<Self, RecordError> {
        let application = ApplicationId::try_new(format!("vsn-{}", &content_hash[..content_hash.len().min(12)]))
            .map_err(|e| RecordError::failed("Rerun export", format!("application id: {e}")))?;
        let store_id = StoreId::new(StoreKind::Recording, application, content_hash.to_string());
        let file = File::create(out).map_err(|e| RecordError::io(out, e))?;
        let encoder = re_log_encoding::Encoder::new_eager(
            CrateVersion::LOCAL,
            EncodingOptions::PROTOBUF_COMPRESSED,
            BufWriter::new(file),
        )
        .map_err(|e| RecordError::io(out, format!("Rerun encoder: {e}")))?;
        let info = StoreInfo::new(store_id.clone(), StoreSource::Other(format!("vsn {}", env!("CARGO_PKG_VERSION"))));
        let mut writer = RrdWriter { encoder, store_id, out: out.to_path_buf(), ids: Ids::default() };
        let msg = LogMsg::SetStoreInfo(SetStoreInfo { row_id: writer.ids.row().as_tuid(), info });
        writer.encoder.append(&msg).map_err(|e| writer.error(&e))?;
        Ok(writer)
    }

    fn error(&self, e: &dyn std::fmt::Display) -> RecordError {
        RecordError::io(&self.out, format!("Rerun encoder: {e}"))
    }

    /// Appends `chunks`, in order.
    pub fn append(&mut self, chunks: Vec<Chunk>) -> Result<(), RecordError> {
        for chunk in chunks {
            let msg = chunk.to_arrow_msg().map_err(|e| self.error(&e))?;
            self.encoder.append(&LogMsg::ArrowMsg(self.store_id.clone(), msg)).map_err(|e| self.error(&e))?;
        }
        Ok(())
    }

    /// Ends the file.
    pub fn finish(mut self) -> Result<(), RecordError> {
        self.encoder.finish().map_err(|e| self.error(&e))
    }
}

/// Builds the chunks of a run and encodes them.
fn write_rrd(run: &IntactRun, only: &[usize], out: &Path) -> Result<RerunExport, RecordError> {
    let content_hash = run.manifest.content_hash.clone().unwrap_or_default();
    let mut writer = RrdWriter::create(out, &content_hash)?;
    let mut chunks = static_chunks(&mut writer.ids, run)?;
    let mut exported = RerunExport { episodes: 0, steps: 0, recording_id: content_hash };
    for (steps, row) in &run.episodes {
        if !only.is_empty() && !only.contains(&(row.episode_index as usize)) {
            continue;
        }
        chunks.extend(episode_chunks(&mut writer.ids, run, steps, row)?);
        exported.episodes += 1;
        exported.steps += steps.len();
        writer.append(std::mem::take(&mut chunks))?;
    }
    writer.append(chunks)?;
    writer.finish()?;
    Ok(exported)
}

/// Row and chunk ids counting up from fixed starting values (Rerun orders rows by id).
#[derive(Default)]
pub(super) struct Ids {
    rows: u64,
    chunks: u64,
}

impl Ids {
    /// The next row id.
    pub fn row(&mut self) -> RowId {
        self.rows += 1;
        RowId::from_u128((1u128 << 64) | u128::from(self.rows))
    }

    /// The next chunk id.
    pub fn chunk(&mut self) -> ChunkId {
        self.chunks += 1;
        ChunkId::from_u128((1u128 << 64) | u128::from(self.chunks))
    }
}

/// A chunk builder error as a record error.
pub(super) fn chunk_error(e: impl std::fmt::Display) -> RecordError {
    RecordError::failed("Rerun export", format!("building a chunk: {e}"))
}

/// The static entities: the world's axes and the manifest summary.
fn static_chunks(ids: &mut Ids, run: &IntactRun) -> Result<Vec<Chunk>, RecordError> {
    let m = &run.manifest;
    let c = &m.config;
    let text = format!(
        "# vsn run\n\n| | |\n|---|---|\n| test set | `{}` |\n| agent | `{}` |\n| seed | {} |\n| reward | `{}` |\n\
         | episodes | {:?} |\n| content hash | `{}` |\n| manifest SHA-256 | `{}` |\n| vsn | {} ({}) |\n",
        c.testset,
        c.agent,
        c.seed,
        c.reward,
        c.episode_range(),
        m.content_hash.as_deref().unwrap_or("-"),
        m.manifest_sha256.as_deref().unwrap_or("-"),
        m.vsn_version,
        m.git_revision,
    );
    let world = Chunk::builder_with_id(ids.chunk(), "world")
        .with_archetype(ids.row(), TimePoint::default(), &ViewCoordinates::RIGHT_HAND_Y_UP())
        .build()
        .map_err(chunk_error)?;
    let manifest = Chunk::builder_with_id(ids.chunk(), "run/manifest")
        .with_archetype(
            ids.row(),
            TimePoint::default(),
            &TextDocument::new(text).with_media_type(MediaType::markdown()),
        )
        .build()
        .map_err(chunk_error)?;
    Ok(vec![world, manifest])
}

/// The time of a step on the three timelines.
fn time_of(step: &StepRow) -> TimePoint {
    TimePoint::default()
        .with(Timeline::new_sequence("step"), step.index)
        .with(Timeline::new_sequence("frame"), step.frame_index)
        .with(Timeline::new_sequence("episode"), step.episode_index)
}

/// A colour from linear 0..1 RGB.
pub(super) fn color(rgb: [f64; 3]) -> Color {
    let byte = |v: f64| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    Color::from_rgb(byte(rgb[0]), byte(rgb[1]), byte(rgb[2]))
}

/// The PNG of an image, as a Rerun encoded image.
pub(super) fn png_image(png: Vec<u8>) -> EncodedImage {
    EncodedImage::new(png).with_media_type(MediaType::png())
}

/// The chunks of one episode: its maze, path and map at its first step, per-step entities,
/// and its results at its last step.
fn episode_chunks(
    ids: &mut Ids,
    run: &IntactRun,
    steps: &[StepRow],
    row: &EpisodeRow,
) -> Result<Vec<Chunk>, RecordError> {
    let (Some(first), Some(last)) = (steps.first(), steps.last()) else {
        return Ok(Vec::new());
    };
    let source = run.manifest.config.maze_source()?;
    let scene = scene_of(&source, row).ok_or_else(|| {
        RecordError::Input(format!("episode {}: its maze is not in the run's test set", row.episode_index))
    })?;
    let start = time_of(first);
    let mut chunks = Vec::new();
    let solids = scene.solids();
    let half_yaw = |yaw: f64| (core_math::sin(yaw / 2.0) as f32, core_math::cos(yaw / 2.0) as f32);
    let maze = Boxes3D::from_centers_and_sizes(
        solids.iter().map(|s| s.centre.map(|v| v as f32)),
        solids.iter().map(|s| s.size.map(|v| v as f32)),
    )
    .with_quaternions(solids.iter().map(|s| {
        let (sin, cos) = half_yaw(s.yaw);
        Quaternion::from_xyzw([0.0, sin, 0.0, cos])
    }))
    .with_colors(solids.iter().map(|s| color(s.kind.display_rgb())))
    .with_fill_mode(FillMode::Solid);
    chunks.push(one_row(ids, "world/maze", &start, &maze)?);
    let path: Vec<[f32; 3]> = steps.iter().map(|s| [s.pose[0] as f32, 0.05, s.pose[1] as f32]).collect();
    let strip = LineStrips3D::new([path]).with_colors([Color::from_rgb(26, 102, 255)]).with_radii([0.03]);
    chunks.push(one_row(ids, "world/trajectory", &start, &strip)?);
    let poses: Vec<AgentPose> =
        steps.iter().map(|s| AgentPose { x: s.pose[0], z: s.pose[1], dir: s.pose[2] }).collect();
    let map = render_top_down(&scene, &poses, 40.0).to_png().map_err(|e| RecordError::failed("Rerun export", e))?;
    chunks.push(one_row(ids, "map", &start, &png_image(map))?);

    let mut agent = Chunk::builder_with_id(ids.chunk(), "world/agent");
    for (s, p) in steps.iter().zip(&poses) {
        let (dx, dz) = (core_math::cos(p.dir) * 0.6, -core_math::sin(p.dir) * 0.6);
        let arrow = Arrows3D::from_vectors([[dx as f32, 0.0, dz as f32]])
            .with_origins([[p.x as f32, 0.1, p.z as f32]])
            .with_colors([Color::from_rgb(20, 150, 60)]);
        agent = agent.with_archetype(ids.row(), time_of(s), &arrow);
    }
    chunks.push(agent.build().map_err(chunk_error)?);
    chunks.push(ego_chunk(ids, run, &scene, steps, &poses)?);

    let returns: Vec<f64> = steps
        .iter()
        .scan(0.0, |total, s| {
            *total += s.reward;
            Some(*total)
        })
        .collect();
    let series: [(&str, &dyn Fn(usize) -> f64); 4] = [
        ("metrics/reward", &|i| steps[i].reward),
        ("metrics/return", &|i| returns[i]),
        ("metrics/distance", &|i| steps[i].distance),
        ("metrics/action", &|i| steps[i].action.map_or(f64::NAN, |a| a as f64)),
    ];
    for (name, value) in series {
        let mut b = Chunk::builder_with_id(ids.chunk(), name);
        for (i, s) in steps.iter().enumerate() {
            b = b.with_archetype(ids.row(), time_of(s), &Scalars::single(value(i)));
        }
        chunks.push(b.build().map_err(chunk_error)?);
    }
    if steps.iter().any(|s| s.policy.is_some()) {
        type Of = fn(&PolicyStep) -> f64;
        let policy: [(&str, Of); 5] = [
            ("policy/p_turn_left", |p| f64::from(p.probs[0])),
            ("policy/p_turn_right", |p| f64::from(p.probs[1])),
            ("policy/p_move_forward", |p| f64::from(p.probs[2])),
            ("policy/value", |p| f64::from(p.value)),
            ("policy/exploratory", |p| if p.exploratory { 1.0 } else { 0.0 }),
        ];
        for (name, value) in policy {
            let mut b = Chunk::builder_with_id(ids.chunk(), name);
            for s in steps {
                if let Some(p) = &s.policy {
                    b = b.with_archetype(ids.row(), time_of(s), &Scalars::single(value(p)));
                }
            }
            chunks.push(b.build().map_err(chunk_error)?);
        }
    }
    let end = time_of(last);
    let results = [
        ("episodes/success", if row.success { 1.0 } else { 0.0 }),
        ("episodes/length", row.length as f64),
        ("episodes/spl", row.spl),
        ("episodes/return", row.episode_return),
    ];
    for (name, value) in results {
        chunks.push(one_row(ids, name, &end, &Scalars::single(value))?);
    }
    Ok(chunks)
}

/// A chunk of one row.
pub(super) fn one_row(
    ids: &mut Ids,
    entity: &str,
    time: &TimePoint,
    archetype: &dyn re_sdk_types::AsComponents,
) -> Result<Chunk, RecordError> {
    Chunk::builder_with_id(ids.chunk(), entity)
        .with_archetype(ids.row(), time.clone(), archetype)
        .build()
        .map_err(chunk_error)
}

/// The egocentric frames: the stored PNGs, or, for a run that stores none, frames rendered
/// at the run's observation size (80×60 when it has none) with the default textures.
fn ego_chunk(
    ids: &mut Ids,
    run: &IntactRun,
    scene: &crate::world::Scene,
    steps: &[StepRow],
    poses: &[AgentPose],
) -> Result<Chunk, RecordError> {
    let [w, h] = run.manifest.config.observe.unwrap_or([80, 60]);
    let renderer = Renderer::new(scene, default_textures(), RenderSettings::sized(w, h));
    let mut ego = Chunk::builder_with_id(ids.chunk(), "ego");
    for (s, p) in steps.iter().zip(poses) {
        let png = match &s.image_png {
            Some(png) => png.clone(),
            None => renderer.render(p).to_png().map_err(|e| RecordError::failed("Rerun export", e))?,
        };
        ego = ego.with_archetype(ids.row(), time_of(s), &png_image(png));
    }
    ego.build().map_err(chunk_error)
}

/// Reads a `.rrd` file back with Rerun's decoder: its recording and the rows of every entity.
pub fn read_rrd(path: &Path) -> Result<RrdSummary, RecordError> {
    let file = File::open(path).map_err(|e| RecordError::io(path, e))?;
    let size = file.metadata().map_err(|e| RecordError::io(path, e))?.len();
    let mut summary = RrdSummary::default();
    let mut timelines = std::collections::BTreeSet::new();
    let mut messages = DecoderApp::decode_lazy(BufReader::new(file));
    for msg in messages.by_ref() {
        let msg = msg.map_err(|e| RecordError::corrupt(path, format!("not a readable Rerun file ({e})")))?;
        match msg {
            LogMsg::SetStoreInfo(info) => {
                let id = &info.info.store_id;
                summary.application_id = id.application_id().to_string();
                summary.recording_id = id.recording_id().to_string();
            }
            LogMsg::ArrowMsg(_, arrow) => {
                let chunk = Chunk::from_arrow_msg(&arrow).map_err(|e| RecordError::corrupt(path, e))?;
                *summary.rows.entry(chunk.entity_path().to_string()).or_default() += chunk.num_rows();
                timelines.extend(chunk.timelines().keys().map(|t| t.to_string()));
            }
            LogMsg::BlueprintActivationCommand(_) => {}
        }
    }
    // Rerun's decoder ends quietly at a message cut short: a file must decode to its last byte.
    let read = messages.num_bytes_processed();
    if read != size {
        return Err(RecordError::corrupt(path, format!("truncated Rerun file: {read} of {size} bytes decode")));
    }
    summary.timelines = timelines.into_iter().collect();
    Ok(summary)
}
