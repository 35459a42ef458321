//! `omomo synth` end to end on the synthetic box captures of
//! `tools/gen_object_frame_fixtures.py`: the object in the output JSON and
//! GLB is where the mesh file, the rig offset and the pose log put it
//! (`world_vertex(t) = T_world_obj(t) · v`, `v` as written in the file),
//! within 1 mm on every frame, whatever the mesh's format and up axis.

#[path = "../../motion-format/tests/common/glb_reader.rs"]
#[allow(dead_code)]
mod glb_reader;

use std::path::{Path, PathBuf};
use std::process::Command;

use e2e_tests::omomo_binary;
use glam::{DVec3, Vec3};
use serde_json::Value;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../capture-format/tests/fixtures/object_frame")
        .join(name)
}

fn out_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("object-frame-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create test dir");
    dir
}

/// The box's 8 world vertices (z up, floor 0) per output frame.
fn truth() -> Vec<Vec<DVec3>> {
    let doc: Value =
        serde_json::from_slice(&std::fs::read(fixture("truth.json")).unwrap()).unwrap();
    doc["world_vertices"]
        .as_array()
        .unwrap()
        .iter()
        .map(|frame| {
            frame
                .as_array()
                .unwrap()
                .iter()
                .map(|v| {
                    DVec3::new(
                        v[0].as_f64().unwrap(),
                        v[1].as_f64().unwrap(),
                        v[2].as_f64().unwrap(),
                    )
                })
                .collect()
        })
        .collect()
}

/// Largest distance between the two vertex sets, both ways, over all frames.
fn worst_error(got: &[Vec<DVec3>], truth: &[Vec<DVec3>]) -> f64 {
    assert_eq!(got.len(), truth.len(), "frames");
    let nearest = |p: &DVec3, set: &[DVec3]| {
        set.iter()
            .map(|q| (*p - *q).length())
            .fold(f64::MAX, f64::min)
    };
    got.iter()
        .zip(truth)
        .map(|(g, t)| {
            let there = g.iter().map(|p| nearest(p, t)).fold(0.0, f64::max);
            let back = t.iter().map(|p| nearest(p, g)).fold(0.0, f64::max);
            there.max(back)
        })
        .fold(0.0, f64::max)
}

fn synth(mesh: &str, offset: &str, extra: &[&str], out: &Path) -> String {
    let output = Command::new(omomo_binary())
        .arg("synth")
        .arg(fixture("camera_arkit.json"))
        .arg("--mesh")
        .arg(fixture(mesh))
        .arg("--offset")
        .arg(fixture(offset))
        .args(["--steps", "2", "--seed", "3"])
        .args(extra)
        .arg("-o")
        .arg(out)
        .output()
        .expect("run omomo");
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(output.status.success(), "omomo synth failed:\n{stderr}");
    stderr
}

fn json_world(path: &Path) -> Vec<Vec<DVec3>> {
    let motion = motion_format::read_json(&std::fs::read(path).unwrap()).expect("read the JSON");
    let object = motion.object.expect("the motion carries its object");
    object
        .rotations
        .iter()
        .zip(&object.translations)
        .map(|(q, t)| {
            object
                .vertices
                .iter()
                .map(|v| (*q * *v + *t).as_dvec3())
                .collect()
        })
        .collect()
}

/// The GLB is y up: `(x, y, z)_zup = (x, -z, y)_yup`.
fn glb_world(path: &Path, frames: usize) -> Vec<Vec<DVec3>> {
    let glb = glb_reader::Glb::parse(&std::fs::read(path).unwrap());
    let nodes = glb.json["nodes"].as_array().unwrap();
    let skinned = |n: &Value| n.get("skin").is_some();
    let node = nodes
        .iter()
        .position(|n| n.get("mesh").is_some() && !skinned(n))
        .expect("an unskinned object mesh node");
    let mesh = nodes[node]["mesh"].as_u64().unwrap() as usize;
    let position = glb.json["meshes"][mesh]["primitives"][0]["attributes"]["POSITION"]
        .as_u64()
        .unwrap() as usize;
    let vertices: Vec<Vec3> = glb
        .floats(position)
        .chunks_exact(3)
        .map(Vec3::from_slice)
        .collect();
    (0..frames)
        .map(|k| {
            let world = glb.world_at(k)[node];
            vertices
                .iter()
                .map(|v| {
                    let p = world.transform_point3(*v);
                    DVec3::new(p.x as f64, -p.z as f64, p.y as f64)
                })
                .collect()
        })
        .collect()
}

#[test]
fn the_object_in_the_json_and_the_glb_is_where_the_file_and_the_offset_put_it() {
    let truth = truth();
    let cases: [(&str, &str, &[&str]); 4] = [
        ("box_zup.obj", "offset_box_zup.json", &[]),
        ("box_yup.obj", "offset_box_yup.json", &["--mesh-up", "y"]),
        ("box.glb", "offset_box.json", &[]),
        ("box_zup_binary.ply", "offset_box_zup_binary.json", &[]),
    ];
    for (mesh, offset, extra) in cases {
        let dir = out_dir(mesh.split('.').next().unwrap());
        let json = dir.join("motion.json");
        synth(mesh, offset, extra, &json);
        let err = worst_error(&json_world(&json), &truth);
        assert!(
            err < 1e-3,
            "{mesh}: JSON object vertex {err:.6} m from the truth"
        );
        let glb = dir.join("motion.glb");
        synth(mesh, offset, extra, &glb);
        let err = worst_error(&glb_world(&glb, truth.len()), &truth);
        assert!(
            err < 1e-3,
            "{mesh}: GLB object vertex {err:.6} m from the truth"
        );
    }
}

#[test]
fn a_bad_mesh_up_is_refused_with_the_choices() {
    let dir = out_dir("bad-up");
    let output = Command::new(omomo_binary())
        .arg("synth")
        .arg(fixture("camera_arkit.json"))
        .arg("--mesh")
        .arg(fixture("box_zup.obj"))
        .args(["--mesh-up", "x", "-o"])
        .arg(dir.join("m.json"))
        .output()
        .expect("run omomo");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(stderr.contains("expected auto, y or z"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}
