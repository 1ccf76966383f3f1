//! Fidelity against the reference: vectors made by `tools/reference_vectors.py`, an
//! independent Python port of the reference environment that draws with numpy's own
//! legacy `RandomState` and does the reference's arithmetic with numpy.

use serde_json::Value;
use vsn::env::{Action, MazeConfig, MazeEnv, RewardKind};
use vsn::seed::{Draws, RandomState, gym_np_random, gym_seed_words};
use vsn::sim::reference_distance;
use vsn::world::{MazeStream, Profile, TestSet, TestSetName};

fn fixture() -> Value {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/reference_vectors.json"))
        .expect("fixtures/reference_vectors.json is committed");
    serde_json::from_str(&text).expect("fixture parses")
}

fn u64s(v: &Value) -> Vec<u64> {
    v.as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).collect()
}

#[test]
fn gym_seeding_and_numpy_draws_match_numpy() {
    let fx = fixture();
    for rec in fx["rng"].as_array().unwrap() {
        let seed_big: u128 = rec["seed"].as_str().unwrap().parse().unwrap();
        let seed = (seed_big % (1u128 << 64)) as u64;
        let words: Vec<u64> = gym_seed_words(seed).into_iter().map(u64::from).collect();
        assert_eq!(words, u64s(&rec["init_key"]), "init key of seed {seed_big}");

        let mut raw = gym_np_random(seed);
        let got: Vec<u64> = (0..8).map(|_| u64::from(raw.next_u32())).collect();
        assert_eq!(got, u64s(&rec["raw_u32"]), "raw words of seed {seed_big}");

        let mut r: RandomState = gym_np_random(seed);
        for pair in rec["randint"].as_array().unwrap() {
            let n = pair[0].as_u64().unwrap() as u32;
            let got: Vec<u64> = (0..6).map(|_| u64::from(r.randint(n))).collect();
            assert_eq!(got, u64s(&pair[1]), "randint(0, {n}) of seed {seed_big}");
        }
        let got: Vec<u64> = (0..5).map(|_| r.random_sample().to_bits()).collect();
        assert_eq!(got, u64s(&rec["random_sample_bits"]), "random_sample of seed {seed_big}");
        for triple in rec["uniform_bits"].as_array().unwrap() {
            let (lo, hi) = (triple[0].as_f64().unwrap(), triple[1].as_f64().unwrap());
            let got: Vec<u64> = (0..3).map(|_| r.uniform(lo, hi).to_bits()).collect();
            assert_eq!(got, u64s(&triple[2]), "uniform({lo}, {hi}) of seed {seed_big}");
        }
        let got: Vec<u64> = [4, 3, 2, 1, 9].iter().map(|&n| u64::from(r.randint(n))).collect();
        assert_eq!(got, u64s(&rec["choice"]), "choice of seed {seed_big}");
    }
}

fn check_testset(name: &str, key: &str) {
    let fx = fixture();
    let set = TestSet::generate(TestSetName::parse(name).unwrap());
    let expected = fx[key].as_array().unwrap();
    assert!(!expected.is_empty());
    for rec in expected {
        let i = rec["index"].as_u64().unwrap() as usize;
        let maze = &set.mazes[i];
        let edges: Vec<Value> = maze
            .layout
            .sorted_edges()
            .into_iter()
            .map(|(a, b)| serde_json::json!([[a.row, a.col], [b.row, b.col]]))
            .collect();
        assert_eq!(Value::Array(edges), rec["edges"], "{name} maze {i} edges");
        assert_eq!(maze.box_yaw.to_bits(), rec["box_yaw_bits"].as_u64().unwrap(), "{name} maze {i} box yaw");
    }
}

#[test]
fn paper_s3_test_mazes_match_the_reference_draws() {
    check_testset("paper-s3", "testset_s3");
}

#[test]
fn paper_s5_test_mazes_match_the_reference_draws() {
    check_testset("paper-s5", "testset_s5");
}

#[test]
fn paper_s3_has_the_reference_layout_statistics() {
    // Derived by running the original code: 14 distinct layouts; rooms on the start→goal
    // path: 5 rooms ×63, 7 ×30, 9 ×7.
    let set = TestSet::generate(TestSetName::parse("paper-s3").unwrap());
    let mut distinct: Vec<_> = set.mazes.iter().map(|m| m.layout.sorted_edges()).collect();
    distinct.sort();
    distinct.dedup();
    assert_eq!(distinct.len(), 14);
    let count = |k| set.mazes.iter().filter(|m| m.layout.solution_rooms() == k).count();
    assert_eq!((count(5), count(7), count(9)), (63, 30, 7));
}

#[test]
fn rollouts_match_the_reference_poses_rewards_and_termination() {
    let fx = fixture();
    let rollouts = fx["rollouts"].as_array().unwrap();
    assert!(rollouts.iter().any(|r| r["near"].as_bool().unwrap()), "fixture includes successful episodes");
    for (k, r) in rollouts.iter().enumerate() {
        let size = r["size"].as_u64().unwrap() as usize;
        let maze = r["maze"].as_u64().unwrap();
        let config = MazeConfig {
            max_steps: r["max_steps"].as_u64().unwrap() as usize,
            reward: RewardKind::parse(r["reward"].as_str().unwrap()).unwrap(),
            ..MazeConfig::paper(size)
        };
        let mut env = MazeEnv::new(config, MazeStream::paper(size, size, maze)).unwrap();
        env.reset();
        let steps = r["steps"].as_array().unwrap();
        let actions = r["actions"].as_str().unwrap().bytes().map(|b| Action::from_id(b - b'0').unwrap());
        let mut last = None;
        for (t, (action, expected)) in actions.zip(steps).enumerate() {
            let got = env.step(action).unwrap_or_else(|| panic!("rollout {k}: episode ended early at {t}"));
            let want: Vec<f64> = expected.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            let have = [got.pose.x, got.pose.z, got.pose.dir, got.reward];
            for (field, (h, w)) in ["x", "z", "dir", "reward"].iter().zip(have.iter().zip(&want)) {
                assert_eq!(
                    h.to_bits(),
                    w.to_bits(),
                    "rollout {k} (s{size} maze {maze}) step {}: {field} {h} vs {w}",
                    t + 1
                );
            }
            last = Some(got);
        }
        let last = last.unwrap();
        assert!(last.done, "rollout {k}: done at the reference's last step");
        assert_eq!(last.step as u64, r["done_step"].as_u64().unwrap(), "rollout {k}: termination step");
        assert_eq!(last.reached, r["near"].as_bool().unwrap(), "rollout {k}: reached");
    }
}

#[test]
fn correctly_rounded_trigonometry_matches_glibc_on_reachable_headings() {
    for row in fixture()["trig"].as_array().unwrap() {
        let [h, c, s] = [0, 1, 2].map(|i| row[i].as_f64().unwrap());
        assert_eq!(core_math::cos(h).to_bits(), c.to_bits(), "cos({h})");
        assert_eq!(core_math::sin(h).to_bits(), s.to_bits(), "sin({h})");
    }
}

#[test]
fn reference_distance_matches_numpy_norm() {
    for row in fixture()["norm"].as_array().unwrap() {
        let [dx, dz, n] = [0, 1, 2].map(|i| row[i].as_f64().unwrap());
        assert_eq!(reference_distance(dx, dz).to_bits(), n.to_bits(), "norm({dx}, 0, {dz})");
    }
}

#[test]
fn profiles_parse_by_name() {
    assert_eq!(Profile::parse("paper").unwrap(), Profile::Paper);
    assert!(Profile::parse("gym").unwrap_err().to_string().contains("accepted: paper, vsn"));
}
