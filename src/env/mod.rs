//! The maze navigation task: configuration, actions, rewards, the episode loop
//! (`reset`/`step`), per-episode metrics and a vectorised runner.

mod action;
mod chain;
mod config;
mod frames;
mod gym;
mod maze_env;
mod metrics;
mod reward;
mod vector;

pub use action::{Action, parse_actions};
pub use chain::StepChain;
pub use config::{MazeConfig, default_max_steps};
pub(crate) use frames::FrameCache;
pub use frames::RECENT_FRAMES;
pub use gym::{Autoreset, GymEnv, GymEnvironment, GymOutcome, GymStep, GymVecEnv, InfoValue, VecEnvStep};
pub use maze_env::{EpisodeResult, MazeEnv, StepOutcome};
pub use metrics::{Stat, Summary};
pub use reward::RewardKind;
pub use vector::{VecEnv, VecStep};

use thiserror::Error;

/// Errors of the env stage: bad names and values a user can give.
#[derive(Debug, Error, PartialEq)]
pub enum EnvError {
    /// A count or limit out of its range.
    #[error(transparent)]
    OutOfRange(#[from] crate::limits::OutOfRange),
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
    /// A maze that cannot be played (out of the test set's range, or not a stream).
    #[error("{0}")]
    BadMaze(String),
    /// A step before the first reset.
    #[error("no episode is running: call reset() first")]
    NotStarted,
    /// A step after the episode ended.
    #[error("the episode ended at step {step}: call reset() before stepping again")]
    EpisodeOver {
        /// The step it ended at.
        step: usize,
    },
    /// An action id that is not one of the task's.
    #[error("action {value} is out of range (accepted: {})", numbered(names))]
    ActionOutOfRange {
        /// The value given.
        value: i64,
        /// The task's actions' names, by id.
        names: &'static [&'static str],
    },
    /// A policy's answer that is not a distribution over the actions.
    #[error("episode {episode} step {step}: {message}")]
    BadAnswer {
        /// The episode (the env's index).
        episode: usize,
        /// The step the answer was for.
        step: usize,
        /// What is wrong with it.
        message: String,
    },
    /// An autoreset mode that is not known.
    #[error("unknown autoreset mode '{0}' (accepted: next_step, same_step, disabled)")]
    UnknownAutoreset(String),
    /// A vector env stepped before its first reset.
    #[error("env {env} of the vector has no episode: call reset() first")]
    VectorNotReset {
        /// The env's index.
        env: usize,
    },
    /// A vector env without autoreset stepped after one of its episodes ended.
    #[error(
        "env {env} of the vector ended at step {step} and autoreset is disabled: reset it first (reset(options={{\"reset_mask\": mask}}))"
    )]
    VectorEnded {
        /// The env's index.
        env: usize,
        /// The step it ended at.
        step: usize,
    },
}

/// Action names as an error lists them: `0 = turn_left, 1 = turn_right, ...`.
fn numbered(names: &[&str]) -> String {
    names.iter().enumerate().map(|(id, name)| format!("{id} = {name}")).collect::<Vec<_>>().join(", ")
}
