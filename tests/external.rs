//! External agents (what the Python package drives): the Gymnasium-contract env and vector
//! env, lockstep play evaluated and recorded through the usual episode loop, and the replay of
//! such runs from their recorded actions.

mod common;

use std::sync::Arc;

use vsn::agent::{AgentError, AgentKind, Choice, ExternalChoices};
use vsn::env::{Action, Autoreset, EnvError, GymEnv, GymEnvironment, GymVecEnv, MazeConfig};
use vsn::eval::{Lockstep, PolicyAnswer, evaluate};
use vsn::hash::hex;
use vsn::record::{EXTERNAL_AGENT, ExternalRef, Manifest, Run, RunConfig, read_committed, record};
use vsn::render::RenderSettings;
use vsn::task::{Maze, RunSettings, Task};
use vsn::world::TestSetName;

fn observed(size: usize, max_steps: usize) -> MazeConfig {
    MazeConfig { max_steps, observation: Some(RenderSettings::sized(16, 12)), ..MazeConfig::paper(size) }
}

/// A fixed pseudo-random action sequence (no RNG crate needed; the test only needs variety).
fn action(i: usize, t: usize) -> i64 {
    ((i * 7 + t * 13 + (t * t) % 5) % 3) as i64
}

#[test]
fn paper_reset_seed_k_plays_test_maze_k_and_seeded_streams_repeat() {
    let testset = TestSetName::parse("paper-s3").unwrap();
    let mut a = GymEnv::new(testset, observed(3, 300)).unwrap();
    let mut b = GymEnv::new(testset, observed(3, 300)).unwrap();
    for k in [0, 42, 99] {
        let seeded = a.reset(Some(k), None).unwrap().state_hash;
        assert_eq!(b.reset(None, Some(k as usize)).unwrap().state_hash, seeded, "maze {k}");
    }
    // A `vsn` stream: the same seed gives the same episodes, and they differ from each other.
    let vsn = TestSetName::parse("vsn-s3").unwrap();
    let play = |seed| {
        let mut env = GymEnv::new(vsn, observed(3, 300)).unwrap();
        let mut hashes = vec![env.reset(Some(seed), None).unwrap().state_hash];
        hashes.push(env.reset(None, None).unwrap().state_hash);
        hashes
    };
    assert_eq!(play(5), play(5));
    assert_ne!(play(5)[0], play(5)[1]);
    assert_ne!(play(5), play(6));
}

#[test]
fn gym_env_ends_with_terminated_or_truncated_and_refuses_more_steps() {
    let mut env = GymEnv::new(TestSetName::parse("paper-s3").unwrap(), observed(3, 4)).unwrap();
    assert_eq!(env.step(0).unwrap_err(), EnvError::NotStarted);
    env.reset(None, Some(1)).unwrap();
    assert_eq!(env.step(3).unwrap_err(), EnvError::ActionOutOfRange { value: 3, names: &vsn::env::Action::NAMES });
    for _ in 0..4 {
        env.step(0).unwrap();
    }
    let last = env.last().unwrap().clone();
    assert!(last.truncated && !last.terminated && last.result.is_some());
    assert_eq!(env.step(0).unwrap_err(), EnvError::EpisodeOver { step: 4 });
}

/// Every env's state hash and observation after `rounds` steps of `mode` on `threads` threads.
fn vector_run(mode: Autoreset, threads: usize, rounds: usize) -> Vec<(String, f64, bool, bool)> {
    let testset = TestSetName::parse("vsn-s3").unwrap();
    let envs = (0..12).map(|_| GymEnv::new(testset, observed(3, 9)).unwrap()).collect();
    let mut env = GymVecEnv::new(envs, mode, threads).unwrap();
    let seeds: Vec<Option<u64>> = (0..12).map(|i| Some(100 + i)).collect();
    env.reset(&seeds, None, None).unwrap();
    let mut obs = vec![0u8; 12 * env.frame_len()];
    let mut out = Vec::new();
    for t in 0..rounds {
        let actions: Vec<i64> = (0..12).map(|i| action(i, t)).collect();
        for s in env.step(&actions, &mut obs).unwrap() {
            out.push((hex(&s.step.state_hash), s.reward, s.terminated, s.truncated));
        }
        out.push((obs_digest(&obs), 0.0, false, false));
    }
    out
}

