//! A recorded house evaluation (`vsn house eval --out RUN`) as a Rerun recording, through the
//! same writer as a maze run ([`super::rerun`]).
//!
//! Entities, per exported episode:
//!
//! ```text
//! world                 view coordinates (y up, right-handed), static
//! world/house           Mesh3D: the house as the agent sees it, ceilings left out (first step)
//! world/view_points     Points3D: the goal's view points                          (first step)
//! world/trajectory      LineStrips3D: the whole path                              (first step)
//! world/agent           Arrows3D: position and heading                            (every step)
//! ego                   EncodedImage (PNG): the agent's view, at its pitch        (every step)
//! map                   EncodedImage (PNG): top-down map, view points and path    (first step)
//! metrics/reward, metrics/return, metrics/dtg, metrics/pitch, metrics/action   Scalars (every step)
//! episodes/success, episodes/length, episodes/soft_spl, episodes/spl_oracle    Scalars (last step)
//! run/manifest          TextDocument (markdown), static
//! ```
//!
//! Timelines as a maze run's: `step` (the run's global step index), `frame` (the step within its
//! episode) and `episode`. The recording id is the run's content hash, so two
//! exports give the same chunks.

use std::path::Path;

use re_chunk::Chunk;
use re_log_types::{TimePoint, Timeline};
use re_sdk_types::archetypes::{Arrows3D, LineStrips3D, Mesh3D, Points3D, Scalars, TextDocument, ViewCoordinates};
use re_sdk_types::components::{Color, MediaType};

use super::rerun::{RerunExport, RrdWriter, chunk_error, one_row, png_image, write_new};
use crate::house::{Category, HouseWorld};
use crate::objectnav::{
    HouseRunManifest, IndoorStep, house_run_steps, read_house_manifest, recorded_house, recorded_source,
    verify_house_run,
};
use crate::record::RecordError;
use crate::render::{IndoorRenderer, render_house_top_down};

/// The frame size of the agent's view when the run rendered none (the paper's).
const EGO_SIZE: [usize; 2] = [224, 224];

/// Exports the intact house run in `dir` (the episodes `only`, or all) to the new file `out`.
pub(super) fn export_house_rerun(dir: &Path, only: &[usize], out: &Path) -> Result<RerunExport, RecordError> {
    if let Some(p) = verify_house_run(dir)?.first() {
        return Err(RecordError::Input(format!("{} is damaged: {p}", dir.display())));
    }
    let manifest = read_house_manifest(dir)?;
    let count = manifest.episodes.len();
    if let Some(k) = only.iter().find(|&&k| !manifest.episodes.iter().any(|e| e.episode == k)) {
        return Err(RecordError::Input(format!("episode {k} is not in {} (accepted: 0..{count})", dir.display())));
    }
    let source = recorded_source(dir, &manifest)?;
    let steps = house_run_steps(dir, &manifest)?;
    let recording_id = run_hash(&manifest);
    write_new(out, |out| {
        let mut writer = RrdWriter::create(out, &recording_id)?;
        let statics = static_chunks(&mut writer, &manifest)?;
        writer.append(statics)?;
        let mut exported = RerunExport { episodes: 0, steps: 0, recording_id: recording_id.clone() };
        let mut index = 0;
        for e in &manifest.episodes {
            let episode = steps.get(&e.episode).map_or(&[][..], Vec::as_slice);
            if only.is_empty() || only.contains(&e.episode) {
                let world = recorded_house(&source, dir, e)?;
                let goal = Category::parse_goal(&e.category).map_err(|err| RecordError::Input(err.to_string()))?;
                let at = Episode { index: e.episode, first_step: index, world: &world, goal, steps: episode };
                let chunks = episode_chunks(&mut writer, &manifest, &at, &e.result)?;
                writer.append(chunks)?;
                exported.episodes += 1;
                exported.steps += episode.len();
            }
            index += episode.len();
        }
        writer.finish()?;
        Ok(exported)
    })
}

/// The run's content hash: its manifest's, or for a run still being recorded the hash its
/// committed episodes chain to.
fn run_hash(m: &HouseRunManifest) -> String {
    let hashes: Vec<String> = m.episodes.iter().map(|e| e.episode_hash.clone()).collect();
    m.content_hash.clone().unwrap_or_else(|| crate::record::content_hash(&hashes))
}

/// The world's axes and the manifest's summary.
fn static_chunks(writer: &mut RrdWriter, m: &HouseRunManifest) -> Result<Vec<Chunk>, RecordError> {
    let text = format!(
        "# vsn house run\n\n| | |\n|---|---|\n| test set | `{}` |\n| fingerprint | `{}` |\n| agent | `{}` |\n\
         | seed | {} |\n| stop rule | {} |\n| success distance | {} m |\n| episodes | {} |\n\
         | content hash | `{}` |\n| vsn | {} |\n",
        m.run.episodes_name(),
        m.fingerprint,
        m.run.agent,
        m.run.seed,
        m.run.config.stop.name(),
        m.run.config.success_distance,
        m.episodes.len(),
        run_hash(m),
        m.vsn_version,
    );
    let ids = &mut writer.ids;
    let world = one_row(ids, "world", &TimePoint::default(), &ViewCoordinates::RIGHT_HAND_Y_UP())?;
    let doc = TextDocument::new(text).with_media_type(MediaType::markdown());
    Ok(vec![world, one_row(ids, "run/manifest", &TimePoint::default(), &doc)?])
}

