//! A run of any task as a Rerun recording (`vsn export rerun RUN --out run.rrd`), written with
//! Rerun's own chunk and RRD encoder crates (the `rerun` feature).
//!
//! Entities, per exported episode:
//!
//! ```text
//! world                 view coordinates (y up, right-handed: the task's frame), static
//! world/maze            Boxes3D: floors, walls, the red box              (a maze, first step)
//! world/house           Mesh3D: the house as the agent sees it, no ceilings (a house, first step)
//! world/view_points     Points3D: the goal's view points                  (a house, first step)
//! world/trajectory      LineStrips3D: the whole path                     (first step)
//! world/agent           Arrows3D: position and heading                   (every step)
//! ego                   EncodedImage (PNG): the agent's view             (every step)
//! map                   EncodedImage (PNG): top-down map and path        (first step)
//! metrics/reward, metrics/return, metrics/action, and the task's own (a maze's distance,
//! a house's dtg and pitch)   Scalars (every step)
//! policy/p_ACTION, policy/value, policy/exploratory   Scalars (every step with an action, when
//!                       a policy acted)
//! episodes/...          Scalars: the task's measures                     (last step)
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
use re_sdk_types::archetypes::{
    Arrows3D, Boxes3D, EncodedImage, LineStrips3D, Mesh3D, Points3D, Scalars, TextDocument, ViewCoordinates,
};
use re_sdk_types::components::{Color, FillMode, MediaType};
use re_sdk_types::datatypes::Quaternion;

use crate::on_run;
use crate::record::{RecordError, Run, open_run, read_intact};
use crate::render::{Image, IndoorRenderer, RenderSettings, Renderer, default_textures};
use crate::sim::AgentPose;
use crate::task::house::{HouseEpisodeRow, HouseRunConfig, HouseStepRow};
use crate::task::maze::{EpisodeRow, RunConfig, StepRow, scene_of};
use crate::task::{EpisodeRecord, Maze, ObjectNav, RunSettings, StepRecord, Task};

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

/// Exports the complete, intact run in `dir` (the episodes `only`, or all) to the new file `out`.
pub fn export_rerun(
    dir: &Path,
    only: &[usize],
    out: &Path,
    on_episode: &(dyn Fn() + Sync),
) -> Result<RerunExport, RecordError> {
    on_run!(open_run(dir)?, run => export_run(&run, only, out, on_episode), dir => Err(RecordError::Input(format!(
        "{} is a training run (accepted: a recorded run)",
        dir.display()
    ))))
}

/// Exports `run`: its episodes `only` (all when empty).
fn export_run<T: RerunTask>(
    run: &Run<T>,
    only: &[usize],
    out: &Path,
    on_episode: &(dyn Fn() + Sync),
) -> Result<RerunExport, RecordError> {
    let episodes = read_intact(run, on_episode)?;
    let range = run.manifest.config.episode_range();
    if let Some(k) = only.iter().find(|&&k| !range.contains(&k)) {
        return Err(RecordError::Input(format!(
            "episode {k} is not in {} (accepted: {}..{})",
            run.dir.display(),
            range.start,
            range.end
        )));
    }
    write_new(out, |out| {
        let content_hash = run.manifest.content_hash.clone().unwrap_or_default();
        let mut writer = RrdWriter::create(out, &content_hash)?;
        let statics = static_chunks(&mut writer.ids, run)?;
        writer.append(statics)?;
        let source = T::source(&run.manifest.config)?;
        let mut exported = RerunExport { episodes: 0, steps: 0, recording_id: content_hash };
        // One part in memory at a time.
        for episode in episodes {
            let (steps, row) = episode?;
            if !only.is_empty() && !only.contains(&(row.episode_index() as usize)) {
                continue;
            }
            let chunks = episode_chunks::<T>(&mut writer.ids, run, &source, (&steps, &row))?;
            writer.append(chunks)?;
            exported.episodes += 1;
            exported.steps += steps.len();
        }
        writer.finish()?;
        Ok(exported)
    })
}

/// Runs `write` into the new file `out`, which appears only once it is whole ([`crate::output`]).
fn write_new(
    out: &Path,
    write: impl FnOnce(&Path) -> Result<RerunExport, RecordError>,
) -> Result<RerunExport, RecordError> {
    if out.exists() {
        return Err(RecordError::output(out, "already exists (accepted: a new file)"));
    }
    crate::output::write_whole(out, write, RecordError::io)
}

/// An open `.rrd` file: one recording whose ids derive from `content_hash`, chunks appended in
/// order.
struct RrdWriter {
    encoder: re_log_encoding::Encoder<BufWriter<File>>,
    store_id: StoreId,
    out: std::path::PathBuf,
    /// The ids of the rows and chunks to come.
    ids: Ids,
}

