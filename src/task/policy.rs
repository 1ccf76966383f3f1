//! The policy a run names, loaded again to act: an ONNX model (a `.onnx` file) or a training
//! checkpoint, checked against the parameters' hash the run recorded and against the task it
//! acts in (its actions, its goal).

use std::path::Path;
use std::sync::Arc;

use super::{PolicyRef, RecordError};
use crate::agent::{AgentKind, OnnxPolicy, PolicyTask, Selection};
use crate::house::GOAL_CATEGORIES;
use crate::objectnav::StopRule;

/// The task a policy is loaded for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PolicyFor {
    /// The maze task: 3 actions, no goal.
    Maze,
    /// A house under a stop rule: its 5 or 6 actions, the goal category's one-hot.
    House(StopRule),
}

impl PolicyFor {
    /// What an ONNX policy must take and give for this task, at observations of `observe`.
    pub fn onnx_task(self, observe: Option<[usize; 2]>) -> PolicyTask {
        match self {
            PolicyFor::Maze => PolicyTask { observe, actions: 3, goal: None },
            PolicyFor::House(rule) => {
                PolicyTask { observe, actions: rule.action_count(), goal: Some(GOAL_CATEGORIES.len()) }
            }
        }
    }
}

/// Loads the policy a run recorded for `task` at observations of `observe` (`None`: the size
/// the policy fixes): the agent, and the observation size it takes. Refused when its parameters
/// no longer hash as recorded.
pub(crate) fn load_policy(
    policy: &PolicyRef,
    observe: Option<[usize; 2]>,
    task: PolicyFor,
) -> Result<(AgentKind, [usize; 2]), RecordError> {
    let mut found = policy.clone();
    let (kind, takes) = load_policy_fresh(&mut found, observe, task)?;
    if found.params_sha256 != policy.params_sha256 {
        return Err(RecordError::Config(format!(
            "{}: parameters hash {}, the run recorded {} (another model?)",
            policy.checkpoint, found.params_sha256, policy.params_sha256
        )));
    }
    Ok((kind, takes))
}

/// Loads the policy file `policy` names for `task` (a new run's), setting its parameters'
/// hash: the agent, and the observation size it takes.
pub fn load_policy_fresh(
    policy: &mut PolicyRef,
    observe: Option<[usize; 2]>,
    task: PolicyFor,
) -> Result<(AgentKind, [usize; 2]), RecordError> {
    let path = Path::new(&policy.checkpoint);
    let selection = Selection::parse(&policy.selection).map_err(|e| RecordError::Config(e.to_string()))?;
    let (kind, hash, takes) = if path.extension().is_some_and(|e| e == "onnx") {
        let sessions = rayon::current_num_threads();
        let loaded = OnnxPolicy::load(path, task.onnx_task(observe), sessions)
            .map_err(|e| RecordError::Config(e.to_string()))?;
        let (hash, takes) = (loaded.sha256.clone(), loaded.observe());
        (AgentKind::Onnx(Arc::new(loaded), selection), hash, takes)
    } else {
        load_checkpoint(path, selection, task)?
    };
    policy.params_sha256 = hash;
    Ok((kind, takes))
}

/// A training checkpoint as an agent for `task`, with its parameters' hash and observation size.
#[cfg(feature = "train")]
fn load_checkpoint(
    path: &Path,
    selection: Selection,
    task: PolicyFor,
) -> Result<(AgentKind, String, [usize; 2]), RecordError> {
    let config = |e: &dyn std::fmt::Display| RecordError::Config(e.to_string());
    let loaded = match task {
        PolicyFor::Maze => crate::agent::TrainedPolicy::load(path).map_err(|e| config(&e))?,
        PolicyFor::House(rule) => {
            let policy = crate::agent::TrainedPolicy::load_house(path).map_err(|e| config(&e))?;
            let trained = policy.house_stop_rule().unwrap_or(StopRule::Oracle);
            if trained != rule {
                return Err(config(&format!(
                    "{}: the policy was trained under the {} stop rule ({} actions), the run asks for {} (accepted: --stop {})",
                    path.display(),
                    trained.name(),
                    trained.action_count(),
                    rule.name(),
                    trained.name()
                )));
            }
            policy
        }
    };
    let (hash, takes) = (loaded.params_sha256.clone(), loaded.observe());
    Ok((AgentKind::Policy(Arc::new(loaded), selection), hash, takes))
}

/// Without the training feature a run of a trained policy cannot be executed.
#[cfg(not(feature = "train"))]
fn load_checkpoint(
    path: &Path,
    _selection: Selection,
    _task: PolicyFor,
) -> Result<(AgentKind, String, [usize; 2]), RecordError> {
    Err(RecordError::Config(format!(
        "the run's agent is the trained policy {}; this vsn was built without the 'train' feature",
        path.display()
    )))
}
