#!/usr/bin/env python3
"""Writes synthetic pose-log fixtures for the formats without real samples.

Each fixture folder under capture-format/tests/fixtures/poselog/<name>/ holds
the export as the app writes it in `export/`, plus `expected.json`: the trajectory the
parser must return (camera-to-world, GL camera axes, in the format's world,
seconds from the first kept frame), computed here with scipy's Rotation as
an independent reference for the conventions (CV flip, quaternion order,
row-major layouts, Record3D's first-camera world, nerfstudio's z-up
permutation).

Run:  /work/venv/bin/python tools/gen_poselog_fixtures.py
(numpy + scipy; output is deterministic).
"""

import io
import json
import os
import shutil
import zipfile

import numpy as np
from scipy.spatial.transform import Rotation as Rot

ROOT = os.path.join(os.path.dirname(__file__), "..", "capture-format", "tests", "fixtures", "poselog")
CORPUS = os.path.join(os.path.dirname(__file__), "..", "capture-format", "fuzz", "corpus", "pose_log")
FLIP = np.diag([1.0, -1.0, -1.0])  # GL <-> CV camera axes, R_cv = R_gl @ FLIP
# nerfstudio's Polycam/ARKit permutation: (x, y, z)_ns = (z, x, y)_arkit.
NS_PERM = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def trajectory(n, rate_hz, t0, seed, pitch0=-0.25, portrait=False):
    """A handheld capture: camera GL axes, ARKit y-up world; landscape with the
    front camera on the left (ARKit's reference hold), or upright portrait
    (camera x, the long axis, pointing down). pitch0 < 0 looks down."""
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(n) / rate_hz
    s = np.arange(n) / rate_hz
    yaw = 0.6 * s + 0.1 * np.sin(1.3 * s)
    pitch = pitch0 + 0.05 * np.sin(0.7 * s)
    roll = 0.04 * np.sin(2.1 * s) + (-np.pi / 2 if portrait else 0.0)
    rots = Rot.from_euler("YXZ", np.stack([yaw, pitch, roll], axis=1))
    pos = np.stack([np.sin(0.6 * s), 0.05 * np.sin(1.1 * s), 1.0 - np.cos(0.6 * s)], axis=1)
    pos += rng.normal(scale=1e-3, size=pos.shape)
    return t, rots.as_matrix(), pos


def xyzw(mats):
    q = Rot.from_matrix(mats).as_quat()  # scipy order x, y, z, w
    return q


def expected(name, fmt, source_file, times, mats, pos, origin, extra=None, intrinsics=None):
    frames = []
    for i, (tt, r, p) in enumerate(zip(times, mats, pos)):
        f = {"t": round(float(tt - times[0]), 10), "q": [round(float(v), 10) for v in xyzw(r)],
             "p": [round(float(v), 10) for v in p]}
        if intrinsics is not None:
            f["k"] = [round(float(v), 6) for v in intrinsics[i]]
        frames.append(f)
    doc = {"format": fmt, "source_file": source_file, "time_origin_s": float(origin), "frames": frames}
    doc.update(extra or {})
    path = os.path.join(ROOT, name, "expected.json")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w", newline="\n") as f:
        f.write(json.dumps(doc, separators=(",", ":")))


def write(name, rel, text, newline="\n"):
    """Writes one file of the export, under <name>/export/."""
    path = os.path.join(ROOT, name, "export", rel)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w", newline=newline) as f:
        f.write(text)


def row_major(r, p):
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = p
    return m


def num(v):
    return float(f"{v:.9f}")


def native_camera():
    t, r, p = trajectory(90, 60.0, 1000.25, 1)
    frames = []
    for i in range(len(t)):
        f = {"timestamp": num(t[i])}
        if i % 2 == 0:
            f["transform"] = [num(v) for v in row_major(r[i], p[i]).reshape(-1)]
        else:
            f["position"] = [num(v) for v in p[i]]
            f["orientation"] = [num(v) for v in xyzw(r[i])]
        f["intrinsics"] = {"fx": 1450.0 + i, "fy": 1450.0 + i, "cx": 960.0, "cy": 720.0, "width": 1920, "height": 1440}
        f["tracking_state"] = "limited" if i in (40, 41) else "normal"
        frames.append(f)
    doc = {"format": "omomo-pose-log", "version": 1, "kind": "camera", "time_unit": "s",
           "camera_axes": "gl", "world": "arkit", "frames": frames, "floor_planes": [{"height": -1.4}]}
    write("native_camera", "capture.json", json.dumps(doc))
    keep = [i for i in range(len(t)) if i not in (40, 41)]
    k = [[1450.0 + i, 1450.0 + i, 960.0, 720.0] for i in keep]
    expected("native_camera", "native", "capture.json", t[keep], r[keep], p[keep], t[0],
             {"gaps": 1, "dropped": {"TrackingNotNormal": 2}, "tracking_loss": 1, "floor_heights": [-1.4]},
             intrinsics=k)