impl RrdWriter {
    /// Creates `out` and writes the recording's store info.
    fn create(out: &Path, content_hash: &str) -> Result<Self, RecordError> {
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
    fn append(&mut self, chunks: Vec<Chunk>) -> Result<(), RecordError> {
        for chunk in chunks {
            let msg = chunk.to_arrow_msg().map_err(|e| self.error(&e))?;
            self.encoder.append(&LogMsg::ArrowMsg(self.store_id.clone(), msg)).map_err(|e| self.error(&e))?;
        }
        Ok(())
    }

    /// Ends the file.
    fn finish(mut self) -> Result<(), RecordError> {
        self.encoder.finish().map_err(|e| self.error(&e))
    }
}

/// Row and chunk ids counting up from fixed starting values (Rerun orders rows by id).
#[derive(Default)]
struct Ids {
    rows: u64,
    chunks: u64,
}

impl Ids {
    /// The next row id.
    fn row(&mut self) -> RowId {
        self.rows += 1;
        RowId::from_u128((1u128 << 64) | u128::from(self.rows))
    }

    /// The next chunk id.
    fn chunk(&mut self) -> ChunkId {
        self.chunks += 1;
        ChunkId::from_u128((1u128 << 64) | u128::from(self.chunks))
    }
}

/// A chunk builder error as a record error.
fn chunk_error(e: impl std::fmt::Display) -> RecordError {
    RecordError::failed("Rerun export", format!("building a chunk: {e}"))
}

/// A task as the Rerun export draws it: its world at an episode's first step, the agent's view
/// when a run stores none, and its own per-step series.
trait RerunTask: Task {
    /// The names of the action ids under `config` (the policy series' names).
    fn action_names(config: &Self::Config) -> Vec<&'static str>;
    /// The chunks of an episode's world (in its frame) at `start`.
    fn world(
        ids: &mut Ids,
        source: &Self::Source,
        row: &Self::Episode,
        start: &TimePoint,
    ) -> Result<Vec<Chunk>, RecordError>;
    /// Draws the agent's view at each step of an episode (for runs that store no frames).
    fn views(
        source: &Self::Source,
        config: &Self::Config,
        row: &Self::Episode,
        steps: &[Self::Step],
    ) -> Result<Vec<Image>, RecordError>;
    /// The task's own series: name and the value at each step.
    fn series(steps: &[Self::Step]) -> Vec<(&'static str, Vec<f64>)>;
}

impl RerunTask for Maze {
    fn action_names(_config: &RunConfig) -> Vec<&'static str> {
        vec!["turn_left", "turn_right", "move_forward"]
    }

    fn world(
        ids: &mut Ids,
        source: &crate::world::MazeSource,
        row: &EpisodeRow,
        start: &TimePoint,
    ) -> Result<Vec<Chunk>, RecordError> {
        let scene = scene_of(source, row).ok_or_else(|| {
            RecordError::Input(format!("episode {}: its maze is not in the run's test set", row.episode_index))
        })?;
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
        Ok(vec![one_row(ids, "world/maze", start, &maze)?])
    }

    /// Frames rendered at the run's observation size (80×60 when it has none) with the default
    /// textures.
    fn views(
        source: &crate::world::MazeSource,
        config: &RunConfig,
        row: &EpisodeRow,
        steps: &[StepRow],
    ) -> Result<Vec<Image>, RecordError> {
        let scene = scene_of(source, row).ok_or_else(|| {
            RecordError::Input(format!("episode {}: its maze is not in the test set", row.episode_index))
        })?;
        let [w, h] = config.observe.unwrap_or([80, 60]);
        let renderer = Renderer::new(&scene, default_textures(), RenderSettings::sized(w, h));
        Ok(steps.iter().map(|s| renderer.render(&AgentPose { x: s.pose[0], z: s.pose[1], dir: s.pose[2] })).collect())
    }

    fn series(steps: &[StepRow]) -> Vec<(&'static str, Vec<f64>)> {
        vec![("metrics/distance", steps.iter().map(|s| s.distance).collect())]
    }
}

impl RerunTask for ObjectNav {
    fn action_names(config: &HouseRunConfig) -> Vec<&'static str> {
        let moves = ["move_forward", "turn_left", "turn_right", "look_up", "look_down"];
        match config.task.stop {
            crate::objectnav::StopRule::Oracle => moves.to_vec(),
            crate::objectnav::StopRule::Action => std::iter::once("stop").chain(moves).collect(),
        }
    }

