//! Rollouts: several environments step in lockstep, one batched policy pass per step over the
//! envs still running, until at least the update's step target is collected in whole episodes
//! (an env starts another episode only while the target is not reached). Each env has its own
//! maze stream and, per update, its own exploration stream; envs are visited in index order, so
//! the batch does not depend on the thread count.

use std::collections::VecDeque;

use rayon::prelude::*;

use super::TrainError;
use super::journal::{TrainEpisode, TrainStep};
use super::ppo::{EpisodeSamples, RatioOf, Sample};
use crate::agent::{ActorCritic, Features, Selection};
use crate::env::{Action, EpisodeResult, MazeConfig, MazeEnv, StepOutcome};
use crate::eval::StepChain;
use crate::render::Image;
use crate::seed::{ChaChaStream, SeedTree};
use crate::world::MazeStream;

/// One training environment and how many episodes it has started.
pub struct TrainEnv {
    env: MazeEnv,
    /// Episodes started so far (its maze stream's position).
    pub episodes: u64,
}

impl TrainEnv {
    /// Env `index` of a run: maze stream `SeedTree(root)/train/mazes/index`, advanced past
    /// `episodes` mazes already used.
    pub fn new(config: &MazeConfig, root: u64, index: usize, episodes: u64) -> Result<Self, TrainError> {
        let tree = SeedTree::new(root).child("train").child("mazes").index(index as u64);
        let mut stream = MazeStream::vsn(config.size, config.size, tree);
        for _ in 0..episodes {
            stream.next_maze();
        }
        Ok(TrainEnv { env: MazeEnv::new(config.clone(), stream)?, episodes })
    }
}

/// What one rollout collected.
pub struct Rollout {
    /// Whole episodes, in the order they finished (env order within a step).
    pub episodes: Vec<EpisodeSamples>,
    /// Their results.
    pub results: Vec<EpisodeResult>,
    /// Their steps as the run records them (`update` left 0 for the trainer to set).
    pub records: Vec<Vec<TrainStep>>,
    /// Their rows of the episodes table (`update` left 0 likewise).
    pub episode_rows: Vec<TrainEpisode>,
    /// Steps taken.
    pub steps: usize,
    /// Steps whose action was exploratory (uniform).
    pub exploratory: usize,
}

/// An env's episode in progress.
struct Running {
    stack: VecDeque<Vec<f32>>,
    samples: Vec<Sample>,
    rng: ChaChaStream,
    chain: StepChain,
    records: Vec<TrainStep>,
    layout_hash: String,
}

/// What the policy did at a step: probabilities, value, ε, whether it explored.
type Decision<'a> = (&'a [f32], f32, Option<f64>, bool);

impl Running {
    /// Chains `outcome` and records it as the env's next step.
    fn record(&mut self, env: usize, episode: u64, outcome: &StepOutcome, decision: Option<Decision>) {
        self.chain.push(outcome);
        let policy = decision.map(|(p, value, epsilon, exploratory)| crate::record::PolicyStep {
            probs: [p[0], p[1], p[2]],
            value,
            epsilon,
            exploratory,
        });
        self.records.push(TrainStep {
            update: 0,
            env: env as i64,
            episode: episode as i64,
            frame_index: outcome.step as i64,
            action: outcome.action.map(|a| i64::from(a.id())),
            policy,
            reward: outcome.reward,
            done: outcome.done,
            success: outcome.success,
            reached: outcome.reached,
            pose: [outcome.pose.x, outcome.pose.z, outcome.pose.dir],
            state_hash: self.chain.digest(),
            observation_hash: outcome.observation_hash,
        });
    }
}

/// Flattens a frame stack, oldest first.
fn flat(stack: &VecDeque<Vec<f32>>) -> Vec<f32> {
    stack.iter().flatten().copied().collect()
}

/// An env's observation.
fn frame(env: &MazeEnv) -> Result<&Image, TrainError> {
    env.observation().ok_or_else(|| TrainError::Config("training needs observations".into()))
}

