//! One ObjectNav episode in a house: `reset` puts the agent at the episode's start, `step`
//! applies an action with Habitat's dynamics (no sliding), updates the measures and pays
//! pyRIL's reward: `−0.01 + (d_prev − d) + 2.5 on success`.

use std::sync::Arc;

use super::metrics::{EpisodeTrace, HouseEpisodeResult};
use super::world::{Collider, IndoorWorld};
use super::{IndoorAction, ObjectNavConfig, ObjectNavError, StopRule};
use crate::env::FrameCache;
use crate::hash::{CanonicalHasher, hex};
use crate::house::{Episode, GoalSet};
use crate::render::{Frame, IndoorRenderer};

/// pyRIL's slack reward per step.
const SLACK_REWARD: f64 = -0.01;
/// pyRIL's success reward.
const SUCCESS_REWARD: f64 = 2.5;

/// What one step (or the reset, as step 0) produced.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct IndoorStep {
    /// Steps taken (0 after reset).
    pub step: usize,
    /// The action that led here.
    pub action: Option<IndoorAction>,
    /// Position (x, z).
    pub position: [f64; 2],
    /// Yaw in radians (accumulated, not wrapped).
    pub yaw: f64,
    /// Camera pitch in radians.
    pub pitch: f64,
    /// The step's reward.
    pub reward: f64,
    /// Geodesic distance to the nearest view point.
    pub dtg: f64,
    /// Whether a forward step was cut short.
    pub collided: bool,
    /// Whether the episode ended.
    pub done: bool,
    /// Whether it ended in success (under the config's stop rule).
    pub success: bool,
    /// SHA-256 of the observation, when observations are on.
    #[serde(skip)]
    pub observation_hash: Option<[u8; 32]>,
}

/// The episode hash after `step`: SHA-256 (tag `vsn-indoor-step-v1`) of the previous digest,
/// the step's index, action id under `rule` (u64::MAX at reset), position, yaw, pitch, reward
/// and distance bits, its flags and its observation hash (empty when off).
pub fn chain_step(previous: &[u8; 32], step: &IndoorStep, rule: StopRule) -> [u8; 32] {
    let mut h = CanonicalHasher::new("vsn-indoor-step-v1");
    h.bytes(previous)
        .u64(step.step as u64)
        .u64(step.action.map_or(u64::MAX, |a| a.id(rule) as u64))
        .f64(step.position[0])
        .f64(step.position[1])
        .f64(step.yaw)
        .f64(step.pitch)
        .f64(step.reward)
        .f64(step.dtg)
        .bool(step.collided)
        .bool(step.done)
        .bool(step.success)
        .bytes(step.observation_hash.as_ref().map_or(&[][..], |h| &h[..]));
    h.finish()
}

/// An ObjectNav environment for one episode of a house test set.
pub struct HouseEnv {
    world: Arc<dyn IndoorWorld>,
    episode: Episode,
    config: ObjectNavConfig,
    collision: Box<dyn Collider>,
    renderer: Option<IndoorRenderer>,
    /// The episode's recent frames by pose (position and yaw bits, pitch step).
    frames: FrameCache<([u64; 2], u64, i32), Frame>,
    state: State,
    start: Option<IndoorStep>,
}

/// The running episode's state.
#[derive(Clone, Debug, Default)]
struct State {
    position: [f64; 2],
    yaw: f64,
    pitch_steps: i32,
    steps: usize,
    path_length: f64,
    dtg: f64,
    collisions: usize,
    reward: f64,
    done: bool,
    success: bool,
    /// Path length when the distance first fell to the success distance (the oracle's stop).
    oracle_path: Option<f64>,
    chain: [u8; 32],
    /// The observation and its SHA-256.
    frame: Option<(Arc<Frame>, [u8; 32])>,
}

