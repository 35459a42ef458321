"""Independent numpy/scipy reference for capture-format's pose maths.

Writes capture-format/tests/data/capture_reference.json, which
capture-format/tests/offset_reference.rs compares against:
  * object poses  T_W_O = T_W_C · inv(T_O_C)  (arkit spec §14);
  * the CV→GL offset conversion  T_O_Cgl = T_O_Ccv · diag(1,-1,-1);
  * calibration: per-frame T_O_C = inv(T_W_O) · T_W_C, chordal mean of the
    rotations (SVD of ΣR, det fixed), mean translation, spreads;
  * y-up → z-up world rotation, (x, y, z)_zup = (x, -z, y)_yup;
  * resampling: scipy Slerp + linear translation at 30 fps query times.

Run: /work/venv/bin/python tools/gen_capture_fixtures.py  (numpy, scipy).
Deterministic (seeded); quaternions are x, y, z, w.
"""

import json
import pathlib

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

rng = np.random.default_rng(20240611)
OUT = pathlib.Path(__file__).resolve().parent.parent / "capture-format/tests/data/capture_reference.json"


def pose(rot: Rotation, t):
    return {"rotation_xyzw": rot.as_quat().tolist(), "translation": list(map(float, t))}


def mat(rot: Rotation, t):
    m = np.eye(4)
    m[:3, :3] = rot.as_matrix()
    m[:3, 3] = t
    return m


def from_mat(m):
    return Rotation.from_matrix(m[:3, :3]), m[:3, 3]


# Object poses from camera poses and an offset.
offset_rot = Rotation.from_euler("xyz", [10.0, -25.0, 70.0], degrees=True)
offset_t = np.array([0.03, 0.12, -0.08])
T_O_C = mat(offset_rot, offset_t)
composition = []
for _ in range(5):
    cam_rot = Rotation.random(random_state=rng)
    cam_t = rng.normal(size=3)
    T_W_C = mat(cam_rot, cam_t)
    T_W_O = T_W_C @ np.linalg.inv(T_O_C)
    composition.append({"camera": pose(cam_rot, cam_t), "object": pose(*from_mat(T_W_O))})

F = np.diag([1.0, -1.0, -1.0, 1.0])
T_O_Ccv = T_O_C @ F  # the same mount written for OpenCV camera axes
cv_offset = {"gl": pose(offset_rot, offset_t), "cv_matrix_row_major": T_O_Ccv.flatten().tolist()}

# Calibration from noisy frames.
frames = 25
cams, objs, estimates = [], [], []
for _ in range(frames):
    obj_rot = Rotation.random(random_state=rng)
    obj_t = rng.normal(size=3)
    noise_rot = Rotation.from_rotvec(rng.normal(scale=np.deg2rad(0.5), size=3))
    noise_t = rng.normal(scale=0.002, size=3)
    T_W_O = mat(obj_rot, obj_t)
    T_W_C = T_W_O @ T_O_C @ mat(noise_rot, noise_t)
    cams.append(pose(*from_mat(T_W_C)))
    objs.append(pose(obj_rot, obj_t))
    estimates.append(np.linalg.inv(T_W_O) @ T_W_C)
R_sum = sum(e[:3, :3] for e in estimates)
U, _, Vt = np.linalg.svd(R_sum)
D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
R_mean = U @ D @ Vt
t_mean = np.mean([e[:3, 3] for e in estimates], axis=0)
mean_rot = Rotation.from_matrix(R_mean)
angles = np.array([np.rad2deg((mean_rot.inv() * Rotation.from_matrix(e[:3, :3])).magnitude()) for e in estimates])
dists = np.array([np.linalg.norm(e[:3, 3] - t_mean) for e in estimates])
calibration = {
    "camera_poses": cams,
    "object_poses": objs,
    "mean": pose(mean_rot, t_mean),
    "rotation_spread_deg": {"rms": float(np.sqrt(np.mean(angles**2))), "max": float(angles.max())},
    "translation_spread_m": {"rms": float(np.sqrt(np.mean(dists**2))), "max": float(dists.max())},
}

# y-up → z-up.
R_zy = Rotation.from_euler("x", 90.0, degrees=True)
points = rng.normal(size=(4, 3))
yup = {
    "rotation_xyzw": R_zy.as_quat().tolist(),
    "points_yup": points.tolist(),
    "points_zup": R_zy.apply(points).tolist(),
}

# Resampling: irregular source times (60 Hz with jitter and one dropped frame).
times = np.cumsum(np.concatenate([[0.0], rng.uniform(0.012, 0.021, size=40)]))
times[20:] += 1.0 / 60.0
src_rots = Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.05, size=(times.size, 3)), axis=0))
src_t = np.cumsum(rng.normal(scale=0.01, size=(times.size, 3)), axis=0)
query = np.arange(0.0, times[-1] + 1e-9, 1.0 / 30.0)
slerp = Slerp(times, src_rots)
out_rot = slerp(query)
out_t = np.stack([np.interp(query, times, src_t[:, k]) for k in range(3)], axis=1)
resampling = {
    "fps": 30.0,
    "times": times.tolist(),
    "poses": [pose(r, t) for r, t in zip(src_rots, src_t)],
    "expected": [pose(r, t) for r, t in zip(out_rot, out_t)],
}

OUT.write_text(
    json.dumps(
        {
            "offset": {"matrix_row_major": T_O_C.flatten().tolist(), **cv_offset},
            "composition": composition,
            "calibration": calibration,
            "yup_to_zup": yup,
            "resampling": resampling,
        },
        indent=1,
    )
    + "\n"
)
print(f"wrote {OUT}")
