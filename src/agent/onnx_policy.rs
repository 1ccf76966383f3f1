//! ONNX policies: anyone's network (exported from PyTorch with `torch.onnx.export`, or written
//! by `vsn export onnx`) acting through ONNX Runtime under a documented contract, checked when
//! the model is loaded ([`POLICY_CONTRACT`]). Each step runs the model on one observation, with
//! one intra-op thread and deterministic compute, so the same machine gives the same bits on any
//! number of worker threads.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use ort::session::Session;
use ort::value::{Tensor, TensorElementType, ValueType};

use super::encoder::{EncoderError, ort_session};
use super::{ActionProbs, Agent, AgentError, Choice, Selection, View};
use crate::render::Image;
use crate::seed::{ChaChaStream, SeedTree};

/// The input/output contract an ONNX policy must meet (A: the task's actions, 3 in a maze, 5
/// or 6 in a house; G: the goal one-hot's length, 6 in a house).
pub const POLICY_CONTRACT: &str = "inputs 'obs' uint8 [N, H, W, 3], optional 'goal' float32 [N, G] (a house's \
goal one-hot), optional 'first' bool or float32 [N], float32 state pairs 'NAME_in'/'NAME_out'; outputs 'probs' or \
'logits' float32 [N, A], optional 'value' float32 [N] or [N, 1]";

/// What an ONNX policy is loaded for: the task's observation size, its actions and its goal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PolicyTask {
    /// The observation size `[width, height]` (`None`: the size the model's `obs` fixes).
    pub observe: Option<[usize; 2]>,
    /// How many actions the task has.
    pub actions: usize,
    /// The length of the task's goal one-hot, when it has a goal.
    pub goal: Option<usize>,
}

/// Where the action distribution comes from.
#[derive(Clone, Debug)]
enum Distribution {
    /// Probabilities, as the model gives them.
    Probs(String),
    /// Logits, turned into probabilities by vsn's softmax (f64, correctly rounded `exp`).
    Logits(String),
}

/// A recurrent state input and the output that feeds it.
#[derive(Clone, Debug)]
struct StatePair {
    input: String,
    output: String,
    /// Its shape at batch 1 (dynamic dimensions are 1).
    dims: Vec<i64>,
}

/// How `first` is fed.
#[derive(Clone, Copy, Debug)]
enum FirstInput {
    Bool,
    Float,
}

/// A loaded ONNX policy.
pub struct OnnxPolicy {
    sessions: Vec<Mutex<Session>>,
    /// The model file.
    pub path: PathBuf,
    /// SHA-256 of the model file.
    pub sha256: String,
    observe: [usize; 2],
    actions: usize,
    goal: bool,
    first: Option<FirstInput>,
    states: Vec<StatePair>,
    distribution: Distribution,
    value: Option<String>,
}

impl std::fmt::Debug for OnnxPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxPolicy").field("path", &self.path).field("sha256", &self.sha256).finish_non_exhaustive()
    }
}

fn tensor_dims(v: &ValueType) -> Option<(TensorElementType, Vec<i64>)> {
    match v {
        ValueType::Tensor { ty, shape, .. } => Some((*ty, shape.to_vec())),
        _ => None,
    }
}

/// Whether a model dimension accepts `n` (a dynamic one accepts anything).
fn fits(dim: i64, n: usize) -> bool {
    dim < 0 || dim == n as i64
}

