#!/usr/bin/env python3
"""Independent numpy BVH forward kinematics for the real clips in shared/data.

Writes motion-format/tests/data/bvh_reference.json: for each clip, the joint
names (End Sites as `<parent>_end`), the number of frames and channels, the
frame time, and the world positions of every joint at a few frames, computed
with rotation matrices composed in channel order (R = R_c1 @ R_c2 @ R_c3) and
position channels replacing the offset. The Rust reader is checked against it.

Usage: python3 tools/reference/bvh_reference.py [SHARED_DATA_DIR] [OUT.json]
"""
import json
import sys
from pathlib import Path

import numpy as np

CLIPS = [
    "mocap/cmu_bvh/01_01.bvh",
    "mocap/cmu_bvh/01_03.bvh",
    "mocap/cmu_bvh/131_01.bvh",
    "mocap/cmu_bvh/131_02.bvh",
    "mocap/cmu_bvh/131_03.bvh",
    "mocap/assimp_bvh/Boxing_Toes.bvh",
]


def axis_matrix(axis, degrees):
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    if axis == "X":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "Y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def parse(text):
    tokens = text.replace("{", " { ").replace("}", " } ").split()
    i = 0
    joints = []  # (name, parent, offset, channels)
    stack = []
    pending = None
    while tokens[i] != "MOTION":
        t = tokens[i]
        if t in ("ROOT", "JOINT"):
            pending = tokens[i + 1]
            i += 2
        elif t == "End":
            pending = joints[stack[-1]][0] + "_end"
            i += 2
        elif t == "{":
            joints.append([pending, stack[-1] if stack else -1, None, []])
            stack.append(len(joints) - 1)
            i += 1
        elif t == "}":
            stack.pop()
            i += 1
        elif t == "OFFSET":
            joints[stack[-1]][2] = np.array([float(x) for x in tokens[i + 1:i + 4]])
            i += 4
        elif t == "CHANNELS":
            n = int(tokens[i + 1])
            joints[stack[-1]][3] = tokens[i + 2:i + 2 + n]
            i += 2 + n
        else:
            i += 1
    frame_time = float(tokens[i + 5])
    values = np.array([float(x) for x in tokens[i + 6:]])
    n_channels = sum(len(j[3]) for j in joints)
    frames = values[: len(values) // n_channels * n_channels].reshape(-1, n_channels)
    return joints, frame_time, frames


def world_positions(joints, row):
    pos, rot = [], []
    k = 0
    for name, parent, offset, channels in joints:
        t = offset.copy()
        r = np.eye(3)
        for ch in channels:
            v = row[k]
            k += 1
            if ch.endswith("position"):
                t["XYZ".index(ch[0])] = v
            else:
                r = r @ axis_matrix(ch[0], v)
        if parent < 0:
            pos.append(t)
            rot.append(r)
        else:
            pos.append(pos[parent] + rot[parent] @ t)
            rot.append(rot[parent] @ r)
    return np.array(pos)


def main():
    shared = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[3] / "shared/data"
    out = Path(sys.argv[2]) if len(sys.argv) > 2 else Path(__file__).resolve().parents[2] / "motion-format/tests/data/bvh_reference.json"
    clips = []
    for rel in CLIPS:
        joints, frame_time, frames = parse((shared / rel).read_text())
        picks = sorted({0, len(frames) // 2, len(frames) - 1})
        clips.append({
            "path": rel,
            "joint_names": [j[0] for j in joints],
            "channel_count": int(frames.shape[1]),
            "frame_count": int(frames.shape[0]),
            "frame_time": frame_time,
            "frames": [
                {"frame": f, "positions": np.round(world_positions(joints, frames[f]), 5).reshape(-1).tolist()}
                for f in picks
            ],
        })
    out.write_text(json.dumps({"source": "tools/reference/bvh_reference.py (numpy)", "clips": clips}) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
