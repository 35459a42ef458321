#!/usr/bin/env python3
"""Regenerates omomo/tests/fixtures/bps/ with numpy, the independent reference
for omomo's BPS code (omomo/src/bps.rs, omomo/src/rng.rs).

- basis_seed13.json: the reference basis exactly as
  bps_torch.tools.sample_sphere_uniform(n_points=1024, n_dims=3, radius=1.0,
  random_seed=13) draws it (the body of that function is reproduced below,
  without torch), plus the first raw draws of numpy's legacy stream for
  debugging the generator.
- encoding_small.json: a seeded random object-like mesh (~2000 vertices),
  3 poses, and the BPS deltas found by exhaustive nearest-vertex search in the
  world frame, in float64 from the float32 basis.

Usage: python3 tools/gen_bps_fixture.py  (numpy only; run from anywhere).
"""

import json
import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
OUT_DIR = os.path.join(HERE, "..", "omomo", "tests", "fixtures", "bps")


def sample_sphere_uniform(n_points=1000, n_dims=3, radius=1.0, random_seed=13):
    """bps_torch.tools.sample_sphere_uniform, returning float64 numpy."""
    np.random.seed(random_seed)
    x = np.random.normal(size=[n_points, n_dims])
    x_norms = np.sqrt(np.sum(np.square(x), axis=1)).reshape([-1, 1])
    x_unit = x / x_norms
    r = np.random.uniform(size=[n_points, 1])
    u = np.power(r, 1.0 / n_dims)
    x = radius * x_unit * u
    np.random.seed(None)
    return x


def quat_xyzw_to_matrix(q):
    x, y, z, w = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def f32_list(a):
    """Values rounded to float32 precision (9 significant digits round-trip)."""
    return [float("%.9g" % np.float32(v)) for v in np.asarray(a).ravel()]


def write(name, data):
    path = os.path.join(OUT_DIR, name)
    with open(path, "w") as f:
        json.dump(data, f, separators=(",", ":"))
        f.write("\n")
    print(f"wrote {os.path.relpath(path)} ({os.path.getsize(path)} bytes)")


def basis_fixture():
    basis = sample_sphere_uniform(n_points=1024, n_dims=3, radius=1.0, random_seed=13)
    np.random.seed(13)
    normals = np.random.normal(size=20)
    np.random.seed(13)
    uniforms = np.random.uniform(size=20)
    np.random.seed(13)
    u32 = np.random.randint(0, 2**32, size=20, dtype=np.uint64)
    radii = np.linalg.norm(basis, axis=1)
    write(
        "basis_seed13.json",
        {
            "source": "bps_torch.tools.sample_sphere_uniform(1024, 3, 1.0, 13), numpy "
            + np.__version__,
            "seed": 13,
            "n_points": 1024,
            "radius": 1.0,
            # float64 values, row-major [1024, 3]
            "basis": [float(v) for v in basis.ravel()],
            # np.random.seed(13); np.random.normal(size=20)
            "first_normals": [float(v) for v in normals],
            # np.random.seed(13); np.random.uniform(size=20)
            "first_uniforms": [float(v) for v in uniforms],
            # the same draws as IEEE-754 bit patterns, for exact comparison
            # (JSON float parsers need not round-trip every last bit)
            "first_normals_bits": [int(v) for v in normals.view(np.uint64)],
            "first_uniforms_bits": [int(v) for v in uniforms.view(np.uint64)],
            # np.random.seed(13); np.random.randint(0, 2**32, 20, uint64): raw MT outputs
            "first_u32": [int(v) for v in u32],
            "radius_min": float(radii.min()),
            "radius_max": float(radii.max()),
            "radius_mean": float(radii.mean()),
        },
    )
    return basis.astype(np.float32)


def encoding_fixture(basis32):
    rng = np.random.RandomState(2024)
    # An object-like point set: a noisy box shell 0.6 x 0.4 x 0.3 m, offset from
    # its own origin so that the rest centroid is not zero.
    n = 2000
    face = rng.randint(0, 3, size=n)
    sign = rng.choice([-1.0, 1.0], size=n)
    pts = rng.uniform(-1.0, 1.0, size=(n, 3))
    pts[np.arange(n), face] = sign
    pts = pts * np.array([0.3, 0.2, 0.15]) + rng.normal(scale=0.005, size=(n, 3))
    pts = pts + np.array([0.05, -0.02, 0.15])
    verts = pts.astype(np.float32)

    poses = []
    for k in range(3):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(-np.pi, np.pi)
        q = np.concatenate([axis * np.sin(angle / 2), [np.cos(angle / 2)]]).astype(np.float32)
        t = (rng.uniform(-2.0, 2.0, size=3) + np.array([0.0, 0.0, 1.0])).astype(np.float32)
        poses.append((q, t))

    frames = []
    for q, t in poses:
        rot = quat_xyzw_to_matrix(q.astype(np.float64))
        moved = verts.astype(np.float64) @ rot.T + t.astype(np.float64)
        centroid = moved.mean(axis=0)
        shifted = basis32.astype(np.float64) + centroid
        d2 = ((shifted[:, None, :] - moved[None, :, :]) ** 2).sum(-1)  # [1024, Nv]
        nn = d2.argmin(axis=1)
        deltas = moved[nn] - shifted
        # second-nearest gap: the Rust test tolerates index swaps only at ties
        srt = np.sort(d2, axis=1)
        frames.append(
            {
                "rotation_xyzw": f32_list(q),
                "translation": f32_list(t),
                "centroid": [float(v) for v in centroid],
                "nearest_index": [int(i) for i in nn],
                "min_gap_sq": float((srt[:, 1] - srt[:, 0]).min()),
                "deltas": f32_list(deltas),
            }
        )
    write(
        "encoding_small.json",
        {
            "source": "tools/gen_bps_fixture.py, numpy " + np.__version__,
            "vertices": f32_list(verts),
            "frames": frames,
        },
    )


def main():
    os.makedirs(OUT_DIR, exist_ok=True)
    basis32 = basis_fixture()
    encoding_fixture(basis32)


if __name__ == "__main__":
    main()
