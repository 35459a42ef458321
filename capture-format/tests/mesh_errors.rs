//! Every malformed mesh fails with its own specific error (a table test).

mod mesh_fixtures;

use capture_format::mesh::{MeshError, MeshOptions, load_mesh};
use mesh_fixtures::*;

fn kind(e: &MeshError) -> &'static str {
    match e {
        MeshError::UnknownFormat { .. } => "UnknownFormat",
        MeshError::Empty { .. } => "Empty",
        MeshError::NoFaces { .. } => "NoFaces",
        MeshError::TooManyVertices { .. } => "TooManyVertices",
        MeshError::NonFiniteVertex { .. } => "NonFiniteVertex",
        MeshError::FaceIndexOutOfRange { .. } => "FaceIndexOutOfRange",
        MeshError::ZeroSize { .. } => "ZeroSize",
        MeshError::Obj { .. } => "Obj",
        MeshError::PlyHeader { .. } => "PlyHeader",
        MeshError::PlyData { .. } => "PlyData",
        MeshError::Glb { .. } => "Glb",
        MeshError::GltfJson { .. } => "GltfJson",
        MeshError::Gltf { .. } => "Gltf",
        MeshError::GltfUnsupported { .. } => "GltfUnsupported",
        _ => "other",
    }
}

const TRI: &str = "v 0 0 0\nv 0.5 0 0\nv 0 0.5 0\n";

fn ply_header(vertices: usize, faces: Option<usize>) -> String {
    let mut s = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {vertices}\nproperty float x\nproperty float y\nproperty float z\n"
    );
    if let Some(faces) = faces {
        s.push_str(&format!(
            "element face {faces}\nproperty list uchar int vertex_indices\n"
        ));
    }
    s.push_str("end_header\n");
    s
}

fn ply_tri(coords: [f32; 9], indices: [i32; 3]) -> Vec<u8> {
    let mut out = ply_header(3, Some(1)).into_bytes();
    for c in coords {
        out.extend_from_slice(&c.to_le_bytes());
    }
    out.push(3);
    for i in indices {
        out.extend_from_slice(&i.to_le_bytes());
    }
    out
}

const GOOD: [f32; 9] = [0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.5, 0.0];

/// A valid GLB of a box with its JSON changed by `edit`.
fn glb_with(edit: impl Fn(&mut serde_json::Value)) -> Vec<u8> {
    let (v, f) = box_mesh([0.0; 3], [0.3; 3]);
    let (mut json, bin) = glb_json(&v, &f);
    edit(&mut json);
    glb_container(&json, &bin)
}

