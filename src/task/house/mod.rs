//! Indoor ObjectNav as a [`Task`]: a run of a house test set's episodes (or a stream of fresh
//! houses) by any agent, under Habitat's dynamics with the oracle or STOP rule; its steps and
//! episodes tables, Habitat's measures (Success, SPL, SoftSPL, SPL under the oracle's stop,
//! DTG, SPE) and its log messages.

mod config;
mod gym;
mod play;
mod rows;
mod source;

pub use config::HouseRunConfig;
pub use gym::{HouseGym, HouseGymStep};
pub use play::{HouseAgent, HouseEpisode, HouseSimulation, episode_row, play_house_episode};
pub use rows::{HOUSE_EPISODES_SCHEMA, HOUSE_STEPS_SCHEMA, HouseEpisodeRow, HouseStepRow};
pub use source::{HouseSource, MAX_STREAM_EPISODES};

use std::path::Path;
use std::sync::Arc;

use serde_json::{Value, json};

use super::{DerivedSeed, Difference, RecordError, StepChannel, SummaryLine, Task, agent_node, json_member};
use crate::agent::{AgentKind, ExternalChoices};
use crate::hash::{HexDigest, hex};
use crate::house::{self, HouseSetName};
use crate::objectnav::{IndoorAction, IndoorStep, StopRule, chain_step};
use crate::render::{Image, render_house_top_down};
use crate::seed::SeedTree;

/// The indoor ObjectNav task.
#[derive(Clone, Copy, Debug)]
pub struct ObjectNav;

impl HouseRunConfig {
    /// The test set's name, parsed.
    pub fn set_name(&self) -> Result<HouseSetName, RecordError> {
        HouseSetName::parse(&self.testset).map_err(|e| RecordError::Config(e.to_string()))
    }
}

