//! The paper's recurrent actor-critic (`neuralnets.py`, `*_maze`) on the CPU: the last
//! `n_stack` observation features, oldest first → actor LSTM(128) → Dense 128 tanh → Dense 128
//! tanh → softmax over the 3 actions; a separate critic LSTM(128) → Dense 128 tanh ×2 → a
//! linear value. Keras initialisation (Glorot-uniform kernels, orthogonal recurrent kernels,
//! zero biases with the forget gate's at 1), drawn from the run's `SeedTree`.
//!
//! Each tower's parameters are one flat vector in name order, in torch's (and candle's)
//! layouts and gate order i, f, g, o, so checkpoints are safetensors with candle's names.
//! The arithmetic (`kernel`) runs a block of input rows as a few matrix products per step;
//! the rows of a batch are cut into blocks of a fixed size, whatever the thread count, and
//! the blocks run in parallel. A row's outputs do not depend on the other rows of its batch,
//! and gradients are summed block by block in block order, so every result is the same on
//! any number of threads.

mod kernel;

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Mutex, PoisonError, RwLock};

use candle_core::{DType, Device, Tensor};
use rayon::prelude::*;
use sha2::{Digest, Sha256};
use thiserror::Error;

use crate::hash::hex;
use crate::seed::{Draws, SeedTree};
use kernel::{Layout, Work};

/// Rows per block of a training minibatch: the unit of parallel work, and of the order in
/// which gradients are summed.
const TRAIN_ROWS: usize = 64;
/// Rows per block of a forward pass ([`ActorCritic::act`]).
const ACT_ROWS: usize = 32;

/// Errors of the policy network.
#[derive(Debug, Error)]
pub enum PolicyError {
    /// A tensor operation failed (reading or writing checkpoint tensors).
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
    /// Inputs that do not fit the network.
    #[error("policy network: {0}")]
    Input(String),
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

/// The actor and the critic, sharing no weights (each has its own optimiser).
pub struct ActorCritic {
    shape: PolicyShape,
    /// The actor's and the critic's parameters, each flat in name order, each behind its own
    /// lock: a policy shared between threads can be set from a checkpoint, and the two towers
    /// can be trained at once.
    towers: [RwLock<Vec<f32>>; 2],
    /// Forward workspaces for [`ActorCritic::act`], taken and returned by each block.
    act_work: [Mutex<Vec<Work>>; 2],
    /// Each training block's workspace, its gradient and its outputs' gradient, per tower.
    train_work: [Mutex<Vec<TrainBlock>>; 2],
}

/// What one block of a training minibatch works in.
struct TrainBlock {
    work: Work,
    grad: Vec<f32>,
    g_out: Vec<f32>,
}

/// What the network says about a batch of input sequences.
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyOutput {
    /// Log-probabilities of the actions, one row per sequence.
    pub log_probs: Vec<Vec<f32>>,
    /// State values.
    pub values: Vec<f32>,
}

/// A loss over the rows of one block: `(first_row, outputs, g_out)` → the block's figures,
/// writing the loss's gradient with respect to the block's outputs (`[rows, outputs]`) into
/// `g_out`.
pub type BlockLoss<'a, S> = dyn Fn(usize, &[f32], &mut [f32]) -> S + Sync + 'a;

impl ActorCritic {
    /// A freshly initialised network; the parameters are drawn from `seeds` (one stream per
    /// parameter name).
    pub fn new(shape: PolicyShape, seeds: &SeedTree) -> Result<Self, PolicyError> {
        if shape.input == 0 || shape.n_stack == 0 || shape.hidden == 0 || shape.actions == 0 {
            return Err(PolicyError::Input(format!(
                "a network of shape {shape:?} (every dimension must be at least 1)"
            )));
        }
        let mut towers: [Vec<f32>; 2] = [vec![], vec![]];
        for (t, prefix) in ["actor", "critic"].into_iter().enumerate() {
            let layout = layout_of(shape, t);
            let mut values = vec![0.0; layout.len()];
            for p in layout.params() {
                let name = format!("{prefix}.{}", p.name);
                let n = p.dims.iter().product::<usize>();
                values[p.offset..][..n].copy_from_slice(&keras_init(&name, &p.dims, shape.hidden, &seeds.child(&name)));
            }
            towers[t] = values;
        }
        Ok(ActorCritic {
            shape,
            towers: towers.map(RwLock::new),
            act_work: [Mutex::new(Vec::new()), Mutex::new(Vec::new())],
            train_work: [Mutex::new(Vec::new()), Mutex::new(Vec::new())],
        })
    }

