//! The uniform-random baseline (the released config's behaviour: ε-greedy with ε = 1).

use super::{Agent, AgentError, Choice, View};
use crate::seed::{ChaChaStream, Draws, SeedTree};

/// Picks each of the task's actions with equal probability from its own ChaCha stream.
pub struct RandomAgent {
    rng: ChaChaStream,
    actions: u32,
}

impl RandomAgent {
    /// An agent over `actions` actions drawing from the stream of `seeds`.
    pub fn new(seeds: &SeedTree, actions: usize) -> Self {
        RandomAgent { rng: seeds.stream(), actions: actions as u32 }
    }
}

impl Agent for RandomAgent {
    fn reset(&mut self, _first: &View) -> Result<(), AgentError> {
        Ok(())
    }

    fn act(&mut self, _last: &View) -> Result<Choice, AgentError> {
        Ok(Choice::plain(self.rng.randint(self.actions) as usize))
    }
}