#[test]
fn malformed_meshes_fail_with_specific_errors() {
    let (v, f) = box_mesh([0.0; 3], [0.3; 3]);
    let good_glb = glb(&v, &f, NodeTransform::None, [0.0; 3]);
    let mut nan_glb = good_glb.clone();
    // The first position float sits after the 36 u16 indices in the BIN chunk.
    let bin_start = nan_glb.len() - (36 * 2 + 8 * 12);
    nan_glb[bin_start + 72..bin_start + 76].copy_from_slice(&f32::NAN.to_le_bytes());

    let cases: Vec<(&str, &str, Vec<u8>, &str)> = vec![
        ("unknown extension", "mesh.stl", b"solid x".to_vec(), "UnknownFormat"),
        ("empty obj", "a.obj", Vec::new(), "Empty"),
        ("comments only", "a.obj", b"# nothing\n\n".to_vec(), "Empty"),
        ("vertices only", "a.obj", TRI.as_bytes().to_vec(), "NoFaces"),
        ("nan vertex", "a.obj", b"v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(), "NonFiniteVertex"),
        ("inf vertex", "a.obj", b"v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(), "NonFiniteVertex"),
        ("face past end", "a.obj", format!("{TRI}f 1 2 4\n").into_bytes(), "FaceIndexOutOfRange"),
        ("negative face past start", "a.obj", format!("{TRI}f -1 -2 -4\n").into_bytes(), "FaceIndexOutOfRange"),
        ("bad number", "a.obj", b"v a b c\nf 1 1 1\n".to_vec(), "Obj"),
        ("not utf-8", "a.obj", b"v 0 0 0\xff\n".to_vec(), "Obj"),
        ("single point", "a.obj", b"v 1 1 1\nv 1 1 1\nv 1 1 1\nf 1 2 3\n".to_vec(), "ZeroSize"),
        ("ply no end_header", "a.ply", b"ply\nformat ascii 1.0\nelement vertex 0\n".to_vec(), "PlyHeader"),
        ("ply no format", "a.ply", b"ply\nelement vertex 0\nend_header\n".to_vec(), "PlyHeader"),
        ("ply unknown type", "a.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n".to_vec(), "PlyHeader"),
        ("ply float list count", "a.ply", b"ply\nformat ascii 1.0\nelement face 1\nproperty list float int vertex_indices\nend_header\n".to_vec(), "PlyHeader"),
        ("ply property first", "a.ply", b"ply\nformat ascii 1.0\nproperty float x\nend_header\n".to_vec(), "PlyHeader"),
        ("ply missing z", "a.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n".to_vec(), "PlyHeader"),
        ("ply face without indices", "a.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty uchar flags\nend_header\n0 0 0\n1\n".to_vec(), "PlyHeader"),
        ("ply truncated", "a.ply", { let b = ply_tri(GOOD, [0, 1, 2]); b[..b.len() - 5].to_vec() }, "PlyData"),
        ("ply ascii not a number", "a.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 zero 0\n".to_vec(), "PlyData"),
        ("ply ascii fractional count", "a.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n2.5 0 1 2\n".to_vec(), "PlyData"),
        ("ply index past end", "a.ply", ply_tri(GOOD, [0, 1, 3]), "FaceIndexOutOfRange"),
        ("ply negative index", "a.ply", ply_tri(GOOD, [0, -1, 2]), "FaceIndexOutOfRange"),
        ("ply nan", "a.ply", ply_tri([f32::NAN, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.5, 0.0], [0, 1, 2]), "NonFiniteVertex"),
        ("ply point cloud", "splat.ply", { let mut b = ply_header(3, None).into_bytes(); for c in GOOD { b.extend_from_slice(&c.to_le_bytes()); } b }, "NoFaces"),
        ("ply zero vertices", "a.ply", ply_header(0, Some(0)).into_bytes(), "Empty"),
        ("glb wrong magic", "a.glb", b"GLTF\x02\0\0\0\x0c\0\0\0".to_vec(), "Glb"),
        ("glb version 1", "a.glb", b"glTF\x01\0\0\0\x0c\0\0\0".to_vec(), "Glb"),
        ("glb length past end", "a.glb", b"glTF\x02\0\0\0\xff\0\0\0".to_vec(), "Glb"),
        ("glb truncated chunk", "a.glb", { let mut b = good_glb.clone(); b[12] = 0xff; b[13] = 0xff; b }, "Glb"),
        ("glb no chunks", "a.glb", b"glTF\x02\0\0\0\x0c\0\0\0".to_vec(), "Glb"),
        ("gltf bad json", "a.gltf", b"{\"asset\": ".to_vec(), "GltfJson"),
        ("gltf wrong field type", "a.gltf", br#"{"nodes": [{"mesh": "zero"}]}"#.to_vec(), "GltfJson"),
        ("gltf nothing", "a.gltf", br#"{"asset": {"version": "2.0"}}"#.to_vec(), "Empty"),
        ("gltf external buffer", "a.gltf", br#"{"buffers": [{"byteLength": 4, "uri": "mesh.bin"}]}"#.to_vec(), "GltfUnsupported"),
        ("gltf bad base64", "a.gltf", br#"{"buffers": [{"byteLength": 4, "uri": "data:application/octet-stream;base64,@@@@"}]}"#.to_vec(), "Gltf"),
        ("gltf short buffer", "a.gltf", br#"{"buffers": [{"byteLength": 40, "uri": "data:application/octet-stream;base64,AAAA"}]}"#.to_vec(), "Gltf"),
        ("glb draco", "a.glb", glb_with(|j| j["extensionsRequired"] = serde_json::json!(["KHR_draco_mesh_compression"])), "GltfUnsupported"),
        ("glb sparse", "a.glb", glb_with(|j| j["accessors"][1]["sparse"] = serde_json::json!({"count": 1})), "GltfUnsupported"),
        ("glb quantised positions", "a.glb", glb_with(|j| j["accessors"][1]["componentType"] = 5123.into()), "GltfUnsupported"),
        ("glb index past end", "a.glb", glb_with(|j| j["accessors"][1]["count"] = 4.into()), "FaceIndexOutOfRange"),
        ("glb accessor past view", "a.glb", glb_with(|j| j["accessors"][1]["count"] = 100.into()), "Gltf"),
        ("glb view past buffer", "a.glb", glb_with(|j| j["bufferViews"][1]["byteLength"] = 100_000.into()), "Gltf"),
        ("glb missing accessor", "a.glb", glb_with(|j| j["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = 9.into()), "Gltf"),
        ("glb float indices", "a.glb", glb_with(|j| j["accessors"][0]["componentType"] = 5126.into()), "Gltf"),
        ("glb position not vec3", "a.glb", glb_with(|j| j["accessors"][1]["type"] = "VEC2".into()), "Gltf"),
        ("glb node cycle", "a.glb", glb_with(|j| j["nodes"][1]["children"] = serde_json::json!([0])), "Gltf"),
        ("glb missing node", "a.glb", glb_with(|j| j["scenes"][0]["nodes"] = serde_json::json!([7])), "Gltf"),
        ("glb missing mesh", "a.glb", glb_with(|j| j["nodes"][1]["mesh"] = 3.into()), "Gltf"),
        ("glb zero quaternion", "a.glb", glb_with(|j| j["nodes"][0]["rotation"] = serde_json::json!([0, 0, 0, 0])), "Gltf"),
        ("glb only lines", "a.glb", glb_with(|j| j["meshes"][0]["primitives"][0]["mode"] = 1.into()), "Empty"),
        ("glb nan position", "a.glb", nan_glb, "NonFiniteVertex"),
    ];
    let mut failures = Vec::new();
    for (label, name, bytes, expected) in &cases {
        match load_mesh(name, bytes, &MeshOptions::default()) {
            Ok(_) => failures.push(format!("{label}: loaded, expected {expected}")),
            Err(e) => {
                let message = e.to_string();
                if kind(&e) != *expected {
                    failures.push(format!(
                        "{label}: got {} ({message}), expected {expected}",
                        kind(&e)
                    ));
                }
                // Every message names the file, starts lowercase-or-name and has no final period.
                assert!(message.starts_with(name), "{label}: {message}");
                assert!(!message.ends_with('.'), "{label}: {message}");
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn vertex_limit_applies_to_every_format() {
    let (v, f) = box_mesh([0.0; 3], [0.3; 3]);
    let opts = MeshOptions {
        max_vertices: 7,
        ..MeshOptions::default()
    };
    for (name, bytes) in [
        ("a.obj", obj(&v, &f, false).into_bytes()),
        ("a.ply", ply_ascii(&v, &f).into_bytes()),
        ("b.ply", ply_binary(&v, &f, false, false)),
        ("a.glb", glb(&v, &f, NodeTransform::None, [0.0; 3])),
    ] {
        let err = load_mesh(name, &bytes, &opts).unwrap_err();
        assert!(
            matches!(
                err,
                MeshError::TooManyVertices {
                    count: 8,
                    max: 7,
                    ..
                }
            ),
            "{name}: {err}"
        );
    }
}

#[test]
fn errors_point_at_the_offending_place() {
    let err = load_mesh(
        "a.obj",
        format!("{TRI}f 1 2 3\nf 1 2 9\n").as_bytes(),
        &MeshOptions::default(),
    )
    .unwrap_err();
    assert_eq!(
        err.to_string(),
        "a.obj: line 5: vertex index 9 is out of range (3 vertices)"
    );
    let err = load_mesh("a.ply", &ply_tri(GOOD, [0, 1, 3]), &MeshOptions::default()).unwrap_err();
    assert_eq!(
        err.to_string(),
        "a.ply: face 0: vertex index 3 is out of range (3 vertices)"
    );
    let err = load_mesh(
        "a.obj",
        b"v 0 0 0\nv 0 nan 0\nv 0 1 0\nf 1 2 3\n",
        &MeshOptions::default(),
    )
    .unwrap_err();
    assert!(
        matches!(err, MeshError::NonFiniteVertex { index: 1, .. }),
        "{err}"
    );
}
