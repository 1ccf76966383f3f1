//! The paper's recurrent actor-critic (`neuralnets.py`, `*_maze`), in candle on the CPU:
//! the last `n_stack` observation features, oldest first → actor LSTM(128) → Dense 128 tanh →
//! Dense 128 tanh → softmax over the 3 actions; a separate critic LSTM(128) → Dense 128 tanh
//! ×2 → a linear value. Keras initialisation (Glorot-uniform kernels, orthogonal recurrent
//! kernels, zero biases with the forget gate's at 1), drawn from the run's `SeedTree` (candle's
//! own initialisers draw from an unseeded generator, so every parameter is overwritten).
//! Parameters are kept and saved in name order, never in a hash map's.

use std::collections::BTreeMap;
use std::path::Path;

use candle_core::{D, DType, Device, Tensor, Var};
use candle_nn::rnn::{LSTM, LSTMConfig, RNN};
use candle_nn::{Linear, Module, VarBuilder, VarMap};
use sha2::{Digest, Sha256};
use thiserror::Error;

use crate::hash::hex;
use crate::seed::{Draws, SeedTree};

/// Errors of the policy network.
#[derive(Debug, Error)]
pub enum PolicyError {
    /// A tensor operation failed (shapes, files).
    #[error("policy network: {0}")]
    Tensor(#[from] candle_core::Error),
    /// A checkpoint that does not fit the network.
    #[error("{path}: {message}")]
    Checkpoint {
        /// The file.
        path: String,
        /// What does not fit.
        message: String,
    },
}

/// The network's dimensions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct PolicyShape {
    /// Features per observation.
    pub input: usize,
    /// Observations per input sequence (the paper: 10).
    pub n_stack: usize,
    /// LSTM and dense width (the paper: 128).
    pub hidden: usize,
    /// Actions (3).
    pub actions: usize,
}

/// One tower: LSTM → two tanh layers → an output layer.
struct Tower {
    lstm: LSTM,
    d1: Linear,
    d2: Linear,
    out: Linear,
}

impl Tower {
    fn new(shape: &PolicyShape, outputs: usize, vb: VarBuilder) -> Result<Self, PolicyError> {
        let h = shape.hidden;
        Ok(Tower {
            lstm: candle_nn::rnn::lstm(shape.input, h, LSTMConfig::default(), vb.pp("lstm"))?,
            d1: candle_nn::linear(h, h, vb.pp("d1"))?,
            d2: candle_nn::linear(h, h, vb.pp("d2"))?,
            out: candle_nn::linear(h, outputs, vb.pp("out"))?,
        })
    }

    /// `[B, n, input]` → `[B, outputs]`: the last LSTM output through the dense layers.
    fn forward(&self, x: &Tensor) -> Result<Tensor, PolicyError> {
        let states = self.lstm.seq(x)?;
        let last = states.last().ok_or_else(|| candle_core::Error::Msg("an empty input sequence".into()))?;
        let y = self.d1.forward(last.h())?.tanh()?;
        let y = self.d2.forward(&y)?.tanh()?;
        Ok(self.out.forward(&y)?)
    }
}

/// The actor and the critic, sharing no weights (each has its own optimiser).
pub struct ActorCritic {
    shape: PolicyShape,
    actor_vars: VarMap,
    critic_vars: VarMap,
    actor: Tower,
    critic: Tower,
}

/// What the network says about a batch of input sequences.
pub struct PolicyOutput {
    /// Log-probabilities of the actions, `[B, actions]`.
    pub log_probs: Tensor,
    /// State values, `[B]`.
    pub values: Tensor,
}

impl ActorCritic {
    /// A freshly initialised network; the parameters are drawn from `seeds` (one stream per
    /// parameter name).
    pub fn new(shape: PolicyShape, seeds: &SeedTree) -> Result<Self, PolicyError> {
        let (actor_vars, critic_vars) = (VarMap::new(), VarMap::new());
        let dev = Device::Cpu;
        let actor = Tower::new(&shape, shape.actions, VarBuilder::from_varmap(&actor_vars, DType::F32, &dev))?;
        let critic = Tower::new(&shape, 1, VarBuilder::from_varmap(&critic_vars, DType::F32, &dev))?;
        let net = ActorCritic { shape, actor_vars, critic_vars, actor, critic };
        for (name, var) in net.named_vars() {
            var.set(&keras_init(&name, var.as_tensor().dims(), shape.hidden, &seeds.child(&name))?)?;
        }
        Ok(net)
    }

    /// The network's dimensions.
    pub fn shape(&self) -> PolicyShape {
        self.shape
    }

    /// Every parameter by name (`actor.lstm.weight_ih_l0`, ...), in name order.
    pub fn named_vars(&self) -> Vec<(String, Var)> {
        let mut all: Vec<(String, Var)> = Vec::new();
        for (prefix, map) in [("actor", &self.actor_vars), ("critic", &self.critic_vars)] {
            let data = map.data().lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            all.extend(data.iter().map(|(k, v)| (format!("{prefix}.{k}"), v.clone())));
        }
        all.sort_by(|a, b| a.0.cmp(&b.0));
        all
    }

    /// The actor's (`true`) or the critic's parameters, in name order.
    pub fn vars_of(&self, actor: bool) -> Vec<Var> {
        let prefix = if actor { "actor." } else { "critic." };
        self.named_vars().into_iter().filter(|(n, _)| n.starts_with(prefix)).map(|(_, v)| v).collect()
    }