def native_object_jsonl():
    rng = np.random.default_rng(2)
    n = 60
    t = 5000.0 + np.arange(n) * (1000.0 / 30.0)  # milliseconds
    rots = Rot.from_rotvec(np.cumsum(rng.normal(scale=0.05, size=(n, 3)), axis=0)).as_matrix()
    pos = np.cumsum(rng.normal(scale=0.01, size=(n, 3)), axis=0) + [0.0, 0.0, 0.4]
    lines = [json.dumps({"format": "omomo-pose-log", "version": 1, "kind": "object", "time_unit": "ms",
                         "world": "zup", "floor_planes": [{"height": 0.0}]})]
    for i in range(n):
        q = xyzw(rots[i])
        if i % 7 == 3:
            q = -q  # the same rotation; the parser must keep one hemisphere
        lines.append(json.dumps({"timestamp": num(t[i]), "position": [num(v) for v in pos[i]],
                                 "orientation": [num(v) for v in q]}))
    write("native_object_jsonl", "object_track.jsonl", "\n".join(lines) + "\n")
    expected("native_object_jsonl", "native-jsonl", "object_track.jsonl", t * 1e-3, rots, pos, t[0] * 1e-3,
             {"kind": "object", "world": "zup", "gaps": 0, "floor_heights": [0.0]})


def native_cv_inferred_unit():
    t, r, p = trajectory(50, 30.0, 65000.5, 3)
    ns = np.round(t * 1e9)
    frames = [{"timestamp": int(ns[i]), "transform": [num(v) for v in row_major(r[i] @ FLIP, p[i]).reshape(-1)]}
              for i in range(len(t))]
    doc = {"format": "omomo-pose-log", "version": 1, "kind": "camera", "camera_axes": "cv", "frames": frames}
    write("native_cv_ns", "poses.json", json.dumps(doc))
    expected("native_cv_ns", "native", "poses.json", ns * 1e-9, r, p, ns[0] * 1e-9,
             {"gaps": 0, "time_unit": "ns", "warnings_contain": ["inferred ns"]})


def stray7():
    t, r, p = trajectory(90, 60.0, 0.0, 4)
    q = xyzw(r @ FLIP)
    q[30:45] *= -1.0  # a sign flip, as in the Husseinhhameed sample
    rows = [", ".join(f"{v:.9f}" for v in list(p[i]) + list(q[i])) for i in range(len(t))]
    write("stray7", "odometry.csv", "\n".join(rows))  # no final newline
    expected("stray7", "stray-scanner", "odometry.csv", t, r, p, 0.0,
             {"gaps": 0, "warnings_contain": ["assumed 60 Hz"],
              "conventions_contain": ["in CV camera axes converted to GL (stray 7-column, detected: "
                                      "image-down points to world down in the CV reading on 100% of frames"]})


def stray7_gl(name, seed, portrait):
    """The oldest app releases wrote the raw ARKit quaternion (GL camera axes):
    the parser must tell from the data (image-down, or in portrait the view
    direction, toward the floor) and read it without the CV flip."""
    t, r, p = trajectory(90, 60.0, 0.0, seed, pitch0=-0.5 if portrait else -0.25, portrait=portrait)
    q = xyzw(r)
    rows = [", ".join(f"{v:.9f}" for v in list(p[i]) + list(q[i])) for i in range(len(t))]
    write(name, "odometry.csv", "\n".join(rows) + "\n")
    cue = "the camera looks up in the CV reading" if portrait else "image-down points to world up in the CV reading"
    expected(name, "stray-scanner", "odometry.csv", t, r, p, 0.0,
             {"gaps": 0, "warnings_contain": ["assumed 60 Hz", "read as GL (ARKit) camera axes"],
              "conventions_contain": ["read as GL (ARKit) camera axes", cue + " on 100% of frames"]})


