//! Action selection by name, for training and evaluation (`RL_Agent/.../action_selection_options.py`):
//! `egreedy:EPS` (the reference's `greedy_action`: uniform with probability ε, else the argmax),
//! `egreedy-sample:EPS` (`greedy_random_choice`: uniform with probability ε, else a sample from
//! π), `sample`, `argmax`, `random`.

use serde::{Deserialize, Serialize};

use super::AgentError;
use crate::seed::Draws;

/// How an action is chosen from the policy's probabilities.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Selection {
    /// Uniform with probability ε, else the most probable action.
    EGreedy(f64),
    /// Uniform with probability ε, else a sample from the policy.
    EGreedySample(f64),
    /// A sample from the policy.
    Sample,
    /// The most probable action.
    Argmax,
    /// Uniform, ignoring the policy.
    Random,
}

impl Selection {
    /// Parses a selection name; an `EPS` is in 0..=1.
    pub fn parse(text: &str) -> Result<Self, AgentError> {
        let bad = || AgentError::UnknownSelection(text.to_string());
        let eps = |v: &str| match v.parse::<f64>() {
            Ok(e) if (0.0..=1.0).contains(&e) => Ok(e),
            Ok(_) => Err(AgentError::EpsilonOutOfRange(text.to_string())),
            Err(_) => Err(bad()),
        };
        match text.split_once(':') {
            Some(("egreedy", v)) => Ok(Selection::EGreedy(eps(v)?)),
            Some(("egreedy-sample", v)) => Ok(Selection::EGreedySample(eps(v)?)),
            None if text == "sample" => Ok(Selection::Sample),
            None if text == "argmax" => Ok(Selection::Argmax),
            None if text == "random" => Ok(Selection::Random),
            _ => Err(bad()),
        }
    }

    /// Its name, as [`Selection::parse`] reads it.
    pub fn name(self) -> String {
        match self {
            Selection::EGreedy(e) => format!("egreedy:{e}"),
            Selection::EGreedySample(e) => format!("egreedy-sample:{e}"),
            Selection::Sample => "sample".to_string(),
            Selection::Argmax => "argmax".to_string(),
            Selection::Random => "random".to_string(),
        }
    }

    /// The same selection with ε set to `eps` (a selection without ε is unchanged).
    pub fn with_epsilon(self, eps: f64) -> Self {
        match self {
            Selection::EGreedy(_) => Selection::EGreedy(eps),
            Selection::EGreedySample(_) => Selection::EGreedySample(eps),
            other => other,
        }
    }

    /// Its ε, if it has one.
    pub fn epsilon(self) -> Option<f64> {
        match self {
            Selection::EGreedy(e) | Selection::EGreedySample(e) => Some(e),
            _ => None,
        }
    }

    /// Picks an action from `probs`; returns it and whether it was exploratory (uniform).
    /// Draws come from `rng` in a fixed order: the ε test (when there is an ε), then the
    /// action.
    pub fn pick(self, probs: &[f32], rng: &mut impl Draws) -> (usize, bool) {
        let explore = match self {
            Selection::EGreedy(e) | Selection::EGreedySample(e) => rng.random_sample() < e,
            Selection::Random => true,
            Selection::Sample | Selection::Argmax => false,
        };
        if explore {
            return (rng.randint(probs.len() as u32) as usize, true);
        }
        match self {
            Selection::EGreedySample(_) | Selection::Sample => (sample(probs, rng.random_sample()), false),
            _ => (argmax(probs), false),
        }
    }
}

/// The index of the largest probability (the first on ties).
pub fn argmax(probs: &[f32]) -> usize {
    probs.iter().enumerate().fold(0, |best, (i, &p)| if p > probs[best] { i } else { best })
}

/// The action whose cumulative probability first exceeds `u` (in 0..1).
fn sample(probs: &[f32], u: f64) -> usize {
    let mut total = 0.0f64;
    for (i, &p) in probs.iter().enumerate() {
        total += f64::from(p);
        if u < total {
            return i;
        }
    }
    probs.len() - 1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seed::SeedTree;

    #[test]
    fn selections_parse_and_pick_as_named() {
        assert_eq!(Selection::parse("egreedy:0.2").unwrap(), Selection::EGreedy(0.2));
        assert_eq!(Selection::parse("argmax").unwrap(), Selection::Argmax);
        assert_eq!(Selection::parse("egreedy:1.5"), Err(AgentError::EpsilonOutOfRange("egreedy:1.5".into())));
        assert_eq!(Selection::parse("egreedy:x"), Err(AgentError::UnknownSelection("egreedy:x".into())));
        assert!(Selection::parse("greedy").is_err());
        let mut rng = SeedTree::new(1).stream();
        let probs = [0.1, 0.7, 0.2];
        assert_eq!(Selection::Argmax.pick(&probs, &mut rng), (1, false));
        assert!((0..100).all(|_| !Selection::EGreedy(0.0).pick(&probs, &mut rng).1));
        assert!((0..100).all(|_| Selection::EGreedy(1.0).pick(&probs, &mut rng).1));
        let picks: Vec<usize> = (0..3000).map(|_| Selection::Sample.pick(&probs, &mut rng).0).collect();
        let share = picks.iter().filter(|&&a| a == 1).count() as f64 / 3000.0;
        assert!((share - 0.7).abs() < 0.05, "{share}");
    }
}
