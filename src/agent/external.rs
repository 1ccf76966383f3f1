//! An external agent: someone else's policy (a Python callable, another program) whose choices
//! were made outside `vsn` and are played back step by step. Evaluation from Python, recording
//! from Python and the replay of such runs all play the world through the usual episode loop
//! with this agent, so their hashes and metrics are those of the CLI.

use std::collections::BTreeMap;
use std::sync::Arc;

use super::{Agent, AgentError, Choice, View};

/// What an external agent chose, per episode, and who it is.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExternalChoices {
    /// The agent's name, as the user gives it.
    pub name: String,
    /// The agent's version, as the user gives it.
    pub version: String,
    /// The choices of each episode, by episode index, in step order.
    pub episodes: BTreeMap<usize, Vec<Choice>>,
}

/// Plays one episode's recorded choices in order.
pub struct ExternalAgent {
    episode: usize,
    choices: Arc<ExternalChoices>,
    next: usize,
}

impl ExternalAgent {
    /// The agent for episode `episode` of `choices`.
    pub fn new(choices: Arc<ExternalChoices>, episode: usize) -> Self {
        ExternalAgent { episode, choices, next: 0 }
    }
}

impl Agent for ExternalAgent {
    fn reset(&mut self, _first: &View) -> Result<(), AgentError> {
        self.next = 0;
        Ok(())
    }

    fn act(&mut self, last: &View) -> Result<Choice, AgentError> {
        let episode = self.choices.episodes.get(&self.episode).map_or(&[][..], Vec::as_slice);
        let choice = episode.get(self.next).copied().ok_or(AgentError::OutOfChoices {
            episode: self.episode,
            given: episode.len(),
            step: last.step + 1,
        })?;
        self.next += 1;
        Ok(choice)
    }
}
