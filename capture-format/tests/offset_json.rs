//! Every written form of a rig offset (matrix or quaternion, xyzw or wxyz,
//! GL or CV camera axes) gives the same object pose, and bad files fail with
//! specific errors.

use capture_format::RigidPose;
use capture_format::offset::{OffsetError, OffsetSource, RigOffset, parse_rig_offset};
use glam::{DMat4, DQuat, DVec3};
use serde_json::json;

fn known_offset() -> RigidPose {
    RigidPose::new(
        DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -0.5, 1.2),
        DVec3::new(0.04, 0.11, -0.07),
    )
}

/// Row-major 16 numbers of a pose.
fn row_major(p: &RigidPose) -> Vec<f64> {
    p.to_mat4().transpose().to_cols_array().to_vec()
}

fn parse(v: serde_json::Value) -> Result<RigOffset, OffsetError> {
    parse_rig_offset(&serde_json::to_vec(&v).unwrap())
}

#[test]
fn all_forms_give_the_same_object_pose() {
    let gl = known_offset();
    let cv = gl.mul(&RigidPose::new(
        DQuat::from_xyzw(1.0, 0.0, 0.0, 0.0),
        DVec3::ZERO,
    ));
    let q = gl.rotation;
    let qc = cv.rotation;
    let t = gl.translation.to_array();
    let base = json!({"format": "omomo-rig-offset", "version": 1});
    let with = |extra: serde_json::Value| {
        let mut v = base.clone();
        v.as_object_mut()
            .unwrap()
            .extend(extra.as_object().unwrap().clone());
        v
    };
    let forms = [
        with(json!({"camera_axes": "gl", "matrix": row_major(&gl)})),
        with(json!({"camera_axes": "gl", "translation": t, "rotation": [q.x, q.y, q.z, q.w]})),
        with(
            json!({"camera_axes": "gl", "translation": t, "rotation": [q.x, q.y, q.z, q.w], "rotation_order": "xyzw"}),
        ),
        with(
            json!({"camera_axes": "gl", "translation": t, "rotation": [q.w, q.x, q.y, q.z], "rotation_order": "wxyz"}),
        ),
        // The opposite quaternion sign is the same rotation.
        with(json!({"camera_axes": "gl", "translation": t, "rotation": [-q.x, -q.y, -q.z, -q.w]})),
        with(json!({"camera_axes": "cv", "matrix": row_major(&cv)})),
        with(
            json!({"camera_axes": "cv", "translation": t, "rotation": [qc.w, qc.x, qc.y, qc.z], "rotation_order": "wxyz", "mesh": "box.obj"}),
        ),
    ];
    let camera = RigidPose::new(DQuat::from_rotation_y(0.8), DVec3::new(1.0, 1.4, -2.0));
    let expected_object = camera.mul(&gl.inverse());
    for (i, form) in forms.into_iter().enumerate() {
        let offset = parse(form).unwrap_or_else(|e| panic!("form {i}: {e}"));
        assert_eq!(offset.source, OffsetSource::Given);
        let object = camera.mul(&offset.obj_from_cam.inverse());
        assert!(
            object.rotation.dot(expected_object.rotation).abs() > 1.0 - 1e-12,
            "form {i}: rotation {:?}",
            object.rotation
        );
        assert!(
            (object.translation - expected_object.translation).length() < 1e-12,
            "form {i}"
        );
        // Mesh points seen from the camera land where the known offset puts them.
        let p = DVec3::new(0.1, -0.2, 0.3);
        assert!((object.transform_point(p) - expected_object.transform_point(p)).length() < 1e-12);
    }
    let named = parse(
        json!({"format": "omomo-rig-offset", "version": 1, "camera_axes": "gl",
        "matrix": row_major(&gl), "mesh": "chair.glb"}),
    )
    .unwrap();
    assert_eq!(named.mesh.as_deref(), Some("chair.glb"));
}

// 0.7071 is the point: a hand-typed 1/√2, not the exact constant.
#[allow(clippy::approx_constant)]
#[test]
fn hand_typed_four_decimal_rotations_are_accepted_and_made_exact() {
    // 90° about z, written to 4 decimals.
    let offset = parse(
        json!({"format": "omomo-rig-offset", "version": 1, "camera_axes": "gl",
        "matrix": [0.0, -1.0, 0.0, 0.0,  1.0, 0.0, 0.0, 0.05,  0.0, 0.0, 1.0, 0.1,  0, 0, 0, 1]}),
    )
    .unwrap();
    let m = DMat4::from_quat(offset.obj_from_cam.rotation);
    assert!((m.x_axis.truncate() - DVec3::Y).length() < 1e-12);
    let offset = parse(
        json!({"format": "omomo-rig-offset", "version": 1, "camera_axes": "gl",
        "translation": [0, 0, 0], "rotation": [0.0, 0.0, 0.7071, 0.7071]}),
    )
    .unwrap();
    assert!((offset.obj_from_cam.rotation.length() - 1.0).abs() < 1e-15);
}

fn kind(e: &OffsetError) -> &'static str {
    match e {
        OffsetError::Json { .. } => "Json",
        OffsetError::WrongFormat { .. } => "WrongFormat",
        OffsetError::UnsupportedVersion { .. } => "UnsupportedVersion",
        OffsetError::Shape { .. } => "Shape",
        OffsetError::NonFinite { .. } => "NonFinite",
        OffsetError::NotRigid { .. } => "NotRigid",
        OffsetError::NotOrthonormal { .. } => "NotOrthonormal",
        OffsetError::NotUnitQuaternion { .. } => "NotUnitQuaternion",
        OffsetError::ImplausibleTranslation { .. } => "ImplausibleTranslation",
        _ => "other",
    }
}

