#!/usr/bin/env python3
"""Times BPS encoding with scipy's cKDTree on the mesh and poses of
omomo/benches/bps.rs (same formulas), for comparison with the Rust bench.

Two variants: a tree built per frame on the moved vertices (what a direct
port of the reference does) and one tree on the rest mesh queried with the
basis mapped into the object frame (what omomo does).

Usage: python3 tools/bench_bps.py   (numpy, scipy; needs omomo's fixture basis)
Writes tools/bench_bps.json, which `cargo bench -p omomo --bench denoiser`
prints next to its own BPS row.
"""

import json
import os
import time

import numpy as np
from scipy.spatial import cKDTree

HERE = os.path.dirname(os.path.abspath(__file__))
FRAMES, RINGS, SEGMENTS = 120, 250, 200


def mesh():
    i = np.arange(RINGS)[:, None]
    j = np.arange(SEGMENTS)[None, :]
    theta = np.pi * (i + 0.5) / RINGS
    phi = 2 * np.pi * j / SEGMENTS
    bump = 1.0 + 0.05 * np.sin(5 * phi) * np.sin(3 * theta)
    x = 0.35 * bump * np.sin(theta) * np.cos(phi)
    y = 0.25 * bump * np.sin(theta) * np.sin(phi)
    z = 0.2 * bump * np.cos(theta) + 0.2
    return np.stack([x, y, z], -1).reshape(-1, 3).astype(np.float32)


def pose(k):
    axis = np.array([np.sin(0.1 * k), np.cos(0.07 * k), 0.5], dtype=np.float32)
    axis /= np.linalg.norm(axis)
    a = 0.05 * k
    x, y, z = axis * np.sin(a / 2)
    w = np.cos(a / 2)
    rot = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ],
        dtype=np.float32,
    )
    return rot, np.array([0.01 * k, 0.5, 0.8], dtype=np.float32)


def best_of(runs, f):
    """Best wall time (ms), mean CPU time of the process per run (ms; on a
    shared machine it depends much less on the load), last output."""
    best = float("inf")
    c0 = time.process_time()
    for _ in range(runs):
        t0 = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t0)
    cpu = (time.process_time() - c0) / runs
    return best * 1e3, cpu * 1e3, out


def main():
    with open(os.path.join(HERE, "..", "omomo", "tests", "fixtures", "bps", "basis_seed13.json")) as f:
        basis = np.array(json.load(f)["basis"], dtype=np.float32).reshape(-1, 3)
    verts = mesh()
    poses = [pose(k) for k in range(FRAMES)]

    def per_frame_trees():
        out = []
        for rot, t in poses:
            moved = verts @ rot.T + t
            c = moved.mean(0)
            q = basis + c
            _, idx = cKDTree(moved).query(q, workers=-1)
            out.append(moved[idx] - q)
        return out

    def one_tree():
        centred = verts - verts.mean(0)
        tree = cKDTree(centred)
        out = []
        for rot, _ in poses:
            _, idx = tree.query(basis @ rot, workers=-1)  # rows R^T b
            out.append(centred[idx] @ rot.T - basis)
        return out

    def brute_force(frames=4):
        out = []
        for rot, t in poses[:frames]:
            moved = verts @ rot.T + t
            q = basis + moved.mean(0)
            best = np.empty(len(q), dtype=np.int64)
            for s in range(0, len(q), 128):  # chunks keep the distance matrix small
                d = ((q[s:s + 128, None, :] - moved[None, :, :]) ** 2).sum(-1)
                best[s:s + 128] = d.argmin(1)
            out.append(moved[best] - q)
        return out

    ms_c, cpu_c, _ = best_of(1, brute_force)
    ms_a, cpu_a, a = best_of(3, per_frame_trees)
    ms_b, cpu_b, b = best_of(3, one_tree)
    err = max(np.abs(np.linalg.norm(x, axis=1) - np.linalg.norm(y, axis=1)).max() for x, y in zip(a, b))
    print(f"scipy {__import__('scipy').__version__} cKDTree, {len(verts)} vertices, {len(basis)} points, {FRAMES} frames, workers=-1 ({os.cpu_count()} cpus)")
    print("| method                     | wall ms | ms/frame | CPU ms (all threads) |")
    print("|----------------------------|---------|----------|----------------------|")
    print(f"| tree per frame (reference) | {ms_a:7.1f} | {ms_a / FRAMES:8.3f} | {cpu_a:20.0f} |")
    print(f"| one tree, rotated queries  | {ms_b:7.1f} | {ms_b / FRAMES:8.3f} | {cpu_b:20.0f} |")
    print(f"| numpy brute force (4 frames)| {ms_c:7.1f} | {ms_c / 4:8.3f} | {cpu_c:20.0f} |")
    print(f"max |distance| difference between the two: {err:.2e} m")
    out = {
        "scipy": __import__("scipy").__version__,
        "numpy": np.__version__,
        "frames": FRAMES,
        "vertices": len(verts),
        "ckdtree_per_frame_ms": ms_a,
        "ckdtree_one_tree_ms": ms_b,
        "numpy_brute_force_ms_per_frame": ms_c / 4,
    }
    with open(os.path.join(HERE, "bench_bps.json"), "w") as f:
        json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