def stray9():
    t, r, p = trajectory(90, 60.0, 65575.597600791, 5)
    q = xyzw(r @ FLIP)
    lines = ["timestamp, frame, x, y, z, qx, qy, qz, qw"]
    order = list(range(len(t)))
    order[20], order[21] = order[21], order[20]  # one row out of order
    for i in order:
        vals = [f"{t[i]:.9f}", f"{i:06d}"] + [f"{v:.9f}" for v in list(p[i]) + list(q[i])]
        lines.append(", ".join(vals))
        if i == 50:
            lines.append(", ".join(vals))  # a duplicated row
    nan_row = ", ".join([f"{t[-1] + 1 / 60:.9f}", "000090"] + ["nan"] * 7)
    lines.append(nan_row)  # tracking lost at the end
    write("stray9", "odometry.csv", "\r\n".join(lines) + "\r\n")
    write("stray9", "camera_matrix.csv", "1597.4362, 0.0, 955.3694\n0.0, 1597.4362, 717.7071\n0.0, 0.0, 1.0")
    k = [[1597.4362, 1597.4362, 955.3694, 717.7071]] * len(t)
    expected("stray9", "stray-scanner", "odometry.csv", t, r, p, t[0],
             {"gaps": 0, "dropped": {"Duplicate": 1, "NanPose": 1}, "tracking_loss": 1,
              "warnings_contain": ["sorted into place", "camera_matrix.csv"]}, intrinsics=k)


def record3d_new_keys():
    t, r, p = trajectory(60, 60.0, 0.0, 6)
    ts = 12.5 + np.arange(len(t)) / 60.0
    ts[40:] += 0.05  # dropped capture frames: a gap
    t0 = row_major(r[0], p[0])
    inv0 = np.linalg.inv(t0)
    rel = [inv0 @ row_major(r[i], p[i]) for i in range(len(t))]
    rr = np.array([m[:3, :3] for m in rel])
    pp = np.array([m[:3, 3] for m in rel])
    q = xyzw(rr)
    poses = [[num(v) for v in list(q[i]) + list(pp[i])] for i in range(len(t))]
    coeffs = [[1400.0 + 0.5 * i, 1400.0 + 0.5 * i, 360.0, 480.0] for i in range(len(t))]
    doc = {"w": 720, "h": 960, "dw": 192, "dh": 256, "fps": 60,
           "K": [1400.0, 0, 0, 0, 1400.0, 0, 360.0, 480.0, 1],
           "initPose": [0, 0, 0, 1, 0, 0, 0], "frameTimestamps": [num(v) for v in ts],
           "perFrameIntrinsicCoeffs": coeffs, "poses": poses, "cameraType": 1}
    write("record3d_new", "metadata.json", json.dumps(doc))
    expected("record3d_new", "record3d", "metadata.json", ts, rr, pp, ts[0],
             {"world": "first-camera", "gaps": 1}, intrinsics=coeffs)


def polycam_corrected():
    n = 30
    t, r, p = trajectory(n, 2.0, 9995.0, 7)  # µs stems cross 10^10: string order is wrong
    us = np.round(t * 1e6).astype(np.int64)
    rng = np.random.default_rng(7)
    for folder, offset in (("corrected_cameras", 0.0), ("cameras", 0.05)):
        for i in range(n):
            d = {f"t_{a}{b}": num(r[i][a][b]) for a in range(3) for b in range(3)}
            for a in range(3):
                d[f"t_{a}3"] = num(p[i][a] + offset)
            d.update({"fx": 721.0 + 0.1 * i, "fy": 721.0 + 0.1 * i, "cx": 512.0, "cy": 384.0,
                      "width": 1024, "height": 768, "blur_score": 250.0, "manual_keyframe": False,
                      "angular_velocity": 3.4028235e38, "timestamp": int(us[i])})
            if i % 3 == 0:
                d["center_depth"] = 0.75
            if i == 5:
                del d["timestamp"]  # the file stem carries it
            keys = list(d)
            rng.shuffle(keys)
            text = "{\n" + ",\n".join(f'  "{k}" : {json.dumps(d[k])}' for k in keys) + "\n}"
            write("polycam_corrected", f"keyframes/{folder}/{us[i]}.json", text)
    k = [[721.0 + 0.1 * i, 721.0 + 0.1 * i, 512.0, 384.0] for i in range(n)]
    expected("polycam_corrected", "polycam-raw", "keyframes/corrected_cameras", us * 1e-6, r, p, us[0] * 1e-6,
             {"gaps": 0}, intrinsics=k)


