//! Fuzzes the OBJ reader: any bytes either load into a valid mesh or fail
//! with an error; never a panic, and a loaded mesh keeps its invariants.

#![no_main]

use capture_format::mesh::{MeshOptions, load_mesh};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let opts = MeshOptions {
        max_vertices: 100_000,
        ..MeshOptions::default()
    };
    if let Ok((mesh, report)) = load_mesh("fuzz.obj", data, &opts) {
        check(&mesh, &report);
    }
});

fn check(mesh: &capture_format::ObjectMesh, report: &capture_format::MeshReport) {
    assert!(!mesh.faces.is_empty());
    assert!(mesh.vertices.iter().all(|v| v.is_finite()));
    let n = mesh.vertices.len() as u32;
    assert!(mesh.faces.iter().flatten().all(|&i| i < n));
    assert_eq!(report.vertex_count, mesh.vertices.len());
}
