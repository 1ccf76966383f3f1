"""vsn beside Miniworld 2.1, in one process run: speed per CPU-second and pixel difference.

Run through benches/miniworld/run.sh, which installs what this needs. Speed: Miniworld's
MiniWorld-MazeS3Fast-v0 with random actions (rendering on Mesa's llvmpipe through EGL, which may
use several threads: hence per CPU-second) against `vsn bench` on one thread, in rounds: each round
measures Miniworld and then vsn back to back, so a round's ratios compare the two under the same
load of a shared machine, and the medians over the rounds are the figures. Pixels: the same
paper-s3 mazes built in Miniworld from vsn's layouts (rooms, portals, the box and its yaw), the
same poses rendered by both, mean absolute difference over all pixels and channels.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import pyglet

pyglet.options["headless"] = True

import gymnasium as gym  # noqa: E402
import miniworld  # noqa: E402,F401
from miniworld.entity import Box  # noqa: E402
from miniworld.miniworld import MiniWorldEnv  # noqa: E402
from miniworld.params import DEFAULT_PARAMS  # noqa: E402
from PIL import Image  # noqa: E402

TEXTURES = os.path.join(os.path.dirname(miniworld.__file__), "textures")
PITCH = 3.25  # room size 3 + gap 0.25


def random_steps(env, steps, seed=0):
    """Steps a Gymnasium env with random actions (resetting ended episodes); steps per CPU-second
    and per second. benches/python/bench.py times vsn's Python envs with it too."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    cpu, wall = time.process_time(), time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    env.close()
    return {"steps_per_cpu_s": steps / cpu, "steps_per_wall_s": steps / wall}


def miniworld_speed(width, height, steps, seed=0):
    env = gym.make("MiniWorld-MazeS3Fast-v0", obs_width=width, obs_height=height)
    return random_steps(env, steps, seed)


def house_speed(vsn, steps, rounds):
    """MiniWorld-RoomObjects-v0 (a room with meshes) at 224x224 against `vsn house bench` (an
    indoor env step with a 224x224 frame, 1 thread), in rounds, back to back; medians."""
    rows = []
    for _ in range(rounds):
        env = gym.make("MiniWorld-RoomObjects-v0", obs_width=224, obs_height=224)
        mw = random_steps(env, steps)
        out = subprocess.run([vsn, "house", "bench", "--json", "--steps", "3000"], check=True, capture_output=True,
                             text=True).stdout
        v = json.loads(out)
        rows.append({"miniworld": mw["steps_per_cpu_s"], "miniworld_wall": mw["steps_per_wall_s"],
                     "vsn_env": v["house_224x224_steps_per_s"], "vsn_renderer": v["house_224x224_frames_per_s"]})
        rows[-1]["env_ratio"] = rows[-1]["vsn_env"] / rows[-1]["miniworld"]
    print("\nhouses: per CPU-second at 224x224 (Miniworld: RoomObjects-v0, random actions; vsn: house-chair, 1 thread)")
    print(f"{'round':<7}{'vsn env':>10}{'vsn renderer':>14}{'Miniworld':>11}{'env ratio':>11}")
    for i, v in enumerate(rows):
        print(f"{i + 1:<7}{v['vsn_env']:>10.0f}{v['vsn_renderer']:>14.0f}{v['miniworld']:>11.0f}{v['env_ratio']:>10.1f}x")
    median = {key: float(np.median([v[key] for v in rows])) for key in rows[0]}
    print(f"{'median':<7}{median['vsn_env']:>10.0f}{median['vsn_renderer']:>14.0f}{median['miniworld']:>11.0f}"
          f"{median['env_ratio']:>10.1f}x")
    return {"median": median, "rounds": rows}


def vsn_speed(vsn, render_steps):
    out = subprocess.run(
        [vsn, "bench", "--json", "--no-encoder", "--steps", "20000", "--render-steps", str(render_steps),
         "--record-episodes", "1"],
        check=True, capture_output=True, text=True,
    ).stdout
    return json.loads(out)


