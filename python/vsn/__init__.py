"""vsn: the maze benchmark of "Towards Clear Evaluation of Robotic Visual Semantic Navigation",
stepped in Rust, seeded, hashed and replayable, as Gymnasium environments.

Importing the package registers ``vsn/Maze-v0`` (any test set: ``testset="vsn-s4"``),
``vsn/Maze-S3-v0`` and ``vsn/Maze-S5-v0`` (the paper's two), each with a Rust-stepped vector
env as its ``vector_entry_point``. ``vsn.evaluate`` plays a policy on a test set and returns the
paper's table row; ``vsn.record`` records its episodes as a run that ``vsn verify`` and
``vsn replay`` check.
"""

import gymnasium

from ._core import __version__, testset_fingerprint
from .envs import MazeEnv, MazeVectorEnv
from .evaluation import evaluate, record

__all__ = ["MazeEnv", "MazeVectorEnv", "evaluate", "record", "testset_fingerprint", "__version__"]

#: The registered ids and the test set each plays by default.
ENV_IDS = {"vsn/Maze-v0": "paper-s3", "vsn/Maze-S3-v0": "paper-s3", "vsn/Maze-S5-v0": "paper-s5"}

for _id, _testset in ENV_IDS.items():
    if _id not in gymnasium.registry:
        # No max_episode_steps: the env truncates at its own step limit (`max_steps`), so
        # gymnasium adds no TimeLimit that could disagree with it.
        gymnasium.register(
            id=_id,
            entry_point="vsn.envs:MazeEnv",
            vector_entry_point="vsn.envs:MazeVectorEnv",
            kwargs={"testset": _testset},
        )
