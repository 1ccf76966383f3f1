"""The same limits and messages in Python as in the CLI: threads, step limits, reset options and
actions are checked once, in the Rust core, and named by their keyword with the accepted range."""

import time

import gymnasium as gym
import numpy as np
import pytest

import vsn


def _raises_at_once(call, message):
    start = time.monotonic()
    with pytest.raises(ValueError, match=message) as e:
        call()
    assert time.monotonic() - start < 5, "refused before any work"
    assert "\n" not in str(e.value)
    return str(e.value)


THREADS = r"threads: 100000 is out of range \(accepted: 0 for all cores, or 1 to 512\)"


@pytest.mark.parametrize(
    "call",
    [
        lambda: gym.make_vec("vsn/Maze-S3-v0", num_envs=2, vectorization_mode="vector_entry_point", threads=100000),
        lambda: vsn.ObjectNavVectorEnv(num_envs=2, size=(8, 8), threads=100000),
        lambda: vsn.evaluate(lambda obs: np.zeros(len(obs), int), "paper-s3", threads=100000),
        lambda: vsn.evaluate(lambda obs: np.zeros(len(obs), int), "paper-s3", threads=-1),
    ],
)
def test_a_thread_count_out_of_range_is_refused_at_once(call):
    message = _raises_at_once(call, r"threads: -?\d+ is out of range \(accepted: 0 for all cores, or 1 to 512\)")
    assert message.startswith("threads: ")


def test_the_same_thread_limit_as_the_cli(vsn_bin):
    import subprocess

    cli = subprocess.run([str(vsn_bin), "eval", "--threads", "100000"], capture_output=True, text=True)
    assert cli.returncode == 2
    assert cli.stderr.strip().endswith("--threads: 100000 is out of range (accepted: 0 for all cores, or 1 to 512)")
    _raises_at_once(lambda: vsn.evaluate(lambda obs: np.zeros(len(obs), int), threads=100000), THREADS)


@pytest.mark.parametrize("make", [lambda **k: vsn.MazeEnv("paper-s3", **k), lambda **k: vsn.ObjectNavEnv(size=(8, 8), **k)])
@pytest.mark.parametrize("value", [0, -5, 100001])
def test_a_step_limit_out_of_range_is_refused_by_its_keyword(make, value):
    _raises_at_once(lambda: make(max_steps=value), rf"max_steps: {value} is out of range \(accepted: 1 to 100000\)")


def test_a_step_limit_of_zero_is_not_the_default():
    with pytest.raises(ValueError, match="max_steps: 0"):
        gym.make("vsn/Maze-S3-v0", max_steps=0)
    assert vsn.MazeEnv("paper-s3", max_steps=7).max_steps == 7


@pytest.mark.parametrize("index", [-1, 100, 1000])
def test_a_test_maze_out_of_range_names_the_accepted_range(index):
    env = vsn.MazeEnv("paper-s3")
    _raises_at_once(lambda: env.reset(options={"maze": index}),
                    rf"options\['maze'\]: {index} is out of range \(accepted: 0 to 99\)")
    vec = vsn.MazeVectorEnv(num_envs=2)
    _raises_at_once(lambda: vec.reset(options={"maze": index}),
                    rf"options\['maze'\]: {index} is out of range \(accepted: 0 to 99\)")


def test_a_house_episode_out_of_range_names_the_accepted_range():
    env = vsn.ObjectNavEnv(size=(8, 8))
    _raises_at_once(lambda: env.reset(options={"episode": -1}), r"options\['episode'\]: -1 is out of range \(accepted: 0 to \d+\)")


def test_each_task_lists_its_own_actions():
    house = vsn.ObjectNavEnv(size=(8, 8))
    house.reset(seed=0)
    message = _raises_at_once(lambda: house.step(5), "action 5 is out of range")
    assert "0 = move_forward, 1 = turn_left, 2 = turn_right, 3 = look_up, 4 = look_down" in message
    assert "turn_left, 1 = turn_right" not in message
    stop = vsn.ObjectNavEnv(size=(8, 8), stop="action")
    stop.reset(seed=0)
    assert "0 = stop, 1 = move_forward" in _raises_at_once(lambda: stop.step(6), "action 6 is out of range")
    maze = vsn.MazeEnv("paper-s3")
    maze.reset(seed=0)
    assert "0 = turn_left, 1 = turn_right, 2 = move_forward" in _raises_at_once(lambda: maze.step(3), "action 3")
    vec = vsn.ObjectNavVectorEnv(num_envs=2, size=(8, 8))
    vec.reset(seed=0)
    assert "4 = look_down" in _raises_at_once(lambda: vec.step(np.array([0, 5])), "action 5 is out of range")


def test_evaluate_returns_the_table_row_and_episodes_only_when_asked():
    policy = lambda obs: np.full(len(obs), 2)  # noqa: E731
    row = vsn.evaluate(policy, "paper-s3", max_steps=3)
    assert "per_episode" not in row and row["episodes"] == 100 and row["spl_shown"] == "spl"
    full = vsn.evaluate(policy, "paper-s3", max_steps=3, per_episode=True)
    assert len(full["per_episode"]) == 100
    assert {k: v for k, v in full.items() if k != "per_episode"} == row


def test_a_house_row_names_the_spl_its_stop_rule_reports():
    policy = lambda obs: np.zeros(len(obs["rgb"]), int)  # noqa: E731
    oracle = vsn.evaluate(policy, "house-chair", size=(8, 8), max_steps=2)
    assert oracle["spl_shown"] == "spl_oracle" and oracle["spl"]["mean"] == 0.0
    stop = vsn.evaluate(policy, "house-chair", size=(8, 8), max_steps=2, stop="action")
    assert stop["spl_shown"] == "spl"
