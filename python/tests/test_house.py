"""The house ObjectNav task from Python: registration, spaces, check_env, the reset contract,
the Rust-stepped vector env against a SyncVectorEnv of the single env in Gymnasium's three
autoreset modes, evaluation equal to the CLI's, runs recorded from Python that `vsn verify` and
`vsn replay` check, and one-line errors."""

import json

import gymnasium as gym
import numpy as np
import pyarrow.parquet as pq
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import vsn
from conftest import run_cli

SMALL = dict(size=(16, 16), max_steps=12)


def test_ids_are_registered_with_vector_entry_points():
    for env_id, testset in [("vsn/ObjectNav-v0", "house-chair"), ("vsn/ObjectNav-Chair-v0", "house-chair"),
                            ("vsn/ObjectNav-Multi-v0", "house-multi"), ("vsn/ObjectNav-One-v0", "house-one")]:
        spec = gym.spec(env_id)
        assert spec.entry_point == "vsn.envs:ObjectNavEnv"
        assert spec.vector_entry_point == "vsn.envs:ObjectNavVectorEnv"
        assert spec.kwargs["testset"] == testset
    env = gym.make_vec("vsn/ObjectNav-Chair-v0", num_envs=2, vectorization_mode="vector_entry_point", size=(8, 8))
    assert isinstance(env, vsn.ObjectNavVectorEnv)


def test_check_env_passes():
    check_env(gym.make("vsn/ObjectNav-Chair-v0", size=(32, 32)).unwrapped, skip_render_check=False)
    check_env(gym.make("vsn/ObjectNav-Multi-v0", size=(32, 32), stop="action").unwrapped)


def test_spaces_are_habitats_rgb_and_objectgoal():
    env = vsn.ObjectNavEnv(size=(32, 24))
    goals = gym.spaces.Discrete(len(vsn.GOAL_CATEGORIES))
    assert env.observation_space == gym.spaces.Dict({"rgb": gym.spaces.Box(0, 255, (24, 32, 3), np.uint8),
                                                     "objectgoal": goals})
    assert env.action_space == gym.spaces.Discrete(5)
    assert vsn.ObjectNavEnv(stop="action").action_space == gym.spaces.Discrete(6)
    obs, info = env.reset(options={"episode": 0})
    assert obs["rgb"].shape == (24, 32, 3) and obs["rgb"].dtype == np.uint8
    assert vsn.GOAL_CATEGORIES[obs["objectgoal"]] == info["category"] == "chair"
    assert env.max_steps == 500 and vsn.ObjectNavEnv().observation_space["rgb"].shape == (224, 224, 3)


def test_info_names_the_pose_and_hash_and_ends_with_habitats_measures():
    env = vsn.ObjectNavEnv(size=(16, 16), max_steps=4)
    _, info = env.reset(options={"episode": 3})
    assert set(info) == {"step", "x", "z", "yaw", "pitch", "distance_to_goal", "collided", "success",
                         "state_hash", "episode", "category"}
    assert info["episode"] == 3 and info["step"] == 0 and len(info["state_hash"]) == 64
    for _ in range(4):
        _, reward, terminated, truncated, info = env.step(1)
        assert type(reward) is float and type(terminated) is bool
    assert truncated and not terminated and info["step"] == 4
    assert {"spl", "soft_spl", "spl_oracle", "oracle_success", "path_length", "geodesic", "episode_reward"} <= set(info)
    with pytest.raises(RuntimeError, match="ended at step 4"):
        env.step(0)


def test_stop_ends_an_episode_as_terminated():
    env = vsn.ObjectNavEnv(size=(16, 16), stop="action")
    env.reset(options={"episode": 0})
    _, _, terminated, truncated, info = env.step(0)
    assert terminated and not truncated and info["step"] == 1


def test_same_seed_same_stream_and_streams_continue():
    def stream(seed):
        env = vsn.ObjectNavEnv(size=(16, 16))
        return [env.reset(seed=seed if k == 0 else None)[1]["state_hash"] for k in range(3)]

    first = stream(4)
    assert first == stream(4) and len(set(first)) == 3 and stream(5) != first
    assert vsn.ObjectNavEnv(size=(16, 16)).reset(seed=4)[1]["episode"] == -1


def _actions(steps, n, actions=5, seed=0):
    return np.random.default_rng(seed).integers(0, actions, size=(steps, n))


