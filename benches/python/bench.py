"""The Python package's speed, in rounds on this machine: the Rust-stepped vector env
(`vsn.MazeVectorEnv`, 80x60 frames, random actions) and the single Gymnasium env, against
`vsn bench`'s env step with a frame (`render_80x60_steps_per_s`, one thread); the house vector
env (`vsn.ObjectNavVectorEnv`, 224x224, 8 envs on the streams of seeds 0 to 7, one thread)
against the same vector env stepped natively (`house_vector_env_224x224_steps_per_s_1_thread`)
and the native single house env (`house_224x224_steps_per_s`); and Miniworld 2.1's
Gymnasium step (MiniWorld-MazeS3Fast-v0 at 80x60, per CPU-second: its llvmpipe renderer may use
several threads). Each round measures all of them back to back; the medians over rounds are the
figures. Run through benches/python/run.sh, which installs what this needs.
"""

import argparse
import json
import statistics
import subprocess
import sys
import time

from pathlib import Path

import gymnasium as gym
import numpy as np

import vsn

# Miniworld's side-by-side (same venv) times Miniworld; its random-action loop times vsn's envs too.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "miniworld"))
from side_by_side import miniworld_speed, random_steps  # noqa: E402


def vector_env(num_envs, threads, steps, seed=0):
    env = vsn.MazeVectorEnv(num_envs, testset="paper-s3", threads=threads, copy=False)
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).integers(0, 3, size=(steps, num_envs))
    for a in actions[:20]:  # warm up: first frames, caches
        env.step(a)
    cpu, wall = time.process_time(), time.perf_counter()
    for a in actions:
        env.step(a)
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    return {"steps_per_wall_s": num_envs * steps / wall, "steps_per_cpu_s": num_envs * steps / cpu}


def house_vector_env(steps, num_envs=8, seed=0):
    """The house vector env on one thread, as `vsn bench` steps it natively."""
    env = vsn.ObjectNavVectorEnv(num_envs, size=(224, 224), threads=1, copy=False)
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).integers(0, 5, size=(steps, num_envs))
    wall = time.perf_counter()
    for a in actions:
        env.step(a)
    return num_envs * steps / (time.perf_counter() - wall)


def vsn_bench(binary):
    out = subprocess.run(
        [binary, "bench", "--json", "--no-encoder", "--steps", "20000", "--render-steps", "3000",
         "--record-episodes", "1"],
        check=True, capture_output=True, text=True,
    ).stdout
    doc = json.loads(out)
    keys = ("render_80x60_steps_per_s", "house_vector_env_224x224_steps_per_s_1_thread", "house_224x224_steps_per_s")
    return {key: doc[key] for key in keys}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vsn", required=True, help="the vsn binary (release build)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--steps", type=int, default=300, help="vector steps per measurement")
    parser.add_argument("--no-miniworld", action="store_true", help="skip stepping Miniworld")
    parser.add_argument("--json", help="also write every round and the medians here")
    args = parser.parse_args()
    rounds = []
    for k in range(args.rounds):
        bench = vsn_bench(args.vsn)
        r = {
            "vsn_bench_80x60_steps_per_s": bench["render_80x60_steps_per_s"],
            "vsn_bench_house_vector_steps_per_s": bench["house_vector_env_224x224_steps_per_s_1_thread"],
            "vsn_bench_house_steps_per_s": bench["house_224x224_steps_per_s"],
            "house_vector_1_thread": house_vector_env(375),
            "vector_1_thread": vector_env(args.num_envs, 1, args.steps),
            "vector_2_threads": vector_env(args.num_envs, 2, args.steps),
            "single_env": random_steps(gym.make("vsn/Maze-S3-v0"), args.steps * 8),
        }
        if not args.no_miniworld:
            r["miniworld"] = miniworld_speed(80, 60, 1000)
        r["vector_vs_bench"] = r["vector_1_thread"]["steps_per_wall_s"] / r["vsn_bench_80x60_steps_per_s"]
        r["house_vector_vs_bench"] = r["house_vector_1_thread"] / r["vsn_bench_house_vector_steps_per_s"]
        r["house_vector_vs_single_house_bench"] = r["house_vector_1_thread"] / r["vsn_bench_house_steps_per_s"]
        if "miniworld" in r:
            r["vector_vs_miniworld_per_cpu_s"] = r["vector_1_thread"]["steps_per_cpu_s"] / r["miniworld"]["steps_per_cpu_s"]
            r["single_vs_miniworld_per_cpu_s"] = r["single_env"]["steps_per_cpu_s"] / r["miniworld"]["steps_per_cpu_s"]
        rounds.append(r)
        line = (f"round {k + 1}: vsn bench {r['vsn_bench_80x60_steps_per_s']:,.0f} steps/s; vector env "
                f"{r['vector_1_thread']['steps_per_wall_s']:,.0f} (1 thread, {r['vector_vs_bench']:.2f}x bench), "
                f"{r['vector_2_threads']['steps_per_wall_s']:,.0f} (2 threads); single env {r['single_env']['steps_per_wall_s']:,.0f}; "
                f"house vector env {r['house_vector_1_thread']:,.0f} (1 thread, {r['house_vector_vs_bench']:.2f}x the native "
                f"{r['vsn_bench_house_vector_steps_per_s']:,.0f}, {r['house_vector_vs_single_house_bench']:.2f}x the single house env's "
                f"{r['vsn_bench_house_steps_per_s']:,.0f})")
        if "miniworld" in r:
            line += (f"; Miniworld {r['miniworld']['steps_per_cpu_s']:,.0f} per CPU-s -> vector "
                     f"{r['vector_vs_miniworld_per_cpu_s']:.1f}x, single {r['single_vs_miniworld_per_cpu_s']:.1f}x")
        print(line, flush=True)
    keys = ["vector_vs_bench", "house_vector_vs_bench", "house_vector_vs_single_house_bench"] + (["vector_vs_miniworld_per_cpu_s", "single_vs_miniworld_per_cpu_s"] if not args.no_miniworld else [])
    medians = {key: statistics.median(r[key] for r in rounds) for key in keys}
    print("medians: " + ", ".join(f"{k} {v:.2f}" for k, v in medians.items()))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rounds": rounds, "medians": medians}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