#[test]
fn vector_env_results_do_not_depend_on_the_thread_count() {
    for mode in [Autoreset::NextStep, Autoreset::SameStep] {
        let one = vector_run(mode, 1, 30);
        assert_eq!(one, vector_run(mode, 2, 30), "{mode:?}");
        assert!(one.iter().any(|s| s.2 || s.3), "episodes ended and were reset ({mode:?})");
    }
}

#[test]
fn vector_env_without_autoreset_refuses_an_ended_env_before_stepping_any() {
    let testset = TestSetName::parse("paper-s3").unwrap();
    let envs = (0..2).map(|_| GymEnv::new(testset, observed(3, 1)).unwrap()).collect();
    let mut env = GymVecEnv::new(envs, Autoreset::Disabled, 1).unwrap();
    env.reset(&[Some(0), Some(1)], None, None).unwrap();
    let mut obs = vec![0u8; 2 * env.frame_len()];
    env.step(&[0, 0], &mut obs).unwrap();
    assert_eq!(env.step(&[0, 0], &mut obs).unwrap_err(), EnvError::VectorEnded { env: 0, step: 1 });
    env.reset(&[None, None], None, Some(&[true, false])).unwrap();
    assert_eq!(env.step(&[0, 0], &mut obs).unwrap_err(), EnvError::VectorEnded { env: 1, step: 1 });
}

/// Plays the episodes of `config` in lockstep with the fixed actions.
fn lockstep(config: RunConfig, threads: usize) -> Lockstep<Maze> {
    let episodes = config.episodes;
    let mut play = Lockstep::<Maze>::new(config, threads).unwrap();
    let mut t = 0;
    while !play.finished() {
        let choices: Vec<_> = (0..episodes)
            .map(|i| PolicyAnswer { action: action(i, t), probs: Some([0.25, 0.25, 0.5].into()), value: Some(0.5) })
            .collect();
        play.step(&choices).unwrap();
        t += 1;
    }
    play
}

#[test]
fn lockstep_play_evaluates_to_the_episode_loops_hashes_on_any_thread_count() {
    let config = external_config("paper-s3", 100, false);
    let one = lockstep(config.clone(), 1);
    let two = lockstep(config.clone(), 2);
    assert_eq!(one.hashes(), two.hashes());
    let report = one.evaluate().unwrap();
    assert_eq!(report.config.agent_label(), "external fixed 1");
    let hashes: Vec<String> = one.hashes().iter().map(|h| hex(h)).collect();
    assert_eq!(report.episodes.iter().map(|e| e.episode_hash.clone()).collect::<Vec<_>>(), hashes);
    // The same choices as an agent through `evaluate` directly.
    let agent = AgentKind::External(Arc::new(one.choices("fixed", "1")));
    let direct = evaluate::<Maze>(&config, Some(agent), &|| {}).unwrap();
    assert_eq!(direct.summary(), report.summary());
    // A lockstep play needs the external agent's name, and an answer per episode in range.
    assert!(Lockstep::<Maze>::new(RunConfig { external: None, ..config.clone() }, 1).is_err());
    let mut fresh = Lockstep::<Maze>::new(config, 1).unwrap();
    let answer = |action| PolicyAnswer { action, probs: None, value: None };
    let err = fresh.step(&vec![answer(3); 100]).unwrap_err().to_string();
    assert!(err.contains("episode 0 step 0: action 3 is out of range (accepted: 0 to 2)"), "{err}");
    let err = fresh.step(&[answer(0)]).unwrap_err().to_string();
    assert!(err.contains("1 answers for 100 episodes"), "{err}");
    let mut bad = vec![answer(0); 100];
    bad[7].probs = Some([0.5, 0.6, 0.1].into());
    assert!(fresh.step(&bad).unwrap_err().to_string().contains("episode 7 step 0"));
    assert_eq!(fresh.state()[0], (0, false), "refused rounds step no episode");
}

