//! Writers for small mesh files in every supported format, so tests build
//! their fixtures from known geometry instead of committing binaries.

#![allow(dead_code)]

use std::fmt::Write;

/// An axis-aligned box `[lo, hi]` as 8 corners and 12 outward triangles.
pub fn box_mesh(lo: [f32; 3], hi: [f32; 3]) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let mut v = Vec::new();
    for i in 0..8u32 {
        v.push([
            if i & 1 == 0 { lo[0] } else { hi[0] },
            if i & 2 == 0 { lo[1] } else { hi[1] },
            if i & 4 == 0 { lo[2] } else { hi[2] },
        ]);
    }
    let quads = [
        [0, 2, 3, 1], // -z
        [4, 5, 7, 6], // +z
        [0, 1, 5, 4], // -y
        [2, 6, 7, 3], // +y
        [0, 4, 6, 2], // -x
        [1, 3, 7, 5], // +x
    ];
    let mut f = Vec::new();
    for [a, b, c, d] in quads {
        f.push([a, b, c]);
        f.push([a, c, d]);
    }
    (v, f)
}

/// OBJ text; with `quads`, writes each pair of triangles of [`box_mesh`] as one quad.
pub fn obj(positions: &[[f32; 3]], faces: &[[u32; 3]], quads: bool) -> String {
    let mut s = String::from("# test box\no box\n");
    for p in positions {
        writeln!(s, "v {} {} {}", p[0], p[1], p[2]).unwrap();
    }
    if quads {
        for pair in faces.chunks(2) {
            let [a, b, c] = pair[0];
            let d = pair[1][2];
            writeln!(s, "f {} {} {} {}", a + 1, b + 1, c + 1, d + 1).unwrap();
        }
    } else {
        for f in faces {
            writeln!(s, "f {}/1 {}/1 {}/1", f[0] + 1, f[1] + 1, f[2] + 1).unwrap();
        }
    }
    s
}

/// ASCII PLY with an extra normal and colour per vertex (to be skipped).
pub fn ply_ascii(positions: &[[f32; 3]], faces: &[[u32; 3]]) -> String {
    let mut s = format!(
        "ply\r\nformat ascii 1.0\r\ncomment made by a test\r\nelement vertex {}\r\nproperty float x\r\nproperty float y\r\nproperty float z\r\nproperty uchar red\r\nelement face {}\r\nproperty list uchar int vertex_indices\r\nend_header\r\n",
        positions.len(),
        faces.len()
    );
    for p in positions {
        writeln!(s, "{} {} {} 200", p[0], p[1], p[2]).unwrap();
    }
    for f in faces {
        writeln!(s, "3 {} {} {}", f[0], f[1], f[2]).unwrap();
    }
    s
}

/// Binary PLY: doubles or floats, uint or int indices, an extra element
/// before the faces and a list of texture coordinates per face, all to skip.
pub fn ply_binary(
    positions: &[[f32; 3]],
    faces: &[[u32; 3]],
    big_endian: bool,
    double: bool,
) -> Vec<u8> {
    let format = if big_endian {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    };
    let scalar = if double { "double" } else { "float" };
    let header = format!(
        "ply\nformat {format} 1.0\nelement vertex {}\nproperty {scalar} x\nproperty {scalar} y\nproperty {scalar} z\nproperty float nx\nelement material 1\nproperty uchar shade\nelement face {}\nproperty uchar flags\nproperty list uchar uint vertex_indices\nproperty list uchar float texcoord\nend_header\n",
        positions.len(),
        faces.len()
    );
    let mut out = header.into_bytes();
    let put = |bytes: &[u8], out: &mut Vec<u8>| {
        if big_endian {
            out.extend(bytes.iter().rev());
        } else {
            out.extend_from_slice(bytes);
        }
    };
    for p in positions {
        for c in p {
            if double {
                put(&f64::from(*c).to_le_bytes(), &mut out);
            } else {
                put(&c.to_le_bytes(), &mut out);
            }
        }
        put(&0.5f32.to_le_bytes(), &mut out);
    }
    out.push(7);
    for f in faces {
        out.push(1);
        out.push(3);
        for i in f {
            put(&i.to_le_bytes(), &mut out);
        }
        out.push(2);
        put(&0.25f32.to_le_bytes(), &mut out);
        put(&0.75f32.to_le_bytes(), &mut out);
    }
    out
}