#[test]
fn bad_offset_files_fail_with_specific_errors() {
    let id = [
        1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
    ];
    let m = |f: &dyn Fn(&mut [f64; 16])| {
        let mut a = id;
        f(&mut a);
        json!({"format": "omomo-rig-offset", "version": 1, "camera_axes": "gl", "matrix": a})
    };
    let cases = [
        ("not json", json!("x"), "Json"),
        (
            "missing axes",
            json!({"format": "omomo-rig-offset", "version": 1, "matrix": id}),
            "Json",
        ),
        (
            "unknown axes",
            json!({"format": "omomo-rig-offset", "version": 1, "camera_axes": "ros", "matrix": id}),
            "Json",
        ),
        (
            "typo field",
            json!({"format": "omomo-rig-offset", "version": 1, "camera_axes": "gl", "matrix": id, "translaton": [0, 0, 0]}),
            "Json",
        ),
        (
            "short matrix",
            json!({"format": "omomo-rig-offset", "version": 1, "camera_axes": "gl", "matrix": [1, 0, 0]}),
            "Json",
        ),
        (
            "other format",
            json!({"format": "nerfstudio", "version": 1, "camera_axes": "gl", "matrix": id}),
            "WrongFormat",
        ),
        (
            "version 2",
            json!({"format": "omomo-rig-offset", "version": 2, "camera_axes": "gl", "matrix": id}),
            "UnsupportedVersion",
        ),
        (
            "no pose",
            json!({"format": "omomo-rig-offset", "version": 1, "camera_axes": "gl"}),
            "Shape",
        ),
        (
            "both forms",
            json!({"format": "omomo-rig-offset", "version": 1, "camera_axes": "gl", "matrix": id, "translation": [0, 0, 0], "rotation": [0, 0, 0, 1]}),
            "Shape",
        ),
        (
            "rotation only",
            json!({"format": "omomo-rig-offset", "version": 1, "camera_axes": "gl", "rotation": [0, 0, 0, 1]}),
            "Shape",
        ),
        (
            "order with matrix",
            json!({"format": "omomo-rig-offset", "version": 1, "camera_axes": "gl", "matrix": id, "rotation_order": "wxyz"}),
            "Shape",
        ),
        (
            "column-major",
            m(&|a| {
                a[3] = 0.0;
                a[12] = 0.2;
            }),
            "NotRigid",
        ),
        ("scaled", m(&|a| a[0] = 1.1), "NotOrthonormal"),
        ("reflection", m(&|a| a[10] = -1.0), "NotOrthonormal"),
        ("sheared", m(&|a| a[1] = 0.2), "NotOrthonormal"),
        (
            "millimetres",
            m(&|a| a[7] = 120.0),
            "ImplausibleTranslation",
        ),
        (
            "unnormalised quaternion",
            json!({"format": "omomo-rig-offset", "version": 1, "camera_axes": "gl", "translation": [0, 0, 0], "rotation": [0, 0, 0, 2]}),
            "NotUnitQuaternion",
        ),
        (
            "zero quaternion",
            json!({"format": "omomo-rig-offset", "version": 1, "camera_axes": "cv", "translation": [0, 0, 0], "rotation": [0, 0, 0, 0]}),
            "NotUnitQuaternion",
        ),
    ];
    for (label, value, expected) in cases {
        let err = parse(value).map(|_| ()).unwrap_err();
        assert_eq!(kind(&err), expected, "{label}: {err}");
        let message = err.to_string();
        assert!(message.starts_with("rig offset: "), "{label}: {message}");
        assert!(!message.ends_with('.'), "{label}: {message}");
    }
    // JSON has no NaN literal; a huge exponent overflows to a parse error, not NaN.
    let err = parse_rig_offset(br#"{"format":"omomo-rig-offset","version":1,"camera_axes":"gl","translation":[1e999,0,0],"rotation":[0,0,0,1]}"#).unwrap_err();
    assert_eq!(kind(&err), "Json", "{err}");
}

#[test]
fn the_default_offset_is_identity_and_marked_default() {
    let offset = RigOffset::assumed_default();
    assert_eq!(offset.obj_from_cam, RigidPose::IDENTITY);
    assert_eq!(offset.source, OffsetSource::Default);
}

#[test]
fn the_documented_example_offset_means_what_docs_capturing_md_says() {
    // docs/capturing.md: phone in landscape on the -y face, screen towards
    // the box, looking out along -y, 25 cm up and 16 cm from the origin.
    let offset = parse(
        json!({"format": "omomo-rig-offset", "version": 1, "camera_axes": "gl",
        "mesh": "box.obj",
        "matrix": [-1, 0, 0, 0.00,  0, 0, 1, -0.16,  0, 1, 0, 0.25,  0, 0, 0, 1]}),
    )
    .unwrap();
    let pose = offset.obj_from_cam;
    let looks_along = pose.rotation * -DVec3::Z;
    let image_up = pose.rotation * DVec3::Y;
    assert!((looks_along - -DVec3::Y).length() < 1e-12, "{looks_along}");
    assert!((image_up - DVec3::Z).length() < 1e-12, "{image_up}");
    assert_eq!(pose.translation, DVec3::new(0.0, -0.16, 0.25));
}
