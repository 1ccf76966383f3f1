#!/usr/bin/env python3
"""Reference vectors for vsn's tests, produced with numpy's real legacy RandomState.

This script is an independent, pure-Python port of the reference maze environment
(gramuah/vsn `environments/maze.py` on top of the gym-miniworld fork), written from the
facts in shared/reference/paper-benchmark.md. It uses numpy for every random draw and
every piece of arithmetic the reference does with numpy, so its output pins down:

  * gym 0.17 `seeding.np_random` seeding and numpy's MT19937 draws
    (raw words, randint, random_sample, uniform, choice);
  * the paper's test mazes (maze i = the 2nd maze drawn after seeding with i);
  * reference rollouts: poses, rewards and termination for fixed action sequences;
  * glibc's cos/sin on headings the agent can reach, and numpy's 1-D norm.

Regenerate (needs only numpy):   python3 tools/reference_vectors.py > fixtures/reference_vectors.json
"""
import hashlib
import json
import math
import random
import struct
import sys

import numpy as np

ROOM, GAP, WALL_H = 3, 0.25, 2.74


def gym_seed_words(seed):
    """gym 0.17 seeding: sha512(str(seed % 2**64))[:8] -> little-endian uint32 words, trailing zeros dropped."""
    seed = seed % 2**64
    digest = hashlib.sha512(str(seed).encode("utf8")).digest()[:8]
    ints = struct.unpack("3I", digest + b"\0" * 4)
    big = sum(v << (32 * i) for i, v in enumerate(ints))
    words = []
    while big > 0:
        big, mod = divmod(big, 2**32)
        words.append(mod)
    return words or [0]


def gym_np_random(seed):
    rng = np.random.RandomState()
    rng.seed(gym_seed_words(seed))
    return rng


def f64_bits(x):
    return struct.unpack("<Q", struct.pack("<d", float(x)))[0]


class Room:
    """The parts of miniworld's Room that produce collision segments."""

    def __init__(self, outline):
        outline = np.insert(np.array(outline, dtype=float), 1, 0, axis=1)
        self.outline = outline
        self.num_walls = outline.shape[0]
        self.min_x, self.max_x = outline[:, 0].min(), outline[:, 0].max()
        self.min_z, self.max_z = outline[:, 2].min(), outline[:, 2].max()
        nxt = np.concatenate([outline[1:], outline[:1]], axis=0)
        dirs = nxt - outline
        self.edge_dirs = (dirs.T / np.linalg.norm(dirs, axis=1)).T
        norms = -np.cross(self.edge_dirs, np.array([0, 1, 0]))
        self.edge_norms = (norms.T / np.linalg.norm(norms, axis=1)).T
        self.portals = [[] for _ in range(self.num_walls)]

    def add_portal(self, edge, start_pos=None, end_pos=None, min_x=None, max_x=None, min_z=None, max_z=None):
        p0 = self.outline[edge]
        p1 = self.outline[(edge + 1) % self.num_walls]
        e_len = np.linalg.norm(p1 - p0)
        dx, _, dz = (p1 - p0) / e_len
        x0, _, z0 = p0
        if min_x is not None:
            m0, m1 = (min_x - x0) / dx, (max_x - x0) / dx
            start_pos, end_pos = min(m0, m1), max(m0, m1)
        elif min_z is not None:
            m0, m1 = (min_z - z0) / dz, (max_z - z0) / dz
            start_pos, end_pos = min(m0, m1), max(m0, m1)
        self.portals[edge].append((start_pos, end_pos))
        self.portals[edge].sort(key=lambda p: p[0])
        return start_pos, end_pos

    def wall_segs(self):
        segs = []

        def seg(p0, side, s0, s1):
            if s1 == s0:
                return
            segs.append(np.array([p0 + s1 * side, p0 + s0 * side]))

        for w in range(self.num_walls):
            p0 = self.outline[w]
            p1 = self.outline[(w + 1) % self.num_walls]
            width = np.linalg.norm(p1 - p0)
            side = (p1 - p0) / width
            ports = self.portals[w]
            seg(p0, side, 0, ports[0][0] if ports else width)
            for k, (_, end) in enumerate(ports):
                nxt = ports[k + 1][0] if k + 1 < len(ports) else width
                seg(p0, side, end, nxt)
        return segs


def rect_room(min_x, max_x, min_z, max_z):
    return Room([[max_x, max_z], [max_x, min_z], [min_x, min_z], [min_x, max_z]])


