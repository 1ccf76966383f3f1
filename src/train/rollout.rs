//! Rollouts: the envs in fixed groups of [`GROUP_ENVS`], each group stepping its envs in
//! lockstep with one batched policy pass per step over those still running, until it has at
//! least its share of the update's step target in whole episodes (an env starts another
//! episode only while its group's share is not reached). Groups run in parallel and never wait
//! for each other. Each env has its own maze or house stream and, per update, its own
//! exploration stream; envs are visited in index order within a group and groups in index
//! order, so the rollout does not depend on the thread count.

use std::collections::VecDeque;

use rayon::prelude::*;

use super::journal::{TrainEpisode, TrainStep};
use super::ppo::{EpisodeSamples, RatioOf, Sample};
use super::{TrainConfig, TrainError};
use crate::agent::{ActorCritic, Features, Selection};
use crate::env::{Action, EpisodeResult, MazeEnv, StepOutcome};
use crate::eval::StepChain;
use crate::house::{GOAL_CATEGORIES, HouseSet, HouseSetName, streamed_episode};
use crate::objectnav::{HouseEnv, IndoorAction, IndoorStep, ObjectNavConfig, StopRule};
use crate::render::Image;
use crate::seed::{ChaChaStream, SeedTree};
use crate::world::MazeStream;

/// One training environment and how many episodes it has started.
pub struct TrainEnv {
    world: TrainWorld,
    /// Episodes started so far (its maze or house stream's position).
    pub episodes: u64,
}

/// What a training env plays.
enum TrainWorld {
    /// A maze stream, and the chained hash of the running episode.
    Maze { env: Box<MazeEnv>, chain: StepChain },
    /// A stream of episodes below `node` by the goal rule `rule` (a fresh house each, or
    /// random starts in `house-one`'s house).
    House { node: SeedTree, rule: HouseSetName, config: ObjectNavConfig, env: Option<Box<HouseEnv>>, layout: String },
}

/// One step as a training env reports it, whichever its world.
struct EnvStep {
    step: usize,
    action: Option<i64>,
    reward: f64,
    done: bool,
    success: bool,
    reached: bool,
    pose: [f64; 3],
    pitch: Option<f64>,
    state_hash: [u8; 32],
    observation_hash: Option<[u8; 32]>,
}

impl EnvStep {
    fn of_maze(outcome: &StepOutcome, chain: &mut StepChain) -> Self {
        chain.push(outcome);
        EnvStep {
            step: outcome.step,
            action: outcome.action.map(|a| i64::from(a.id())),
            reward: outcome.reward,
            done: outcome.done,
            success: outcome.success,
            reached: outcome.reached,
            pose: [outcome.pose.x, outcome.pose.z, outcome.pose.dir],
            pitch: None,
            state_hash: chain.digest(),
            observation_hash: outcome.observation_hash,
        }
    }

    fn of_house(step: &IndoorStep, env: &HouseEnv) -> Self {
        let rule = env.config().stop;
        EnvStep {
            step: step.step,
            action: step.action.map(|a| a.id(rule) as i64),
            reward: step.reward,
            done: step.done,
            success: step.success,
            reached: step.dtg <= env.config().success_distance,
            pose: [step.position[0], step.position[1], step.yaw],
            pitch: Some(step.pitch),
            state_hash: env.digest(),
            observation_hash: step.observation_hash,
        }
    }
}

impl TrainEnv {
    /// Env `index` of a run with root seed `root`, past `episodes` episodes already played: a
    /// maze run's maze stream `SeedTree(root)/train/mazes/index`, or a house run's house
    /// stream `SeedTree(root)/train/houses/index` (episode j drawn below `…/index/j`: in a
    /// fresh house there, or from a random start in `house-one`'s house).
    pub fn new(config: &TrainConfig, root: u64, index: usize, episodes: u64) -> Result<Self, TrainError> {
        let train = SeedTree::new(root).child("train");
        let world = match &config.house {
            Some(house) => TrainWorld::House {
                node: train.child("houses").index(index as u64),
                rule: house.goal_rule()?,
                config: house.objectnav()?,
                env: None,
                layout: String::new(),
            },
            None => {
                let maze = config.maze()?;
                let mut stream = MazeStream::vsn(maze.size, maze.size, train.child("mazes").index(index as u64));
                for _ in 0..episodes {
                    stream.next_maze();
                }
                TrainWorld::Maze { env: Box::new(MazeEnv::new(maze, stream)?), chain: StepChain::default() }
            }
        };
        Ok(TrainEnv { world, episodes })
    }