    /// The network's dimensions.
    pub fn shape(&self) -> PolicyShape {
        self.shape
    }

    /// Tower `t`'s layout (0 the actor, 1 the critic).
    fn layout(&self, t: usize) -> Layout {
        layout_of(self.shape, t)
    }

    /// Tower `t`'s parameters, to read.
    fn read(&self, t: usize) -> std::sync::RwLockReadGuard<'_, Vec<f32>> {
        self.towers[t].read().unwrap_or_else(PoisonError::into_inner)
    }

    /// The actor's (`true`) or the critic's parameters: their names (without the tower's
    /// prefix) and dimensions, in name order, as they lie in [`ActorCritic::params_mut`].
    pub fn param_dims(&self, actor: bool) -> Vec<(String, Vec<usize>)> {
        self.layout(usize::from(!actor)).params().into_iter().map(|p| (p.name.to_string(), p.dims)).collect()
    }

    /// The actor's (`true`) or the critic's parameters, flat in name order, to update in
    /// place.
    pub fn params_mut(&mut self, actor: bool) -> &mut [f32] {
        self.towers[usize::from(!actor)].get_mut().unwrap_or_else(PoisonError::into_inner)
    }

    /// Calls `f` with the actor's (`true`) or the critic's parameters to update in place, while
    /// the other tower may be read or trained on another thread.
    pub fn update_params<R>(&self, actor: bool, f: impl FnOnce(&mut [f32]) -> R) -> R {
        f(&mut self.towers[usize::from(!actor)].write().unwrap_or_else(PoisonError::into_inner))
    }

    /// How many parameters the actor (`true`) or the critic has.
    pub fn param_len(&self, actor: bool) -> usize {
        self.layout(usize::from(!actor)).len()
    }

    /// Floating-point operations per input sequence: `[forward, backward]` of both towers
    /// (the backward pass: the gradients of every parameter and of the hidden states).
    pub fn flops(&self) -> [f64; 2] {
        let [a, c] = [self.layout(0).flops(), self.layout(1).flops()];
        [a[0] + c[0], a[1] + c[1]]
    }

    /// Log-probabilities and values of `batch` sequences given as one flat slice (each
    /// `n_stack × input` floats, oldest observation first).
    pub fn forward(&self, flat: &[f32], batch: usize) -> Result<PolicyOutput, PolicyError> {
        let (logits, values) = self.outputs(flat, batch)?;
        let log_probs =
            logits.chunks_exact(self.shape.actions).map(|z| log_softmax(z).map(|l| l as f32).collect()).collect();
        Ok(PolicyOutput { log_probs, values })
    }

    /// Action probabilities and values of `batch` sequences given as one flat slice (each
    /// `n_stack × input` floats, oldest observation first).
    pub fn act(&self, flat: &[f32], batch: usize) -> Result<(Vec<Vec<f32>>, Vec<f32>), PolicyError> {
        let (logits, values) = self.outputs(flat, batch)?;
        let probs = logits
            .chunks_exact(self.shape.actions)
            .map(|z| log_softmax(z).map(|l| core_math::exp(l) as f32).collect())
            .collect();
        Ok((probs, values))
    }

    /// The actor's logits (`[batch, actions]`) and the critic's values of `batch` sequences.
    fn outputs(&self, flat: &[f32], batch: usize) -> Result<(Vec<f32>, Vec<f32>), PolicyError> {
        let row = self.shape.n_stack * self.shape.input;
        if flat.len() != batch * row {
            return Err(PolicyError::Input(format!(
                "{} input floats for {batch} sequences of {} × {}",
                flat.len(),
                self.shape.n_stack,
                self.shape.input
            )));
        }
        // Jobs: (tower, block), every block's outputs into its own slot.
        let blocks = batch.div_ceil(ACT_ROWS);
        let mut outputs: Vec<Vec<f32>> = vec![Vec::new(); 2 * blocks];
        let (actor, critic) = (self.read(0), self.read(1));
        let towers: [&[f32]; 2] = [&actor, &critic];
        outputs.par_iter_mut().enumerate().for_each(|(j, out)| {
            let (t, b) = (j / blocks, j % blocks);
            let (first, rows) = (b * ACT_ROWS, ACT_ROWS.min(batch - b * ACT_ROWS));
            let pool = &self.act_work[t];
            let taken = pool.lock().unwrap_or_else(PoisonError::into_inner).pop();
            let mut work = taken.unwrap_or_else(|| Work::new(self.layout(t), ACT_ROWS));
            work.load(rows, |k| &flat[(first + k) * row..][..row]);
            kernel::forward(towers[t], &mut work);
            out.extend_from_slice(work.outputs());
            pool.lock().unwrap_or_else(PoisonError::into_inner).push(work);
        });
        Ok((outputs[..blocks].concat(), outputs[blocks..].concat()))
    }