impl OnnxPolicy {
    /// Loads `path` for `task` and checks it against [`POLICY_CONTRACT`]; `sessions` sessions
    /// let that many episodes run the model at once.
    pub fn load(path: &Path, task: PolicyTask, sessions: usize) -> Result<Self, EncoderError> {
        let PolicyTask { observe, actions, goal: task_goal } = task;
        let label = path.display().to_string();
        let bytes =
            std::fs::read(path).map_err(|e| EncoderError::Model { path: label.clone(), message: e.to_string() })?;
        let sha256 = crate::hash::hex(&<sha2::Sha256 as sha2::Digest>::digest(&bytes));
        let first_session = ort_session(&bytes, &label)?;
        let contract = |message: String| EncoderError::PolicyContract { path: label.clone(), message };
        let mut obs = None;
        let mut goal = false;
        let mut first = None;
        let mut state_inputs = Vec::new();
        for input in first_session.inputs() {
            let name = input.name();
            let (ty, dims) =
                tensor_dims(input.dtype()).ok_or_else(|| contract(format!("input '{name}' is not a tensor")))?;
            match name {
                "obs" => obs = Some((ty, dims)),
                "goal" => {
                    let Some(g) = task_goal else {
                        return Err(contract(
                            "input 'goal' is for a task with a goal (a house); this task has none".into(),
                        ));
                    };
                    if ty != TensorElementType::Float32 || dims.len() != 2 || !fits(dims[1], g) {
                        return Err(contract(format!("input 'goal' is {ty:?} {dims:?} (accepted: float32 [N, {g}])")));
                    }
                    goal = true;
                }
                "first" => {
                    first = Some(match (ty, dims.as_slice()) {
                        (TensorElementType::Bool, [_]) => FirstInput::Bool,
                        (TensorElementType::Float32, [_]) => FirstInput::Float,
                        _ => return Err(contract(format!("input 'first' is {ty:?} {dims:?}"))),
                    })
                }
                _ if name.ends_with("_in") => {
                    if ty != TensorElementType::Float32 {
                        return Err(contract(format!("state input '{name}' is {ty:?}")));
                    }
                    state_inputs.push((name.to_string(), dims));
                }
                _ => return Err(contract(format!("unknown input '{name}'"))),
            }
        }
        let (oty, odims) = obs.ok_or_else(|| contract("no input 'obs'".to_string()))?;
        let fixed = |d: i64| usize::try_from(d).ok().filter(|&d| d > 0);
        let observe = match (observe, odims.as_slice()) {
            (_, [_, h, w, 3]) if oty == TensorElementType::Uint8 => match observe {
                Some([width, height]) if fits(*w, width) && fits(*h, height) => [width, height],
                None if fixed(*w).is_some() && fixed(*h).is_some() => [*w as usize, *h as usize],
                None => return Err(contract("input 'obs' leaves the image size open: give --observe WxH".into())),
                Some([width, height]) => {
                    return Err(contract(format!(
                        "input 'obs' is uint8 {odims:?}, which does not take {width}x{height} observations ([N, {height}, {width}, 3])"
                    )));
                }
            },
            _ => return Err(contract(format!("input 'obs' is {oty:?} {odims:?}"))),
        };
        let outputs: Vec<(String, TensorElementType, Vec<i64>)> = first_session
            .outputs()
            .iter()
            .filter_map(|o| tensor_dims(o.dtype()).map(|(t, d)| (o.name().to_string(), t, d)))
            .collect();
        let output = |name: &str| outputs.iter().find(|(n, _, _)| n == name);
        let distribution = match (output("probs"), output("logits")) {
            (Some((n, t, d)), _) | (None, Some((n, t, d))) => {
                if *t != TensorElementType::Float32 || d.len() != 2 || !fits(d[1], actions) {
                    return Err(contract(format!(
                        "output '{n}' is {t:?} {d:?} (accepted: float32 [N, {actions}], the task's {actions} actions)"
                    )));
                }
                if n == "probs" { Distribution::Probs(n.clone()) } else { Distribution::Logits(n.clone()) }
            }
            (None, None) => return Err(contract("no output 'probs' or 'logits'".to_string())),
        };
        let value = match output("value") {
            Some((n, TensorElementType::Float32, d)) if d.len() == 1 || (d.len() == 2 && fits(d[1], 1)) => {
                Some(n.clone())
            }
            Some((n, t, d)) => return Err(contract(format!("output '{n}' is {t:?} {d:?}"))),
            None => None,
        };
        let mut states = Vec::new();
        for (input, dims) in state_inputs {
            let out_name = format!("{}_out", input.trim_end_matches("_in"));
            let Some((_, t, d)) = output(&out_name) else {
                return Err(contract(format!("state input '{input}' has no output '{out_name}'")));
            };
            let at_one: Vec<i64> = dims.iter().map(|&x| if x < 0 { 1 } else { x }).collect();
            let out_at_one: Vec<i64> = d.iter().map(|&x| if x < 0 { 1 } else { x }).collect();
            if *t != TensorElementType::Float32 || at_one != out_at_one {
                return Err(contract(format!("state output '{out_name}' is {t:?} {d:?}, its input {dims:?}")));
            }
            states.push(StatePair { input, output: out_name, dims: at_one });
        }
        let mut all = vec![Mutex::new(first_session)];
        for _ in 1..sessions.max(1) {
            all.push(Mutex::new(ort_session(&bytes, &label)?));
        }
        Ok(OnnxPolicy {
            sessions: all,
            path: path.to_path_buf(),
            sha256,
            observe,
            actions,
            goal,
            first,
            states,
            distribution,
            value,
        })
    }

    /// The observation size it takes (`[width, height]`).
    pub fn observe(&self) -> [usize; 2] {
        self.observe
    }

    /// How many actions it chooses among.
    pub fn actions(&self) -> usize {
        self.actions
    }