    /// The mesh the renderer draws, without the ceilings (which would hide the house from
    /// above), and the goal's view points.
    fn world(
        ids: &mut Ids,
        source: &std::sync::Arc<crate::task::house::HouseSource>,
        row: &HouseEpisodeRow,
        start: &TimePoint,
    ) -> Result<Vec<Chunk>, RecordError> {
        let (world, episode) = source.episode(row.episode_index as usize)?;
        let renderer = IndoorRenderer::new(&world.house);
        let triangles: Vec<_> = renderer.mesh().triangles.iter().filter(|t| t.normal[1] > -0.5).collect();
        let positions = triangles.iter().flat_map(|t| t.v.map(|v| v.map(|c| c as f32)));
        let colours = triangles.iter().flat_map(|t| [Color::from_rgb(t.rgb[0], t.rgb[1], t.rgb[2]); 3]);
        let mesh = one_row(ids, "world/house", start, &Mesh3D::new(positions).with_vertex_colors(colours))?;
        let view_points = world.goal(episode.category).map_or(&[][..], |g| &g.view_points[..]);
        let points = Points3D::new(view_points.iter().map(|v| [v.position[0] as f32, 0.02, v.position[1] as f32]))
            .with_colors([Color::from_rgb(40, 200, 80)])
            .with_radii([0.03]);
        Ok(vec![mesh, one_row(ids, "world/view_points", start, &points)?])
    }

    /// Frames at the run's observation size (224×224, the paper's, when it has none).
    fn views(
        source: &std::sync::Arc<crate::task::house::HouseSource>,
        config: &HouseRunConfig,
        row: &HouseEpisodeRow,
        steps: &[HouseStepRow],
    ) -> Result<Vec<Image>, RecordError> {
        let (world, _) = source.episode(row.episode_index as usize)?;
        let renderer = IndoorRenderer::new(&world.house);
        let size = config.task.observation.unwrap_or([224, 224]);
        Ok(steps.iter().map(|s| renderer.render([s.pose[0], s.pose[1]], s.pose[2], s.pitch, size).image).collect())
    }

    fn series(steps: &[HouseStepRow]) -> Vec<(&'static str, Vec<f64>)> {
        vec![
            ("metrics/dtg", steps.iter().map(|s| s.dtg).collect()),
            ("metrics/pitch", steps.iter().map(|s| s.pitch.to_degrees()).collect()),
        ]
    }
}

/// The static entities: the world's axes and the manifest summary.
fn static_chunks<T: Task>(ids: &mut Ids, run: &Run<T>) -> Result<Vec<Chunk>, RecordError> {
    let m = &run.manifest;
    let c = &m.config;
    let text = format!(
        "# vsn {} run\n\n| | |\n|---|---|\n| test set | `{}` |\n| fingerprint | `{}` |\n| agent | `{}` |\n| seed | {} |\n\
         | episodes | {:?} |\n| content hash | `{}` |\n| manifest SHA-256 | `{}` |\n| vsn | {} ({}) |\n",
        T::NAME,
        c.episodes_name(),
        m.testset_fingerprint,
        c.agent_label(),
        c.seed(),
        c.episode_range(),
        m.content_hash.as_deref().unwrap_or("-"),
        m.manifest_sha256.as_deref().unwrap_or("-"),
        m.vsn_version,
        m.git_revision,
    );
    let world = one_row(ids, "world", &TimePoint::default(), &ViewCoordinates::RIGHT_HAND_Y_UP())?;
    let doc = TextDocument::new(text).with_media_type(MediaType::markdown());
    Ok(vec![world, one_row(ids, "run/manifest", &TimePoint::default(), &doc)?])
}

/// The time of a step on the three timelines.
fn time_of(step: &impl StepRecord) -> TimePoint {
    TimePoint::default()
        .with(Timeline::new_sequence("step"), step.index())
        .with(Timeline::new_sequence("frame"), step.frame_index())
        .with(Timeline::new_sequence("episode"), step.episode_index())
}

/// A colour from linear 0..1 RGB.
fn color(rgb: [f64; 3]) -> Color {
    let byte = |v: f64| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    Color::from_rgb(byte(rgb[0]), byte(rgb[1]), byte(rgb[2]))
}

/// The PNG of an image, as a Rerun encoded image.
fn png_image(png: Vec<u8>) -> EncodedImage {
    EncodedImage::new(png).with_media_type(MediaType::png())
}

/// A scalar series as a chunk: one row per step.
fn series_chunk<S: StepRecord>(ids: &mut Ids, name: &str, steps: &[S], values: &[f64]) -> Result<Chunk, RecordError> {
    let mut b = Chunk::builder_with_id(ids.chunk(), name);
    for (s, v) in steps.iter().zip(values) {
        b = b.with_archetype(ids.row(), time_of(s), &Scalars::single(*v));
    }
    b.build().map_err(chunk_error)
}