def _same(a, b, path):
    """Asserts that two observations, infos or final observations are equal, arrays by value
    and dtype, dicts key by key."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), (path, sorted(set(a) ^ set(b)))
        for key in a:
            _same(a[key], b[key], f"{path}.{key}")
    elif isinstance(a, np.ndarray) and a.dtype == object:
        assert len(a) == len(b), path
        for i, (u, v) in enumerate(zip(a, b)):
            assert (u is None) == (v is None), (path, i)
            if u is not None:
                _same(u, v, f"{path}[{i}]")
    else:
        a, b = np.asarray(a), np.asarray(b)
        assert a.dtype == b.dtype, (path, a.dtype, b.dtype)
        assert np.array_equal(a, b), (path, a, b)


def _play(env, actions, seed=3):
    out = [env.reset(seed=seed)]
    for a in actions:
        out.append(env.step(a))
        if env.metadata["autoreset_mode"] == AutoresetMode.DISABLED:
            ended = out[-1][2] | out[-1][3]
            if ended.any():
                out.append(env.reset(options={"reset_mask": ended.copy()}))
    return out


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_the_vector_env_equals_a_sync_vector_env_of_the_single_env(mode):
    # 200 random steps of 4 envs, each ending (and reset) many times at a 12-step limit; the
    # seeds play the streams of fresh houses.
    mine = vsn.ObjectNavVectorEnv(4, autoreset_mode=mode, **SMALL)
    theirs = SyncVectorEnv([lambda: vsn.ObjectNavEnv(**SMALL) for _ in range(4)], autoreset_mode=mode)
    assert mine.observation_space == theirs.observation_space
    assert mine.action_space == theirs.action_space
    played = 0
    for k, (m, t) in enumerate(zip(_play(mine, _actions(200, 4)), _play(theirs, _actions(200, 4)), strict=True)):
        assert len(m) == len(t)
        for i, (x, y) in enumerate(zip(m, t)):
            _same(x, y, f"call {k} item {i}")
        played += 1
    assert played > 200


def test_vector_test_episodes_by_option_and_thread_counts_agree():
    runs = []
    for threads in (1, 2):
        env = vsn.ObjectNavVectorEnv(6, threads=threads, **SMALL)
        obs, info = env.reset(options={"episode": 2})
        assert list(info["episode"]) == [2] * 6
        runs.append([(obs, info)] + [env.step(a) for a in _actions(30, 6, seed=1)])
    for k, (a, b) in enumerate(zip(*runs)):
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"step {k} item {i}")


def _recorded_actions(run):
    """Every episode's actions (step 1 on) of a run, from its Parquet steps tables."""
    table = pq.read_table(run / "steps")
    episodes = {}
    for ep, action in zip(table.column("episode_index").to_pylist(), table.column("action").to_pylist()):
        if action is not None:
            episodes.setdefault(ep, []).append(action)
    return episodes


@pytest.fixture(scope="module")
def cli_house_run(vsn_bin, tmp_path_factory):
    run = tmp_path_factory.mktemp("house-cli") / "random"
    out = run_cli(vsn_bin, "eval", "--testset", "house-chair", "--agent", "random", "--seed", "5", "--max-steps",
                  "25", "--observe", "16x16", "--json", "--per-episode", "--out", run)
    return run, json.loads(out.stdout)


def test_evaluate_with_the_cli_agents_actions_gives_the_cli_row_and_hashes(cli_house_run):
    run, cli = cli_house_run
    actions = _recorded_actions(run)

    def replayer(obs, first):
        replayer.t = np.where(first, 0, replayer.t + 1) if hasattr(replayer, "t") else np.zeros(len(first), int)
        assert set(obs) == {"rgb", "objectgoal"} and obs["rgb"].shape[1:] == (16, 16, 3)
        return np.array([actions[i][min(t, len(actions[i]) - 1)] for i, t in enumerate(replayer.t)])

    row = vsn.evaluate(replayer, "house-chair", seed=5, size=(16, 16), max_steps=25, name="replayer", version="1",
                       per_episode=True)
    assert row["agent"] == "external replayer 1"
    assert row["fingerprint"] == cli["fingerprint"] == vsn.testset_fingerprint("house-chair")
    for key in ("success", "spe", "reward", "spl", "soft_spl", "spl_oracle", "dtg", "collisions", "episodes"):
        assert row[key] == cli[key], key
    assert [e["episode_hash"] for e in row["per_episode"]] == [e["episode_hash"] for e in cli["per_episode"]]
    # The single env's chained hash at each episode's end is the same episode hash.
    env = vsn.ObjectNavEnv(size=(16, 16), max_steps=25)
    for k in (0, 7):
        _, info = env.reset(options={"episode": k})
        for a in actions[k]:
            *_, info = env.step(a)
        assert info["state_hash"] == cli["per_episode"][k]["episode_hash"]


def _seeking_policy(obs, first):
    """A deterministic 'policy' from the pixels and the goal, with probabilities and values."""
    rgb = obs["rgb"].astype(np.float32)
    logits = np.stack([rgb[..., c % 3].mean(axis=(1, 2)) / 40 for c in range(5)], axis=1)
    logits[:, 0] += 0.5 + obs["objectgoal"]
    probs = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
    return np.argmax(probs, axis=1), probs, probs[:, 0] - 0.5


