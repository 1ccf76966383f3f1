//! A trained policy as an agent: a training checkpoint loaded into the actor-critic
//! ([`TrainedPolicy`]), and the agent that acts with it ([`PolicyAgent`]): the last `n_stack`
//! observations' features, each followed by the goal's one-hot in a house (copies of the first
//! at reset) → the network's probabilities → the action by the named [`Selection`], its draws
//! from the agent's own stream.

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use candle_core::{Device, Tensor};
use serde::Deserialize;

use super::{ActionProbs, ActorCritic, Agent, AgentError, Choice, Features, PolicyError, PolicyShape, Selection, View};
use crate::house::GOAL_CATEGORIES;
use crate::objectnav::StopRule;
use crate::seed::{ChaChaStream, SeedTree};

/// What loading a policy needs from a training run's `train.json`.
#[derive(Deserialize)]
struct TrainJson {
    config: PolicyConfig,
}

#[derive(Deserialize)]
struct PolicyConfig {
    seed: u64,
    features: String,
    n_stack: usize,
    hidden: usize,
    #[serde(default)]
    task: Option<TaskView>,
    #[serde(default)]
    house: Option<HouseView>,
}

#[derive(Deserialize)]
struct TaskView {
    observe: [usize; 2],
}

#[derive(Deserialize)]
struct HouseView {
    stop: String,
    observe: [usize; 2],
}

/// A policy loaded from a training checkpoint.
pub struct TrainedPolicy {
    net: ActorCritic,
    features: Features,
    n_stack: usize,
    observe: [usize; 2],
    /// The stop rule of a policy trained on houses (none for a maze policy).
    house: Option<StopRule>,
    /// The training run it comes from.
    pub run: PathBuf,
    /// The checkpoint file.
    pub checkpoint: PathBuf,
    /// SHA-256 of its parameters.
    pub params_sha256: String,
}

impl TrainedPolicy {
    /// Loads a maze policy from `path`: a training run directory (its latest checkpoint) or one
    /// of its `checkpoints/update-NNNNNN.safetensors`; a house run is refused.
    pub fn load(path: &Path) -> Result<Self, PolicyError> {
        let policy = TrainedPolicy::open(path)?;
        if policy.house.is_some() {
            return Err(PolicyError::Checkpoint {
                path: path.display().to_string(),
                message:
                    "trained on houses (accepted here: a maze training run; evaluate it on a house test set: vsn eval --testset house-chair --checkpoint RUN)"
                        .to_string(),
            });
        }
        Ok(policy)
    }

    /// Loads a house policy from `path`, as [`TrainedPolicy::load`] does a maze policy; a maze
    /// run is refused.
    pub fn load_house(path: &Path) -> Result<Self, PolicyError> {
        let policy = TrainedPolicy::open(path)?;
        if policy.house.is_none() {
            return Err(PolicyError::Checkpoint {
                path: path.display().to_string(),
                message: "trained on mazes (accepted here: a house training run, [house] in its config; evaluate it on a maze test set)"
                    .to_string(),
            });
        }
        Ok(policy)
    }