/// The chunks of one episode: its world, path and map at its first step, per-step entities,
/// and its measures at its last step.
fn episode_chunks<T: RerunTask>(
    ids: &mut Ids,
    run: &Run<T>,
    source: &T::Source,
    (steps, row): (&[T::Step], &T::Episode),
) -> Result<Vec<Chunk>, RecordError> {
    let (Some(first), Some(last)) = (steps.first(), steps.last()) else {
        return Ok(Vec::new());
    };
    let failed = |e: &dyn std::fmt::Display| RecordError::failed("Rerun export", e);
    let start = time_of(first);
    let mut chunks = T::world(ids, source, row, &start)?;
    let path: Vec<[f32; 3]> = steps.iter().map(|s| [s.pose()[0] as f32, 0.05, s.pose()[1] as f32]).collect();
    let strip = LineStrips3D::new([path]).with_colors([Color::from_rgb(26, 102, 255)]).with_radii([0.03]);
    chunks.push(one_row(ids, "world/trajectory", &start, &strip)?);
    let map = T::top_down(source, row, steps)?.to_png().map_err(|e| failed(&e))?;
    chunks.push(one_row(ids, "map", &start, &png_image(map))?);

    let mut agent = Chunk::builder_with_id(ids.chunk(), "world/agent");
    for s in steps {
        let [x, z, yaw] = s.pose();
        let (dx, dz) = (core_math::cos(yaw) * 0.6, -core_math::sin(yaw) * 0.6);
        let arrow = Arrows3D::from_vectors([[dx as f32, 0.0, dz as f32]])
            .with_origins([[x as f32, 0.1, z as f32]])
            .with_colors([Color::from_rgb(20, 150, 60)]);
        agent = agent.with_archetype(ids.row(), time_of(s), &arrow);
    }
    chunks.push(agent.build().map_err(chunk_error)?);
    let drawn = if steps.iter().all(|s| s.image_png().is_some()) {
        Vec::new()
    } else {
        T::views(source, &run.manifest.config, row, steps)?
    };
    let mut ego = Chunk::builder_with_id(ids.chunk(), "ego");
    for (k, s) in steps.iter().enumerate() {
        let png = match (s.image_png(), drawn.get(k)) {
            (Some(png), _) => png.to_vec(),
            (None, Some(image)) => image.to_png().map_err(|e| failed(&e))?,
            (None, None) => return Err(failed(&format!("episode {}: no frame of step {k}", row.episode_index()))),
        };
        ego = ego.with_archetype(ids.row(), time_of(s), &png_image(png));
    }
    chunks.push(ego.build().map_err(chunk_error)?);

    let rewards: Vec<f64> = steps.iter().map(StepRecord::reward).collect();
    let returns: Vec<f64> = rewards
        .iter()
        .scan(0.0, |total, r| {
            *total += r;
            Some(*total)
        })
        .collect();
    let actions: Vec<f64> = steps.iter().map(|s| s.action().map_or(f64::NAN, |a| a as f64)).collect();
    let mut series = vec![("metrics/reward", rewards), ("metrics/return", returns)];
    series.extend(T::series(steps));
    series.push(("metrics/action", actions));
    for (name, values) in &series {
        chunks.push(series_chunk(ids, name, steps, values)?);
    }
    let with_policy: Vec<&T::Step> = steps.iter().filter(|s| s.policy().is_some()).collect();
    if !with_policy.is_empty() {
        let policy = |f: &dyn Fn(&crate::task::PolicyStep) -> f64| -> Vec<f64> {
            with_policy.iter().filter_map(|s| s.policy().map(|p| f(&p))).collect()
        };
        let owned: Vec<T::Step> = with_policy.iter().map(|s| (*s).clone()).collect();
        for (i, action) in T::action_names(&run.manifest.config).into_iter().enumerate() {
            let values = policy(&|p| p.probs.get(i).map_or(f64::NAN, |&v| f64::from(v)));
            chunks.push(series_chunk(ids, &format!("policy/p_{action}"), &owned, &values)?);
        }
        chunks.push(series_chunk(ids, "policy/value", &owned, &policy(&|p| f64::from(p.value)))?);
        chunks.push(series_chunk(ids, "policy/exploratory", &owned, &policy(&|p| f64::from(u8::from(p.exploratory))))?);
    }
    let end = time_of(last);
    for (name, value) in row.measures().0 {
        chunks.push(one_row(ids, &format!("episodes/{name}"), &end, &Scalars::single(value.as_f64()))?);
    }
    Ok(chunks)
}

/// A chunk of one row.
fn one_row(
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