class LayoutMaze(MiniWorldEnv):
    """A Miniworld maze with a given layout and box, built the way `Maze._gen_world` builds one."""

    def __init__(self, rows, cols, edges, box, **kwargs):
        self.rows, self.cols, self.edges, self.box_pose = rows, cols, edges, box
        super().__init__(max_episode_steps=10_000, params=DEFAULT_PARAMS.no_random(), domain_rand=False, **kwargs)

    def _gen_world(self):
        rooms = [[self.add_rect_room(min_x=c * PITCH, max_x=c * PITCH + 3, min_z=r * PITCH, max_z=r * PITCH + 3,
                                     wall_tex="brick_wall") for c in range(self.cols)] for r in range(self.rows)]
        for (r0, c0), (r1, c1) in self.edges:
            a, b = rooms[r0][c0], rooms[r1][c1]
            if c0 == c1:
                self.connect_rooms(a, b, min_x=a.min_x, max_x=a.max_x)
            else:
                self.connect_rooms(a, b, min_z=a.min_z, max_z=a.max_z)
        x, z, yaw = self.box_pose
        self.box = self.place_entity(Box(color="red"), pos=np.array([x, 0.0, z]), dir=yaw)
        self.place_agent(pos=np.array([1.5, 0.0, 1.5]), dir=0.0)


def poses_of(vsn, maze, actions):
    out = subprocess.run([vsn, "rollout", "--testset", "paper-s3", "--maze", str(maze), "--actions", "-"],
                         input=" ".join(map(str, actions)), check=True, capture_output=True, text=True).stdout
    return [(s["x"], s["z"], s["dir"]) for s in map(json.loads, out.splitlines())]


def vsn_frame(vsn, maze, pose, size, textures, path):
    cmd = [vsn, "render", "--testset", "paper-s3", "--maze", str(maze), "--size", size,
           "--pose", "{!r},{!r},{!r}".format(*pose), "--out", path]
    if textures:
        cmd += ["--textures", TEXTURES]
    subprocess.run(cmd, check=True)
    return np.asarray(Image.open(path).convert("RGB"), dtype=np.int16)


def pixel_difference(vsn, mazes, poses_per_maze, width, height, picture):
    testset = json.loads(subprocess.run([vsn, "testset", "paper-s3", "--json"], check=True, capture_output=True,
                                        text=True).stdout)
    rng = np.random.default_rng(0)
    diffs = {"procedural": [], "miniworld": []}
    with tempfile.TemporaryDirectory() as tmp:
        for maze in range(mazes):
            m = testset["mazes"][maze]
            box = ((3 - 0.5) * 3 + 2 * 0.25, (3 - 0.5) * 3 + 2 * 0.25, m["box_yaw"])
            env = LayoutMaze(3, 3, m["edges"], box, obs_width=width, obs_height=height)
            env.reset(seed=0)
            actions = rng.integers(0, 3, size=poses_per_maze * 4)
            poses = poses_of(vsn, maze, actions)[:: 4][:poses_per_maze]
            for x, z, d in poses:
                env.unwrapped.agent.pos = np.array([x, 0.0, z])
                env.unwrapped.agent.dir = d
                ref = env.unwrapped.render_obs().astype(np.int16)
                frames = {}
                for name, textures in (("procedural", False), ("miniworld", True)):
                    frames[name] = vsn_frame(vsn, maze, (x, z, d), f"{width}x{height}", textures,
                                             os.path.join(tmp, "f.png"))
                    diffs[name].append(float(np.abs(frames[name] - ref).mean()))
            env.close()
        if picture:
            side_by_side_picture(vsn, testset, picture, tmp)
    return {name: {"mean_abs_diff": float(np.mean(v)), "median": float(np.median(v)), "frames": len(v)}
            for name, v in diffs.items()}


