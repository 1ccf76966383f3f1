//! Textbook per-sample PPO over a batch of whole episodes: GAE(γ, λ) per episode with its own
//! boundary (a success ends it with value 0, a time-out bootstraps from the value of the state
//! it stopped in), advantages normalised over the batch, the clipped surrogate against the
//! behaviour policy's probability of the action taken, an optional entropy bonus, the
//! critic's squared error, and one Adam step each for the actor and the critic per minibatch.
//! Minibatches are a permutation drawn from the update's `SeedTree` node, so the update does
//! not depend on the thread count. (The reference's quirks are in `docs/training.md`.)

use candle_core::{DType, Device, Tensor};
use serde::{Deserialize, Serialize};

use super::TrainError;
use crate::agent::ActorCritic;
use crate::seed::{Draws, SeedTree};

/// PPO's settings (defaults: the paper's).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Discount.
    pub gamma: f64,
    /// GAE's λ.
    pub lambda: f64,
    /// Surrogate clip range.
    pub clip: f64,
    /// Adam learning rate of the actor.
    pub actor_lr: f64,
    /// Adam learning rate of the critic.
    pub critic_lr: f64,
    /// Passes over the batch per update.
    pub epochs: usize,
    /// Samples per minibatch.
    pub minibatch: usize,
    /// Entropy bonus weight (the paper: 0).
    pub entropy: f64,
    /// Which policy's probability the ratio is taken on.
    pub ratio: RatioOf,
    /// Stops the actor's epochs of an update early (Stable-Baselines3's `target_kl`): once a
    /// minibatch's approximate KL from the behaviour policy, measured before its step, exceeds
    /// 1.5 × this, the actor takes no more steps in the update (the critic finishes its
    /// epochs). None: every step is taken (the paper's PPO).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_kl: Option<f64>,
    /// Anneals both learning rates linearly to 0 over the run (CleanRL's `anneal_lr`): update
    /// u of N steps with lr·(1 − u/N). False: constant rates (the paper's PPO).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub anneal_lr: bool,
}

/// What PPO's probability ratio compares.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RatioOf {
    /// The network's π(a) (textbook PPO; an ε-uniform action's π(a) can be tiny, so its ratio
    /// is unbounded).
    #[default]
    Policy,
    /// The policy that acted: with `egreedy-sample:ε` over n actions, ε/n + (1 − ε)·π(a), so
    /// every ratio is bounded by n/ε (3/ε in a maze, 5/ε in a house under the oracle stop).
    Behaviour,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            gamma: 0.97,
            lambda: 0.9,
            clip: 0.15,
            actor_lr: 1e-4,
            critic_lr: 1e-4,
            epochs: 10,
            minibatch: 128,
            entropy: 0.0,
            ratio: RatioOf::Policy,
            target_kl: None,
            anneal_lr: false,
        }
    }
}

/// One transition of a rollout.
#[derive(Clone, Debug)]
pub struct Sample {
    /// The input sequence, `n_stack × features`, oldest first.
    pub stack: Vec<f32>,
    /// The action taken.
    pub action: usize,
    /// Log-probability of that action under the policy the ratio compares ([`RatioOf`]).
    pub log_prob: f32,
    /// The ε of the ε-uniform mixture the action was drawn from, for [`RatioOf::Behaviour`]
    /// (0 otherwise).
    pub mix: f32,
    /// The critic's value of the state.
    pub value: f32,
    /// The step's reward.
    pub reward: f32,
}

/// A whole episode's transitions and how it ended.
#[derive(Clone, Debug)]
pub struct EpisodeSamples {
    /// Its transitions.
    pub samples: Vec<Sample>,
    /// Value of the state after the last step when the episode was cut by the step limit
    /// (bootstrapped), `None` when it ended at the goal (terminal).
    pub bootstrap: Option<f32>,
}

/// GAE advantages and returns of one episode.
pub fn gae(ep: &EpisodeSamples, gamma: f64, lambda: f64) -> (Vec<f64>, Vec<f64>) {
    let n = ep.samples.len();
    let (mut adv, mut ret) = (vec![0.0; n], vec![0.0; n]);
    let mut next_value = f64::from(ep.bootstrap.unwrap_or(0.0));
    let mut next_adv = 0.0;
    for t in (0..n).rev() {
        let s = &ep.samples[t];
        let delta = f64::from(s.reward) + gamma * next_value - f64::from(s.value);
        next_adv = delta + gamma * lambda * next_adv;
        adv[t] = next_adv;
        ret[t] = next_adv + f64::from(s.value);
        next_value = f64::from(s.value);
    }
    (adv, ret)
}