    /// The weights file `path` names: a training run's latest checkpoint, or the checkpoint
    /// file itself; and the training run it belongs to.
    pub fn checkpoint_file(path: &Path) -> Result<(PathBuf, PathBuf), PolicyError> {
        let bad = |p: &Path, message: String| PolicyError::Checkpoint { path: p.display().to_string(), message };
        if !path.exists() {
            return Err(bad(
                path,
                "no such file or folder (accepted: a training run, or one of its checkpoints/update-NNNNNN.safetensors)"
                    .to_string(),
            ));
        }
        if path.is_dir() && !path.join("train.json").is_file() {
            let what =
                if path.join("manifest.json").is_file() { "; it is a recorded run, not a training run" } else { "" };
            return Err(bad(path, format!("not a training run: no train.json{what}")));
        }
        if path.is_dir() {
            Ok((path.to_path_buf(), latest_weights(path).map_err(|m| bad(path, m))?))
        } else if path.extension().is_none_or(|e| e != "safetensors") {
            let onnx = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("onnx"));
            Err(bad(
                path,
                format!(
                    "not a checkpoint (accepted: a training run's folder, or one of its checkpoints/update-NNNNNN.safetensors){}",
                    if onnx { "; an ONNX model plays with --policy" } else { "" }
                ),
            ))
        } else {
            let run = path.parent().and_then(Path::parent).map(Path::to_path_buf).unwrap_or_default();
            Ok((run, path.to_path_buf()))
        }
    }

    /// Loads the policy of a maze or a house run (either task; [`TrainedPolicy::house_stop_rule`]
    /// tells which).
    pub fn open(path: &Path) -> Result<Self, PolicyError> {
        let bad = |p: &Path, message: String| PolicyError::Checkpoint { path: p.display().to_string(), message };
        let (run, checkpoint) = Self::checkpoint_file(path)?;
        check_weights(&checkpoint).map_err(|m| bad(&checkpoint, m))?;
        let manifest_path = run.join("train.json");
        let text = std::fs::read_to_string(&manifest_path).map_err(|e| {
            bad(&manifest_path, format!("{e} (a checkpoint is read from its training run's checkpoints/ folder)"))
        })?;
        let config = serde_json::from_str::<TrainJson>(&text).map_err(|e| bad(&manifest_path, e.to_string()))?.config;
        let (observe, house) = match (&config.task, &config.house) {
            (_, Some(h)) => {
                let stop = StopRule::parse(&h.stop).map_err(|e| bad(&manifest_path, format!("house.stop: {e}")))?;
                (h.observe, Some(stop))
            }
            (Some(t), None) => (t.observe, None),
            (None, None) => return Err(bad(&manifest_path, "the configuration has no [task] or [house]".to_string())),
        };
        let [w, h] = observe;
        let features = Features::open(&config.features, (w, h)).map_err(|e| bad(&manifest_path, e.to_string()))?;
        let (goal, actions) = house.map_or((0, 3), |rule| (GOAL_CATEGORIES.len(), rule.action_count()));
        let shape =
            PolicyShape { input: features.dim() + goal, n_stack: config.n_stack, hidden: config.hidden, actions };
        let net = ActorCritic::new(shape, &SeedTree::new(config.seed).child("init"))?;
        let tensors: BTreeMap<String, Tensor> = candle_core::safetensors::load(&checkpoint, &Device::Cpu)
            .map_err(|e| bad(&checkpoint, format!("not a readable checkpoint ({e})")))?
            .into_iter()
            .collect();
        net.load_tensors(&tensors, &checkpoint)?;
        let params_sha256 = net.params_sha256()?;
        Ok(TrainedPolicy { net, features, n_stack: config.n_stack, observe, house, run, checkpoint, params_sha256 })
    }

    /// The observation size it was trained on.
    pub fn observe(&self) -> [usize; 2] {
        self.observe
    }

    /// The actor-critic network.
    pub fn network(&self) -> &ActorCritic {
        &self.net
    }

    /// The observation features the network reads.
    pub fn features(&self) -> &Features {
        &self.features
    }

    /// The stop rule of a house policy (none for a maze policy).
    pub fn house_stop_rule(&self) -> Option<StopRule> {
        self.house
    }

    /// Observations per network input.
    pub fn n_stack(&self) -> usize {
        self.n_stack
    }

    /// How many actions it chooses among (3 in a maze; 5 or 6 in a house).
    pub fn actions(&self) -> usize {
        self.net.shape().actions
    }

    /// Probabilities of the actions and the value after the observations `stack` (oldest
    /// first, each its features and, in a house, the goal's one-hot).
    pub fn decide(&self, stack: &VecDeque<Vec<f32>>) -> Result<(Vec<f32>, f32), PolicyError> {
        let input: Vec<f32> = stack.iter().flatten().copied().collect();
        let (mut probs, values) = self.net.act(&input, 1)?;
        Ok((probs.swap_remove(0), values[0]))
    }
}