@pytest.fixture(scope="module")
def python_house_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("house-py") / "run"
    manifest = vsn.record(_seeking_policy, run, "house-chair", name="seeker", version="0.2", episodes=5,
                          images=True, size=(16, 16), max_steps=20, seed=1)
    return run, manifest


def test_a_python_house_run_verifies_replays_and_reports(vsn_bin, python_house_run, tmp_path):
    run, manifest = python_house_run
    assert manifest["task"] == "house" and manifest["config"]["agent"] == "external"
    assert manifest["config"]["external"] == {"name": "seeker", "version": "0.2"}
    assert manifest["completed_episodes"] == 5 and manifest["content_hash"] and manifest["manifest_sha256"]
    run_cli(vsn_bin, "verify", run)
    out = run_cli(vsn_bin, "replay", run).stdout
    assert "actions from the record" in out and "all match" in out
    assert "5 same, 0 differ" in run_cli(vsn_bin, "replay", run, "--diff", run).stdout
    run_cli(vsn_bin, "report", run, "--out", tmp_path / "report")
    assert "external seeker 0.2" in (tmp_path / "report" / "index.html").read_text()
    table = pq.read_table(run / "steps")
    probs = [p for p in table.column("policy.probs").to_pylist() if p is not None]
    assert len(probs) == table.num_rows - 5 and all(len(p) == 5 and abs(sum(p) - 1) < 1e-5 for p in probs)
    again = vsn.record(_seeking_policy, tmp_path / "again", "house-chair", name="seeker", version="0.2",
                       episodes=5, images=True, size=(16, 16), max_steps=20, seed=1, threads=1)
    assert again["content_hash"] == manifest["content_hash"]


def test_a_house_stream_from_python(vsn_bin, tmp_path):
    run = tmp_path / "stream"
    manifest = vsn.record(lambda obs: np.zeros(len(obs["rgb"]), dtype=int), run, "house-chair", stream=True,
                          episodes=3, name="fwd", version="1", size=(16, 16), max_steps=10, seed=4)
    assert manifest["config"]["stream"] is True
    run_cli(vsn_bin, "verify", run)
    assert "all match" in run_cli(vsn_bin, "replay", run).stdout


@pytest.mark.parametrize(
    "call, kind, message",
    [
        (lambda: vsn.ObjectNavEnv("house-nope"), ValueError, "house-nope"),
        (lambda: vsn.ObjectNavEnv(stop="maybe"), ValueError, "maybe"),
        (lambda: vsn.ObjectNavEnv("paper-s3"), ValueError, "a maze test set"),
        (lambda: vsn.MazeEnv("house-chair"), ValueError, "a house test set"),
        (lambda: vsn.evaluate(lambda o: 0, "house-chair", reward="sparse"), ValueError,
         "'reward' is not a setting of the house task"),
        (lambda: vsn.ObjectNavVectorEnv(0), ValueError, "num_envs 0"),
    ],
)
def test_bad_settings_are_one_line_errors(call, kind, message):
    with pytest.raises(kind, match=message) as e:
        call()
    assert "\n" not in str(e.value)


def test_bad_actions_options_and_answers_are_one_line_errors(tmp_path):
    env = vsn.ObjectNavEnv(size=(16, 16))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    cases = [
        (lambda: env.step(5), "out of range"),
        (lambda: env.step(1.0), "not an integer"),
        (lambda: env.reset(options={"maze": 1}), "unknown reset option 'maze'"),
        (lambda: env.reset(options={"episode": 10**6}), "out of range"),
        (lambda: vsn.evaluate(lambda o: np.full(len(o["rgb"]), 5), "house-chair", size=(8, 8), max_steps=2),
         "action 5 is out of range"),
        (lambda: vsn.evaluate(lambda o: (np.zeros(len(o["rgb"]), int), np.ones((len(o["rgb"]), 3))),
                              "house-chair", size=(8, 8), max_steps=2), r"probs of shape \(\d+, 3\) \(accepted"),
        (lambda: vsn.evaluate(lambda o: (np.zeros(len(o["rgb"]), int), np.full((len(o["rgb"]), 5), np.nan)),
                              "house-chair", size=(8, 8), max_steps=2), "not all finite"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError, match=message) as e:
            call()
        assert "\n" not in str(e.value)
    vsn.record(lambda o: np.zeros(len(o["rgb"]), int), tmp_path / "r", "house-chair", name="a", version="1",
               episodes=1, size=(8, 8), max_steps=2)
    with pytest.raises(ValueError, match="already holds a run"):
        vsn.record(lambda o: np.zeros(len(o["rgb"]), int), tmp_path / "r", "house-chair", name="a", version="1",
                   episodes=1, size=(8, 8), max_steps=2)