impl Task for ObjectNav {
    const TAG: Option<&'static str> = Some("house");
    const NAME: &'static str = "house";
    const TABLES: [&'static str; 2] = [HOUSE_STEPS_SCHEMA, HOUSE_EPISODES_SCHEMA];
    const STEP_CHANNEL: StepChannel = StepChannel {
        versioned: "vsn.HouseStep/2",
        schema_name: "vsn.HouseStep",
        schema: include_str!("../../../schemas/vsn.HouseStep.json"),
    };
    const EVENT_CHANNEL: StepChannel = StepChannel {
        versioned: "vsn.HouseEpisodeEvent/2",
        schema_name: "vsn.HouseEpisodeEvent",
        schema: include_str!("../../../schemas/vsn.HouseEpisodeEvent.json"),
    };
    const FRAME: &'static str = "house";
    const PLACE: &'static str = "house";

    type Config = HouseRunConfig;
    type Step = HouseStepRow;
    type Episode = HouseEpisodeRow;
    type Source = Arc<HouseSource>;
    type Agent = HouseAgent;
    type Simulation = HouseSimulation;
    type Env = HouseEpisode;

    fn source(config: &HouseRunConfig) -> Result<Arc<HouseSource>, RecordError> {
        Ok(Arc::new(HouseSource::new(config.set_name()?, config.stream, config.seed)))
    }

    fn fingerprint(source: &Arc<HouseSource>, _config: &HouseRunConfig) -> Result<String, RecordError> {
        source.fingerprint()
    }

    fn capacity(source: &Arc<HouseSource>) -> usize {
        source.capacity()
    }

    /// A test-set run lists every episode's agent seed; a stream (of any length) the two nodes
    /// its episodes' seeds derive from, `agent` and `houses/NAME`.
    fn derived_seeds(config: &HouseRunConfig) -> Vec<DerivedSeed> {
        if config.stream {
            let root = SeedTree::new(config.seed);
            vec![DerivedSeed::of(&root.child("agent")), DerivedSeed::of(&root.child("houses").child(&config.testset))]
        } else {
            (0..config.episodes).map(|k| DerivedSeed::of(&agent_node(config.seed, k))).collect()
        }
    }

    fn simulation(
        config: &HouseRunConfig,
        source: &Arc<HouseSource>,
        agent: Option<HouseAgent>,
    ) -> Result<HouseSimulation, RecordError> {
        HouseSimulation::new(config, source, agent)
    }

    fn external_agent(choices: ExternalChoices) -> HouseAgent {
        HouseAgent::Agent(AgentKind::External(Arc::new(choices)))
    }

    fn set_agent(simulation: &mut HouseSimulation, agent: HouseAgent) {
        simulation.set_agent(agent);
    }

    fn play(simulation: &HouseSimulation, k: usize) -> Result<(Vec<HouseStepRow>, HouseEpisodeRow), RecordError> {
        simulation.episode(k)
    }

    fn env(simulation: &HouseSimulation, k: usize) -> Result<HouseEpisode, RecordError> {
        simulation.env(k)
    }

    fn actions(config: &HouseRunConfig) -> usize {
        config.task.stop.action_count()
    }

    fn steps_batch(rows: &[HouseStepRow], policy: Option<usize>) -> Result<arrow_array::RecordBatch, RecordError> {
        rows::steps_batch(rows, policy)
    }

    fn steps_of_batch(batch: &arrow_array::RecordBatch, path: &Path) -> Result<Vec<HouseStepRow>, RecordError> {
        rows::steps_of_batch(batch, path)
    }

    fn write_episodes(path: &Path, rows: &[HouseEpisodeRow]) -> Result<(), RecordError> {
        rows::write_episodes(path, rows)
    }

    fn read_episodes(path: &Path) -> Result<Vec<HouseEpisodeRow>, RecordError> {
        rows::read_episodes(path)
    }

    fn first_difference(a: &HouseStepRow, b: &HouseStepRow) -> Option<Difference> {
        rows::first_difference(a, b)
    }

    /// Every row's state hash is the chain of the rows up to it (recomputed), and the last row
    /// ends the episode with its measures.
    fn check_episode(
        config: &HouseRunConfig,
        _k: usize,
        steps: &[HouseStepRow],
        row: &HouseEpisodeRow,
    ) -> Vec<(&'static str, String)> {
        let rule = config.task.stop;
        let mut chain = [0u8; 32];
        for s in steps {
            let Some(step) = indoor_step(s, rule) else {
                return vec![(
                    "action",
                    format!("step {}: not an action of the {} stop rule", s.frame_index, rule.name()),
                )];
            };
            chain = chain_step(&chain, &step, rule);
            if chain != s.state_hash {
                return vec![(
                    "state_hash",
                    format!("step {}: not the chain of the rows up to it ({} recomputed)", s.frame_index, hex(&chain)),
                )];
            }
        }
        match steps.last() {
            Some(last) if last.done && last.success == row.success && last.dtg.to_bits() == row.dtg.to_bits() => {
                Vec::new()
            }
            _ => vec![("success", "the episode row's success and DTG are not its last step's".to_string())],
        }
    }

    fn summary_lines(config: &HouseRunConfig) -> Vec<SummaryLine<HouseEpisodeRow>> {
        let oracle = config.task.stop == StopRule::Oracle;
        let line = |key, label, table, value| SummaryLine { key, label, table, value };
        vec![
            line("success", "success", true, |e: &HouseEpisodeRow| f64::from(u8::from(e.success))),
            // The paper's SPL under the oracle stop is the oracle's; Habitat's STOP-based SPL
            // is shown for STOP tasks (both are in the JSON).
            line("spl_oracle", "SPL (oracle stop)", oracle, |e| e.spl_oracle),
            line("spl", "SPL (STOP action)", !oracle, |e| e.spl),
            line("soft_spl", "SoftSPL", true, |e| e.soft_spl),
            line("dtg", "DTG (m)", true, |e| e.dtg),
            line("spe", "steps per episode", true, |e| e.length as f64),
            line("reward", "episode reward", true, |e| e.episode_return),
            line("oracle_success", "oracle success", false, |e| f64::from(u8::from(e.oracle_success))),
            line("collisions", "collisions", true, |e| e.collisions as f64),
        ]
    }

    fn place(row: &HouseEpisodeRow) -> i64 {
        row.house
    }

    fn settings_line(c: &HouseRunConfig) -> String {
        format!(
            "stop {} · success < {} m · max {} steps",
            c.task.stop.name(),
            c.task.success_distance,
            c.task.max_steps
        )
    }

    fn settings_json(config: &HouseRunConfig) -> serde_json::Map<String, Value> {
        let mut m = serde_json::Map::new();
        m.insert("config".into(), serde_json::to_value(config.task).unwrap_or_default());
        m
    }

    fn episode_json(row: &HouseEpisodeRow) -> Value {
        json!({
            "episode": row.episode_index, "house": row.house, "category": row.category, "steps": row.length,
            "reward": row.episode_return, "success": row.success, "oracle_success": row.oracle_success,
            "spl": row.spl, "soft_spl": row.soft_spl, "spl_oracle": row.spl_oracle, "dtg": row.dtg,
            "path_length": row.path_length, "geodesic": row.geodesic, "collisions": row.collisions,
            "episode_hash": row.episode_hash,
        })
    }

    /// Its members in sorted order: the bytes vsn wrote through a `serde_json::Value` before.
    fn step_message(s: &HouseStepRow) -> Vec<u8> {
        // Room for the longest: 17-digit numbers and both hashes.
        let mut b = Vec::with_capacity(448);
        json_member(&mut b, "{\"action\":", s.action);
        json_member(&mut b, ",\"collided\":", s.collided);
        json_member(&mut b, ",\"done\":", s.done);
        json_member(&mut b, ",\"dtg\":", s.dtg);
        json_member(&mut b, ",\"episode_index\":", s.episode_index);
        json_member(&mut b, ",\"frame_index\":", s.frame_index);
        json_member(&mut b, ",\"index\":", s.index);
        json_member(&mut b, ",\"observation_hash\":", s.observation_hash.as_ref().map(HexDigest));
        json_member(&mut b, ",\"pitch\":", s.pitch);
        json_member(&mut b, ",\"reward\":", s.reward);
        json_member(&mut b, ",\"state_hash\":", HexDigest(&s.state_hash));
        json_member(&mut b, ",\"success\":", s.success);
        json_member(&mut b, ",\"x\":", s.pose[0]);
        json_member(&mut b, ",\"yaw\":", s.pose[2]);
        json_member(&mut b, ",\"z\":", s.pose[1]);
        b.push(b'}');
        b
    }

    /// Yaw about y, then pitch about the agent's z (its left).
    fn orientation(s: &HouseStepRow) -> [f64; 4] {
        let (sy, cy) = (core_math::sin(s.pose[2] / 2.0), core_math::cos(s.pose[2] / 2.0));
        let (sp, cp) = (core_math::sin(s.pitch / 2.0), core_math::cos(s.pitch / 2.0));
        [sy * sp, sy * cp, cy * sp, cy * cp]
    }

    fn start_event(row: &HouseEpisodeRow) -> Value {
        json!({"episode_index": row.episode_index, "event": "start", "house": row.house, "category": row.category})
    }

    fn end_event(row: &HouseEpisodeRow) -> Value {
        use crate::task::EpisodeRecord;
        json!({
            "episode_index": row.episode_index, "event": "end", "house": row.house, "category": row.category,
            "measures": row.measures(), "episode_hash": row.episode_hash,
        })
    }

    fn scene_cubes(source: &Arc<HouseSource>, row: &HouseEpisodeRow) -> Option<Vec<Value>> {
        let (world, _) = source.episode(usize::try_from(row.episode_index).ok()?).ok()?;
        Some(house_boxes(&world.house))
    }

    fn top_down(
        source: &Arc<HouseSource>,
        row: &HouseEpisodeRow,
        steps: &[HouseStepRow],
    ) -> Result<Image, RecordError> {
        let (world, episode) = source.episode(usize::try_from(row.episode_index).unwrap_or(usize::MAX))?;
        let view_points = world.goal(episode.category).map_or(&[][..], |g| &g.view_points[..]);
        let path: Vec<[f64; 2]> = steps.iter().map(|s| [s.pose[0], s.pose[1]]).collect();
        Ok(render_house_top_down(&world.house, &world.grid, view_points, &path, 40.0))
    }

    fn caption(row: &HouseEpisodeRow) -> String {
        format!(
            "episode {} (house {}, {}): {}, {} steps, DTG {:.2} m, SPL (oracle stop) {:.2}, SoftSPL {:.2}",
            row.episode_index,
            row.house,
            row.category,
            if row.success { "success" } else { "failure" },
            row.length,
            row.dtg,
            row.spl_oracle,
            row.soft_spl
        )
    }
}

/// The env's step a stored row records (none when its action is not the rule's).
fn indoor_step(s: &HouseStepRow, rule: StopRule) -> Option<IndoorStep> {
    let action = match s.action {
        None => None,
        Some(id) => Some(IndoorAction::from_id(usize::try_from(id).ok()?, rule).ok()?),
    };
    Some(IndoorStep {
        step: usize::try_from(s.frame_index).ok()?,
        action,
        position: [s.pose[0], s.pose[1]],
        yaw: s.pose[2],
        pitch: s.pitch,
        reward: s.reward,
        dtg: s.dtg,
        collided: s.collided,
        done: s.done,
        success: s.success,
        observation_hash: s.observation_hash,
    })
}

/// A house's walls and furniture as Foxglove cubes in its own (y-up) frame, each object in its
/// category's colour on the top-down map.
fn house_boxes(house: &house::House) -> Vec<Value> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::Task;

