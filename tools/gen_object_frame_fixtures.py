#!/usr/bin/env python3
"""Writes synthetic captures of one box with a known motion, for the
object-frame and gravity tests (capture-format/tests/object_frame.rs).

The truth: a 0.4 x 0.3 x 0.5 m box (x, y, z of its own z-up frame, origin at
the bottom centre) rests on the floor for 1 s, is lifted, carried 0.8 m while
it turns and tilts up to 20 degrees, and is set down again. A phone is strapped
to its +y side with its image-up axis 12 degrees off the box's up.

Written under capture-format/tests/fixtures/object_frame/:
- the box as the user could have exported it: box_zup.obj (z up),
  box_yup.obj (y up), box.glb (glTF, y up by its specification),
  box_zup_binary.ply (binary little-endian PLY, z up);
- for each mesh file, the rig offset `T_file_cam` and a native object track
  (`kind: object`, `world: zup`, floor plane at 0) *in that file's frame*:
  offset_<mesh>.json, track_<mesh>.json;
- one camera log in ARKit's gravity world (native JSON, floor 1.2 m below
  the session origin, so the floor rule must find it): camera_arkit.json;
- the same camera motion as Record3D writes it (first-camera world, no
  gravity): record3d/metadata.json and capture.r3d (a zip with `metadata`);
- truth.json: output times (30 fps), the box's world vertices per output
  frame (z up, floor 0) and, for Record3D, the true up in its world.

Everything is computed here with scipy's Rotation, independently of the Rust
code. Run:  /work/venv/bin/python tools/gen_object_frame_fixtures.py
(numpy + scipy; deterministic output).
"""

import io
import json
import os
import struct
import zipfile

import numpy as np
from scipy.spatial.transform import Rotation as Rot

OUT = os.path.join(os.path.dirname(__file__), "..", "capture-format", "tests", "fixtures", "object_frame")
CORPUS = os.path.join(os.path.dirname(__file__), "..", "capture-format", "fuzz", "corpus")
# Fixtures that also seed the fuzz corpora (ok_*: they must load).
SEEDS = {"box_zup.obj": "mesh_obj/ok_box_zup_bottom_origin.obj", "box.glb": "mesh_glb/ok_box_spec_y_up.glb",
         "box_zup_binary.ply": "mesh_ply/ok_box_zup_binary.ply", "capture.r3d": "pose_log/ok_record3d_box_carry.r3d"}
RATE_HZ = 60.0
DURATION_S = 5.0
FPS_OUT = 30.0
BOX = np.array([0.4, 0.3, 0.5])
FLOOR_Y_ARKIT = -1.2  # the floor in the ARKit session world
MOUNT_TILT_DEG = 12.0

# y-up file -> z-up object: (x, y, z)_obj = (x, -z, y)_file, a +90 deg turn about x.
OBJ_FROM_YUP = Rot.from_euler("x", 90, degrees=True).as_matrix()
# The ARKit world is y up: (x, y, z)_arkit = (x, z, -y)_zup.
ARKIT_FROM_ZUP = OBJ_FROM_YUP.T


def box_vertices():
    hx, hy = BOX[0] / 2, BOX[1] / 2
    return np.array([[x, y, z] for x in (-hx, hx) for y in (-hy, hy) for z in (0.0, BOX[2])])


def box_faces():
    # Vertex index = 4*ix + 2*iy + iz; outward-facing triangles.
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = []
    for a, b, c, d in quads:
        tris += [(a, b, c), (a, c, d)]
    return np.array(tris)


