//! Forward kinematics, 6D rotations and the SMPL-X pose mapping against the
//! numpy reference in `tests/data/fk_reference.json`
//! (`tools/reference/motion_reference.py`, rotation matrices throughout).

use glam::{Quat, Vec3};
use motion_format::rotation::{
    SMPL_TO_INTERNAL, quat_from_axis_angle, quat_to_axis_angle, quat_to_rotation_6d,
    rotation_6d_to_matrix,
};
use motion_format::{PARENTS, ROTATED_JOINT_COUNT, Skeleton};
use serde_json::Value;

fn reference() -> Value {
    serde_json::from_str(include_str!("data/fk_reference.json")).unwrap()
}

fn floats(v: &Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

fn skeleton(doc: &Value) -> Skeleton {
    let offsets = floats(&doc["rest_offsets"]);
    let mut rest_offsets = [Vec3::ZERO; 24];
    for (j, o) in rest_offsets.iter_mut().enumerate() {
        *o = Vec3::from_slice(&offsets[j * 3..j * 3 + 3]);
    }
    Skeleton { rest_offsets }
}

fn local_rotations(frame: &Value) -> [Quat; ROTATED_JOINT_COUNT] {
    let aa = floats(&frame["local_axis_angle"]);
    std::array::from_fn(|j| quat_from_axis_angle(Vec3::from_slice(&aa[j * 3..j * 3 + 3])))
}

#[test]
fn parents_match_the_reference_kintree() {
    let doc = reference();
    let parents: Vec<i32> = doc["parents"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_i64().unwrap() as i32)
        .collect();
    assert_eq!(parents, PARENTS);
}

#[test]
fn fk_positions_and_global_6d_match_numpy() {
    let doc = reference();
    let body = skeleton(&doc);
    for frame in doc["frames"].as_array().unwrap() {
        let root = Vec3::from_slice(&floats(&frame["root"]));
        let (positions, global) = body.fk(root, &local_rotations(frame));
        let expected = floats(&frame["positions"]);
        for (j, p) in positions.iter().enumerate() {
            let e = Vec3::from_slice(&expected[j * 3..j * 3 + 3]);
            assert!((*p - e).length() < 1e-5, "joint {j}: {p} vs {e}");
        }
        let expected_6d = floats(&frame["global_6d"]);
        for (j, q) in global.iter().enumerate() {
            let d6 = quat_to_rotation_6d(*q);
            for k in 0..6 {
                assert!(
                    (d6[k] - expected_6d[j * 6 + k]).abs() < 1e-5,
                    "joint {j} 6d {d6:?}"
                );
            }
        }
        // And back: local rotations recovered from the reference's 6D globals.
        let from_6d: [Quat; ROTATED_JOINT_COUNT] = std::array::from_fn(|j| {
            let d6: [f32; 6] = expected_6d[j * 6..j * 6 + 6].try_into().unwrap();
            motion_format::rotation::quat_from_rotation_6d(d6).unwrap()
        });
        let back = motion_format::skeleton::global_to_local(&from_6d);
        for (a, b) in back.iter().zip(local_rotations(frame).iter()) {
            assert!(a.dot(*b).abs() > 1.0 - 1e-5);
        }
    }
}

#[test]
fn rotation_6d_to_matrix_matches_pytorch3d_gram_schmidt() {
    let doc = reference();
    let raw = floats(&doc["raw_6d"]);
    let expected = floats(&doc["raw_6d_matrices_row_major"]);
    for i in 0..raw.len() / 6 {
        let m = rotation_6d_to_matrix(raw[i * 6..i * 6 + 6].try_into().unwrap()).unwrap();
        for r in 0..3 {
            for c in 0..3 {
                let e = expected[i * 9 + r * 3 + c];
                assert!((m.row(r)[c] - e).abs() < 1e-5, "matrix {i} [{r}][{c}]");
            }
        }
    }
}

#[test]
fn smplx_axis_angles_match_numpy() {
    let doc = reference();
    for frame in doc["frames"].as_array().unwrap() {
        let local = local_rotations(frame);
        let root = quat_to_axis_angle(local[0] * SMPL_TO_INTERNAL);
        assert!((root - Vec3::from_slice(&floats(&frame["root_orient"]))).length() < 1e-4);
        let body = floats(&frame["pose_body"]);
        for j in 1..ROTATED_JOINT_COUNT {
            let aa = quat_to_axis_angle(SMPL_TO_INTERNAL.inverse() * local[j] * SMPL_TO_INTERNAL);
            let e = Vec3::from_slice(&body[(j - 1) * 3..j * 3]);
            assert!((aa - e).length() < 1e-4, "joint {j}: {aa} vs {e}");
        }
    }
}
