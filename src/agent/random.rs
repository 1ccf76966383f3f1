//! The uniform-random baseline (the released config's behaviour: ε-greedy with ε = 1).

use super::{Agent, AgentError, Choice};
use crate::env::{Action, StepOutcome};
use crate::render::Image;
use crate::seed::{ChaChaStream, Draws, SeedTree};

/// Picks each of the three actions with probability 1/3 from its own ChaCha stream.
pub struct RandomAgent {
    rng: ChaChaStream,
}

impl RandomAgent {
    /// An agent drawing from the stream of `seeds`.
    pub fn new(seeds: &SeedTree) -> Self {
        RandomAgent { rng: seeds.stream() }
    }
}

impl Agent for RandomAgent {
    fn reset(&mut self, _first: &StepOutcome, _observation: Option<&Image>) -> Result<(), AgentError> {
        Ok(())
    }

    fn act(&mut self, _last: &StepOutcome, _observation: Option<&Image>) -> Result<Choice, AgentError> {
        Ok(Choice::plain(Action::ALL[self.rng.randint(3) as usize]))
    }
}
