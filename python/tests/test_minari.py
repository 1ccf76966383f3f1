"""`vsn export minari` read by Minari itself: the datasets of a maze run, a house run and a
stream of each load with `minari.MinariDataset` and `minari.load_dataset`, their episodes hold
the run's own Parquet rows (observation t is step t's stored image, the action taken there and
what it led to, the info at t), and the env `recover_environment()` makes replays them: each
episode's reset (its options, or a stream's seed) and stored actions give back the stored
observations, rewards, terminations, truncations and infos, bit for bit."""

import io
import warnings

import gymnasium as gym
import minari
import numpy as np
import pyarrow.parquet as pq
import pytest
from PIL import Image

import vsn
from conftest import run_cli

# Observations of 32x32 pixels or more are what Minari calls images (it would JPEG them by
# default): these exercise the lossless path, `jpeg_encoding` false.
RUNS = {
    "maze-v0": ["--testset", "paper-s3", "--episodes", "3", "--max-steps", "20", "--observe", "40x32"],
    "house-v0": ["--testset", "house-chair", "--agent", "follower", "--stop", "action", "--episodes", "2",
                 "--max-steps", "30", "--observe", "32x32"],
    "maze-stream-v0": ["--mazes", "vsn-s3", "--seed", "7", "--episodes", "2", "--max-steps", "12",
                       "--observe", "40x32"],
    "house-stream-v0": ["--mazes", "house-chair", "--seed", "5", "--episodes", "2",
                        "--max-steps", "10", "--observe", "32x32"],
}


@pytest.fixture(scope="module")
def datasets(vsn_bin, tmp_path_factory):
    """{dataset id: (run folder, dataset folder)}, all in one MINARI_DATASETS_PATH."""
    root = tmp_path_factory.mktemp("minari")
    done = {}
    for name, flags in RUNS.items():
        run, out = root / "runs" / name, root / "datasets" / name
        run_cli(vsn_bin, "record", *flags, "--images", "--out", run)
        said = run_cli(vsn_bin, "export", "minari", run, out).stdout
        assert said.startswith(f"wrote Minari dataset {out} (id {name}, parquet data"), said
        done[name] = (run, out)
    return done


def _steps(run, k):
    """Episode k's rows of a run's steps tables (a file per episode, or a stream's parts), as
    Python lists by column."""
    table = pq.read_table(run / "steps", filters=[("episode_index", "==", k)])
    assert table.num_rows > 0, f"episode {k} is in the run"
    return table.to_pydict()


def _rgb(obs):
    """The image of an observation (or of a batch of them, or of a space): a house's is a dict."""
    return obs["rgb"] if isinstance(obs, (dict, gym.spaces.Dict)) else obs


def _frame(obs, t):
    return obs["rgb"][t] if isinstance(obs, dict) else obs[t]


def test_minari_lists_and_loads_the_datasets_by_id(datasets, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(next(iter(datasets.values()))[1].parent))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # Minari only warns of a misconfigured dataset, and skips it
        listed = minari.list_local_datasets()
    assert sorted(listed) == sorted(datasets)
    for name in datasets:
        dataset = minari.load_dataset(name)
        assert dataset.id == name and dataset.minari_version == "0.5.4"
        assert listed[name]["data_format"] == "parquet" and listed[name]["jpeg_encoding"] is False