impl HouseEnv {
    /// An env for `episode` in `world` (a generated house, an imported scene).
    pub fn new(world: Arc<dyn IndoorWorld>, episode: Episode, config: ObjectNavConfig) -> Result<Self, ObjectNavError> {
        config.validate()?;
        if world.goal(episode.category).is_none() {
            return Err(ObjectNavError::NoGoal(episode.category.name()));
        }
        let collision = world.collider();
        let renderer = config.observation.map(|_| world.renderer());
        let frames = FrameCache::default();
        let mut env =
            HouseEnv { world, episode, config, collision, renderer, frames, state: State::default(), start: None };
        env.reset();
        Ok(env)
    }

    fn goal(&self) -> &GoalSet {
        self.world.goal(self.episode.category).expect("an episode's category has goals in its house")
    }

    /// Starts the episode over; returns step 0.
    pub fn reset(&mut self) -> IndoorStep {
        let dtg = self.goal().distance(self.world.grid(), self.episode.start);
        self.state = State { position: self.episode.start, yaw: self.episode.yaw, dtg, ..State::default() };
        self.observe();
        let start = self.record(None, 0.0, false);
        self.start = Some(start);
        start
    }

    /// Step 0: the state the last reset produced.
    pub fn start_step(&self) -> IndoorStep {
        self.start.expect("new() resets")
    }

    /// Applies an action.
    pub fn step(&mut self, action: IndoorAction) -> Result<IndoorStep, ObjectNavError> {
        if self.state.done {
            return Err(ObjectNavError::EpisodeOver(self.state.steps));
        }
        let c = self.config;
        let s = &mut self.state;
        let mut collided = false;
        let pitch_limit = (c.pitch_limit_deg / c.tilt_deg).floor() as i32;
        match action {
            IndoorAction::Stop => {}
            IndoorAction::MoveForward => {
                let r = self.collision.step(s.position, s.yaw, c.forward_step);
                let (dx, dz) = (r.position[0] - s.position[0], r.position[1] - s.position[1]);
                s.path_length += (dx * dx + dz * dz).sqrt();
                s.position = r.position;
                collided = r.collided;
                s.collisions += usize::from(collided);
            }
            IndoorAction::TurnLeft => s.yaw += c.turn_deg.to_radians(),
            IndoorAction::TurnRight => s.yaw -= c.turn_deg.to_radians(),
            IndoorAction::LookUp => s.pitch_steps = (s.pitch_steps + 1).min(pitch_limit),
            IndoorAction::LookDown => s.pitch_steps = (s.pitch_steps - 1).max(-pitch_limit),
        }
        s.steps += 1;
        let previous = s.dtg;
        let dtg = self.world.goal(self.episode.category).expect("goals exist").distance(self.world.grid(), s.position);
        s.dtg = dtg;
        if s.oracle_path.is_none() && dtg <= c.success_distance {
            s.oracle_path = Some(s.path_length);
        }
        let success = match c.stop {
            StopRule::Oracle => dtg <= c.success_distance,
            StopRule::Action => action == IndoorAction::Stop && dtg < c.success_distance,
        };
        let ended = success || action == IndoorAction::Stop || s.steps >= c.max_steps;
        let progress = if previous.is_finite() && dtg.is_finite() { previous - dtg } else { 0.0 };
        let reward = SLACK_REWARD + progress + if success { SUCCESS_REWARD } else { 0.0 };
        s.reward += reward;
        s.done = ended;
        s.success = success;
        self.observe();
        Ok(self.record(Some(action), reward, collided))
    }

    /// Renders the observation of the current pose (or takes it from the recent frames), when
    /// observations are on.
    fn observe(&mut self) {
        if let (Some(renderer), Some(size)) = (&self.renderer, self.config.observation) {
            let (s, pitch) = (&self.state, self.pitch());
            let key = ([s.position[0].to_bits(), s.position[1].to_bits()], s.yaw.to_bits(), s.pitch_steps);
            let eye = [s.position[0], self.world.eye_height(s.position), s.position[1]];
            let render = || renderer.render_from(eye, s.yaw, pitch, size);
            self.state.frame = Some(self.frames.frame(key, render, |f| f.image.sha256()));
        }
    }