    /// The gradient of a loss of the actor's (`true`) or the critic's outputs over `batch`
    /// input sequences (`input(k)`: sequence k, `n_stack × input` floats, oldest first) into
    /// `grad` (laid out as the tower's parameters). The rows are cut into blocks of a fixed
    /// size that run in parallel; each block's loss gets the block's first row and the
    /// actor's logits or the critic's values of its rows, and writes their gradient. Returns
    /// the blocks' figures in block order. The two towers can be trained at once from two
    /// threads.
    pub fn gradient<'a, S: Send>(
        &self,
        actor: bool,
        batch: usize,
        input: &(dyn Fn(usize) -> &'a [f32] + Sync),
        loss: &BlockLoss<S>,
        grad: &mut [f32],
    ) -> Result<Vec<S>, PolicyError> {
        let t = usize::from(!actor);
        let layout = self.layout(t);
        if grad.len() != layout.len() {
            return Err(PolicyError::Input(format!(
                "a gradient of {} floats for {} parameters",
                grad.len(),
                layout.len()
            )));
        }
        let row = self.shape.n_stack * self.shape.input;
        if let Some(k) = (0..batch).find(|&k| input(k).len() != row) {
            return Err(PolicyError::Input(format!(
                "input sequence {k} has {} floats, the network takes {} × {}",
                input(k).len(),
                self.shape.n_stack,
                self.shape.input
            )));
        }
        let blocks = batch.div_ceil(TRAIN_ROWS);
        let mut work = self.train_work[t].lock().unwrap_or_else(PoisonError::into_inner);
        while work.len() < blocks {
            work.push(TrainBlock {
                work: Work::new(layout, TRAIN_ROWS),
                grad: vec![0.0; layout.len()],
                g_out: vec![0.0; TRAIN_ROWS * layout.outputs],
            });
        }
        Ok(tower_gradient(&self.read(t), &mut work[..blocks], batch, input, loss, grad))
    }

    /// The parameters as tensors by name.
    pub fn tensors(&self) -> BTreeMap<String, Tensor> {
        let towers = [self.read(0), self.read(1)];
        let mut out = BTreeMap::new();
        for (t, prefix) in ["actor", "critic"].into_iter().enumerate() {
            for p in self.layout(t).params() {
                let n = p.dims.iter().product::<usize>();
                let values = towers[t][p.offset..][..n].to_vec();
                // A vector and dimensions of the same element count cannot fail to make a tensor.
                if let Ok(tensor) = Tensor::from_vec(values, p.dims.as_slice(), &Device::Cpu) {
                    out.insert(format!("{prefix}.{}", p.name), tensor);
                }
            }
        }
        out
    }

    /// Sets every parameter from `tensors` (names and shapes must match exactly).
    pub fn load_tensors(&self, tensors: &BTreeMap<String, Tensor>, path: &Path) -> Result<(), PolicyError> {
        let bad = |message: String| PolicyError::Checkpoint { path: path.display().to_string(), message };
        for (t, prefix) in ["actor", "critic"].into_iter().enumerate() {
            let mut tower = self.towers[t].write().unwrap_or_else(PoisonError::into_inner);
            for p in self.layout(t).params() {
                let name = format!("{prefix}.{}", p.name);
                let tensor = tensors.get(&name).ok_or_else(|| bad(format!("no tensor '{name}'")))?;
                if tensor.dims() != p.dims.as_slice() {
                    return Err(bad(format!("'{name}' has shape {:?}, the network needs {:?}", tensor.dims(), p.dims)));
                }
                let values = tensor.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
                tower[p.offset..][..values.len()].copy_from_slice(&values);
            }
        }
        Ok(())
    }

    /// SHA-256 over every parameter in name order: the name, then the f32 values little-endian.
    pub fn params_sha256(&self) -> Result<String, PolicyError> {
        let towers = [self.read(0), self.read(1)];
        let mut h = Sha256::new();
        for (t, prefix) in ["actor", "critic"].into_iter().enumerate() {
            for p in self.layout(t).params() {
                let n = p.dims.iter().product::<usize>();
                h.update(format!("{prefix}.{}", p.name).as_bytes());
                for v in &towers[t][p.offset..][..n] {
                    h.update(v.to_le_bytes());
                }
            }
        }
        Ok(hex(&h.finalize()))
    }
}