/// Checks a checkpoint's weights file against the size and SHA-256 that its own JSON (the
/// `update-NNNNNN.json` beside it) lists, so a replaced or damaged file is never acted with.
fn check_weights(weights: &Path) -> Result<(), String> {
    #[derive(Deserialize)]
    struct Sum {
        size: u64,
        sha256: String,
    }
    #[derive(Deserialize)]
    struct CheckpointJson {
        weights: Sum,
    }
    let json = weights.with_extension("json");
    let text = std::fs::read_to_string(&json).map_err(|e| {
        format!("its record {} cannot be read ({e}); a checkpoint is checked against it", json.display())
    })?;
    let listed = serde_json::from_str::<CheckpointJson>(&text)
        .map_err(|e| format!("its record {} is not a checkpoint record ({e})", json.display()))?
        .weights;
    let bytes = std::fs::read(weights).map_err(|e| e.to_string())?;
    let sha256 = crate::hash::hex(&<sha2::Sha256 as sha2::Digest>::digest(&bytes));
    if bytes.len() as u64 != listed.size || sha256 != listed.sha256 {
        return Err(format!(
            "{} bytes with SHA-256 {sha256}, but {} lists {} bytes with SHA-256 {} (a replaced or damaged checkpoint; copy it again)",
            bytes.len(),
            json.display(),
            listed.size,
            listed.sha256
        ));
    }
    Ok(())
}

/// The checkpoint with the most updates in a training run's `checkpoints/`.
fn latest_weights(run: &Path) -> Result<PathBuf, String> {
    let folder = run.join("checkpoints");
    let mut names: Vec<String> = std::fs::read_dir(&folder)
        .map_err(|e| format!("{e} (expected a training run with a checkpoints/ folder)"))?
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().to_string()))
        .filter(|n| n.starts_with("update-") && n.ends_with(".safetensors"))
        .collect();
    names.sort();
    names.last().map(|n| folder.join(n)).ok_or_else(|| "no checkpoint yet".to_string())
}

/// A trained policy acting by a selection, with its own random stream.
pub struct PolicyAgent {
    policy: Arc<TrainedPolicy>,
    selection: Selection,
    rng: ChaChaStream,
    stack: VecDeque<Vec<f32>>,
}

impl PolicyAgent {
    /// An agent acting with `policy` by `selection`, drawing from the stream of `seeds`.
    pub fn new(policy: Arc<TrainedPolicy>, selection: Selection, seeds: &SeedTree) -> Self {
        PolicyAgent { policy, selection, rng: seeds.stream(), stack: VecDeque::new() }
    }

    /// The network's input for one step: the observation's features, then the goal's one-hot
    /// for a house policy.
    fn features(&self, view: &View) -> Result<Vec<f32>, AgentError> {
        let frame = view.observation.ok_or(AgentError::NoObservation)?;
        let [w, h] = self.policy.observe;
        if (frame.width, frame.height) != (w, h) {
            return Err(AgentError::Policy(format!(
                "the policy was trained on {w}x{h} observations, the env renders {}x{}",
                frame.width, frame.height
            )));
        }
        let mut out = self.policy.features.encode_all(&[frame]).map_err(|e| AgentError::Policy(e.to_string()))?;
        let mut input = out.pop().ok_or_else(|| AgentError::Policy("the features gave no values".to_string()))?;
        match (self.policy.house, view.goal) {
            (Some(_), Some(goal)) => input.extend_from_slice(goal),
            (None, None) => {}
            (Some(_), None) => return Err(AgentError::Policy("a house policy needs the goal's one-hot".to_string())),
            (None, Some(_)) => return Err(AgentError::Policy("a maze policy takes no goal".to_string())),
        }
        Ok(input)
    }
}

impl Agent for PolicyAgent {
    fn reset(&mut self, first: &View) -> Result<(), AgentError> {
        let first = self.features(first)?;
        self.stack = std::iter::repeat_n(first, self.policy.n_stack).collect();
        Ok(())
    }

    fn act(&mut self, last: &View) -> Result<Choice, AgentError> {
        if last.step > 0 {
            let next = self.features(last)?;
            self.stack.pop_front();
            self.stack.push_back(next);
        }
        let (probs, value) = self.policy.decide(&self.stack).map_err(|e| AgentError::Policy(e.to_string()))?;
        let (action, exploratory) = self.selection.pick(&probs, &mut self.rng);
        Ok(Choice {
            action,
            probs: ActionProbs::new(&probs),
            value: Some(value),
            epsilon: self.selection.epsilon(),
            exploratory: Some(exploratory),
        })
    }
}