/// Adam (TensorFlow's defaults β = 0.9, 0.999, ε = 1e-7) over one tower's flat parameters,
/// with its moments kept so that a checkpoint holds the whole optimiser state and a resumed
/// run continues exactly. Each step does, element by element in f32, what the candle
/// expressions `m·β1 + g·(1 − β1)`, `v·β2 + g²·(1 − β2)`, `(m / c1) / (sqrt(v / c2) + ε)` and
/// `p − step·lr` did (candle's scalar operations are `x·mul + add` with the scalars rounded
/// to f32, a division by c its multiplication by 1/c).
pub struct Adam {
    /// The parameters' names and dimensions, in the order of the flat vector.
    params: Vec<(String, Vec<usize>)>,
    m: Vec<f32>,
    v: Vec<f32>,
    /// Steps taken.
    pub t: u64,
    lr: f64,
}

impl Adam {
    /// Adam over parameters of these names and dimensions (in their flat order) with
    /// learning rate `lr`.
    pub fn new(params: Vec<(String, Vec<usize>)>, lr: f64) -> Self {
        let n = params.iter().map(|(_, d)| d.iter().product::<usize>()).sum();
        Adam { params, m: vec![0.0; n], v: vec![0.0; n], t: 0, lr }
    }

    /// Sets the learning rate of the steps to come.
    pub fn set_lr(&mut self, lr: f64) {
        self.lr = lr;
    }

    /// One step of `params` down the gradient `grad` (both flat, in the same order).
    pub fn step(&mut self, params: &mut [f32], grad: &[f32]) -> Result<(), TrainError> {
        if params.len() != self.m.len() || grad.len() != self.m.len() {
            return Err(TrainError::Config(format!(
                "Adam over {} parameters given {} parameters and {} gradients",
                self.m.len(),
                params.len(),
                grad.len()
            )));
        }
        self.t += 1;
        let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-7f64);
        let (c1, c2) = (1.0 - b1.powi(self.t as i32), 1.0 - b2.powi(self.t as i32));
        let f = |x: f64| x as f32;
        let k = AdamScalars {
            b1: f(b1),
            b2: f(b2),
            g1: f(1.0 - b1),
            g2: f(1.0 - b2),
            inv_c1: f(1.0 / c1),
            inv_c2: f(1.0 / c2),
            eps: f(eps),
            lr: f(self.lr),
        };
        adam_step(params, grad, &mut self.m, &mut self.v, &k);
        Ok(())
    }

    /// The moments, named `PREFIX.m.K` and `PREFIX.v.K` by parameter index.
    pub fn state(&self, prefix: &str) -> Result<Vec<(String, Tensor)>, TrainError> {
        let mut out = Vec::new();
        let mut offset = 0;
        for (i, (_, dims)) in self.params.iter().enumerate() {
            let n = dims.iter().product::<usize>();
            for (name, values) in [("m", &self.m), ("v", &self.v)] {
                let t = Tensor::from_slice(&values[offset..][..n], dims.as_slice(), &Device::Cpu)?;
                out.push((format!("{prefix}.{name}.{i:03}"), t));
            }
            offset += n;
        }
        Ok(out)
    }

    /// Restores the moments saved by [`Adam::state`] and the step count.
    pub fn restore(
        &mut self,
        prefix: &str,
        tensors: &std::collections::BTreeMap<String, Tensor>,
        t: u64,
    ) -> Result<(), TrainError> {
        let mut offset = 0;
        for (i, (param, dims)) in self.params.iter().enumerate() {
            let n = dims.iter().product::<usize>();
            for (name, slot) in [("m", &mut self.m), ("v", &mut self.v)] {
                let key = format!("{prefix}.{name}.{i:03}");
                let saved = tensors.get(&key).ok_or_else(|| TrainError::Config(format!("checkpoint lacks '{key}'")))?;
                if saved.dims() != dims.as_slice() {
                    return Err(TrainError::Config(format!(
                        "checkpoint's '{key}' has shape {:?}, the moments of '{param}' need {dims:?}",
                        saved.dims()
                    )));
                }
                let values = saved.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
                slot[offset..][..n].copy_from_slice(&values);
            }
            offset += n;
        }
        self.t = t;
        Ok(())
    }
}

/// One Adam step's scalars, rounded to f32.
struct AdamScalars {
    b1: f32,
    b2: f32,
    g1: f32,
    g2: f32,
    inv_c1: f32,
    inv_c2: f32,
    eps: f32,
    lr: f32,
}

/// Adam's element-wise update (every element on its own, so any split gives the same bits).
fn adam_step(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], k: &AdamScalars) {
    // `+ 0.0` where candle's affine map adds its 0: it only turns −0 into +0, kept for the bits.
    for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
        *m = (*m * k.b1 + 0.0) + (g * k.g1 + 0.0);
        *v = (*v * k.b2 + 0.0) + ((g * g) * k.g2 + 0.0);
        let step = (*m * k.inv_c1 + 0.0) / ((*v * k.inv_c2 + 0.0).sqrt() * 1.0 + k.eps);
        *p -= step * k.lr + 0.0;
    }
}