def side_by_side_picture(vsn, testset, path, tmp):
    """Rows: down the first corridor of maze 0, and the box; columns: Miniworld, vsn, vsn with
    Miniworld's textures; 160x120 each, enlarged 2x."""
    m = testset["mazes"][0]
    env = LayoutMaze(3, 3, m["edges"], (8.0, 8.0, m["box_yaw"]), obs_width=160, obs_height=120)
    env.reset(seed=0)
    rows = []
    for pose in [(1.5, 1.5, -1.5707963267948966), (6.8, 6.9, -0.6)]:
        env.unwrapped.agent.pos = np.array([pose[0], 0.0, pose[1]])
        env.unwrapped.agent.dir = pose[2]
        frames = [env.unwrapped.render_obs().astype(np.int16)]
        frames += [vsn_frame(vsn, 0, pose, "160x120", t, os.path.join(tmp, "p.png")) for t in (False, True)]
        rows.append(np.concatenate([np.pad(f, ((0, 4), (0, 4), (0, 0)), constant_values=255) for f in frames], axis=1))
    env.close()
    grid = np.concatenate(rows, axis=0).astype(np.uint8)
    Image.fromarray(grid).resize((grid.shape[1] * 2, grid.shape[0] * 2), Image.NEAREST).save(path)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--vsn", required=True)
    ap.add_argument("--steps", type=int, default=2000, help="Miniworld steps per size and round")
    ap.add_argument("--rounds", type=int, default=3, help="Miniworld-then-vsn speed rounds (the median is reported)")
    ap.add_argument("--mazes", type=int, default=5)
    ap.add_argument("--poses", type=int, default=6, help="poses per maze for the pixel comparison")
    ap.add_argument("--json", help="also write the figures here")
    ap.add_argument("--picture", help="side-by-side PNG: Miniworld | vsn | vsn with Miniworld's textures")
    ap.add_argument("--houses", action="store_true",
                    help="only the indoor comparison: RoomObjects-v0 against `vsn house bench`, 224x224")
    args = ap.parse_args()
    if args.rounds < 1 or args.steps < 1:
        ap.error("--rounds and --steps: at least 1")
    if args.houses:
        figures = house_speed(args.vsn, args.steps, args.rounds)
        if args.json:
            with open(args.json, "w") as f:
                json.dump({"houses": figures, "cpus": os.cpu_count()}, f, indent=1)
        return 0

    print(f"machine: {os.cpu_count()} CPUs; Miniworld {miniworld.__version__}, Mesa llvmpipe via EGL", flush=True)
    sizes = [(80, 60), (224, 224)]
    rounds = []
    for r in range(args.rounds):
        mw = {size: miniworld_speed(*size, args.steps) for size in sizes}
        bench = vsn_speed(args.vsn, 20_000)
        rounds.append({f"{w}x{h}": {
            "vsn_env": bench[f"render_{w}x{h}_steps_per_s"], "vsn_renderer": bench[f"render_{w}x{h}_frames_per_s"],
            "miniworld": mw[(w, h)]["steps_per_cpu_s"], "miniworld_wall": mw[(w, h)]["steps_per_wall_s"],
        } for w, h in sizes})
        for row in rounds[-1].values():
            row["env_ratio"] = row["vsn_env"] / row["miniworld"]
            row["renderer_ratio"] = row["vsn_renderer"] / row["miniworld"]
        print(f"round {r + 1} of {args.rounds} measured", flush=True)
    print("\nper CPU-second, 1 thread for vsn (Miniworld: MazeS3Fast-v0, random actions, every frame drawn)")
    print("  vsn env: env step + frame, reusing the frame of a pose seen in the last 8 steps (`vsn bench`)")
    print("  vsn renderer: every frame drawn, over the poses of a random walk")
    print(f"{'round':<7}{'size':<10}{'vsn env':>10}{'vsn renderer':>14}{'Miniworld':>11}{'env ratio':>11}"
          f"{'renderer ratio':>16}")
    rows = {}
    for label in rounds[0]:
        series = [rnd[label] for rnd in rounds]
        for i, v in enumerate(series):
            print(f"{i + 1:<7}{label:<10}{v['vsn_env']:>10.0f}{v['vsn_renderer']:>14.0f}{v['miniworld']:>11.0f}"
                  f"{v['env_ratio']:>10.1f}x{v['renderer_ratio']:>15.1f}x")
        rows[label] = {key: float(np.median([v[key] for v in series])) for key in series[0]}
        rows[label]["env_ratio_range"] = [min(v["env_ratio"] for v in series), max(v["env_ratio"] for v in series)]
        m = rows[label]
        print(f"{'median':<7}{label:<10}{m['vsn_env']:>10.0f}{m['vsn_renderer']:>14.0f}{m['miniworld']:>11.0f}"
              f"{m['env_ratio']:>10.1f}x{m['renderer_ratio']:>15.1f}x")
    px = pixel_difference(args.vsn, args.mazes, args.poses, 80, 60, args.picture)
    print(f"\nmean absolute pixel difference to Miniworld at the same poses ({px['procedural']['frames']} frames, 80x60, 0-255)")
    for name, v in px.items():
        print(f"  vsn with {name} textures: {v['mean_abs_diff']:.1f} (median {v['median']:.1f})")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"speed": rows, "rounds": rounds, "pixels": px, "cpus": os.cpu_count()}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