    /// Starts the next episode (the next maze, or a fresh house); returns its step 0.
    fn reset(&mut self) -> Result<EnvStep, TrainError> {
        let step = match &mut self.world {
            TrainWorld::Maze { env, chain } => {
                *chain = StepChain::default();
                EnvStep::of_maze(&env.reset(), chain)
            }
            TrainWorld::House { node, rule, config, env, layout } => {
                let (world, episode) = streamed_episode(node, self.episodes, *rule);
                *layout = HouseSet::house_hash(&world.house);
                let started = HouseEnv::new(world, episode, *config).map_err(|e| TrainError::Config(e.to_string()))?;
                let step = EnvStep::of_house(&started.start_step(), &started);
                *env = Some(Box::new(started));
                step
            }
        };
        self.episodes += 1;
        Ok(step)
    }

    /// Takes action `id` (the task's action ids).
    fn step(&mut self, id: usize) -> Result<EnvStep, TrainError> {
        let finished = || TrainError::Config("a finished env stepped".into());
        match &mut self.world {
            TrainWorld::Maze { env, chain } => {
                let outcome = env.step(Action::ALL[id]).ok_or_else(finished)?;
                Ok(EnvStep::of_maze(&outcome, chain))
            }
            TrainWorld::House { env, .. } => {
                let env = env.as_mut().ok_or_else(finished)?;
                let action =
                    IndoorAction::from_id(id, env.config().stop).map_err(|e| TrainError::Config(e.to_string()))?;
                let step = env.step(action).map_err(|e| TrainError::Config(e.to_string()))?;
                Ok(EnvStep::of_house(&step, env))
            }
        }
    }

    /// The current observation.
    fn frame(&self) -> Result<&Image, TrainError> {
        let image = match &self.world {
            TrainWorld::Maze { env, .. } => env.observation(),
            TrainWorld::House { env, .. } => env.as_ref().and_then(|e| e.frame()).map(|f| &f.image),
        };
        image.ok_or_else(|| TrainError::Config("training needs observations".into()))
    }

    /// The goal category's one-hot that follows each observation's features in a house (none
    /// in a maze).
    fn goal_one_hot(&self) -> Option<[f32; GOAL_CATEGORIES.len()]> {
        let TrainWorld::House { env: Some(env), .. } = &self.world else { return None };
        Some(env.category().one_hot())
    }

    /// SHA-256 of the running episode's maze or house.
    fn layout_hash(&self) -> String {
        match &self.world {
            TrainWorld::Maze { env, .. } => env.maze().map(crate::world::TestSet::maze_hash).unwrap_or_default(),
            TrainWorld::House { layout, .. } => layout.clone(),
        }
    }

    /// The finished episode's results, and whether the step limit cut it (away from the goal
    /// in a maze; before success and without STOP in a house), so its return is bootstrapped.
    fn finish(&mut self) -> Result<(EpisodeResult, bool), TrainError> {
        match &mut self.world {
            TrainWorld::Maze { env, .. } => {
                let result = env.episode_result().ok_or_else(|| TrainError::Config("no episode result".into()))?;
                let cut = !result.reached;
                Ok((result, cut))
            }
            TrainWorld::House { env, .. } => {
                let env = env.as_ref().ok_or_else(|| TrainError::Config("no episode result".into()))?;
                let r = env.result();
                let config = env.config();
                let cut = !r.success && r.steps >= config.max_steps;
                let result = EpisodeResult {
                    steps: r.steps,
                    reward: r.reward,
                    success: r.success,
                    reached: r.oracle_success,
                    path_length: r.path_length,
                    shortest_path: r.geodesic,
                    spl: if config.stop == StopRule::Oracle { r.spl_oracle } else { r.spl },
                    dtg: r.dtg,
                };
                Ok((result, cut))
            }
        }
    }
}