    /// Log-probabilities and values of `x`, `[B, n_stack, input]`.
    pub fn forward(&self, x: &Tensor) -> Result<PolicyOutput, PolicyError> {
        let logits = self.actor.forward(x)?;
        let log_probs = candle_nn::ops::log_softmax(&logits, D::Minus1)?;
        let values = self.critic.forward(x)?.squeeze(1)?;
        Ok(PolicyOutput { log_probs, values })
    }

    /// Action probabilities and values of `batch` sequences given as one flat slice (each
    /// `n_stack × input` floats, oldest observation first).
    pub fn act(&self, flat: &[f32], batch: usize) -> Result<(Vec<Vec<f32>>, Vec<f32>), PolicyError> {
        let x = Tensor::from_slice(flat, (batch, self.shape.n_stack, self.shape.input), &Device::Cpu)?;
        let out = self.forward(&x)?;
        Ok((out.log_probs.exp()?.to_vec2::<f32>()?, out.values.to_vec1::<f32>()?))
    }

    /// The parameters as tensors by name.
    pub fn tensors(&self) -> BTreeMap<String, Tensor> {
        self.named_vars().into_iter().map(|(n, v)| (n, v.as_tensor().clone())).collect()
    }

    /// Sets every parameter from `tensors` (names and shapes must match exactly).
    pub fn load_tensors(&self, tensors: &BTreeMap<String, Tensor>, path: &Path) -> Result<(), PolicyError> {
        let bad = |message: String| PolicyError::Checkpoint { path: path.display().to_string(), message };
        for (name, var) in self.named_vars() {
            let t = tensors.get(&name).ok_or_else(|| bad(format!("no tensor '{name}'")))?;
            if t.dims() != var.as_tensor().dims() {
                return Err(bad(format!(
                    "'{name}' has shape {:?}, the network needs {:?}",
                    t.dims(),
                    var.as_tensor().dims()
                )));
            }
            var.set(&t.to_dtype(DType::F32)?)?;
        }
        Ok(())
    }

    /// SHA-256 over every parameter in name order: the name, then the f32 values little-endian.
    pub fn params_sha256(&self) -> Result<String, PolicyError> {
        let mut h = Sha256::new();
        for (name, t) in self.tensors() {
            h.update(name.as_bytes());
            for v in t.flatten_all()?.to_vec1::<f32>()? {
                h.update(v.to_le_bytes());
            }
        }
        Ok(hex(&h.finalize()))
    }
}

/// Keras' initial value of the parameter `name` (candle's torch layout), drawn from `seeds`.
fn keras_init(name: &str, dims: &[usize], hidden: usize, seeds: &SeedTree) -> Result<Tensor, PolicyError> {
    let mut rng = seeds.stream();
    let n: usize = dims.iter().product();
    let values: Vec<f32> = if name.ends_with("weight_hh_l0") {
        // Keras' recurrent kernel is (H, 4H), orthogonal; candle's is its transpose.
        let (rows, cols) = (dims[1], dims[0]);
        let q = orthogonal(rows, cols, &mut rng);
        (0..n).map(|i| q[(i % rows) * cols + i / rows] as f32).collect()
    } else if name.ends_with("weight") || name.ends_with("weight_ih_l0") {
        let (fan_out, fan_in) = (dims[0], dims[1]);
        let limit = (6.0 / (fan_in + fan_out) as f64).sqrt();
        (0..n).map(|_| rng.uniform(-limit, limit) as f32).collect()
    } else if name.ends_with("bias_ih_l0") {
        // unit_forget_bias: the forget gate (torch order i, f, g, o) starts at 1.
        (0..n).map(|i| if (hidden..2 * hidden).contains(&i) { 1.0 } else { 0.0 }).collect()
    } else {
        vec![0.0; n]
    };
    Ok(Tensor::from_vec(values, dims, &Device::Cpu)?)
}

/// A `rows × cols` matrix with orthonormal rows (or columns, whichever are fewer), row-major:
/// Gram–Schmidt (twice, for accuracy) over standard normal draws, as Keras' `Orthogonal`.
fn orthogonal(rows: usize, cols: usize, rng: &mut impl Draws) -> Vec<f64> {
    let (short, long) = (rows.min(cols), rows.max(cols));
    let mut normal = || {
        let (u1, u2) = (rng.random_sample().max(1e-300), rng.random_sample());
        (-2.0 * core_math::log(u1)).sqrt() * core_math::cos(2.0 * std::f64::consts::PI * u2)
    };
    let mut basis: Vec<Vec<f64>> = Vec::with_capacity(short);
    for _ in 0..short {
        let mut v: Vec<f64> = (0..long).map(|_| normal()).collect();
        for _ in 0..2 {
            for b in &basis {
                let dot: f64 = v.iter().zip(b).map(|(x, y)| x * y).sum();
                v.iter_mut().zip(b).for_each(|(x, y)| *x -= dot * y);
            }
        }
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        v.iter_mut().for_each(|x| *x /= norm);
        basis.push(v);
    }
    // `basis[i][j]`: row i of a short × long matrix; transpose when rows are the long side.
    let mut out = vec![0.0; rows * cols];
    for (i, b) in basis.iter().enumerate() {
        for (j, &x) in b.iter().enumerate() {
            if rows <= cols {
                out[i * cols + j] = x;
            } else {
                out[j * cols + i] = x;
            }
        }
    }
    out
}
