//! Replays the committed fuzz seed corpora of the mesh targets
//! (`fuzz/corpus/mesh_{obj,ply,glb}`): `ok_*` seeds must load, `bad_*` seeds
//! must fail with an error, and nothing may panic. Files the fuzzer added
//! (any other name) only have to not panic.

use std::path::Path;

use capture_format::mesh::{MeshOptions, load_mesh};

fn replay(target: &str, name_for: impl Fn(&[u8]) -> &'static str) -> usize {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/corpus")
        .join(target);
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.unwrap().path();
        let file = path.file_name().unwrap().to_string_lossy().into_owned();
        if file.starts_with('.') {
            continue;
        }
        let bytes = std::fs::read(&path).unwrap();
        let opts = MeshOptions {
            max_vertices: 100_000,
            ..MeshOptions::default()
        };
        let result = load_mesh(name_for(&bytes), &bytes, &opts);
        if file.starts_with("ok_") {
            let (mesh, report) = result.unwrap_or_else(|e| panic!("{target}/{file}: {e}"));
            assert!(
                !mesh.faces.is_empty() && report.vertex_count > 0,
                "{target}/{file}"
            );
        } else if file.starts_with("bad_") {
            assert!(result.is_err(), "{target}/{file} loaded but is a bad_ seed");
        }
        seen += 1;
    }
    seen
}

#[test]
fn obj_corpus_replays() {
    assert!(replay("mesh_obj", |_| "seed.obj") >= 3);
}

#[test]
fn ply_corpus_replays() {
    assert!(replay("mesh_ply", |_| "seed.ply") >= 3);
}

#[test]
fn glb_corpus_replays() {
    let name = |bytes: &[u8]| {
        if bytes.first() == Some(&b'{') {
            "seed.gltf"
        } else {
            "seed.glb"
        }
    };
    assert!(replay("mesh_glb", name) >= 3);
}