/// Collects at least `target` steps in whole episodes from `envs`; each sample's log-probability
/// is that of the policy `ratio` names.
pub fn collect(
    net: &ActorCritic,
    envs: &mut [TrainEnv],
    features: &Features,
    (selection, ratio): (Selection, RatioOf),
    target: usize,
    seeds: &SeedTree,
) -> Result<Rollout, TrainError> {
    let mix = match ratio {
        RatioOf::Behaviour => selection.epsilon().unwrap_or(0.0) as f32,
        RatioOf::Policy => 0.0,
    };
    let n_stack = net.shape().n_stack;
    let encode = |frames: &[&Image]| features.encode_all(frames).map_err(|e| TrainError::Config(e.to_string()));
    let start = |te: &mut TrainEnv, e: usize| -> Result<Running, TrainError> {
        let reset = te.env.reset();
        te.episodes += 1;
        let first = encode(&[frame(&te.env)?])?.pop().unwrap_or_default();
        let rng = seeds.child("explore").index(e as u64).child("episode").index(te.episodes).stream();
        let stack = std::iter::repeat_n(first, n_stack).collect();
        let layout_hash = te.env.maze().map(crate::world::TestSet::maze_hash).unwrap_or_default();
        let mut run =
            Running { stack, samples: Vec::new(), rng, chain: StepChain::default(), records: Vec::new(), layout_hash };
        run.record(e, te.episodes - 1, &reset, None);
        Ok(run)
    };
    let mut running: Vec<Option<Running>> = Vec::with_capacity(envs.len());
    for (e, te) in envs.iter_mut().enumerate() {
        running.push(Some(start(te, e)?));
    }
    let mut out = Rollout {
        episodes: Vec::new(),
        results: Vec::new(),
        records: Vec::new(),
        episode_rows: Vec::new(),
        steps: 0,
        exploratory: 0,
    };
    let epsilon = selection.epsilon();
    // Time-outs whose bootstrap value is computed at the end: (episode slot, final stack).
    let mut pending_bootstrap: Vec<(usize, Vec<f32>)> = Vec::new();
    while running.iter().any(Option::is_some) {
        // The running envs, in index order, each with its episode taken out for this step.
        let work: Vec<(usize, &mut TrainEnv, Running)> = envs
            .iter_mut()
            .zip(running.iter_mut())
            .enumerate()
            .filter_map(|(e, (te, slot))| slot.take().map(|run| (e, te, run)))
            .collect();
        let input: Vec<f32> = work.iter().flat_map(|(_, _, run)| flat(&run.stack)).collect();
        let (probs, values) = net.act(&input, work.len())?;
        // Each running env picks and takes its action, in parallel; results in env order.
        let stepped: Vec<(usize, Running, bool, bool)> = work
            .into_par_iter()
            .enumerate()
            .map(|(slot, (e, te, mut run))| {
                let (action, explored) = selection.pick(&probs[slot], &mut run.rng);
                let outcome = te
                    .env
                    .step(Action::ALL[action])
                    .ok_or_else(|| TrainError::Config("a finished env stepped".into()))?;
                let stack = flat(&run.stack);
                run.samples.push(Sample {
                    stack,
                    action,
                    log_prob: match ratio {
                        RatioOf::Policy => probs[slot][action].max(1e-30).ln(),
                        RatioOf::Behaviour => (mix / 3.0 + (1.0 - mix) * probs[slot][action]).max(1e-30).ln(),
                    },
                    mix,
                    value: values[slot],
                    reward: outcome.reward as f32,
                });
                run.record(e, te.episodes - 1, &outcome, Some((&probs[slot], values[slot], epsilon, explored)));
                Ok((e, run, outcome.done, explored))
            })
            .collect::<Result<_, TrainError>>()?;
        // The new observations' features, in one batch.
        let frames = stepped.iter().map(|(e, ..)| frame(&envs[*e].env)).collect::<Result<Vec<_>, _>>()?;
        let observed = encode(&frames)?;
        for ((e, mut run, done, explored), next) in stepped.into_iter().zip(observed) {
            run.stack.pop_front();
            run.stack.push_back(next);
            out.steps += 1;
            out.exploratory += usize::from(explored);
            if !done {
                running[e] = Some(run);
                continue;
            }
            let te = &mut envs[e];
            let result = te.env.episode_result().ok_or_else(|| TrainError::Config("no episode result".into()))?;
            // Cut by the step limit away from the goal: bootstrapped, not terminal.
            let timed_out = !result.reached;
            if timed_out {
                pending_bootstrap.push((out.episodes.len(), flat(&run.stack)));
            }
            out.episodes.push(EpisodeSamples { samples: run.samples, bootstrap: None });
            out.episode_rows.push(TrainEpisode {
                update: 0,
                env: e as i64,
                episode: te.episodes as i64 - 1,
                layout_hash: run.layout_hash,
                result: result.clone(),
                episode_hash: run.chain.hex(),
            });
            out.records.push(run.records);
            out.results.push(result);
            // Whole episodes: start another only while the target is not reached (the steps
            // counted include those of episodes still running).
            if out.steps < target {
                running[e] = Some(start(te, e)?);
            }
        }
    }
    if !pending_bootstrap.is_empty() {
        let input: Vec<f32> = pending_bootstrap.iter().flat_map(|(_, s)| s.iter().copied()).collect();
        let (_, values) = net.act(&input, pending_bootstrap.len())?;
        for ((slot, _), v) in pending_bootstrap.iter().zip(values) {
            out.episodes[*slot].bootstrap = Some(v);
        }
    }
    Ok(out)
}
