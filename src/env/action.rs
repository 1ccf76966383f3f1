//! The three discrete actions of the maze (there is no STOP: success is an oracle stop).

use super::EnvError;

/// An action, numbered as in the reference's `Discrete(3)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Action {
    /// 0: turn left (+turn step).
    TurnLeft = 0,
    /// 1: turn right (−turn step).
    TurnRight = 1,
    /// 2: move forward one step.
    MoveForward = 2,
}

impl Action {
    /// All actions by id.
    pub const ALL: [Action; 3] = [Action::TurnLeft, Action::TurnRight, Action::MoveForward];

    /// The actions' names by id.
    pub const NAMES: [&'static str; 3] = ["turn_left", "turn_right", "move_forward"];

    /// The action's id (0, 1, 2).
    pub fn id(self) -> u8 {
        self as u8
    }

    /// The action with this id.
    pub fn from_id(id: u8) -> Option<Action> {
        Action::ALL.get(usize::from(id)).copied()
    }
}

/// Parses a list of action ids separated by whitespace and/or commas.
pub fn parse_actions(text: &str) -> Result<Vec<Action>, EnvError> {
    text.split(|c: char| c.is_whitespace() || c == ',')
        .filter(|t| !t.is_empty())
        .enumerate()
        .map(|(i, token)| {
            token
                .parse::<u8>()
                .ok()
                .and_then(Action::from_id)
                .ok_or_else(|| EnvError::BadAction { token: token.chars().take(40).collect(), position: i + 1 })
        })
        .collect()
}
