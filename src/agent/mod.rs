//! Agents: what chooses the actions, in any task. The seeded uniform-random baseline, frozen
//! visual encoders (ONNX) and cheap exact features, the paper's recurrent actor-critic network
//! (trained by `crate::train`), ONNX policies and external agents. An agent sees a task-neutral
//! [`View`] of each step (its index, the observation, the goal's one-hot where the task has one)
//! and answers with an action id ([`Choice`]); each task maps ids to its own actions.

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
pub use onnx_policy::{OnnxAgent, OnnxPolicy, POLICY_CONTRACT, PolicyTask};
#[cfg(feature = "train")]
pub use policy::{ActorCritic, PolicyError, PolicyOutput, PolicyShape};
pub use random::RandomAgent;
pub use select::{Selection, argmax};
#[cfg(feature = "train")]
pub use trained::{PolicyAgent, TrainedPolicy};

use std::sync::Arc;

use thiserror::Error;

use crate::render::Image;
use crate::seed::SeedTree;

/// What an agent sees of a step: the state after it, in any task.
#[derive(Clone, Copy, Debug)]
pub struct View<'a> {
    /// Steps taken in the episode (0 after the reset).
    pub step: usize,
    /// The observation after the step, when the task renders them.
    pub observation: Option<&'a Image>,
    /// The goal's one-hot (a house's goal category; none in a maze).
    pub goal: Option<&'a [f32]>,
}

/// Something that picks an action from what the last step left it to see.
pub trait Agent: Send {
    /// Called at the start of every episode with its step 0.
    fn reset(&mut self, first: &View) -> Result<(), AgentError>;
    /// The next action, and what a policy made of the step.
    fn act(&mut self, last: &View) -> Result<Choice, AgentError>;
}

/// The most actions a task has (6: a house with the STOP action).
pub const MAX_ACTIONS: usize = 6;

/// A policy's probabilities of its actions, in action-id order: 3 in a maze, 5 or 6 in a
/// house. Reads as a slice.
#[derive(Clone, Copy, PartialEq)]
pub struct ActionProbs {
    values: [f32; MAX_ACTIONS],
    len: u8,
}

impl ActionProbs {
    /// The probabilities `p`, or `None` when there are more than [`MAX_ACTIONS`].
    pub fn new(p: &[f32]) -> Option<Self> {
        let mut values = [0.0; MAX_ACTIONS];
        values.get_mut(..p.len())?.copy_from_slice(p);
        Some(ActionProbs { values, len: p.len() as u8 })
    }

    /// Checks that they are a distribution: finite, non-negative, summing to 1 (within 1e-3),
    /// or says what is wrong with them.
    pub fn check(&self) -> Result<(), String> {
        if self.iter().any(|p| !p.is_finite()) {
            return Err(format!("the action probabilities {self:?} are not all finite numbers"));
        }
        if self.iter().any(|&p| p < 0.0) {
            return Err(format!("the action probabilities {self:?} include a negative one"));
        }
        let total: f64 = self.iter().map(|&p| f64::from(p)).sum();
        if (total - 1.0).abs() > 1e-3 {
            return Err(format!("the action probabilities {self:?} sum to {total}, not 1"));
        }
        Ok(())
    }
}

impl std::ops::Deref for ActionProbs {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        &self.values[..usize::from(self.len)]
    }
}

impl std::fmt::Debug for ActionProbs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl serde::Serialize for ActionProbs {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

impl From<[f32; 3]> for ActionProbs {
    fn from(p: [f32; 3]) -> Self {
        let mut values = [0.0; MAX_ACTIONS];
        values[..3].copy_from_slice(&p);
        ActionProbs { values, len: 3 }
    }
}

/// An agent's action (its id in the task's action list) and, for a policy, what it was chosen
/// from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Choice {
    /// The action's id.
    pub action: usize,
    /// The policy's probabilities of the actions, in id order.
    pub probs: Option<ActionProbs>,
    /// The critic's value of the state.
    pub value: Option<f32>,
    /// ε of the selection, when it has one.
    pub epsilon: Option<f64>,
    /// Whether the action was uniform exploration.
    pub exploratory: Option<bool>,
}

impl Choice {
    /// An action with nothing behind it (the random agent's).
    pub fn plain(action: usize) -> Self {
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
    /// A policy's answer at a step that is not a distribution over the task's actions.
    #[error("episode {episode} step {step}: {message}")]
    BadAnswer {
        /// The episode.
        episode: usize,
        /// The step the answer was for.
        step: usize,
        /// What is wrong with it.
        message: String,
    },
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

impl AgentError {
    /// The error as it happened at `step` of `episode`: a policy's failure to act is then named
    /// by both, as a bad answer is.
    pub fn at(self, episode: usize, step: usize) -> AgentError {
        match self {
            AgentError::Policy(message) => AgentError::BadAnswer { episode, step, message },
            other => other,
        }
    }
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

    /// A fresh agent for episode `episode` of a task with `actions` actions, whose randomness
    /// comes from `seeds`.
    pub fn build(&self, seeds: &SeedTree, episode: usize, actions: usize) -> Box<dyn Agent> {
        match self {
            AgentKind::Random => Box::new(RandomAgent::new(seeds, actions)),
            #[cfg(feature = "train")]
            AgentKind::Policy(p, s) => Box::new(PolicyAgent::new(p.clone(), *s, seeds)),
            AgentKind::Onnx(p, s) => Box::new(OnnxAgent::new(p.clone(), *s, seeds)),
            AgentKind::External(c) => Box::new(ExternalAgent::new(c.clone(), episode)),
        }
    }
}