/// One tower's gradient over a minibatch: its blocks in parallel, then their gradients summed
/// in block order into `grad`. Returns the blocks' loss figures in block order.
fn tower_gradient<'a, S: Send>(
    params: &[f32],
    blocks: &mut [TrainBlock],
    batch: usize,
    input: &(dyn Fn(usize) -> &'a [f32] + Sync),
    loss: &BlockLoss<S>,
    grad: &mut [f32],
) -> Vec<S> {
    let figures = blocks
        .par_iter_mut()
        .enumerate()
        .map(|(b, block)| {
            let first = b * TRAIN_ROWS;
            let rows = TRAIN_ROWS.min(batch - first);
            block.work.load(rows, |k| input(first + k));
            kernel::forward(params, &mut block.work);
            let g_out = &mut block.g_out[..block.work.outputs().len()];
            let figures = loss(first, block.work.outputs(), g_out);
            kernel::backward(params, &mut block.work, g_out, &mut block.grad);
            figures
        })
        .collect();
    grad.fill(0.0);
    for block in blocks.iter() {
        for (g, p) in grad.iter_mut().zip(&block.grad) {
            *g += p;
        }
    }
    figures
}

/// Tower `t`'s layout in a network of `shape` (0 the actor, 1 the critic).
fn layout_of(shape: PolicyShape, t: usize) -> Layout {
    let outputs = if t == 0 { shape.actions } else { 1 };
    Layout { input: shape.input, n_stack: shape.n_stack, hidden: shape.hidden, outputs }
}

/// Log-softmax of one row of logits, in f64 with correctly rounded `exp` and `log`.
fn log_softmax(logits: &[f32]) -> impl Iterator<Item = f64> + '_ {
    let max = logits.iter().fold(f64::NEG_INFINITY, |m, &v| m.max(f64::from(v)));
    let sum: f64 = logits.iter().map(|&v| core_math::exp(f64::from(v) - max)).sum();
    let lse = max + core_math::log(sum);
    logits.iter().map(move |&v| f64::from(v) - lse)
}

