#!/usr/bin/env python3
"""Checks an AMASS-style SMPL-X .npz written by motion-format's `write_npz`.

Usage: check_npz.py FILE.npz [--frames T] [--fps F] [--motion-json MOTION.json]

Loads the archive with numpy (allow_pickle=False), checks every key, shape and
dtype of the layout documented in motion-format/src/npz.rs, that `poses` is the
concatenation of its parts, and that the unused parts are zero. With
--motion-json (the same motion written by `write_json`), it recomputes
`root_orient`, `pose_body` and `trans` from the JSON's quaternions with an
independent numpy implementation (rotation matrices, not quaternions) and
compares them. Exits 1 with a message on the first failure.
"""
import argparse
import json
import sys

import numpy as np

# SMPL rest frame (y up) to the internal rest frame (z up): +90 deg about x.
S = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
SMPLX_NEUTRAL_PELVIS_REST = np.array([0.00312326, -0.35140747, 0.01203655])

EXPECTED = {
    "trans": ("<f8", ("T", 3)),
    "root_orient": ("<f8", ("T", 3)),
    "pose_body": ("<f8", ("T", 63)),
    "pose_hand": ("<f8", ("T", 90)),
    "pose_jaw": ("<f8", ("T", 3)),
    "pose_eye": ("<f8", ("T", 6)),
    "poses": ("<f8", ("T", 165)),
    "betas": ("<f8", (16,)),
    "num_betas": ("<i8", ()),
    "mocap_frame_rate": ("<f8", ()),
    "mocap_time_length": ("<f8", ()),
    "gender": ("<U7", ()),
    "surface_model_type": ("<U5", ()),
}


def fail(message):
    print(f"check_npz: FAIL: {message}")
    sys.exit(1)


def quat_xyzw_to_matrix(q):
    """[..., 4] (x, y, z, w) -> [..., 3, 3]."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - z * w)
    m[..., 0, 2] = 2 * (x * z + y * w)
    m[..., 1, 0] = 2 * (x * y + z * w)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - x * w)
    m[..., 2, 0] = 2 * (x * z - y * w)
    m[..., 2, 1] = 2 * (y * z + x * w)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def matrix_to_axis_angle(m):
    """[..., 3, 3] -> [..., 3] via the angle from the trace and the axis from
    the skew part (angles well below pi in our test motions)."""
    cos = np.clip((np.trace(m, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    skew = np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], axis=-1
    )
    sin = np.sin(angle)
    scale = np.where(sin > 1e-8, angle / np.maximum(2.0 * sin, 1e-12), 0.5)
    return skew * scale[..., None]


def check_against_motion(npz, motion_path):
    with open(motion_path, "rb") as f:
        motion = json.load(f)
    t = motion["frame_count"]
    local = np.asarray(motion["channels"]["local_rotations"], dtype=np.float64).reshape(t, 22, 4)
    root = np.asarray(motion["channels"]["root_translation"], dtype=np.float64).reshape(t, 3)
    r_local = quat_xyzw_to_matrix(local)
    expected_root = matrix_to_axis_angle(r_local[:, 0] @ S)
    expected_body = matrix_to_axis_angle(S.T @ r_local[:, 1:] @ S).reshape(t, 63)
    expected_trans = root - SMPLX_NEUTRAL_PELVIS_REST
    # The JSON rounds quaternions to 1e-5 and positions to 1e-4.
    for key, expected, tol in [
        ("root_orient", expected_root, 1e-4),
        ("pose_body", expected_body, 1e-4),
        ("trans", expected_trans, 2e-4),
    ]:
        err = np.abs(npz[key] - expected).max()
        if not err <= tol:
            fail(f"{key} differs from the motion json by {err} (tolerance {tol})")
    print(f"check_npz: matches {motion_path} (root_orient, pose_body, trans)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("npz")
    parser.add_argument("--frames", type=int)
    parser.add_argument("--fps", type=float)
    parser.add_argument("--motion-json")
    args = parser.parse_args()

    with np.load(args.npz, allow_pickle=False) as archive:
        npz = {key: archive[key] for key in archive.files}
    missing = sorted(set(EXPECTED) - set(npz))
    if missing:
        fail(f"missing keys {missing}")
    t = npz["trans"].shape[0] if npz["trans"].ndim == 2 else -1
    if args.frames is not None and t != args.frames:
        fail(f"{t} frames, expected {args.frames}")
    for key, (dtype, shape) in EXPECTED.items():
        array = npz[key]
        want = tuple(t if d == "T" else d for d in shape)
        if array.dtype.str != dtype:
            fail(f"{key} has dtype {array.dtype.str}, expected {dtype}")
        if array.shape != want:
            fail(f"{key} has shape {array.shape}, expected {want}")
        if array.dtype.kind == "f" and not np.isfinite(array).all():
            fail(f"{key} has non-finite values")
    poses = npz["poses"]
    parts = [("root_orient", 0, 3), ("pose_body", 3, 66), ("pose_jaw", 66, 69), ("pose_eye", 69, 75), ("pose_hand", 75, 165)]
    for key, start, end in parts:
        if not np.array_equal(poses[:, start:end], npz[key]):
            fail(f"poses[:, {start}:{end}] is not {key}")
    for key in ["pose_hand", "pose_jaw", "pose_eye", "betas"]:
        if np.any(npz[key] != 0.0):
            fail(f"{key} is not zero")
    if str(npz["gender"]) != "neutral" or str(npz["surface_model_type"]) != "smplx":
        fail(f"gender {npz['gender']!r} / surface_model_type {npz['surface_model_type']!r}")
    if int(npz["num_betas"]) != 16:
        fail(f"num_betas {npz['num_betas']}")
    fps = float(npz["mocap_frame_rate"])
    if args.fps is not None and abs(fps - args.fps) > 1e-4:
        fail(f"mocap_frame_rate {fps}, expected {args.fps}")
    if abs(float(npz["mocap_time_length"]) - t / fps) > 1e-6:
        fail(f"mocap_time_length {npz['mocap_time_length']} is not T/fps")
    angles = np.linalg.norm(poses.reshape(t, 55, 3), axis=-1)
    if np.any(angles > np.pi + 1e-6):
        fail("an axis-angle has an angle above pi")
    print(f"check_npz: {args.npz}: {t} frames at {fps} fps, {len(npz)} keys ok")
    if args.motion_json:
        check_against_motion(npz, args.motion_json)


if __name__ == "__main__":
    main()
