//! The paper's maze task as a [`Task`]: a run of test mazes (or of the run's own maze stream)
//! by a seeded agent, its steps and episodes tables, its measures (success, steps, return, SPL,
//! DTG) and its log messages.

mod config;
mod play;
mod rows;

pub use config::RunConfig;
pub use play::{MazeEpisode, OnStep, Simulation, play_episode};
pub use rows::{EPISODES_SCHEMA, EpisodeRow, STEPS_SCHEMA, StepRow, read_episodes, read_steps};

use std::path::Path;

use serde_json::{Value, json};

use super::{
    DerivedSeed, Difference, RecordError, StepChannel, StepRecord, SummaryLine, Task, agent_node, json_member,
};
use crate::agent::{AgentKind, ExternalChoices};
use crate::hash::HexDigest;
use crate::render::{Image, render_top_down};
use crate::sim::AgentPose;
use crate::world::{MazeSource, Scene, Solid};

/// The maze task.
#[derive(Clone, Copy, Debug)]
pub struct Maze;

impl Task for Maze {
    const TAG: Option<&'static str> = None;
    const NAME: &'static str = "maze";
    const TABLES: [&'static str; 2] = [STEPS_SCHEMA, EPISODES_SCHEMA];
    const STEP_CHANNEL: StepChannel = StepChannel {
        versioned: "vsn.Step/1",
        schema_name: "vsn.Step",
        schema: include_str!("../../../schemas/vsn.Step.json"),
    };
    const EVENT_CHANNEL: StepChannel = StepChannel {
        versioned: "vsn.EpisodeEvent/1",
        schema_name: "vsn.EpisodeEvent",
        schema: include_str!("../../../schemas/vsn.EpisodeEvent.json"),
    };
    const FRAME: &'static str = "maze";
    const PLACE: &'static str = "maze_index";

    type Config = RunConfig;
    type Step = StepRow;
    type Episode = EpisodeRow;
    type Source = MazeSource;
    type Agent = AgentKind;
    type Simulation = Simulation;
    type Env = play::MazeEpisode;

    fn source(config: &RunConfig) -> Result<MazeSource, RecordError> {
        config.maze_source()
    }

    fn fingerprint(source: &MazeSource, config: &RunConfig) -> Result<String, RecordError> {
        Ok(source.fingerprint(config.episodes))
    }

    fn capacity(source: &MazeSource) -> usize {
        source.capacity()
    }

    /// The agent seed of every episode of the run (all of them, shard or not), then, for a run
    /// on its own maze stream, every episode's maze seed.
    fn derived_seeds(config: &RunConfig) -> Vec<DerivedSeed> {
        let mut seeds: Vec<_> = (0..config.episodes).map(|k| DerivedSeed::of(&agent_node(config.seed, k))).collect();
        if let Ok(source) = config.maze_source() {
            seeds.extend((0..config.episodes).filter_map(|k| source.maze_seed(k)).map(|node| DerivedSeed::of(&node)));
        }
        seeds
    }

    fn simulation(
        config: &RunConfig,
        _source: &MazeSource,
        agent: Option<AgentKind>,
    ) -> Result<Simulation, RecordError> {
        Simulation::new(config, agent)
    }

    fn external_agent(choices: ExternalChoices) -> AgentKind {
        AgentKind::External(std::sync::Arc::new(choices))
    }

    fn set_agent(simulation: &mut Simulation, agent: AgentKind) {
        simulation.set_agent(agent);
    }

    fn play(simulation: &Simulation, k: usize) -> Result<(Vec<StepRow>, EpisodeRow), RecordError> {
        simulation.episode(k)
    }

    fn env(simulation: &Simulation, k: usize) -> Result<play::MazeEpisode, RecordError> {
        simulation.env(k)
    }

    fn actions(_config: &RunConfig) -> usize {
        crate::env::Action::ALL.len()
    }

    fn steps_batch(rows: &[StepRow], policy: Option<usize>) -> Result<arrow_array::RecordBatch, RecordError> {
        rows::steps_batch(rows, policy)
    }

    fn steps_of_batch(batch: &arrow_array::RecordBatch, path: &Path) -> Result<Vec<StepRow>, RecordError> {
        rows::steps_of_batch(batch, path)
    }

    fn write_episodes(path: &Path, rows: &[EpisodeRow]) -> Result<(), RecordError> {
        rows::write_episodes(path, rows)
    }

    fn read_episodes(path: &Path) -> Result<Vec<EpisodeRow>, RecordError> {
        rows::read_episodes(path)
    }

    fn first_difference(a: &StepRow, b: &StepRow) -> Option<Difference> {
        rows::first_difference(a, b)
    }

    /// Every row's state hash is the chain of the rows up to it (recomputed); the row names its
    /// maze and test set.
    fn check_episode(config: &RunConfig, k: usize, steps: &[StepRow], row: &EpisodeRow) -> Vec<(&'static str, String)> {
        let mut problems = Vec::new();
        let mut chain = crate::env::StepChain::default();
        for s in steps {
            let action = s.action.map(|a| u8::try_from(a).ok().and_then(crate::env::Action::from_id));
            let Some(action) = action.map_or(Some(None), |a| a.map(Some)) else {
                problems.push((
                    "action",
                    format!("step {}: {:?} is not an action (accepted: 0, 1, 2)", s.frame_index, s.action),
                ));
                break;
            };
            chain.push(&crate::env::StepOutcome {
                step: usize::try_from(s.frame_index).unwrap_or(usize::MAX),
                action,
                pose: crate::sim::AgentPose { x: s.pose[0], z: s.pose[1], dir: s.pose[2] },
                reward: s.reward,
                done: s.done,
                success: s.success,
                reached: s.reached,
                observation_hash: s.observation_hash,
            });
            if chain.digest() != s.state_hash {
                problems.push((
                    "state_hash",
                    format!("step {}: not the chain of the rows up to it ({} recomputed)", s.frame_index, chain.hex()),
                ));
                break;
            }
        }
        if row.maze_index != k as i64 {
            problems.push(("maze_index", format!("{}, not {k}", row.maze_index)));
        }
        if row.testset != config.testset {
            problems.push(("testset", format!("'{}', not '{}'", row.testset, config.testset)));
        }
        problems
    }

    fn summary_lines(_config: &RunConfig) -> Vec<SummaryLine<EpisodeRow>> {
        vec![
            SummaryLine {
                key: "success",
                label: "success rate",
                table: true,
                value: |e| f64::from(u8::from(e.success)),
            },
            SummaryLine { key: "spe", label: "steps per episode", table: true, value: |e| e.length as f64 },
            SummaryLine { key: "reward", label: "episode reward", table: true, value: |e| e.episode_return },
            SummaryLine { key: "spl", label: "SPL", table: true, value: |e| e.spl },
            SummaryLine { key: "dtg", label: "DTG (m)", table: true, value: |e| e.dtg },
        ]
    }

    fn place(row: &EpisodeRow) -> i64 {
        row.maze_index
    }

    fn settings_line(c: &RunConfig) -> String {
        format!("{} reward · {} m / {}° · max {} steps", c.reward, c.forward_step, c.turn_step, c.max_steps)
    }

    fn settings_json(config: &RunConfig) -> serde_json::Map<String, Value> {
        let mut m = serde_json::Map::new();
        m.insert("reward_kind".into(), json!(config.reward));
        m.insert("forward_step".into(), json!(config.forward_step));
        m.insert("turn_step".into(), json!(config.turn_step));
        m.insert("max_steps".into(), json!(config.max_steps));
        m
    }

    fn episode_json(row: &EpisodeRow) -> Value {
        json!({
            "maze": row.maze_index, "steps": row.length, "reward": row.episode_return, "success": row.success,
            "reached": row.reached, "path_length": row.path_length, "shortest_path": row.shortest_path,
            "spl": row.spl, "dtg": row.dtg, "episode_hash": row.episode_hash,
        })
    }

    /// Its members in the order vsn has always written them.
    fn step_message(s: &StepRow) -> Vec<u8> {
        // Room for the longest: 17-digit numbers and both hashes.
        let mut b = Vec::with_capacity(448);
        json_member(&mut b, "{\"episode_index\":", s.episode_index);
        json_member(&mut b, ",\"frame_index\":", s.frame_index);
        json_member(&mut b, ",\"index\":", s.index);
        json_member(&mut b, ",\"action\":", s.action);
        json_member(&mut b, ",\"reward\":", s.reward);
        json_member(&mut b, ",\"done\":", s.done);
        json_member(&mut b, ",\"success\":", s.success);
        json_member(&mut b, ",\"reached\":", s.reached);
        json_member(&mut b, ",\"x\":", s.pose[0]);
        json_member(&mut b, ",\"z\":", s.pose[1]);
        json_member(&mut b, ",\"dir\":", s.pose[2]);
        json_member(&mut b, ",\"state_hash\":", HexDigest(&s.state_hash));
        json_member(&mut b, ",\"observation_hash\":", s.observation_hash.as_ref().map(HexDigest));
        b.push(b'}');
        b
    }

    fn orientation(s: &StepRow) -> [f64; 4] {
        let half = s.pose()[2] / 2.0;
        [0.0, core_math::sin(half), 0.0, core_math::cos(half)]
    }

    fn start_event(row: &EpisodeRow) -> Value {
        json!({"episode_index": row.episode_index, "event": "start", "maze_index": row.maze_index})
    }

    fn end_event(row: &EpisodeRow) -> Value {
        json!({
            "episode_index": row.episode_index, "event": "end", "maze_index": row.maze_index,
            "length": row.length, "return": row.episode_return, "success": row.success,
            "spl": row.spl, "dtg": row.dtg, "episode_hash": row.episode_hash,
        })
    }

    fn scene_cubes(source: &MazeSource, row: &EpisodeRow) -> Option<Vec<Value>> {
        scene_of(source, row).map(|scene| maze_cubes(&scene))
    }

    fn top_down(source: &MazeSource, row: &EpisodeRow, steps: &[StepRow]) -> Result<Image, RecordError> {
        let scene = scene_of(source, row).ok_or_else(|| {
            RecordError::Input(format!("episode {}: its maze is not in the run's test set", row.episode_index))
        })?;
        let poses: Vec<AgentPose> =
            steps.iter().map(|s| AgentPose { x: s.pose[0], z: s.pose[1], dir: s.pose[2] }).collect();
        Ok(render_top_down(&scene, &poses, 40.0))
    }

    fn caption(row: &EpisodeRow) -> String {
        format!(
            "episode {} (maze {}): {}, {} steps, return {:.2}, SPL {:.2}",
            row.episode_index,
            row.maze_index,
            if row.success { "success" } else { "failure" },
            row.length,
            row.episode_return,
            row.spl
        )
    }
}

/// The scene of an episode's maze, from the run's maze source and the maze index.
pub fn scene_of(source: &MazeSource, row: &EpisodeRow) -> Option<Scene> {
    let spec = source.stream(usize::try_from(row.maze_index).ok()?).next_maze();
    Some(Scene::new(&spec.layout, spec.box_yaw))
}

/// The maze as Foxglove cubes in its own (y-up) frame: floors, walls, the box.
fn maze_cubes(scene: &Scene) -> Vec<Value> {
    let cube = |solid: &Solid| {
        let (s, c) = (core_math::sin(solid.yaw / 2.0), core_math::cos(solid.yaw / 2.0));
        let ([x, y, z], [sx, sy, sz], [r, g, b]) = (solid.centre, solid.size, solid.kind.display_rgb());
        json!({
            "pose": {"position": {"x": x, "y": y, "z": z}, "orientation": {"x": 0.0, "y": s, "z": 0.0, "w": c}},
            "size": {"x": sx, "y": sy, "z": sz},
            "color": {"r": r, "g": g, "b": b, "a": 1.0},
        })
    };
    scene.solids().iter().map(cube).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_messages_are_the_bytes_vsn_has_always_written() {
        let row = StepRow {
            episode_index: 4,
            frame_index: 2,
            index: 17,
            timestamp: 0.2,
            action: Some(1),
            reward: -0.5,
            done: true,
            success: false,
            reached: true,
            pose: [1.25, -0.0, f64::NAN],
            distance: 3.0,
            state_hash: [0xab; 32],
            observation_hash: Some([1; 32]),
            image_png: None,
            embedding: None,
            policy: None,
        };
        let (ab, one) = ("ab".repeat(32), "01".repeat(32));
        assert_eq!(
            String::from_utf8(Maze::step_message(&row)).unwrap(),
            format!(
                r#"{{"episode_index":4,"frame_index":2,"index":17,"action":1,"reward":-0.5,"done":true,"success":false,"reached":true,"x":1.25,"z":-0.0,"dir":null,"state_hash":"{ab}","observation_hash":"{one}"}}"#
            )
        );
        let first = StepRow { action: None, observation_hash: None, pose: [1e300, 2.5e-8, 3.0], ..row };
        assert_eq!(
            String::from_utf8(Maze::step_message(&first)).unwrap(),
            format!(
                r#"{{"episode_index":4,"frame_index":2,"index":17,"action":null,"reward":-0.5,"done":true,"success":false,"reached":true,"x":1e+300,"z":2.5e-8,"dir":3.0,"state_hash":"{ab}","observation_hash":null}}"#
            )
        );
    }
}
