//! Agents: what chooses the actions. The seeded uniform-random baseline, frozen visual
//! encoders (ONNX) and cheap exact features, and the paper's recurrent actor-critic network
//! (trained by `crate::train`).

mod batch;
mod encoder;
mod features;
#[cfg(feature = "train")]
mod policy;
pub mod preprocess;
mod random;

pub use batch::{BatchEncoder, CHUNK};
pub use encoder::{
    BUILTIN_NAME, EmbeddingCache, Encoder, EncoderError, EncoderOptions, ORT_VERSION, file_sha256, model_sha256,
    runtime_library,
};
pub use features::PooledPixels;
#[cfg(feature = "train")]
pub use policy::{ActorCritic, PolicyError, PolicyOutput, PolicyShape};
pub use random::RandomAgent;

use thiserror::Error;

use crate::env::{Action, StepOutcome};
use crate::seed::SeedTree;

/// Something that picks an action from what the last step produced.
pub trait Agent: Send {
    /// Called at the start of every episode with its step 0.
    fn reset(&mut self, first: &StepOutcome);
    /// The next action.
    fn act(&mut self, last: &StepOutcome) -> Action;
}

/// Agent names a user can pick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AgentKind {
    /// Uniformly random actions.
    Random,
}

/// Errors of the agent stage.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum AgentError {
    /// An agent name that is not known.
    #[error("unknown agent '{0}' (accepted: random)")]
    UnknownAgent(String),
}

impl AgentKind {
    /// Parses an agent name.
    pub fn parse(name: &str) -> Result<Self, AgentError> {
        match name {
            "random" => Ok(AgentKind::Random),
            other => Err(AgentError::UnknownAgent(other.to_string())),
        }
    }

    /// The agent's name.
    pub fn name(self) -> &'static str {
        match self {
            AgentKind::Random => "random",
        }
    }

    /// A fresh agent whose randomness comes from `seeds`.
    pub fn build(self, seeds: &SeedTree) -> Box<dyn Agent> {
        match self {
            AgentKind::Random => Box::new(RandomAgent::new(seeds)),
        }
    }
}
