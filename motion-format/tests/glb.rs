//! GLB: the file read back by an independent minimal reader (FK from the
//! nodes' rest TRS and the animation samples), the skin checked by applying
//! it, and every file these tests write run through the Khronos
//! glTF-Validator (0 errors, 0 warnings).

mod common;

use std::path::PathBuf;

use common::glb_reader::Glb;
use glam::{Mat4, Quat, Vec3, Vec4};
use motion_format::rotation::{y_up_to_z_up, z_up_to_y_up};
use motion_format::{
    HumanMotion, JOINT_NAMES, ROTATED_JOINT_COUNT, Skeleton, synthetic, write_glb,
};

fn write(motion: &HumanMotion, dir: &std::path::Path, name: &str) -> (PathBuf, Glb) {
    let mut bytes = Vec::new();
    write_glb(motion, &mut bytes).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, &bytes).unwrap();
    (path, Glb::parse(&bytes))
}

/// Skinned positions of every vertex at `frame`: Σ wᵢ · world(jointᵢ) · IBMᵢ · v.
fn skinned(glb: &Glb, frame: usize) -> Vec<Vec3> {
    let prim = &glb.json["meshes"][0]["primitives"][0];
    let attr = |k: &str| prim["attributes"][k].as_u64().unwrap() as usize;
    let positions = glb.floats(attr("POSITION"));
    let joints = glb.uints(attr("JOINTS_0"));
    let weights = glb.floats(attr("WEIGHTS_0"));
    let skin = &glb.json["skins"][0];
    let skin_joints: Vec<usize> = skin["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j.as_u64().unwrap() as usize)
        .collect();
    let ibm = glb.floats(skin["inverseBindMatrices"].as_u64().unwrap() as usize);
    let world = glb.world_at(frame);
    let joint_matrix: Vec<Mat4> = skin_joints
        .iter()
        .enumerate()
        .map(|(k, &node)| world[node] * Mat4::from_cols_slice(&ibm[k * 16..k * 16 + 16]))
        .collect();
    (0..positions.len() / 3)
        .map(|v| {
            let p = Vec4::new(
                positions[v * 3],
                positions[v * 3 + 1],
                positions[v * 3 + 2],
                1.0,
            );
            let mut out = Vec4::ZERO;
            for k in 0..4 {
                out += weights[v * 4 + k] * (joint_matrix[joints[v * 4 + k] as usize] * p);
            }
            out.truncate()
        })
        .collect()
}

#[test]
fn joints_and_object_read_back_within_a_millimetre() {
    let dir = common::out_dir("glb_readback");
    let motion = common::walk(120);
    let (path, glb) = write(&motion, &dir, "walk.glb");
    let times = glb.times();
    assert_eq!(times.len(), 120);
    assert!((times[119] - 119.0 / 30.0).abs() < 1e-6);
    let skin_joints: Vec<usize> = glb.json["skins"][0]["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j.as_u64().unwrap() as usize)
        .collect();
    for (k, &node) in skin_joints.iter().enumerate() {
        assert_eq!(glb.json["nodes"][node]["name"], JOINT_NAMES[k]);
    }
    let object_node = glb.node_index("box");
    let mut worst = 0.0f32;
    let mut worst_object = 0.0f32;
    for frame in 0..120 {
        let world = glb.world_at(frame);
        for (k, &node) in skin_joints.iter().enumerate() {
            let p = y_up_to_z_up(world[node].w_axis.truncate());
            worst = worst.max((p - motion.joint_positions[frame][k]).length());
        }
        // A vertex of the object mesh, through the object's node transform.
        let object = motion.object.as_ref().unwrap();
        let v = object.vertices[5];
        let expected = object.rotations[frame] * v + object.translations[frame];
        let got = y_up_to_z_up(world[object_node].transform_point3(z_up_to_y_up(v)));
        worst_object = worst_object.max((got - expected).length());
    }
    assert!(worst < 1e-3, "worst joint error {worst} m");
    assert!(worst_object < 1e-3, "worst object error {worst_object} m");
    common::assert_gltf_valid(&[path]);
}

#[test]
fn skin_binds_at_rest_and_moves_rigidly_with_its_joints() {
    let dir = common::out_dir("glb_skin");
    let body = Skeleton::default_body();
    // Frame 0: the rest pose; frame 1: a walking pose.
    let walk = synthetic::walk(2, 30.0, body.clone()).unwrap();
    let rest_root = body.rest_positions()[0];
    let motion = HumanMotion::from_local(
        30.0,
        body,
        vec![rest_root, walk.root_translation[1]],
        vec![
            [Quat::IDENTITY; ROTATED_JOINT_COUNT],
            walk.local_rotations[1],
        ],
    )
    .unwrap();
    let (path, glb) = write(&motion, &dir, "rest_then_walk.glb");
    let prim = &glb.json["meshes"][0]["primitives"][0];
    let bind = glb.floats(prim["attributes"]["POSITION"].as_u64().unwrap() as usize);
    let at_rest = skinned(&glb, 0);
    for (v, p) in at_rest.iter().enumerate() {
        assert!(
            (*p - Vec3::from_slice(&bind[v * 3..v * 3 + 3])).length() < 1e-5,
            "vertex {v}"
        );
    }
    // A vertex carried only by the left elbow keeps its distance to the
    // elbow and to the wrist (it moves rigidly with the forearm).
    let joints = glb.uints(prim["attributes"]["JOINTS_0"].as_u64().unwrap() as usize);
    let weights = glb.floats(prim["attributes"]["WEIGHTS_0"].as_u64().unwrap() as usize);
    let moved = skinned(&glb, 1);
    let rest = motion.joint_positions[0].map(z_up_to_y_up);
    let posed = motion.joint_positions[1].map(z_up_to_y_up);
    let mut checked = 0;
    for v in 0..moved.len() {
        if joints[v * 4] == 18 && weights[v * 4] == 1.0 {
            for j in [18, 20] {
                let before = (at_rest[v] - rest[j]).length();
                let after = (moved[v] - posed[j]).length();
                assert!((before - after).abs() < 1e-4, "vertex {v}");
            }
            checked += 1;
        }
    }
    assert!(checked > 50);
    // Every vertex stays close to the body: within 30 cm of some joint.
    for p in &moved {
        assert!(posed.iter().any(|j| (*p - *j).length() < 0.3));
    }
    common::assert_gltf_valid(&[path]);
}

#[test]
fn validator_accepts_every_variant() {
    let dir = common::out_dir("glb_variants");
    let mut files = Vec::new();
    // No object, one frame, a tall body.
    let lone = synthetic::walk(1, 30.0, Skeleton::scaled(1.95).unwrap()).unwrap();
    files.push(write(&lone, &dir, "single_frame.glb").0);
    // An object whose mesh needs 32-bit indices (more than 65 534 vertices).
    let big = synthetic::walk_with_box(3, 24.0, Skeleton::default_body(), 106).unwrap();
    assert!(big.object.as_ref().unwrap().vertices.len() > 65_535);
    let (path, glb) = write(&big, &dir, "big_object.glb");
    let indices = glb.json["meshes"][1]["primitives"][0]["indices"]
        .as_u64()
        .unwrap() as usize;
    assert_eq!(glb.json["accessors"][indices]["componentType"], 5125);
    files.push(path);
    // An object without a mesh still gets its animated node.
    let mut bare = common::walk(5);
    if let Some(object) = bare.object.as_mut() {
        object.vertices.clear();
        object.faces.clear();
    }
    let (path, glb) = write(&bare, &dir, "object_without_mesh.glb");
    assert_eq!(glb.json["meshes"].as_array().unwrap().len(), 1);
    files.push(path);
    // A degenerate skeleton (every joint at the origin) has no body to draw:
    // the joints are still animated, without mesh or skin.
    let point = Skeleton::from_joint_positions(&[Vec3::ZERO; 24]);
    let dot = synthetic::walk(4, 30.0, point).unwrap();
    let (path, glb) = write(&dot, &dir, "degenerate_skeleton.glb");
    assert!(glb.json.get("skins").is_none() && glb.json.get("meshes").is_none());
    files.push(path);
    common::assert_gltf_valid(&files);
}

#[test]
fn empty_motion_is_an_error() {
    let empty =
        HumanMotion::from_local(30.0, Skeleton::default_body(), Vec::new(), Vec::new()).unwrap();
    assert!(write_glb(&empty, &mut Vec::new()).is_err());
}