    /// Runs the model on one observation (and the goal's one-hot, when it takes one) with the
    /// given recurrent states.
    fn run(&self, frame: &Image, goal: Option<&[f32]>, first: bool, states: &[Vec<f32>]) -> Result<Step, String> {
        let [w, h] = self.observe;
        if (frame.width, frame.height) != (w, h) {
            return Err(format!(
                "the policy takes {w}x{h} observations, the env renders {}x{}",
                frame.width, frame.height
            ));
        }
        let err = |e: ort::Error| format!("{}: {e}", self.path.display());
        let mut inputs: Vec<(String, ort::value::DynValue)> = Vec::with_capacity(2 + states.len());
        inputs.push((
            "obs".to_string(),
            Tensor::from_array(([1usize, h, w, 3], frame.rgb.clone())).map_err(err)?.into_dyn(),
        ));
        if self.goal {
            let goal = goal.ok_or("the policy takes the goal's one-hot, the task gives none")?;
            inputs.push((
                "goal".to_string(),
                Tensor::from_array(([1usize, goal.len()], goal.to_vec())).map_err(err)?.into_dyn(),
            ));
        }
        match self.first {
            Some(FirstInput::Bool) => {
                inputs.push(("first".to_string(), Tensor::from_array(([1usize], vec![first])).map_err(err)?.into_dyn()))
            }
            Some(FirstInput::Float) => inputs.push((
                "first".to_string(),
                Tensor::from_array(([1usize], vec![if first { 1.0f32 } else { 0.0 }])).map_err(err)?.into_dyn(),
            )),
            None => {}
        }
        for (pair, values) in self.states.iter().zip(states) {
            let dims: Vec<usize> = pair.dims.iter().map(|&d| d as usize).collect();
            inputs.push((pair.input.clone(), Tensor::from_array((dims, values.clone())).map_err(err)?.into_dyn()));
        }
        // Any free session (all give the same bits); wait for one when every session is busy.
        let session = self
            .sessions
            .iter()
            .find_map(|s| s.try_lock().ok())
            .map_or_else(|| self.sessions[0].lock().map_err(|_| "a policy session panicked".to_string()), Ok)?;
        let mut session = session;
        let outputs = session.run(inputs).map_err(err)?;
        let floats = |name: &str| -> Result<Vec<f32>, String> {
            let (_, values) = outputs[name].try_extract_tensor::<f32>().map_err(err)?;
            Ok(values.to_vec())
        };
        let probs = match &self.distribution {
            Distribution::Probs(name) => floats(name)?,
            Distribution::Logits(name) => softmax(&floats(name)?),
        };
        if probs.len() != self.actions {
            return Err(format!("'probs' has {} values, not {}", probs.len(), self.actions));
        }
        let probs = ActionProbs::new(&probs).ok_or_else(|| format!("'probs' has {} values", probs.len()))?;
        probs.check().map_err(|e| format!("{}: {e}", self.path.display()))?;
        let value = self.value.as_deref().map(floats).transpose()?.and_then(|v| v.first().copied());
        let mut next = Vec::with_capacity(self.states.len());
        for (pair, before) in self.states.iter().zip(states) {
            let after = floats(&pair.output)?;
            if after.len() != before.len() {
                return Err(format!("state '{}' has {} values, its input {}", pair.output, after.len(), before.len()));
            }
            next.push(after);
        }
        Ok(Step { probs, value, states: next })
    }
}

/// What one run of the model gives: the action probabilities, the value (when the model has
/// one) and the next recurrent states.
struct Step {
    probs: ActionProbs,
    value: Option<f32>,
    states: Vec<Vec<f32>>,
}

/// Softmax in f64 with correctly rounded `exp`, so every machine gets the same probabilities.
fn softmax(logits: &[f32]) -> Vec<f32> {
    let max = logits.iter().fold(f64::NEG_INFINITY, |m, &l| m.max(f64::from(l)));
    let e: Vec<f64> = logits.iter().map(|&l| core_math::exp(f64::from(l) - max)).collect();
    let total: f64 = e.iter().sum();
    e.iter().map(|v| (v / total) as f32).collect()
}

/// An ONNX policy acting by a selection, with its own random stream and recurrent state.
pub struct OnnxAgent {
    policy: Arc<OnnxPolicy>,
    selection: Selection,
    rng: ChaChaStream,
    states: Vec<Vec<f32>>,
}

impl OnnxAgent {
    /// An agent acting with `policy` by `selection`, drawing from the stream of `seeds`.
    pub fn new(policy: Arc<OnnxPolicy>, selection: Selection, seeds: &SeedTree) -> Self {
        OnnxAgent { policy, selection, rng: seeds.stream(), states: Vec::new() }
    }
}

impl Agent for OnnxAgent {
    fn reset(&mut self, _first: &View) -> Result<(), AgentError> {
        self.states = self.policy.states.iter().map(|s| vec![0.0; s.dims.iter().product::<i64>() as usize]).collect();
        Ok(())
    }

    fn act(&mut self, last: &View) -> Result<Choice, AgentError> {
        let frame = last.observation.ok_or(AgentError::NoObservation)?;
        let Step { probs, value, states } =
            self.policy.run(frame, last.goal, last.step == 0, &self.states).map_err(AgentError::Policy)?;
        self.states = states;
        let (action, exploratory) = self.selection.pick(&probs, &mut self.rng);
        Ok(Choice {
            action,
            probs: Some(probs),
            value: Some(value.unwrap_or(f32::NAN)),
            epsilon: self.selection.epsilon(),
            exploratory: Some(exploratory),
        })
    }
}
