"""Writes the small seed corpora for capture-format's fuzz targets
(capture-format/fuzz/corpus/{mesh_obj,mesh_ply,mesh_glb,rig_offset}/).

Seeds named ok_* must load and bad_* must fail; the crate's tests
(tests/mesh_fuzz_corpus.rs, tests/offset_fuzz_corpus.rs) replay every file
and check that. Plain Python, no dependencies:
    python3 tools/gen_capture_fuzz_seeds.py
"""

import base64
import json
import pathlib
import struct

ROOT = pathlib.Path(__file__).resolve().parent.parent / "capture-format/fuzz/corpus"

# A 0.4 x 0.3 x 0.2 m box, y up.
V = [(x, y, z) for z in (-0.1, 0.1) for y in (0.0, 0.3) for x in (-0.2, 0.2)]
QUADS = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
TRIS = [t for a, b, c, d in QUADS for t in ((a, b, c), (a, c, d))]


def write(target, name, data):
    d = ROOT / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(data if isinstance(data, bytes) else data.encode())


def obj_seeds():
    verts = "".join(f"v {x} {y} {z}\n" for x, y, z in V)
    write("mesh_obj", "ok_box_triangles.obj", "o box\n" + verts + "".join(f"f {a+1} {b+1} {c+1}\n" for a, b, c in TRIS))
    write("mesh_obj", "ok_box_quads_groups.obj",
          "# quads, slashes, two groups\n" + verts + "vt 0 0\nvn 0 0 1\ng a\n"
          + "".join(f"f {a+1}/1/1 {b+1}/1/1 {c+1}/1/1 {d+1}/1/1\n" for a, b, c, d in QUADS[:3])
          + "g b\n" + "".join(f"f {a-8} {b-8} {c-8} {d-8}\n" for a, b, c, d in QUADS[3:]))
    write("mesh_obj", "ok_absurd_attribute_indices.obj",
          "v 0 0 0 1 0 0\nv 2 0 0 2\nv 0 1 0\nvt 0.5\nvn 0 0 1\n"
          "f 1/9223372036854775807 2//-9223372036854775807 3/1/1\n")
    write("mesh_obj", "bad_index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n")
    write("mesh_obj", "bad_nan.obj", "v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    write("mesh_obj", "bad_points.obj", verts)


def ply_header(fmt, nv, nf, scalar="float"):
    return (f"ply\nformat {fmt} 1.0\ncomment seed\nelement vertex {nv}\nproperty {scalar} x\n"
            f"property {scalar} y\nproperty {scalar} z\nelement face {nf}\n"
            "property list uchar int vertex_indices\nend_header\n")


def ply_seeds():
    body = "".join(f"{x} {y} {z}\n" for x, y, z in V) + "".join(f"4 {a} {b} {c} {d}\n" for a, b, c, d in QUADS)
    write("mesh_ply", "ok_box_ascii.ply", ply_header("ascii", 8, 6) + body)
    for fmt, e, scalar, code in (("binary_little_endian", "<", "float", "f"), ("binary_big_endian", ">", "double", "d")):
        data = ply_header(fmt, 8, 12, scalar).encode()
        for p in V:
            data += struct.pack(e + code * 3, *p)
        for t in TRIS:
            data += struct.pack(e + "B3i", 3, *t)
        short = "le" if e == "<" else "be"
        write("mesh_ply", f"ok_box_{short}_{scalar}.ply", data)
    write("mesh_ply", "bad_truncated.ply", data[:-7])
    write("mesh_ply", "bad_no_faces.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n")


def gltf_json(byte_length, uri=None):
    buffer = {"byteLength": byte_length}
    if uri:
        buffer["uri"] = uri
    return {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"children": [1], "rotation": [0, 0.3826834, 0, 0.9238795]},
                  {"mesh": 0, "translation": [0.1, 0, 0], "scale": [1, 2, 1]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 1}, "indices": 0}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5123, "count": 36, "type": "SCALAR"},
            {"bufferView": 1, "componentType": 5126, "count": 8, "type": "VEC3"},
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 72},
            {"buffer": 0, "byteOffset": 72, "byteLength": 96},
        ],
        "buffers": [buffer],
    }


def glb_seeds():
    binary = b"".join(struct.pack("<3H", *t) for t in TRIS) + b"".join(struct.pack("<3f", *p) for p in V)
    js = json.dumps(gltf_json(len(binary))).encode()
    js += b" " * (-len(js) % 4)
    total = 12 + 8 + len(js) + 8 + len(binary)
    glb = struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<II", len(js), 0x4E4F534A) + js
    glb += struct.pack("<II", len(binary), 0x004E4942) + binary
    write("mesh_glb", "ok_box.glb", glb)
    uri = "data:application/octet-stream;base64," + base64.b64encode(binary).decode()
    write("mesh_glb", "ok_box_embedded.gltf", json.dumps(gltf_json(len(binary), uri)))
    sparse = gltf_json(len(binary))
    sparse["accessors"][1]["sparse"] = {"count": 1}
    js = json.dumps(sparse).encode()
    js += b" " * (-len(js) % 4)
    total = 12 + 8 + len(js) + 8 + len(binary)
    bad = struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<II", len(js), 0x4E4F534A) + js
    bad += struct.pack("<II", len(binary), 0x004E4942) + binary
    write("mesh_glb", "bad_sparse.glb", bad)
    write("mesh_glb", "bad_truncated.glb", glb[: len(glb) // 2])


def offset_seeds():
    base = {"format": "omomo-rig-offset", "version": 1}
    write("rig_offset", "ok_matrix_gl.json", json.dumps({**base, "camera_axes": "gl", "matrix": [1, 0, 0, 0, 0, 1, 0, 0.05, 0, 0, 1, 0.12, 0, 0, 0, 1]}))
    write("rig_offset", "ok_quat_cv_wxyz.json", json.dumps({**base, "camera_axes": "cv", "translation": [0, 0.05, 0.12], "rotation": [0.9238795, 0.3826834, 0, 0], "rotation_order": "wxyz", "mesh": "box.obj"}))
    write("rig_offset", "ok_quat_xyzw.json", json.dumps({**base, "camera_axes": "gl", "translation": [0.02, 0, -0.3], "rotation": [0, 0, 0.7071, 0.7071]}))
    write("rig_offset", "bad_reflection.json", json.dumps({**base, "camera_axes": "gl", "matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]}))
    write("rig_offset", "bad_version.json", json.dumps({**base, "version": 2, "camera_axes": "gl", "matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]}))


obj_seeds()
ply_seeds()
glb_seeds()
offset_seeds()
print(f"wrote seeds under {ROOT}")
