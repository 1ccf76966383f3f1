//! The determinism contract: same root seed ⇒ same results; thread count changes nothing.

use vsn::agent::AgentKind;
use vsn::env::{Action, MazeConfig, MazeEnv, RewardKind, VecEnv};
use vsn::eval::{Evaluation, evaluate};
use vsn::record::RunConfig;
use vsn::seed::{Draws, SeedTree};
use vsn::task::Maze;
use vsn::world::{TestSet, TestSetName};

/// The run configuration of the random agent on every maze of `testset` under `maze`.
fn random_run(testset: TestSetName, seed: u64, maze: &MazeConfig) -> RunConfig {
    RunConfig::of(&AgentKind::Random, seed, testset, maze).unwrap()
}

fn eval_with_threads(testset: &str, seed: u64, threads: usize, reward: RewardKind) -> Evaluation<Maze> {
    let testset = TestSetName::parse(testset).unwrap();
    let config = random_run(testset, seed, &MazeConfig { reward, ..MazeConfig::paper(testset.size) });
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| evaluate::<Maze>(&config, None, &|| {})).unwrap()
}

fn hashes(r: &Evaluation<Maze>) -> Vec<String> {
    r.episodes.iter().map(|e| e.episode_hash.clone()).collect()
}

#[test]
fn same_seed_gives_identical_evaluations() {
    let a = eval_with_threads("paper-s3", 7, 2, RewardKind::Distance);
    let b = eval_with_threads("paper-s3", 7, 2, RewardKind::Distance);
    assert_eq!(hashes(&a), hashes(&b));
    assert_eq!(a.summary(), b.summary());
    let c = eval_with_threads("paper-s3", 8, 2, RewardKind::Distance);
    assert_ne!(hashes(&a), hashes(&c), "another root seed gives other episodes");
}

#[test]
fn thread_count_does_not_change_evaluations() {
    for (testset, reward) in [("paper-s3", RewardKind::Distance), ("vsn-s5", RewardKind::Geodesic)] {
        let one = eval_with_threads(testset, 3, 1, reward);
        let four = eval_with_threads(testset, 3, 4, reward);
        assert_eq!(hashes(&one), hashes(&four), "{testset}");
        assert_eq!(one.summary(), four.summary(), "{testset}");
    }
}

fn run_vec(threads: usize) -> Vec<String> {
    let testset = TestSetName::parse("paper-s3").unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let envs = (0..6).map(|i| MazeEnv::new(MazeConfig::paper(3), testset.stream(i)).unwrap()).collect();
        let (mut runner, first) = VecEnv::new(envs);
        let mut log: Vec<String> = first.iter().map(|s| format!("{s:?}")).collect();
        let mut rng = SeedTree::new(1).child("actions").stream();
        for _ in 0..700 {
            let actions: Vec<Action> = (0..runner.len()).map(|_| Action::ALL[rng.randint(3) as usize]).collect();
            log.extend(runner.step(&actions).iter().map(|s| format!("{s:?}")));
        }
        assert!(log.iter().any(|l| l.contains("finished: Some")), "episodes ended and were reset");
        log
    })
}

#[test]
fn vectorised_runner_is_thread_count_independent() {
    assert_eq!(run_vec(1), run_vec(3));
}

#[test]
fn seed_tree_paths_are_stable_and_distinct() {
    let t = SeedTree::new(7);
    // Pinned to hashlib.sha256(b"vsn-seed-v1/7/agent/3"): changing the derivation silently
    // would change every run's streams.
    assert_eq!(
        t.child("agent").index(3).seed_hex(),
        "825cd619f2b2fd7c7b7208b19e5798e2e2352d2fe489d0644a2ddb522cd52f67"
    );
    assert_eq!(t.child("agent").index(3).path(), "/agent/3");
    assert_ne!(t.child("agent").index(3).seed_bytes(), t.child("agent").index(4).seed_bytes());
    assert_ne!(t.child("agent").seed_bytes(), SeedTree::new(8).child("agent").seed_bytes());
    assert_eq!(SeedTree::new(0).seed_hex(), "18d31002f95e098febc3c2034c0636de6bec4f1cce0894591736caf1f56d0112");
}

#[test]
fn vsn_test_sets_are_reproducible_and_differ_from_paper() {
    let vsn = TestSet::generate(TestSetName::parse("vsn-s3").unwrap());
    assert_eq!(vsn.fingerprint(), TestSet::generate(TestSetName::parse("vsn-s3").unwrap()).fingerprint());
    assert_ne!(vsn.fingerprint(), TestSet::generate(TestSetName::parse("paper-s3").unwrap()).fingerprint());
}

/// Four shards of an evaluation (`--shard K/N`) hold exactly the whole evaluation's episodes.
#[test]
fn evaluation_shards_concatenate_to_the_whole() {
    let testset = TestSetName::parse("paper-s3").unwrap();
    let whole_run = random_run(testset, 9, &MazeConfig::paper(3));
    let whole = evaluate::<Maze>(&whole_run, None, &|| {}).unwrap();
    let parts: Vec<String> = (0..4)
        .flat_map(|index| {
            let shard = RunConfig { shard: Some(vsn::record::Shard { index, count: 4 }), ..whole_run.clone() };
            evaluate::<Maze>(&shard, None, &|| {})
                .unwrap()
                .episodes
                .into_iter()
                .map(|e| format!("{} {}", e.maze_index, e.episode_hash))
        })
        .collect();
    let all: Vec<String> = whole.episodes.iter().map(|e| format!("{} {}", e.maze_index, e.episode_hash)).collect();
    assert_eq!(parts, all);
}
