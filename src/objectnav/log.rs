//! `run.mcap` of a house run, built from its tables once the run is complete, one episode at a
//! time (so a merged run's log is the unsharded run's, byte for byte, and `verify` rebuilds it
//! into a hash to compare, in bounded memory): typed
//! channels `/vsn/house_step`, `/vsn/episode`, `/vsn/pose`, `/vsn/camera` (with images), and
//! for Foxglove's 3D panel `/tf` (the z-up world to the house's y-up frame) and `/vsn/scene`
//! (the house's walls and furniture as boxes, and the episode's path); JSON-encoded with the
//! JSON schemas of `schemas/`, one zstd chunk per episode.

use std::collections::BTreeMap;
use std::io::Write;

use base64::Engine;
use mcap::records::{MessageHeader, Metadata};
use mcap::write::NoSeek;
use serde_json::{Value, json};

use super::env::chain_step;
use super::run::{HouseRunManifest, LOG, RunEpisode};
use super::source::HouseSource;
use super::tables::HouseStepRow;
use crate::hash::hex;
use crate::house::House;
use crate::record::{RecordError, mcap_write_options};

/// Simulation time between steps, nanoseconds (log time = global step index × tick).
const TICK_NS: u64 = 100_000_000;

/// The channels of the log.
struct Channels {
    step: u16,
    episode: u16,
    pose: u16,
    camera: u16,
    transform: u16,
    scene: u16,
}

/// Writes the log of the run `manifest` over its episodes' `source` to `out`, each committed
/// episode's rows read by `rows_of` when its turn comes; returns `out`.
pub(super) fn write_house_log<W: Write>(
    out: W,
    manifest: &HouseRunManifest,
    source: &HouseSource,
    rows_of: &mut dyn FnMut(&RunEpisode) -> Result<Vec<HouseStepRow>, RecordError>,
) -> Result<W, RecordError> {
    let path = std::path::Path::new(LOG);
    let io = |e: mcap::McapError| RecordError::failed("writing the MCAP log", e);
    // Chunks are buffered (one episode's at most) rather than sought back to, so the log can
    // stream into a file or a hash alike.
    let mut w = mcap_write_options().disable_seeking(true).create(NoSeek::new(out)).map_err(io)?;
    let none = BTreeMap::new();
    let mut channel = |name: &str, schema: &str, topic: &str| -> Result<u16, RecordError> {
        let id = w.add_schema(name, "jsonschema", schema.as_bytes()).map_err(io)?;
        w.add_channel(id, topic, "json", &none).map_err(io)
    };
    let channels = Channels {
        step: channel("vsn.HouseStep", include_str!("../../schemas/vsn.HouseStep.json"), "/vsn/house_step")?,
        episode: channel(
            "vsn.HouseEpisodeEvent",
            include_str!("../../schemas/vsn.HouseEpisodeEvent.json"),
            "/vsn/episode",
        )?,
        pose: channel("foxglove.PoseInFrame", include_str!("../../schemas/foxglove.PoseInFrame.json"), "/vsn/pose")?,
        camera: channel(
            "foxglove.CompressedImage",
            include_str!("../../schemas/foxglove.CompressedImage.json"),
            "/vsn/camera",
        )?,
        transform: channel(
            "foxglove.FrameTransform",
            include_str!("../../schemas/foxglove.FrameTransform.json"),
            "/tf",
        )?,
        scene: channel("foxglove.SceneUpdate", include_str!("../../schemas/foxglove.SceneUpdate.json"), "/vsn/scene")?,
    };
    let header = json!({"schema": manifest.schema, "fingerprint": manifest.fingerprint, "run": manifest.run});
    let metadata = Metadata {
        name: "vsn.house_run".to_string(),
        metadata: BTreeMap::from([("run".to_string(), header.to_string())]),
    };
    w.write_metadata(&metadata).map_err(io)?;
    let mut sequence = 0u32;
    let mut put = |w: &mut mcap::Writer<_>, channel: u16, index: u64, data: &Value| {
        let t = index * TICK_NS;
        let header = MessageHeader { channel_id: channel, sequence, log_time: t, publish_time: t };
        sequence = sequence.wrapping_add(1);
        w.write_to_known_channel(&header, data.to_string().as_bytes()).map_err(io)
    };
    let mut index = 0u64;
    for e in &manifest.episodes {
        let steps = &rows_of(e)?;
        let world = super::run::recorded_house(source, path, e)?;
        let house = &world.house;
        let start = json!({"episode": e.episode, "event": "start", "house": e.house, "category": e.category});
        put(&mut w, channels.episode, index, &start)?;
        let half = std::f64::consts::FRAC_PI_4;
        let tf = json!({
            "timestamp": time(index), "parent_frame_id": "world", "child_frame_id": "house",
            "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
            "rotation": {"x": core_math::sin(half), "y": 0.0, "z": 0.0, "w": core_math::cos(half)},
        });
        put(&mut w, channels.transform, index, &tf)?;
        put(&mut w, channels.scene, index, &scene_update(index, "house", e, house_boxes(house), Vec::new()))?;
        let mut chain = [0u8; 32];
        for r in steps {
            let s = &r.step;
            chain = chain_step(&chain, s, manifest.run.config.stop);
            let at = index + s.step as u64;
            let msg = json!({
                "episode": e.episode, "step": s.step, "index": at,
                "action": s.action.map(|a| a.id(manifest.run.config.stop)),
                "x": s.position[0], "z": s.position[1], "yaw": s.yaw, "pitch": s.pitch, "reward": s.reward,
                "dtg": s.dtg, "collided": s.collided, "done": s.done, "success": s.success,
                "state_hash": hex(&chain), "observation_hash": s.observation_hash.map(|h| hex(&h)),
            });
            put(&mut w, channels.step, at, &msg)?;
            // The camera's orientation: yaw about y, then pitch about the agent's z (its left).
            let (sy, cy) = (core_math::sin(s.yaw / 2.0), core_math::cos(s.yaw / 2.0));
            let (sp, cp) = (core_math::sin(s.pitch / 2.0), core_math::cos(s.pitch / 2.0));
            let pose = json!({
                "timestamp": time(at), "frame_id": "house",
                "pose": {"position": {"x": s.position[0], "y": 0.0, "z": s.position[1]},
                         "orientation": {"x": sy * sp, "y": sy * cp, "z": cy * sp, "w": cy * cp}},
            });
            put(&mut w, channels.pose, at, &pose)?;
            if let Some(png) = &r.image_png {
                let image = json!({
                    "timestamp": time(at), "frame_id": "camera", "format": "png",
                    "data": base64::engine::general_purpose::STANDARD.encode(png),
                });
                put(&mut w, channels.camera, at, &image)?;
            }
        }
        let last = index + steps.last().map_or(0, |r| r.step.step as u64);
        let points: Vec<Value> =
            steps.iter().map(|r| json!({"x": r.step.position[0], "y": 0.05, "z": r.step.position[1]})).collect();
        let line = json!({
            "type": 0, "pose": identity_pose(), "thickness": 0.05, "scale_invariant": false,
            "points": points, "color": {"r": 0.1, "g": 0.4, "b": 1.0, "a": 1.0}, "colors": [], "indices": [],
        });
        put(&mut w, channels.scene, last, &scene_update(last, "path", e, Vec::new(), vec![line]))?;
        let end = json!({
            "episode": e.episode, "event": "end", "house": e.house, "category": e.category,
            "result": e.result, "episode_hash": e.episode_hash,
        });
        put(&mut w, channels.episode, last, &end)?;
        w.flush().map_err(io)?;
        index = last + 1;
    }
    w.finish().map_err(io)?;
    Ok(w.into_inner().into_inner())
}

