//! Fuzzes the glTF reader: GLB containers, and `.gltf` JSON when the input
//! starts with `{`. Never a panic; a loaded mesh keeps its invariants.

#![no_main]

use capture_format::mesh::{MeshOptions, load_mesh};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let opts = MeshOptions {
        max_vertices: 100_000,
        ..MeshOptions::default()
    };
    let name = if data.first() == Some(&b'{') {
        "fuzz.gltf"
    } else {
        "fuzz.glb"
    };
    if let Ok((mesh, report)) = load_mesh(name, data, &opts) {
        assert!(!mesh.faces.is_empty());
        assert!(mesh.vertices.iter().all(|v| v.is_finite()));
        let n = mesh.vertices.len() as u32;
        assert!(mesh.faces.iter().flatten().all(|&i| i < n));
        assert_eq!(report.face_count, mesh.faces.len());
    }
});