/// Keras' initial value of the parameter `name` (torch's layout), drawn from `seeds`.
fn keras_init(name: &str, dims: &[usize], hidden: usize, seeds: &SeedTree) -> Vec<f32> {
    let mut rng = seeds.stream();
    let n: usize = dims.iter().product();
    if name.ends_with("weight_hh_l0") {
        // Keras' recurrent kernel is (H, 4H), orthogonal; torch's is its transpose.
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
    }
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

#[cfg(test)]
impl ActorCritic {
    /// A network of `shape` initialised from `seed`, every parameter (biases too, so that no
    /// gradient is trivially zero) then moved by a uniform draw in ±`spread`: for tests.
    pub(crate) fn perturbed(shape: PolicyShape, seed: u64, spread: f64) -> ActorCritic {
        let seeds = SeedTree::new(seed);
        let mut net = ActorCritic::new(shape, &seeds.child("init")).unwrap();
        let mut rng = seeds.child("perturb").stream();
        for actor in [true, false] {
            for p in net.params_mut(actor) {
                *p += rng.uniform(-spread, spread) as f32;
            }
        }
        net
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_net(shape: PolicyShape, seed: u64) -> ActorCritic {
        ActorCritic::perturbed(shape, seed, 0.2)
    }

    fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(f)
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn a_rows_outputs_do_not_depend_on_its_batch_or_the_thread_count() {
        let shape = PolicyShape { input: 20, n_stack: 4, hidden: 64, actions: 3 };
        let net = random_net(shape, 1);
        let mut rng = SeedTree::new(2).stream();
        let rows = 2 * ACT_ROWS + 7;
        let flat: Vec<f32> = (0..rows * 80).map(|_| rng.random_sample() as f32).collect();
        let one = in_pool(1, || net.act(&flat, rows).unwrap());
        let two = in_pool(2, || net.act(&flat, rows).unwrap());
        assert_eq!(one, two);
        for (k, (probs, value)) in one.0.iter().zip(&one.1).enumerate() {
            let (alone_probs, alone_value) = net.act(&flat[k * 80..][..80], 1).unwrap();
            assert_eq!(bits(&alone_probs[0]), bits(probs), "row {k}");
            assert_eq!(alone_value[0].to_bits(), value.to_bits(), "row {k}");
            assert!((probs.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        }
        let out = net.forward(&flat, rows).unwrap();
        assert!(
            out.log_probs.iter().zip(&one.0).all(|(l, p)| l.iter().zip(p).all(|(l, p)| (l.exp() - p).abs() < 1e-6))
        );
        assert!(matches!(net.act(&flat[1..], rows), Err(PolicyError::Input(_))));
    }

    #[test]
    fn gradients_are_the_same_bits_on_one_and_two_threads() {
        let shape = PolicyShape { input: 30, n_stack: 3, hidden: 32, actions: 5 };
        let mut rng = SeedTree::new(3).stream();
        let batch = 3 * TRAIN_ROWS + 5;
        let flat: Vec<f32> = (0..batch * 90).map(|_| rng.random_sample() as f32).collect();
        let run = |threads: usize| {
            let net = random_net(shape, 4);
            let mut grads = [vec![0.0; net.param_len(true)], vec![0.0; net.param_len(false)]];
            let input = |k: usize| &flat[k * 90..][..90];
            // Any loss of the outputs: g = output + the row's index, figures the outputs' sum.
            let loss = |first: usize, out: &[f32], g: &mut [f32]| {
                let width = out.len() / g.len().max(1);
                for (k, (g, o)) in g.iter_mut().zip(out).enumerate() {
                    *g = o + ((first + k / width.max(1)) as f32) * 1e-3;
                }
                out.iter().map(|&o| f64::from(o)).sum::<f64>()
            };
            let [ga, gc] = &mut grads;
            let figures = in_pool(threads, || {
                rayon::join(
                    || net.gradient(true, batch, &input, &loss, ga).unwrap(),
                    || net.gradient(false, batch, &input, &loss, gc).unwrap(),
                )
            });
            (figures, grads)
        };
        let (one, two) = (run(1), run(2));
        assert_eq!(one.0.0.len(), 4);
        assert_eq!(one.0, two.0);
        assert_eq!(bits(&one.1[0]), bits(&two.1[0]));
        assert_eq!(bits(&one.1[1]), bits(&two.1[1]));
        assert!(one.1[0].iter().any(|&g| g != 0.0) && one.1[1].iter().any(|&g| g != 0.0));
        // Sequences or gradients of another length are refused, not read past.
        let net = random_net(shape, 4);
        let mut grad = vec![0.0; net.param_len(true)];
        let none = |_: usize, _: &[f32], _: &mut [f32]| ();
        assert!(matches!(net.gradient(true, 2, &|_| &flat[..89], &none, &mut grad), Err(PolicyError::Input(_))));
        assert!(matches!(net.gradient(false, 2, &|_| &flat[..90], &none, &mut grad), Err(PolicyError::Input(_))));
    }

    /// The shipped goldens' initial parameters and checkpoints hash as their records say, so
    /// the parameters are drawn, laid out and loaded as before.
    #[test]
    fn the_goldens_parameters_hash_as_recorded() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("goldens");
        for (name, update, input, actions) in [
            ("s3-cpu", 40, 144, 3),
            ("s5-cpu-geodesic", 120, 144, 3),
            ("house-one-cpu", 800, 198, 5),
            ("house-chair-stable", 800, 198, 5),
        ] {
            let run = root.join(name);
            let manifest: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(run.join("train.json")).unwrap()).unwrap();
            let config = &manifest["config"];
            let n = |k: &str| config[k].as_u64().unwrap() as usize;
            let shape = PolicyShape { input, n_stack: n("n_stack"), hidden: n("hidden"), actions };
            let net = ActorCritic::new(shape, &SeedTree::new(config["seed"].as_u64().unwrap()).child("init")).unwrap();
            assert_eq!(net.params_sha256().unwrap(), manifest["initial_params_sha256"].as_str().unwrap(), "{name}");
            let weights = run.join(format!("checkpoints/update-{update:06}.safetensors"));
            let record: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(weights.with_extension("json")).unwrap()).unwrap();
            let tensors = candle_core::safetensors::load(&weights, &Device::Cpu).unwrap().into_iter().collect();
            net.load_tensors(&tensors, &weights).unwrap();
            assert_eq!(net.params_sha256().unwrap(), record["params_sha256"].as_str().unwrap(), "{name}");
            assert_eq!(net.tensors().len(), 20);
            assert!(net.tensors().iter().all(|(k, t)| tensors[k].to_vec1::<f32>().ok() == t.to_vec1::<f32>().ok()));
        }
    }
}