/// What one update measured.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UpdateStats {
    /// Mean actor loss over the minibatches.
    pub actor_loss: f64,
    /// Mean critic loss.
    pub critic_loss: f64,
    /// Mean entropy of the policy.
    pub entropy: f64,
    /// Approximate KL divergence from the behaviour policy (mean of log π_old − log π_new).
    pub approx_kl: f64,
    /// Share of samples whose ratio was clipped.
    pub clip_fraction: f64,
    /// Explained variance of the returns by the values before the update.
    pub explained_variance: f64,
}

/// One PPO update of `net` (its parameters updated in place) on `episodes`; minibatch order
/// from `seeds`.
pub fn update(
    net: &ActorCritic,
    opt: (&mut Adam, &mut Adam),
    episodes: &[EpisodeSamples],
    config: &PpoConfig,
    seeds: &SeedTree,
) -> Result<UpdateStats, TrainError> {
    let samples: Vec<&Sample> = episodes.iter().flat_map(|e| &e.samples).collect();
    let (mut adv, mut ret) = (Vec::with_capacity(samples.len()), Vec::with_capacity(samples.len()));
    for ep in episodes {
        let (a, r) = gae(ep, config.gamma, config.lambda);
        adv.extend(a);
        ret.extend(r);
    }
    let n = samples.len();
    if n == 0 {
        return Err(TrainError::Config("an update without samples".to_string()));
    }
    let shape = net.shape();
    let (width, actions) = (shape.n_stack * shape.input, shape.actions);
    if let Some(s) = samples.iter().find(|s| s.stack.len() != width || s.action >= actions) {
        return Err(TrainError::Config(format!(
            "a sample of {} input floats and action {} for a network of {width} and {actions} actions",
            s.stack.len(),
            s.action
        )));
    }
    let mean = adv.iter().sum::<f64>() / n as f64;
    let std = (adv.iter().map(|a| (a - mean) * (a - mean)).sum::<f64>() / n as f64).sqrt();
    let adv: Vec<f32> = adv.iter().map(|a| ((a - mean) / (std + 1e-8)) as f32).collect();
    let values: Vec<f64> = samples.iter().map(|s| f64::from(s.value)).collect();
    let mut stats = UpdateStats { explained_variance: explained_variance(&values, &ret), ..Default::default() };
    let ret: Vec<f32> = ret.iter().map(|&r| r as f32).collect();
    let (actor_opt, critic_opt) = opt;
    // Every epoch's minibatches, in order; the actor and the critic share no parameters, so
    // each tower walks through them on its own, the two at once.
    let orders: Vec<Vec<usize>> =
        (0..config.epochs).map(|e| permutation(n, &mut seeds.child("shuffle").index(e as u64).stream())).collect();
    let chunks: Vec<&[usize]> = orders.iter().flat_map(|o| o.chunks(config.minibatch)).collect();
    let rows = |chunk| Minibatch { chunk, samples: &samples, adv: &adv, ret: &ret };
    let stop_above = config.target_kl.map_or(f64::INFINITY, |t| 1.5 * t);
    let (actor, critic) = rayon::join(
        || -> Result<([f64; 4], usize), TrainError> {
            let (mut grad, mut sums) = (vec![0.0f32; net.param_len(true)], [0.0; 4]);
            for (k, &chunk) in chunks.iter().enumerate() {
                let s = actor_gradient(net, &rows(chunk), config, &mut grad)?;
                let b = chunk.len() as f64;
                sums[0] += -(s.surrogate / b) - config.entropy * (s.entropy / b);
                sums[1] += s.entropy / b;
                sums[2] += s.kl / b;
                sums[3] += s.clipped as f64 / b;
                if s.kl / b > stop_above {
                    return Ok((sums, k + 1));
                }
                net.update_params(true, |p| actor_opt.step(p, &grad))?;
            }
            Ok((sums, chunks.len()))
        },
        || -> Result<f64, TrainError> {
            let (mut grad, mut sum) = (vec![0.0f32; net.param_len(false)], 0.0);
            for &chunk in &chunks {
                sum += critic_gradient(net, &rows(chunk), &mut grad)? / chunk.len() as f64;
                net.update_params(false, |p| critic_opt.step(p, &grad))?;
            }
            Ok(sum)
        },
    );
    let (([actor_loss, entropy, approx_kl, clip_fraction], measured), critic_loss) = (actor?, critic?);
    // The actor's figures are means over the minibatches it measured (all, unless target_kl
    // stopped it), the critic's over all.
    let measured = measured as f64;
    stats.actor_loss = actor_loss / measured;
    stats.critic_loss = critic_loss / chunks.len() as f64;
    stats.entropy = entropy / measured;
    stats.approx_kl = approx_kl / measured;
    stats.clip_fraction = clip_fraction / measured;
    Ok(stats)
}

