"""Checks a LeRobot v3.0 dataset's layout with pyarrow (used by tests/lerobot.rs): info.json,
stats.json, tasks.parquet, the episodes metadata and the data files agree with each other and
with the v3.0 conventions (contiguous indices, timestamp = frame_index / fps, PNG images).
Prints a JSON summary; exits 1 with the first problem.

Usage: python3 tools/check_lerobot.py DATASET
"""

import json
import os
import sys

import pyarrow.parquet as pq


def fail(message):
    print(message)
    sys.exit(1)


def main():
    root = sys.argv[1]
    info = json.load(open(os.path.join(root, "meta/info.json")))
    stats = json.load(open(os.path.join(root, "meta/stats.json")))
    if info["codebase_version"] != "v3.0":
        fail(f"codebase_version {info['codebase_version']}")
    tasks = pq.read_table(os.path.join(root, "meta/tasks.parquet")).to_pylist()
    if len(tasks) != info["total_tasks"]:
        fail("tasks.parquet does not hold total_tasks tasks")
    episodes = pq.read_table(os.path.join(root, "meta/episodes/chunk-000/file-000.parquet")).to_pylist()
    if len(episodes) != info["total_episodes"]:
        fail("episodes metadata does not hold total_episodes rows")
    frames = []
    files = sorted({(e["data/chunk_index"], e["data/file_index"]) for e in episodes})
    for chunk, file in files:
        path = os.path.join(root, info["data_path"].format(chunk_index=chunk, file_index=file))
        table = pq.read_table(path)
        missing = set(info["features"]) - set(table.column_names)
        if missing:
            fail(f"{path} lacks features {sorted(missing)}")
        frames.extend(table.to_pylist())
    if len(frames) != info["total_frames"]:
        fail(f"{len(frames)} frames, info says {info['total_frames']}")
    for i, f in enumerate(frames):
        if f["index"] != i:
            fail(f"frame {i} has index {f['index']}")
        if abs(f["timestamp"] - f["frame_index"] / info["fps"]) > 1e-4:
            fail(f"frame {i}: timestamp {f['timestamp']} is not frame_index / fps")
        image = f.get("observation.images.ego")
        if "observation.images.ego" in info["features"] and not image["bytes"].startswith(b"\x89PNG"):
            fail(f"frame {i}: observation.images.ego is not PNG bytes")
        if len(f["observation.state"]) != info["features"]["observation.state"]["shape"][0]:
            fail(f"frame {i}: observation.state has the wrong shape")
    for e in episodes:
        span = frames[e["dataset_from_index"]:e["dataset_to_index"]]
        if len(span) != e["length"] or any(f["episode_index"] != e["episode_index"] for f in span):
            fail(f"episode {e['episode_index']}: its frames are not dataset_from_index..dataset_to_index")
        if [f["frame_index"] for f in span] != list(range(e["length"])):
            fail(f"episode {e['episode_index']}: frame_index is not 0..length")
    for name, feature in info["features"].items():
        if feature["dtype"] in ("float32", "int64", "image") and name not in ("task_index",) and name not in stats:
            if name not in ("next.done", "next.success"):
                fail(f"stats.json lacks {name}")
    print(json.dumps({"episodes": len(episodes), "frames": len(frames), "files": len(files),
                      "features": sorted(info["features"]), "actions": [f["action"] for f in frames[:5]]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
