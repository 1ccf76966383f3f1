//! Textbook per-sample PPO over a batch of whole episodes: GAE(γ, λ) per episode with its own
//! boundary (a success ends it with value 0, a time-out bootstraps from the value of the state
//! it stopped in), advantages normalised over the batch, the clipped surrogate against the
//! behaviour policy's probability of the action taken, an optional entropy bonus, the
//! critic's squared error, and one Adam step each for the actor and the critic per minibatch.
//! Minibatches are a permutation drawn from the update's `SeedTree` node, so the update does
//! not depend on the thread count. (The reference's quirks are in `docs/training.md`.)

use candle_core::{D, Device, Tensor, Var};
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
}

/// What PPO's probability ratio compares.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RatioOf {
    /// The network's π(a) (textbook PPO; an ε-uniform action's π(a) can be tiny, so its ratio
    /// is unbounded).
    #[default]
    Policy,
    /// The policy that acted: with `egreedy-sample:ε`, ε/3 + (1 − ε)·π(a), so every ratio is
    /// bounded by 3/ε.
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

/// Adam (TensorFlow's defaults β = 0.9, 0.999, ε = 1e-7), with its moments kept so that a
/// checkpoint holds the whole optimiser state and a resumed run continues exactly.
pub struct Adam {
    vars: Vec<Var>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    /// Steps taken.
    pub t: u64,
    lr: f64,
}

impl Adam {
    /// Adam over `vars` (in a fixed order) with learning rate `lr`.
    pub fn new(vars: Vec<Var>, lr: f64) -> Result<Self, TrainError> {
        let zeros = |v: &Var| v.as_tensor().zeros_like();
        let m = vars.iter().map(zeros).collect::<Result<Vec<_>, _>>()?;
        let v = vars.iter().map(zeros).collect::<Result<Vec<_>, _>>()?;
        Ok(Adam { vars, m, v, t: 0, lr })
    }

    /// One step from the gradients of `loss`.
    pub fn step(&mut self, loss: &Tensor) -> Result<(), TrainError> {
        let grads = loss.backward()?;
        self.t += 1;
        let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-7f64);
        let (c1, c2) = (1.0 - b1.powi(self.t as i32), 1.0 - b2.powi(self.t as i32));
        for (i, var) in self.vars.iter().enumerate() {
            let Some(g) = grads.get(var) else { continue };
            self.m[i] = ((&self.m[i] * b1)? + (g * (1.0 - b1))?)?;
            self.v[i] = ((&self.v[i] * b2)? + (g.sqr()? * (1.0 - b2))?)?;
            let step = ((&self.m[i] / c1)? / ((&self.v[i] / c2)?.sqrt()? + eps)?)?;
            var.set(&(var.as_tensor() - (step * self.lr)?)?)?;
        }
        Ok(())
    }

    /// The moments, named `PREFIX.m.K` and `PREFIX.v.K` by parameter index.
    pub fn state(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let mut out = Vec::new();
        for (i, (m, v)) in self.m.iter().zip(&self.v).enumerate() {
            out.push((format!("{prefix}.m.{i:03}"), m.clone()));
            out.push((format!("{prefix}.v.{i:03}"), v.clone()));
        }
        out
    }

    /// Restores the moments saved by [`Adam::state`] and the step count.
    pub fn restore(
        &mut self,
        prefix: &str,
        tensors: &std::collections::BTreeMap<String, Tensor>,
        t: u64,
    ) -> Result<(), TrainError> {
        for i in 0..self.vars.len() {
            for (name, slot) in [("m", &mut self.m[i]), ("v", &mut self.v[i])] {
                let key = format!("{prefix}.{name}.{i:03}");
                let saved = tensors.get(&key).ok_or_else(|| TrainError::Config(format!("checkpoint lacks '{key}'")))?;
                *slot = saved.clone();
            }
        }
        self.t = t;
        Ok(())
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

/// One PPO update of `net` on `episodes`; minibatch order from `seeds`.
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
    let mean = adv.iter().sum::<f64>() / n as f64;
    let std = (adv.iter().map(|a| (a - mean) * (a - mean)).sum::<f64>() / n as f64).sqrt();
    let adv: Vec<f32> = adv.iter().map(|a| ((a - mean) / (std + 1e-8)) as f32).collect();
    let values: Vec<f64> = samples.iter().map(|s| f64::from(s.value)).collect();
    let shape = net.shape();
    let (mut stats, mut batches) =
        (UpdateStats { explained_variance: explained_variance(&values, &ret), ..Default::default() }, 0.0);
    let (actor_opt, critic_opt) = opt;
    for epoch in 0..config.epochs {
        let order = permutation(n, &mut seeds.child("shuffle").index(epoch as u64).stream());
        for chunk in order.chunks(config.minibatch) {
            let b = chunk.len();
            let mut x = Vec::with_capacity(b * shape.n_stack * shape.input);
            for &i in chunk {
                x.extend_from_slice(&samples[i].stack);
            }
            let dev = Device::Cpu;
            let x = Tensor::from_vec(x, (b, shape.n_stack, shape.input), &dev)?;
            let actions = Tensor::from_vec(chunk.iter().map(|&i| samples[i].action as u32).collect(), (b, 1), &dev)?;
            let old = Tensor::from_vec(chunk.iter().map(|&i| samples[i].log_prob).collect(), b, &dev)?;
            let a = Tensor::from_vec(chunk.iter().map(|&i| adv[i]).collect(), b, &dev)?;
            let r = Tensor::from_vec(chunk.iter().map(|&i| ret[i] as f32).collect(), b, &dev)?;

            let out = net.forward(&x)?;
            let mut new = out.log_probs.gather(&actions, 1)?.squeeze(1)?;
            if config.ratio == RatioOf::Behaviour {
                // log(ε/n + (1 − ε)·π(a)) over n actions, the log-probability of the policy that acted.
                let m = Tensor::from_vec(chunk.iter().map(|&i| samples[i].mix).collect(), b, &dev)?;
                new = ((new.exp()? * (1.0 - &m)?)? + (&m / shape.actions as f64)?)?.log()?;
            }
            let ratio = (&new - &old)?.exp()?;
            let clipped = ratio.clamp(1.0 - config.clip, 1.0 + config.clip)?;
            let surrogate = (&ratio * &a)?.minimum(&(&clipped * &a)?)?;
            let entropy = (out.log_probs.exp()? * &out.log_probs)?.sum(D::Minus1)?.neg()?.mean_all()?;
            let actor_loss = (surrogate.mean_all()?.neg()? - (&entropy * config.entropy)?)?;
            let critic_loss = (&out.values - &r)?.sqr()?.mean_all()?;

            let ratios = ratio.to_vec1::<f32>()?;
            stats.clip_fraction +=
                ratios.iter().filter(|&&q| (f64::from(q) - 1.0).abs() > config.clip).count() as f64 / b as f64;
            stats.approx_kl += (&old - &new)?.mean_all()?.to_scalar::<f32>()? as f64;
            stats.entropy += entropy.to_scalar::<f32>()? as f64;
            stats.actor_loss += actor_loss.to_scalar::<f32>()? as f64;
            stats.critic_loss += critic_loss.to_scalar::<f32>()? as f64;
            batches += 1.0;
            actor_opt.step(&actor_loss)?;
            critic_opt.step(&critic_loss)?;
        }
    }
    for v in [
        &mut stats.actor_loss,
        &mut stats.critic_loss,
        &mut stats.entropy,
        &mut stats.approx_kl,
        &mut stats.clip_fraction,
    ] {
        *v /= batches;
    }
    Ok(stats)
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
