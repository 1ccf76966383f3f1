//! One maze environment: `reset` draws the next maze of its stream, `step` applies an action
//! with the reference's dynamics, termination and rewards.

use std::sync::Arc;

use super::frames::FrameCache;
use super::{Action, EnvError, MazeConfig, RewardKind};
use crate::render::{Image, Renderer, default_textures};
use crate::sim::{AgentPose, CollisionWorld, reference_distance};
use crate::world::{AGENT_RADIUS, GeodesicField, MazeSpec, MazeStream, Scene};

/// What one step (or the reset, as step 0) produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutcome {
    /// Steps taken so far in the episode (0 after reset).
    pub step: usize,
    /// The action that led here (`None` at step 0).
    pub action: Option<Action>,
    /// The agent's pose after the step.
    pub pose: AgentPose,
    /// The step's reward (0 at step 0).
    pub reward: f64,
    /// Whether the episode ended (success or time-out).
    pub done: bool,
    /// The reference's (pyRIL's) success flag: ended before the step limit.
    pub success: bool,
    /// The geometric success: the agent is within the success distance of the box.
    pub reached: bool,
    /// SHA-256 of the observation rendered after the step, when observations are on.
    pub observation_hash: Option<[u8; 32]>,
}

/// Per-episode results and metrics.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct EpisodeResult {
    /// Steps taken.
    pub steps: usize,
    /// Sum of step rewards.
    pub reward: f64,
    /// The reference's success flag (what the paper's tables count).
    pub success: bool,
    /// Geometric success (within the success distance at the end).
    pub reached: bool,
    /// Euclidean length of the path the agent travelled.
    pub path_length: f64,
    /// Shortest-path distance from the start to the success region.
    pub shortest_path: f64,
    /// Success weighted by path length (Habitat's SPL, geometric success).
    pub spl: f64,
    /// Geodesic distance from the final position to the success region (Habitat's DTG).
    pub dtg: f64,
}

/// A maze environment over a stream of mazes.
pub struct MazeEnv {
    config: MazeConfig,
    stream: MazeStream,
    episode: Option<Episode>,
    fields: FieldCache,
    frames: FrameCache<[u64; 3], Image>,
}

/// Geodesic fields of recently seen mazes (a field depends only on the maze; S3 test sets
/// repeat 14 layouts), so metrics and the geodesic reward do not rebuild them every episode.
#[derive(Default)]
struct FieldCache {
    entries: Vec<(MazeSpec, Arc<GeodesicField>)>,
}

impl FieldCache {
    /// Mazes kept; the oldest is dropped first.
    const CAPACITY: usize = 16;

    fn get(&mut self, spec: &MazeSpec, scene: &Scene) -> Arc<GeodesicField> {
        if let Some((_, field)) = self.entries.iter().find(|(s, _)| s.layout == spec.layout) {
            return field.clone();
        }
        let field = Arc::new(GeodesicField::new(scene, AGENT_RADIUS));
        if self.entries.len() == Self::CAPACITY {
            self.entries.remove(0);
        }
        self.entries.push((spec.clone(), field.clone()));
        field
    }
}

/// The state of the episode in progress.
struct Episode {
    spec: MazeSpec,
    scene: Scene,
    collision: CollisionWorld,
    geodesic: Option<Arc<GeodesicField>>,
    renderer: Option<Renderer>,
    observation: Option<Arc<Image>>,
    pose: AgentPose,
    step: usize,
    prev_measure: f64,
    return_: f64,
    path_length: f64,
    last: StepOutcome,
}

impl MazeEnv {
    /// An environment drawing its mazes from `stream`.
    pub fn new(config: MazeConfig, stream: MazeStream) -> Result<Self, EnvError> {
        config.validate()?;
        Ok(MazeEnv { config, stream, episode: None, fields: FieldCache::default(), frames: FrameCache::default() })
    }

    /// The configuration.
    pub fn config(&self) -> &MazeConfig {
        &self.config
    }

    /// Frames taken from the recent-frame cache and frames rendered, over this env's life.
    pub fn frame_counts(&self) -> (u64, u64) {
        (self.frames.hits, self.frames.misses)
    }

    /// Starts an episode on the next maze of the stream; returns step 0.
    pub fn reset(&mut self) -> StepOutcome {
        let spec = self.stream.next_maze();
        let scene = Scene::new(&spec.layout, spec.box_yaw);
        let collision = CollisionWorld::new(&scene);
        let geodesic = (self.config.reward == RewardKind::Geodesic).then(|| self.fields.get(&spec, &scene));
        let pose = AgentPose { x: scene.start[0], z: scene.start[1], dir: 0.0 };
        let renderer = self.config.observation.map(|settings| Renderer::new(&scene, default_textures(), settings));
        let mut ep = Episode {
            spec,
            scene,
            collision,
            geodesic,
            renderer,
            observation: None,
            pose,
            step: 0,
            prev_measure: 0.0,
            return_: 0.0,
            path_length: 0.0,
            last: StepOutcome {
                step: 0,
                action: None,
                pose,
                reward: 0.0,
                done: false,
                success: false,
                reached: false,
                observation_hash: None,
            },
        };
        ep.prev_measure = ep.measure(self.config.reward);
        ep.last.reached = ep.near(&self.config);
        self.frames.clear();
        ep.last.observation_hash = ep.observe(&mut self.frames);
        let first = ep.last;
        self.episode = Some(ep);
        first
    }