/// What one rollout collected.
#[derive(Default)]
pub struct Rollout {
    /// Whole episodes, group by group ([`GROUP_ENVS`]), each group's in the order they
    /// finished (env order within a step).
    pub episodes: Vec<EpisodeSamples>,
    /// Their results.
    pub results: Vec<EpisodeResult>,
    /// Their steps as the run records them (`update` left 0 for the trainer to set).
    pub records: Vec<Vec<TrainStep>>,
    /// Their rows of the episodes table (`update` left 0 likewise).
    pub house_episode_rows: Vec<TrainEpisode>,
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
    records: Vec<TrainStep>,
    layout_hash: String,
}

/// What the policy did at a step: probabilities, value, ε, whether it explored.
type Decision<'a> = (&'a [f32], f32, Option<f64>, bool);

impl Running {
    /// Records `step` as the env's next.
    fn record(&mut self, env: usize, episode: u64, step: &EnvStep, decision: Option<Decision>) {
        let policy = decision.map(|(p, value, epsilon, exploratory)| crate::record::PolicyStep {
            probs: crate::record::ActionProbs::new(p).unwrap_or_else(|| [0.0; 3].into()),
            value,
            epsilon,
            exploratory,
        });
        self.records.push(TrainStep {
            update: 0,
            env: env as i64,
            episode: episode as i64,
            frame_index: step.step as i64,
            action: step.action,
            policy,
            reward: step.reward,
            done: step.done,
            success: step.success,
            reached: step.reached,
            pose: step.pose,
            pitch: step.pitch,
            state_hash: step.state_hash,
            observation_hash: step.observation_hash,
        });
    }
}

/// Flattens a frame stack, oldest first.
fn flat(stack: &VecDeque<Vec<f32>>) -> Vec<f32> {
    stack.iter().flatten().copied().collect()
}

/// Envs per group: the rollout's unit of parallel work. Each group steps its envs in
/// lockstep on its own, with one batched policy pass per step, and collects its share of the
/// step target; groups never wait for each other, so a thread the machine takes away holds up
/// only its own group. Fixed, so the rollout does not depend on the thread count.
pub const GROUP_ENVS: usize = 8;