/// A minibatch: its samples' indices, and every sample with its normalised advantage and its
/// return.
struct Minibatch<'a> {
    chunk: &'a [usize],
    samples: &'a [&'a Sample],
    adv: &'a [f32],
    ret: &'a [f32],
}

/// The gradient of the actor's loss over a minibatch into `grad`, and the actor's sums.
fn actor_gradient(
    net: &ActorCritic,
    rows: &Minibatch,
    config: &PpoConfig,
    grad: &mut [f32],
) -> Result<ActorSums, TrainError> {
    let Minibatch { chunk, samples, adv, .. } = *rows;
    let (b, actions) = (chunk.len(), net.shape().actions);
    let behaviour = config.ratio == RatioOf::Behaviour;
    let input = |k: usize| samples[chunk[k]].stack.as_slice();
    let loss = |first: usize, logits: &[f32], g: &mut [f32]| {
        let rows = chunk[first..].iter().take(logits.len() / actions);
        actor_block(rows.map(|&i| (samples[i], adv[i])), logits, actions, b, config, behaviour, g)
    };
    let mut sums = ActorSums::default();
    for f in net.gradient(true, b, &input, &loss, grad)? {
        sums = ActorSums {
            surrogate: sums.surrogate + f.surrogate,
            entropy: sums.entropy + f.entropy,
            kl: sums.kl + f.kl,
            clipped: sums.clipped + f.clipped,
        };
    }
    Ok(sums)
}

/// The gradient of the critic's loss mean((v − R)²) over a minibatch into `grad`, and the sum
/// of the squared errors.
fn critic_gradient(net: &ActorCritic, rows: &Minibatch, grad: &mut [f32]) -> Result<f64, TrainError> {
    let Minibatch { chunk, samples, ret, .. } = *rows;
    let b = chunk.len();
    let input = |k: usize| samples[chunk[k]].stack.as_slice();
    let loss = |first: usize, values: &[f32], g: &mut [f32]| {
        let mut sum = 0.0;
        for ((g, &v), &i) in g.iter_mut().zip(values).zip(&chunk[first..]) {
            let d = f64::from(v) - f64::from(ret[i]);
            *g = (2.0 * d / b as f64) as f32;
            sum += d * d;
        }
        sum
    };
    Ok(net.gradient(false, b, &input, &loss, grad)?.iter().sum())
}

/// The actor's figures over some rows of a minibatch, summed in row order.
#[derive(Clone, Copy, Debug, Default)]
struct ActorSums {
    /// Σ min(r·A, clip(r)·A).
    surrogate: f64,
    /// Σ H(π).
    entropy: f64,
    /// Σ (log π_old − log π_new).
    kl: f64,
    /// Rows whose ratio lies outside the clip range.
    clipped: usize,
}

/// The partial derivatives of min(a, b) (or max) with respect to a and b, given the result,
/// as candle's autograd took them: the operand equal to the result gets the gradient, shared
/// equally on a tie.
fn pick(result: f64, a: f64, b: f64) -> (f64, f64) {
    let (ea, eb) = (f64::from(u8::from(a == result)), f64::from(u8::from(b == result)));
    (ea / (1.0 + eb), eb / (1.0 + ea))
}