def connect(rooms, a, b, **extent):
    idx_a = idx_b = None
    for ia in range(a.num_walls):
        for ib in range(b.num_walls):
            if np.dot(a.edge_norms[ia], b.edge_norms[ib]) > -0.9:
                continue
            if np.dot(a.edge_norms[ia], b.outline[ib] - a.outline[ia]) > 0.05:
                continue
            idx_a, idx_b = ia, ib
            break
        if idx_a is not None:
            break
    sa, ea = a.add_portal(idx_a, **extent)
    sb, eb = b.add_portal(idx_b, **extent)
    pa = a.outline[idx_a] + a.edge_dirs[idx_a] * sa
    pb = a.outline[idx_a] + a.edge_dirs[idx_a] * ea
    pc = b.outline[idx_b] + b.edge_dirs[idx_b] * sb
    pd = b.outline[idx_b] + b.edge_dirs[idx_b] * eb
    if np.linalg.norm(pa - pd) < 0.001:
        return
    len_a, len_b = np.linalg.norm(pb - pa), np.linalg.norm(pd - pc)
    outline = np.stack([pc, pb, pa, pd])
    corridor = Room(np.stack([outline[:, 0], outline[:, 2]], axis=1))
    corridor.add_portal(1, start_pos=0, end_pos=len_a)
    corridor.add_portal(3, start_pos=0, end_pos=len_b)
    rooms.append(corridor)


class RefMaze:
    """PyMaze(num_rows, num_cols, forward_step, turn_step, domain_rand, sparse_reward, seed)."""

    def __init__(self, rows, cols, seed, max_steps, fwd=0.7, turn=45, domain_rand=True, sparse=False):
        self.rows, self.cols = rows, cols
        self.fwd, self.turn = fwd, turn
        self.domain_rand, self.sparse = domain_rand, sparse
        self.max_episode_steps = max_steps or rows * cols * 24
        self.rng = gym_np_random(seed)
        self.reset()  # the constructor's reset

    def choice(self, lst):
        return lst[self.rng.choice(len(lst))]

    def subset(self, lst, n):
        lst, out = list(lst), []
        while len(out) < n:
            e = self.choice(lst)
            lst.remove(e)
            out.append(e)
        return out

    def gen_world(self):
        grid = [[rect_room(i * (ROOM + GAP), i * (ROOM + GAP) + ROOM, j * (ROOM + GAP), j * (ROOM + GAP) + ROOM)
                 for i in range(self.cols)] for j in range(self.rows)]
        rooms = [r for row in grid for r in row]
        visited, edges = set(), []

        def visit(i, j):
            room = grid[j][i]
            visited.add((j, i))
            for dj, di in self.subset([(0, 1), (0, -1), (-1, 0), (1, 0)], 4):
                ni, nj = i + di, j + dj
                if not (0 <= nj < self.rows and 0 <= ni < self.cols) or (nj, ni) in visited:
                    continue
                nb = grid[nj][ni]
                if di == 0:
                    connect(rooms, room, nb, min_x=room.min_x, max_x=room.max_x)
                else:
                    connect(rooms, room, nb, min_z=room.min_z, max_z=room.max_z)
                edges.append(sorted([[j, i], [nj, ni]]))
                visit(ni, nj)

        visit(0, 0)
        self.edges = sorted(edges)
        self.wall_segs = np.array([s for r in rooms for s in r.wall_segs()])
        bx = (self.cols - 0.5) * ROOM + (self.cols - 1) * GAP
        bz = (self.rows - 0.5) * ROOM + (self.rows - 1) * GAP
        self.box_pos = np.array([bx, 0, bz])
        self.box_yaw = self.rng.uniform(-math.pi, math.pi)
        self.box_radius = math.sqrt(0.8 * 0.8 + 0.8 * 0.8) / 2
        self.pos = np.array([0.5 * ROOM, 0, 0.5 * ROOM])
        self.dir = 0

    def reset(self):
        self.step_count = 0
        self.gen_world()
        if self.domain_rand:
            for _ in range(4):  # sky_color, light_pos, light_color, light_ambient
                self.rng.uniform(0, 1, size=3)
            self.rng.uniform(0, 1, size=3)  # box obj_color_bias
            for _ in range(4):  # cam_height, cam_fwd_disp, cam_pitch, cam_fov_y
                self.rng.uniform(0, 1)
        self.prev = np.linalg.norm(self.box_pos - self.pos)

    def intersect(self, pos):
        px, _, pz = pos
        point = np.array([px, 0, pz])
        a, b = self.wall_segs[:, 0, :], self.wall_segs[:, 1, :]
        ab, ap = b - a, point - a
        proj = np.clip(np.sum(ap * ab, axis=1) / np.sum(ab * ab, axis=1), 0, 1)
        c = a + np.expand_dims(proj, 1) * ab
        if np.any(np.less(np.linalg.norm(c - point, axis=1), 0.4)):
            return True
        return np.linalg.norm(np.array([self.box_pos[0], 0, self.box_pos[2]]) - point) < 0.4 + self.box_radius

    def near(self):
        return np.linalg.norm(self.box_pos - self.pos) < self.box_radius + 0.4 + 1.1 * self.fwd

    def step(self, action):
        self.step_count += 1
        if self.domain_rand:
            fwd = self.rng.uniform(self.fwd, self.fwd)
            drift = self.rng.uniform(0, 0)
            turn = self.rng.uniform(self.turn, self.turn)
        else:
            fwd, drift, turn = self.fwd, 0, self.turn
        if action == 2:
            dir_vec = np.array([math.cos(self.dir), 0, -math.sin(self.dir)])
            right_vec = np.array([math.sin(self.dir), 0, math.cos(self.dir)])
            nxt = self.pos + dir_vec * fwd + right_vec * drift
            if not self.intersect(nxt):
                self.pos = nxt
        elif action in (0, 1):
            angle = turn if action == 0 else -turn
            angle *= math.pi / 180
            self.dir += angle
        done = self.step_count >= self.max_episode_steps
        reward = 0
        near = self.near()
        part = 0
        if self.sparse and near:
            part += 1.0 - 0.2 * (self.step_count / self.max_episode_steps)
        elif not self.sparse:
            part += -0.01
            cur = np.linalg.norm(self.box_pos - self.pos)
            part += self.prev - cur
            self.prev = cur
            if near:
                part += 1.0 - 0.2 * (self.step_count / self.max_episode_steps)
        reward += part
        if near:
            done = True
        return float(reward), bool(done)


