//! The rig-offset, calibration, axis and resampling maths agree with the
//! numpy/scipy reference in `tests/data/capture_reference.json`
//! (regenerate with `tools/gen_capture_fixtures.py`).

use capture_format::RigidPose;
use capture_format::geometry::yup_to_zup;
use capture_format::offset::{calibrate_offset, parse_rig_offset};
use capture_format::resample::resample;
use glam::{DQuat, DVec3};
use serde_json::Value;

fn reference() -> Value {
    let text = include_str!("data/capture_reference.json");
    serde_json::from_str(text).unwrap()
}

fn vec3(v: &Value) -> DVec3 {
    DVec3::new(
        v[0].as_f64().unwrap(),
        v[1].as_f64().unwrap(),
        v[2].as_f64().unwrap(),
    )
}

fn pose(v: &Value) -> RigidPose {
    let q = &v["rotation_xyzw"];
    let f = |k: usize| q[k].as_f64().unwrap();
    RigidPose::new(
        DQuat::from_xyzw(f(0), f(1), f(2), f(3)),
        vec3(&v["translation"]),
    )
}

fn assert_pose_close(a: &RigidPose, b: &RigidPose, tol: f64, what: &str) {
    let dot = a.rotation.dot(b.rotation).abs();
    assert!(1.0 - dot < tol, "{what}: rotations differ ({a:?} vs {b:?})");
    assert!(
        (a.translation - b.translation).length() < tol,
        "{what}: translations differ ({a:?} vs {b:?})"
    );
}

fn offset_json(axes: &str, matrix: &Value) -> Vec<u8> {
    serde_json::to_vec(&serde_json::json!({
        "format": "omomo-rig-offset", "version": 1, "camera_axes": axes, "matrix": matrix
    }))
    .unwrap()
}

#[test]
fn object_poses_match_the_reference() {
    let r = reference();
    let offset = parse_rig_offset(&offset_json("gl", &r["offset"]["matrix_row_major"])).unwrap();
    assert_pose_close(
        &offset.obj_from_cam,
        &pose(&r["offset"]["gl"]),
        1e-12,
        "offset",
    );
    for (i, case) in r["composition"].as_array().unwrap().iter().enumerate() {
        let object = pose(&case["camera"]).mul(&offset.obj_from_cam.inverse());
        assert_pose_close(
            &object,
            &pose(&case["object"]),
            1e-12,
            &format!("frame {i}"),
        );
    }
}

#[test]
fn cv_offset_converts_to_the_same_gl_offset() {
    let r = reference();
    let cv = parse_rig_offset(&offset_json("cv", &r["offset"]["cv_matrix_row_major"])).unwrap();
    assert_pose_close(
        &cv.obj_from_cam,
        &pose(&r["offset"]["gl"]),
        1e-12,
        "cv offset",
    );
}

#[test]
fn calibration_matches_the_reference_chordal_mean_and_spread() {
    let r = &reference()["calibration"];
    let cams: Vec<RigidPose> = r["camera_poses"]
        .as_array()
        .unwrap()
        .iter()
        .map(pose)
        .collect();
    let objs: Vec<RigidPose> = r["object_poses"]
        .as_array()
        .unwrap()
        .iter()
        .map(pose)
        .collect();
    let cal = calibrate_offset(&cams, &objs).unwrap();
    assert_eq!(cal.frames, cams.len());
    assert_pose_close(&cal.offset.obj_from_cam, &pose(&r["mean"]), 1e-10, "mean");
    let close = |a: f64, b: &Value| (a - b.as_f64().unwrap()).abs() < 1e-6;
    assert!(close(
        cal.rotation_spread_deg.rms,
        &r["rotation_spread_deg"]["rms"]
    ));
    assert!(close(
        cal.rotation_spread_deg.max,
        &r["rotation_spread_deg"]["max"]
    ));
    assert!(close(
        cal.translation_spread_m.rms,
        &r["translation_spread_m"]["rms"]
    ));
    assert!(close(
        cal.translation_spread_m.max,
        &r["translation_spread_m"]["max"]
    ));
}

#[test]
fn yup_to_zup_matches_the_reference() {
    let r = &reference()["yup_to_zup"];
    let q = &r["rotation_xyzw"];
    let f = |k: usize| q[k].as_f64().unwrap();
    let expected = DQuat::from_xyzw(f(0), f(1), f(2), f(3));
    assert!(1.0 - yup_to_zup().dot(expected).abs() < 1e-15);
    let ys = r["points_yup"].as_array().unwrap();
    let zs = r["points_zup"].as_array().unwrap();
    for (y, z) in ys.iter().zip(zs) {
        let (y, z) = (vec3(y), vec3(z));
        assert!((yup_to_zup() * y - z).length() < 1e-12);
        assert!((DVec3::new(y.x, -y.z, y.y) - z).length() < 1e-12);
    }
}

#[test]
fn resampling_matches_scipy_slerp() {
    let r = &reference()["resampling"];
    let times: Vec<f64> = r["times"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_f64().unwrap())
        .collect();
    let poses: Vec<RigidPose> = r["poses"].as_array().unwrap().iter().map(pose).collect();
    let expected: Vec<RigidPose> = r["expected"].as_array().unwrap().iter().map(pose).collect();
    let out = resample(&times, &poses, r["fps"].as_f64().unwrap());
    assert_eq!(out.len(), expected.len());
    for (k, (a, b)) in out.iter().zip(&expected).enumerate() {
        assert_pose_close(a, b, 1e-9, &format!("frame {k}"));
    }
}
