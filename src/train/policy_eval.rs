//! A trained policy on a test set (`vsn eval --checkpoint`): one episode per test maze, in
//! parallel, results in maze order, the action selection by name (`egreedy:0.2` as the paper's
//! released evaluator, `argmax` as its grid, `sample`, ...), each episode's draws from
//! `SeedTree(seed)/policy/MAZE`.

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use rayon::prelude::*;

use super::{Selection, TrainConfig, TrainError, TrainManifest, latest_checkpoint};
use crate::agent::{ActorCritic, PooledPixels};
use crate::env::{Action, MazeConfig, MazeEnv, Summary};
use crate::eval::{EpisodeRecord, EvalReport, StepChain};
use crate::record::RecordError;
use crate::render::RenderSettings;
use crate::seed::SeedTree;
use crate::world::{TestSet, TestSetName};

/// A policy loaded from a training checkpoint.
pub struct TrainedPolicy {
    net: ActorCritic,
    features: PooledPixels,
    config: TrainConfig,
    /// The checkpoint file.
    pub checkpoint: PathBuf,
    /// SHA-256 of its parameters.
    pub params_sha256: String,
}

impl TrainedPolicy {
    /// Loads `path`: a training run directory (its latest checkpoint) or one of its
    /// `checkpoints/update-NNNNNN.safetensors`.
    pub fn load(path: &Path) -> Result<Self, TrainError> {
        let (run, checkpoint) = if path.is_dir() {
            let state = latest_checkpoint(path)?
                .ok_or_else(|| TrainError::Config(format!("{} has no checkpoint yet", path.display())))?;
            (path.to_path_buf(), path.join(format!("checkpoints/update-{:06}.safetensors", state.updates_done)))
        } else {
            let run = path.parent().and_then(Path::parent).map(Path::to_path_buf).unwrap_or_default();
            (run, path.to_path_buf())
        };
        let manifest_path = run.join("train.json");
        let text = std::fs::read_to_string(&manifest_path).map_err(|e| {
            RecordError::io(
                &manifest_path,
                format!("{e} (a checkpoint is read from its training run's checkpoints/ folder)"),
            )
        })?;
        let manifest: TrainManifest =
            serde_json::from_str(&text).map_err(|e| RecordError::corrupt(&manifest_path, e))?;
        let config = manifest.config;
        let net = ActorCritic::new(config.shape()?, &SeedTree::new(config.seed).child("init"))?;
        let tensors: BTreeMap<String, Tensor> = candle_core::safetensors::load(&checkpoint, &Device::Cpu)
            .map_err(|e| RecordError::corrupt(&checkpoint, format!("not a readable checkpoint ({e})")))?
            .into_iter()
            .collect();
        net.load_tensors(&tensors, &checkpoint)?;
        let params_sha256 = net.params_sha256()?;
        Ok(TrainedPolicy { features: config.features()?, net, config, checkpoint, params_sha256 })
    }

    /// The observation size it was trained on.
    pub fn observe(&self) -> [usize; 2] {
        self.config.task.observe
    }

    /// One episode on test maze `maze` under `config`.
    fn episode(
        &self,
        config: &MazeConfig,
        testset: TestSetName,
        maze: usize,
        selection: Selection,
        seed: u64,
    ) -> Result<EpisodeRecord, TrainError> {
        let mut env = MazeEnv::new(config.clone(), testset.stream(maze))?;
        let mut rng = SeedTree::new(seed).child("policy").index(maze as u64).stream();
        let observe = |env: &MazeEnv| -> Result<Vec<f32>, TrainError> {
            Ok(self.features.encode(env.observation().ok_or_else(|| TrainError::Config("no observation".into()))?))
        };
        let mut last = env.reset();
        let mut chain = StepChain::default();
        chain.push(&last);
        let mut stack: VecDeque<Vec<f32>> = std::iter::repeat_n(observe(&env)?, self.config.n_stack).collect();
        while !last.done {
            let input: Vec<f32> = stack.iter().flatten().copied().collect();
            let (probs, _) = self.net.act(&input, 1)?;
            let (action, _) = selection.pick(&probs[0], &mut rng);
            let Some(outcome) = env.step(Action::ALL[action]) else { break };
            last = outcome;
            chain.push(&last);
            stack.pop_front();
            stack.push_back(observe(&env)?);
        }
        let result = env.episode_result().unwrap_or_default();
        Ok(EpisodeRecord { maze, result, episode_hash: chain.hex() })
    }
}

/// Evaluates `policy` on every maze of `testset` under `config` (whose observations are set to
/// the policy's); `on_episode` is called as each episode ends.
pub fn evaluate_policy(
    policy: &TrainedPolicy,
    testset: TestSetName,
    config: &MazeConfig,
    selection: Selection,
    seed: u64,
    on_episode: &(dyn Fn() + Sync),
) -> Result<EvalReport, TrainError> {
    let [w, h] = policy.observe();
    let config = MazeConfig { observation: Some(RenderSettings::sized(w, h)), ..config.clone() };
    config.validate()?;
    let episodes = (0..crate::world::TESTSET_MAZES)
        .into_par_iter()
        .map(|maze| {
            let record = policy.episode(&config, testset, maze, selection, seed);
            on_episode();
            record
        })
        .collect::<Result<Vec<_>, _>>()?;
    let results: Vec<_> = episodes.iter().map(|e| e.result.clone()).collect();
    Ok(EvalReport {
        testset: testset.name(),
        fingerprint: TestSet::generate(testset).fingerprint(),
        agent: format!("policy {} ({})", policy.checkpoint.display(), selection.name()),
        seed,
        summary: Summary::of(&results),
        episodes,
    })
}