/// A Foxglove time at global step `index`.
fn time(index: u64) -> Value {
    let t = index * TICK_NS;
    json!({"sec": t / 1_000_000_000, "nsec": t % 1_000_000_000})
}

fn identity_pose() -> Value {
    json!({"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}})
}

/// A house's walls and furniture as Foxglove cubes in its own (y-up) frame, each object in its
/// category's colour on the top-down map.
fn house_boxes(house: &House) -> Vec<Value> {
    let cube = |centre: [f64; 3], size: [f64; 3], yaw: f64, [r, g, b]: [u8; 3]| {
        let (s, c) = (core_math::sin(yaw / 2.0), core_math::cos(yaw / 2.0));
        let unit = |v: u8| f64::from(v) / 255.0;
        json!({
            "pose": {"position": {"x": centre[0], "y": centre[1], "z": centre[2]},
                     "orientation": {"x": 0.0, "y": s, "z": 0.0, "w": c}},
            "size": {"x": size[0], "y": size[1], "z": size[2]},
            "color": {"r": unit(r), "g": unit(g), "b": unit(b), "a": 1.0},
        })
    };
    let h = house.wall_height;
    let walls = house.walls.iter().map(|w| {
        let centre = [(w.min[0] + w.max[0]) / 2.0, h / 2.0, (w.min[1] + w.max[1]) / 2.0];
        cube(centre, [w.max[0] - w.min[0], h, w.max[1] - w.min[1]], 0.0, [222, 216, 200])
    });
    let objects = house.objects.iter().map(|o| {
        let f = &o.footprint;
        let centre = [f.center[0], o.height / 2.0, f.center[1]];
        cube(centre, [2.0 * f.half[0], o.height, 2.0 * f.half[1]], f.yaw, crate::render::map_colour(o.category))
    });
    walls.chain(objects).collect()
}

/// A `foxglove.SceneUpdate` with one entity in the house frame.
fn scene_update(index: u64, id: &str, e: &RunEpisode, cubes: Vec<Value>, lines: Vec<Value>) -> Value {
    json!({
        "deletions": [],
        "entities": [{
            "timestamp": time(index), "frame_id": "house", "id": id,
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": true,
            "metadata": [{"key": "episode", "value": e.episode.to_string()},
                         {"key": "house", "value": e.house.to_string()}],
            "arrows": [], "cubes": cubes, "spheres": [], "cylinders": [], "lines": lines,
            "triangles": [], "texts": [], "models": [],
        }],
    })
}