def rng_vectors():
    out = []
    for seed in [0, 1, 2, 7, 42, 99, 12345, 2**32 + 5, 2**64 + 3]:
        words = gym_seed_words(seed)
        raw = gym_np_random(seed)
        rec = {"seed": str(seed), "init_key": words,
               "raw_u32": [int(v) for v in raw._bit_generator.random_raw(8)]}
        r = gym_np_random(seed)
        rec["randint"] = [[n, [int(r.randint(0, n)) for _ in range(6)]] for n in [1, 2, 3, 4, 5, 7, 100, 2**31 + 7]]
        rec["random_sample_bits"] = [f64_bits(r.random_sample()) for _ in range(5)]
        rec["uniform_bits"] = [[lo, hi, [f64_bits(r.uniform(lo, hi)) for _ in range(3)]]
                               for lo, hi in [(-math.pi, math.pi), (0.7, 0.7), (0.0, 10.0)]]
        rec["choice"] = [int(r.choice(4)), int(r.choice(3)), int(r.choice(2)), int(r.choice(1)), int(r.choice(9))]
        out.append(rec)
    return out


def testset_vectors(rows, n):
    mazes = []
    for i in range(n):
        env = RefMaze(rows, rows, seed=i, max_steps=None)
        env.reset()  # problem.test() resets again: the evaluated maze is the 2nd one
        mazes.append({"index": i, "edges": env.edges, "box_yaw_bits": f64_bits(env.box_yaw)})
    return mazes


def rollout_vectors():
    out = []
    gen = random.Random(20230301)
    for rows, max_steps, seeds in [(3, 300, range(8)), (5, 600, range(3))]:
        for seed in seeds:
            for p_forward in (1 / 3, 0.6):
                actions = [2 if gen.random() < p_forward else gen.randrange(2) for _ in range(max_steps)]
                for sparse in (False, True):
                    env = RefMaze(rows, rows, seed=seed, max_steps=max_steps, sparse=sparse)
                    env.reset()
                    steps = []
                    for a in actions:
                        reward, done = env.step(a)
                        steps.append([float(env.pos[0]), float(env.pos[2]), float(env.dir), reward])
                        if done:
                            break
                    out.append({"size": rows, "maze": seed, "max_steps": max_steps,
                                "reward": "navigation" if sparse else "distance",
                                "actions": "".join(map(str, actions[:len(steps)])),
                                "done_step": len(steps), "near": bool(env.near()), "steps": steps})
    return out


def trig_vectors():
    gen = random.Random(7)
    headings = set()
    for turn in (45, 22.5):
        step = turn * (math.pi / 180)
        for _ in range(60):
            d = 0
            for _ in range(200):
                d += step if gen.random() < 0.5 else -step
                headings.add(d)
    return [[h, math.cos(h), math.sin(h)] for h in sorted(headings)]


def norm_vectors():
    gen = random.Random(11)
    out = []
    for _ in range(400):
        dx, dz = gen.uniform(-20, 20), gen.uniform(-20, 20)
        out.append([dx, dz, float(np.linalg.norm(np.array([dx, 0.0, dz])))])
    return out


def main():
    doc = {
        "generator": "tools/reference_vectors.py",
        "numpy": np.__version__,
        "rng": rng_vectors(),
        "testset_s3": testset_vectors(3, 100),
        "testset_s5": testset_vectors(5, 20),
        "rollouts": rollout_vectors(),
        "trig": trig_vectors(),
        "norm": norm_vectors(),
    }
    json.dump(doc, sys.stdout, separators=(",", ":"))
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