/// One episode to export.
struct Episode<'a> {
    index: usize,
    /// The run's global index of its step 0.
    first_step: usize,
    world: &'a HouseWorld,
    goal: Category,
    steps: &'a [IndoorStep],
}

impl Episode<'_> {
    /// The time of its step `k` on the three timelines.
    fn time(&self, k: usize) -> TimePoint {
        TimePoint::default()
            .with(Timeline::new_sequence("step"), (self.first_step + k) as i64)
            .with(Timeline::new_sequence("frame"), k as i64)
            .with(Timeline::new_sequence("episode"), self.index as i64)
    }
}

/// The chunks of one episode.
fn episode_chunks(
    writer: &mut RrdWriter,
    m: &HouseRunManifest,
    e: &Episode,
    result: &crate::objectnav::HouseEpisodeResult,
) -> Result<Vec<Chunk>, RecordError> {
    let Some(last) = e.steps.len().checked_sub(1) else { return Ok(Vec::new()) };
    let ids = &mut writer.ids;
    let (start, end) = (e.time(0), e.time(last));
    let house = &e.world.house;
    let renderer = IndoorRenderer::new(house);
    let mut chunks = Vec::new();
    // The mesh the renderer draws, without the ceilings (which would hide the house from above).
    let triangles: Vec<_> = renderer.mesh().triangles.iter().filter(|t| t.normal[1] > -0.5).collect();
    let positions = triangles.iter().flat_map(|t| t.v.map(|v| v.map(|c| c as f32)));
    let colours = triangles.iter().flat_map(|t| [Color::from_rgb(t.rgb[0], t.rgb[1], t.rgb[2]); 3]);
    chunks.push(one_row(ids, "world/house", &start, &Mesh3D::new(positions).with_vertex_colors(colours))?);
    let goal = e.world.goal(e.goal);
    let view_points = goal.map_or(&[][..], |g| &g.view_points[..]);
    let points = Points3D::new(view_points.iter().map(|v| [v.position[0] as f32, 0.02, v.position[1] as f32]))
        .with_colors([Color::from_rgb(40, 200, 80)])
        .with_radii([0.03]);
    chunks.push(one_row(ids, "world/view_points", &start, &points)?);
    let path: Vec<[f32; 3]> = e.steps.iter().map(|s| [s.position[0] as f32, 0.05, s.position[1] as f32]).collect();
    let strip = LineStrips3D::new([path]).with_colors([Color::from_rgb(26, 102, 255)]).with_radii([0.02]);
    chunks.push(one_row(ids, "world/trajectory", &start, &strip)?);
    let flat: Vec<[f64; 2]> = e.steps.iter().map(|s| s.position).collect();
    let map = render_house_top_down(house, &e.world.grid, view_points, &flat, 40.0)
        .to_png()
        .map_err(|err| RecordError::failed("Rerun export", err))?;
    chunks.push(one_row(ids, "map", &start, &png_image(map))?);

    let size = m.run.config.observation.unwrap_or(EGO_SIZE);
    let (mut agent, mut ego) =
        (Chunk::builder_with_id(ids.chunk(), "world/agent"), Chunk::builder_with_id(ids.chunk(), "ego"));
    for (k, s) in e.steps.iter().enumerate() {
        let (dx, dz) = (core_math::cos(s.yaw) * 0.4, -core_math::sin(s.yaw) * 0.4);
        let arrow = Arrows3D::from_vectors([[dx as f32, 0.0, dz as f32]])
            .with_origins([[s.position[0] as f32, 0.1, s.position[1] as f32]])
            .with_colors([Color::from_rgb(20, 150, 60)]);
        agent = agent.with_archetype(ids.row(), e.time(k), &arrow);
        let frame = renderer.render(s.position, s.yaw, s.pitch, size);
        let png = frame.image.to_png().map_err(|err| RecordError::failed("Rerun export", err))?;
        ego = ego.with_archetype(ids.row(), e.time(k), &png_image(png));
    }
    chunks.push(agent.build().map_err(chunk_error)?);
    chunks.push(ego.build().map_err(chunk_error)?);

    let returns: Vec<f64> = e
        .steps
        .iter()
        .scan(0.0, |total, s| {
            *total += s.reward;
            Some(*total)
        })
        .collect();
    let rule = m.run.config.stop;
    let series: [(&str, &dyn Fn(usize) -> f64); 5] = [
        ("metrics/reward", &|k| e.steps[k].reward),
        ("metrics/return", &|k| returns[k]),
        ("metrics/dtg", &|k| e.steps[k].dtg),
        ("metrics/pitch", &|k| e.steps[k].pitch.to_degrees()),
        ("metrics/action", &|k| e.steps[k].action.map_or(f64::NAN, |a| a.id(rule) as f64)),
    ];
    for (name, value) in series {
        let mut b = Chunk::builder_with_id(ids.chunk(), name);
        for k in 0..e.steps.len() {
            b = b.with_archetype(ids.row(), e.time(k), &Scalars::single(value(k)));
        }
        chunks.push(b.build().map_err(chunk_error)?);
    }
    let results = [
        ("episodes/success", if result.success { 1.0 } else { 0.0 }),
        ("episodes/length", result.steps as f64),
        ("episodes/soft_spl", result.soft_spl),
        ("episodes/spl_oracle", result.spl_oracle),
    ];
    for (name, value) in results {
        chunks.push(one_row(ids, name, &end, &Scalars::single(value))?);
    }
    Ok(chunks)
}