def nerfstudio():
    n = 40
    _, r, p = trajectory(n, 30.0, 0.0, 8)
    r_ns = np.einsum("ij,njk->nik", NS_PERM, r)
    p_ns = p @ NS_PERM.T
    order = np.random.default_rng(8).permutation(n)
    frames = [{"file_path": f"images/frame_{i + 1:05d}.png",
               "transform_matrix": [[num(v) for v in row] for row in row_major(r_ns[i], p_ns[i])]}
              for i in order]
    doc = {"camera_model": "OPENCV", "fl_x": 1100.0, "fl_y": 1100.0, "cx": 480.0, "cy": 360.0,
           "w": 960, "h": 720, "frames": frames, "orientation_override": "none"}
    write("nerfstudio", "transforms.json", json.dumps(doc, indent=2))
    t = np.arange(n) / 30.0
    k = [[1100.0, 1100.0, 480.0, 360.0]] * n
    expected("nerfstudio", "nerfstudio", "transforms.json", t, r_ns, p_ns, 0.0,
             {"world": "zup", "gaps": 0, "warnings_contain": ["assumed 30 Hz"]}, intrinsics=k)


def nerfcapture():
    n = 50
    t, r, p = trajectory(n, 60.0, 70123.25, 9)
    order = np.random.default_rng(9).permutation(n)  # frames written asynchronously
    frames = [{"file_path": f"images/{i}", "depth_path": f"images/{i}.depth.png",
               "transform_matrix": [[num(v) for v in row] for row in row_major(r[i], p[i])],
               "timestamp": num(t[i]), "fl_x": 1444.0, "fl_y": 1444.0, "cx": 960.0, "cy": 720.0,
               "w": 1920, "h": 1440} for i in order]
    doc = {"w": 1920, "h": 1440, "fl_x": 1444.0, "fl_y": 1444.0, "cx": 960.0, "cy": 720.0,
           "depth_integer_scale": 1.0, "depth_source": "lidar", "frames": frames}
    write("nerfcapture", "transforms.json", json.dumps(doc))
    k = [[1444.0, 1444.0, 960.0, 720.0]] * n
    expected("nerfcapture", "nerfcapture", "transforms.json", t, r, p, t[0], {"gaps": 0}, intrinsics=k)


def scanner3d():
    n = 40
    t, r, p = trajectory(n, 60.0, 1234.5, 10)
    keep = [i for i in range(n) if not 20 <= i < 24]  # missing frame files: a gap
    for i in keep:
        m = row_major(r[i], p[i])
        k = [1500.0, 0.0, 960.0, 0.0, 1500.0 + i, 720.0, 0.0, 0.0, 1.0]
        d = {"cameraPoseARFrame": [num(v) for v in m.reshape(-1)], "intrinsics": k,
             "projectionMatrix": [1.5, 0, 0, 0, 0, 2.0, 0, 0, 0, 0, -1, -0.002, 0, 0, -1, 0],
             "time": num(t[i]), "frame_index": i, "motionQuality": 0.9,
             "averageAngularVelocity": 0.1, "averageVelocity": 0.2, "exposureDuration": 0.01}
        write("scanner3d", f"frame_{i:05d}.json", json.dumps(d))
    write("scanner3d", "info.json", json.dumps({"device": "iPhone", "frames": n}))
    k = [[1500.0, 1500.0 + i, 960.0, 720.0] for i in keep]
    expected("scanner3d", "3d-scanner-app", ".", t[keep], r[keep], p[keep], t[0], {"gaps": 1}, intrinsics=k)


def fixture_text(name, rel):
    with open(os.path.join(ROOT, name, "export", rel), newline="") as f:
        return f.read()


def head_lines(text, n):
    keep = text.splitlines(keepends=True)[:n]
    return "".join(keep)


def short_frames(name, rel, n):
    doc = json.loads(fixture_text(name, rel))
    doc["frames"] = doc["frames"][:n]
    return json.dumps(doc)