#[test]
fn an_external_agent_out_of_actions_is_an_error_not_a_short_episode() {
    let testset = TestSetName::parse("paper-s3").unwrap();
    let mut choices = ExternalChoices { name: "a".into(), version: "1".into(), ..Default::default() };
    choices.episodes.insert(0, vec![Choice::plain(Action::TurnLeft.id() as usize); 3]);
    let agent = AgentKind::External(Arc::new(choices));
    let run = RunConfig { episodes: 1, ..RunConfig::of(&agent, 0, testset, &observed(3, 10)).unwrap() };
    let err = evaluate::<Maze>(&run, Some(agent), &|| {}).unwrap_err().to_string();
    assert!(err.contains(&AgentError::OutOfChoices { episode: 0, given: 3, step: 4 }.to_string()), "{err}");
}

fn external_config(testset: &str, episodes: usize, maze_stream: bool) -> RunConfig {
    RunConfig {
        testset: testset.to_string(),
        agent: EXTERNAL_AGENT.to_string(),
        seed: 9,
        reward: "distance".to_string(),
        forward_step: 0.7,
        turn_step: 45.0,
        max_steps: 25,
        observe: Some([16, 12]),
        images: true,
        image_compression: None,
        episodes,
        encoder: None,
        shard: None,
        maze_stream,
        episodes_per_file: 1,
        policy: None,
        external: Some(ExternalRef { name: "fixed".to_string(), version: "1".to_string() }),
    }
}

#[test]
fn an_external_run_replays_from_its_recorded_actions_and_passes_every_check() {
    let dir = tempdir("external-run");
    let play = lockstep(external_config("vsn-s3", 4, true), 0);
    let agent = Maze::external_agent(play.choices("fixed", "1"));
    let manifest = record::<Maze>(&dir, external_config("vsn-s3", 4, true), Some(agent), &|| {}).unwrap();
    let hashes: Vec<String> = play.hashes().iter().map(|h| hex(h)).collect();
    assert_eq!(manifest.content_hash, Some(vsn::record::content_hash(&hashes)));
    let run = Run::<Maze>::open(&dir).unwrap();
    assert!(vsn::record::verify_run(&run).ok());
    let report = vsn::replay::replay(&run, None, 0.0, &|| {}).unwrap();
    assert!(report.actions_from_record && report.divergence.is_none());
    assert_eq!(report.recorded_content_hash, Some(report.replayed_content_hash.clone()));
    let recorded: Vec<_> =
        read_committed(&dir, &Manifest::<vsn::record::RunConfig>::load(&dir.join("manifest.json")).unwrap())
            .map(|e| e.unwrap().0)
            .collect();
    assert!(recorded[0][1].policy.is_some_and(|p| p.probs[..] == [0.25, 0.25, 0.5] && p.value == 0.5));
    // The agent cannot be asked again: simulating an episode without its recorded actions
    // (what resuming an unfinished run would need) is refused.
    let err = vsn::task::maze::Simulation::new(&external_config("vsn-s3", 4, true), None).unwrap().episode(0).err();
    assert!(err.is_some_and(|e| e.to_string().contains("external agent fixed 1, which vsn cannot re-run")));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_external_run_needs_its_name_and_the_external_agent() {
    let dir = tempdir("external-bad");
    let mut config = external_config("paper-s3", 2, false);
    config.external = None;
    config.agent = "random".to_string();
    let agent = Maze::external_agent(ExternalChoices::default());
    let err = record::<Maze>(&dir, config, Some(agent), &|| {}).unwrap_err().to_string();
    assert!(err.contains("the agent given is an external agent, the configuration names agent 'random'"), "{err}");
    let mut config = external_config("paper-s3", 2, false);
    config.agent = "random".to_string();
    let err = record::<Maze>(&dir, config, None, &|| {}).unwrap_err().to_string();
    assert!(err.contains("agent 'random' with an external agent's name"), "{err}");
    assert!(!dir.exists(), "nothing is left behind");
}

fn tempdir(name: &str) -> std::path::PathBuf {
    let dir = common::scratch().join(format!("vsn-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A digest of an observation buffer (its bytes through the canonical hasher).
fn obs_digest(obs: &[u8]) -> String {
    let mut h = vsn::hash::CanonicalHasher::new("test-obs");
    h.bytes(obs);
    hex(&h.finish())
}