def smooth(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


def object_motion(t):
    """Object-to-world poses in the z-up world (floor z = 0)."""
    lift = smooth(t - 1.0) - smooth(t - 3.6)
    carry = smooth((t - 1.8) / 1.6)
    pos = np.stack([1.0 + 0.8 * carry, 0.5 + 0.1 * np.sin(0.9 * t) * lift, 0.35 * lift], axis=1)
    # A sub-millimetre sway everywhere: real tracking never repeats a pose
    # exactly (the parsers drop repeated poses as frozen tracking).
    pos[:, 0] += 2e-4 * np.sin(7.0 * t)
    yaw = 0.3 + 0.6 * carry + 2e-4 * np.sin(5.0 * t)
    tilt_x = np.radians(20.0) * lift * np.sin(1.7 * (t - 1.0)) ** 2
    tilt_y = np.radians(8.0) * lift * np.sin(1.1 * (t - 1.0))
    rots = Rot.from_euler("z", yaw[:, None]) * Rot.from_euler("xy", np.stack([tilt_x, tilt_y], axis=1))
    return rots.as_matrix(), pos


def obj_from_cam():
    """The phone on the box's +y face, looking out, image-up 12 deg off the box's up."""
    # GL camera axes in the object frame: x right = +x, y up = +z, looking down -z = +y.
    base = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    roll = Rot.from_euler("z", MOUNT_TILT_DEG, degrees=True).as_matrix()  # about the view axis
    return base @ roll, np.array([0.05, 0.16, 0.35])


def mat4(r, p):
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = p
    return m


def num(v):
    return round(float(v), 10)


def xyzw(r):
    return Rot.from_matrix(r).as_quat()


# Each mesh file and the rotation R_obj_file taking its coordinates to the box frame.
MESHES = {
    "box_zup.obj": np.eye(3),
    "box_yup.obj": OBJ_FROM_YUP,
    "box.glb": OBJ_FROM_YUP,
    "box_zup_binary.ply": np.eye(3),
}


def file_vertices(obj_from_file):
    return box_vertices() @ obj_from_file  # v_file = R^T v_obj, row-wise


def write_obj(path, verts, faces, up):
    lines = [f"# A 0.4 x 0.3 x 0.5 m box in metres, {up} up, origin at the bottom centre."]
    lines += [f"v {v[0]:.6f} {v[1]:.6f} {v[2]:.6f}" for v in verts]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def write_ply(path, verts, faces):
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment z up, metres\n"
        f"element vertex {len(verts)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    body = b"".join(struct.pack("<3f", *v) for v in verts)
    body += b"".join(struct.pack("<B3i", 3, *f) for f in faces)
    with open(path, "wb") as f:
        f.write(header.encode() + body)


def write_glb(path, verts, faces):
    pos = np.asarray(verts, dtype="<f4").tobytes()
    idx = np.asarray(faces, dtype="<u2").reshape(-1).tobytes()
    pad = lambda b, fill=b"\0": b + fill * (-len(b) % 4)
    bin_chunk = pad(pos) + pad(idx)
    doc = {
        "asset": {"version": "2.0", "generator": "omomo tools/gen_object_frame_fixtures.py"},
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "name": "box"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "buffers": [{"byteLength": len(bin_chunk)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": len(pos), "target": 34962},
            {"buffer": 0, "byteOffset": len(pad(pos)), "byteLength": len(idx), "target": 34963},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(verts), "type": "VEC3",
             "min": [float(v) for v in np.min(verts, axis=0)], "max": [float(v) for v in np.max(verts, axis=0)]},
            {"bufferView": 1, "componentType": 5123, "count": int(np.size(faces)), "type": "SCALAR"},
        ],
    }
    json_chunk = pad(json.dumps(doc, separators=(",", ":")).encode(), b" ")
    total = 12 + 8 + len(json_chunk) + 8 + len(bin_chunk)
    out = struct.pack("<4sII", b"glTF", 2, total)
    out += struct.pack("<I4s", len(json_chunk), b"JSON") + json_chunk
    out += struct.pack("<I4s", len(bin_chunk), b"BIN\0") + bin_chunk
    with open(path, "wb") as f:
        f.write(out)


def offset_doc(r, p):
    return {"format": "omomo-rig-offset", "version": 1, "camera_axes": "gl",
            "translation": [num(v) for v in p], "rotation": [num(v) for v in xyzw(r)],
            "rotation_order": "xyzw"}


def main():
    os.makedirs(os.path.join(OUT, "record3d"), exist_ok=True)
    t = np.arange(int(round(DURATION_S * RATE_HZ)) + 1) / RATE_HZ
    r_wo, p_wo = object_motion(t)
    r_oc, p_oc = obj_from_cam()
    faces = box_faces()

    # Meshes, offsets and object tracks, each in its file's frame.
    for name, r_of in MESHES.items():
        stem = name.split(".")[0]
        verts = file_vertices(r_of)
        path = os.path.join(OUT, name)
        if name.endswith(".obj"):
            write_obj(path, verts, faces, "z" if "zup" in name else "y")
        elif name.endswith(".ply"):
            write_ply(path, verts, faces)
        else:
            write_glb(path, verts, faces)
        # T_file_cam = R_file_obj · T_obj_cam.
        r_fc, p_fc = r_of.T @ r_oc, r_of.T @ p_oc
        with open(os.path.join(OUT, f"offset_{stem}.json"), "w") as f:
            json.dump(offset_doc(r_fc, p_fc), f, indent=1)
        frames = []
        for i in range(len(t)):
            r_wf = r_wo[i] @ r_of  # T_W_file = T_W_obj · R_obj_file
            frames.append({"timestamp": num(t[i]), "position": [num(v) for v in p_wo[i]],
                           "orientation": [num(v) for v in xyzw(r_wf)]})
        doc = {"format": "omomo-pose-log", "version": 1, "kind": "object", "time_unit": "s",
               "world": "zup", "floor_planes": [{"height": 0.0}], "frames": frames}
        with open(os.path.join(OUT, f"track_{stem}.json"), "w") as f:
            json.dump(doc, f)

    # Camera poses T_W_C = T_W_O · T_O_C, z-up world; then ARKit's y-up world.
    r_wc = r_wo @ r_oc
    p_wc = p_wo + np.einsum("nij,j->ni", r_wo, p_oc)
    r_ac = ARKIT_FROM_ZUP @ r_wc
    p_ac = p_wc @ ARKIT_FROM_ZUP.T + [0.0, FLOOR_Y_ARKIT, 0.0]
    frames = [{"timestamp": num(100.0 + t[i]),
               "transform": [num(v) for v in mat4(r_ac[i], p_ac[i]).reshape(-1)],
               "tracking_state": "normal"} for i in range(len(t))]
    doc = {"format": "omomo-pose-log", "version": 1, "kind": "camera", "time_unit": "s",
           "camera_axes": "gl", "world": "arkit", "frames": frames}
    with open(os.path.join(OUT, "camera_arkit.json"), "w") as f:
        json.dump(doc, f)

    # Record3D: camera poses relative to the first camera (GL axes).
    inv0 = np.linalg.inv(mat4(r_wc[0], p_wc[0]))
    rel = [inv0 @ mat4(r_wc[i], p_wc[i]) for i in range(len(t))]
    poses = [[num(v) for v in list(xyzw(m[:3, :3])) + list(m[:3, 3])] for m in rel]
    meta = {"w": 720, "h": 960, "dw": 192, "dh": 256, "fps": 60,
            "K": [1400.0, 0, 0, 0, 1400.0, 0, 360.0, 480.0, 1], "initPose": [0, 0, 0, 1, 0, 0, 0],
            "frameTimestamps": [num(v) for v in t], "poses": poses, "cameraType": 1}
    text = json.dumps(meta)
    with open(os.path.join(OUT, "record3d", "metadata.json"), "w") as f:
        f.write(text)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        info = zipfile.ZipInfo("metadata", date_time=(2026, 1, 1, 0, 0, 0))
        z.writestr(info, text, zipfile.ZIP_DEFLATED)
    with open(os.path.join(OUT, "capture.r3d"), "wb") as f:
        f.write(buf.getvalue())
    true_up_r3d = r_wc[0].T @ np.array([0.0, 0.0, 1.0])  # world +z in the first camera's frame

    # Truth at the output frames (every other 60 Hz sample).
    k_out = np.arange(0, len(t), int(RATE_HZ / FPS_OUT))
    world = [(box_vertices() @ r_wo[k].T + p_wo[k]).tolist() for k in k_out]
    truth = {"fps": FPS_OUT, "times_s": [num(t[k]) for k in k_out], "box_size_m": BOX.tolist(),
             "mount_tilt_deg": MOUNT_TILT_DEG, "record3d_up_in_world": [num(v) for v in true_up_r3d],
             "world_vertices": [[[num(c) for c in v] for v in frame] for frame in world]}
    with open(os.path.join(OUT, "truth.json"), "w") as f:
        json.dump(truth, f)
    for name, seed in SEEDS.items():
        with open(os.path.join(OUT, name), "rb") as src, open(os.path.join(CORPUS, seed), "wb") as dst:
            dst.write(src.read())


if __name__ == "__main__":
    main()