def zipped(entries):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for entry_name, data in entries:
            info = zipfile.ZipInfo(entry_name, date_time=(2024, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, data)
    return buf.getvalue()


def fuzz_corpus():
    """Small seeds for the `pose_log` fuzz target: ok_* must parse, bad_* must fail."""
    if os.path.isdir(CORPUS):
        shutil.rmtree(CORPUS)
    os.makedirs(CORPUS)
    t, r, p = trajectory(4, 60.0, 65575.5976, 11)
    q_cv = xyzw(r @ FLIP)
    q_gl = xyzw(r)
    stray15 = "timestamp, frame, x, y, z, qx, qy, qz, qw, fx, fy, cx, cy, distortion_center_x, distortion_center_y\n"
    adl = "# Created at 2024-01-01 00:00:00 synthetic \n"
    ios = ""
    for i in range(3):
        pose = ", ".join(f"{v:.8f}" for v in list(p[i]) + list(q_cv[i]))
        stray15 += f"{t[i]:.9f}, {i:06d}, {pose}, 1600.5, 1600.5, 955.25, 717.75, , \n"
        m = row_major(r[i], p[i])[:3].reshape(-1)
        adl += f"{t[i] * 1e9:.0f} " + " ".join(f"{v:.6f}" for v in m) + " \n"
        w = [q_gl[i][3], q_gl[i][0], q_gl[i][1], q_gl[i][2]]
        ios += f"{t[i] + 1.6e9:.6f}," + ",".join(f"{v:.6f}" for v in list(p[i]) + w) + "\r\n"
    rel = np.linalg.inv(row_major(r[0], p[0]))
    r3d_poses = []
    for i in range(3):
        m = rel @ row_major(r[i], p[i])
        r3d_poses.append([num(v) for v in list(xyzw(m[:3, :3])) + list(m[:3, 3])])
    r3d = json.dumps({"h": 960, "w": 720, "fps": 60, "K": [726.0, 0, 0, 0, 726.0, 0, 361.0, 484.0, 1],
                      "poses": r3d_poses})
    polycam = sorted(os.listdir(os.path.join(ROOT, "polycam_corrected", "export", "keyframes", "corrected_cameras")))[:3]
    scanner = sorted(f for f in os.listdir(os.path.join(ROOT, "scanner3d", "export")) if f.startswith("frame_"))[:3]
    seeds = {
        "ok_stray15.csv": stray15,
        "ok_stray9_crlf.csv": head_lines(fixture_text("stray9", "odometry.csv"), 5),
        "ok_stray7.csv": head_lines(fixture_text("stray7", "odometry.csv"), 4),
        "ok_stray7_gl.csv": head_lines(fixture_text("stray7_gl", "odometry.csv"), 4),
        "ok_stray7_gl_portrait.csv": head_lines(fixture_text("stray7_gl_portrait", "odometry.csv"), 4),
        "ok_arkit_data_logger.txt": adl,
        "ok_ios_logger.txt": ios,
        "ok_native.json": short_frames("native_camera", "capture.json", 3),
        "ok_native.jsonl": head_lines(fixture_text("native_object_jsonl", "object_track.jsonl"), 4),
        "ok_record3d.json": r3d,
        "ok_nerfstudio.json": short_frames("nerfstudio", "transforms.json", 3),
        "ok_nerfcapture.json": short_frames("nerfcapture", "transforms.json", 3),
        "ok_record3d.r3d": zipped([("metadata", r3d), ("rgbd/0.jpg", b"\xff\xd8\xff")]),
        "ok_polycam.zip": zipped([(f"keyframes/corrected_cameras/{n}",
                                   fixture_text("polycam_corrected", f"keyframes/corrected_cameras/{n}"))
                                  for n in polycam]),
        "ok_scanner3d.zip": zipped([(f"scan/{n}", fixture_text("scanner3d", n)) for n in scanner]),
        "bad_empty.csv": "",
        "bad_one_frame.csv": head_lines(stray15, 2),
        "bad_wrong_columns.csv": stray15 + "65575.7, 000003, 1, 2, 3\n" + head_lines(stray15, 2)[-200:],
        "bad_all_nan.csv": "timestamp, frame, x, y, z, qx, qy, qz, qw\n" +
                           "".join(f"{i}.5, {i}, nan, nan, nan, nan, nan, nan, nan\n" for i in range(3)),
        "bad_truncated.zip": zipped([("odometry.csv", stray15)])[:-30],
        "bad_traversal.zip": zipped([("../odometry.csv", stray15)]),
    }
    for name, data in seeds.items():
        mode = "wb" if isinstance(data, bytes) else "w"
        with open(os.path.join(CORPUS, name), mode, **({} if mode == "wb" else {"newline": ""})) as f:
            f.write(data)


def main():
    if os.path.isdir(ROOT):
        shutil.rmtree(ROOT)
    native_camera()
    native_object_jsonl()
    native_cv_inferred_unit()
    stray7()
    stray7_gl("stray7_gl", 12, portrait=False)
    stray7_gl("stray7_gl_portrait", 13, portrait=True)
    stray9()
    record3d_new_keys()
    polycam_corrected()
    nerfstudio()
    nerfcapture()
    scanner3d()
    fuzz_corpus()


if __name__ == "__main__":
    main()