/// Collects at least `target` steps in whole episodes from `envs`: the envs in groups of
/// [`GROUP_ENVS`] (in index order), each group at least its share of `target` (in proportion
/// to its envs), the groups in parallel and their episodes in group order. Each sample's
/// log-probability is that of the policy `ratio` names.
pub fn collect(
    net: &ActorCritic,
    envs: &mut [TrainEnv],
    features: &Features,
    of: (Selection, RatioOf),
    target: usize,
    seeds: &SeedTree,
) -> Result<Rollout, TrainError> {
    let total = envs.len().max(1);
    let groups: Vec<(usize, &mut [TrainEnv])> =
        envs.chunks_mut(GROUP_ENVS).enumerate().map(|(g, group)| (g * GROUP_ENVS, group)).collect();
    let parts = groups
        .into_par_iter()
        .map(|(first, group)| {
            let share = (target * group.len()).div_ceil(total);
            collect_group(net, group, first, features, of, share, seeds)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut out = Rollout::default();
    for part in parts {
        out.episodes.extend(part.episodes);
        out.results.extend(part.results);
        out.records.extend(part.records);
        out.house_episode_rows.extend(part.house_episode_rows);
        out.steps += part.steps;
        out.exploratory += part.exploratory;
    }
    Ok(out)
}

/// One group's rollout: `envs` (the run's envs `first..`) in lockstep, one batched policy pass
/// per step over those still running, until at least `target` steps are collected in whole
/// episodes (an env starts another episode only while the target is not reached).
fn collect_group(
    net: &ActorCritic,
    envs: &mut [TrainEnv],
    first: usize,
    features: &Features,
    (selection, ratio): (Selection, RatioOf),
    target: usize,
    seeds: &SeedTree,
) -> Result<Rollout, TrainError> {
    let mix = match ratio {
        RatioOf::Behaviour => selection.epsilon().unwrap_or(0.0) as f32,
        RatioOf::Policy => 0.0,
    };
    let (n_stack, actions) = (net.shape().n_stack, net.shape().actions);
    // The observations' features of `envs`, in one batch, each followed by its goal's one-hot
    // in a house.
    let observe = |envs: &[&TrainEnv]| -> Result<Vec<Vec<f32>>, TrainError> {
        let frames = envs.iter().map(|te| te.frame()).collect::<Result<Vec<_>, _>>()?;
        let mut out = features.encode_all(&frames).map_err(|e| TrainError::Config(e.to_string()))?;
        for (f, te) in out.iter_mut().zip(envs) {
            f.extend(te.goal_one_hot().iter().flatten());
        }
        Ok(out)
    };
    let start = |te: &mut TrainEnv, e: usize| -> Result<Running, TrainError> {
        let reset = te.reset()?;
        let first = observe(&[&*te])?.pop().unwrap_or_default();
        let rng = seeds.child("explore").index(e as u64).child("episode").index(te.episodes).stream();
        let stack = std::iter::repeat_n(first, n_stack).collect();
        let mut run = Running { stack, samples: Vec::new(), rng, records: Vec::new(), layout_hash: te.layout_hash() };
        run.record(e, te.episodes - 1, &reset, None);
        Ok(run)
    };
    let mut running: Vec<Option<Running>> = Vec::with_capacity(envs.len());
    for (e, te) in envs.iter_mut().enumerate() {
        running.push(Some(start(te, first + e)?));
    }
    let mut out = Rollout::default();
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
        // Each running env's input sequence, flattened once: the batch's input, then its sample.
        let stacks: Vec<Vec<f32>> = work.iter().map(|(_, _, run)| flat(&run.stack)).collect();
        let input = stacks.concat();
        let (probs, values) = net.act(&input, work.len())?;
        // Each running env picks and takes its action, in parallel; results in env order.
        let stepped: Vec<(usize, Running, bool, bool)> = work
            .into_par_iter()
            .zip(stacks)
            .enumerate()
            .map(|(slot, ((e, te, mut run), stack))| {
                let (action, explored) = selection.pick(&probs[slot], &mut run.rng);
                let outcome = te.step(action)?;
                run.samples.push(Sample {
                    stack,
                    action,
                    log_prob: match ratio {
                        RatioOf::Policy => probs[slot][action].max(1e-30).ln(),
                        RatioOf::Behaviour => {
                            (mix / actions as f32 + (1.0 - mix) * probs[slot][action]).max(1e-30).ln()
                        }
                    },
                    mix,
                    value: values[slot],
                    reward: outcome.reward as f32,
                });
                run.record(first + e, te.episodes - 1, &outcome, Some((&probs[slot], values[slot], epsilon, explored)));
                Ok((e, run, outcome.done, explored))
            })
            .collect::<Result<_, TrainError>>()?;
        // The new observations' features, in one batch.
        let observed = observe(&stepped.iter().map(|(e, ..)| &envs[*e]).collect::<Vec<_>>())?;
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
            // Cut by the step limit: bootstrapped, not terminal.
            let (result, timed_out) = te.finish()?;
            if timed_out {
                pending_bootstrap.push((out.episodes.len(), flat(&run.stack)));
            }
            out.episodes.push(EpisodeSamples { samples: run.samples, bootstrap: None });
            out.house_episode_rows.push(TrainEpisode {
                update: 0,
                env: (first + e) as i64,
                episode: te.episodes as i64 - 1,
                layout_hash: run.layout_hash,
                result: result.clone(),
                episode_hash: run.records.last().map(|s| crate::hash::hex(&s.state_hash)).unwrap_or_default(),
            });
            out.records.push(run.records);
            out.results.push(result);
            // Whole episodes: start another only while the target is not reached (the steps
            // counted include those of episodes still running).
            if out.steps < target {
                running[e] = Some(start(te, first + e)?);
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
