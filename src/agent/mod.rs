//! Agents: what chooses the actions. The seeded uniform-random baseline, frozen visual
//! encoders (ONNX) and cheap exact features, and the paper's recurrent actor-critic network
//! (trained by `crate::train`).

mod batch;
mod encoder;
mod external;
mod features;
mod onnx_policy;
#[cfg(feature = "train")]
mod policy;
pub mod preprocess;
mod random;
mod select;
#[cfg(feature = "train")]
mod trained;

pub use batch::{BatchEncoder, CHUNK};
pub use encoder::{
    BUILTIN_NAME, EmbeddingCache, Encoder, EncoderError, EncoderOptions, ORT_VERSION, file_sha256, model_sha256,
    runtime_library,
};
pub use external::{ExternalAgent, ExternalChoices};
pub use features::{FEATURES_ACCEPTED, Features, PooledPixels};
pub use onnx_policy::{OnnxAgent, OnnxPolicy, POLICY_CONTRACT};
#[cfg(feature = "train")]
pub use policy::{ActorCritic, PolicyError, PolicyOutput, PolicyShape};
pub use random::RandomAgent;
pub use select::{Selection, argmax};
#[cfg(feature = "train")]
pub use trained::{PolicyAgent, TrainedPolicy};

use std::sync::Arc;

use thiserror::Error;

use crate::env::{Action, StepOutcome};
use crate::render::Image;
use crate::seed::SeedTree;

/// Something that picks an action from what the last step produced and, for agents that see,
/// the observation after it.
pub trait Agent: Send {
    /// Called at the start of every episode with its step 0.
    fn reset(&mut self, first: &StepOutcome, observation: Option<&Image>) -> Result<(), AgentError>;
    /// The next action, and what a policy made of the step.
    fn act(&mut self, last: &StepOutcome, observation: Option<&Image>) -> Result<Choice, AgentError>;
}

/// An agent's action and, for a policy, what it was chosen from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Choice {
    /// The action.
    pub action: Action,
    /// The policy's probabilities of the three actions.
    pub probs: Option<[f32; 3]>,
    /// The critic's value of the state.
    pub value: Option<f32>,
    /// ε of the selection, when it has one.
    pub epsilon: Option<f64>,
    /// Whether the action was uniform exploration.
    pub exploratory: Option<bool>,
}

impl Choice {
    /// An action with nothing behind it (the random agent's).
    pub fn plain(action: Action) -> Self {
        Choice { action, probs: None, value: None, epsilon: None, exploratory: None }
    }
}

/// The agents a run can use.
#[derive(Clone)]
pub enum AgentKind {
    /// Uniformly random actions.
    Random,
    /// A trained policy acting by a selection.
    #[cfg(feature = "train")]
    Policy(Arc<TrainedPolicy>, Selection),
    /// An ONNX policy acting by a selection.
    Onnx(Arc<OnnxPolicy>, Selection),
    /// Choices made outside `vsn` (a Python policy), played back.
    External(Arc<ExternalChoices>),
}

impl std::fmt::Debug for AgentKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

/// Errors of the agent stage.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum AgentError {
    /// An agent name that is not known.
    #[error("unknown agent '{0}' (accepted: random)")]
    UnknownAgent(String),
    /// An action selection name that is not known.
    #[error(
        "unknown action selection '{0}' (accepted: egreedy:EPS, egreedy-sample:EPS, sample, argmax, random; EPS in 0..1)"
    )]
    UnknownSelection(String),
    /// An ε outside 0..1.
    #[error("'{0}': ε is out of range (accepted: 0 to 1, e.g. egreedy:0.2)")]
    EpsilonOutOfRange(String),
    /// An agent that needs observations got none.
    #[error("this agent needs observations (render them: --observe WxH)")]
    NoObservation,
    /// A policy that could not act.
    #[error("policy: {0}")]
    Policy(String),
    /// An external agent's episode needs more steps than it has choices for.
    #[error("episode {episode}: the external agent gave {given} actions, but the episode goes on at step {step}")]
    OutOfChoices {
        /// The episode.
        episode: usize,
        /// How many choices it holds.
        given: usize,
        /// The step that has no choice.
        step: usize,
    },
}

impl AgentKind {
    /// Parses an agent name (trained policies are made by [`AgentKind::Policy`]).
    pub fn parse(name: &str) -> Result<Self, AgentError> {
        match name {
            "random" => Ok(AgentKind::Random),
            other => Err(AgentError::UnknownAgent(other.to_string())),
        }
    }

    /// The agent's name: `random`, or `policy CHECKPOINT (SELECTION)`.
    pub fn name(&self) -> String {
        match self {
            AgentKind::Random => "random".to_string(),
            #[cfg(feature = "train")]
            AgentKind::Policy(p, s) => format!("policy {} ({})", p.checkpoint.display(), s.name()),
            AgentKind::Onnx(p, s) => format!("onnx {} ({})", p.path.display(), s.name()),
            AgentKind::External(c) => format!("external {} {}", c.name, c.version),
        }
    }

    /// A fresh agent for episode `episode` whose randomness comes from `seeds`.
    pub fn build(&self, seeds: &SeedTree, episode: usize) -> Box<dyn Agent> {
        match self {
            AgentKind::Random => Box::new(RandomAgent::new(seeds)),
            #[cfg(feature = "train")]
            AgentKind::Policy(p, s) => Box::new(PolicyAgent::new(p.clone(), *s, seeds)),
            AgentKind::Onnx(p, s) => Box::new(OnnxAgent::new(p.clone(), *s, seeds)),
            AgentKind::External(c) => Box::new(ExternalAgent::new(c.clone(), episode)),
        }
    }
}
