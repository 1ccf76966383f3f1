//! The indoor ObjectNav environment: Habitat's agent (0.25 m forward, 30° turns, 30° look
//! up/down, 500 steps), the oracle-stop (5 actions) and STOP-action (6 actions) variants,
//! pyRIL's reward, Habitat's metrics (Success, SPL, SoftSPL, DTG, SPE) plus `spl_oracle`, and
//! the shortest-path follower, on any [`IndoorWorld`] (a generated house, an imported scene).
//! Runs of it are the house task's (`crate::task::ObjectNav`).

mod env;
mod imported;
mod metrics;
mod world;

pub use env::{HouseEnv, IndoorStep, chain_step, follower_action};
pub use imported::{ImportOptions, ImportedWorld, SceneInstance, category_of_name};
pub use metrics::{EpisodeTrace, HouseEpisodeResult};
pub use world::{Collider, GridCollider, IndoorWorld};

use thiserror::Error;

/// How an episode ends in success.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopRule {
    /// pyRIL's oracle stop: success as soon as the distance to the goal is ≤ the success
    /// distance; 5 actions, no STOP.
    Oracle,
    /// Habitat's rule: the agent calls STOP (action 0 of 6) and succeeds when the distance
    /// is < the success distance.
    Action,
}

impl StopRule {
    /// Parses `oracle` or `action`.
    pub fn parse(name: &str) -> Result<Self, ObjectNavError> {
        match name {
            "oracle" => Ok(StopRule::Oracle),
            "action" => Ok(StopRule::Action),
            _ => Err(ObjectNavError::UnknownStopRule(name.to_string())),
        }
    }

    /// The name.
    pub fn name(self) -> &'static str {
        match self {
            StopRule::Oracle => "oracle",
            StopRule::Action => "action",
        }
    }

    /// How many actions the agent has.
    pub fn action_count(self) -> usize {
        self.action_names().len()
    }

    /// The agent's actions' names by id (pyRIL's order, after `stop` under the STOP action).
    pub fn action_names(self) -> &'static [&'static str] {
        const MOVES: [&str; 6] = ["stop", "move_forward", "turn_left", "turn_right", "look_up", "look_down"];
        match self {
            StopRule::Oracle => &MOVES[1..],
            StopRule::Action => &MOVES,
        }
    }
}

/// One indoor action.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum IndoorAction {
    /// End the episode (the STOP-action variant only).
    Stop,
    /// Move 0.25 m forward, stopping at the first contact.
    MoveForward,
    /// Turn left by the turn angle.
    TurnLeft,
    /// Turn right by the turn angle.
    TurnRight,
    /// Tilt the camera up by the tilt angle.
    LookUp,
    /// Tilt the camera down by the tilt angle.
    LookDown,
}

impl IndoorAction {
    /// The action with id `id` under `rule`: pyRIL's order `MOVE_FORWARD, TURN_LEFT,
    /// TURN_RIGHT, LOOK_UP, LOOK_DOWN`, after `STOP` = 0 in the STOP-action variant.
    pub fn from_id(id: usize, rule: StopRule) -> Result<Self, ObjectNavError> {
        const MOVES: [IndoorAction; 5] = [
            IndoorAction::MoveForward,
            IndoorAction::TurnLeft,
            IndoorAction::TurnRight,
            IndoorAction::LookUp,
            IndoorAction::LookDown,
        ];
        let bad = || ObjectNavError::ActionOutOfRange { id, rule: rule.name(), count: rule.action_count() };
        match rule {
            StopRule::Oracle => MOVES.get(id).copied().ok_or_else(bad),
            StopRule::Action if id == 0 => Ok(IndoorAction::Stop),
            StopRule::Action => MOVES.get(id - 1).copied().ok_or_else(bad),
        }
    }

    /// The id of the action under `rule` (the inverse of [`IndoorAction::from_id`]).
    pub fn id(self, rule: StopRule) -> usize {
        let base = match self {
            IndoorAction::Stop => return 0,
            IndoorAction::MoveForward => 0,
            IndoorAction::TurnLeft => 1,
            IndoorAction::TurnRight => 2,
            IndoorAction::LookUp => 3,
            IndoorAction::LookDown => 4,
        };
        base + usize::from(rule == StopRule::Action)
    }
}

/// The task's settings; [`Default`] is the paper's Habitat run (oracle stop).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectNavConfig {
    /// Forward step in metres.
    pub forward_step: f64,
    /// Turn angle in degrees.
    pub turn_deg: f64,
    /// Tilt angle of look up/down in degrees.
    pub tilt_deg: f64,
    /// The camera's pitch is clamped to ± this many degrees (Habitat v0.2.2 sets no limit;
    /// vsn's choice, recorded here).
    pub pitch_limit_deg: f64,
    /// Step limit.
    pub max_steps: usize,
    /// Success distance to the nearest view point, in metres (pyRIL 0.2; the challenge 0.1).
    pub success_distance: f64,
    /// How success is decided.
    pub stop: StopRule,
    /// Render observations of this size (width, height) at every step.
    pub observation: Option<[usize; 2]>,
}

impl Default for ObjectNavConfig {
    fn default() -> Self {
        ObjectNavConfig {
            forward_step: 0.25,
            turn_deg: 30.0,
            tilt_deg: 30.0,
            pitch_limit_deg: 60.0,
            max_steps: 500,
            success_distance: 0.2,
            stop: StopRule::Oracle,
            observation: None,
        }
    }
}

impl ObjectNavConfig {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), ObjectNavError> {
        let positive = |name: &'static str, value: f64, max: f64| {
            if value.is_finite() && value > 0.0 && value <= max {
                Ok(())
            } else {
                Err(ObjectNavError::BadParameter { name, value, max })
            }
        };
        positive("forward step", self.forward_step, 2.0)?;
        positive("turn angle", self.turn_deg, 180.0)?;
        positive("tilt angle", self.tilt_deg, 90.0)?;
        positive("pitch limit", self.pitch_limit_deg, 90.0)?;
        positive("success distance", self.success_distance, 5.0)?;
        crate::limits::max_steps("max_steps", i64::try_from(self.max_steps).unwrap_or(i64::MAX))?;
        Ok(())
    }
}

/// Errors of the indoor task.
#[derive(Debug, Error, PartialEq)]
pub enum ObjectNavError {
    /// A stop rule that is not known.
    #[error("unknown stop rule '{0}' (accepted: oracle, action)")]
    UnknownStopRule(String),
    /// An action id out of range.
    #[error("action {id} is out of range for the {rule} stop rule (accepted: 0 to {})", count - 1)]
    ActionOutOfRange {
        /// The id given.
        id: usize,
        /// The stop rule's name.
        rule: &'static str,
        /// How many actions it has.
        count: usize,
    },
    /// A setting out of range.
    #[error("{name} must be a positive finite number up to {max}, got {value}")]
    BadParameter {
        /// The setting.
        name: &'static str,
        /// The value given.
        value: f64,
        /// The largest accepted value.
        max: f64,
    },
    /// A count or limit out of its range.
    #[error(transparent)]
    OutOfRange(#[from] crate::limits::OutOfRange),
    /// An episode whose category has no goal in its world.
    #[error("the world has no reachable '{0}' to find (no instance of it has a view point)")]
    NoGoal(&'static str),
    /// A step after the episode ended.
    #[error("the episode ended at step {0}: reset before stepping again")]
    EpisodeOver(usize),
}
