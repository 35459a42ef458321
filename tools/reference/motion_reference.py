#!/usr/bin/env python3
"""Independent numpy reference for motion-format's kinematics and rotations.

Writes motion-format/tests/data/fk_reference.json: a skeleton (joints24
offsets), random local rotations as axis-angle, root positions, and what a
matrix-based implementation computes from them:
  - world joint positions by forward kinematics (palms = rigid wrist leaves),
  - global rotations in the pytorch3d 6D layout (first two rows),
  - pytorch3d `rotation_6d_to_matrix` of raw, non-orthonormal 6D inputs,
  - SMPL-X `root_orient` / `pose_body` axis-angles of the local rotations
    (conjugated into the SMPL y-up rest frame).
Only numpy is used; rotations are matrices throughout (the Rust side uses
quaternions), so the two implementations share no code path.

Usage: python3 tools/reference/motion_reference.py [OUT.json]
"""
import json
import sys
from pathlib import Path

import numpy as np

PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]
S = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # SMPL rest -> internal


def rodrigues(v):
    angle = np.linalg.norm(v)
    if angle < 1e-12:
        return np.eye(3)
    k = v / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def axis_angle(m):
    angle = np.arccos(np.clip((np.trace(m) - 1) / 2, -1, 1))
    skew = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
    return skew * (angle / (2 * np.sin(angle))) if angle > 1e-8 else skew / 2


def rotation_6d_to_matrix(d6):
    """pytorch3d.transforms.rotation_6d_to_matrix for one vector."""
    a1, a2 = d6[:3], d6[3:]
    b1 = a1 / np.linalg.norm(a1)
    b2 = a2 - np.dot(b1, a2) * b1
    b2 = b2 / np.linalg.norm(b2)
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=0)


def main():
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[2] / "motion-format/tests/data/fk_reference.json"
    rng = np.random.default_rng(20231205)
    # A non-default body so the test does not depend on Skeleton::default_body.
    offsets = rng.normal(0.0, 0.12, size=(24, 3))
    offsets[0] = [0.05, -0.1, 0.9]
    frames = []
    for _ in range(8):
        local_aa = rng.normal(0.0, 0.8, size=(22, 3))
        root = rng.normal(0.0, 1.0, size=3)
        local = [rodrigues(v) for v in local_aa]
        glob = [None] * 22
        pos = np.zeros((24, 3))
        pos[0] = root
        glob[0] = local[0]
        for j in range(1, 24):
            p = PARENTS[j]
            pos[j] = pos[p] + glob[p] @ offsets[j]
            if j < 22:
                glob[j] = glob[p] @ local[j]
        frames.append({
            "local_axis_angle": local_aa.reshape(-1).tolist(),
            "root": root.tolist(),
            "positions": pos.reshape(-1).tolist(),
            "global_6d": np.concatenate([g[:2, :].reshape(-1) for g in glob]).tolist(),
            "root_orient": axis_angle(local[0] @ S).tolist(),
            "pose_body": np.concatenate([axis_angle(S.T @ local[j] @ S) for j in range(1, 22)]).tolist(),
        })
    raw_6d = rng.normal(0.0, 1.0, size=(16, 6))
    doc = {
        "source": "tools/reference/motion_reference.py (numpy, rotation matrices)",
        "parents": PARENTS,
        "rest_offsets": offsets.reshape(-1).tolist(),
        "frames": frames,
        "raw_6d": raw_6d.reshape(-1).tolist(),
        "raw_6d_matrices_row_major": np.concatenate([rotation_6d_to_matrix(d).reshape(-1) for d in raw_6d]).tolist(),
    }
    out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