/// The actor's loss −mean(min(r·A, clip(r)·A)) − c·mean(H(π)) over a minibatch of `batch`
/// rows, for some of its rows (each sample with its normalised advantage; `logits`
/// `[rows, actions]`): writes the loss's gradient with respect to the logits into `g` and
/// returns the rows' sums. In f64: log-softmax, the ratio on π(a) or on the behaviour
/// mixture ε/n + (1 − ε)·π(a), and the clipped surrogate.
fn actor_block<'a>(
    rows: impl Iterator<Item = (&'a Sample, f32)>,
    logits: &[f32],
    actions: usize,
    batch: usize,
    config: &PpoConfig,
    behaviour: bool,
    g: &mut [f32],
) -> ActorSums {
    let mut sums = ActorSums::default();
    let (b, n) = (batch as f64, actions as f64);
    let (lo, hi) = (1.0 - config.clip, 1.0 + config.clip);
    let mut logp = vec![0.0f64; actions];
    for ((sample, adv), (z, g)) in rows.zip(logits.chunks_exact(actions).zip(g.chunks_exact_mut(actions))) {
        let max = z.iter().fold(f64::NEG_INFINITY, |m, &v| m.max(f64::from(v)));
        let lse = max + z.iter().map(|&v| (f64::from(v) - max).exp()).sum::<f64>().ln();
        for (l, &v) in logp.iter_mut().zip(z) {
            *l = f64::from(v) - lse;
        }
        let h = -logp.iter().map(|&l| l.exp() * l).sum::<f64>();
        let p_a = logp[sample.action].exp();
        // The log-probability the ratio compares, and its derivative by log π(a).
        let (new, dnew) = if behaviour {
            let m = f64::from(sample.mix);
            let q = p_a * (1.0 - m) + m / n;
            (q.ln(), p_a * (1.0 - m) / q)
        } else {
            (logp[sample.action], 1.0)
        };
        let ratio = (new - f64::from(sample.log_prob)).exp();
        let adv = f64::from(adv);
        let floor = ratio.max(lo);
        let clipped = floor.min(hi);
        let dclip = pick(floor, ratio, lo).0 * pick(clipped, floor, hi).0;
        let (plain, bounded) = (ratio * adv, clipped * adv);
        let surrogate = plain.min(bounded);
        let (wp, wb) = pick(surrogate, plain, bounded);
        let g_lp = -(adv * (wp + wb * dclip)) * ratio * dnew / b;
        for (j, (g, &l)) in g.iter_mut().zip(&logp).enumerate() {
            let p = l.exp();
            let hot = if j == sample.action { 1.0 } else { 0.0 };
            *g = (g_lp * (hot - p) + config.entropy / b * p * (l + h)) as f32;
        }
        sums.surrogate += surrogate;
        sums.entropy += h;
        sums.kl += f64::from(sample.log_prob) - new;
        sums.clipped += usize::from((ratio - 1.0).abs() > config.clip);
    }
    sums
}

/// 1 − Var(returns − values) / Var(returns) (NaN when the returns do not vary).
fn explained_variance(values: &[f64], returns: &[f64]) -> f64 {
    let var = |x: &[f64]| {
        let m = x.iter().sum::<f64>() / x.len() as f64;
        x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / x.len() as f64
    };
    let residual: Vec<f64> = returns.iter().zip(values).map(|(r, v)| r - v).collect();
    1.0 - var(&residual) / var(returns)
}

