//! The maze navigation task: configuration, actions, rewards, the episode loop
//! (`reset`/`step`), per-episode metrics and a vectorised runner.

mod action;
mod config;
mod frames;
mod maze_env;
mod metrics;
mod reward;
mod vector;

pub use action::{Action, parse_actions};
pub use config::{MazeConfig, default_max_steps};
pub use frames::RECENT_FRAMES;
pub use maze_env::{EpisodeResult, MazeEnv, StepOutcome};
pub use metrics::{Stat, Summary};
pub use reward::RewardKind;
pub use vector::{VecEnv, VecStep};

use thiserror::Error;

/// Errors of the env stage: bad names and values a user can give.
#[derive(Debug, Error, PartialEq)]
pub enum EnvError {
    /// A reward name that is not known.
    #[error("unknown reward '{0}' (accepted: distance, geodesic, navigation)")]
    UnknownReward(String),
    /// An action token that is not 0, 1 or 2.
    #[error(
        "bad action '{token}' at item {position} (accepted: 0 = turn_left, 1 = turn_right, 2 = move_forward, separated by whitespace or commas)"
    )]
    BadAction {
        /// The offending text.
        token: String,
        /// Its 1-based position in the list.
        position: usize,
    },
    /// A step size or limit that is not a positive, finite number.
    #[error("{name} must be a positive finite number, got {value}")]
    BadParameter {
        /// The parameter's name.
        name: &'static str,
        /// The value given.
        value: f64,
    },
}