/// A node transform for the glTF writers.
#[derive(Clone, Copy)]
pub enum NodeTransform {
    None,
    /// Translation, rotation (xyzw), scale.
    Trs([f64; 3], [f64; 4], [f64; 3]),
    /// Column-major 4×4.
    Matrix([f64; 16]),
}

/// The glTF JSON and binary buffer for one mesh under a parent node with
/// `transform` and a child node carrying the mesh, translated by `child_t`.
fn gltf_parts(
    positions: &[[f32; 3]],
    faces: &[[u32; 3]],
    transform: NodeTransform,
    child_t: [f64; 3],
    uri: Option<String>,
) -> (serde_json::Value, Vec<u8>) {
    let mut bin = Vec::new();
    for f in faces {
        for i in f {
            bin.extend_from_slice(&(*i as u16).to_le_bytes());
        }
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let index_bytes = bin.len();
    for p in positions {
        for c in p {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    let mut parent = serde_json::json!({ "children": [1] });
    match transform {
        NodeTransform::None => {}
        NodeTransform::Trs(t, r, s) => {
            parent["translation"] = serde_json::json!(t);
            parent["rotation"] = serde_json::json!(r);
            parent["scale"] = serde_json::json!(s);
        }
        NodeTransform::Matrix(m) => parent["matrix"] = serde_json::json!(m),
    }
    let mut buffer = serde_json::json!({ "byteLength": bin.len() });
    if let Some(uri) = uri {
        buffer["uri"] = serde_json::json!(uri);
    }
    let json = serde_json::json!({
        "asset": { "version": "2.0" },
        "scene": 0,
        "scenes": [{ "nodes": [0] }],
        "nodes": [parent, { "mesh": 0, "translation": child_t }],
        "meshes": [{ "primitives": [
            { "attributes": { "POSITION": 1 }, "indices": 0 },
            { "attributes": { "POSITION": 1 }, "mode": 1 }
        ] }],
        "accessors": [
            { "bufferView": 0, "componentType": 5123, "count": faces.len() * 3, "type": "SCALAR" },
            { "bufferView": 1, "componentType": 5126, "count": positions.len(), "type": "VEC3" }
        ],
        "bufferViews": [
            { "buffer": 0, "byteOffset": 0, "byteLength": faces.len() * 6 },
            { "buffer": 0, "byteOffset": index_bytes, "byteLength": positions.len() * 12 }
        ],
        "buffers": [buffer]
    });
    (json, bin)
}

/// A GLB container around `json` and `bin`.
pub fn glb_container(json: &serde_json::Value, bin: &[u8]) -> Vec<u8> {
    let mut json_bytes = serde_json::to_vec(json).unwrap();
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    let mut bin = bin.to_vec();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json_bytes.len() + 8 + bin.len();
    let mut out = Vec::new();
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(&0x4E4F534Au32.to_le_bytes());
    out.extend_from_slice(&json_bytes);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(&0x004E4942u32.to_le_bytes());
    out.extend_from_slice(&bin);
    out
}

/// A GLB of one mesh under a transformed parent node.
pub fn glb(
    positions: &[[f32; 3]],
    faces: &[[u32; 3]],
    transform: NodeTransform,
    child_t: [f64; 3],
) -> Vec<u8> {
    let (json, bin) = gltf_parts(positions, faces, transform, child_t, None);
    glb_container(&json, &bin)
}

/// The JSON of a GLB as a value, for tests that break it on purpose.
pub fn glb_json(positions: &[[f32; 3]], faces: &[[u32; 3]]) -> (serde_json::Value, Vec<u8>) {
    gltf_parts(positions, faces, NodeTransform::None, [0.0; 3], None)
}

/// A `.gltf` JSON with the buffer embedded as a base64 data URI.
pub fn gltf_embedded(
    positions: &[[f32; 3]],
    faces: &[[u32; 3]],
    transform: NodeTransform,
    child_t: [f64; 3],
) -> String {
    let (_, bin) = gltf_parts(positions, faces, transform, child_t, None);
    let uri = format!("data:application/octet-stream;base64,{}", base64(&bin));
    let (json, _) = gltf_parts(positions, faces, transform, child_t, Some(uri));
    serde_json::to_string_pretty(&json).unwrap()
}

/// Standard base64 with padding.
pub fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ALPHABET[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}