/// A uniformly random permutation of `0..n` (Fisher–Yates from the back).
fn permutation(n: usize, rng: &mut impl Draws) -> Vec<usize> {
    let mut order: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        order.swap(i, rng.randint(i as u32 + 1) as usize);
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::PolicyShape;
    use candle_core::{D, Var};
    use candle_nn::rnn::{LSTMConfig, RNN};
    use candle_nn::{Module, VarBuilder, VarMap};

    /// A network of `shape` with every parameter drawn uniformly (biases too, so that no
    /// gradient is trivially zero), from `seed`.
    fn random_net(shape: PolicyShape, seed: u64) -> ActorCritic {
        ActorCritic::perturbed(shape, seed, 0.15)
    }

    /// One tower as vsn computed it before its own kernels: candle_nn's LSTM and linear layers,
    /// here in f64, with the network's parameters.
    fn candle_tower(net: &ActorCritic, actor: bool) -> (VarMap, impl Fn(&Tensor) -> Tensor) {
        let (shape, map) = (net.shape(), VarMap::new());
        let vb = VarBuilder::from_varmap(&map, DType::F64, &Device::Cpu);
        let (h, outputs) = (shape.hidden, if actor { shape.actions } else { 1 });
        let lstm = candle_nn::rnn::lstm(shape.input, h, LSTMConfig::default(), vb.pp("lstm")).unwrap();
        let d1 = candle_nn::linear(h, h, vb.pp("d1")).unwrap();
        let d2 = candle_nn::linear(h, h, vb.pp("d2")).unwrap();
        let out = candle_nn::linear(h, outputs, vb.pp("out")).unwrap();
        let prefix = if actor { "actor." } else { "critic." };
        for (name, t) in net.tensors() {
            if let Some(local) = name.strip_prefix(prefix) {
                map.data().lock().unwrap()[local].set(&t.to_dtype(DType::F64).unwrap()).unwrap();
            }
        }
        let forward = move |x: &Tensor| {
            let states = lstm.seq(x).unwrap();
            let y = d1.forward(states.last().unwrap().h()).unwrap().tanh().unwrap();
            let y = d2.forward(&y).unwrap().tanh().unwrap();
            out.forward(&y).unwrap()
        };
        (map, forward)
    }

    /// The gradient of `loss` by every parameter of the tower in `map`, in `net`'s flat order.
    fn flat_gradient(net: &ActorCritic, actor: bool, map: &VarMap, loss: &Tensor) -> Vec<f64> {
        let grads = loss.backward().unwrap();
        let data = map.data().lock().unwrap();
        let mut flat = Vec::new();
        for (name, dims) in net.param_dims(actor) {
            match grads.get(&data[&name]) {
                Some(g) => flat.extend(g.flatten_all().unwrap().to_vec1::<f64>().unwrap()),
                None => flat.extend(std::iter::repeat_n(0.0, dims.iter().product())),
            }
        }
        flat
    }

    /// Checks every parameter's gradient against candle's in f64: the largest difference
    /// within 1e-5 of the largest reference value, per parameter. Returns the worst ratio.
    fn compare(net: &ActorCritic, actor: bool, mine: &[f32], reference: &[f64], what: &str) -> f64 {
        let (mut offset, mut worst) = (0, 0.0f64);
        for (name, dims) in net.param_dims(actor) {
            let n: usize = dims.iter().product();
            let (m, r) = (&mine[offset..][..n], &reference[offset..][..n]);
            offset += n;
            let scale = r.iter().fold(0.0f64, |a, &v| a.max(v.abs()));
            let err = m.iter().zip(r).fold(0.0f64, |a, (&x, &y)| a.max((f64::from(x) - y).abs()));
            let recurrent = name.contains("weight_hh") && net.shape().n_stack == 1;
            assert!(scale > 0.0 || recurrent, "{what} {name}: a zero gradient");
            let rel = if scale > 0.0 { err / scale } else { err };
            assert!(rel < 1e-5, "{what} {name}: relative error {rel:e} (largest {scale:e})");
            worst = worst.max(rel);
        }
        worst
    }

    /// The kernels' gradients of both losses over one minibatch against candle's autograd on
    /// candle's own LSTM, in f64, for a network of these dimensions with `goal` one-hot
    /// inputs after `features` frame features.
    fn check_gradients(
        n_stack: usize,
        hidden: usize,
        actions: usize,
        (features, goal): (usize, usize),
        batch: usize,
        ratio: RatioOf,
    ) {
        let shape = PolicyShape { input: features + goal, n_stack, hidden, actions };
        let seed = (n_stack * 1000 + hidden * 10 + actions) as u64;
        let net = random_net(shape, seed);
        let mut rng = SeedTree::new(seed).child("samples").stream();
        let samples: Vec<Sample> = (0..batch)
            .map(|_| {
                let hot = rng.randint(goal.max(1) as u32) as usize;
                let frame: Vec<f32> = (0..features).map(|_| rng.random_sample() as f32).collect();
                let stack = (0..n_stack)
                    .flat_map(|_| {
                        frame
                            .iter()
                            .map(|&v| (v + rng.uniform(-0.1, 0.1) as f32).clamp(0.0, 1.0))
                            .collect::<Vec<_>>()
                            .into_iter()
                            .chain((0..goal).map(move |j| if j == hot { 1.0 } else { 0.0 }))
                    })
                    .collect();
                let mix = if ratio == RatioOf::Behaviour { rng.uniform(0.05, 0.9) as f32 } else { 0.0 };
                let log_prob = ((1.0 / actions as f64).ln() + rng.uniform(-0.4, 0.4)) as f32;
                let action = rng.randint(actions as u32) as usize;
                Sample { stack, action, log_prob, mix, value: 0.0, reward: 0.0 }
            })
            .collect();
        let adv: Vec<f32> = (0..batch).map(|_| rng.uniform(-2.0, 2.0) as f32).collect();
        let ret: Vec<f32> = (0..batch).map(|_| rng.uniform(-3.0, 3.0) as f32).collect();
        let config = PpoConfig { entropy: 0.01, ratio, ..PpoConfig::default() };
        let refs: Vec<&Sample> = samples.iter().collect();
        let chunk: Vec<usize> = (0..batch).rev().collect();
        let mut grads = [vec![0.0; net.param_len(true)], vec![0.0; net.param_len(false)]];
        let rows = Minibatch { chunk: &chunk, samples: &refs, adv: &adv, ret: &ret };
        let sums = actor_gradient(&net, &rows, &config, &mut grads[0]).unwrap();
        let critic_sum = critic_gradient(&net, &rows, &mut grads[1]).unwrap();

        // candle, in f64, on the minibatch in the chunk's order.
        let dev = Device::Cpu;
        let x: Vec<f64> = chunk.iter().flat_map(|&i| samples[i].stack.iter().map(|&v| f64::from(v))).collect();
        let x = Tensor::from_vec(x, (batch, n_stack, shape.input), &dev).unwrap();
        let column = |f: &dyn Fn(usize) -> f64| {
            Tensor::from_vec(chunk.iter().map(|&i| f(i)).collect::<Vec<f64>>(), batch, &dev).unwrap()
        };
        let (actor_map, actor) = candle_tower(&net, true);
        let (critic_map, critic) = candle_tower(&net, false);
        let log_probs = candle_nn::ops::log_softmax(&actor(&x), D::Minus1).unwrap();
        let taken =
            Tensor::from_vec(chunk.iter().map(|&i| samples[i].action as u32).collect::<Vec<_>>(), (batch, 1), &dev)
                .unwrap();
        let mut new = log_probs.gather(&taken, 1).unwrap().squeeze(1).unwrap();
        if ratio == RatioOf::Behaviour {
            let m = column(&|i| f64::from(samples[i].mix));
            new = ((new.exp().unwrap() * (1.0 - &m).unwrap()).unwrap() + (&m / actions as f64).unwrap())
                .unwrap()
                .log()
                .unwrap();
        }
        let old = column(&|i| f64::from(samples[i].log_prob));
        let a = column(&|i| f64::from(adv[i]));
        let r = (&new - &old).unwrap().exp().unwrap();
        let clipped = r.clamp(1.0 - config.clip, 1.0 + config.clip).unwrap();
        let surrogate = (&r * &a).unwrap().minimum(&(&clipped * &a).unwrap()).unwrap();
        let entropy =
            (log_probs.exp().unwrap() * &log_probs).unwrap().sum(D::Minus1).unwrap().neg().unwrap().mean_all().unwrap();
        let actor_loss = (surrogate.mean_all().unwrap().neg().unwrap() - (&entropy * config.entropy).unwrap()).unwrap();
        let values = critic(&x).squeeze(1).unwrap();
        let critic_loss = (&values - &column(&|i| f64::from(ret[i]))).unwrap().sqr().unwrap().mean_all().unwrap();

        let b = batch as f64;
        let loss = -(sums.surrogate / b) - config.entropy * (sums.entropy / b);
        assert!((loss - actor_loss.to_scalar::<f64>().unwrap()).abs() < 1e-5, "actor loss {loss}");
        assert!((critic_sum / b - critic_loss.to_scalar::<f64>().unwrap()).abs() < 1e-5, "critic loss");
        let what =
            format!("n_stack {n_stack}, hidden {hidden}, {actions} actions, input {features}+{goal}, batch {batch}");
        let ea = compare(
            &net,
            true,
            &grads[0],
            &flat_gradient(&net, true, &actor_map, &actor_loss),
            &format!("{what}: actor"),
        );
        let ec = compare(
            &net,
            false,
            &grads[1],
            &flat_gradient(&net, false, &critic_map, &critic_loss),
            &format!("{what}: critic"),
        );
        eprintln!("{what}: worst relative error actor {ea:.1e}, critic {ec:.1e}");
    }

    /// `target_kl` stops the actor, never the critic: a huge target changes nothing, and one
    /// below the first minibatch's KL (old log-probabilities 0.4 above a near-uniform policy's)
    /// leaves the actor as it was while the critic trains as without it.
    #[test]
    fn target_kl_stops_only_the_actors_steps() {
        let shape = PolicyShape { input: 6, n_stack: 2, hidden: 8, actions: 3 };
        let mut rng = SeedTree::new(4).child("samples").stream();
        let samples: Vec<Sample> = (0..40)
            .map(|k| Sample {
                stack: (0..12).map(|_| rng.random_sample() as f32).collect(),
                action: k % 3,
                log_prob: ((1.0f64 / 3.0).ln() + 0.4) as f32,
                mix: 0.0,
                value: rng.uniform(-1.0, 1.0) as f32,
                reward: rng.uniform(-1.0, 1.0) as f32,
            })
            .collect();
        let episodes = [EpisodeSamples { samples, bootstrap: None }];
        let run = |target_kl: Option<f64>| {
            let net = random_net(shape, 8);
            let before = net.tensors();
            let mut opt = (Adam::new(net.param_dims(true), 1e-3), Adam::new(net.param_dims(false), 1e-3));
            let config = PpoConfig { epochs: 3, minibatch: 16, target_kl, ..PpoConfig::default() };
            let stats = update(&net, (&mut opt.0, &mut opt.1), &episodes, &config, &SeedTree::new(2)).unwrap();
            let bits = |m: &std::collections::BTreeMap<String, Tensor>, tower: &str| -> Vec<u32> {
                m.iter()
                    .filter(|(k, _)| k.starts_with(tower))
                    .flat_map(|(_, t)| t.flatten_all().unwrap().to_vec1::<f32>().unwrap())
                    .map(f32::to_bits)
                    .collect()
            };
            let after = net.tensors();
            (bits(&before, "actor"), bits(&after, "actor"), bits(&after, "critic"), stats)
        };
        let (start, free, free_critic, free_stats) = run(None);
        let (_, loose, loose_critic, loose_stats) = run(Some(10.0));
        assert_eq!((&free, &free_critic, &free_stats), (&loose, &loose_critic, &loose_stats));
        assert_ne!(free, start, "without a target the actor steps");
        let (_, stopped, stopped_critic, stats) = run(Some(1e-6));
        assert_eq!(stopped, start, "the first minibatch's KL is above 1.5e-6: no actor step");
        assert_eq!(stopped_critic, free_critic);
        assert!(stats.approx_kl > 1.5e-6 && stats.critic_loss == free_stats.critic_loss, "{stats:?}");
    }

    #[test]
    fn the_kernels_gradients_are_candle_autograds() {
        check_gradients(1, 32, 3, (144, 0), 100, RatioOf::Policy);
        check_gradients(4, 64, 3, (144, 0), 256, RatioOf::Behaviour);
        check_gradients(4, 64, 5, (64, 6), 130, RatioOf::Behaviour);
        check_gradients(10, 128, 6, (144, 6), 128, RatioOf::Policy);
        check_gradients(10, 32, 3, (144, 0), 77, RatioOf::Behaviour);
        check_gradients(4, 128, 5, (100, 6), 64, RatioOf::Policy);
    }

    #[test]
    fn adam_takes_the_steps_candles_expressions_took_bit_for_bit() {
        let dims = vec![("w".to_string(), vec![7, 5]), ("b".to_string(), vec![7])];
        let mut rng = SeedTree::new(9).stream();
        let mut draw = |n: usize, s: f64| (0..n).map(|_| rng.uniform(-s, s) as f32).collect::<Vec<f32>>();
        let lr = 3e-4;
        let mut params = draw(42, 1.0);
        let vars: Vec<Var> = [(0, vec![7, 5]), (35, vec![7])]
            .iter()
            .map(|(o, d)| {
                Var::from_tensor(
                    &Tensor::from_slice(&params[*o..][..d.iter().product::<usize>()], d.as_slice(), &Device::Cpu)
                        .unwrap(),
                )
                .unwrap()
            })
            .collect();
        let mut mine = Adam::new(dims, lr);
        let (mut m, mut v): (Vec<Tensor>, Vec<Tensor>) = (
            vars.iter().map(|x| x.zeros_like().unwrap()).collect(),
            vars.iter().map(|x| x.zeros_like().unwrap()).collect(),
        );
        for t in 1..=6 {
            let grad = draw(42, 10f64.powi(t - 4));
            mine.step(&mut params, &grad).unwrap();
            // vsn's Adam before its kernels, verbatim.
            let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-7f64);
            let (c1, c2) = (1.0 - b1.powi(t), 1.0 - b2.powi(t));
            for (i, (var, (o, d))) in vars.iter().zip([(0usize, vec![7usize, 5]), (35, vec![7])]).enumerate() {
                let g =
                    Tensor::from_slice(&grad[o..][..d.iter().product::<usize>()], d.as_slice(), &Device::Cpu).unwrap();
                m[i] = ((&m[i] * b1).unwrap() + (&g * (1.0 - b1)).unwrap()).unwrap();
                v[i] = ((&v[i] * b2).unwrap() + (g.sqr().unwrap() * (1.0 - b2)).unwrap()).unwrap();
                let step = ((&m[i] / c1).unwrap() / ((&v[i] / c2).unwrap().sqrt().unwrap() + eps).unwrap()).unwrap();
                var.set(&(var.as_tensor() - (step * lr).unwrap()).unwrap()).unwrap();
            }
        }
        let theirs: Vec<f32> =
            vars.iter().flat_map(|v| v.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap()).collect();
        assert_eq!(
            params.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            theirs.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        let state: Vec<f32> = mine
            .state("a")
            .unwrap()
            .iter()
            .flat_map(|(_, t)| t.flatten_all().unwrap().to_vec1::<f32>().unwrap())
            .collect();
        let candle_state: Vec<f32> = (0..2)
            .flat_map(|i| [&m[i], &v[i]])
            .flat_map(|t| t.flatten_all().unwrap().to_vec1::<f32>().unwrap())
            .collect();
        assert_eq!(state, candle_state, "moments");
    }

    #[test]
    fn gae_handles_terminal_and_bootstrapped_ends() {
        let s = |reward: f32, value: f32| Sample { stack: vec![], action: 0, log_prob: 0.0, mix: 0.0, value, reward };
        let ep = EpisodeSamples { samples: vec![s(0.0, 0.5), s(1.0, 0.8)], bootstrap: None };
        let (adv, ret) = gae(&ep, 0.9, 0.5);
        // t=1: δ = 1 − 0.8 = 0.2; t=0: δ = 0 + 0.9·0.8 − 0.5 = 0.22, A = 0.22 + 0.45·0.2.
        assert!((adv[1] - 0.2).abs() < 1e-6 && (adv[0] - (0.22 + 0.45 * 0.2)).abs() < 1e-6);
        assert!((ret[1] - 1.0).abs() < 1e-6);
        let cut = EpisodeSamples { bootstrap: Some(2.0), ..ep };
        let (adv, _) = gae(&cut, 0.9, 0.5);
        assert!((adv[1] - (1.0 + 0.9 * 2.0 - 0.8)).abs() < 1e-6, "a time-out bootstraps");
    }
}
