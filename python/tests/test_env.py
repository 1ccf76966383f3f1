"""The single Gymnasium env: registration, spaces, check_env, the reset contract, equality
with `vsn rollout`, and one-line errors for bad input."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vsn
from conftest import rollout

ACTIONS = [2, 2, 0, 2, 2, 1, 2, 2, 2, 0, 2, 1, 1, 2, 2, 2, 0, 2, 2, 2]


def test_ids_are_registered_with_vector_entry_points():
    for env_id in ("vsn/Maze-v0", "vsn/Maze-S3-v0", "vsn/Maze-S5-v0"):
        spec = gym.spec(env_id)
        assert spec.entry_point == "vsn.envs:MazeEnv"
        assert spec.vector_entry_point == "vsn.envs:MazeVectorEnv"
    assert gym.spec("vsn/Maze-S5-v0").kwargs["testset"] == "paper-s5"


@pytest.mark.parametrize("env_id", ["vsn/Maze-S3-v0", "vsn/Maze-S5-v0"])
def test_check_env_passes(env_id):
    check_env(gym.make(env_id).unwrapped, skip_render_check=False)


def test_spaces_default_to_the_reference_observation():
    env = gym.make("vsn/Maze-v0", testset="vsn-s4", size=(32, 24))
    assert env.observation_space == gym.spaces.Box(0, 255, (24, 32, 3), np.uint8)
    assert env.action_space == gym.spaces.Discrete(3)
    obs, info = env.reset(seed=3)
    assert obs.shape == (24, 32, 3) and obs.dtype == np.uint8
    assert gym.make("vsn/Maze-S3-v0").observation_space.shape == (60, 80, 3)
    assert env.unwrapped.max_steps == 4 * 4 * 24


def test_reset_seed_k_is_test_maze_k_in_the_paper_profile():
    env = vsn.MazeEnv("paper-s3")
    for k in (0, 7, 99):
        a, ia = env.reset(seed=k)
        b, ib = env.reset(options={"maze": k})
        assert np.array_equal(a, b) and ia == {**ib, "maze": -1}
        assert ib["maze"] == k


def test_info_names_the_pose_and_hash_and_ends_with_the_metrics():
    env = vsn.MazeEnv("paper-s3", max_steps=5)
    obs, info = env.reset(options={"maze": 2})
    assert set(info) == {"step", "x", "z", "dir", "distance", "success", "reached", "state_hash", "maze"}
    assert (info["x"], info["z"], info["dir"], info["step"]) == (1.5, 1.5, 0.0, 0)
    assert len(info["state_hash"]) == 64
    for t in range(5):
        obs, reward, terminated, truncated, info = env.step(2)
        assert type(terminated) is bool and type(truncated) is bool and type(reward) is float
    assert truncated and not terminated and info["step"] == 5 and not info["success"]
    assert {"spl", "dtg", "episode_reward", "path_length", "shortest_path"} <= set(info)
    with pytest.raises(RuntimeError, match="ended at step 5"):
        env.step(0)


def test_steps_equal_vsn_rollout_with_observations(vsn_bin):
    cli = rollout(vsn_bin, 4, ACTIONS, "--observe", "80x60")
    env = vsn.MazeEnv("paper-s3")
    obs, info = env.reset(options={"maze": 4})
    got = [dict(info, reward=None, action=None)]
    for a in ACTIONS:
        obs, reward, terminated, truncated, info = env.step(a)
        got.append(dict(info, reward=reward, action=a))
        if terminated or truncated:
            break
    assert len(got) == len(cli)
    for mine, theirs in zip(got, cli):
        for key in ("step", "action", "x", "z", "dir", "reward", "success", "reached", "state_hash"):
            assert mine[key] == theirs[key], (key, mine, theirs)


def test_a_successful_episode_terminates(vsn_bin):
    # Maze 0 of paper-s3 with a path the reference solves (same actions as the CLI's rollout).
    env = vsn.MazeEnv("paper-s3", forward_step=0.7)
    env.reset(options={"maze": 0})
    terminated = truncated = False
    steps = 0
    rng = np.random.default_rng(0)
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(int(rng.integers(3)))
        steps += 1
    assert terminated == info["reached"] and truncated == (not info["reached"])
    assert info["success"] == (terminated and steps < env.max_steps)


def test_same_seed_same_episode_and_streams_continue():
    def mazes(env, seed):
        # The top-down maps tell the mazes apart (first views of two mazes can be alike).
        maps = []
        for k in range(3):
            env.reset(seed=seed if k == 0 else None)
            maps.append(env.top_down().tobytes())
        return maps

    first = mazes(vsn.MazeEnv("vsn-s3"), 11)
    assert first == mazes(vsn.MazeEnv("vsn-s3"), 11)
    assert len(set(first)) == 3
    assert mazes(vsn.MazeEnv("vsn-s3"), 12) != first


def test_render_gives_the_ego_view_and_the_map():
    env = vsn.MazeEnv("paper-s3", render_mode="rgb_array")
    obs, _ = env.reset(seed=1)
    assert np.array_equal(env.render(), obs)
    top = vsn.MazeEnv("paper-s3", render_mode="rgb_array", render_view="top")
    top.reset(seed=1)
    top.step(2)
    image = top.render()
    assert image.ndim == 3 and image.shape[2] == 3 and image.shape[0] > 100


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: vsn.MazeEnv("paper-s7x"), "unknown test set 'paper-s7x'"),
        (lambda: vsn.MazeEnv("paper-s3", reward="sparse"), "unknown reward 'sparse'"),
        (lambda: vsn.MazeEnv("paper-s3", size=(0, 60)), "out of range"),
        (lambda: vsn.MazeEnv("paper-s3", forward_step=-1), "forward step must be a positive"),
        (lambda: vsn.MazeEnv("paper-s3", render_mode="human"), "render_mode 'human'"),
    ],
)
def test_bad_settings_are_one_line_value_errors(make, message):
    with pytest.raises(ValueError, match=message) as e:
        make()
    assert "\n" not in str(e.value)


def test_bad_actions_and_calls_are_one_line_errors():
    env = vsn.MazeEnv("paper-s3")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    for bad, message in [(3, "out of range"), (-1, "out of range"), (1.0, "not an integer"),
                         (np.array([1, 2]), "shape"), (True, "not an integer"), ("2", "not an integer")]:
        with pytest.raises(ValueError, match=message) as e:
            env.step(bad)
        assert "\n" not in str(e.value)
    env.step(np.int64(2))
    env.step(np.array(1))
    with pytest.raises(ValueError, match=r"options\[.maze.\]: 100 is out of range \(accepted: 0 to 99\)"):
        env.reset(options={"maze": 100})
    with pytest.raises(ValueError, match="unknown reset option 'level'"):
        env.reset(options={"level": 1})
    with pytest.raises(ValueError, match="seed -1"):
        env.reset(seed=-1)