    /// Applies `action`. Returns `None` if no episode is running (never reset, or already done).
    pub fn step(&mut self, action: Action) -> Option<StepOutcome> {
        let config = &self.config;
        let ep = self.episode.as_mut().filter(|ep| !ep.last.done)?;
        ep.step += 1;
        self.stream.step_draws();
        match action {
            Action::MoveForward => {
                let (x, z) = (ep.pose.x, ep.pose.z);
                if ep.pose.move_forward(config.forward_step, AGENT_RADIUS, &ep.collision) {
                    ep.path_length += ((ep.pose.x - x).powi(2) + (ep.pose.z - z).powi(2)).sqrt();
                }
            }
            Action::TurnLeft => ep.pose.turn(config.turn_step),
            Action::TurnRight => ep.pose.turn(-config.turn_step),
        }
        let near = ep.near(config);
        let measure = match config.reward {
            RewardKind::Navigation => ep.prev_measure,
            kind => ep.measure(kind),
        };
        let reward = config.reward.step_reward(ep.prev_measure, measure, near, ep.step, config.max_steps);
        ep.prev_measure = measure;
        ep.return_ += reward;
        let done = near || ep.step >= config.max_steps;
        ep.last = StepOutcome {
            step: ep.step,
            action: Some(action),
            pose: ep.pose,
            reward,
            done,
            success: done && ep.step < config.max_steps,
            reached: near,
            observation_hash: ep.observe(&mut self.frames),
        };
        Some(ep.last)
    }

    /// The maze of the episode in progress.
    pub fn maze(&self) -> Option<&MazeSpec> {
        self.episode.as_ref().map(|ep| &ep.spec)
    }

    /// The scene of the episode in progress.
    pub fn scene(&self) -> Option<&Scene> {
        self.episode.as_ref().map(|ep| &ep.scene)
    }

    /// The latest observation (rendered at reset and after every step when the config asks).
    pub fn observation(&self) -> Option<&Image> {
        self.episode.as_ref().and_then(|ep| ep.observation.as_deref())
    }

    /// The latest outcome of the episode in progress.
    pub fn last(&self) -> Option<&StepOutcome> {
        self.episode.as_ref().map(|ep| &ep.last)
    }

    /// Results and metrics of the episode so far (final once it is done). Computes geodesic
    /// distances for SPL and DTG on first use.
    pub fn episode_result(&mut self) -> Option<EpisodeResult> {
        let config = &self.config;
        let ep = self.episode.as_mut()?;
        let threshold = config.success_distance(ep.scene.goal.radius, AGENT_RADIUS);
        let fields = &mut self.fields;
        let field = ep.geodesic.get_or_insert_with(|| fields.get(&ep.spec, &ep.scene));
        let shortest_path = (field.distance(ep.scene.start) - threshold).max(0.0);
        let dtg = (field.distance([ep.pose.x, ep.pose.z]) - threshold).max(0.0);
        let spl = if ep.last.reached { shortest_path / shortest_path.max(ep.path_length) } else { 0.0 };
        Some(EpisodeResult {
            steps: ep.step,
            reward: ep.return_,
            success: ep.last.success,
            reached: ep.last.reached,
            path_length: ep.path_length,
            shortest_path,
            spl: if spl.is_finite() { spl } else { 0.0 },
            dtg,
        })
    }
}

impl Episode {
    /// Renders the current view (or takes it from `frames`), if observations are on; returns
    /// its hash.
    fn observe(&mut self, frames: &mut FrameCache<[u64; 3], Image>) -> Option<[u8; 32]> {
        let (renderer, pose) = (self.renderer.as_ref()?, &self.pose);
        let key = [pose.x.to_bits(), pose.z.to_bits(), pose.dir.to_bits()];
        let (image, hash) = frames.frame(key, || renderer.render(pose), Image::sha256);
        self.observation = Some(image);
        Some(hash)
    }

    /// The distance the reward's shaping term measures.
    fn measure(&self, kind: RewardKind) -> f64 {
        let goal = self.scene.goal;
        match (kind, &self.geodesic) {
            (RewardKind::Geodesic, Some(field)) => field.distance([self.pose.x, self.pose.z]),
            _ => reference_distance(goal.x - self.pose.x, goal.z - self.pose.z),
        }
    }

    /// miniworld's `near(box)`.
    fn near(&self, config: &MazeConfig) -> bool {
        let goal = self.scene.goal;
        reference_distance(goal.x - self.pose.x, goal.z - self.pose.z)
            < config.success_distance(goal.radius, AGENT_RADIUS)
    }
}
