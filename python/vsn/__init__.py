"""vsn: the benchmark of "Towards Clear Evaluation of Robotic Visual Semantic Navigation" —
the maze task and the house ObjectNav task — stepped in Rust, seeded, hashed and replayable, as
Gymnasium environments.

Importing the package registers ``vsn/Maze-v0`` (any maze test set: ``testset="vsn-s4"``),
``vsn/Maze-S3-v0`` and ``vsn/Maze-S5-v0`` (the paper's two), and ``vsn/ObjectNav-v0`` (any
house test set), ``vsn/ObjectNav-Chair-v0`` (find a chair: the paper's indoor task) and
``vsn/ObjectNav-Multi-v0`` (one of ``GOAL_CATEGORIES``) and ``vsn/ObjectNav-One-v0`` (a chair
from random starts in one house: the paper's one-scene protocol), each with a Rust-stepped vector env as
its ``vector_entry_point``. ``vsn.evaluate`` plays a policy on a test set of either task and
returns the paper's table row; ``vsn.record`` records its episodes as a run that ``vsn verify``
and ``vsn replay`` check.
"""

import gymnasium

from ._core import __version__, testset_fingerprint
from .envs import GOAL_CATEGORIES, MazeEnv, MazeVectorEnv, ObjectNavEnv, ObjectNavVectorEnv
from .evaluation import evaluate, record

__all__ = [
    "GOAL_CATEGORIES",
    "MazeEnv",
    "MazeVectorEnv",
    "ObjectNavEnv",
    "ObjectNavVectorEnv",
    "evaluate",
    "record",
    "testset_fingerprint",
    "__version__",
]

#: The registered ids: (the env class's name, the test set each plays by default).
ENV_IDS = {
    "vsn/Maze-v0": ("Maze", "paper-s3"),
    "vsn/Maze-S3-v0": ("Maze", "paper-s3"),
    "vsn/Maze-S5-v0": ("Maze", "paper-s5"),
    "vsn/ObjectNav-v0": ("ObjectNav", "house-chair"),
    "vsn/ObjectNav-Chair-v0": ("ObjectNav", "house-chair"),
    "vsn/ObjectNav-Multi-v0": ("ObjectNav", "house-multi"),
    "vsn/ObjectNav-One-v0": ("ObjectNav", "house-one"),
}

for _id, (_kind, _testset) in ENV_IDS.items():
    if _id not in gymnasium.registry:
        # No max_episode_steps: the env truncates at its own step limit (`max_steps`), so
        # gymnasium adds no TimeLimit that could disagree with it.
        gymnasium.register(
            id=_id,
            entry_point=f"vsn.envs:{_kind}Env",
            vector_entry_point=f"vsn.envs:{_kind}VectorEnv",
            kwargs={"testset": _testset},
        )