@pytest.mark.parametrize("name", list(RUNS))
def test_episodes_hold_the_run_s_rows(datasets, name):
    run, out = datasets[name]
    dataset = minari.MinariDataset(out / "data")
    house = name.startswith("house")
    episodes = pq.read_table(run / "episodes").to_pydict()
    assert dataset.total_episodes == len(episodes["episode_index"])
    assert dataset.total_steps == sum(episodes["length"])
    assert dataset.action_space.n == (6 if name == "house-v0" else 5 if house else 3)
    shape = (32, 32, 3) if house else (32, 40, 3)
    assert _rgb(dataset.observation_space).shape == shape
    seen = 0
    for ep in dataset.iterate_episodes():
        steps = _steps(run, ep.id)
        n = len(steps["frame_index"]) - 1
        assert n == episodes["length"][ep.id] and len(ep) == n
        assert _rgb(ep.observations).shape == (n + 1, *shape) and _rgb(ep.observations).dtype == np.uint8
        for t, png in enumerate(steps["observation.image"]):
            stored = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
            assert np.array_equal(_frame(ep.observations, t), stored), f"episode {ep.id} observation {t}"
        if house:
            goal = vsn.GOAL_CATEGORIES.index(episodes["category"][ep.id])
            assert (ep.observations["objectgoal"] == goal).all()
        assert ep.actions.tolist() == steps["action"][1:], f"episode {ep.id}: the action taken at t"
        assert ep.rewards.tolist() == steps["next.reward"][1:], f"episode {ep.id}: what it led to"
        done = steps["next.done"][1:]
        assert (ep.terminations | ep.truncations).tolist() == done and not (ep.terminations & ep.truncations).any()
        assert done[-1] and not any(done[:-1])
        if not house:
            # A maze terminates at the box, is truncated at the step limit.
            assert ep.terminations[-1] == steps["next.reached"][-1]
        assert ep.infos["state_hash"].tolist() == [h.hex() for h in steps["state_hash"]]
        assert ep.infos["x"].tolist() == steps["pose.x"] and ep.infos["z"].tolist() == steps["pose.z"]
        assert ep.infos["step"].tolist() == steps["frame_index"]
        seen += 1
    assert seen == dataset.total_episodes


def _reset_args(dataset, metadata, first):
    """How episode `metadata` is reset: its options (a test set's), its seed (a stream's first),
    or nothing (a stream's next)."""
    if "options" in metadata:
        return {"options": metadata["options"]}
    if "seed" in metadata:
        assert first, "only a stream's first episode names the seed"
        return {"seed": metadata["seed"]}
    assert not first
    return {}


@pytest.mark.parametrize("name", list(RUNS))
def test_the_recovered_env_replays_every_episode_bit_for_bit(datasets, name):
    _, out = datasets[name]
    dataset = minari.MinariDataset(out / "data")
    env = dataset.recover_environment()
    assert env.spec.id == ("vsn/ObjectNav-v0" if name.startswith("house") else "vsn/Maze-v0")
    assert env.observation_space == dataset.observation_space and env.action_space == dataset.action_space
    metadata = list(dataset.storage.get_episode_metadata(dataset.episode_indices))
    for k, (ep, meta) in enumerate(zip(dataset.iterate_episodes(), metadata)):
        obs, info = env.reset(**_reset_args(dataset, meta, k == 0))
        assert set(info) == set(ep.infos), "the dataset's infos are the env's per-step info"
        assert np.array_equal(_rgb(obs), _frame(ep.observations, 0)), f"episode {ep.id}: the reset's observation"
        assert all(info[key] == ep.infos[key][0] for key in info), f"episode {ep.id}: the reset's info"
        for t, action in enumerate(ep.actions):
            obs, reward, terminated, truncated, info = env.step(action)
            where = f"episode {ep.id} step {t + 1}"
            assert np.array_equal(_rgb(obs), _frame(ep.observations, t + 1)), f"{where}: observation"
            if isinstance(obs, dict):
                assert obs["objectgoal"] == ep.observations["objectgoal"][t + 1]
            assert reward == ep.rewards[t], f"{where}: reward"
            assert (terminated, truncated) == (ep.terminations[t], ep.truncations[t]), f"{where}: ending"
            assert all(info[key] == ep.infos[key][t + 1] for key in ep.infos), f"{where}: info"
        assert terminated or truncated, f"episode {ep.id} ends where the env ends it"
        assert info["episode_reward"] == pytest.approx(float(ep.rewards.sum()))


def test_the_follower_s_stop_terminates_and_the_step_limit_truncates(datasets):
    """Both endings occur in these runs, so the replay above compares each of them."""
    endings = set()
    for name in datasets:
        for ep in minari.MinariDataset(datasets[name][1] / "data").iterate_episodes():
            endings.add("terminated" if ep.terminations[-1] else "truncated")
    assert endings == {"terminated", "truncated"}