    /// The camera's pitch in radians.
    pub fn pitch(&self) -> f64 {
        f64::from(self.state.pitch_steps) * self.config.tilt_deg.to_radians()
    }

    /// Chains the step into the episode hash and returns it.
    fn record(&mut self, action: Option<IndoorAction>, reward: f64, collided: bool) -> IndoorStep {
        let observation_hash = self.state.frame.as_ref().map(|(_, hash)| *hash);
        let s = &self.state;
        let out = IndoorStep {
            step: s.steps,
            action,
            position: s.position,
            yaw: s.yaw,
            pitch: self.pitch(),
            reward,
            dtg: s.dtg,
            collided,
            done: s.done,
            success: s.success,
            observation_hash,
        };
        self.state.chain = chain_step(&self.state.chain, &out, self.config.stop);
        out
    }

    /// The distance to the goal a forward step at `yaw` would leave (the shortest-path
    /// follower's look-ahead; the state does not change).
    pub fn look_ahead(&self, yaw: f64) -> f64 {
        let r = self.collision.step(self.state.position, yaw, self.config.forward_step);
        self.goal().distance(self.world.grid(), r.position)
    }

    /// The current yaw and distance to the goal.
    pub fn heading_and_distance(&self) -> (f64, f64) {
        (self.state.yaw, self.state.dtg)
    }

    /// The task's settings.
    pub fn config(&self) -> &ObjectNavConfig {
        &self.config
    }

    /// The last observation, when observations are on.
    pub fn frame(&self) -> Option<&Frame> {
        self.state.frame.as_ref().map(|(frame, _)| frame.as_ref())
    }

    /// Whether the episode ended.
    pub fn is_done(&self) -> bool {
        self.state.done
    }

    /// The chained hash of every step so far.
    pub fn episode_hash(&self) -> String {
        hex(&self.state.chain)
    }

    /// The chained hash of every step so far, as bytes.
    pub fn digest(&self) -> [u8; 32] {
        self.state.chain
    }

    /// The category the episode asks for.
    pub fn category(&self) -> crate::house::Category {
        self.episode.category
    }

    /// The episode's metrics so far.
    pub fn result(&self) -> HouseEpisodeResult {
        let s = &self.state;
        HouseEpisodeResult::new(EpisodeTrace {
            d0: self.episode.geodesic,
            path_length: s.path_length,
            dtg: s.dtg,
            success: s.success,
            stop: self.config.stop,
            oracle_path: s.oracle_path,
            steps: s.steps,
            reward: s.reward,
            collisions: s.collisions,
        })
    }
}

/// The follower's action: STOP once within the success distance (the STOP-action rule), else
/// of the 12 headings a whole number of turns away, the one whose forward step leaves the
/// least distance: forward when it is the current one, else a turn towards it (ties: fewer
/// turns, then left).
pub fn follower_action(env: &HouseEnv) -> IndoorAction {
    let config = env.config();
    let (yaw, dtg) = env.heading_and_distance();
    if config.stop == StopRule::Action && dtg < config.success_distance {
        return IndoorAction::Stop;
    }
    let turns = (360.0 / config.turn_deg).round() as i64;
    let mut best = (f64::INFINITY, 0i64);
    for k in 0..turns {
        // Relative turn in (−half, half], as left (+) or right (−) turns.
        let rel = if k <= turns / 2 { k } else { k - turns };
        let d = env.look_ahead(yaw + rel as f64 * config.turn_deg.to_radians());
        let better =
            d < best.0 || (d == best.0 && (rel.abs() < best.1.abs() || (rel.abs() == best.1.abs() && rel > best.1)));
        if better {
            best = (d, rel);
        }
    }
    match best.1 {
        0 => IndoorAction::MoveForward,
        r if r > 0 => IndoorAction::TurnLeft,
        _ => IndoorAction::TurnRight,
    }
}