    /// A house step row with the values given and awkward ones elsewhere.
    fn row(observation_hash: Option<[u8; 32]>, pose: [f64; 3], pitch: f64, dtg: f64) -> HouseStepRow {
        HouseStepRow {
            episode_index: 123_456,
            frame_index: 0,
            index: i64::MAX,
            action: None,
            reward: -0.0,
            done: true,
            success: false,
            collided: true,
            pose,
            pitch,
            dtg,
            state_hash: [0xab; 32],
            observation_hash,
            image_png: None,
            policy: None,
        }
    }

    #[test]
    fn step_messages_are_the_bytes_written_through_a_json_value() {
        let rows = [
            row(None, [0.1, -2.5e-8, 1e300], 0.0, f64::NAN),
            row(Some([3; 32]), [-0.0, 17.0, -std::f64::consts::PI], -0.52, f64::INFINITY),
            HouseStepRow { action: Some(2), frame_index: 9, index: -1, reward: 2.5, ..row(None, [1.0; 3], 0.3, 4.0) },
        ];
        for s in &rows {
            let as_written_before = json!({
                "episode_index": s.episode_index, "frame_index": s.frame_index, "index": s.index,
                "action": s.action, "reward": s.reward, "done": s.done, "success": s.success, "collided": s.collided,
                "x": s.pose[0], "z": s.pose[1], "yaw": s.pose[2], "pitch": s.pitch, "dtg": s.dtg,
                "state_hash": hex(&s.state_hash), "observation_hash": s.observation_hash.map(|h| hex(&h)),
            });
            let message = ObjectNav::step_message(s);
            assert_eq!(String::from_utf8(message).unwrap(), as_written_before.to_string());
        }
    }
}
